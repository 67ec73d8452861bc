"""Figures sim1_1, sim1_2 and sim1_4: Scenario One (sinusoidal raster over the bent plane).

This module's one job is the Scenario One studies of Section IV-A: convergence of
``eps_hat`` from three initial values against the paper's ``eps_star(N, tau)``
(sim1_1), the adaptation error over two scans for three ``N`` (sim1_2), and the
adaptive scan against a fixed rate of the same duration (sim1_4). Each function draws
its PNG and judges the paper's claims with :mod:`~cosim_master.reproduce.metrics`.
"""

from __future__ import annotations

from itertools import pairwise
from pathlib import Path

import numpy as np

from . import metrics, theory
from .plan import ReproduceConfig
from .plotting import COLOURS, draw_image, new_figure, save
from .results import FigureResult
from .rundata import RunData
from .runset import MissingRun, RunSet

__all__ = ["sim1_1", "sim1_2", "sim1_4", "steady_start"]

# Thresholds of our verdicts (the paper gives none): stated in results.md.
CONVERGED = 0.05  # |eps_hat / eps_star - 1| in the second half
SAME_TRAJECTORY = 0.02  # (max - min) / mean across starts in the second half
SET_POINT = 0.10  # |mean L_e / e_z* - 1|
EQUAL_DURATION = 0.01  # |T_fixed / T_adaptive - 1|


def steady_start(run: RunData) -> float:
    """``tau`` at which the optimiser of the run's ES adapter switches on (``T_l + 2 pi/omega``).

    Without an ES adapter (fixed rate, Ren) the Scenario One dither frequency (210) is used,
    so that every run of a comparison is judged over the same window.
    """
    omega = run.summary.get("extra", {}).get("adapter.omega", 210.0)
    return theory.optimiser_start(float(omega), run.line_period)


def sim1_1(runs: RunSet, config: ReproduceConfig, out: Path) -> FigureResult:
    """Convergence of ``eps_hat`` from three initial values, with ``eps_star(N, tau)``.

    Parameters
    ----------
    runs : RunSet
        The finished runs of the reproduction.
    config : ReproduceConfig
        The settings they ran with.
    out : Path
        Where the PNG goes.

    Returns
    -------
    FigureResult

    Raises
    ------
    MissingRun
        A run the figure needs did not finish.
    """
    members = runs.members("s1_start")
    data = [(float(m.value("adapter.eps_hat0")), runs.load(m)) for m in members]
    n = config.n_one
    result = FigureResult("sim1_1", f"convergence of the scan rate from {len(data)} initial "
                          f"values, Scenario One, N = {n}")
    if not data:
        raise MissingRun("sim1_1: no Scenario One runs")
    tau_end = theory.tau_end("raster", n)
    fig = new_figure(8.0, 6.0)
    top, bottom = fig.subplots(2, 1, sharex=True, height_ratios=(2, 1))
    grid = np.linspace(0.0, tau_end, 800)
    top.plot(grid, theory.eps_star(n, grid, config.e_z_star), "k--", lw=1.5,
             label=r"$\hat\epsilon^*(N,\tau)$ (paper, Sec. IV-A)")
    second_half = []
    settle = {}
    for i, (start, run) in enumerate(data):
        tau, eps_hat = run.tau, run["eps_hat"]
        star = theory.eps_star(n, tau, config.e_z_star)
        deviation = eps_hat / star - 1.0
        colour = COLOURS[i % len(COLOURS)]
        top.plot(tau, eps_hat, color=colour, lw=1.0,
                 label=rf"$\hat\epsilon(0) = {start:g}$")
        bottom.plot(tau, 100.0 * deviation, color=colour, lw=1.0)
        half = run.window(tau_end / 2.0, tau_end)
        second_half.append(float(np.mean(np.abs(deviation[half]))))
        on = tau >= steady_start(run)
        settle[start] = metrics.settling_tau(tau[on], deviation[on], CONVERGED)
    switch_on = steady_start(data[0][1])
    for ax in (top, bottom):
        ax.axvline(switch_on, color="0.5", lw=0.8, ls=":")
        ax.grid(alpha=0.3)
    top.text(switch_on, top.get_ylim()[1], " optimiser on", va="top", fontsize="small",
             color="0.4")
    top.set_ylabel(r"scan-rate estimate $\hat\epsilon$ (–)")
    top.legend(fontsize="small")
    top.set_title(f"Scenario One, N = {n}: convergence from different initial values",
                  fontsize="medium")
    bottom.set_ylabel(r"$\hat\epsilon/\hat\epsilon^* - 1$ (%)")
    bottom.set_xlabel(r"scan progress $\tau$ (s)")
    bottom.set_ylim(-60, 60)
    result.files.append(save(fig, out / "sim1_1.png"))

    half_grid = np.linspace(tau_end / 2.0, tau_end, 400)
    spread = float(np.max(metrics.relative_spread([(r.tau, r["eps_hat"]) for _, r in data],
                                                  half_grid)))
    nominal = runs.get("s1_start", eps_hat0=config.nominal_start)
    half = nominal.window(tau_end / 2.0, tau_end)
    l_mean = float(np.mean(nominal["L_e"][half]))
    l_std = float(np.std(nominal["L_e"][half]))
    starts = [s for s, _ in data]
    result.numbers.update({
        "starts": starts, "second_half_mean_abs_deviation": second_half,
        "settling_tau_5pct": [settle[s] for s in starts], "second_half_spread": spread,
        "nominal_L_e_second_half_mean": l_mean, "nominal_L_e_second_half_std": l_std,
        "durations_s": [r.duration for _, r in data], "tau_end": tau_end,
    })
    listing = ", ".join(f"{100 * d:.1f} %" for d in second_half)
    settled = ", ".join(f"{t:.3g}" for t in result.numbers["settling_tau_5pct"])
    result.claim(
        "From every initial value, eps_hat converges to the neighbourhood of eps*(N, tau)",
        f"second half: mean |eps_hat/eps* - 1| = {listing} (eps_hat(0) = "
        f"{', '.join(f'{s:g}' for s in starts)}); within 5 % from tau = {settled} s",
        all(d < CONVERGED for d in second_half),
        f"mean |eps_hat/eps* - 1| over the second half below {CONVERGED:.0%} for every start")
    result.claim(
        "All trajectories converge to the same one",
        f"largest spread (max - min)/mean between the {len(data)} trajectories over the "
        f"second half: {100 * spread:.2f} %",
        spread < SAME_TRAJECTORY, f"spread below {SAME_TRAJECTORY:.0%}")
    result.claim(
        f"The maximum line error is kept at e_z* = {config.e_z_star:g} nm",
        f"L_e over the second half = {l_mean:.2f} ± {l_std:.2f} nm (eps_hat(0) = "
        f"{config.nominal_start:g})",
        abs(l_mean / config.e_z_star - 1.0) < SET_POINT,
        f"|mean L_e / e_z* - 1| below {SET_POINT:.0%}")
    return result


def sim1_2(runs: RunSet, config: ReproduceConfig, out: Path) -> FigureResult:
    """Adaptation error ``eps_hat - eps_star`` over two scans, for three ``N``.

    Parameters
    ----------
    runs : RunSet
        The finished runs of the reproduction.
    config : ReproduceConfig
        The settings they ran with.
    out : Path
        Where the PNG goes.

    Returns
    -------
    FigureResult

    Raises
    ------
    MissingRun
        A run the figure needs did not finish.
    """
    members = runs.members("s1_lines")
    data = [(int(m.value("n_lines")), runs.load(m)) for m in members]
    if not data:
        raise MissingRun("sim1_2: no Scenario One runs over N")
    result = FigureResult("sim1_2", "adaptation error over two scans (forward and back) for "
                          f"N = {', '.join(str(n) for n, _ in data)}, Scenario One")
    fig = new_figure(8.0, 4.5)
    ax = fig.subplots()
    whole, second = [], []
    for i, (n, run) in enumerate(data):
        tau = run.tau
        scan = theory.tau_end("raster", n)
        error = run["eps_hat"] - theory.eps_star(n, tau, config.e_z_star)
        ax.plot(tau / scan, error, color=COLOURS[i % len(COLOURS)], lw=0.9, label=f"N = {n}")
        on = tau >= steady_start(run)
        whole.append(metrics.rms(error[on]))
        second.append(metrics.rms(error[tau >= scan]))
    ax.axhline(0.0, color="k", lw=0.6)
    ax.set_xlabel("completed scans (–): τ / τ_end of one scan")
    ax.set_ylabel(r"adaptation error $\hat\epsilon - \hat\epsilon^*(N,\tau)$ (–)")
    bound = 4.0 * max(v for v in whole if np.isfinite(v)) if any(np.isfinite(whole)) else 0.02
    ax.set_ylim(-bound, bound)
    ax.set_xlim(0.0, 2.0)
    ax.grid(alpha=0.3)
    ax.legend(fontsize="small")
    ax.set_title("Scenario One: adaptation error over two scans", fontsize="medium")
    result.files.append(save(fig, out / "sim1_2.png"))
    lines = [n for n, _ in data]
    result.numbers.update({"n_lines": lines, "rms_after_switch_on": whole,
                           "rms_second_scan": second})
    # Judged on the second scan: the start transient lasts a fixed time in tau, so an RMS
    # from the optimiser's start dilutes it more the longer the scan (the larger N), and
    # would fall with N even if the adaptation did not improve at all.
    decreasing = all(b < a for a, b in pairwise(second))
    listing = ", ".join(f"N = {n}: {v:.2e}" for n, v in zip(lines, second, strict=True))
    listing2 = ", ".join(f"{v:.2e}" for v in whole)
    result.claim("The adaptation error reduces as N increases",
                 f"RMS(eps_hat - eps*) over the second scan: {listing} (both scans from the "
                 f"optimiser's start: {listing2})", decreasing,
                 "the RMS over the second scan (tau >= tau_end, the start transient over) "
                 "falls strictly with N")
    return result


def sim1_4(runs: RunSet, config: ReproduceConfig, out: Path) -> FigureResult:
    """Adaptive against fixed rate of equal duration: L_e, eps and both deflection images.

    Parameters
    ----------
    runs : RunSet
        The finished runs of the reproduction.
    config : ReproduceConfig
        The settings they ran with.
    out : Path
        Where the PNG goes.

    Returns
    -------
    FigureResult

    Raises
    ------
    MissingRun
        A run the figure needs did not finish.
    """
    adaptive = runs.get("s1_start", eps_hat0=config.nominal_start)
    members = runs.members("s1_fixed")
    if not members:
        raise MissingRun("sim1_4: no fixed-rate run (did the adaptive scan fail?)")
    fixed_member = members[0]
    fixed = runs.load(fixed_member)
    eps_fixed = float(fixed_member.value("adapter.eps_fixed"))
    result = FigureResult("sim1_4", "adaptive against fixed-rate scan of the same duration, "
                          f"Scenario One, N = {config.n_one}")
    tau_end = theory.tau_end("raster", config.n_one)
    start = steady_start(adaptive)
    stats = {}
    for name, run in (("adaptive", adaptive), ("fixed", fixed)):
        window = run.window(start, tau_end)
        values = run["L_e"][window]
        stats[name] = {"mean": float(values.mean()), "std": float(values.std()),
                       "min": float(values.min()), "max": float(values.max()),
                       "duration_s": run.duration}
    fig = new_figure(9.0, 9.0)
    axes = fig.subplots(3, 2, height_ratios=(1, 1, 1.6))
    limit = max(float(np.nanmax(np.abs(adaptive["e_z"][adaptive.tau >= start]))),
                float(np.nanmax(np.abs(fixed["e_z"][fixed.tau >= start]))))
    for col, (name, run, label) in enumerate((
            ("adaptive", adaptive, "adaptive (extremum seeking)"),
            ("fixed", fixed, f"fixed rate ε = {eps_fixed:.4g}"))):
        top, middle, image = axes[:, col]
        top.plot(run.tau, run["L_e"], color=COLOURS[col], lw=0.9)
        top.axhline(config.e_z_star, color="k", ls="--", lw=0.8, label="$e_z^*$")
        top.set_ylim(0.0, 2.5 * config.e_z_star)
        top.set_ylabel(r"$q_e = L_e$ (nm)")
        top.set_title(f"{label}: {run.duration:.1f} s", fontsize="medium")
        top.legend(fontsize="small", loc="upper left")
        middle.plot(run.tau, run["eps"], color=COLOURS[col], lw=0.9)
        middle.set_ylabel(r"scan rate $\epsilon$ (–)")
        middle.set_xlabel(r"scan progress $\tau$ (s)")
        for ax in (top, middle):
            ax.grid(alpha=0.3)
            ax.set_xlim(0.0, tau_end)
        draw_image(image, run.folder / "deflection.gsf", f"deflection, {name}", limit=limit)
    top_eps = 1.1 * max(float(np.max(r["eps"][r.window(start, tau_end)]))
                        for r in (adaptive, fixed))
    for ax in axes[1]:
        ax.set_ylim(0.0, top_eps)
    result.files.append(save(fig, out / "sim1_4.png"))
    a, f = stats["adaptive"], stats["fixed"]
    mismatch = f["duration_s"] / a["duration_s"] - 1.0
    result.numbers.update({"adaptive": a, "fixed": f, "eps_fixed": eps_fixed,
                           "duration_mismatch": mismatch, "steady_from_tau": start})
    result.claim(
        f"The adaptive scan keeps q_e at about e_z* = {config.e_z_star:g} nm",
        f"adaptive L_e = {a['mean']:.2f} ± {a['std']:.2f} nm (range {a['min']:.2f}-"
        f"{a['max']:.2f}) for tau >= {start:.3g} s",
        abs(a["mean"] / config.e_z_star - 1.0) < SET_POINT,
        f"|mean L_e / e_z* - 1| below {SET_POINT:.0%}")
    result.claim(
        "The fixed rate of equal duration gives a considerable contrast in accuracy",
        f"fixed L_e = {f['mean']:.2f} ± {f['std']:.2f} nm (range {f['min']:.2f}-"
        f"{f['max']:.2f}): spread {f['std'] / a['std']:.1f}x the adaptive one",
        a["std"] < 0.5 * f["std"], "adaptive std of L_e below half the fixed-rate std")
    # Not a claim: eps_fixed = tau_end / T_adaptive makes it true by construction; it only
    # checks that the fixed-rate run is the one the plan meant.
    same = abs(mismatch) < EQUAL_DURATION
    result.notes.append(
        f"Sanity check (true by construction, not a claim): both scans take the same "
        f"time, {a['duration_s']:.2f} s adaptive, {f['duration_s']:.2f} s fixed (eps_fixed "
        f"= tau_end / T_adaptive = {eps_fixed:.5g}): "
        + (f"ok, within {EQUAL_DURATION:.0%}" if same else
           f"FAILED, {mismatch:+.1%}: the fixed-rate run is not the planned one"))
    return result
