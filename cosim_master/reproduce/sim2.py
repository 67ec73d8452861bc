"""Figures sim2_1, sim2_2 and sim2_4: Scenario Two (spiral over the TGZ1-like grating).

This module's one job is the Scenario Two studies of Section IV-C: convergence of
``eps_hat`` from three initial values and its trend with the spiral radius (sim2_1),
``q_e = L_e`` over two scans (outward and back in) for three ``N`` (sim2_2), and the
adaptive scan against a fixed rate of the same duration, including the error peaks on
the outer lines (sim2_4; the paper's experiment reports about half the fixed-rate error
towards the edge).

The paper has no closed form for the optimum here. As a reference we estimate it from
the fixed-rate scan: the Z loop is linear and the line maximum of ``|e_z|`` scales with
the tip speed, so on line ``k`` the rate that would give ``e_z*`` is about
``eps_fixed e_z* / L_k`` (``L_k``: that line's maximum at the fixed rate).
"""

from __future__ import annotations

import math
from itertools import pairwise
from pathlib import Path

import numpy as np

from . import metrics, theory
from .plan import ReproduceConfig
from .plotting import COLOURS, draw_image, new_figure, save
from .results import FigureResult
from .rundata import RunData
from .runset import MissingRun, RunSet
from .sim1 import SET_POINT

__all__ = ["estimated_optimum", "outer_half", "sim2_1", "sim2_2", "sim2_4"]

SAME_TRAJECTORY = 0.10  # relative spread over the last tenth of the scan
FLAT = 0.02  # L_e below this fraction of e_z* (0.08 nm of a 20 nm step): no feature
INACTIVE = 0.02  # eps_hat moves by less than this (relative) over the flat centre
EDGE = 0.9  # the edge of the scan: lines ending at a radius >= EDGE A_l


def outer_half(n_lines: int, tau: np.ndarray, scan_size: float = theory.SCAN_SIZE
               ) -> np.ndarray:
    """Rows where the spiral radius is at least ``A_l / sqrt(2)`` (the outer half of a scan)."""
    return theory.spiral_radius(n_lines, tau, scan_size) >= scan_size / 2.0 / math.sqrt(2.0)


def estimated_optimum(fixed: RunData, eps_fixed: float, e_z_star: float
                      ) -> tuple[np.ndarray, np.ndarray]:
    """Per line ``eps_fixed e_z* / L_k`` from a fixed-rate run (lines with a feature only)."""
    tau_line, maxima = fixed.line_maxima()
    seen = maxima > FLAT * e_z_star
    return tau_line[seen], eps_fixed * e_z_star / maxima[seen]


def _fixed(runs: RunSet) -> tuple[RunData, float] | None:
    members = [m for m in runs.members("s2_fixed") if m.result.ok]
    if not members:
        return None
    return runs.load(members[0]), float(members[0].value("adapter.eps_fixed"))


def sim2_1(runs: RunSet, config: ReproduceConfig, out: Path) -> FigureResult:
    """Convergence of ``eps_hat`` from several initial values; its trend with the radius.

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
    members = runs.members("s2_start")
    data = [(float(m.value("adapter.eps_hat0")), runs.load(m)) for m in members]
    if not data:
        raise MissingRun("sim2_1: no Scenario Two runs")
    n = config.n_two
    tau_end = theory.tau_end("spiral", n)
    result = FigureResult("sim2_1", f"convergence of the scan rate from {len(data)} initial "
                          f"values, Scenario Two (spiral), N = {n}")
    fig = new_figure(8.0, 6.5)
    top, bottom = fig.subplots(2, 1, sharex=True, height_ratios=(2, 1))
    reference = _fixed(runs)
    optimum_trend = float("nan")
    if reference is not None:
        tau_opt, eps_opt = estimated_optimum(reference[0], reference[1], config.e_z_star)
        top.plot(tau_opt, eps_opt, "k--", lw=1.0,
                 label=r"$\epsilon_{fixed}\,e_z^*/L_e^{fixed}$ per line (estimated optimum)")
        outer = outer_half(n, tau_opt)
        optimum_trend = metrics.rank_correlation(theory.spiral_radius(n, tau_opt[outer]),
                                                 eps_opt[outer])
    flat_ends, inactive, trends = [], [], []
    for i, (start, run) in enumerate(data):
        colour = COLOURS[i % len(COLOURS)]
        tau, eps_hat, l_e = run.tau, run["eps_hat"], run["L_e"]
        top.plot(tau, eps_hat, color=colour, lw=1.0, label=rf"$\hat\epsilon(0) = {start:g}$")
        bottom.plot(tau, l_e, color=colour, lw=0.8)
        # The flat centre: from the second line (L_e no longer holds the start transient)
        # until the tip first meets a feature.
        seen = np.flatnonzero((tau >= 2 * run.line_period) & (l_e > FLAT * config.e_z_star))
        flat_end = float(tau[seen[0]]) if seen.size else float(tau[-1])
        flat_ends.append(flat_end)
        centre = tau <= flat_end
        inactive.append(float(np.max(np.abs(eps_hat[centre] / start - 1.0))))
        outer = outer_half(n, tau)
        trends.append(metrics.rank_correlation(theory.spiral_radius(n, tau[outer]),
                                               eps_hat[outer]))
    flat = float(np.median(flat_ends))
    for ax in (top, bottom):
        ax.axvspan(0.0, flat, color="0.9", zorder=0)
        ax.grid(alpha=0.3)
        ax.set_xlim(0.0, tau_end)
    top.text(flat / 2.0, 0.98, "flat centre", transform=top.get_xaxis_transform(),
             ha="center", va="top", fontsize="small", color="0.4")
    top.set_ylim(0.0, 1.6 * max(s for s, _ in data))
    top.set_ylabel(r"scan-rate estimate $\hat\epsilon$ (–)")
    top.legend(fontsize="small", loc="upper right")
    top.set_title(f"Scenario Two, N = {n}: convergence from different initial values",
                  fontsize="medium")
    radius = top.secondary_xaxis(
        "top", functions=(lambda t: theory.spiral_radius(n, np.clip(t, 0, tau_end)),
                          lambda r: np.arcsin(np.clip(np.asarray(r) / 2.0, 0, 1))
                          / theory.omega_fs(n)))
    radius.set_xlabel("spiral radius (µm)")
    bottom.axhline(config.e_z_star, color="k", ls="--", lw=0.8)
    bottom.set_ylabel(r"$q_e = L_e$ (nm)")
    bottom.set_xlabel(r"scan progress $\tau$ (s)")
    bottom.set_ylim(0.0, 2.5 * config.e_z_star)
    result.files.append(save(fig, out / "sim2_1.png"))

    starts = [s for s, _ in data]
    initial_spread = (max(starts) - min(starts)) / float(np.mean(starts))
    end_grid = np.linspace(0.9 * tau_end, tau_end, 100)  # the last tenth of the scan
    end_spread = float(np.max(metrics.relative_spread(
        [(r.tau, r["eps_hat"]) for _, r in data], end_grid)))
    ends = [float(np.interp(tau_end, r.tau, r["eps_hat"])) for _, r in data]
    result.numbers.update({
        "starts": starts, "eps_hat_at_end": ends, "initial_spread": initial_spread,
        "end_spread": end_spread, "flat_centre_until_tau": flat_ends,
        "eps_hat_change_over_flat_centre": inactive,
        "rank_correlation_eps_hat_radius_outer_half": trends,
        "rank_correlation_optimum_radius_outer_half": optimum_trend,
        "durations_s": [r.duration for _, r in data]})
    result.claim(
        "From different initial values eps_hat converges to the same trajectory",
        f"relative spread (max-min)/mean of eps_hat: {initial_spread:.2f} at the start, "
        f"{end_spread:.2f} over the last tenth of the scan (ends at "
        f"{', '.join(f'{e:.4f}' for e in ends)})",
        end_spread < SAME_TRAJECTORY,
        f"spread over the last tenth below {SAME_TRAJECTORY:.0%}")
    result.claim(
        "... a trajectory whose scan rate reduces as the spiral radius grows",
        "rank correlation of eps_hat with the radius over the outer half: "
        + ", ".join(f"{t:+.2f}" for t in trends)
        + f" (eps_hat(0) = {', '.join(f'{s:g}' for s in starts)}); of the optimum estimated "
        f"from the fixed-rate scan: {optimum_trend:+.2f}",
        all(t < 0 for t in trends),
        "negative rank correlation for every initial value")
    result.claim(
        "The optimiser is inactive over the flat centre (no gradient there)",
        f"eps_hat moves by at most {100 * max(inactive):.2f} % while L_e < "
        f"{FLAT * config.e_z_star:.2g} nm (until tau = {flat:.3g} s, radius "
        f"{float(theory.spiral_radius(n, flat)):.2f} µm)",
        max(inactive) < INACTIVE, f"relative change below {INACTIVE:.0%}")
    return result


def sim2_2(runs: RunSet, config: ReproduceConfig, out: Path) -> FigureResult:
    """``q_e = L_e`` over two scans (outward, inward) for three ``N``.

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
    members = runs.members("s2_lines")
    data = [(int(m.value("n_lines")), runs.load(m)) for m in members]
    if not data:
        raise MissingRun("sim2_2: no Scenario Two runs over N")
    result = FigureResult("sim2_2", "q_e = L_e over two scans (outward and back in) for N = "
                          + ", ".join(str(n) for n, _ in data) + ", Scenario Two")
    fig = new_figure(8.0, 4.5)
    ax = fig.subplots()
    means, distance, second = [], [], []
    for i, (n, run) in enumerate(data):
        tau = run.tau
        scan = theory.tau_end("spiral", n)
        ax.plot(tau / scan, run["L_e"], color=COLOURS[i % len(COLOURS)], lw=0.8,
                label=f"N = {n}")
        outer = outer_half(n, tau)
        means.append(float(np.mean(run["L_e"][outer])))
        distance.append(metrics.rms(run["L_e"][outer] - config.e_z_star))
        later = outer & (tau >= scan)
        second.append(metrics.rms(run["L_e"][later] - config.e_z_star))
    ax.axhline(config.e_z_star, color="k", ls="--", lw=0.8, label="$e_z^*$")
    ax.set_xlim(0.0, 2.0)
    ax.set_ylim(0.0, 2.5 * config.e_z_star)
    ax.set_xlabel("completed scans (–): τ / τ_end of one scan")
    ax.set_ylabel(r"$q_e = L_e$ (nm)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize="small")
    ax.set_title("Scenario Two: maximum line error over two scans", fontsize="medium")
    result.files.append(save(fig, out / "sim2_2.png"))
    lines = [n for n, _ in data]
    # The inward scan starts where the outward one ended, at the edge: if L_e is at the
    # set point there, eps_hat starts at the edge optimum, and how it moves as the radius
    # shrinks is the trend of the optimum, not the tail of a start transient.
    inward, at_edge = [], []
    for n, run in data:
        scan = theory.tau_end("spiral", n)
        tau_line, maxima = run.line_maxima()
        last = (tau_line <= scan) & (tau_line > scan - 3 * run.line_period)
        at_edge.append(float(np.mean(maxima[last])))
        rows = (run.tau >= scan) & outer_half(n, run.tau)
        inward.append(metrics.rank_correlation(theory.spiral_radius(n, run.tau[rows]),
                                               run["eps_hat"][rows]))
    result.numbers.update({"n_lines": lines, "L_e_mean_outer_half": means,
                           "L_e_rms_from_set_point_outer_half": distance,
                           "L_e_rms_from_set_point_outer_half_second_scan": second,
                           "L_e_at_edge_end_of_scan_1": at_edge,
                           "rank_correlation_eps_hat_radius_inward_outer_half": inward})
    result.claim(
        "q_e is kept around the set point for every N",
        "mean L_e where the radius >= A_l/sqrt(2), both scans: "
        + ", ".join(f"N = {n}: {m:.2f} nm" for n, m in zip(lines, means, strict=True)),
        all(abs(m / config.e_z_star - 1.0) < 2 * SET_POINT for m in means),
        f"every mean within {2 * SET_POINT:.0%} of e_z*")
    # Judged on the second scan: the start transient lasts a fixed time, so over both
    # scans it weighs less the larger N, and the RMS would fall with N regardless.
    result.claim(
        "The transient improves as N increases",
        "RMS(L_e - e_z*) over the same rows of the second scan: "
        + ", ".join(f"N = {n}: {d:.2f} nm" for n, d in zip(lines, second, strict=True))
        + " (both scans: " + ", ".join(f"{d:.2f}" for d in distance) + " nm)",
        all(b < a for a, b in pairwise(second)),
        "the RMS over the second scan (tau >= tau_end, the start transient over) falls "
        "strictly with N")
    result.claim(
        "(sim2_1) Adapted to the edge, the scan rate reduces as the spiral radius grows",
        "inward scan, radius >= A_l/sqrt(2): rank correlation of eps_hat with the radius "
        + ", ".join(f"N = {n}: {c:+.2f}" for n, c in zip(lines, inward, strict=True))
        + "; L_e on the last 3 lines of the outward scan "
        + ", ".join(f"{v:.2f}" for v in at_edge) + " nm",
        all(c < 0.0 for c in inward)
        and all(abs(v / config.e_z_star - 1.0) < 1.5 * SET_POINT for v in at_edge),
        "negative rank correlation for every N, starting from the edge optimum (L_e within "
        f"{1.5 * SET_POINT:.0%} of e_z* at the end of the outward scan)")
    return result


def sim2_4(runs: RunSet, config: ReproduceConfig, out: Path) -> FigureResult:
    """Adaptive against fixed rate of equal duration, with the error peaks along the radius.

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
    adaptive = runs.get("s2_start", eps_hat0=config.nominal_start)
    reference = _fixed(runs)
    if reference is None:
        for member in runs.members("s2_fixed"):
            runs.load(member)  # one that failed: its MissingRun says what failed
        raise MissingRun("sim2_4: no fixed-rate run (did the adaptive scan fail?)")
    fixed, eps_fixed = reference
    n = config.n_two
    tau_end = theory.tau_end("spiral", n)
    result = FigureResult("sim2_4", "adaptive against fixed-rate scan of the same duration, "
                          f"Scenario Two (spiral), N = {n}")
    stats, peaks = {}, {}
    for name, run in (("adaptive", adaptive), ("fixed", fixed)):
        outer = outer_half(n, run.tau)
        values = run["L_e"][outer]
        tau_line, maxima = run.line_maxima()
        edge = theory.spiral_radius(n, tau_line) >= EDGE * theory.SCAN_SIZE / 2.0
        peaks[name] = (tau_line, maxima)
        stats[name] = {"mean": float(values.mean()), "std": float(values.std()),
                       "duration_s": run.duration,
                       "edge_line_max_mean": float(maxima[edge].mean()),
                       "edge_lines": int(edge.sum())}
    fig = new_figure(9.0, 11.0)
    grid = fig.add_gridspec(4, 2, height_ratios=(1, 1, 1.6, 1.1))
    limit = max(float(np.nanmax(np.abs(r["e_z"][r.tau >= r.line_period])))
                for r in (adaptive, fixed))
    for col, (name, run, label) in enumerate((
            ("adaptive", adaptive, "adaptive (extremum seeking)"),
            ("fixed", fixed, f"fixed rate ε = {eps_fixed:.4g}"))):
        top = fig.add_subplot(grid[0, col])
        middle = fig.add_subplot(grid[1, col], sharex=top)
        image = fig.add_subplot(grid[2, col])
        top.plot(run.tau, run["L_e"], color=COLOURS[col], lw=0.8)
        top.axhline(config.e_z_star, color="k", ls="--", lw=0.8, label="$e_z^*$")
        top.set_ylim(0.0, 2.5 * config.e_z_star)
        top.set_ylabel(r"$q_e = L_e$ (nm)")
        top.set_title(f"{label}: {run.duration:.1f} s", fontsize="medium")
        top.legend(fontsize="small", loc="upper left")
        middle.plot(run.tau, run["eps"], color=COLOURS[col], lw=0.8)
        middle.set_ylabel(r"scan rate $\epsilon$ (–)")
        middle.set_xlabel(r"scan progress $\tau$ (s)")
        for ax in (top, middle):
            ax.grid(alpha=0.3)
            ax.set_xlim(0.0, tau_end)
        draw_image(image, run.folder / "deflection.gsf", f"deflection, {name}", limit=limit)
    along = fig.add_subplot(grid[3, :])
    for col, name in enumerate(("adaptive", "fixed")):
        tau_line, maxima = peaks[name]
        along.plot(theory.spiral_radius(n, tau_line), maxima, marker=".", ms=3, lw=0.8,
                   color=COLOURS[col], label=name)
    along.axhline(config.e_z_star, color="k", ls="--", lw=0.8)
    along.axvspan(EDGE * theory.SCAN_SIZE / 2.0, theory.SCAN_SIZE / 2.0, color="0.9",
                  zorder=0)
    along.set_xlabel("spiral radius at the end of the line (µm)")
    along.set_ylabel("line maximum of $|e_z|$ (nm)")
    along.set_title(f"error peaks along the radius (shaded: the edge, radius >= {EDGE:g} "
                    "A_l)", fontsize="medium")
    along.grid(alpha=0.3)
    along.legend(fontsize="small")
    result.files.append(save(fig, out / "sim2_4.png"))
    a, f = stats["adaptive"], stats["fixed"]
    ratio = a["edge_line_max_mean"] / f["edge_line_max_mean"]
    result.numbers.update({"adaptive": a, "fixed": f, "eps_fixed": eps_fixed,
                           "edge_ratio": ratio,
                           "duration_mismatch": f["duration_s"] / a["duration_s"] - 1.0})
    result.claim(
        "Except for an initial transient, the adaptive scan keeps the error at about e_z*",
        f"adaptive L_e = {a['mean']:.2f} ± {a['std']:.2f} nm where the radius >= "
        "A_l/sqrt(2)", abs(a["mean"] / config.e_z_star - 1.0) < SET_POINT,
        f"|mean L_e / e_z* - 1| below {SET_POINT:.0%} there")
    result.claim(
        "The fixed rate of equal duration yields a varying error profile",
        f"fixed L_e = {f['mean']:.2f} ± {f['std']:.2f} nm over the same rows (adaptive std "
        f"{a['std']:.2f} nm); durations {a['duration_s']:.1f} s and {f['duration_s']:.1f} s",
        f["std"] > a["std"], "fixed-rate std of L_e above the adaptive one")
    result.claim(
        "(Experiment, Fig. exp2_7) the adaptive scan about halves the error peaks towards "
        "the edge",
        f"mean line maximum of |e_z| on the {a['edge_lines']} lines ending at a radius >= "
        f"{EDGE:g} A_l: adaptive {a['edge_line_max_mean']:.2f} nm, fixed "
        f"{f['edge_line_max_mean']:.2f} nm (ratio {ratio:.2f})", 0.35 <= ratio <= 0.65,
        "ratio between 0.35 and 0.65 (about half)")
    return result
