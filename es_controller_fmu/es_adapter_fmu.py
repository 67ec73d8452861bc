"""FMU script: the extremum-seeking scan-rate adapter (Wang et al., Section III).

Build with ``fmus.fmu_builder.build_fmu(path_to_this_file, out_dir, handle_state=True)``.
The variables are described in :mod:`es_controller_fmu.adapter_fmu_base`; the law in
:mod:`es_controller_fmu.extremum_seeking`.
"""

from __future__ import annotations

from es_controller_fmu.adapter_fmu_base import AdapterFmuBase
from es_controller_fmu.extremum_seeking import ExtremumSeekingAdapter, ExtremumSeekingParams

__all__ = ["ExtremumSeekingAdapterFmu"]


class ExtremumSeekingAdapterFmu(AdapterFmuBase):
    """Extremum-seeking scan-rate adapter as an FMI 2.0 co-simulation slave."""

    description = ("Extremum-seeking scan-rate adapter for adaptive AFM scans "
                   "(Wang et al., Section III; law = robust: a Gauss-Newton step): eps, tau "
                   "from e_z")
    adapter_type = ExtremumSeekingAdapter
    params_type = ExtremumSeekingParams
