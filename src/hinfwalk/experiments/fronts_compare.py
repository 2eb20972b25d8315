"""Two trade-off fronts read at matched effort, the report's like-for-like comparisons
and their claim rows (:mod:`hinfwalk.experiments.fronts`)."""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np

__all__ = ["COMPARISONS", "MIN_ENGINE_POINTS", "claim_rows", "compare", "engine_front_points",
           "like_for_like", "pareto_curve"]


def pareto_curve(points: Sequence[dict], effort: str, error: str) -> tuple[np.ndarray, np.ndarray]:
    """The Pareto front of the points that have both keys (positive, finite): by
    increasing effort, each point that leaves less error than every point of less effort.

    A knob need not be monotone in every effort (a DLQR weight raises ``||K||_2`` but
    first lowers, then raises the peak torque); a point that another beats on both is
    not on the front, so the front is a decreasing function of effort.
    """
    xy = sorted((float(p[effort]), float(p[error])) for p in points
                if p.get(effort) is not None and p.get(error) is not None
                and np.isfinite(p[effort]) and np.isfinite(p[error]) and p[effort] > 0)
    xs: list[float] = []
    ys: list[float] = []
    for x, y in xy:
        if xs and y >= ys[-1]:
            continue  # dominated: as much effort or more, no less error
        if xs and abs(x - xs[-1]) <= 1e-12 * x:
            ys[-1] = y
            continue
        xs.append(x)
        ys.append(y)
    return np.asarray(xs), np.asarray(ys)


def _interp(x: np.ndarray, xs: np.ndarray, ys: np.ndarray) -> np.ndarray:
    """Piecewise-linear interpolation of ``log y`` against ``log x`` (``y`` floored at
    1e-300 so that an error of zero stays comparable)."""
    return np.exp(np.interp(np.log(x), np.log(xs), np.log(np.maximum(ys, 1e-300))))


def compare(a: Sequence[dict], b: Sequence[dict], *, effort: str = "gain_norm_2",
            error: str = "ss_error_linear", grid: int = 7, tie: float = 0.05,
            names: tuple[str, str] = ("a", "b")) -> dict[str, Any]:
    """Two fronts at matched effort: which leaves less error where.

    Both fronts (their Pareto-efficient points, :func:`pareto_curve`) are read at ``grid``
    efforts spread geometrically over their common effort range, interpolating
    ``log error`` against ``log effort`` between each front's own points. Fronts with no
    common range are read as effort budgets, from the least effort both reach to the
    largest either reaches: beyond its largest effort the front that ends first keeps its
    last error (that design is within any larger budget; the matched points list it
    under ``held``). Below a front's least effort nothing is read.

    Parameters
    ----------
    a, b : sequence of dict
        The points of the two fronts (each with the keys ``effort`` and ``error``).
    effort, error : str
        The keys compared.
    grid : int
        Matched efforts read off the fronts.
    tie : float
        Relative difference under which neither is counted as better.
    names : (str, str)
        The fronts' names in the sentence.

    Returns
    -------
    dict
        ``overlap`` (the compared effort range, None when a front has no point),
        ``matched`` (``effort``,
        ``error_a``, ``error_b``, ``ratio_b_over_a`` per matched effort), ``a_wins`` /
        ``b_wins`` / ``ties`` (counts), ``dominant`` (``names[0]``, ``names[1]``,
        ``"mixed"``, ``"tie"`` or None without overlap) and ``text``.
    """
    xa, ya = pareto_curve(a, effort, error)
    xb, yb = pareto_curve(b, effort, error)
    na, nb = names
    out: dict[str, Any] = {"effort": effort, "error": error, "names": list(names)}
    if xa.size == 0 or xb.size == 0:
        out.update(overlap=None, matched=[], dominant=None,
                   text=f"{na if xa.size == 0 else nb}: no point with {effort} and {error}")
        return out
    # where both fronts have points; where they have no common range, from the least
    # effort both reach to the largest either reaches, the front that ends first keeping
    # its last error (an effort budget: a larger budget can always use that design)
    lo, hi = max(xa[0], xb[0]), min(xa[-1], xb[-1])
    if hi < lo * (1 - 1e-12):
        hi = max(xa[-1], xb[-1])
    xs = np.array([lo]) if hi <= lo * (1 + 1e-12) else np.geomspace(lo, hi, max(2, grid))
    ea, eb = _interp(xs, xa, ya), _interp(xs, xb, yb)
    matched = []
    aw = bw = ties = 0
    for x, e1, e2 in zip(xs, ea, eb, strict=True):
        ratio = float(e2 / e1) if e1 > 0 else math.inf
        if abs(e1 - e2) <= tie * max(e1, e2):
            ties += 1
            better = "tie"
        elif e1 < e2:
            aw += 1
            better = na
        else:
            bw += 1
            better = nb
        matched.append({"effort": float(x), "error_a": float(e1), "error_b": float(e2),
                        "ratio_b_over_a": ratio, "better": better,
                        "held": [side for side, xl in ((na, xa[-1]), (nb, xb[-1]))
                                 if x > xl * (1 + 1e-12)]})
    if aw and not bw:
        dominant = na
    elif bw and not aw:
        dominant = nb
    elif not aw and not bw:
        dominant = "tie"
    else:
        dominant = "mixed"
    where = []
    for side in (na, nb):
        xs_s = [m["effort"] for m in matched if m["better"] == side]
        if xs_s:
            where.append(f"{side} below {effort} {min(xs_s):.3g}..{max(xs_s):.3g}")
    mid = matched[len(matched) // 2]
    held = [f"{side} held at its largest {effort} {xl:.3g} beyond it"
            for side, xl in ((na, xa[-1]), (nb, xb[-1])) if xl < hi * (1 - 1e-12)]
    text = (f"{effort} {lo:.3g}..{hi:.3g}: " + ("; ".join(where) if where else "within "
                                                  f"{tie:.0%} everywhere")
            + f" (at {mid['effort']:.3g}: {na} {mid['error_a']:.3g}, {nb} {mid['error_b']:.3g})"
            + (f" [{'; '.join(held)}]" if held else ""))
    out.update(overlap=[float(lo), float(hi)], matched=matched, a_wins=aw, b_wins=bw,
               ties=ties, dominant=dominant, text=text)
    return out


#: The comparisons of the report: (key, H-infinity family, the other family, error key of
#: the linear front, the paper's counterpart). Integral against integral (the observer's
#: estimate of rho acts as one), no integral against no integral; with integral action the
#: DC error is zero, so the linear comparison reads the error left over the offset
#: scenario's final window.
COMPARISONS: tuple[tuple[str, str, str, str, str], ...] = (
    ("hinf_vs_dlqr", "hinf", "dlqr", "ss_error_linear",
     "H-inf far below CLQR (Table 2: 0.0036 vs 0.2094, linear model, one tuning each)"),
    ("robust_vs_dlqr", "robust", "dlqr", "ss_error_linear",
     "H-inf far below CLQR (Table 2: 0.0036 vs 0.2094, linear model, one tuning each)"),
    ("robust_integral_vs_dlqr_integral", "robust_integral", "dlqr_integral",
     "window_error_linear", "not in the paper (no integral action there)"),
    ("robust_integral_vs_observer", "robust_integral", "observer", "window_error_linear",
     "the observer-based design below the proposed one (Table 2: 0.0007 vs 0.0036)"),
)


#: Engine points each family needs before its engine front is interpolated (between two
#: far-apart points a log-log line misses the front's bend).
MIN_ENGINE_POINTS = 3


def engine_front_points(points: Sequence[dict], engine: str) -> list[dict]:
    """The points of a front run on ``engine`` that did not diverge: ``gain_norm_2``,
    the engine's ``peak_torque`` and ``ss_error``."""
    out = []
    for p in points:
        e = (p.get("engines") or {}).get(engine) or {}
        if e.get("ss_error") is not None and not e.get("diverged"):
            out.append({"gain_norm_2": p.get("gain_norm_2"), "peak_torque": e.get("peak_torque"),
                        "ss_error": e["ss_error"]})
    return out


def like_for_like(res: dict[str, Any]) -> dict[str, Any]:
    """The report's comparisons (:data:`COMPARISONS`) at matched ``||K||_2`` and peak
    torque, on the linear fronts and, where each family has two or more engine points, on
    the engines."""
    fams = res.get("families") or {}
    out: dict[str, Any] = {}
    for key, h, q, err, paper in COMPARISONS:
        if h not in fams or q not in fams:
            continue
        pa = [p for p in fams[h]["points"] if p.get("ok")]
        pb = [p for p in fams[q]["points"] if p.get("ok")]
        entry: dict[str, Any] = {"hinf_family": h, "lqr_family": q, "error": err,
                                 "paper": paper}
        for effort in ("gain_norm_2", "peak_torque"):
            entry[f"linear_{effort}"] = compare(pa, pb, effort=effort, error=err,
                                                names=(h, q))
        engines = sorted({e for p in pa + pb for e in (p.get("engines") or {})})
        for engine in engines:
            ea, eb = engine_front_points(pa, engine), engine_front_points(pb, engine)
            if min(len(ea), len(eb)) < MIN_ENGINE_POINTS:
                entry[f"{engine}_gain_norm_2"] = {
                    "effort": "gain_norm_2", "error": "ss_error", "overlap": None,
                    "matched": [], "dominant": None,
                    "text": (f"{len(ea)} / {len(eb)} engine points: too few to read the "
                             f"engine fronts at matched effort (at least "
                             f"{MIN_ENGINE_POINTS} each)")}
                continue
            entry[f"{engine}_gain_norm_2"] = compare(ea, eb, effort="gain_norm_2",
                                                     error="ss_error", names=(h, q))
        out[key] = entry
    return out


def claim_rows(fr: dict[str, Any] | None) -> list[dict[str, Any]]:
    """The steady-state claim rows of the report from the fronts (like for like, matched
    effort): keyword arguments of the report's ``add(cid, claim, paper, ours, ok, why)``.

    ``ok`` is True where the H-infinity family leaves less error at every matched
    ``||K||_2`` of the linear front, False where (D)LQR does at some matched effort, None
    without a common effort range.
    """
    if not fr or not fr.get("available"):
        reason = (fr or {}).get("reason", "the fronts were not computed")
        return [{"cid": "steady_state_fronts", "claim": "the H-inf design leaves less "
                 "steady-state error than (D)LQR at the same effort", "paper":
                 "linear model only (Table 2)", "ours": "n/a", "ok": None, "why": reason}]
    rows = []
    for key, c in (fr.get("comparisons") or {}).items():
        h, q = c["hinf_family"], c["lqr_family"]
        lab = {n: (fr["families"].get(n) or {}).get("label", n) for n in (h, q)}
        kg = c.get("linear_gain_norm_2") or {}
        kt = c.get("linear_peak_torque") or {}
        dom = kg.get("dominant")
        ok = None if dom is None else bool(dom == h)
        what = ("steady error at the end of the offset run" if c["error"] ==
                "window_error_linear" else "DC error rho -> z")
        ours = (f"linear loop, {what}, at matched ||K||_2: {kg.get('text')}; at matched "
                f"peak torque: {kt.get('text')}")
        eng = [f"{k.split('_')[0]}: {v.get('text')}" for k, v in c.items()
               if k.endswith("_gain_norm_2") and not k.startswith("linear")
               and isinstance(v, dict)]
        why = (f"dominant at matched ||K||_2: {dom or 'no common range'}; at matched peak "
               f"torque: {kt.get('dominant') or 'no common range'}"
               + ("; engines at matched ||K||_2: " + "; ".join(eng) if eng else ""))
        rows.append({"cid": f"steady_state_{key}",
                     "claim": (f"{lab[h]} leaves less steady-state error than {lab[q]} at "
                               "the same effort (the same sampled loop, like for like)"),
                     "paper": c.get("paper", "-"),
                     "ours": ours, "ok": ok, "why": why})
    return rows

