"""FMU script: the scan generator, ``r(tau)`` of a ``plant_models`` scan pattern.

Build with ``python -m fmus.build`` (or ``fmus.fmu_builder.build_fmu`` with the
``es_controller_fmu``, ``plant_models`` and ``fmus`` packages, ``handle_state=True``).

Input ``tau`` (s, scan progress from the adapter); outputs ``r_x``, ``r_y`` (um), the
0-based ``line`` index and ``scan_done``, all with direct feedthrough from ``tau``
(they are computed when ``tau`` is set, so a Gauss-Seidel master reads this
communication point's reference); calculated parameter ``tau_end`` (s, where one
forward scan ends). Parameters: the shared scan settings ``pattern``, ``scan_size``,
``line_period``, ``n_lines``, and ``scans`` (the scans after which ``scan_done``).
"""

from __future__ import annotations

from typing import Any

from es_controller_fmu.param_spec import Parameter
from fmus.component_base import SCAN_PARAMETERS, ComponentSlave

__all__ = ["ScanGeneratorFmu"]


class ScanGeneratorFmu(ComponentSlave):
    """Scan reference ``r(tau)`` as an FMI 2.0 co-simulation slave (stateless)."""

    description = ("Scan generator for adaptive AFM scans: reference r(tau) of a raster, "
                   "triangular raster, spiral, cycloid or Lissajous pattern")
    parameters = (*SCAN_PARAMETERS,
                  Parameter("scans", 1, "consecutive scans (forward, back, ...) before "
                            "scan_done", low=1))

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(**kwargs)
        self.tau = 0.0
        self.r_x = self.r_y = 0.0
        self.line = 0
        self.scan_done = False
        self.tau_end = 0.0
        self._build()
        feed = ("tau",)
        self.add_real("tau", "input", unit="s", description="scan progress tau",
                      setter=self._set_tau)
        self.add_real("r_x", "output", unit="um", description="reference x at tau",
                      depends_on=feed, getter=lambda: self.r_x)
        self.add_real("r_y", "output", unit="um", description="reference y at tau",
                      depends_on=feed, getter=lambda: self.r_y)
        self.add_integer("line", "output", variability="discrete", depends_on=feed,
                         description="0-based index of the scan line containing tau "
                         "(continues across scans)", getter=lambda: self.line)
        self.add_boolean("scan_done", "output", variability="discrete", depends_on=feed,
                         description="tau has reached the end of the requested scans",
                         getter=lambda: self.scan_done)
        self.add_real("tau_end", "calculatedParameter", unit="s", variability="fixed",
                      description="tau at which one forward scan ends",
                      getter=lambda: self.tau_end)

    def _build(self) -> None:
        pattern = self.scan_pattern()
        self._reference = pattern.reference
        self._line_index = pattern.line_index
        self.tau_end = pattern.tau_end
        self._tau_stop = pattern.tau_end_of(self.value("scans"))
        self._set_tau(self.tau)

    def _set_tau(self, tau: float) -> None:
        # The outputs are computed here, once per set, so that reading them is a getattr.
        self.tau = tau
        self.r_x, self.r_y = self._reference(tau)
        self.line = self._line_index(tau) if tau >= 0.0 else -1
        self.scan_done = tau >= self._tau_stop

    def configure(self) -> None:
        self._build()

    def do_step(self, current_time: float, step_size: float) -> bool:
        return True

    def _get_fmu_state(self) -> Any:
        return self.tau

    def _set_fmu_state(self, state: Any) -> None:
        self._set_tau(state)
