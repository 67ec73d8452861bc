"""Physics and classical control of the adaptive AFM scan (plain numpy/scipy, no FMI).

Actuator models (:mod:`~plant_models.actuators`), LTI plumbing
(:mod:`~plant_models.lti`), the XY and Z controllers
(:mod:`~plant_models.controllers`), scan patterns
(:mod:`~plant_models.scan_patterns`) and the internal models their references need
(:mod:`~plant_models.internal_models`), sample topographies
(:mod:`~plant_models.samples`), closed-loop stability
(:mod:`~plant_models.stability`) and the physical scenes of the paper's scenarios
(:mod:`~plant_models.scenes`).
"""

from plant_models.actuators import (
    COEFFICIENT_SETS,
    UnstableModelError,
    UnstableModelWarning,
    actuator_from_tf,
    check_stable,
    reflect_unstable_poles,
    x_actuator,
    y_actuator,
    z_actuator,
)
from plant_models.controllers import (
    IntegralController,
    InternalModelController,
    xy_controllers,
)
from plant_models.internal_models import InternalModel
from plant_models.lti import DiscreteStateSpace, ModelDefinitionError, StateSpace, tf_to_ss
from plant_models.samples import (
    BentPlane,
    HeightMap,
    HeightMapError,
    HeightMapFileError,
    Sample,
    SigmoidGrating,
    sample_from_spec,
)
from plant_models.scan_patterns import (
    PATTERNS,
    Cycloid,
    Lissajous,
    ScanPattern,
    SinusoidalRaster,
    Spiral,
    TriangularRaster,
    pattern_from_spec,
    tri,
)
from plant_models.scenes import (
    ActuatorOptions,
    Scene,
    raster_comparison,
    scenario_one,
    scenario_two,
)
from plant_models.stability import (
    ClosedLoopUnstableError,
    EpsRangeError,
    StabilityLimit,
    check_closed_loop,
    check_eps_range,
    closed_loop_poles,
    xy_stability_limit,
    z_sensitivity,
    z_sensitivity_slope,
)

__all__ = [
    "COEFFICIENT_SETS",
    "PATTERNS",
    "ActuatorOptions",
    "BentPlane",
    "ClosedLoopUnstableError",
    "Cycloid",
    "DiscreteStateSpace",
    "EpsRangeError",
    "HeightMap",
    "HeightMapError",
    "HeightMapFileError",
    "IntegralController",
    "InternalModel",
    "InternalModelController",
    "Lissajous",
    "ModelDefinitionError",
    "Sample",
    "ScanPattern",
    "Scene",
    "SigmoidGrating",
    "SinusoidalRaster",
    "Spiral",
    "StabilityLimit",
    "StateSpace",
    "TriangularRaster",
    "UnstableModelError",
    "UnstableModelWarning",
    "actuator_from_tf",
    "check_closed_loop",
    "check_eps_range",
    "check_stable",
    "closed_loop_poles",
    "pattern_from_spec",
    "raster_comparison",
    "reflect_unstable_poles",
    "sample_from_spec",
    "scenario_one",
    "scenario_two",
    "tf_to_ss",
    "tri",
    "x_actuator",
    "xy_controllers",
    "xy_stability_limit",
    "y_actuator",
    "z_actuator",
    "z_sensitivity",
    "z_sensitivity_slope",
]
