"""Figures sim3_1 and sim3_2: extremum seeking against Ren 2016 and a fixed rate (Section IV-B).

This module's one job is the triangular-raster comparison: the ES and the (reconstructed)
Ren adaptation side by side (sim3_1: ``q_e = L_e`` and ``eps`` over ``tau``), and the
trade-off between scan duration and steady-state maximum error of the three methods
(sim3_2), whose points are the sweep families ``raster_es`` (varying ``e_z*``),
``raster_ren`` (varying ``xdot*``) and ``raster_fixed`` (varying ``eps``).

"Steady-state maximum error" is the maximum of ``L_e`` over the second half of the scan
(``tau >= tau_end / 2``): late enough that no method is still in its start transient.
Methods are compared at equal duration through a power law ``E = c T^b`` fitted to the
other method's points (for a fixed rate ``b = -1`` in theory: the error is proportional
to ``eps`` and the duration to ``1/eps``).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.ticker import FuncFormatter

from cosim_master.sweep.table import table_rows, write_table

from . import metrics, theory
from .plan import ReproduceConfig
from .plotting import COLOURS, new_figure, save
from .results import FigureResult
from .runset import MissingRun, RunSet
from .sim1 import SET_POINT, steady_start

__all__ = ["TRADEOFF_COLUMNS", "sim3_1", "sim3_2", "tradeoff_points"]

TRADEOFF_COLUMNS = ("scan_duration_s", "statistics.L_e.second_half.max",
                    "statistics.L_e.second_half.mean", "statistics.eps.scan.mean")
_FAMILIES = (("raster_es", "extremum seeking (varying $e_z^*$)", "adapter.e_z_star"),
             ("raster_ren", "Ren 2016, reconstructed (varying $\\dot x^*$)",
              "adapter.xdot_star"),
             ("raster_fixed", "fixed rate (varying ε)", "adapter.eps_fixed"))


def sim3_1(runs: RunSet, config: ReproduceConfig, out: Path) -> FigureResult:
    """ES (left) and Ren (right) on the triangular raster: ``L_e`` and ``eps`` over ``tau``.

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
    es = runs.get("raster_es", e_z_star=config.e_z_star)
    ren = runs.get("raster_ren", xdot_star=config.xdot_star)
    n = config.n_raster
    result = FigureResult("sim3_1", "extremum seeking against the Ren 2016 baseline, "
                          f"triangular raster, N = {n}")
    tau_end = theory.tau_end("triangular_raster", n)
    start = steady_start(es)
    stats = {}
    fig = new_figure(9.0, 6.0)
    axes = fig.subplots(2, 2, sharex=True)
    for col, (name, run, label) in enumerate((
            ("es", es, f"extremum seeking, $e_z^*$ = {config.e_z_star:g} nm"),
            ("ren", ren, rf"Ren 2016 (reconstruction), $\dot x^*$ = {config.xdot_star:g} "
                         "µm/s"))):
        window = run.window(start, tau_end)
        l_e = run["L_e"][window]
        stats[name] = {
            "L_e_mean": float(l_e.mean()), "L_e_std": float(l_e.std()),
            "L_e_rms_from_set_point": metrics.rms(l_e - config.e_z_star),
            "duration_s": run.duration,
            "eps_variation_per_tau": metrics.total_variation_rate(run.tau[window],
                                                                  run["eps"][window]),
            "eps_mean": float(run["eps"][window].mean()),
        }
        top, bottom = axes[:, col]
        top.plot(run.tau, run["L_e"], color=COLOURS[col], lw=0.9)
        top.axhline(config.e_z_star, color="k", ls="--", lw=0.8, label="$e_z^*$")
        top.set_ylim(0.0, 2.5 * config.e_z_star)
        top.set_ylabel(r"$q_e = L_e$ (nm)")
        top.set_title(f"{label}\nscan duration {run.duration:.1f} s", fontsize="medium")
        top.legend(fontsize="small", loc="upper right")
        bottom.plot(run.tau, run["eps"], color=COLOURS[col], lw=0.6)
        bottom.set_ylabel(r"scan rate $\epsilon$ (–)")
        bottom.set_xlabel(r"scan progress $\tau$ (s)")
        for ax in (top, bottom):
            ax.grid(alpha=0.3)
            ax.set_xlim(0.0, tau_end)
    # One eps scale for both columns, from 0: Ren's rate is a fraction of the ES one.
    top_eps = 1.1 * max(float(np.max(r["eps"][r.window(start, tau_end)])) for r in (es, ren))
    for ax in axes[1]:
        ax.set_ylim(0.0, top_eps)
    result.files.append(save(fig, out / "sim3_1.png"))
    e, r = stats["es"], stats["ren"]
    ratio = r["duration_s"] / e["duration_s"]
    # The dither alone, a sin(omega tau), moves eps by 2 a omega / pi per unit tau.
    extra = es.summary.get("extra", {})
    dither = 2.0 * float(extra.get("adapter.a", 0.001)) * float(
        extra.get("adapter.omega", 210.0)) / np.pi
    result.numbers.update({"es": e, "ren": r, "duration_ratio": ratio,
                           "dither_variation_per_tau": dither, "steady_from_tau": start})
    result.claim(
        "ES keeps q_e at about e_z* on the triangular raster too",
        f"ES L_e = {e['L_e_mean']:.2f} ± {e['L_e_std']:.2f} nm for tau >= {start:.3g} s",
        abs(e["L_e_mean"] / config.e_z_star - 1.0) < SET_POINT,
        f"|mean L_e / e_z* - 1| below {SET_POINT:.0%}")
    result.claim(
        "Ren does not keep the moving maximum error at the specified value",
        f"Ren L_e = {r['L_e_mean']:.2f} ± {r['L_e_std']:.2f} nm; RMS(L_e - e_z*) = "
        f"{r['L_e_rms_from_set_point']:.2f} nm against ES {e['L_e_rms_from_set_point']:.2f} nm",
        r["L_e_rms_from_set_point"] > 2.0 * e["L_e_rms_from_set_point"],
        "Ren's RMS distance of L_e from e_z* more than twice the ES one")
    result.claim(
        "Ren takes slightly longer to finish the scan",
        f"Ren {r['duration_s']:.1f} s, ES {e['duration_s']:.1f} s (ratio {ratio:.2f})",
        1.0 < ratio <= 1.5, "Ren's duration 1 to 1.5 times the ES one")
    result.claim(
        "Ren's scan rate fluctuates much more (it reacts to the instantaneous error)",
        f"total variation of eps per unit tau: Ren {r['eps_variation_per_tau']:.3g}, ES "
        f"{e['eps_variation_per_tau']:.3g} (its dither alone: {dither:.3g}) 1/s",
        r["eps_variation_per_tau"] > 2.0 * e["eps_variation_per_tau"],
        "Ren's total variation of eps per unit tau more than twice the ES one")
    return result


def tradeoff_points(runs: RunSet) -> dict[str, dict[str, np.ndarray]]:
    """Duration (s), steady-state max error (nm) and swept value of every finished point."""
    points: dict[str, dict[str, np.ndarray]] = {}
    for family, _, parameter in _FAMILIES:
        rows = []
        for member in runs.members(family):
            summary = member.result.summary or {}
            stats = summary.get("statistics", {}).get("L_e", {}).get("second_half", {})
            if member.result.ok and summary.get("scan_complete") and stats.get("max") is not None:
                rows.append((float(summary["scan_duration_s"]), float(stats["max"]),
                             float(member.value(parameter))))
        rows.sort()
        array = np.array(rows, dtype=float).reshape(-1, 3)
        points[family] = {"duration": array[:, 0], "error": array[:, 1],
                          "value": array[:, 2]}
    return points


def sim3_2(runs: RunSet, config: ReproduceConfig, out: Path) -> FigureResult:
    """Scan duration against steady-state maximum error for ES, Ren and fixed rate.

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
    points = tradeoff_points(runs)
    result = FigureResult("sim3_2", "scan duration against steady-state maximum error, "
                          f"triangular raster, N = {config.n_raster}")
    for family, _, _ in _FAMILIES:
        if len(points[family]["duration"]) < 2:
            raise MissingRun(f"sim3_2: fewer than two finished {family} points")
    fixed_fit = metrics.fit_power_law(points["raster_fixed"]["duration"],
                                      points["raster_fixed"]["error"])
    es_fit = metrics.fit_power_law(points["raster_es"]["duration"],
                                   points["raster_es"]["error"])
    fig = new_figure(7.5, 5.0)
    ax = fig.subplots()
    markers = ("o", "s", "^")
    for i, (family, label, parameter) in enumerate(_FAMILIES):
        p = points[family]
        ax.plot(p["duration"], p["error"], marker=markers[i], color=COLOURS[i], lw=1.0,
                label=label)
        unit = {"adapter.e_z_star": " nm", "adapter.xdot_star": ""}.get(parameter, "")
        for t, e, v in zip(p["duration"], p["error"], p["value"], strict=True):
            ax.annotate(f"{v:g}{unit}", (t, e), textcoords="offset points", xytext=(4, 3),
                        fontsize="x-small", color=COLOURS[i])
    every = np.concatenate([points[f]["duration"] for f, _, _ in _FAMILIES])
    span = np.geomspace(every.min() * 0.9, every.max() * 1.1, 100)
    ax.plot(span, fixed_fit(span), color=COLOURS[2], ls=":", lw=1.0,
            label=f"fixed-rate fit $E = c\\,T^{{{fixed_fit.b:.2f}}}$")
    ax.set_xscale("log")
    ax.set_yscale("log")
    plain = FuncFormatter(lambda value, _: f"{value:g}")
    for axis in (ax.xaxis, ax.yaxis):  # 30, 40, 60 rather than 3 x 10^1
        axis.set_major_formatter(plain)
        axis.set_minor_formatter(plain)
    ax.set_xlabel("scan duration $T$ (s)")
    ax.set_ylabel("steady-state maximum error $\\max L_e$ (nm)")
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize="small")
    ax.set_title("Duration against accuracy (lower left is better)", fontsize="medium")
    result.files.append(save(fig, out / "sim3_2.png"))

    es_vs_fixed = points["raster_es"]["error"] / fixed_fit(points["raster_es"]["duration"])
    ren_vs_fixed = points["raster_ren"]["error"] / fixed_fit(points["raster_ren"]["duration"])
    ren_vs_es = points["raster_ren"]["error"] / es_fit(points["raster_ren"]["duration"])
    fixed_range = (points["raster_fixed"]["duration"].min(),
                   points["raster_fixed"]["duration"].max())
    outside = [t for f in ("raster_es", "raster_ren") for t in points[f]["duration"]
               if not fixed_range[0] * 0.8 <= t <= fixed_range[1] * 1.25]
    if outside:
        result.notes.append(
            f"durations {', '.join(f'{t:.0f} s' for t in outside)} lie outside the fixed-rate "
            f"points ({fixed_range[0]:.0f}-{fixed_range[1]:.0f} s): compared on the "
            "extrapolated power law")
    result.numbers.update({
        family: {k: v.tolist() for k, v in p.items()} for family, p in points.items()})
    result.numbers.update({
        "fixed_fit": {"c": fixed_fit.c, "b": fixed_fit.b},
        "es_fit": {"c": es_fit.c, "b": es_fit.b},
        "es_over_fixed": es_vs_fixed.tolist(), "ren_over_fixed": ren_vs_fixed.tolist(),
        "ren_over_es": ren_vs_es.tolist()})
    columns, rows = table_rows([(m.point, m.result) for family, _, _ in _FAMILIES
                                for m in runs.members(family)], TRADEOFF_COLUMNS)
    write_table(columns, rows, out / "sim3_2.csv")

    def span_text(values: np.ndarray) -> str:
        return f"{values.min():.2f}-{values.max():.2f}"

    result.claim(
        "ES outperforms the fixed rate (lower error at the same duration)",
        f"ES max error / fixed-rate max error at equal duration: {span_text(es_vs_fixed)} "
        f"over {len(es_vs_fixed)} set points (fixed-rate fit exponent {fixed_fit.b:.2f})",
        bool(np.all(es_vs_fixed < 1.0)), "every ES point below the fixed-rate curve")
    result.claim(
        "ES outperforms the Ren baseline",
        f"Ren max error / ES max error at equal duration: {span_text(ren_vs_es)}",
        bool(np.all(ren_vs_es > 1.0)), "every Ren point above the ES curve")
    result.claim(
        "Ren is not consistently better than the fixed rate",
        f"Ren max error / fixed-rate max error at equal duration: {span_text(ren_vs_fixed)}",
        bool(not np.all(ren_vs_fixed < 1.0)),
        "not every Ren point below the fixed-rate curve")
    return result
