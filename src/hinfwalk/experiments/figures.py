"""Figures of ``hinfwalk reproduce`` (Figs. 2-12 of the paper and the Pareto front).

Plotting only: every function takes the plain data an experiment of
:mod:`hinfwalk.experiments.paper` returned and writes one PNG. Matplotlib is used
through its object-oriented API with the Agg canvas (no pyplot, no global backend
change), so the module is safe to import in scripts, notebooks and tests.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.ticker import NullFormatter

from hinfwalk.experiments.lanes import pass_on_stop, release_term, term_held
from hinfwalk.experiments.plotting import figure as _figure
from hinfwalk.experiments.plotting import save as _save

__all__ = [
    "FIGURES",
    "figure_tasks",
    "make_figures",
    "plot_robot",
    "plot_response",
    "plot_disturbance_input",
    "plot_disturbance_response",
    "plot_realizations",
    "plot_kappa",
    "plot_alpha_sweep",
    "plot_pareto",
    "plot_robot_summary",
    "plot_robot_responses",
]

#: File names of the figures, keyed by the paper's figure (``"pareto"``: the Pareto front
#: of the gain-bounded design).
FIGURES = {
    "fig2": "fig02_robot.png",
    "fig3": "fig03_proposed_response.png",
    "fig4": "fig04_clqr_response.png",
    "fig5": "fig05_sines_input.png",
    "fig6": "fig06_sines_response.png",
    "fig7": "fig07_square_input.png",
    "fig8": "fig08_square_response.png",
    "fig9": "fig09_realizations.png",
    "fig10": "fig10_kappa_sweep.png",
    "fig11": "fig11_alpha_beta0.001.png",
    "fig12": "fig12_alpha_beta0.01.png",
    "pareto": "fig13_pareto.png",
    "robot_ss": "fig14_robot_error_torque.png",
    "robot_responses": "fig15_sampled_responses.png",
    "paper_model": "fig16_paper_model.png",
}

_STATE_COLORS = ["#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b",
                 "#e377c2", "#7f7f7f", "#bcbd22", "#17becf"]
_R_UNITS = "active-state error $r_i$ [mixed: m, rad, m/s, rad/s]"


def _fmt(v: Any, digits: int = 3) -> str:
    try:
        f = float(v)
    except (TypeError, ValueError):
        return str(v)
    if not math.isfinite(f):
        return str(f)
    if f == 0:
        return "0"
    if 1e-3 <= abs(f) < 1e4:
        return f"{f:.{digits}g}"
    return f"{f:.{max(digits - 1, 1)}e}"


def _thin(t: np.ndarray, *ys: np.ndarray, t_max: float | None = None, points: int = 4000):
    """Keep at most ``points`` samples up to ``t_max`` (the first 50 always kept)."""
    t = np.asarray(t)
    keep = np.ones(t.size, bool) if t_max is None else t <= t_max + 1e-12
    idx = np.flatnonzero(keep)
    if idx.size > points:
        stride = int(math.ceil(idx.size / points))
        idx = np.union1d(idx[:50], idx[::stride])
    return (t[idx],) + tuple(np.asarray(y)[idx] for y in ys)


# --------------------------------------------------------------------------- Fig. 2
def plot_robot(pose: dict, path: str | Path, *, offset: Sequence[float] | None = None,
               params: dict | None = None, title: str | None = None) -> Path:
    """Fig. 2: the flat quadruped drawn in its standing pose (from ``model.pose``).

    Parameters
    ----------
    pose : dict
        ``body``, ``pitch``, ``hips``, ``knees``, ``feet`` ([x, z] pairs, front first).
    path : path
    offset : sequence of 4 floats, optional
        The foot offset ``[dx_f, dz_f, dx_r, dz_r]`` [m] of the static states of the
        experiments: the real feet are drawn where it puts them.
    params : dict, optional
        ``l1``, ``l2``, ``m1``, ``m2`` for the legend.
    """
    fig = _figure(7.5, 5.2)
    ax = fig.add_subplot(1, 1, 1)
    hips = np.asarray(pose["hips"], float)
    knees = np.asarray(pose["knees"], float)
    feet = np.asarray(pose["feet"], float)
    body = np.asarray(pose["body"], float)
    xs = np.concatenate([hips[:, 0], knees[:, 0], feet[:, 0]])
    span = xs.max() - xs.min()
    ground_x = (xs.min() - 0.25 * span, xs.max() + 0.25 * span)
    ax.axhline(0.0, color="0.3", lw=1.2)
    for gx in np.linspace(*ground_x, 40):
        ax.plot([gx, gx - 0.015], [0, -0.02], color="0.5", lw=0.7)
    ax.plot(hips[:, 0], hips[:, 1], color="#333333", lw=9, solid_capstyle="round",
            label="body ($l_2$ between the hips)", zorder=3)
    labels = (("front", r"$\Theta_1$", r"$\Theta_3$"), ("rear", r"$\Theta_2$", r"$\Theta_4$"))
    for i, (name, th_hip, th_knee) in enumerate(labels):
        color = "#1f77b4" if i == 0 else "#d62728"
        ax.plot([hips[i, 0], knees[i, 0], feet[i, 0]], [hips[i, 1], knees[i, 1], feet[i, 1]],
                color=color, lw=4, solid_capstyle="round", zorder=4,
                label=f"{name} leg (two links of length $l_1$)")
        ax.plot(*hips[i], "o", ms=9, mfc="white", mec="k", zorder=5)
        ax.plot(*knees[i], "o", ms=8, mfc="white", mec="k", zorder=5)
        ax.plot(*feet[i], "v", ms=9, color="k", zorder=5)
        ax.annotate(f"hip {th_hip}", hips[i], textcoords="offset points",
                    xytext=(8 if i == 0 else -50, 8), fontsize=9)
        ax.annotate(f"knee {th_knee}", knees[i], textcoords="offset points",
                    xytext=(8 if i == 0 else -62, 0), fontsize=9)
    ax.plot(*body, "+", ms=12, color="k", mew=2, zorder=6)
    ax.annotate(f"body centre ({body[0]:.2f}, {body[1]:.2f}) m", body, textcoords="offset points",
                xytext=(-55, 14), fontsize=9)
    if offset is not None:
        off = np.asarray(offset, float).reshape(2, 2)
        real = feet + off
        ax.plot(real[:, 0], real[:, 1], "o", ms=9, mfc="none", mec="#2ca02c", mew=2, zorder=6,
                label="real contact (foot offset = static state $\\rho$)")
        for i in range(2):
            if np.linalg.norm(off[i]) > 1e-9:
                ax.annotate("", real[i], feet[i], arrowprops=dict(arrowstyle="->", color="#2ca02c",
                                                                  lw=1.5))
    ax.set_aspect("equal")
    ax.set_xlim(*ground_x)
    top = max(hips[:, 1].max(), body[1]) + 0.12
    ax.set_ylim(-0.06, top)
    ax.set_xlabel("x [m] (forward)")
    ax.set_ylabel("z [m] (height)")
    txt = ""
    if params:
        txt = (f"$l_1$ = {params.get('l1', '?')} m, $l_2$ = {params.get('l2', '?')} m, "
               f"$m_1$ = {params.get('m1', '?')} kg, $m_2$ = {params.get('m2', '?')} kg")
    ax.set_title(title or ("Fig. 2: flat quadruped in its standing pose"
                           + (f"\n{txt}" if txt else "")), fontsize=11)
    ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.13), ncol=2, fontsize=8,
              framealpha=0.9)
    ax.grid(alpha=0.3)
    return _save(fig, path)


# ----------------------------------------------------------------------- Figs. 3, 4
def plot_response(resp: dict, path: str | Path, *, title: str, t_max: float = 10.0,
                  note: str | None = None) -> Path:
    """Figs. 3-4: the active-state errors ``r_i(t)`` of one design, ``||r||`` beside.

    ``resp`` holds ``t``, ``z`` (T x n) and ``summary`` (``z_final`` ...).
    """
    fig = _figure(9.5, 4.6)
    ax = fig.add_subplot(1, 2, 1)
    t, z = _thin(resp["t"], resp["z"], t_max=t_max)
    for i in range(z.shape[1]):
        ax.plot(t, z[:, i], color=_STATE_COLORS[i % 10], lw=1.4, label=f"$r_{i + 1}$")
    ax.axhline(0, color="k", lw=0.6)
    ax.set_xlabel("time t [s]")
    ax.set_ylabel(_R_UNITS, fontsize=9)
    ax.legend(ncol=3, fontsize=8, loc="lower right")
    ax.grid(alpha=0.3)
    ax.set_title(f"state errors, first {t_max:g} s", fontsize=10)
    ax2 = fig.add_subplot(1, 2, 2)
    tf, zf = _thin(resp["t"], np.linalg.norm(resp["z"], axis=1), points=6000)
    ax2.semilogy(tf, np.maximum(zf, 1e-300), color="k", lw=1.4, label=r"$\|r(t)\|$")
    s = resp.get("summary", {})
    if s.get("z_steady_closed_form") is not None and float(s["z_steady_closed_form"]) > 0:
        ax2.axhline(float(s["z_steady_closed_form"]), color="#d62728", ls="--", lw=1.2,
                    label=r"$\|(A_r{+}BK)^{-1}A_\rho\rho\|$ = " + _fmt(s["z_steady_closed_form"]))
    ax2.set_xlabel("time t [s]")
    ax2.set_ylabel(r"$\|r(t)\|$ (log scale)")
    ax2.grid(alpha=0.3, which="both")
    ax2.legend(fontsize=8, loc="upper right")
    ax2.set_title(f"$\\|r(t)\\|$ over the whole run; at the end {_fmt(s.get('z_final'))}",
                  fontsize=10)
    fig.suptitle(title + (f"\n{note}" if note else ""), fontsize=11)
    return _save(fig, path)


# ----------------------------------------------------------------------- Figs. 5, 7
def plot_disturbance_input(resp: dict, path: str | Path, *, title: str,
                           t_max: float = 60.0) -> Path:
    """Figs. 5 and 7: the signal ``d(t)`` and the total input ``w(t) = rho + d(t) e``."""
    fig = _figure(9.5, 4.4)
    ax = fig.add_subplot(1, 2, 1)
    t, d, w = _thin(resp["t"], resp["d"], resp["w"], t_max=t_max)
    ax.plot(t, d, color="k", lw=1.4)
    ax.set_xlabel("time t [s]")
    ax.set_ylabel("d(t) [same units as $\\rho$]")
    ax.set_title(resp.get("formula", "d(t)"), fontsize=10)
    ax.grid(alpha=0.3)
    ax2 = fig.add_subplot(1, 2, 2)
    active = [i for i in range(w.shape[1]) if np.ptp(w[:, i]) > 1e-12 or abs(w[0, i]) > 1e-12]
    for i in active:
        ax2.plot(t, w[:, i], color=_STATE_COLORS[i % 10], lw=1.2, label=f"$w_{i + 1}$")
    ax2.set_xlabel("time t [s]")
    ax2.set_ylabel(r"total static input $w(t) = \rho + d(t)\,e$")
    hidden = w.shape[1] - len(active)
    ax2.set_title("input channels (shifted by $\\rho$)"
                  + (f"; {hidden} channels identically 0 not drawn" if hidden else ""),
                  fontsize=9)
    ax2.legend(fontsize=8, loc="center left", bbox_to_anchor=(1.0, 0.5))
    ax2.grid(alpha=0.3)
    fig.suptitle(title, fontsize=11)
    return _save(fig, path)


# ----------------------------------------------------------------------- Figs. 6, 8
def plot_disturbance_response(responses: dict[str, dict], path: str | Path, *, title: str,
                              t_max: float = 60.0) -> Path:
    """Figs. 6 and 8: the state errors under the disturbance, one panel per design."""
    names = list(responses)
    fig = _figure(9.5, 3.3 * len(names) + 0.6)
    for k, name in enumerate(names):
        resp = responses[name]
        ax = fig.add_subplot(len(names), 1, k + 1)
        t, z = _thin(resp["t"], resp["z"], t_max=t_max)
        for i in range(z.shape[1]):
            ax.plot(t, z[:, i], color=_STATE_COLORS[i % 10], lw=1.2, label=f"$r_{i + 1}$")
        s = resp.get("summary", {})
        ax.set_title(f"{resp.get('label', name)}: after the transients max $\\|r\\|$ = "
                     f"{_fmt(s.get('z_peak_window'))}, RMS {_fmt(s.get('z_rms_window'))}",
                     fontsize=10)
        ax.set_ylabel("$r_i$ [mixed units]")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8, loc="center left", bbox_to_anchor=(1.0, 0.5))
        ax.axhline(0, color="k", lw=0.6)
    ax.set_xlabel("time t [s]")
    fig.suptitle(title, fontsize=11)
    return _save(fig, path)


# --------------------------------------------------------------------------- Fig. 9
def plot_realizations(study: dict, path: str | Path, *, title: str | None = None) -> Path:
    """Fig. 9: histogram of the realizations' bounds gamma_i, the design's gamma marked.

    ``study``: ``gammas`` (list), ``gamma`` (design bound), optional ``exact``
    (exact norms of the realizations), ``kappa``.
    """
    g = np.asarray(study["gammas"], float)
    g = g[np.isfinite(g)]
    gamma = float(study["gamma"])
    fig = _figure(10.0, 4.4)
    ax = fig.add_subplot(1, 2, 1)
    ax.hist(g, bins=min(30, max(5, g.size // 5)), color="#1f77b4", edgecolor="white")
    ax.set_xlabel(r"BRL bound $\gamma_i$ of a realization")
    ax.set_ylabel("number of realizations")
    ax.set_title(f"{g.size} realizations, $\\gamma_i \\in$ [{_fmt(g.min(), 5)}, "
                 f"{_fmt(g.max(), 5)}]", fontsize=10)
    ax.ticklabel_format(axis="x", style="sci", scilimits=(-3, 4), useOffset=False)
    ax.grid(alpha=0.3)
    if g.max() >= gamma * 0.98:
        ax.axvline(gamma, color="#d62728", lw=2, label=f"design $\\gamma$ = {_fmt(gamma)}")
    wc0 = study.get("worst_case") or {}
    for key, style in (("lower", "-"), ("upper", "--")):
        v = wc0.get(key)
        if v is not None and math.isfinite(float(v)):
            ax.axvline(float(v), color="k", ls=style, lw=1.2,
                       label=f"worst case, {key} bound {_fmt(v, 4)}")
    if ax.get_legend_handles_labels()[0]:
        ax.legend(fontsize=8)
    ax2 = fig.add_subplot(1, 2, 2)
    ax2.plot(g, np.random.default_rng(0).uniform(-0.3, 0.3, g.size), "o", ms=3,
             color="#1f77b4", alpha=0.6, label=r"BRL bounds $\gamma_i$ (vertical jitter)")
    ax2.axvline(gamma, color="#d62728", lw=2, label=f"design bound $\\gamma$ = {_fmt(gamma)}")
    top = max(gamma, float(g.max()))
    if study.get("exact") is not None:
        ex = np.asarray(study["exact"], float)
        ex = ex[np.isfinite(ex)]
        ax2.plot(ex, np.random.default_rng(1).uniform(0.7, 1.3, ex.size), "x", ms=3,
                 color="#2ca02c", alpha=0.6, label=r"exact $\|G_i\|_\infty$")
        if ex.size:
            top = max(top, float(ex.max()))
    wc = study.get("worst_case") or {}
    for key, style, lab in (("lower", "-", "worst case, lower bound"),
                            ("upper", "--", "worst case, upper bound")):
        v = wc.get(key)
        if v is not None and math.isfinite(float(v)):
            ax2.axvline(float(v), color="k", ls=style, lw=1.2, label=f"{lab} = {_fmt(v, 4)}")
            top = max(top, float(v))
    ax2.set_xlim(0, 1.1 * top)
    ax2.set_yticks([])
    ax2.set_ylim(-1, 2)
    ax2.set_xlabel(r"H$_\infty$ bound (linear scale, from 0)")
    ax2.set_title(f"design $\\gamma$ / mean $\\gamma_i$ = {_fmt(gamma / g.mean())}", fontsize=10)
    ax2.legend(fontsize=8, loc="upper center")
    ax2.grid(alpha=0.3, axis="x")
    scale = study.get("uncertainty_scale", 1.0)
    sc = "" if scale in (None, 1.0) else f", M blocks scaled by {_fmt(scale)}"
    who = study.get("design", "robust")
    fig.suptitle(title or (f"Fig. 9: BRL bounds of random realizations, {who} design's K "
                           f"($\\|F_i\\|_2 \\leq$ {study.get('kappa', 1):g}{sc})"),
                 fontsize=11)
    return _save(fig, path)


# -------------------------------------------------------------------------- Fig. 10
def plot_kappa(sweep: dict, path: str | Path, *, title: str | None = None) -> Path:
    """Fig. 10: gamma_i against the uncertainty scale kappa (same K, designed for kappa = 1).

    ``sweep``: ``kappas`` (list), ``gammas`` (list of lists, one per kappa),
    ``gamma`` (design bound), optional ``spread`` and ``fit`` (``slope``, ``intercept``,
    ``r2``) of the spread against kappa.
    """
    fig = _figure(10.0, 4.4)
    ax = fig.add_subplot(1, 2, 1)
    kap = np.asarray(sweep["kappas"], float)
    for k, gs in zip(kap, sweep["gammas"], strict=True):
        gs = np.asarray(gs, float)
        ax.plot(np.full(gs.size, k), gs, "o", ms=3, color="#1f77b4", alpha=0.5)
    allg = np.concatenate([np.asarray(g, float) for g in sweep["gammas"]] or [np.zeros(0)])
    ttl = "bounds of the realizations"
    if sweep.get("gamma") is not None:
        gam = float(sweep["gamma"])
        if allg.size and gam <= 1.5 * float(allg.max()):
            ax.axhline(gam, color="#d62728", lw=1.5,
                       label=f"design $\\gamma$ = {_fmt(gam)} (for $\\kappa$ = 1)")
            ax.legend(fontsize=8)
        else:
            ttl += f" (design $\\gamma$ = {_fmt(gam)}, far above)"
    wcs = sweep.get("worst_case") or []
    if wcs:
        kw = np.array([w["kappa"] for w in wcs], float)
        lo = np.array([w["lower"] for w in wcs], float)
        up = np.array([w["upper"] for w in wcs], float)
        ok = np.isfinite(lo) & np.isfinite(up)
        ax.fill_between(kw[ok], lo[ok], up[ok], color="0.6", alpha=0.4,
                        label="worst case: [lower, upper] bound")
        ax.plot(kw[ok], lo[ok], "k-", lw=1)
        ax.plot(kw[ok], up[ok], "k--", lw=1)
        if (~ok).any():
            ttl += rf"; unbounded (destabilizing F) at $\kappa$ = {_fmt(float(kw[~ok].min()))}"
        ax.legend(fontsize=8)
    ax.set_xlabel(r"uncertainty scale $\kappa$ ($\|F_i\|_2 \leq \kappa$)")
    ax.set_ylabel(r"BRL bound $\gamma_i$")
    ax.ticklabel_format(axis="y", useOffset=False)
    ax.set_title(ttl, fontsize=10)
    ax.grid(alpha=0.3)
    ax2 = fig.add_subplot(1, 2, 2)
    spread = np.asarray(sweep.get("spread", [np.ptp(np.asarray(g, float))
                                             for g in sweep["gammas"]]), float)
    ax2.plot(kap, spread, "o", color="k", label=r"spread $\max\gamma_i - \min\gamma_i$")
    fit = sweep.get("fit") or {}
    if fit.get("slope") is not None and math.isfinite(float(fit["slope"])):
        kk = np.linspace(0, kap.max(), 50)
        ax2.plot(kk, float(fit["slope"]) * kk + float(fit.get("intercept", 0.0)), "--",
                 color="#d62728", label=f"linear fit, $R^2$ = {_fmt(fit.get('r2'), 4)}")
    ax2.set_xlabel(r"uncertainty scale $\kappa$")
    ax2.set_ylabel(r"spread of $\gamma_i$")
    ax2.set_title("spread against $\\kappa$", fontsize=10)
    ax2.ticklabel_format(axis="y", style="sci", scilimits=(-3, 4))
    ax2.legend(fontsize=8)
    ax2.grid(alpha=0.3)
    fig.suptitle(title or "Fig. 10: realizations of the uncertain model for growing $\\kappa$",
                 fontsize=11)
    return _save(fig, path)


# ---------------------------------------------------------------------- Figs. 11, 12
def plot_alpha_sweep(sweep: dict, path: str | Path, *, title: str | None = None) -> Path:
    """Figs. 11-12: ``||K||_F`` (log, blue) and ``gamma`` (red) against ``alpha`` (log).

    Failed designs of the sweep are marked with grey crosses on the alpha axis.
    """
    a = np.asarray(sweep["alpha"], float)
    ok = np.asarray(sweep["ok"], bool)
    kf = np.asarray(sweep["gain_fro"], float)
    g = np.asarray(sweep["gamma"], float)
    fig = _figure(8.0, 4.6)
    ax = fig.add_subplot(1, 1, 1)
    ax.loglog(a[ok], kf[ok], "o-", color="#1f77b4", label=r"$\|K\|_F$ (left, log)")
    ax.set_xlabel(r"$\alpha$ (weight of $\gamma$; log scale)")
    ax.set_ylabel(r"$\|K\|_F$ (log scale)", color="#1f77b4")
    ax.tick_params(axis="y", which="both", colors="#1f77b4")
    ax.grid(alpha=0.3, which="both")
    ax2 = ax.twinx()
    ax2.semilogx(a[ok], g[ok], "s-", color="#d62728", label=r"$\gamma$ (right)")
    if "hinf_norm" in sweep:
        hn = np.asarray(sweep["hinf_norm"], float)
        ax2.semilogx(a[ok], hn[ok], "^:", color="#ff9896", label=r"exact $\|G\|_\infty$ (right)")
    ax2.set_ylabel(r"attenuation bound $\gamma$", color="#d62728")
    ax2.tick_params(axis="y", colors="#d62728")
    if (~ok).any():
        ax.plot(a[~ok], np.full((~ok).sum(), np.nanmin(kf[ok]) if ok.any() else 1.0), "x",
                color="0.4", ms=9, mew=2, label="design failed (see report)")
    lines = ax.get_legend_handles_labels()
    lines2 = ax2.get_legend_handles_labels()
    ax.legend(lines[0] + lines2[0], lines[1] + lines2[1], fontsize=8, loc="center left")
    beta = sweep.get("beta")
    fig.suptitle(title or f"regularization sweep of problem (14), $\\beta$ = {beta:g}",
                 fontsize=11)
    return _save(fig, path)


# -------------------------------------------------------------------------- Pareto
def plot_pareto(pareto: dict, path: str | Path, *, alpha_sweep: dict | None = None,
                title: str | None = None) -> Path:
    """Gamma, exact norm and steady-state error against the gain / torque bound.

    ``pareto``: ``rows`` (from :func:`hinfwalk.design.api.pareto_sweep`), with
    ``bound`` (``"max_gain"`` / ``"max_torque"``), ``value``, ``feasible``, ``gamma``,
    ``hinf_norm``, ``steady_state_error``, ``gain_norm_2``. With ``alpha_sweep`` the
    alpha slider's (``||K||_2``, gamma) points are drawn beside for comparison.
    """
    rows = pareto.get("rows", [])
    kinds = [k for k in ("max_gain", "max_torque") if any(r["bound"] == k for r in rows)]
    ncol = max(len(kinds), 1) + (1 if alpha_sweep else 0)
    fig = _figure(5.0 * ncol, 4.6)
    xlabel = {"max_gain": r"gain bound $k_{max}$ on $\|K\|_2$",
              "max_torque": r"torque bound $u_{max}$ [N m]"}
    for c, kind in enumerate(kinds):
        ax = fig.add_subplot(1, ncol, c + 1)
        rs = [r for r in rows if r["bound"] == kind]
        feas = [r for r in rs if r.get("feasible")]
        x = np.array([r["value"] for r in feas], float)
        if feas:
            ax.loglog(x, [r["gamma"] for r in feas], "s-", color="#d62728",
                      label=r"design bound $\gamma$")
            ax.loglog(x, [r["hinf_norm"] for r in feas], "^-", color="#ff7f0e",
                      label=r"exact $\|G\|_\infty$")
            ax.loglog(x, [max(r["steady_state_error"], 1e-300) for r in feas], "o-",
                      color="#1f77b4", label=r"steady-state error $\|r(\infty)\|$")
        bad = [r["value"] for r in rs if not r.get("feasible")]
        if bad:
            ax.plot(bad, np.full(len(bad), ax.get_ylim()[0] if feas else 1.0), "x", color="0.3",
                    ms=9, mew=2, label="infeasible")
        vals = np.array([r["value"] for r in rs], float)
        if vals.size and vals.max() / vals.min() > 12:
            ax.set_xscale("log")
            ax.xaxis.set_minor_formatter(NullFormatter())
            ax.set_xlabel(xlabel[kind] + " (log)")
        else:
            ax.set_xscale("linear")
            ax.set_xlabel(xlabel[kind])
        ax.set_ylabel("attenuation / error (log)")
        ax.grid(alpha=0.3, which="both")
        ax.legend(fontsize=8)
        ax.set_title("bounded " + ("gain" if kind == "max_gain" else "torque over the ellipsoid"),
                     fontsize=10)
    if alpha_sweep:
        ax = fig.add_subplot(1, ncol, ncol)
        ok = np.asarray(alpha_sweep["ok"], bool)
        k2 = np.asarray(alpha_sweep.get("gain_2", alpha_sweep["gain_fro"]), float)[ok]
        g = np.asarray(alpha_sweep["gamma"], float)[ok]
        hn = np.asarray(alpha_sweep.get("hinf_norm", g), float)[ok]
        ax.loglog(k2, g, "s-", color="#d62728", label=r"$\gamma$ ($\alpha$ slider)")
        ax.loglog(k2, hn, "^-", color="#ff7f0e", label=r"exact $\|G\|_\infty$ ($\alpha$ slider)")
        for a_, x_, y_ in zip(np.asarray(alpha_sweep["alpha"], float)[ok], k2, g, strict=True):
            ax.annotate(f"α={a_:.0e}", (x_, y_), fontsize=6, textcoords="offset points",
                        xytext=(3, 3))
        if kinds and any(r.get("feasible") for r in rows if r["bound"] == "max_gain"):
            feas = [r for r in rows if r["bound"] == "max_gain" and r.get("feasible")]
            ax.loglog([r.get("gain_norm_2") or r["value"] for r in feas],
                      [r["gamma"] for r in feas], "o--", color="#2ca02c",
                      label=r"$\gamma$ (gain bound)")
        ax.set_xlabel(r"achieved $\|K\|_2$ (log)")
        ax.set_ylabel(r"$\gamma$ (log)")
        ax.grid(alpha=0.3, which="both")
        ax.legend(fontsize=8)
        ax.set_title(rf"$\alpha$ slider ($\beta$ = {alpha_sweep.get('beta', 0):g}) "
                     "against the gain bound", fontsize=10)
    fig.suptitle(title or "Pareto front of the gain-bounded design", fontsize=11)
    return _save(fig, path)


# ------------------------------------------------------------------ all figures
def plot_robot_summary(robot: dict, path: str | Path, *, scenario: str = "offset") -> Path:
    """Steady-state error and peak torque per design on each robot engine (one scenario),
    every design at the same rate, delay and torque limit; a design that fell is marked."""
    rows = [r for r in robot.get("rows", []) if r.get("scenario") == scenario]
    engines = sorted({r["engine"] for r in rows})
    names = list(dict.fromkeys(r["design"] for r in rows))
    if not rows:
        raise ValueError(f"no robot runs of scenario {scenario!r}")
    st = robot.get("settings") or {}
    fig = _figure(11.0, 7.0)
    axs = fig.subplots(2, 1, sharex=True)
    w = 0.8 / max(len(engines), 1)
    x = np.arange(len(names))
    for j, eng in enumerate(engines):
        by = {r["design"]: r for r in rows if r["engine"] == eng}
        ss_v = [by[n]["ss_error"] if n in by and by[n]["ss_error"] is not None else np.nan
                for n in names]
        pk = [by[n]["peak_torque"] if n in by else np.nan for n in names]
        axs[0].bar(x + j * w, ss_v, w, label=eng, color=_STATE_COLORS[j])
        axs[1].bar(x + j * w, pk, w, label=eng, color=_STATE_COLORS[j])
        for i, n in enumerate(names):
            if n in by and by[n]["diverged"]:
                axs[0].text(x[i] + j * w, 1e-6, "fell", rotation=90, ha="center", va="bottom",
                            fontsize=8, color="r")
    axs[0].set_yscale("log")
    axs[0].set_ylim(bottom=1e-6)
    axs[0].set_ylabel("steady-state error ||r|| (last 0.5 s)")
    axs[1].set_ylabel("peak torque [N m]")
    lim = st.get("torque_limit_Nm")
    if lim:
        axs[1].axhline(lim, color="k", ls="--", lw=1, label=f"torque limit {lim:g} N m")
    axs[1].set_xticks(x + w * (len(engines) - 1) / 2)
    axs[1].set_xticklabels(names, rotation=30, ha="right", fontsize=8)
    for a in axs:
        a.grid(alpha=0.3, axis="y")
        a.legend(fontsize=8)
    fig.suptitle(f"Every design on the robot, scenario '{scenario}': "
                 f"{_fmt(st.get('rate_hz'))} Hz, {st.get('delay_samples', 1)} sample of delay, "
                 f"torque limit {_fmt(lim) if lim else 'none'}")
    fig.tight_layout()
    return _save(fig, path)


def plot_robot_responses(robot: dict, path: str | Path) -> Path:
    """``||r(t)||`` and the largest torque of every design's ``offset`` run (the sampled
    loop on the robot), one column per engine."""
    resp = robot.get("responses") or {}
    if not resp:
        raise ValueError("no recorded responses")
    import matplotlib

    plt_cm = matplotlib.colormaps["tab20"]
    engines = sorted(resp)
    fig = _figure(6.0 * len(engines), 7.0)
    axs = np.atleast_2d(fig.subplots(2, len(engines), sharex=True, squeeze=False))
    for j, eng in enumerate(engines):
        for i, (name, d) in enumerate(resp[eng].items()):
            c = plt_cm(i)
            lab = name + (" (fell)" if d.get("diverged") else "")
            axs[0, j].semilogy(d["t"], np.maximum(d["r_norm"], 1e-12), color=c, lw=1, label=lab)
            axs[1, j].plot(d["t"], d["u_max"], color=c, lw=1, label=lab)
        axs[0, j].set_title(f"{eng}: offset feet")
        axs[0, j].set_ylabel("||r(t)||")
        axs[1, j].set_ylabel("max_i |u_i(t)| [N m]")
        axs[1, j].set_xlabel("time t [s]")
        axs[0, j].legend(fontsize=7, ncol=2)
        for a in axs[:, j]:
            a.grid(alpha=0.3)
    fig.suptitle("Sampled-loop responses on the robot (every design at the same rate, "
                 "delay and torque limit)")
    fig.tight_layout()
    return _save(fig, path)


def figure_tasks(results: dict, out: str | Path
                 ) -> tuple[list[tuple[str, Callable[[], None]]], dict[str, str]]:
    """The figures that the results allow, as ``(key, draw)`` pairs in the report's order
    (``draw()`` writes ``out / FIGURES[key]``), and the ones they do not allow, with why.

    Parameters
    ----------
    results : dict
        :func:`hinfwalk.experiments.paper.run_all`'s output (with ``_arrays``).
    out : path
        The folder the figures are written into.

    Returns
    -------
    tasks : list of (str, callable)
        figure key and the call that draws it.
    skipped : dict
        figure key -> why it is not drawn.
    """
    out = Path(out)
    arrays = results.get("_arrays", {})
    resp = arrays.get("responses", {})
    tasks: list[tuple[str, Callable[[], None]]] = []
    skipped: dict[str, str] = {}

    def draw(key: str, fn, *args, **kw) -> None:
        tasks.append((key, functools.partial(fn, *args, out / FIGURES[key], **kw)))

    model = results.get("model") or {}
    if model.get("pose"):
        draw("fig2", plot_robot, model["pose"], offset=model.get("contact_offset_m"),
             params=model.get("parameters"))
    else:
        skipped["fig2"] = "the model has no pose"
    labels = {n: d.get("label", n) for n, d in (results.get("designs") or {}).items()}
    rho_n = model.get("rho_norm", float("nan"))
    for key, name in (("fig3", "proposed"), ("fig4", "clqr")):
        if name in resp:
            draw(key, plot_response, resp[name]["none"],
                 title=f"Fig. {key[3:]}: active-state errors, {labels.get(name, name)}",
                 note=f"static states rho from a foot offset, ||rho|| = {rho_n:.3g}; "
                      "model known exactly")
        else:
            skipped[key] = f"design '{name}' not available"
    for kin, kresp, dname in (("fig5", "fig6", "sines"), ("fig7", "fig8", "square")):
        if "proposed" in resp:
            r = dict(resp["proposed"][dname])
            draw(kin, plot_disturbance_input, r,
                 title=f"Fig. {kin[3:]}: disturbance added on top of the static states")
            panels = {n: {**resp[n][dname], "label": labels.get(n, n)}
                      for n in ("proposed", "proposed_conditioned", "clqr")
                      if dname in resp.get(n, {})}
            draw(kresp, plot_disturbance_response, panels,
                 title=f"Fig. {kresp[3:]}: active-state errors under "
                       f"{resp['proposed'][dname].get('formula', dname)}")
        else:
            skipped[kin] = skipped[kresp] = "design 'proposed' not available"
    rz = results.get("realizations") or {}
    if rz.get("available") and rz.get("gammas"):
        draw("fig9", plot_realizations, rz)
    else:
        skipped["fig9"] = rz.get("reason", "realization study not available")
    kz = results.get("kappa_sweep") or {}
    if kz.get("available"):
        draw("fig10", plot_kappa, kz)
    else:
        skipped["fig10"] = kz.get("reason", "kappa sweep not available")
    sweeps = results.get("alpha_sweeps") or []
    for key, beta in (("fig11", 1e-3), ("fig12", 1e-2)):
        sw = next((s for s in sweeps if abs(s["beta"] - beta) < 1e-12), None)
        if sw is not None and any(sw["ok"]):
            draw(key, plot_alpha_sweep, sw,
                 title=f"Fig. {key[3:]}: effect of alpha on problem (14) with cond(P) <= 1e3, "
                       f"beta = {beta:g}")
        else:
            skipped[key] = f"no successful design in the alpha sweep at beta = {beta:g}"
    par = results.get("pareto") or {}
    if par.get("rows"):
        draw("pareto", plot_pareto, par, alpha_sweep=sweeps[0] if sweeps else None)
    else:
        skipped["pareto"] = par.get("error", "Pareto sweep not available")
    pm = results.get("paper_model") or {}
    if pm.get("available"):
        from hinfwalk.experiments.paper_model import plot_paper_model

        draw("paper_model", plot_paper_model, pm)
    else:
        skipped["paper_model"] = pm.get("reason", "paper's-model section not available")
    rob = results.get("robot") or {}
    if rob.get("available") and rob.get("rows"):
        draw("robot_ss", plot_robot_summary, rob)
        draw("robot_responses", plot_robot_responses, rob)
    else:
        skipped["robot_ss"] = skipped["robot_responses"] = rob.get(
            "reason", "robot section not available")
    return tasks, skipped


def _draw_all(tasks: Sequence[tuple[str, Callable[[], None]]]
              ) -> tuple[list[str], dict[str, str]]:
    """Run the draws; the keys written and the failures (one figure's failure is reported,
    not fatal)."""
    done: list[str] = []
    failed: dict[str, str] = {}
    for key, fn in tasks:
        try:
            fn()
            done.append(key)
        except Exception as exc:  # noqa: BLE001
            failed[key] = f"{type(exc).__name__}: {exc}"
    return done, failed


def _child_draws(tasks, conn) -> None:
    """In the forked process: draw ``tasks``, send back what was written and what failed.

    SIGTERM ends it at once (not through a handler inherited from the parent), so that
    its exit code tells the parent that the run is being stopped."""
    release_term()
    try:
        conn.send(_draw_all(tasks))
    finally:
        conn.close()


def make_figures(results: dict, out: str | Path, progress=None, *, fork: bool = False,
                 then: Callable[[], None] | None = None
                 ) -> tuple[dict[str, str], dict[str, str]]:
    """Write every figure that the results allow into ``out``.

    Parameters
    ----------
    results : dict
        :func:`hinfwalk.experiments.paper.run_all`'s output (with ``_arrays``).
    out : path
        The folder.
    progress : callable, optional
        Told the name of each figure written.
    fork : bool
        Draw two thirds of the figures in a forked process while this one draws the rest
        and runs ``then`` (the same figures, the same files: drawing is most of the
        figures' time and needs nothing from the other process); where the platform
        cannot fork, or the child dies, this process draws them.
    then : callable, optional
        Run in this process after its share of the figures (with ``fork``: while the
        child still draws), e.g. the figures of the sections that keep state here.

    Returns
    -------
    written : dict
        figure key -> file name, in the report's order.
    skipped : dict
        figure key -> why it was not drawn.
    """
    import multiprocessing

    tasks, skipped = figure_tasks(results, out)
    child, conn = None, None
    mine = tasks
    if fork and len(tasks) > 2 and "fork" in multiprocessing.get_all_start_methods():
        theirs = [t for i, t in enumerate(tasks) if i % 3 != 2]
        mine = [t for i, t in enumerate(tasks) if i % 3 == 2]
        ctx = multiprocessing.get_context("fork")
        conn, child_end = ctx.Pipe(duplex=False)
        child = ctx.Process(target=_child_draws, args=(theirs, child_end), daemon=True)
        with term_held():
            child.start()
        child_end.close()
    done, failed = _draw_all(mine)
    if then is not None:
        then()
    if child is not None:
        try:
            got, bad = conn.recv()
        except EOFError:  # the child died: its share is drawn here, unless SIGTERM ended
            # it: then the run is being stopped and this process gets the signal too
            child.join()
            pass_on_stop(child.exitcode)
            got, bad = _draw_all(theirs)
        child.join()
        conn.close()
        done, failed = done + got, {**failed, **bad}
    order = {k: i for i, (k, _) in enumerate(tasks)}
    written = {k: FIGURES[k] for k in sorted(done, key=order.get)}
    for k in sorted(failed, key=order.get):
        skipped[k] = failed[k]
    if progress:
        for k in written:
            progress(f"figure {FIGURES[k]}")
    return written, skipped
