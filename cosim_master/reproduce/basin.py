"""Figure robust_basin: where each adaptation law of the ES adapter converges (issue 13).

This module's one job is the comparison of the paper's law with ``law = "robust"``:

- the *basin*: the adapter FMU (native where built) driven by the synthetic plant
  ``e_z = c eps sin(omega_l tau)``, whose line metric is ``c`` times the rate at the
  line's largest ``|sin|`` (optimum ``eps* = e_z*/c`` without the dither), over a grid of
  slopes ``c`` and starts ``eps_hat(0) = f eps*``, with the Scenario One tuning; ``tau``
  advances uniformly (``h = dtau/eps``), so that a start far below the optimum costs no
  more wall time than one above it. A cell *settles after K dither periods* when every
  whole dither period from the K-th on has its mean ``L_e`` within 2 % of ``e_z*`` and
  ``eps_hat`` off its limits (:func:`~cosim_master.reproduce.metrics.settled_after`);
- Scenario One at ``N = 20`` from ``eps_hat(0) = 0.005`` with both laws (the scans of the
  family ``basin_s1``), against the paper's ``eps*(N, tau)``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from es_controller_fmu.extremum_seeking import ExtremumSeekingParams, scenario_one_es_params

from . import metrics, theory
from .plan import ReproduceConfig
from .plotting import COLOURS, new_figure, save
from .results import FigureResult
from .runset import MissingRun, RunSet
from .sim1 import CONVERGED, steady_start

__all__ = ["SETTLED", "SyntheticRun", "adapter_fmu", "basin_grid", "basin_params",
           "robust_basin", "synthetic_scan"]

SETTLED = 0.02  # |mean L_e / e_z* - 1| of every later dither period
MOST_PERIODS = 30  # the bound on the robust law's settling time
LAWS = ("paper", "robust")
_DTAU = 1e-4  # tau per step of the synthetic scans: 100 samples per line
_OMEGA_L = 2.0 * math.pi / theory.LINE_PERIOD


@dataclass(frozen=True)
class SyntheticRun:
    """The outputs of an adapter FMU before each step of a synthetic scan."""

    tau: np.ndarray
    eps_hat: np.ndarray
    L_e: np.ndarray
    limit_active: np.ndarray
    dither_period: float


def basin_params(law: str, c: float, factor: float, **overrides: object
                 ) -> ExtremumSeekingParams:
    """Scenario One's tuning, ``eps_hat(0) = factor e_z*/c``, a safe range for 0.25-4 eps*.

    ``eps_min = 5e-4`` and ``eps_max = 0.25`` hold every start of the grid inside
    ``[eps_min + a, eps_max - a]`` (the synthetic plant has no XY loop to destabilise).
    """
    return scenario_one_es_params(law=law, eps_hat0=factor * theory.E_Z_STAR / c,
                                  eps_min=5e-4, eps_max=0.25, **overrides)


def synthetic_scan(fmu: str | Path, params: ExtremumSeekingParams, c: float, periods: float,
                   *, noise: float = 0.0, seed: int = 0, dtau: float = _DTAU) -> SyntheticRun:
    """Drive an adapter FMU with ``e_z = c eps sin(omega_l tau)`` (+ sensor noise).

    Parameters
    ----------
    fmu : str or Path
        ``ExtremumSeekingAdapterNative.fmu`` or ``ExtremumSeekingAdapterFmu.fmu``.
    params : ExtremumSeekingParams
        Its parameters (set in initialisation mode).
    c : float
        Slope of the line error (nm per unit ``eps``).
    periods : float
        Length of the scan in dither periods of ``tau``.
    noise : float, optional
        RMS of white sensor noise added to ``e_z`` (nm).
    seed : int, optional
        Of the noise.
    dtau : float, optional
        ``tau`` per step (each step lasts ``dtau / eps``).

    Returns
    -------
    SyntheticRun
    """
    import fmpy
    from fmpy.fmi2 import FMU2Slave

    from fmus.scenarios import adapter_parameters

    md = fmpy.read_model_description(str(fmu))
    refs = {v.name: v for v in md.modelVariables}
    slave = FMU2Slave(guid=md.guid, unzipDirectory=fmpy.extract(str(fmu)),
                      modelIdentifier=md.coSimulation.modelIdentifier, instanceName="basin")
    n = round(periods * params.dither_period / dtau)
    rng = np.random.default_rng(seed)
    sensor = noise * rng.standard_normal(n) if noise > 0.0 else np.zeros(n)
    rows = np.empty((n, 4))
    limit = np.empty(n, bool)
    try:
        slave.instantiate()
        slave.setupExperiment(startTime=0.0)
        slave.enterInitializationMode()
        for name, value in adapter_parameters(params).items():
            vr = [refs[name].valueReference]
            if isinstance(value, str):
                slave.setString(vr, [value])
            else:
                slave.setReal(vr, [float(value)])
        slave.exitInitializationMode()
        outputs = [refs[name].valueReference for name in ("eps", "tau", "eps_hat", "L_e")]
        flag, e_z = [refs["limit_active"].valueReference], [refs["e_z"].valueReference]
        t = 0.0
        for k in range(n):
            eps, tau, eps_hat, L_e = slave.getReal(outputs)
            rows[k] = (tau, eps_hat, L_e, eps)
            limit[k] = bool(slave.getBoolean(flag)[0])
            slave.setReal(e_z, [c * eps * math.sin(_OMEGA_L * tau) + sensor[k]])
            h = dtau / eps
            slave.doStep(currentCommunicationPoint=t, communicationStepSize=h)
            t += h
        slave.terminate()
    finally:
        slave.freeInstance()
    return SyntheticRun(rows[:, 0].copy(), rows[:, 1].copy(), rows[:, 2].copy(), limit,
                        params.dither_period)


def settled(run: SyntheticRun) -> float:
    """Dither periods after which the run stays settled (NaN: it does not)."""
    return metrics.settled_after(run.tau, run.L_e, run.dither_period, theory.E_Z_STAR,
                                 SETTLED, run.limit_active)


def basin_grid(fmu: str | Path, law: str, slopes: tuple[float, ...],
               factors: tuple[float, ...], periods: float) -> np.ndarray:
    """Settling periods (NaN: not settled) by slope (rows) and start factor (columns)."""
    out = np.empty((len(slopes), len(factors)))
    for i, c in enumerate(slopes):
        for j, factor in enumerate(factors):
            out[i, j] = settled(synthetic_scan(fmu, basin_params(law, c, factor), c, periods))
    return out


def adapter_fmu(build_dir: str | Path) -> Path:
    """The ES adapter FMU of a build: native where it was built, else the pythonfmu one."""
    build = Path(build_dir)
    native = build / "ExtremumSeekingAdapterNative.fmu"
    return native if native.exists() else build / "ExtremumSeekingAdapterFmu.fmu"


def _draw_grid(ax, grid: np.ndarray, slopes: tuple[float, ...], factors: tuple[float, ...],
               periods: float, title: str) -> object:
    shown = np.where(np.isfinite(grid), grid, np.nan)
    artist = ax.imshow(shown, origin="lower", cmap="viridis_r", vmin=0.0, vmax=periods,
                       aspect="auto")
    ax.set_facecolor("0.85")  # not settled: no colour
    for i in range(len(slopes)):
        for j in range(len(factors)):
            value = grid[i, j]
            ax.text(j, i, f"{value:.0f}" if np.isfinite(value) else "no", ha="center",
                    va="center", fontsize="small",
                    color="white" if np.isfinite(value) and value < 0.4 * periods else "k")
    ax.set_xticks(range(len(factors)), [f"{f:g}" for f in factors])
    ax.set_yticks(range(len(slopes)), [f"{c:g}" for c in slopes])
    ax.set_xlabel(r"start $\hat\epsilon(0)/\epsilon^*$")
    ax.set_ylabel("slope c of the line error (nm)")
    ax.set_title(title, fontsize="medium")
    return artist


def robust_basin(runs: RunSet, config: ReproduceConfig, out: Path) -> FigureResult:
    """Both laws over the slope-start grid, and Scenario One at N = 20 from a far start.

    Parameters
    ----------
    runs : RunSet
        The finished runs of the reproduction (family ``basin_s1``).
    config : ReproduceConfig
        The grid, its length and the Scenario One settings.
    out : Path
        Where the PNG goes.

    Returns
    -------
    FigureResult

    Raises
    ------
    MissingRun
        A Scenario One run of the figure did not finish.
    """
    members = {str(m.value("adapter.law")): m for m in runs.members("basin_s1")}
    if set(members) != set(LAWS):
        raise MissingRun(f"robust_basin: Scenario One runs of both laws needed, have "
                         f"{sorted(members)}")
    scans = {law: runs.load(members[law]) for law in LAWS}
    fmu = adapter_fmu(Path(members["robust"].point.ssp).parent)
    slopes, factors, periods = config.basin_slopes, config.basin_factors, config.basin_periods
    grids = {law: basin_grid(fmu, law, slopes, factors, periods) for law in LAWS}
    result = FigureResult("robust_basin", "where the paper's and the robust law converge: "
                          f"{len(slopes)} x {len(factors)} synthetic plants, and Scenario One "
                          f"at N = {config.basin_lines} from eps_hat(0) = {config.basin_start:g}")
    fig = new_figure(11.0, 8.5)
    top, bottom = fig.subfigures(2, 1, height_ratios=(1.0, 1.1))
    axes = top.subplots(1, 2, sharey=True)
    for ax, law in zip(axes, LAWS, strict=True):
        artist = _draw_grid(ax, grids[law], slopes, factors, periods,
                            f"law = {law}: dither periods to settle")
    top.colorbar(artist, ax=list(axes), label=f"dither periods to settle (grey: not in "
                 f"{periods:g})", shrink=0.9)
    top.suptitle(f"synthetic plants e_z = c eps sin(omega_l tau): settled when every later "
                 f"dither period's mean L_e is within {SETTLED:.0%} of e_z*",
                 fontsize="medium")
    rate_ax, error_ax = bottom.subplots(1, 2)
    n = config.basin_lines
    tau_end = theory.tau_end("raster", n)
    grid_tau = np.linspace(0.0, tau_end, 400)
    rate_ax.plot(grid_tau, theory.eps_star(n, grid_tau, config.e_z_star), "k--", lw=1.2,
                 label=r"$\epsilon^*(N,\tau)$ (paper)")
    scenario = {}
    for i, law in enumerate(LAWS):
        run = scans[law]
        tau = run.tau
        colour = COLOURS[i]
        rate_ax.plot(tau, run["eps_hat"], color=colour, lw=1.0, label=f"law = {law}")
        error_ax.plot(tau, run["L_e"], color=colour, lw=0.7, label=f"law = {law}")
        half = run.window(tau_end / 2.0, tau_end)
        star = theory.eps_star(n, tau, config.e_z_star)
        scenario[law] = {
            "second_half_mean_abs_deviation": float(np.mean(np.abs(run["eps_hat"][half]
                                                                   / star[half] - 1.0))),
            "L_e_second_half_mean": float(np.mean(run["L_e"][half])),
            "L_e_second_half_std": float(np.std(run["L_e"][half])),
            "duration_s": run.duration,
        }
    for ax in (rate_ax, error_ax):
        ax.axvline(steady_start(scans["robust"]), color="0.5", lw=0.8, ls=":")
        ax.axvspan(tau_end / 2.0, tau_end, color="0.93", zorder=0)
        ax.grid(alpha=0.3)
        ax.set_xlabel(r"scan progress $\tau$ (s)")
        ax.legend(fontsize="small")
    error_ax.axhline(config.e_z_star, color="k", lw=0.8, ls="--")
    error_ax.set_ylim(0.0, 3.0 * config.e_z_star)
    rate_ax.set_ylabel(r"$\hat\epsilon$ (–)")
    error_ax.set_ylabel(r"$L_e$ (nm)")
    rate_ax.set_title(f"Scenario One, N = {n}, from eps_hat(0) = {config.basin_start:g}",
                      fontsize="medium")
    error_ax.set_title("line error (the second half shaded)", fontsize="medium")
    result.files.append(save(fig, out / "robust_basin.png"))

    cells = len(slopes) * len(factors)
    robust, paper = grids["robust"], grids["paper"]
    worst = float(np.max(robust)) if np.all(np.isfinite(robust)) else float("nan")
    result.numbers.update({
        "slopes_nm": list(slopes), "start_factors": list(factors), "periods": periods,
        "settling_periods": {law: grids[law].tolist() for law in LAWS},
        "scenario_one": scenario,
    })
    result.claim(
        "The robust law settles from every start in 0.25-4 x eps* on every slope c "
        f"in {min(slopes):g}-{max(slopes):g} nm",
        f"robust: {int(np.isfinite(robust).sum())} of {cells} cells settle, the slowest "
        f"after {worst:.0f} dither periods; paper: {int(np.isfinite(paper).sum())} of {cells}",
        bool(np.all(np.isfinite(robust)) and worst <= MOST_PERIODS),
        f"every cell settles (mean L_e of each later dither period within {SETTLED:.0%} of "
        f"e_z*, eps_hat off its limits) within {MOST_PERIODS} dither periods")
    listing = {law: scenario[law] for law in LAWS}
    result.claim(
        f"Scenario One at N = {n} from eps_hat(0) = {config.basin_start:g}: the robust law "
        "converges where the paper's does not",
        "second half: mean |eps_hat/eps* - 1| = "
        + ", ".join(f"{law} {100 * v['second_half_mean_abs_deviation']:.1f} %"
                    for law, v in listing.items())
        + "; L_e = " + ", ".join(f"{law} {v['L_e_second_half_mean']:.2f} ± "
                                 f"{v['L_e_second_half_std']:.2f} nm"
                                 for law, v in listing.items()),
        listing["robust"]["second_half_mean_abs_deviation"] < CONVERGED,
        f"the robust law's mean |eps_hat/eps* - 1| over the second half below {CONVERGED:.0%}")
    result.tables.append(_grid_table(grids, slopes, factors, periods))
    result.notes.append(
        f"Synthetic plant e_z = c eps sin(omega_l tau), the adapter FMU {fmu.name}, Scenario "
        f"One's tuning (a = 0.001, omega = 210, delta = 2), eps in [5e-4, 0.25], "
        f"{periods:g} dither periods of tau per cell, tau advancing {_DTAU:g} per step.")
    return result


def _grid_table(grids: dict[str, np.ndarray], slopes: tuple[float, ...],
                factors: tuple[float, ...], periods: float) -> tuple[list[str], list[list[str]]]:
    """Settling periods of both laws: one row per slope, ``paper / robust`` per start."""
    header = ["c (nm)", *(f"eps_hat(0) = {f:g} eps*: paper / robust" for f in factors)]
    rows = []
    for i, c in enumerate(slopes):
        cells = []
        for j in range(len(factors)):
            pair = [grids[law][i, j] for law in LAWS]
            cells.append(" / ".join(f"{v:.0f}" if np.isfinite(v) else f"> {periods:g}"
                                    for v in pair))
        rows.append([f"{c:g}", *cells])
    return header, rows
