"""The run plan of ``cosim reproduce``: which scans each figure needs, full or quick.

This module's one job is to turn a :class:`ReproduceConfig` and a list of figures into
sweep points (:class:`~cosim_master.sweep.points.Point`), grouped in *families* (the
runs of one study, e.g. "Scenario One from three initial values"), each family an
ordinary :class:`~cosim_master.sweep.spec.SweepSpec`. Two families depend on a result:
the fixed-rate scans of the same duration as an adaptive one (``eps_fixed = tau_end /
duration``, the paper's rule); :meth:`Plan.follow_up` makes them once the adaptive scan
has finished, so the cluster never waits for a whole stage.

Every point states ``n_lines`` and, for the adapters that move ``eps``, ``eps_max =
0.9 eps_bar`` (rounded down to 3 digits) with ``eps_bar`` the sampled-data XY stability
limit of that pattern, ``N`` and step (:func:`plant_models.stability.xy_stability_limit`):
the raster's limit scales with ``N``, and a loop above it diverges.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from functools import cache
from pathlib import Path

from cosim_master.sweep.executor import FollowUpError
from cosim_master.sweep.points import Point, expand
from cosim_master.sweep.spec import RunSettings, SweepSpec
from cosim_master.sweep.task import PointResult

from . import theory

__all__ = [
    "FIGURES",
    "FIGURE_FAMILIES",
    "Family",
    "Plan",
    "ReproduceConfig",
    "eps_max_for",
    "make_plan",
]

FIGURES = ("sim1_1", "sim1_2", "sim1_4", "sim3_1", "sim3_2", "sim2_1", "sim2_2", "sim2_4",
           "robust_basin")

# Which families each figure reads (sim2_1 overlays the optimum seen by the fixed scan).
FIGURE_FAMILIES: Mapping[str, tuple[str, ...]] = {
    "sim1_1": ("s1_start",),
    "sim1_2": ("s1_lines",),
    "sim1_4": ("s1_start", "s1_fixed"),
    "sim3_1": ("raster_es", "raster_ren"),
    "sim3_2": ("raster_es", "raster_ren", "raster_fixed"),
    "sim2_1": ("s2_start", "s2_fixed"),
    "sim2_2": ("s2_lines",),
    "sim2_4": ("s2_start", "s2_fixed"),
    "robust_basin": ("basin_s1",),  # and synthetic scans, run by the figure itself
}

EPS_MAX_FRACTION = 0.9
STEP = 1e-4  # s: the scenarios' communication step (10 kHz, the paper's rate)


@dataclass(frozen=True)
class ReproduceConfig:
    """What the reproduction runs (the paper's settings, or the quick variant).

    Attributes
    ----------
    name : {"full", "quick"}
    n_one : int
        ``N`` of Scenario One (sim1_1, sim1_4).
    starts_one : tuple of float
        Initial ``eps_hat(0)`` of sim1_1; ``nominal_start`` is the one sim1_4 uses.
    lines_one : tuple of int
        The ``N`` of sim1_2 (two scans each, from ``nominal_start``).
    n_raster : int
        ``N`` of the triangular-raster comparison (sim3_1, sim3_2).
    e_z_stars : tuple of float
        Set points of the ES points of sim3_2 (nm); ``e_z_star`` is sim3_1's.
    xdot_stars : tuple of float
        Desired speeds of the Ren points of sim3_2 (um/s); ``xdot_star`` is sim3_1's.
    raster_fixed_rates : tuple of float
        ``eps`` of the fixed-rate points of sim3_2.
    n_two : int
        ``N`` of Scenario Two (sim2_1, sim2_4).
    starts_two : tuple of float
        Initial values of sim2_1; ``nominal_start`` is sim2_4's adaptive scan.
    lines_two : tuple of int
        The ``N`` of sim2_2.
    nominal_start : float
        The scenarios' own ``eps_hat(0)``.
    e_z_star : float
        The paper's set point (nm).
    xdot_star : float
        The paper's Ren speed (um/s).
    record_every : int
        Recording decimation of every run.
    basin_slopes : tuple of float
        Slopes ``c`` (nm) of the synthetic plants of robust_basin.
    basin_factors : tuple of float
        Its starts, ``eps_hat(0) / eps*``.
    basin_periods : float
        Length of each synthetic scan, in dither periods.
    basin_lines : int
        ``N`` of its Scenario One scans (both laws).
    basin_start : float
        Their ``eps_hat(0)``.
    """

    name: str = "full"
    n_one: int = 100
    starts_one: tuple[float, ...] = (0.01, 0.02, 0.04)
    lines_one: tuple[int, ...] = (50, 100, 200)
    n_raster: int = 100
    e_z_stars: tuple[float, ...] = (2.0, 3.0, 4.0, 5.0, 6.0)
    xdot_stars: tuple[float, ...] = (7.5, 10.0, 15.0, 20.0, 30.0)
    raster_fixed_rates: tuple[float, ...] = (0.01, 0.0125, 0.016, 0.02, 0.025, 0.032)
    n_two: int = 100
    starts_two: tuple[float, ...] = (0.01, 0.02, 0.04)
    lines_two: tuple[int, ...] = (50, 100, 200)
    nominal_start: float = 0.02
    e_z_star: float = theory.E_Z_STAR
    xdot_star: float = 10.0
    record_every: int = 10
    basin_slopes: tuple[float, ...] = (75.0, 106.0, 150.0, 212.0, 300.0, 424.0, 600.0)
    basin_factors: tuple[float, ...] = (0.25, 0.5, 1.0, 2.0, 4.0)
    basin_periods: float = 60.0
    basin_lines: int = 20
    basin_start: float = 0.005

    @classmethod
    def full(cls) -> ReproduceConfig:
        """The paper's settings (N = 100; sim1_2 and sim2_2 at N = 50, 100, 200)."""
        return cls()

    @classmethod
    def quick(cls) -> ReproduceConfig:
        """A reduced run that CI affords (about 10 minutes on 2 cores).

        Scenario One keeps ``N = 60``: at 50 lines and fewer the extremum seeking, from
        ``eps_hat(0) = 0.01``, falls into a limit cycle between ``eps_min`` and
        ``eps_max`` (the time-scale separation the paper's theorem needs is lost). The
        raster comparison runs at ``N = 20`` from the nominal start. Scenario Two runs at
        ``N = 50`` and its two-scan study at 50, 75 and 100 lines: its optimiser moves
        slowly in ``tau`` (``delta = 0.5``), and with fewer lines the outward scan ends
        before it has adapted to the edge.
        """
        return cls(name="quick", n_one=60, lines_one=(20, 30, 40), n_raster=20,
                   e_z_stars=(3.0, 4.0, 5.0), xdot_stars=(10.0, 20.0, 40.0),
                   raster_fixed_rates=(0.012, 0.018, 0.027), n_two=50,
                   lines_two=(50, 75, 100), basin_slopes=(75.0, 212.0, 600.0),
                   basin_factors=(0.25, 1.0, 4.0), basin_periods=40.0)

    def check_starts(self) -> None:
        """Refuse initial values above the ``eps_max`` of their runs."""
        for starts, pattern, n in ((self.starts_one, "raster", self.n_one),
                                   (self.starts_two, "spiral", self.n_two)):
            limit = eps_max_for(pattern, n)
            if self.nominal_start not in starts:
                raise ValueError(f"{self.name}: the nominal eps_hat(0) = "
                                 f"{self.nominal_start} must be one of {starts}")
            for start in starts:
                if not 0 < start < limit:
                    raise ValueError(f"{self.name}: eps_hat(0) = {start} is not in (0, "
                                     f"eps_max = {limit}) of the {pattern} at N = {n}")


@dataclass(frozen=True)
class Family:
    """The runs of one study: a sweep spec and the figures that read it."""

    name: str
    spec: SweepSpec
    figures: tuple[str, ...]


@dataclass
class Plan:
    """The points of a reproduction and how to find each one again.

    Attributes
    ----------
    config : ReproduceConfig
    build_dir : Path
        Where the SSPs are.
    figures : tuple of str
    families : dict of str to Family
        The families known before anything runs.
    points : list of Point
        Their points (labels ``<family>:<value>``, meta ``family`` and ``cost``).
    """

    config: ReproduceConfig
    build_dir: Path
    figures: tuple[str, ...]
    families: dict[str, Family] = field(default_factory=dict)
    points: list[Point] = field(default_factory=list)

    def needs(self, family: str) -> bool:
        """Whether any chosen figure reads ``family``."""
        return any(family in FIGURE_FAMILIES[f] for f in self.figures)

    def follow_up(self, point: Point, result: PointResult) -> list[Point]:
        """The fixed-rate scan of the same duration as a finished nominal adaptive scan.

        Raises
        ------
        FollowUpError
            The adaptive scan gives no usable duration, or its rate is unsafe; the
            executor records it as a failed run of the fixed-rate family.
        """
        family = point.meta.get("family")
        nominal = dict(point.values).get("adapter.eps_hat0") == self.config.nominal_start
        if not result.ok or not nominal or result.summary is None:
            return []
        if family == "s1_start" and self.needs("s1_fixed"):
            return [self._equal_duration(point, result, "s1_fixed", "scenario1_fixed",
                                         "raster", self.config.n_one)]
        if family == "s2_start" and self.needs("s2_fixed"):
            return [self._equal_duration(point, result, "s2_fixed", "scenario2_fixed",
                                         "spiral", self.config.n_two)]
        return []

    def _equal_duration(self, point: Point, result: PointResult, family: str, ssp: str,
                        pattern: str, n: int) -> Point:
        summary = result.summary or {}
        why = f"{family}: no fixed-rate scan of equal duration to {point.label}"
        run = summary.get("run")
        duration = summary.get("scan_duration_s")
        tau_end = run.get("tau_end") if isinstance(run, Mapping) else None
        if summary.get("scan_complete") is not True:
            raise FollowUpError(f"{why}: its scan did not complete ({result.reason})",
                                {"family": family})
        if not (_positive(duration) and _positive(tau_end)):
            raise FollowUpError(f"{why}: its summary lacks a positive scan_duration_s and "
                                f"run.tau_end (got {duration!r}, {tau_end!r})",
                                {"family": family})
        # 6 digits: the same adaptive result always gives the same point (and key).
        eps = float(f"{float(tau_end) / float(duration):.6g}")
        tau_end = float(tau_end)
        bar = _eps_bar(pattern, n)
        if not eps < bar:
            raise FollowUpError(f"{why}: eps_fixed = {eps} is at or above eps_bar = {bar}",
                                {"family": family})
        spec = SweepSpec(name=family, ssp=scenario_file(self.build_dir, ssp),
                         overrides=(("n_lines", n),),
                         parameters=(("adapter.eps_fixed", (eps,)),),
                         run=_settings(self.config, images=True,
                                       stop_time=_fixed_stop_time(tau_end, eps)),
                         source=f"reproduce {family}")
        (made,) = _points(spec, family, cost=tau_end / eps)
        return made


def scenario_file(build_dir: Path, name: str) -> Path:
    """The scenario file ``name``: the native C FMUs where the build made them.

    ``<name>_native.ssp`` agrees with the pythonfmu ``<name>.ssp`` to 1e-11 in half the
    time; without a C compiler only the latter exists.
    """
    native = Path(build_dir) / f"{name}_native.ssp"
    return native if native.exists() else Path(build_dir) / f"{name}.ssp"


def eps_max_for(pattern: str, n_lines: int) -> float:
    """``0.9 eps_bar`` of ``pattern`` with ``N`` lines at the scenarios' step, 3 digits down."""
    value = EPS_MAX_FRACTION * _eps_bar(pattern, n_lines)
    scale = 10.0 ** (2 - math.floor(math.log10(value)))
    return math.floor(value * scale) / scale


@cache
def _eps_bar(pattern: str, n_lines: int) -> float:
    from plant_models.scan_patterns import SinusoidalRaster, Spiral, TriangularRaster
    from plant_models.stability import xy_stability_limit

    cls = {"raster": SinusoidalRaster, "triangular_raster": TriangularRaster,
           "spiral": Spiral}[pattern]
    return float(xy_stability_limit(cls(n_lines=n_lines), h=STEP).eps_bar)


def make_plan(config: ReproduceConfig, build_dir: str | Path,
              figures: Sequence[str] = FIGURES) -> Plan:
    """The families and points the chosen figures need.

    Parameters
    ----------
    config : ReproduceConfig
    build_dir : str or Path
        Folder holding the scenarios of ``fmus.build`` (``scenario1.ssp``, ...).
    figures : sequence of str, optional
        A subset of :data:`FIGURES`.

    Raises
    ------
    ValueError
        An unknown figure, or an initial value outside the safe range.
    """
    unknown = [f for f in figures if f not in FIGURES]
    if unknown:
        raise ValueError(f"unknown figure(s) {unknown}; expected some of {list(FIGURES)}")
    config.check_starts()
    build = Path(build_dir)
    plan = Plan(config=config, build_dir=build,
                figures=tuple(f for f in FIGURES if f in figures))
    c = config
    one, two = scenario_file(build, "scenario1"), scenario_file(build, "scenario2")
    specs: dict[str, tuple[SweepSpec, float]] = {
        # (spec, rough eps of its scans, for the cost estimate that orders the queue)
        "s1_start": (SweepSpec(
            "s1_start", one, _adaptive_base(c.n_one, "raster"),
            (("adapter.eps_hat0", c.starts_one),), run=_settings(c, images=True)), 0.015),
        "s1_lines": (SweepSpec(
            "s1_lines", one, (("adapter.eps_hat0", c.nominal_start),),
            (("n_lines", c.lines_one),
             ("adapter.eps_max", tuple(eps_max_for("raster", n) for n in c.lines_one))),
            mode="list", run=_settings(c, scans=2)), 0.015),
        # eps* is proportional to e_z* (Sec. IV-A), so each set point starts at the same
        # fraction of its optimum as the nominal one: a start far below the optimum sends
        # the adapter through a limit cycle between eps_min and eps_max first, and its
        # duration would measure that transient rather than the trade-off.
        "raster_es": (SweepSpec(
            "raster_es", scenario_file(build, "raster_es"),
            _adaptive_base(c.n_raster, "triangular_raster"),
            (("adapter.e_z_star", _with(c.e_z_stars, c.e_z_star)),
             ("adapter.eps_hat0", tuple(round(c.nominal_start * v / c.e_z_star, 6)
                                        for v in _with(c.e_z_stars, c.e_z_star)))),
            mode="list", run=_settings(c)), 0.02),
        "raster_ren": (SweepSpec(
            "raster_ren", scenario_file(build, "raster_ren"),
            _adaptive_base(c.n_raster, "triangular_raster"),
            (("adapter.xdot_star", _with(c.xdot_stars, c.xdot_star)),), run=_settings(c)),
            0.01),
        "raster_fixed": (SweepSpec(
            "raster_fixed", scenario_file(build, "raster_fixed"), (("n_lines", c.n_raster),),
            (("adapter.eps_fixed", c.raster_fixed_rates),),
            run=_settings(c, stop_time=_fixed_stop_time(
                theory.tau_end("triangular_raster", c.n_raster),
                min(c.raster_fixed_rates)))), 0.02),
        "s2_start": (SweepSpec(
            "s2_start", two, _adaptive_base(c.n_two, "spiral"),
            (("adapter.eps_hat0", _with(c.starts_two, c.nominal_start)),),
            run=_settings(c, images=True)), 0.025),
        "s2_lines": (SweepSpec(
            "s2_lines", two, (("adapter.eps_hat0", c.nominal_start),),
            (("n_lines", c.lines_two),
             ("adapter.eps_max", tuple(eps_max_for("spiral", n) for n in c.lines_two))),
            mode="list", run=_settings(c, scans=2)), 0.025),
        # Far below the optimum at small N: where the paper's law cycles between its limits.
        "basin_s1": (SweepSpec(
            "basin_s1", one, (*_adaptive_base(c.basin_lines, "raster"),
                              ("adapter.eps_hat0", c.basin_start)),
            (("adapter.law", ("paper", "robust")),), run=_settings(c)), 0.01),
    }
    for name, (spec, eps_guess) in specs.items():
        if not plan.needs(name):
            continue
        spec = SweepSpec(name=spec.name, ssp=spec.ssp, overrides=spec.overrides,
                         parameters=spec.parameters, mode=spec.mode, run=spec.run,
                         source=f"reproduce {name}")
        plan.families[name] = Family(name, spec, tuple(
            f for f in plan.figures if name in FIGURE_FAMILIES[f]))
        for point in _points(spec, name, cost=None, eps_guess=eps_guess):
            plan.points.append(point)
    # Longest scans first: the queue then ends with short ones, which balance the workers.
    plan.points.sort(key=lambda p: -p.meta["cost"])
    return plan


# -- helpers ---------------------------------------------------------------------------------
def _settings(config: ReproduceConfig, scans: int = 1, images: bool = False,
              stop_time: float | None = None) -> RunSettings:
    return RunSettings(scans=scans, stop_time=stop_time, record_every=config.record_every,
                       timeseries=True, images=images)


def _positive(value: object) -> bool:
    """A finite number above 0 (not a bool, not None)."""
    return isinstance(value, int | float) and not isinstance(value, bool) and \
        math.isfinite(value) and value > 0


def _fixed_stop_time(tau_end: float, eps: float) -> float:
    """A stop time that cannot cut a fixed-rate scan short.

    The master also stops at the SSP's stop time, and the fixed-rate SSPs bound it from
    their own ``eps_fixed``: a slower override would be cut off before the scan ends.
    """
    return float(math.ceil(1.2 * tau_end / eps))


def _adaptive_base(n_lines: int, pattern: str) -> tuple[tuple[str, float | int], ...]:
    return (("n_lines", n_lines), ("adapter.eps_max", eps_max_for(pattern, n_lines)))


def _with(values: tuple[float, ...], nominal: float) -> tuple[float, ...]:
    """``values`` with ``nominal`` added (sorted), so the nominal run is one of the sweep."""
    return tuple(sorted({*values, nominal}))


def _points(spec: SweepSpec, family: str, *, cost: float | None,
            eps_guess: float = 0.02) -> list[Point]:
    out = []
    for point in expand(spec):
        values = dict(point.values)
        overrides = dict(point.overrides)
        n = int(overrides.get("n_lines", 100))
        pattern = "spiral" if family.startswith("s2") else "raster"
        tau = theory.tau_end(pattern, n) * spec.run.scans
        eps = _eps_guess(values, eps_guess)
        label = family + ":" + ",".join(f"{k.rpartition('.')[2]}={v}"
                                        for k, v in point.values)
        out.append(Point(ssp=point.ssp, overrides=point.overrides, run=point.run,
                         values=point.values, label=label,
                         meta={"family": family,
                               "cost": cost if cost is not None else tau / eps}))
    return out


def _eps_guess(values: Mapping[str, object], default: float) -> float:
    """A rough mean ``eps`` of a run, for ordering the queue (longest scans first)."""
    if "adapter.eps_fixed" in values:
        return float(values["adapter.eps_fixed"])  # type: ignore[arg-type]
    if "adapter.xdot_star" in values:  # Ren: about 0.7 xdot* over the 800 um/s at eps = 1
        return 0.7 * float(values["adapter.xdot_star"]) / 800.0  # type: ignore[arg-type]
    if "adapter.e_z_star" in values:  # ES: eps* is proportional to the set point
        return default * float(values["adapter.e_z_star"]) / theory.E_Z_STAR  # type: ignore[arg-type]
    return default
