"""Table 2 (steady-state error, decision variables, solver times of both SDP solvers)
and its claims: decision variables, solver time, steady-state error, CLQR weights, and
the cost exponent over every SDP design of the run."""

from __future__ import annotations

import math
import warnings
from collections.abc import Callable
from typing import Any

import numpy as np

from hinfwalk.errors import HinfwalkError
from hinfwalk.experiments.sections.records import Claim, _f, _get, collector
from hinfwalk.experiments.sections.settings import PAPER

__all__ = ["GAMMA_AGREE_RTOL", "solver_comparison", "table2", "table2_claims", "cost_claims"]

#: Relative gamma difference within which the native solver and CVXPY+Clarabel are said
#: to agree. Both stop at relative gaps of ~1e-8; on a well-posed optimum their gammas then
#: agree to ~1e-6 (docs/solver.md, "Benchmark": 1.5e-6 hinf, 1.9e-6 robust on the flat
#: quadruped), but where gamma sits on a flat optimum of the objective (the max_gain
#: design: objective to 1.2e-4, gamma to 5.8e-5 there) only the objective is pinned down.
GAMMA_AGREE_RTOL = 1e-4


def _solver_run(ctrls: list) -> dict[str, Any]:
    """The first of repeated solves of one problem, with the median times of all."""
    ctrl = ctrls[0]
    s = ctrl.solver
    return {"solver": s.name, "status": s.status,
            "solve_time_s": float(np.median([c.solver.solve_time_s for c in ctrls])),
            "wall_time_s": float(np.median([c.solver.wall_time_s for c in ctrls])),
            "repeats": len(ctrls), "iterations": s.iterations,
            "n_solves": int(getattr(s, "n_solves", 1)), "gamma": float(ctrl.gamma),
            "certificate_valid": all(bool(c.certificate.valid) for c in ctrls),
            "objective_value": ctrl.extra.get("objective_value")}


def solver_comparison(designs: dict, progress: Callable[[str], None] | None = None,
                      repeats: int = 1) -> dict[str, dict[str, Any]]:
    """Table 2's solver columns: each SDP design solved by both SDP solvers.

    Every ``hinf`` / ``robust`` design of :func:`run_designs` is designed again, on
    the same model (the uncertainty scale it was certified at) with the same options,
    ``repeats`` times by each solver in turn: the native interior-point solver
    (``solver="native"``) and CVXPY+Clarabel (``solver="CLARABEL"``). Both are timed here,
    after the designs stage has paid the one-off costs (imports, first calls), so that
    neither solver's time includes them; the times are the medians over the repeats.
    The observer-based baseline (13 SDPs, run with the run's solver; its native /
    Clarabel comparison is ``benchmarks/bench_observer.py``) and CLQR (a Riccati
    equation) have no second run.

    Returns
    -------
    dict
        name -> ``{"native": run, "clarabel": run, "gamma_rel_diff",
        "objective_rel_diff", "gamma_agree" (within :data:`GAMMA_AGREE_RTOL`),
        "both_valid", "time_ratio_native_over_clarabel"}``, each run ``{"solver",
        "status", "solve_time_s", "wall_time_s" (``hinfwalk.design`` end to end,
        certificate included), "repeats", "iterations", "n_solves", "gamma",
        "certificate_valid", "objective_value"}``; ``{"error": ...}`` where a solver
        failed on the problem.
    """
    from hinfwalk.design import design
    from hinfwalk.design.backends import native
    from hinfwalk.design.backends.native import kernel

    # the native times are the compiled iteration's: a compile started in the background
    # by the designs stage is waited for (the numpy loop answered the designs meanwhile)
    if kernel.AVAILABLE:
        kernel.wait_for_background()
        native.warm_up()

    out: dict[str, dict[str, Any]] = {}
    for name, entry in designs.items():
        if entry.get("method") not in ("hinf", "robust") or not entry.get("ok"):
            continue
        kw = {k: v for k, v in entry.get("options", {}).items() if k != "solver"}
        runs: dict[str, list] = {"native": [], "clarabel": []}
        failed = None
        for _ in range(max(1, int(repeats))):
            for key, sname in (("native", "native"), ("clarabel", "CLARABEL")):
                try:
                    with warnings.catch_warnings():
                        warnings.simplefilter("ignore")  # the first run recorded the warnings
                        runs[key].append(design(entry["model"], entry["method"], solver=sname,
                                                **kw))
                except HinfwalkError as exc:
                    failed = f"{sname}: {type(exc).__name__}: {exc}"[:400]
                    break
            if failed is not None:
                break
        if failed is not None:
            out[name] = {"error": failed}
            continue
        first = {k: v[0] for k, v in runs.items()}
        g_n, g_c = float(first["native"].gamma), float(first["clarabel"].gamma)
        rel = abs(g_n - g_c) / max(abs(g_n), abs(g_c), 1e-300)
        o_n = first["native"].extra.get("objective_value")
        o_c = first["clarabel"].extra.get("objective_value")
        obj_rel = (abs(o_n - o_c) / max(abs(o_n), abs(o_c), 1e-300)
                   if o_n is not None and o_c is not None else None)
        row: dict[str, Any] = {k: _solver_run(c) for k, c in runs.items()}
        row.update(
            gamma_rel_diff=rel,
            objective_rel_diff=obj_rel,
            gamma_agree=bool(rel <= GAMMA_AGREE_RTOL),
            both_valid=bool(row["native"]["certificate_valid"]
                            and row["clarabel"]["certificate_valid"]),
            time_ratio_native_over_clarabel=(
                row["native"]["solve_time_s"] / row["clarabel"]["solve_time_s"]
                if row["clarabel"]["solve_time_s"] > 0 else None),
        )
        out[name] = row
        if progress:
            progress(f"solvers {name}: native {row['native']['solve_time_s'] * 1e3:.2f} ms, "
                     f"Clarabel {row['clarabel']['solve_time_s'] * 1e3:.2f} ms, gamma "
                     f"relative difference {rel:.2e}")
    return out


def table2(designs: dict, resp: dict, comparison: dict | None = None) -> dict[str, Any]:
    """Table 2: steady-state error, decision variables and solver time per design.

    The steady-state error is ``||r(t_end)||`` of the simulated response to ``rho``
    (``d = 0``) after the transients have decayed, beside the closed form
    ``||C (A_r + B K)^{-1} A_rho rho||``. ``comparison`` (from
    :func:`solver_comparison`) adds each SDP design's ``solvers`` entry: the native
    solver's and CVXPY+Clarabel's times on the same problem.
    """
    rows: dict[str, Any] = {}
    comparison = comparison or {}
    for name, entry in designs.items():
        row: dict[str, Any] = {"label": entry["label"], "ok": entry["ok"]}
        if name in comparison:
            row["solvers"] = comparison[name]
        if entry["ok"]:
            s = entry["summary"]
            r = resp.get(name, {}).get("none", {}).get("summary", {})
            row.update(
                steady_state_error=r.get("z_final"),
                steady_state_error_closed_form=r.get("z_steady_closed_form"),
                t_end_s=r.get("t_end"),
                transients_decayed=r.get("transients_decayed"),
                n_variables=s["solver"]["n_variables"],
                solve_time_s=s["solver"]["solve_time_s"],
                wall_time_s=s["solver"]["wall_time_s"],
                n_solves=s["solver"]["n_solves"],
                iterations=s["solver"]["iterations"],
                solver=s["solver"]["name"],
                status=s["solver"]["status"],
                gamma=s["gamma"],
                hinf_norm=s["certificate"]["hinf_norm"],
                gain_fro=s["gain_fro"],
                stable_at_rate=(s["certificate"]["sampled"] or {}).get("stable"),
                uncertainty_scale=entry.get("uncertainty_scale", 1.0),
            )
        else:
            row["error"] = entry["error"]
        rows[name] = row
    return {"rows": rows, "paper": {k: PAPER[k] for k in
                                    ("n_variables", "solve_time_s", "steady_state_error")}}


def table2_claims(results: dict[str, Any]) -> list[Claim]:
    """The claims of Table 2: decision variables, solver time, steady-state error, CLQR
    weights.
    """
    t2 = _get(results, "table2", "rows", default={})
    out: list[Claim] = []
    add = collector(out)

    nv = {k: _get(t2, k, "n_variables") for k in ("proposed", "clqr", "observer")}
    ok = None
    why = "a design is missing"
    if nv["proposed"] is not None and nv["observer"] is not None:
        ok = nv["proposed"] == PAPER["n_variables"]["proposed"] and nv["observer"] > 2 * nv[
            "proposed"]
        why = (f"proposed {nv['proposed']} (paper 62: CVXPY counts P 6x6, U 4x6, gamma, eta); "
               f"our CLQR solves the Riccati equation, not an SDP ({nv['clqr']} SDP variables); "
               f"our observer rebuild of [26] has {nv['observer']} "
               f"({_f(nv['observer'] / max(nv['proposed'], 1))}x the proposed, paper 6x)")
    add("n_variables", "CVXPY-counted decision variables: proposed / CLQR / observer-based",
        "62 / 60 / 369", " / ".join(str(nv[k]) for k in ("proposed", "clqr", "observer")), ok, why)

    st = {k: _get(t2, k, "solve_time_s") for k in ("proposed", "clqr", "observer")}
    ok, why = None, "a design is missing"
    if st["proposed"] is not None and st["observer"] is not None:
        r_obs = st["observer"] / st["proposed"] if st["proposed"] else math.nan
        ok = bool(r_obs > 10)
        solver = _get(t2, "proposed", "solver")
        why = (f"with {solver} (not MOSEK) the observer-based design takes {_f(r_obs)}x the "
               f"proposed one's solver time (paper 280x; it sums its "
               f"{_get(t2, 'observer', 'n_solves')} grid SDPs)")
        if st["clqr"]:
            why += (f"; the proposed takes {_f(st['proposed'] / st['clqr'])}x CLQR (paper 5x), "
                    "but our CLQR is a Riccati solve, not an SDP, so that ratio is not comparable")
    add("solve_time", "solver time: proposed / CLQR / observer-based",
        "0.103 s / 0.022 s / 28.207 s", " / ".join(f"{_f(st[k])} s" if st[k] is not None
                                                   else "n/a" for k in st), ok, why)

    ss = {k: _get(t2, k, "steady_state_error") for k in ("proposed", "clqr", "observer")}
    ok, why = None, "a design is missing"
    if ss["proposed"] is not None and ss["clqr"] is not None:
        ratio = ss["clqr"] / max(ss["proposed"], 1e-300)
        ok = bool(ratio > 10)
        why = (f"CLQR leaves {_f(ratio)}x the error of problem (14) (paper 58x), whose gain "
               f"||K||_F = {_f(_get(t2, 'proposed', 'gain_fro'))} is far larger than the paper's "
               "must have been")
        for var, text in (("proposed_conditioned", "with cond(P) <= 1e3 (library default)"),
                          ("proposed_rate", "with the poles in |lambda| <= "
                           f"{_f(_get(results, 'settings', 'max_pole'))} rad/s")):
            v = _get(t2, var, "steady_state_error")
            if v is not None:
                r = ss["clqr"] / max(v, 1e-300)
                rel = f"{_f(r)}x below CLQR" if r >= 1 else f"{_f(1 / r)}x above CLQR"
                why += (f"; {text} the error is {_f(v)} ({rel}, "
                        f"||K||_F = {_f(_get(t2, var, 'gain_fro'))})")
        if ss["observer"] is not None:
            why += ("; the observer-based design, which compensates rho, leaves "
                    f"{_f(ss['observer'])} "
                    f"({'below' if ss['observer'] < ss['proposed'] else 'above'} problem (14), "
                    "paper below)")
    add("steady_state", "steady-state error ||r(inf)||, ||rho|| = 0.412: proposed / CLQR / "
        "observer-based", "0.0036 / 0.2094 / 0.0007",
        " / ".join(_f(ss[k]) for k in ss), ok, why)

    opts = _get(results, "designs", "clqr", "options", default={}) or {}
    add("clqr_weights", "CLQR weights", "Q = 2000 I6, R = 0.5 I (I4: B has 4 columns)",
        "Q = 2000 I6, R = 0.5 I4 (the defaults of method 'clqr')",
        True if _get(results, "designs", "clqr", "ok") else None,
        "same weights; the paper's text says I3x3, which cannot multiply 4 inputs" + (
            f" (options {opts})" if opts else ""))

    return out


def cost_claims(results: dict[str, Any]) -> list[Claim]:
    """The cost claim: solver time against decision variables over every SDP design of the run
    (flat and spatial).
    """
    t2 = _get(results, "table2", "rows", default={})
    sp = _get(results, "spatial", default={}) or {}
    out: list[Claim] = []
    add = collector(out)

    pts = _cost_points(t2, sp)
    exps = _fit_exponent(pts)
    ok = None if not math.isfinite(exps) else bool(3.0 <= exps <= 5.0)
    ours = (f"solver time ~ p^{_f(exps)} fitted over {len(pts)} SDP designs ("
            + ", ".join(f"{name}: p = {p}, {_f(t)} s" for name, p, t in pts) + ")")
    why = ("not enough SDP designs to fit" if ok is None else
           f"fitted exponent {_f(exps)} {'within' if ok else 'outside'} [3, 5]; small problems "
           "are dominated by the solver's fixed costs, so the fit is rough")
    add("cost", "computational cost grows as O(p^4) in the decision variables p",
        "O(p^4)", ours, ok, why)
    return out


def _cost_points(t2: dict, sp: dict) -> list[tuple[str, int, float]]:
    """(name, decision variables, solver time per SDP) of every SDP design of the run."""
    pts = []
    for name in ("proposed", "robust", "observer"):
        r = _get(t2, name) or {}
        if r.get("ok") and r.get("n_variables") and r.get("solve_time_s"):
            pts.append((name, int(r["n_variables"]),
                        float(r["solve_time_s"]) / max(int(r.get("n_solves") or 1), 1)))
    for name, d in (_get(sp, "designs", default={}) or {}).items():
        if isinstance(d, dict) and d.get("n_variables") and d.get("solve_time_s"):
            pts.append((f"spatial {name}", int(d["n_variables"]), float(d["solve_time_s"])))
    return pts


def _fit_exponent(pts: list[tuple[str, int, float]]) -> float:
    """Least-squares slope of log(time) against log(p)."""
    p = np.array([x[1] for x in pts], float)
    t = np.array([x[2] for x in pts], float)
    ok = (p > 0) & (t > 0)
    p, t = p[ok], t[ok]
    if p.size < 2 or np.ptp(np.log(p)) < 1e-9:
        return math.nan
    return float(np.polyfit(np.log(p), np.log(t), 1)[0])

