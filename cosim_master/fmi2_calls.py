"""Our own ctypes bindings of the FMI 2 functions the master calls on every step.

fmpy's wrappers check the status and build Python lists: right for set-up, too slow
for the hot path. Rather than reach into fmpy's private table of loaded functions,
the per-step functions are bound here from the FMU's shared library (``FMU2Slave.dll``,
fmpy's public handle), with the argument types of the FMI 2.0 standard's C headers.
Each binding is a fresh function pointer (``dll[name]``), so fmpy's own bindings of the
same symbols are left as fmpy set them.
"""

from __future__ import annotations

import ctypes
from typing import Any

__all__ = ["PER_STEP_FUNCTIONS", "bind_per_step_functions"]

_component = ctypes.c_void_p  # fmi2Component
_vrs = ctypes.POINTER(ctypes.c_uint)  # const fmi2ValueReference[]
_size = ctypes.c_size_t
_real, _int = ctypes.c_double, ctypes.c_int  # fmi2Real; fmi2Integer and fmi2Boolean

# name -> argument types (every one returns an fmi2Status, a C int)
PER_STEP_FUNCTIONS: dict[str, tuple[Any, ...]] = {
    "fmi2GetReal": (_component, _vrs, _size, ctypes.POINTER(_real)),
    "fmi2SetReal": (_component, _vrs, _size, ctypes.POINTER(_real)),
    "fmi2GetInteger": (_component, _vrs, _size, ctypes.POINTER(_int)),
    "fmi2SetInteger": (_component, _vrs, _size, ctypes.POINTER(_int)),
    "fmi2GetBoolean": (_component, _vrs, _size, ctypes.POINTER(_int)),
    "fmi2SetBoolean": (_component, _vrs, _size, ctypes.POINTER(_int)),
    "fmi2DoStep": (_component, _real, _real, _int),
}


def bind_per_step_functions(dll: ctypes.CDLL) -> dict[str, Any]:
    """The per-step FMI functions of ``dll``, typed, by FMI name.

    Parameters
    ----------
    dll : ctypes.CDLL
        The FMU's loaded shared library.

    Returns
    -------
    dict of str to ctypes function
        One callable per name of :data:`PER_STEP_FUNCTIONS`; ``__name__`` is the FMI name
        (error messages name the call).
    """
    out: dict[str, Any] = {}
    for name, argtypes in PER_STEP_FUNCTIONS.items():
        function = dll[name]
        function.argtypes = list(argtypes)
        function.restype = ctypes.c_int
        out[name] = function
    return out
