"""FMU wrappers of ``plant_models``, the build of every FMU, and the SSP scenarios.

FMU scripts (one slave class each, bundled with ``plant_models``, ``es_controller_fmu``
and this package): ``afm_plant_fmu``, ``xy_controller_fmu``, ``z_controller_fmu``,
``scan_generator_fmu`` on the shared base ``component_base``. Build and scenarios:
``build`` (``python -m fmus.build``), ``fmu_builder``, ``scenarios`` (what each ``.ssp``
holds), ``ssp_writer`` (how it is written). Third-party runs and costs: ``libcosim_run``
(``python -m fmus.libcosim_run``), ``benchmark`` (``python -m fmus.benchmark``). Native C
builds of the four plant-side wrappers and the ES and fixed-rate adapters, generated from
the same models: ``native``
(``python -m fmus.native.build_native``).
Nothing is imported here: an FMU imports only the modules it needs.
"""
