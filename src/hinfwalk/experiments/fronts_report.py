"""The trade-off fronts as a Markdown table and a figure (:mod:`hinfwalk.experiments.fronts`)."""

from __future__ import annotations

import math
from typing import Any

from hinfwalk.experiments.fronts_compare import engine_front_points

__all__ = ["fmt", "markdown", "plot_fronts"]


def fmt(x: Any) -> str:
    """A figure of the fronts' table: ``-`` for None, yes / no, three digits."""
    if x is None:
        return "-"
    if isinstance(x, bool):
        return "yes" if x else "no"
    if isinstance(x, float):
        return "nan" if math.isnan(x) else f"{x:.3g}"
    return str(x)


def markdown(res: dict[str, Any]) -> str:
    """The fronts' table and comparisons as Markdown."""
    L = [f"Loop: {res.get('loop')}. Offset ||rho|| = {fmt(res.get('rho_norm'))}. "
         f"{res.get('observer_note', '')}.", ""]
    cols = ["family", "knob", "||K||_2", "peak torque [N m]", "DC gain rho->z",
            "ss error (closed form)", "ss error (simulated)", "window error", "H-inf norm",
            "python-control", "worst case [lower, upper]", "nonlinear ss", "MuJoCo ss"]
    L += ["| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
    for name, f in (res.get("families") or {}).items():
        for p in f["points"]:
            if not p.get("ok"):
                L.append(f"| {name} | {fmt(p['knob'])} | " + " | ".join(
                    ["failed: " + (p.get("error") or "")[:80]] + ["-"] * (len(cols) - 3))
                    + " |")
                continue
            wc = p.get("worst_case") or {}
            eng = p.get("engines") or {}
            L.append("| " + " | ".join([
                name, fmt(p["knob"]), fmt(p.get("gain_norm_2")), fmt(p.get("peak_torque")),
                fmt(p.get("dc_gain")), fmt(p.get("ss_error_linear")),
                fmt(p.get("ss_error_simulated")), fmt(p.get("window_error_linear")),
                fmt(p.get("hinf_norm")), fmt(p.get("hinf_norm_control")),
                (f"[{fmt(wc.get('lower'))}, {fmt(wc.get('upper'))}]" if "lower" in wc
                 else "-"),
                fmt((eng.get("nonlinear") or {}).get("ss_error")),
                fmt((eng.get("mujoco") or {}).get("ss_error"))]) + " |")
    L += ["", "Like for like at matched effort:", ""]
    for key, c in (res.get("comparisons") or {}).items():
        for k, v in c.items():
            if isinstance(v, dict) and "text" in v:
                L.append(f"- {key}, {k} ({v.get('error')}): {v['text']}; dominant: "
                         f"{v.get('dominant')}")
    return "\n".join(L) + "\n"


def plot_fronts(res: dict[str, Any], path) -> Any:
    """Error against ``||K||_2`` and against peak torque, one curve per family (linear
    loop), the engine points marked (nonlinear: circles, MuJoCo: squares)."""
    from hinfwalk.experiments.plotting import figure, save

    fig = figure(11.0, 4.6)
    axes = fig.subplots(1, 2)
    colors = ["#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b"]
    for (_name, f), col in zip((res.get("families") or {}).items(), colors * 2, strict=False):
        pts = [p for p in f["points"] if p.get("ok") and p.get("stable")]
        err = "window_error_linear" if f.get("integral") else "ss_error_linear"
        for ax, effort in zip(axes, ("gain_norm_2", "peak_torque"), strict=True):
            xy = [(p[effort], p[err]) for p in pts  # the sweep in knob order
                  if p.get(effort) is not None and p.get(err) is not None]
            if xy:
                ax.plot([a for a, _ in xy], [max(b, 1e-12) for _, b in xy], "-", marker=".",
                        color=col,
                        label=f"{f['label']} ({'window' if f.get('integral') else 'DC'})")
            for engine, mk in (("nonlinear", "o"), ("mujoco", "s")):
                ep = engine_front_points(pts, engine)
                ex = [p["gain_norm_2"] if effort == "gain_norm_2" else p["peak_torque"]
                      for p in ep]
                ax.scatter(ex, [max(p["ss_error"], 1e-12) for p in ep], marker=mk,
                           facecolors="none", edgecolors=col, s=40)
    from matplotlib.ticker import NullFormatter

    for ax, lab in zip(axes, ("$\\|K\\|_2$", "peak feedback torque [N m]"), strict=True):
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.xaxis.set_minor_formatter(NullFormatter())
        ax.set_xlabel(lab)
        ax.set_ylabel("steady error $\\|r\\|$")
        ax.grid(True, which="both", alpha=0.3)
    axes[0].set_title("Trade-off fronts: error against gain")
    axes[1].set_title("Trade-off fronts: error against peak torque")
    axes[1].legend(fontsize=7, loc="best")
    fig.suptitle("Lines: linear sampled loop; circles: nonlinear robot; squares: MuJoCo",
                 fontsize=9)
    return save(fig, path)
