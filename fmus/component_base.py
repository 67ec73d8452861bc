"""The shared base of the plant-side FMU wrappers: declared, checked parameters.

This module's one job is what the four ``plant_models`` wrappers (AFM plant, XY
controller, Z controller, scan generator) have in common and pythonfmu does not give:

- parameters declared once as :class:`~es_controller_fmu.param_spec.Parameter` rows
  (name, default, unit, description, range or choices: the one parameter description
  the adapters' dataclass fields use too), registered as FMI variables with their unit
  and checked by :meth:`~es_controller_fmu.param_spec.Parameter.check`;
- objects built in ``exit_initialization_mode`` from the parameter attributes, where
  a bad value fails that FMI call with a message naming the FMU parameter
  (:meth:`ComponentSlave.configuring`), and warnings of ``plant_models`` (the
  unstable ``G_zo`` repair) forwarded to the FMI logger;
- the scan settings every component shares by name (``pattern``, ``scan_size``,
  ``line_period``, ``n_lines``), so that one ``-p n_lines=50`` changes them all;
- outputs that are right in initialisation mode too: FMI 2.0 lets a master read
  calculated outputs after setting parameters and before ``exitInitializationMode``, so
  until then the output getters rebuild the objects when a parameter has changed; at
  ``exit_initialization_mode`` the plain getters come back (no cost per step; the
  mechanism is ``UnitSlave``'s, shared with the adapters);
- (calculated parameters are listed in ``ModelStructure/InitialUnknowns`` by
  ``UnitSlave``, as FMI 2.0 requires).

It is bundled into every plant-side FMU (``fmus.build`` bundles the ``fmus`` package)
and imports nothing from the rest of ``fmus``.
"""

from __future__ import annotations

import warnings
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any, ClassVar

from pythonfmu.enums import Fmi2Status

from es_controller_fmu.fmi_base import UnitSlave
from es_controller_fmu.param_spec import FmuParameterError, Parameter
from plant_models.scan_patterns import PATTERNS, ScanPattern, pattern_from_spec

__all__ = [
    "DEFAULT_STEP",
    "SCAN_PARAMETERS",
    "ComponentSlave",
]

# The step the discretisations are built for before the first doStep tells the real one
# (the paper's 10 kHz); a different or varying step is handled by set_step in do_step.
DEFAULT_STEP = 1e-4

# What the wrapped plant_models constructors raise for a bad value.
_BUILD_ERRORS = (ValueError, TypeError, ArithmeticError, OSError)


# Shared by name between the scan generator and the XY controller (and, for
# line_period, the adapters): the master's "-p name=value" sets all of them at once.
SCAN_PARAMETERS: tuple[Parameter, ...] = (
    Parameter("pattern", "raster", "scan pattern: " + " | ".join(sorted(PATTERNS)),
              choices=tuple(sorted(PATTERNS))),
    Parameter("scan_size", 4.0, "scan size L: side of the square scan area", unit="um",
              low=0.0, low_open=True),
    Parameter("line_period", 0.01, "nominal line period T_l (tau per line; s at eps = 1)",
              unit="s", low=0.0, low_open=True),
    Parameter("n_lines", 100, "number of scan lines N", low=2),
)


class ComponentSlave(UnitSlave):
    """A ``UnitSlave`` whose parameters come from a
    :class:`~es_controller_fmu.param_spec.Parameter` table.

    Subclasses set :attr:`parameters`, register their inputs and outputs in
    ``__init__`` and implement :meth:`configure`, which builds the ``plant_models``
    objects from :meth:`value` when initialisation mode is left (and, for outputs read
    in initialisation mode, whenever a parameter has changed).
    """

    parameters: ClassVar[tuple[Parameter, ...]] = ()
    author = "afm-es-cosim developers"

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(**kwargs)
        self._parameter_table = {p.name: p for p in self.parameters}
        self.build_warnings: list[str] = []
        for p in self.parameters:
            setattr(self, p.name, p.default)
            if p.fmi_type == "Boolean":
                self.add_boolean(p.name, "parameter", description=p.description)
            elif p.fmi_type == "Integer":
                self.add_integer(p.name, "parameter", description=p.description)
            elif p.fmi_type == "String":
                self.add_string(p.name, "parameter", description=p.description)
            else:
                self.add_real(p.name, "parameter", unit=str(p.unit), description=p.description)
        self.track_parameters(self._parameter_table)
        self._dirty = True  # nothing is built yet

    # -- parameters ----------------------------------------------------------------------
    def value(self, name: str) -> Any:
        """The checked value of parameter ``name`` (as set by the master)."""
        return self._parameter_table[name].check(type(self).__name__, getattr(self, name))

    @contextmanager
    def configuring(self, *names: str) -> Iterator[None]:
        """Turn an error of a ``plant_models`` constructor into one naming ``names``."""
        try:
            yield
        except FmuParameterError:
            raise
        except _BUILD_ERRORS as exc:
            listed = ", ".join(repr(n) for n in names)
            plural = "s" if len(names) > 1 else ""
            raise FmuParameterError(f"{type(self).__name__}: parameter{plural} {listed}: "
                                    f"{exc}") from exc

    def scan_pattern(self) -> ScanPattern:
        """The scan pattern of the shared scan parameters."""
        pattern = self.value("pattern")
        size = self.value("scan_size")
        line_period = self.value("line_period")
        n_lines = self.value("n_lines")
        with self.configuring("pattern", "scan_size", "line_period", "n_lines"):
            return pattern_from_spec(pattern, size=size, line_period=line_period,
                                     n_lines=n_lines)

    # -- life cycle ----------------------------------------------------------------------
    def configure(self) -> None:
        """Build the wrapped objects from the parameters, with their state at zero.

        Called when initialisation mode is left, and before that whenever an output is
        read after a parameter changed, so it must be repeatable.
        """
        raise NotImplementedError

    def refresh_quietly(self) -> None:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            try:
                self.configure()
            except Exception:  # reported by exit_initialization_mode
                pass

    def exit_initialization_mode(self) -> None:
        # Parameters are final now. A raised error fails fmi2ExitInitializationMode.
        self.end_refreshing()
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            self.configure()
        for w in caught:
            text = f"{type(self).__name__}: {w.message}"
            self.build_warnings.append(text)
            self.log(text, Fmi2Status.warning)
