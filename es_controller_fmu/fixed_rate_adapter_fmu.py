"""FMU script: the fixed-rate scan-rate adapter (the paper's conventional baseline).

Build with ``fmus.fmu_builder.build_fmu(path_to_this_file, out_dir, handle_state=True)``.
The variables are described in :mod:`es_controller_fmu.adapter_fmu_base`.
"""

from __future__ import annotations

from es_controller_fmu.adapter_fmu_base import AdapterFmuBase
from es_controller_fmu.fixed_rate import FixedRateAdapter, FixedRateParams

__all__ = ["FixedRateAdapterFmu"]


class FixedRateAdapterFmu(AdapterFmuBase):
    """Fixed-rate scan-rate adapter as an FMI 2.0 co-simulation slave."""

    description = "Fixed-rate scan-rate adapter for AFM scans: constant eps, tau = eps t"
    adapter_type = FixedRateAdapter
    params_type = FixedRateParams
