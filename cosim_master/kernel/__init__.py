"""The stepping loops of the master: compiled (the fast path) and Python (the fallback).

``build`` compiles and loads the C kernel in ``c/``; ``binding`` mirrors its structs;
``spec`` is what both loops run; ``python_loop`` and ``compiled_loop`` are the two loops,
which give bit-identical results. :func:`compiled_kernel` is the loaded kernel or None
(then the master steps in Python and says so once, on stderr).
"""

from __future__ import annotations

import ctypes
import sys
from functools import cache

__all__ = ["KERNELS", "compiled_kernel", "kernel_status"]

KERNELS = ("compiled", "python")
_STATUS: list[str] = []


@cache
def compiled_kernel() -> ctypes.CDLL | None:
    """The compiled kernel, or None with one line on stderr saying why and what it costs."""
    from .build import KernelUnavailable, kernel_library

    try:
        lib = kernel_library()
    except KernelUnavailable as exc:
        _STATUS.append(f"python loop ({exc})")
        print(f"cosim: {exc}: stepping in Python instead of the compiled kernel "
              "(about 20x slower)", file=sys.stderr)
        return None
    _STATUS.append("compiled")
    return lib


def kernel_status() -> str:
    """What :func:`compiled_kernel` found ("compiled" or why not), for summaries."""
    if not _STATUS:
        compiled_kernel()
    return _STATUS[-1]
