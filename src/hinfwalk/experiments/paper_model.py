"""Table 2 and the claims on the paper's own model, beside the derived flat quadruped.

:func:`paper_model_section` is one stage of ``hinfwalk reproduce``. It designs the
controllers of Table 2 on :func:`hinfwalk.model.paper.paper_model` (the authors'
``A_r``, ``A_rho``, ``B``), including the observer-based baseline exactly as the authors
set it up (:mod:`hinfwalk.design.observer_authors`), and compares in digits:

* decision variables: CVXPY's count of problem (14), of CLQR stated as an SDP in
  ``P, U`` (:func:`clqr_lmi`, checked against the Riccati gain) and of the observer LMI
  with ``l = 8`` measured outputs;
* steady-state errors ``||r(inf)||`` with ``||rho|| = 0.412``: the paper does not give the
  direction of ``rho``, so each design's whole range over directions is reported (the
  largest, the smallest over the row space of its DC gain, and 0 on its null space),
  the value along the ones vector (fixed before looking at any result), and, as a
  diagnostic only, the one direction that best fits the paper's three values at once;
* ``gamma`` of the robust design against the paper's 0.092, at the default weights and at
  the ``alpha`` for which ``gamma = 0.092`` (the paper's ``alpha`` is not given), and the
  spread of the realization bounds ``gamma_i`` against ``[0.02167, 0.02178]``;
* how much all of it moves over random sign patterns of Appendix A's uncertainty blocks
  (their signs are not published);
* the notebook's observer result (``gamma = 0.0625``) re-solved, certified by the exact
  norm, and in the other order of the basis (the re-solves' 0.176).

Returns plain data; the report renders it (:func:`hinfwalk.experiments.report`).
"""

from __future__ import annotations

import math
import time
import warnings
from collections.abc import Callable
from typing import Any

import numpy as np

from hinfwalk.errors import HinfwalkError

__all__ = [
    "PAPER_ROBUST_GAMMA",
    "clqr_lmi",
    "comparison_rows",
    "dc_gain",
    "paper_model_section",
    "plot_paper_model",
    "render_markdown",
    "steady_state_range",
]

PAPER_ROBUST_GAMMA = 0.092
PAPER_GAMMA_I = (0.02167, 0.02178)
PAPER_STEADY = {"proposed": 0.0036, "clqr": 0.2094, "observer": 0.0007}
PAPER_NVAR = {"proposed": 62, "clqr": 60, "observer": 369}
RHO_NORM = 0.412


def dc_gain(ctrl) -> np.ndarray:
    """``rho -> z(inf)`` of a controller's closed loop: ``D - C A^-1 B``."""
    cl = ctrl.closed_loop
    A, B, C, D = (np.asarray(getattr(cl, k), float) for k in ("A", "B", "C", "D"))
    return D - C @ np.linalg.solve(A, B)


def steady_state_range(T: np.ndarray, rho_norm: float = RHO_NORM) -> dict[str, Any]:
    """``||T rho||`` over the directions of ``rho`` with ``||rho|| = rho_norm``.

    ``max`` (largest singular value), ``min_row_space`` (smallest over the row space of
    ``T``: its smallest non-zero singular value, relative threshold 1e-12), ``min`` (0
    when ``T`` has a null space), ``ones`` (along the ones vector).
    """
    T = np.asarray(T, float)
    sv = np.linalg.svd(T, compute_uv=False)
    nz = sv[sv > 1e-12 * max(sv[0], 1e-300)]
    ones = np.ones(T.shape[1]) / math.sqrt(T.shape[1])
    return {
        "max": float(rho_norm * sv[0]),
        "min_row_space": float(rho_norm * nz[-1]) if nz.size else 0.0,
        "min": 0.0 if T.shape[1] > nz.size else float(rho_norm * nz[-1]),
        "ones": float(rho_norm * np.linalg.norm(T @ ones)),
        "rank": int(nz.size),
    }


def _best_direction(gains: dict[str, np.ndarray], target: dict[str, float],
                    seed: int) -> dict[str, Any]:
    """The unit ``rho`` minimizing ``sum_k log(||T_k rho|| ||rho|| / target_k)^2``."""
    from scipy.optimize import minimize

    names = [k for k in target if k in gains]
    if not names:
        return {"available": False}
    s = next(iter(gains.values())).shape[1]
    grams = [gains[k].T @ gains[k] for k in names]
    logt = np.array([math.log(target[k] / RHO_NORM) for k in names])

    def f(v: np.ndarray) -> tuple[float, np.ndarray]:
        # log(||T v|| / ||v||) - log(target / ||rho||), with its gradient in v
        vv = float(v @ v)
        tv = np.array([float(v @ G @ v) for G in grams])
        e = 0.5 * np.log(np.maximum(tv, 1e-300) / vv) - logt
        g = sum(2 * ek * (G @ v / max(t, 1e-300) - v / vv)
                for ek, G, t in zip(e, grams, tv, strict=True))
        return float(e @ e), g

    rng = np.random.default_rng(seed)
    best = None
    for _ in range(16):
        r = minimize(f, rng.normal(size=s), jac=True, method="BFGS",
                     options={"maxiter": 2000, "gtol": 1e-12})
        if best is None or r.fun < best.fun:
            best = r
    u = best.x / np.linalg.norm(best.x)
    vals = {k: float(RHO_NORM * np.linalg.norm(gains[k] @ u)) for k in names}
    return {"available": True, "rho_direction": u.tolist(), "values": vals,
            "fitted": names, "log_rms_misfit": math.sqrt(best.fun / len(names)),
            "note": "a diagnostic: the direction is fitted to the paper's values"}


def clqr_lmi(model, Q: float = 2000.0, R: float = 0.5, solver: str = "CLARABEL"
             ) -> dict[str, Any]:
    """CLQR as an SDP in ``P`` (6x6) and ``U`` (4x6), as the paper's CVXPY count implies.

    ``maximize tr P`` s.t. ``[[-(A P + P A^T + B U + U^T B^T), P, U^T], [P, Q^-1, 0],
    [U, 0, R^-1]] >= 0``: the Riccati inequality in ``P = X^-1``, whose largest ``P``
    is the stabilizing solution's inverse, so ``K = U P^-1`` is the LQR gain.

    Returns ``n_variables`` (CVXPY's count), ``K`` and ``solve_time_s``.
    """
    import cvxpy as cp

    A, B = np.asarray(model.A_r, float), np.asarray(model.B, float)
    n, m = B.shape
    P = cp.Variable((n, n), symmetric=True)
    U = cp.Variable((m, n))
    M = cp.bmat([[-(A @ P + P @ A.T + B @ U + U.T @ B.T), P, U.T],
                 [P, np.eye(n) / Q, np.zeros((n, m))],
                 [U, np.zeros((m, n)), np.eye(m) / R]])
    prob = cp.Problem(cp.Maximize(cp.trace(P)), [(M + M.T) / 2 >> 0, P >> 1e-9 * np.eye(n)])
    t0 = time.perf_counter()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        prob.solve(solver=solver)
    dt = time.perf_counter() - t0
    nvar = int(sum(v.size for v in prob.variables()))
    if P.value is None:
        return {"n_variables": nvar, "status": prob.status, "K": None, "solve_time_s": dt}
    K = np.linalg.solve(P.value.T, U.value.T).T
    return {"n_variables": nvar, "status": prob.status, "K": K,
            "solve_time_s": float(getattr(prob.solver_stats, "solve_time", None) or dt)}


def _design(model, method: str, **kw):
    from hinfwalk.design import design

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # sampled-loop warnings: not this section's subject
        return design(model, method, **kw)


def _summary(ctrl) -> dict[str, Any]:
    c = ctrl.certificate
    return {"gamma": float(ctrl.gamma), "hinf_norm": float(c.hinf_norm),
            "certificate_valid": bool(c.valid), "gain_fro": float(np.linalg.norm(ctrl.K)),
            "n_variables": int(ctrl.solver.n_variables), "solver": ctrl.solver.name,
            "solve_time_s": float(ctrl.solver.solve_time_s),
            "n_solves": int(getattr(ctrl.solver, "n_solves", 1))}


def _alpha_for_gamma(model, target: float, solver_kw: dict, lo: float = 0.0,
                     hi: float = 9.0, steps: int = 14) -> dict[str, Any]:
    """Bisection on ``log10 alpha`` for the robust design's ``gamma = target``
    (``gamma`` falls as ``alpha`` grows)."""
    tried: list[tuple[float, float]] = []

    def g(la: float):
        c = _design(model, "robust", alpha=10.0**la, **solver_kw)
        tried.append((10.0**la, float(c.gamma)))
        return c

    c_lo, c_hi = g(lo), g(hi)
    if not (c_lo.gamma >= target >= c_hi.gamma):
        return {"available": False, "tried": tried,
                "reason": f"gamma {c_lo.gamma:.4g}..{c_hi.gamma:.4g} over alpha 10^{lo:g}.."
                          f"10^{hi:g} does not bracket {target}"}
    best = c_hi
    for _ in range(steps):
        mid = 0.5 * (lo + hi)
        c = g(mid)
        if c.gamma > target:
            lo = mid
        else:
            hi, best = mid, c
    return {"available": True, "alpha": 10.0**hi, "controller": best, "tried": tried}


def _gamma_i(model, K, count: int, seed: int, with_brl: bool) -> dict[str, Any]:
    """Realization bounds at kappa = 1: the exact norm of each realization (the tight
    bound; ``min``, ``max``, ``mean``, ``relative_spread``) and, ``with_brl``, the BRL SDP's
    bound of each beside (``brl``, the paper's route; equal up to the solver's accuracy)."""
    from hinfwalk.analysis.realizations import realization_study

    st = realization_study(model, K, 1.0, count, seed, ("CLARABEL", "CVXOPT"),
                           with_brl=with_brl)
    s = st["hinf_norm_stats"]
    out = {"min": s["min"], "max": s["max"], "mean": s["mean"], "count": st["count"],
           "n_unstable": st["n_unstable"], "bound": "exact norm",
           "relative_spread": (s["max"] - s["min"]) / s["mean"] if s["mean"] else math.nan}
    if with_brl:
        b = st["gamma_brl_stats"]
        out["brl"] = {"min": b["min"], "max": b["max"], "mean": b["mean"],
                      "failures": len(st["brl_failures"])}
    return out


def _observer_authors(model, l: int, search: int, say, quick: bool = False) -> dict[str, Any]:
    from hinfwalk.design.observer_authors import design_observer_authors, static_error_gain

    # quick: 4 coarse points, Clarabel at its default tolerances (0.3 % on gamma)
    res = design_observer_authors(model, l=l, search=search, coarse=4 if quick else 9,
                                  solver_kw={"max_iter": 200} if quick else None)
    b = res["best"]
    out: dict[str, Any] = {"l": l, "n_variables": res["n_variables"],
                           "n_solves": res["n_solves"], "solve_time_s": res["solve_time_s"],
                           "basis": res["setting"].basis,
                           "grid": [p.summary() for p in res["points"]]}
    if b is None:
        out["available"] = False
        return out
    T = static_error_gain(res["setting"], b.K_r)
    out.update(available=True, eps=b.eps, gamma=b.gamma, hinf_norm=b.certificate["hinf_norm"],
               max_real_eig=b.certificate["max_real_eig"], certificate_valid=True,
               steady=steady_state_range(T), T=T)
    say(f"[paper_model] authors' observer l = {l}: gamma {b.gamma:.4g} at eps {b.eps:.4g} "
        f"({res['n_solves']} SDPs)")
    return out


def _notebook_point() -> dict[str, Any]:
    """The notebook's printed result, re-solved and certified, in both basis orders."""
    from hinfwalk.design import observer_authors as oa

    rec = oa.notebook_record()["best"]
    st = oa.authors_setting(l=10)
    printed = oa.certify_point(st, rec["K_r"], rec["L"], rec["gamma"])
    ours = oa.solve_point(st, rec["eps"], "CLARABEL")
    ours_cert = oa.certify_point(st, ours.K_r, ours.L, ours.gamma) if ours.gamma else None
    swapped = oa.authors_setting(l=10, basis=(st.N, st.R[:, [1, 0, 3, 2, 5, 4, 6, 7]]))
    sw = oa.solve_point(swapped, rec["eps"], "CLARABEL", max_iter=200)  # default tolerances
    sw_cert = oa.certify_point(swapped, sw.K_r, sw.L, sw.gamma) if sw.gamma else None
    printed_other = oa.certify_point(swapped, rec["K_r"], rec["L"], rec["gamma"])
    return {
        "eps": rec["eps"], "gamma_printed": rec["gamma"], "solver_printed": "MOSEK",
        "printed_gains_certificate": printed,
        "resolve": {"gamma": ours.gamma, "status": ours.status, "certificate": ours_cert,
                    "solver": "CLARABEL"},
        "other_order": {"gamma": sw.gamma, "status": sw.status, "certificate": sw_cert,
                        "printed_gains_max_real_eig": printed_other["max_real_eig"]},
        "basis_residual_notebook": oa.basis_residual(st.N, st.R),
        "basis_residual_other_order": oa.basis_residual(swapped.N, swapped.R),
        "simulated_l2_gain_printed": oa.notebook_record()["simulated_l2_gain"],
        "n_variables": st.n_variables,
    }


def _notebook_scan(eps: tuple[float, ...] = (0.01, 0.02, 0.04, 0.06845019317659706, 0.08,
                                              0.1)) -> dict[str, list]:
    """gamma(eps) of the notebook's LMI (l = 10) in its basis and in the other order."""
    from hinfwalk.design import observer_authors as oa

    st = oa.authors_setting(l=10)
    sw = oa.authors_setting(l=10, basis=(st.N, st.R[:, [1, 0, 3, 2, 5, 4, 6, 7]]))
    out: dict[str, list] = {"eps": list(eps), "notebook_basis": [], "other_order": []}
    for e in eps:
        for key, setting in (("notebook_basis", st), ("other_order", sw)):
            out[key].append(oa.solve_point(setting, e, "CLARABEL", max_iter=200).gamma)
    return out


def _sign_study(draws: int, alpha_matched: float | None, count: int, seed: int,
                solver_kw: dict) -> dict[str, Any]:
    from hinfwalk.model.paper import paper_model

    rows = []
    rng = np.random.default_rng(seed)
    for i in range(draws):
        m = paper_model(rng)
        row: dict[str, Any] = {"draw": i}
        try:
            c = _design(m, "robust", **solver_kw)
            row["gamma_default"] = float(c.gamma)
            row["steady_max_default"] = steady_state_range(dc_gain(c))["max"]
            if alpha_matched is not None:
                cm = _design(m, "robust", alpha=alpha_matched, **solver_kw)
                row["gamma_matched"] = float(cm.gamma)
                gi = _gamma_i(m, cm.K, count, seed + i, with_brl=False)
                row["gamma_i_min"], row["gamma_i_max"] = gi["min"], gi["max"]
        except HinfwalkError as exc:
            row["error"] = f"{type(exc).__name__}: {exc}"[:200]
        rows.append(row)

    def rng_of(key: str) -> list[float] | None:
        v = [r[key] for r in rows if key in r and r[key] is not None and math.isfinite(r[key])]
        return [float(min(v)), float(max(v))] if v else None

    return {"draws": draws, "seed": seed, "rows": rows,
            "ranges": {k: rng_of(k) for k in ("gamma_default", "steady_max_default",
                                               "gamma_matched", "gamma_i_min", "gamma_i_max")},
            "failed": sum(1 for r in rows if "error" in r)}


def paper_model_section(settings, derived: dict[str, Any] | None = None,
                        progress: Callable[[str], None] | None = None) -> dict[str, Any]:
    """Table 2 and the claims on the paper's model; the derived model's values beside.

    Parameters
    ----------
    settings
        :class:`hinfwalk.experiments.paper.Settings` (``quick`` shortens the searches
        and counts, ``seed`` seeds the realizations and sign draws, ``solver`` the SDPs).
    derived
        The run's ``designs`` (name -> entry with ``controller``) on the derived model, for
        its steady-state ranges and the authors' observer on it; optional.

    Returns
    -------
    dict
        ``model``, ``designs`` (summaries), ``n_variables``, ``clqr_lmi``, ``steady_state``
        (per design and model), ``best_direction``, ``robust``, ``signs``,
        ``observer_authors``, ``notebook``, ``derived`` and ``rows`` (the comparison table:
        quantity, paper, paper's model, derived model, agree, why).
    """
    from hinfwalk.model.paper import paper_model

    say = progress or (lambda msg: None)
    quick = bool(getattr(settings, "quick", False))
    seed = int(getattr(settings, "seed", 0))
    solver_kw = {} if getattr(settings, "solver", None) is None else {"solver": settings.solver}
    m = paper_model()
    out: dict[str, Any] = {"available": True, "quick": quick}
    out["model"] = {
        "name": m.name,
        "open_loop_eigenvalues_real": sorted(np.linalg.eigvals(m.A_r).real.tolist()),
        "A_rho_outside_range_B": float(np.abs((np.eye(6) - m.B @ np.linalg.pinv(m.B))
                                              @ m.A_rho).max()),
        "uncertainty_signs": m.parameters["uncertainty_signs"],
    }
    designs: dict[str, Any] = {}
    ctrls: dict[str, Any] = {}
    for name, method, kw in (("proposed", "hinf", {"max_cond": None}),
                             ("proposed_conditioned", "hinf", {}),
                             ("robust", "robust", {}),
                             ("clqr", "clqr", {}),
                             ("observer_rebuilt", "observer", {})):
        try:
            c = _design(m, method, **kw, **({} if method == "clqr" else solver_kw))
        except HinfwalkError as exc:
            designs[name] = {"ok": False, "error": f"{type(exc).__name__}: {exc}"[:300]}
            continue
        ctrls[name] = c
        designs[name] = {"ok": True, **_summary(c), "steady": steady_state_range(dc_gain(c))}
        say(f"[paper_model] {name}: gamma {c.gamma:.4g}, ||K||_F {np.linalg.norm(c.K):.4g}")
    lmi = clqr_lmi(m)
    if lmi["K"] is not None and "clqr" in ctrls:
        K_r = np.asarray(ctrls["clqr"].K)
        lmi["K_rel_diff_riccati"] = float(np.linalg.norm(lmi["K"] - K_r) / np.linalg.norm(K_r))
    lmi["K"] = None if lmi["K"] is None else np.asarray(lmi["K"]).tolist()
    out["clqr_lmi"] = lmi
    obs = {"l8": _observer_authors(m, 8, 3 if quick else 8, say, quick)}
    if not quick:
        obs["l10"] = _observer_authors(m, 10, 8, say)
    out["observer_authors"] = {k: {kk: vv for kk, vv in v.items() if kk != "T"}
                               for k, v in obs.items()}
    out["notebook"] = _notebook_point()
    if not quick:
        out["notebook"]["scan"] = _notebook_scan()
    say(f"[paper_model] notebook point: printed gamma {out['notebook']['gamma_printed']:.4g}, "
        f"re-solved {out['notebook']['resolve']['gamma']:.4g}, other basis order "
        f"{out['notebook']['other_order']['gamma']:.4g}")
    designs["observer_authors"] = ({"ok": True, **{k: obs["l8"][k] for k in
                                    ("gamma", "hinf_norm", "n_variables", "solve_time_s",
                                     "n_solves", "steady")}}
                                   if obs["l8"].get("available") else {"ok": False})
    out["designs"] = designs

    # steady-state errors: whole range per design, the ones vector, the best fit
    gains = {k: dc_gain(c) for k, c in ctrls.items()}
    if obs["l8"].get("available"):
        gains["observer_authors"] = obs["l8"]["T"]
    fit = {"proposed": gains.get("proposed"), "clqr": gains.get("clqr"),
           "observer": gains.get("observer_authors")}
    fit = {k: v for k, v in fit.items() if v is not None}
    out["best_direction"] = _best_direction(fit, PAPER_STEADY, seed)
    two = {k: v for k, v in fit.items() if k != "observer"}
    out["best_direction_two"] = _best_direction(two, PAPER_STEADY, seed)

    # the robust design: default weights and the alpha that gives the paper's gamma
    rob: dict[str, Any] = {"paper_gamma": PAPER_ROBUST_GAMMA,
                           "paper_gamma_i": list(PAPER_GAMMA_I)}
    if "robust" in ctrls:
        rob["default"] = {"gamma": float(ctrls["robust"].gamma),
                          "gamma_i": _gamma_i(m, ctrls["robust"].K,
                                              20 if quick else settings.realizations,
                                              seed, with_brl=False)}
    mt = _alpha_for_gamma(m, PAPER_ROBUST_GAMMA, solver_kw, steps=6 if quick else 14)
    if mt.get("available"):
        cm = mt.pop("controller")
        rob["matched"] = {"alpha": mt["alpha"], "gamma": float(cm.gamma),
                          "gain_fro": float(np.linalg.norm(cm.K)),
                          "hinf_norm": float(cm.certificate.hinf_norm),
                          "steady": steady_state_range(dc_gain(cm)),
                          "gamma_i": _gamma_i(m, cm.K, 20 if quick else settings.realizations,
                                              seed, with_brl=not quick),
                          "tried": mt["tried"]}
    else:
        rob["matched"] = mt
    out["robust"] = rob
    say("[paper_model] robust: gamma "
        f"{rob.get('default', {}).get('gamma', math.nan):.4g} at the default weights; "
        f"alpha for gamma = 0.092: {rob['matched'].get('alpha', math.nan):.4g}")

    # the unknown signs of Appendix A's blocks
    a_star = rob["matched"].get("alpha") if rob["matched"].get("available", True) else None
    out["signs"] = _sign_study(4 if quick else 16, a_star, 10 if quick else 40, seed + 1000,
                               solver_kw)

    # the derived model beside: steady-state ranges of its designs, the authors' observer
    der: dict[str, Any] = {}
    if derived:
        for name in ("proposed", "proposed_conditioned", "robust", "clqr", "observer"):
            e = derived.get(name) or {}
            c = e.get("controller") if e.get("ok") else None
            if c is not None:
                der[name] = {"gamma": float(c.gamma), "n_variables": int(c.solver.n_variables),
                             "steady": steady_state_range(dc_gain(c))}
        dm = (derived.get("proposed") or {}).get("model")
        if dm is None:
            dm = next((e.get("model") for e in derived.values() if e.get("model") is not None),
                      None)
        if dm is not None and not quick and dm.N is not None:
            try:
                dob = _observer_authors(dm, 8, 3, say, quick=True)  # a beside comparison
                der["observer_authors"] = {k: v for k, v in dob.items() if k != "T"}
            except HinfwalkError as exc:
                der["observer_authors"] = {"available": False, "error": str(exc)[:200]}
        if "clqr" in der and dm is not None:
            der["clqr_lmi_n_variables"] = clqr_lmi(dm)["n_variables"]
    out["derived"] = der
    out["rows"] = comparison_rows(out)
    return out


def _f(x: Any, d: int = 3) -> str:
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "n/a"
    if isinstance(x, int):
        return str(x)
    return f"{x:.{d}g}"


def _range(s: dict | None) -> str:
    if not s:
        return "n/a"
    return f"{_f(s['min_row_space'])}..{_f(s['max'])} (ones {_f(s['ones'])})"


def comparison_rows(sec: dict[str, Any]) -> list[dict[str, Any]]:
    """The section's comparison table: quantity, paper, paper's model, derived, agree, why."""
    d, der = sec.get("designs", {}), sec.get("derived", {})
    rows: list[dict[str, Any]] = []

    def add(q: str, paper: str, pm: str, dm: str, agree: bool | None, why: str) -> None:
        rows.append({"quantity": q, "paper": paper, "paper_model": pm, "derived_model": dm,
                     "agree": agree, "why": why})

    nv_p = d.get("proposed", {}).get("n_variables")
    nv_c = sec.get("clqr_lmi", {}).get("n_variables")
    nv_o = d.get("observer_authors", {}).get("n_variables")
    nv_rebuilt = der.get("observer", {}).get("n_variables")
    kdiff = sec.get("clqr_lmi", {}).get("K_rel_diff_riccati")
    add("decision variables: proposed / CLQR / observer-based", "62 / 60 / 369",
        f"{_f(nv_p)} / {_f(nv_c)} / {_f(nv_o)}",
        f"{_f(der.get('proposed', {}).get('n_variables'))} / "
        f"{_f(der.get('clqr_lmi_n_variables'))} / {_f(nv_rebuilt)} (rebuilt observer)",
        (nv_p, nv_c, nv_o) == (62, 60, 369),
        "CVXPY counts every entry of a symmetric matrix: P 36 + U 24 (+ gamma, eta); CLQR as "
        f"the SDP in P, U (its gain matches the Riccati gain to {_f(kdiff, 2)}); the "
        "observer LMI with l = 8 measured outputs: P1 36 + Q2 196 + U 24 + V 112 + gamma "
        "(the notebook's l = 10 gives 397)")
    for key, label in (("proposed", "proposed (problem (14))"), ("clqr", "CLQR"),
                       ("observer_authors", "observer-based (authors' LMI, l = 8)")):
        s = d.get(key, {}).get("steady")
        dkey = "observer" if key == "observer_authors" else key
        ds = der.get(dkey, {}).get("steady")
        paper_v = PAPER_STEADY["observer" if key == "observer_authors" else key]
        inside = bool(s and s["min"] <= paper_v <= s["max"]) if s else None
        # inside the range is all one design can say (rho's direction is unknown): the
        # verdict is left to the joint fit below; outside the range is a disagreement
        verdict = None if inside else (False if s else None)
        why = ("not available" if not s else
               "the paper's value lies in the range over directions of rho (its direction "
               "is not given; see the joint fit)" if inside
               else "the paper's value is outside the range over all directions")
        if key == "proposed" and s and (d["proposed"].get("gain_fro") or 0) > 1e6:
            why += (f"; problem (14) without a conditioning bound returns ||K||_F = "
                    f"{_f(d['proposed'].get('gain_fro'))} on this model (native and Clarabel "
                    "agree), whose DC gain is large")
        if key == "observer_authors" and s:
            mre = sec.get("observer_authors", {}).get("l8", {}).get("max_real_eig")
            why += ("; K_q cancels A_rho up to its part outside the range of B "
                    f"({_f(sec['model']['A_rho_outside_range_B'])}), and the static states "
                    "are estimated exactly in steady state, so ~1e-7 is left; 0.0007 is "
                    "plausibly the value a finite simulation ends at (slowest closed-loop "
                    f"pole {_f(mre)} rad/s)")
        add(f"||r(inf)||, ||rho|| = 0.412: {label}", _f(paper_v),
            _range(s), ("rebuilt: " if key == "observer_authors" else "") + _range(ds),
            verdict, why)
    bd = sec.get("best_direction", {})
    bd2 = sec.get("best_direction_two", {})
    if bd.get("available"):
        vals = " / ".join(_f(bd["values"].get(k)) for k in ("proposed", "clqr", "observer"))
        v2 = " / ".join(_f(bd2.get("values", {}).get(k)) for k in ("proposed", "clqr"))
        mis2 = bd2.get("log_rms_misfit", math.inf)
        v2d = bd2.get("values", {})
        ratio = v2d.get("clqr", math.nan) / max(v2d.get("proposed", math.nan), 1e-300)
        add("one direction of rho for all designs (fitted, a diagnostic)",
            "0.0036 / 0.2094 / 0.0007", vals, "n/a (another basis)",
            bool(mis2 < 0.05),
            f"the best single rho for all three: rms log misfit {_f(bd['log_rms_misfit'])}; "
            f"for proposed and CLQR only: {v2} (rms log misfit {_f(mis2)}): "
            + ("one direction gives both" if mis2 < 0.05 else
               "no direction gives both at the default weights (CLQR / proposed "
               f"{_f(ratio)} along the fitted one, paper 58)"))
    rob = sec.get("robust", {})
    dflt, mt = rob.get("default", {}), rob.get("matched", {})
    add("gamma of the robust design (problem (21))", "0.092",
        f"{_f(dflt.get('gamma'))} (default alpha = 1)",
        _f(der.get("robust", {}).get("gamma")), None,
        "the paper's alpha is not given and gamma falls with alpha: "
        + (f"alpha = {_f(mt.get('alpha'))} gives gamma = {_f(mt.get('gamma'))} "
           f"(||K||_F = {_f(mt.get('gain_fro'))})" if mt.get("available", True) and "alpha"
           in mt else f"no alpha in the range tried gives 0.092 ({mt.get('reason', '')})"))
    paper_mean = 0.5 * (PAPER_GAMMA_I[0] + PAPER_GAMMA_I[1])
    paper_spread = (PAPER_GAMMA_I[1] - PAPER_GAMMA_I[0]) / paper_mean
    for which, entry in (("default alpha", dflt), ("alpha matching gamma = 0.092", mt)):
        gi = entry.get("gamma_i") if isinstance(entry, dict) else None
        if not gi:
            continue
        ratio = entry["gamma"] / gi["mean"] if gi.get("mean") else math.nan
        add(f"gamma_i over realizations, kappa = 1 ({which})", "[0.02167, 0.02178], "
            "gamma / mean 4.24, spread 0.5 %",
            f"[{_f(gi['min'], 4)}, {_f(gi['max'], 4)}], gamma / mean {_f(ratio)}, spread "
            f"{_f(100 * gi['relative_spread'], 2)} % ({gi['bound']}, {gi['count']})"
            + (f"; BRL bounds [{_f(gi['brl']['min'], 4)}, {_f(gi['brl']['max'], 4)}]"
               if gi.get("brl") else ""),
            "see the realizations section",
            bool(gi["min"] <= PAPER_GAMMA_I[1] and gi["max"] >= PAPER_GAMMA_I[0]),
            f"mean gamma_i {_f(gi['mean'] / paper_mean)}x the paper's, relative spread "
            f"{_f(gi['relative_spread'] / paper_spread)}x the paper's, gamma / mean "
            f"{_f(ratio / (PAPER_ROBUST_GAMMA / paper_mean))}x; Appendix A's blocks with the "
            "signs as printed, and the level of gamma_i moves with the signs (sign study)")
    sg = sec.get("signs", {}).get("ranges", {})
    if sg:
        add("over random signs of Appendix A's blocks", "n/a",
            f"gamma (alpha 1) {_rng(sg.get('gamma_default'))}; gamma (matched alpha) "
            f"{_rng(sg.get('gamma_matched'))}; max gamma_i {_rng(sg.get('gamma_i_max'))}; "
            f"max ||r(inf)|| {_rng(sg.get('steady_max_default'))}", "n/a", None,
            f"{sec['signs']['draws']} draws, every entry's sign independent")
    nb = sec.get("notebook", {})
    if nb:
        rs, oo = nb.get("resolve", {}), nb.get("other_order", {})
        add("observer LMI at the notebook's eps = 0.06845 (l = 10)", "0.0625 (MOSEK)",
            f"{_f(rs.get('gamma'), 4)} (Clarabel; exact norm of its loop "
            f"{_f((rs.get('certificate') or {}).get('hinf_norm'), 3)}); printed gains: exact "
            f"norm {_f(nb['printed_gains_certificate']['hinf_norm'], 3)}",
            "n/a", bool(rs.get("gamma") and abs(rs["gamma"] - nb["gamma_printed"])
                        / nb["gamma_printed"] < 1e-2),
            f"in the notebook's basis; with the pairs of R in the other order (another "
            f"LAPACK's) the same LMI gives {_f(oo.get('gamma'))} and the printed gains are "
            f"unstable (max Re {_f(oo.get('printed_gains_max_real_eig'))})")
    return rows


def _rng(v: list[float] | None) -> str:
    return "n/a" if not v else f"{_f(v[0])}..{_f(v[1])}"


def _explained(nb: dict[str, Any]) -> bool:
    """The notebook's gamma re-solved within 1 % in its basis, certified by the exact
    norm, and far from it (> 2x) in the other basis order."""
    rs, oo = nb.get("resolve", {}), nb.get("other_order", {})
    g, p = rs.get("gamma"), nb.get("gamma_printed")
    return bool(g and p and abs(g - p) / p < 1e-2
                and nb.get("printed_gains_certificate", {}).get("valid")
                and (rs.get("certificate") or {}).get("valid")
                and oo.get("gamma") and oo["gamma"] > 2 * p)


def _cell(v: Any) -> str:
    if v is None:
        return "n/a"
    if isinstance(v, bool):
        return "yes" if v else "no"
    return str(v).replace("|", "\\|")


def render_markdown(sec: dict[str, Any] | None) -> list[str]:
    """The report's section on the paper's own model (markdown lines)."""
    L = ["## Table 2 and the claims on the paper's own model", ""]
    if not sec or not sec.get("available"):
        return L + [f"Not available: {(sec or {}).get('reason', 'not run')}", ""]
    L += ["The authors' nominal matrices (`hinfwalk model flat-quadruped-paper`, C = I6) "
          "with Appendix A's uncertainty magnitudes (signs as printed), beside the derived "
          "flat quadruped of the sections above. `consistent`: the paper's number is matched "
          "or lies in the range the unknowns (direction of rho, alpha, signs) allow.", ""]
    L += ["| quantity | paper | paper's model | derived model | consistent | why |",
          "|---|---|---|---|---|---|"]
    for r in sec.get("rows", []):
        L.append("| " + " | ".join(_cell(r[k]) for k in ("quantity", "paper", "paper_model",
                                                             "derived_model", "agree", "why"))
                 + " |")
    L.append("")
    rows = []
    for name, d in (sec.get("designs") or {}).items():
        if not d.get("ok"):
            rows.append(f"| {name} | failed: {_cell(d.get('error', ''))[:160]} | | | | |")
            continue
        rows.append(f"| {name} | {_f(d.get('gamma'), 4)} | {_f(d.get('hinf_norm'), 4)} | "
                    f"{_f(d.get('n_variables'))} | {_f(d.get('solve_time_s'))} "
                    f"({_f(d.get('n_solves'))} SDPs) | {_range(d.get('steady'))} |")
    L += ["Designs on the paper's model:", "",
          "| design | gamma | exact norm | variables | solver time [s] | ||r(inf)|| range "
          "(smallest on the row space..largest, ones direction) |", "|---|---|---|---|---|---|",
          *rows, ""]
    nb = sec.get("notebook") or {}
    if nb:
        rs, oo = nb.get("resolve", {}), nb.get("other_order", {})
        L += ["The notebook's observer result: at eps = "
              f"{_f(nb.get('eps'), 6)} it printed gamma = {_f(nb.get('gamma_printed'), 6)} "
              f"(MOSEK, l = 10, {nb.get('n_variables')} variables). Its printed gains, in the "
              "notebook's basis (the one whose printed eigenvalues they reproduce, residual "
              f"{_f(nb.get('basis_residual_notebook'), 2)}), give a closed loop of exact norm "
              f"{_f(nb['printed_gains_certificate']['hinf_norm'], 4)} <= gamma: the answer is "
              f"certified. Clarabel re-solves the same LMI to {_f(rs.get('gamma'), 6)}. With "
              "the two columns of each equal-singular-value pair of R in the other order "
              f"(residual {_f(nb.get('basis_residual_other_order'), 2)}), the LMI's optimum is "
              f"{_f(oo.get('gamma'), 4)} (the 0.176 of earlier re-solves) and the printed "
              f"gains do not stabilize (max Re {_f(oo.get('printed_gains_max_real_eig'), 3)}). "
              + ("The gap is the basis, not the reading nor the solver."
                 if _explained(nb) else "This run does not explain the gap."), ""]
    ob = sec.get("observer_authors") or {}
    for v in ob.values():
        if v.get("available"):
            L += [f"- authors' observer, l = {v['l']}: gamma {_f(v['gamma'], 4)} at eps "
                  f"{_f(v['eps'], 4)} ({v['n_solves']} SDPs, {v['n_variables']} variables, "
                  f"exact norm {_f(v['hinf_norm'], 4)}, slowest pole "
                  f"{_f(v['max_real_eig'], 3)})"]
    sg = sec.get("signs") or {}
    if sg.get("rows"):
        L += ["", f"Random signs of Appendix A's blocks ({sg['draws']} draws): "
              + "; ".join(f"{k} {_rng(v)}" for k, v in (sg.get("ranges") or {}).items())]
    L.append("")
    return L


def plot_paper_model(sec: dict[str, Any], path) -> Any:
    """Two panels: gamma(eps) of the authors' observer LMI (the notebook's printed grid,
    our re-solves in its basis and in the other basis order, the l = 8 search), and each
    design's range of ||r(inf)|| over the directions of rho beside the paper's values."""
    from hinfwalk.experiments.plotting import figure as _figure
    from hinfwalk.experiments.plotting import save as _save

    fig = _figure(11.0, 4.5)
    ax1, ax2 = fig.subplots(1, 2)
    from hinfwalk.design.observer_authors import notebook_record

    grid = np.array(notebook_record()["grid"])
    grid = grid[grid[:, 0] > 1e-4]
    ax1.loglog(grid[:, 0], grid[:, 1], "k-", lw=1, label="notebook, printed (MOSEK, l = 10)")
    nb = sec.get("notebook") or {}
    sc = nb.get("scan")
    if sc:
        for key, mk, lab in (("notebook_basis", "o", "re-solved, notebook's basis (l = 10)"),
                             ("other_order", "s", "re-solved, other basis order (l = 10)")):
            pts = [(e, g) for e, g in zip(sc["eps"], sc[key], strict=True) if g is not None]
            if pts:
                ax1.loglog(*zip(*pts, strict=True), mk, mfc="none", label=lab)
    else:
        for key, mk, lab in (("resolve", "o", "re-solved, notebook's basis (l = 10)"),
                             ("other_order", "s", "re-solved, other basis order (l = 10)")):
            g = (nb.get(key) or {}).get("gamma")
            if g:
                ax1.loglog([nb["eps"]], [g], mk, mfc="none", label=lab)
    l8 = (sec.get("observer_authors") or {}).get("l8") or {}
    pts = [(p["eps"], p["gamma"]) for p in l8.get("grid", [])
           if p.get("gamma") and (p.get("certificate") or {}).get("valid")]
    if pts:
        pts.sort()
        ax1.loglog(*zip(*pts, strict=True), "^", ms=4, label="search, l = 8 (369 variables)")
    ax1.set_xlabel("Young's scalar eps")
    ax1.set_ylabel("gamma of the observer LMI")
    ax1.set_title("Authors' observer LMI on the paper's model")
    ax1.grid(True, which="both", alpha=0.3)
    ax1.legend(fontsize=7)
    names = [("proposed", "proposed (14)"), ("proposed_conditioned", "(14), cond(P) <= 1e3"),
             ("robust", "robust (21)"), ("clqr", "CLQR"),
             ("observer_authors", "observer, authors' (l = 8)")]
    d = sec.get("designs") or {}
    ys = []
    for i, (k, lab) in enumerate(names):
        st = (d.get(k) or {}).get("steady")
        if not st:
            continue
        lo = max(st["min_row_space"], 1e-16)
        ax2.plot([lo, st["max"]], [i, i], "-", color="C0", lw=4, alpha=0.6)
        ax2.plot([st["ones"]], [i], "o", color="C1")
        ys.append((i, lab))
    for k, v in PAPER_STEADY.items():
        idx = {"proposed": 0, "clqr": 3, "observer": 4}[k]
        ax2.plot([v], [idx], "k*", ms=10)
    ax2.set_xscale("log")
    ax2.set_yticks([i for i, _ in ys], [lab for _, lab in ys], fontsize=8)
    ax2.set_xlabel("||r(inf)|| over the directions of rho, ||rho|| = 0.412")
    ax2.set_title("Steady state: range (bar), ones direction (o), paper (*)")
    ax2.grid(True, which="both", axis="x", alpha=0.3)
    return _save(fig, path)
