"""The shared base of the plant-side FMU wrappers: declared, checked parameters.

This module's one job is what the four ``plant_models`` wrappers (AFM plant, XY
controller, Z controller, scan generator) have in common and pythonfmu does not give:

- parameters declared once as :class:`Parameter` rows (name, default, unit,
  description, range or choices), registered as FMI variables with their unit;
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

import math
import warnings
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Any, ClassVar

from pythonfmu.enums import Fmi2Status

from es_controller_fmu.fmi_base import UnitSlave
from plant_models.scan_patterns import PATTERNS, ScanPattern, pattern_from_spec

__all__ = [
    "DEFAULT_STEP",
    "SCAN_PARAMETERS",
    "ComponentSlave",
    "FmuParameterError",
    "Parameter",
]

# The step the discretisations are built for before the first doStep tells the real one
# (the paper's 10 kHz); a different or varying step is handled by set_step in do_step.
DEFAULT_STEP = 1e-4

# What the wrapped plant_models constructors raise for a bad value.
_BUILD_ERRORS = (ValueError, TypeError, ArithmeticError, OSError)


class FmuParameterError(ValueError):
    """An FMU parameter is out of range or malformed; the message names the parameter."""


@dataclass(frozen=True)
class Parameter:
    """One FMU parameter: its FMI type follows from the type of ``default``.

    Parameters
    ----------
    name : str
        FMI variable name (and attribute name on the slave).
    default : float or int or bool or str
        Start value; ``float`` is a Real, ``int`` an Integer, ``bool`` a Boolean,
        ``str`` a String.
    description : str
        One line, published in ``modelDescription.xml``.
    unit : str, optional
        Unit of a Real (a key of ``UNIT_DEFINITIONS``); required for Reals.
    low, high : float, optional
        Inclusive bounds of a Real or Integer (unless ``low_open``/``high_open``).
    low_open, high_open : bool
        The bound is exclusive.
    choices : tuple of str, optional
        Allowed values of a String.
    """

    name: str
    default: float | int | bool | str
    description: str
    unit: str | None = None
    low: float | None = None
    high: float | None = None
    low_open: bool = False
    high_open: bool = False
    choices: tuple[str, ...] | None = None

    def __post_init__(self) -> None:
        if isinstance(self.default, float) and self.unit is None:
            raise ValueError(f"Real parameter {self.name!r} needs a unit")

    def check(self, owner: str, value: Any) -> float | int | bool | str:
        """``value`` converted to the parameter's type and checked.

        Raises
        ------
        FmuParameterError
            Naming ``owner`` and the parameter.
        """
        where = f"{owner}: parameter {self.name!r}"
        default = self.default
        if isinstance(default, bool):
            return bool(value)
        if isinstance(default, str):
            text = str(value).strip()
            if self.choices is not None and text not in self.choices:
                raise FmuParameterError(f"{where} must be one of {list(self.choices)}, "
                                        f"got {value!r}")
            return text
        try:
            number: float | int = int(value) if isinstance(default, int) else float(value)
        except (TypeError, ValueError, OverflowError):
            kind = "an Integer" if isinstance(default, int) else "a Real"
            raise FmuParameterError(f"{where} must be {kind} number, got {value!r}") from None
        if isinstance(default, int) and number != value:
            raise FmuParameterError(f"{where} must be an integer, got {value!r}")
        unit = f" {self.unit}" if self.unit not in (None, "1") else ""
        if not math.isfinite(number):
            raise FmuParameterError(f"{where} must be finite, got {value!r}")
        if self.low is not None and (number < self.low or (self.low_open and number == self.low)):
            relation = ">" if self.low_open else ">="
            raise FmuParameterError(f"{where} must be {relation} {self.low:g}{unit}, "
                                    f"got {value!r}")
        if self.high is not None and (number > self.high
                                      or (self.high_open and number == self.high)):
            relation = "<" if self.high_open else "<="
            raise FmuParameterError(f"{where} must be {relation} {self.high:g}{unit}, "
                                    f"got {value!r}")
        return number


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
    """A ``UnitSlave`` whose parameters come from a :class:`Parameter` table.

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
            if isinstance(p.default, bool):
                self.add_boolean(p.name, "parameter", description=p.description)
            elif isinstance(p.default, int):
                self.add_integer(p.name, "parameter", description=p.description)
            elif isinstance(p.default, str):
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
