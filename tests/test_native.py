"""The native interior-point solver against Clarabel, its structure and its certificates.

Independent routes: the Schur complement built from the Kronecker structure against
one assembled column by column from the operator; the optimum against Clarabel (through
CVXPY) on the same :class:`~hinfwalk.design.problem.Problem`; KKT conditions evaluated
from :meth:`Lmi.slack` (numbers, not the solver's compiled operator); infeasibility
against Clarabel's status and a bound known to be too tight; unit changes against the
exact maps of the optimal gain.

``HINFWALK_NATIVE_CASES`` (default 6) sets the number of random problems per family;
the CI step runs 200 per family (``.ci/run``).
"""

from __future__ import annotations

import dataclasses
import os
import warnings

import numpy as np
import pytest

from hinfwalk.design.api import design, random_model
from hinfwalk.design.backends import native
from hinfwalk.design.backends.cvxpy_backend import to_cvxpy
from hinfwalk.design.continuous.problem import brl_problem
from hinfwalk.design.problem import Lmi, Problem
from hinfwalk.design.scaling import Scaling
from hinfwalk.errors import InfeasibleError, NotStabilizableError

CASES = int(os.environ.get("HINFWALK_NATIVE_CASES", "6"))
FAMILIES = ["hinf", "robust", "max_gain", "max_torque", "max_cond", "p_max",
            "ellipsoid_points", "max_pole"]


def _random_problem(family: str, seed: int) -> Problem:
    """A small random instance (n = 2 or 4) of a family, bounds drawn over decades so
    that some instances are infeasible."""
    rng = np.random.default_rng(1000 * FAMILIES.index(family) + seed)
    n_dof = int(rng.integers(1, 3))
    m = int(rng.integers(1, 3))
    model = random_model(seed, n_dof=n_dof, m=m, s=2, unstable=bool(rng.integers(0, 2)))
    robust = family == "robust" or (family not in ("hinf",) and bool(rng.integers(0, 2)))
    unc = model.uncertainty if robust else None
    kw: dict = {"max_cond": 1e3}
    n = model.n_active
    if family == "max_gain":
        kw["max_gain"] = float(10 ** rng.uniform(-1, 2.5))
    elif family == "max_torque":
        kw["max_torque"] = 10 ** rng.uniform(-1.5, 1.5, size=m)
    elif family == "max_cond":
        kw["max_cond"] = float(10 ** rng.uniform(0.05, 3))
    elif family == "p_max":
        kw["p_max"] = float(10 ** rng.uniform(-3, 1))
    elif family == "ellipsoid_points":
        kw["ellipsoid_points"] = rng.normal(size=(2, n)) * 10 ** rng.uniform(-2, 1)
    elif family == "max_pole":
        kw["max_pole"] = float(10 ** rng.uniform(0, 2.5))
    sc = Scaling.for_model(model.A_r, model.B, model.A_rho, model.C, unc)
    As, Bs, Rs, Cs, us = sc.scale_data(model.A_r, model.B, model.A_rho, model.C, unc)
    return brl_problem(As, Bs, Rs, Cs, us, sc, robust=robust, alpha=1.0,
                       beta=float(10 ** rng.uniform(-4, -1)), **kw)


def _clarabel(pb: Problem, point: bool = False):
    """Clarabel's status and objective (and, with ``point``, its variable values)."""
    prob, vs = to_cvxpy(pb)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        try:
            prob.solve(solver="CLARABEL", tol_gap_abs=1e-9, tol_gap_rel=1e-9, tol_feas=1e-9,
                       max_iter=200)
        except Exception:  # noqa: BLE001 - a Clarabel failure is counted, not compared
            return ("error", None, None) if point else ("error", None)
    if not point:
        return str(prob.status), prob.value
    return str(prob.status), prob.value, {k: v.value for k, v in vs.items()}


def _cvxopt_status(pb: Problem) -> str:
    """A third solver's status (CVXOPT through CVXPY, its default tolerances: asked for
    1e-9 it stops on a singular KKT matrix on exactly the ill-conditioned instances
    that need a referee, measured)."""
    prob, _ = to_cvxpy(pb)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        try:
            prob.solve(solver="CVXOPT")
        except Exception:  # noqa: BLE001
            return "error"
    return str(prob.status)


def _pmin(pb: Problem, vals) -> float:
    """Smallest eigenvalue over the LMIs of the slack (margin included) at ``vals``."""
    return min(float(np.linalg.eigvalsh(lm.slack(vals))[0]) for lm in pb.lmis)


#: Share of the instances Clarabel solves on which the native solver may end
#: "optimal_inaccurate" or "failed" (then design() tries Clarabel). Measured with 200
#: per family: 17 of 1338 overall, at most 10 of 141 (max_torque); the cause is the
#: dual residual, which the normal equations carry only to ~1e-6 once the dual
#: matrices are 1e4..1e5 times the primal ones (docs/solver.md, "Stopping").
INACCURATE_SHARE = 0.08


def _compare_one(pb: Problem, res: native.NativeResult) -> tuple[str, str]:
    """Classify one instance: ``(category, explanation)``; categories starting with
    "DISAGREE" are failures. Every claim of the native solver is checked on its own
    numbers (KKT from :meth:`Lmi.slack`, the certificate), Clarabel's against its point,
    and a contradiction between them goes to a third solver."""
    st, val, cvals = _clarabel(pb, point=True)
    ns = res.status
    if ns == "optimal":
        k = _kkt(pb, res)  # every returned solution (see test_kkt_residuals_and_gap)
        _assert_kkt(k)
        if st == "optimal":
            diff = abs(res.objective - val)
            if diff <= 1e-6 * max(1.0, abs(val)):
                return "same optimum", ""
            # the optimal value moves by at most tr(z) per unit of violation of the
            # constraints (first order): a point violating its LMIs by -pmin within
            # the strict-inequality margin may be that much below the optimum
            pc = _pmin(pb, cvals)
            tz = sum(float(np.trace(Z)) for Z in res.z)
            allow = 1e-6 * max(1.0, abs(val)) + abs(k["gap"]) + tz * (
                max(0.0, -k["pmin"]) + max(0.0, -pc))
            if diff <= allow:
                return "same optimum within the violations", (
                    f"|dobj| {diff:.2e} <= {allow:.2e} (tr z {tz:.1e}, native pmin "
                    f"{k['pmin']:.1e}, Clarabel pmin {pc:.1e})")
            return "DISAGREE objective", f"|dobj| {diff:.2e} > {allow:.2e}"
        if st == "infeasible":
            # a point feasible to rounding against Clarabel's certificate: the referee
            ref = _cvxopt_status(pb)
            if k["pmin"] >= -1e-7 * k["c0"] and ref != "infeasible":
                return "native feasible, Clarabel infeasible", f"CVXOPT {ref}"
            return "DISAGREE status", f"native optimal, Clarabel and CVXOPT {ref}"
        return "native only", f"Clarabel {st}"
    if ns == "infeasible":
        _check_certificate(pb, res)  # no feasible x with ||x|| < 1 / CERT_RATIO
        if st == "optimal":
            # the certificate is a proof: Clarabel's point must violate an LMI or lie
            # outside the ball the certificate covers; and CVXOPT must not find a point
            cp_ = native.compile_problem(pb)
            xn = float(np.linalg.norm(np.concatenate(
                [cp_.vars[i].from_mat(np.atleast_2d(cvals[v.name])) if v.kind != "scalar"
                 else [float(cvals[v.name])] for i, v in enumerate(cp_.vars)])))
            pc = _pmin(pb, cvals)
            ref = _cvxopt_status(pb)
            if (pc < -1e-6 or xn >= 1.0 / CERT_RATIO) and ref != "optimal":
                return "Clarabel wrong", (f"its point violates an LMI by {-pc:.1e} "
                                          f"(||x|| {xn:.1e}); CVXOPT {ref}")
            return "DISAGREE status", f"native infeasible, Clarabel optimal (CVXOPT {ref})"
        return ("same infeasible" if st == "infeasible" else "native only infeasible"), ""
    if ns in ("optimal_inaccurate", "failed", "infeasible_inaccurate"):
        if st == "optimal" and ns != "infeasible_inaccurate":
            # no claim made; what it reports must be what it has: the best iterate's
            # objective near Clarabel's (measured <= 6e-5 relative)
            rel = abs(res.objective - val) / max(1.0, abs(val))
            assert rel <= 1e-4, (ns, rel)
            return "native inaccurate", f"{ns}, |dobj| {rel:.1e}, {res.residuals}"
        if st == "optimal":
            return "DISAGREE status", "native likely infeasible, Clarabel optimal"
        return "neither", f"native {ns}, Clarabel {st}"
    return "DISAGREE status", f"native {ns}, Clarabel {st}"


@pytest.mark.parametrize("family", FAMILIES)
def test_native_matches_clarabel_on_random_problems(family):
    """Same status (optimal / infeasible) and the same optimum to 1e-6 relative.

    Clarabel is asked for 1e-9, the native solver stops at 1e-8 (gap), 1e-7 (residuals)
    or, on a stall, accepts 1e-7 / 1e-6; measured agreement 1e-10..7e-7. Where the two
    differ by more (two max_torque instances in 1600), both points violate an LMI by a
    few 1e-9 (inside the strict-inequality margin) and the difference is within the
    first-order sensitivity tr(z) * violation: counted, with the numbers. Where
    Clarabel's "optimal" contradicts a native certificate of infeasibility, Clarabel's
    point must violate an LMI and CVXOPT must not call it optimal. Every native
    "optimal" passes the KKT check, every "infeasible" its certificate check; the native
    may decline (inaccurate / failed: design() then uses Clarabel) on at most
    INACCURATE_SHARE of the instances Clarabel solves. No other disagreement is allowed.
    ``HINFWALK_NATIVE_CASES`` sets the number of instances (200 in the CI step).
    """
    tally: dict[str, list] = {}
    for seed in range(CASES):
        pb = _random_problem(family, seed)
        cat, why = _compare_one(pb, native.solve(pb))
        tally.setdefault(cat, []).append((seed, why))
    print(f"\n{family}: " + ", ".join(f"{k} {len(v)}" for k, v in sorted(tally.items())))
    for k, v in sorted(tally.items()):
        if k not in ("same optimum", "same infeasible", "native only", "neither",
                     "native only infeasible"):
            for seed, why in v:
                print(f"  {k}: seed {seed}: {why}")
    bad = {k: v for k, v in tally.items() if k.startswith("DISAGREE")}
    assert not bad, bad
    solved = sum(len(tally.get(k, [])) for k in (
        "same optimum", "same optimum within the violations", "native inaccurate",
        "Clarabel wrong"))
    assert len(tally.get("native inaccurate", [])) <= max(1.0, INACCURATE_SHARE * solved), (
        tally.get("native inaccurate"))
    compared = solved + len(tally.get("same infeasible", []))
    assert compared >= CASES // 2, tally


def test_some_random_bounds_are_infeasible():
    """The bound families above do contain infeasible instances (so the status check
    compares both answers), detected by both solvers."""
    found = 0
    for seed in range(40):  # about 1 in 4 of these is infeasible (measured)
        if found >= 2:
            break
        pb = _random_problem("max_gain", seed)
        res = native.solve(pb)
        if res.status == "infeasible":
            _check_certificate(pb, res)
            # Clarabel never calls it optimal
            assert _clarabel(pb)[0] in ("infeasible", "infeasible_inaccurate", "error")
            found += 1
    assert found >= 1


#: The test's own bound on ||A^*(z)|| / (-<C0, z>) of a certificate (the solver's
#: TOL_INFEAS; fixed here so that loosening the solver's constant is caught).
CERT_RATIO = 1e-4


def _check_certificate(pb, res):
    """z >= 0, ||A^*(z)|| <= 1e-4 (-<C0, z>): no feasible x with ||x|| < 1e4."""
    cp_ = native.compile_problem(pb)
    zc = cp_.join(res.z)
    assert min(float(np.linalg.eigvalsh(Z)[0]) for Z in zc) >= -1e-12 * max(
        float(np.abs(Z).max()) for Z in zc)
    c0z = sum(float(np.sum(cn.C0 * Z)) for cn, Z in zip(cp_.cones, zc, strict=True))
    assert c0z < 0
    assert np.linalg.norm(cp_.adjoint(zc)) <= CERT_RATIO * -c0z


def _kkt(pb: Problem, res: native.NativeResult) -> dict[str, float]:
    """KKT residuals from the description with numbers (Lmi.slack), not the solver."""
    vals = res.values
    s = [lm.slack(vals) for lm in pb.lmis]
    z = res.z
    pmin = min(float(np.linalg.eigvalsh(S)[0]) for S in s)
    dmin = min(float(np.linalg.eigvalsh((Z + Z.T) / 2)[0]) for Z in z)
    gap = sum(float(np.sum(S * Z)) for S, Z in zip(s, z, strict=True))
    # stationarity: d/dx_k [objective - sum <z_j, s_j(x)>] = 0, by exact differences
    # (s_j is affine in x; the objective is quadratic, so central differences are exact)
    cp_ = native.compile_problem(pb)
    x = res.x
    grad = np.zeros_like(x)
    for k in range(x.size):
        e = np.zeros_like(x)
        e[k] = 1.0
        vp, vm = cp_.values(x + e), cp_.values(x - e)
        dobj = (pb.objective(vp) - pb.objective(vm)) / 2
        dlag = sum(float(np.sum(Z * (lm.slack(vp) - lm.slack(vm)) / 2))
                   for lm, Z in zip(pb.lmis, z, strict=True))
        grad[k] = dobj - dlag
    scale = 1.0 + max(float(np.linalg.norm(Z)) for Z in z)
    c0 = 1.0 + float(np.sqrt(sum(float(np.sum(lm.slack(cp_.values(np.zeros_like(x))) ** 2))
                                 for lm in pb.lmis)))  # 1 + ||C0|| (the slack at x = 0)
    return {"pmin": pmin, "dmin": dmin, "gap": gap, "stat": float(np.linalg.norm(grad)) / scale,
            "obj": abs(res.objective), "c0": c0, "zmax": scale - 1.0}


def _assert_kkt(k: dict[str, float]) -> None:
    """The KKT bounds of a returned "optimal" point.

    Primal: the solver stops at a relative primal residual ``||s - C0 - A(x)|| <=
    1e-7 (1 + ||C0||)`` with its iterate ``s`` positive definite, so the slack
    recomputed from ``x`` has ``lambda_min >= -1e-7 (1 + ||C0||)``; measured worst
    -1.1e-8 (an ellipsoid-points instance with ||x|| ~ 2e3; typical -1e-9, inside the
    strict-inequality margin 1e-8). Dual: ``z`` is a positive definite iterate, so only
    rounding (1e-9 of its size). Gap ``|<s, z>|`` and stationarity: measured ~1e-7 /
    1e-8 relative, bound 1e-6."""
    assert k["pmin"] >= -1e-7 * k["c0"], k
    assert k["dmin"] >= -1e-9 * max(1.0, k["zmax"]), k
    assert abs(k["gap"]) <= 1e-6 * max(1.0, k["obj"]), k
    assert k["stat"] <= 1e-6, k


@pytest.mark.parametrize("family", ["hinf", "robust", "max_torque", "max_pole"])
def test_kkt_residuals_and_gap(family):
    """Primal slack and dual PSD, complementarity <s, z> and stationarity small.

    The slack is recomputed from x (not the iterate's s); the bounds are those of
    :func:`_assert_kkt`, applied to every "optimal" of the random comparison too."""
    for seed in range(3):
        pb = _random_problem(family, seed)
        res = native.solve(pb)
        if res.status != "optimal":
            continue
        _assert_kkt(_kkt(pb, res))


def test_schur_complement_from_structure_equals_assembled():
    """M from Kronecker products == sum_k A^*(V A(e_k) V) column by column; G^T G == M."""
    rng = np.random.default_rng(3)
    pb = Problem("structure test")
    pb.var("P", (3, 3), "symmetric")
    pb.var("U", (2, 3), "full")
    pb.var("g")
    A, B, N = rng.normal(size=(3, 3)), rng.normal(size=(3, 2)), rng.normal(size=(2, 2))
    lm = Lmi("t", [3, 2, 2], "<<", 1e-8)
    lm.mat(0, 0, "P", A, np.eye(3), he=True).mat(0, 0, "U", B, np.eye(3), he=True)
    lm.mat(1, 0, "U", N, np.eye(3)).mat(2, 0, "P", rng.normal(size=(2, 3)), np.eye(3))
    lm.scalar(1, 1, "g", -np.eye(2)).scalar(2, 2, "g", -np.eye(2)).const(2, 1, N)
    pb.add(lm)
    Nq = rng.normal(size=(3, 3))
    pb.add(Lmi("p", [3], ">>").mat(0, 0, "P", 0.5 * np.eye(3), np.eye(3), he=True)
           .mat(0, 0, "P", Nq, Nq.T))  # a symmetric term as written (he=False)
    pb.scalar_ge({"g": 1.0}, 0.0, name="g >= 0")
    pb.scalar_ge({"g": -1.0}, -5.0, name="g <= 5")
    pb.linear = {"g": 1.0}
    pb.quadratic = [("U", 0.3, np.diag([1.0, 2.0]), np.eye(3))]
    cp_ = native.compile_problem(pb)
    rtis = [rng.normal(size=(cn.d, cn.d)) for cn in cp_.cones]
    Vs = [R @ R.T for R in rtis]
    M = cp_.schur(Vs)
    cols = []
    for k in range(cp_.N):
        e = np.zeros(cp_.N)
        e[k] = 1.0
        F = cp_.forward(e)
        cols.append(cp_.adjoint([V @ f @ V for V, f in zip(Vs, F, strict=True)]) + cp_.H @ e)
    Mb = np.array(cols).T
    np.testing.assert_allclose(M, Mb, rtol=1e-11, atol=1e-11 * np.abs(Mb).max())
    G = cp_.scaled_operator(rtis)
    np.testing.assert_allclose(G.T @ G + cp_.H, Mb, rtol=1e-11, atol=1e-11 * np.abs(Mb).max())
    # the compiled operator is the description evaluated with numbers
    x = rng.normal(size=cp_.N)
    for S, lmi in zip(cp_.split([cn.C0 + F for cn, F in zip(cp_.cones, cp_.forward(x),
                                                              strict=True)]),
                      pb.lmis, strict=True):
        np.testing.assert_allclose(S, lmi.slack(cp_.values(x)), atol=1e-12)


def _assembled_schur(cp_, Vs):
    """The Schur complement column by column: ``A^*(V A(e_k) V) + H e_k``."""
    cols = []
    for k in range(cp_.N):
        e = np.zeros(cp_.N)
        e[k] = 1.0
        F = cp_.forward(e)
        h = cp_.H @ e if cp_.H is not None else 0.0
        cols.append(cp_.adjoint([V @ f @ V for V, f in zip(Vs, F, strict=True)]) + h)
    return np.array(cols).T


@pytest.mark.parametrize("rows", [1, 5, 64])
def test_schur_in_place_upper_triangle_equals_assembled(monkeypatch, rows):
    """The large problems' path (``Compiled.schur_batched``): M formed into a reused
    buffer holding garbage, upper triangle only (``full=False``), by chunks of ``rows``
    rows of each block; variables declared in an order that puts scalars first, two
    matrix variables that share no LMI (a zero block), a term pair of two matrix
    variables in one LMI, a dense (non-diagonal) H."""
    monkeypatch.setattr(native, "SCHUR_ROWS", rows)
    rng = np.random.default_rng(7)
    pb = Problem("ordering test")
    pb.var("g")
    pb.var("P", (5, 5), "symmetric")
    pb.var("U", (3, 5), "full")
    pb.var("Q", (4, 4), "symmetric")
    pb.var("h")
    A, B = rng.normal(size=(5, 5)), rng.normal(size=(5, 3))
    lm = Lmi("t", [5, 2], "<<", 1e-8)
    lm.mat(0, 0, "P", A, np.eye(5), he=True).mat(0, 0, "U", B, np.eye(5), he=True)
    lm.mat(1, 0, "U", rng.normal(size=(2, 3)), np.eye(5))
    lm.mat(1, 0, "P", rng.normal(size=(2, 5)), np.eye(5))
    lm.scalar(1, 1, "g", -np.eye(2))
    pb.add(lm)
    pb.add(Lmi("q", [4, 3], ">>").mat(0, 0, "Q", 0.5 * np.eye(4), np.eye(4), he=True)
           .mat(1, 0, "U", rng.normal(size=(3, 3)), rng.normal(size=(5, 4)))
           .scalar(1, 1, "h", np.eye(3)))
    pb.scalar_ge({"g": 1.0, "h": 2.0}, 0.0, name="g + 2 h >= 0")
    pb.linear = {"g": 1.0}
    Lq = rng.normal(size=(3, 3))  # beta ||Lq U||^2: a dense block of H
    pb.quadratic = [("U", 0.3, Lq, np.eye(5))]
    cp_ = native.compile_problem(pb)
    assert cp_.h_diag() is None  # the dense-H branch
    rtis = [rng.normal(size=(cn.d, cn.d)) for cn in cp_.cones]
    Vs = [R @ R.T for R in rtis]
    Mb = _assembled_schur(cp_, Vs)
    tol = 1e-11 * np.abs(Mb).max()
    out = np.full((cp_.N, cp_.N), np.nan)
    for _ in range(2):  # the second time over the first result (a reused buffer)
        M = cp_.schur_batched(Vs, out=out, full=False)
        assert M is out
        iu = np.triu_indices(cp_.N)
        np.testing.assert_allclose(M[iu], Mb[iu], rtol=1e-11, atol=tol)
    np.testing.assert_allclose(cp_.schur_batched(Vs), Mb, rtol=1e-11, atol=tol)
    np.testing.assert_allclose(cp_.schur(Vs), Mb, rtol=1e-11, atol=tol)
    # the in-place factorization of the solver reads that triangle: same solution
    Lc, info = native._potrf(M.T, lower=1, overwrite_a=1, clean=0)
    assert info == 0  # (every coordinate enters an LMI with a random V: M > 0)
    v = rng.normal(size=cp_.N)
    x = native._chol_solve(Lc, v)  # (the solver's solve with it)
    np.testing.assert_allclose(Mb @ x, v, atol=1e-8 * np.abs(Mb).max() * np.abs(x).max())


def test_schur_batched_equals_gathered_on_a_larger_design():
    """Problem (21) with the torque and pole bounds of a random n = 12, m = 5 model
    (N = 143; P's 78 rows in two 64-row chunks; 10 cones): the batched formation against the
    index-gather one (:meth:`Compiled.schur`, written independently) at random V."""
    model = random_model(4, n_dof=6, m=5, s=3)
    unc = model.uncertainty
    sc = Scaling.for_model(model.A_r, model.B, model.A_rho, model.C, unc)
    As, Bs, Rs, Cs, us = sc.scale_data(model.A_r, model.B, model.A_rho, model.C, unc)
    pb = brl_problem(As, Bs, Rs, Cs, us, sc, robust=True, alpha=1.0, beta=1e-2,
                     max_cond=1e3, max_torque=np.full(5, 10.0), max_pole=50.0)
    cp_ = native.compile_problem(pb)
    assert cp_.vars[0].size > native.SCHUR_ROWS
    rng = np.random.default_rng(11)
    Vs = []
    for cn in cp_.cones:
        R = rng.normal(size=(cn.d, cn.d))
        Vs.append(R @ R.T / cn.d + 1e-3 * np.eye(cn.d))
    Mg = cp_.schur(Vs)
    np.testing.assert_allclose(cp_.schur_batched(Vs), Mg, rtol=1e-11,
                               atol=1e-12 * np.abs(Mg).max())


@pytest.mark.parametrize(("switch", "family"), [
    *[("BATCHED_N", f) for f in ("hinf", "robust", "max_torque", "max_pole")],
    *[("Z0_LARGE_N", f) for f in ("hinf", "robust", "max_gain")]])
def test_large_problem_paths_same_optimum(monkeypatch, switch, family):
    """What large problems do differently, forced on small random problems: the Newton
    solves (``BATCHED_N``: batched Schur complement, in-place ``potrf`` / ``potrs``) or
    the cold start (``Z0_LARGE_N``: ``z = Z0_LARGE I``). The same status and optimum as
    the small problems' path (checked against Clarabel above), to the solver's 1e-7;
    the residuals of the returned point below tolerance."""
    # the numpy loop: the compiled one (the default for these sizes) has neither switch
    pbs = [_random_problem(family, seed) for seed in range(3)]
    ref = [native.solve(pb, engine="python") for pb in pbs]
    assert sum(r.status == "optimal" for r in ref) >= 2
    monkeypatch.setattr(native, switch, 0)
    for pb, r0 in zip(pbs, ref, strict=True):
        r = native.solve(pb, engine="python")
        assert r.engine == "python"
        assert r.status == r0.status, (family, r.status, r0.status, r.message)
        if r0.status == "optimal":
            assert abs(r.objective - r0.objective) <= 1e-7 * max(1.0, abs(r0.objective))
            assert max(r.residuals["primal"], r.residuals["dual"]) <= native.ACCEPT_FEAS


def test_warm_start_same_solution_fewer_iterations():
    pb = _random_problem("robust", 1)
    cold = native.solve(pb)
    assert cold.status == "optimal"
    again = native.solve(pb, warm=cold)
    assert again.status == "optimal" and again.iterations < cold.iterations
    assert abs(again.objective - cold.objective) <= 1e-7 * max(1.0, abs(cold.objective))
    # a neighbouring problem of a sweep (alpha changed by 10 %)
    pb2 = _random_problem("robust", 1)
    pb2.linear = {k: v * (1.1 if k == "gamma" else 1.0) for k, v in pb2.linear.items()}
    c2, w2 = native.solve(pb2), native.solve(pb2, warm=cold)
    assert w2.status == "optimal" and w2.iterations < c2.iterations
    assert abs(w2.objective - c2.objective) <= 1e-7 * max(1.0, abs(c2.objective))


def test_infeasible_bound_detected_and_named():
    """A gain bound far below any stabilizing gain: the native certificate says
    infeasible, and design() names the bound."""
    model = random_model(0)
    sc = Scaling.for_model(model.A_r, model.B, model.A_rho, model.C)
    As, Bs, Rs, Cs, us = sc.scale_data(model.A_r, model.B, model.A_rho, model.C)
    pb = brl_problem(As, Bs, Rs, Cs, us, sc, robust=False, alpha=1.0, beta=1e-3,
                     max_gain=1e-3, max_cond=1e3)
    res = native.solve(pb)
    assert res.status == "infeasible"
    assert "max_gain" in res.infeasible_groups
    _check_certificate(pb, res)
    with pytest.raises(InfeasibleError, match="max_gain"):
        design(model, "hinf", max_gain=1e-3, rate=None)


def test_unstabilizable_pair_infeasible():
    """An unstable mode the input cannot reach: design() stops at the PBH test, and the
    SDP itself (built anyway) is reported infeasible by the native solver."""
    model = random_model(0, n_dof=1, m=1, s=2)
    A = np.diag([1.0, -1.0])
    B = np.array([[0.0], [1.0]])
    bad = dataclasses.replace(model, A_r=A, B=B)
    with pytest.raises(NotStabilizableError):
        design(bad, "hinf", rate=None)
    sc = Scaling.identity(2, 1)
    pb = brl_problem(A, B, bad.A_rho, bad.C, None, sc, robust=False, alpha=1.0, beta=1e-3,
                     max_cond=1e3)
    res = native.solve(pb)
    assert res.status == "infeasible"
    _check_certificate(pb, res)
    assert _clarabel(pb)[0] in ("infeasible", "error")  # Clarabel fails here (measured)


# ------------------------------------------------------------------------------ units


def _change(m, kind, s):
    u = m.uncertainty
    if kind == "inputs":  # u in s-times smaller units
        return dataclasses.replace(m, B=m.B / s, uncertainty=dataclasses.replace(u, N2=u.N2 / s))
    if kind == "outputs":
        return dataclasses.replace(m, C=m.C * s)
    if kind == "static":
        return dataclasses.replace(m, A_rho=m.A_rho / s,
                                   uncertainty=dataclasses.replace(u, N3=u.N3 / s))
    if kind == "time":
        return dataclasses.replace(
            m, A_r=m.A_r * s, B=m.B * s, A_rho=m.A_rho * s,
            uncertainty=dataclasses.replace(u, M1=u.M1 * s, M2=u.M2 * s, M3=u.M3 * s))
    if kind == "A_r":  # a different, 10^3 times faster model
        return dataclasses.replace(m, A_r=m.A_r * s)
    raise ValueError(kind)


#: weights that make the objective alpha gamma + beta ||U||^2 - eta invariant (up to a
#: positive factor) under each change, and the map of the optimal K (docs/solver.md)
_RULES = {
    "inputs": (lambda a, b, s: (a, b / s**2), lambda K, s: s * K),
    "outputs": (lambda a, b, s: (a / s**2, b * s), lambda K, s: K),
    "static": (lambda a, b, s: (a, b * s), lambda K, s: K),
    "time": (lambda a, b, s: (a * s, b / s), lambda K, s: K),
}


@pytest.fixture(scope="module")
def fq():
    from hinfwalk.model.flat_quadruped import flat_quadruped_model

    return flat_quadruped_model()


@pytest.mark.parametrize("method", ["hinf", "robust"])
def test_unit_changes_flat_quadruped_certified(fq, method):
    """Every unit change by 10^+-3 (and A_r alone x 10^+-3: a model 1000 times faster or
    slower) solves with a valid certificate, by the native solver alone (no fallback;
    Clarabel through CVXPY fails 8 of these cases, docs/solver.md)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for kind in ("inputs", "outputs", "static", "time", "A_r"):
            for s in (1e3, 1e-3):
                ctrl = design(_change(fq, kind, s), method, rate=None, solver="native")
                assert ctrl.certificate.valid, (kind, s)


@pytest.mark.parametrize("seed", [3, 4])
@pytest.mark.parametrize("method", ["hinf", "robust"])
def test_unit_changes_random_systems_certified_by_native(method, seed):
    """The unit changes on random systems (n = 6, m = 4, s = 8), solved by the native
    solver alone (no fallback): a certified K for every change by 10^+-3, for A_r alone
    x 10^3, and (hinf) A_r alone x 10^-3. Not asserted: robust with A_r x 10^-3 (a
    1000 times slower model under the same uncertainty), where neither the native
    solver nor Clarabel answers on these seeds (measured; it may be infeasible)."""
    model = random_model(seed)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        cases = [(kind, s) for kind in ("inputs", "outputs", "static", "time")
                 for s in (1e3, 1e-3)] + [("A_r", 1e3)]
        if method == "hinf":
            cases.append(("A_r", 1e-3))
        for kind, s in cases:
            ctrl = design(_change(model, kind, s), method, rate=None, solver="native")
            assert ctrl.certificate.valid, (kind, s)


@pytest.mark.parametrize(("method", "which"), [("hinf", "fq"), ("robust", "fq"),
                                               ("hinf", "random"), ("robust", "random")])
def test_unit_changes_map_the_gain(fq, method, which):
    """With the weights re-expressed in the new units the optimum is the same point, so
    K maps exactly (K -> s K for inputs, K otherwise). Measured K agreement 1e-9..1e-4
    (K sits on a flat optimum: the objective agrees to 1e-8): rtol 1e-3."""
    model = fq if which == "fq" else random_model(3)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        K0 = design(model, method, rate=None).K
        for kind, (w, km) in _RULES.items():
            for s in (1e3, 1e-3):
                a, b = w(1.0, 1e-3, s)
                ctrl = design(_change(model, kind, s), method, rate=None, alpha=a, beta=b)
                ref = km(K0, s)
                err = np.linalg.norm(ctrl.K - ref) / np.linalg.norm(ref)
                assert err < 1e-3, (kind, s, err)


def test_discrete_time_schur_form_described_and_solved():
    """The description states discrete-time LMIs too: [[P, A P + B U], [., P]] > 0
    (Schur form of (A + B K) P (A + B K)^T < P) gives a K with spectral radius < 1,
    checked on the eigenvalues; an unreachable unstable mode makes it infeasible."""
    rng = np.random.default_rng(5)
    n, m = 4, 2
    A = rng.normal(size=(n, n))
    A *= 1.3 / max(abs(np.linalg.eigvals(A)))  # unstable
    B = rng.normal(size=(n, m))
    pb = Problem("discrete-time stabilization")
    pb.var("P", (n, n), "symmetric")
    pb.var("U", (m, n), "full")
    pb.add(Lmi("Schur form", [n, n], ">>", 1e-6)
           .mat(0, 0, "P", 0.5 * np.eye(n), np.eye(n), he=True)
           .mat(1, 1, "P", 0.5 * np.eye(n), np.eye(n), he=True)
           .mat(0, 1, "P", A, np.eye(n)).mat(0, 1, "U", B, np.eye(n)))
    pb.add(Lmi("P <= I", [n], ">>").const(0, 0, np.eye(n))
           .mat(0, 0, "P", -0.5 * np.eye(n), np.eye(n), he=True))
    pb.quadratic = [("U", 1e-2, np.eye(m), np.eye(n))]
    res = native.solve(pb)
    assert res.status == "optimal"
    K = res.values["U"] @ np.linalg.inv(res.values["P"])
    assert max(abs(np.linalg.eigvals(A + B @ K))) < 1
    st, val = _clarabel(pb)
    assert st == "optimal" and abs(res.objective - val) <= 1e-6 * max(1.0, abs(val))
    Bbad = np.zeros((n, m))
    pb.lmis[0] = (Lmi("Schur form", [n, n], ">>", 1e-6)
                  .mat(0, 0, "P", 0.5 * np.eye(n), np.eye(n), he=True)
                  .mat(1, 1, "P", 0.5 * np.eye(n), np.eye(n), he=True)
                  .mat(0, 1, "P", A, np.eye(n)).mat(0, 1, "U", Bbad, np.eye(n)))
    bad = native.solve(pb)
    assert bad.status == "infeasible"
    _check_certificate(pb, bad)


def _fq_problem(robust: bool, **kw) -> Problem:
    """Problem (14) / (21) of the flat quadruped, as the design states it (``kw``: more
    bounds)."""
    from hinfwalk.model.flat_quadruped import flat_quadruped_model

    m = flat_quadruped_model()
    unc = m.uncertainty if robust else None
    sc = Scaling.for_model(m.A_r, m.B, m.A_rho, m.C, unc)
    As, Bs, Rs, Cs, us = sc.scale_data(m.A_r, m.B, m.A_rho, m.C, unc)
    return brl_problem(As, Bs, Rs, Cs, us, sc, robust=robust, alpha=1.0, beta=1e-3,
                       max_cond=1e3, **kw)


def test_cold_start_scale_of_the_problem(monkeypatch):
    """Problems (14) / (21) start from ``z = BRL_START_SCALE I``; a problem without a
    scale from ``z = I`` when small and from ``Z0_LARGE I`` when large."""
    from hinfwalk.design.continuous import problem as problem_mod

    pb = _fq_problem(False)
    assert pb.start_scale == problem_mod.BRL_START_SCALE == 100.0
    cp_ = native.compile_problem(pb)
    assert native.cold_scale(cp_) == 100.0
    _, s, z, tau, kap = native._start(cp_, None)
    assert all(np.array_equal(Z, 100.0 * np.eye(Z.shape[0])) for Z in z)
    assert all(np.array_equal(S, np.eye(S.shape[0])) for S in s) and tau == kap == 1.0
    plain = native.compile_problem(dataclasses.replace(pb, start_scale=None))
    assert native.cold_scale(plain) == 1.0  # (N = 47 < Z0_LARGE_N)
    assert all(np.array_equal(Z, np.eye(Z.shape[0])) for Z in native._start(plain, None)[2])
    monkeypatch.setattr(native, "Z0_LARGE_N", 10)
    assert native.cold_scale(plain) == native.Z0_LARGE


@pytest.mark.parametrize("robust", [False, True])
def test_start_scale_same_optimum_fewer_iterations(robust):
    """The flat quadruped's problem from ``z = 100 I`` and from ``z = I``: the same
    optimum (1e-7), in fewer iterations (measured 22 -> 16 hinf, 25 -> 18 robust)."""
    pb = _fq_problem(robust)
    big = native.solve(pb)
    one = native.solve(dataclasses.replace(pb, start_scale=None))
    assert big.status == one.status == "optimal"
    assert abs(big.objective - one.objective) <= 1e-7 * abs(one.objective)
    assert big.iterations < one.iterations, (big.iterations, one.iterations)


def test_cold_start_without_a_verdict_is_solved_again_from_identity(monkeypatch):
    """A cold start from ``z0 = 100`` that ends without a verdict (forced here) is solved
    once more from ``z = I``: its answer, both solves' iterations, a message saying so.
    Negative controls: where the second solve has no verdict either, the first result
    is returned; a warm start is not repeated."""
    pb = _fq_problem(False)
    real = native._solve_from
    seen: list[float] = []

    def first_fails(cp_, *, z0, **kw):
        seen.append(z0)
        res = real(cp_, z0=z0, **kw)
        if z0 != 1.0:
            res.status, res.message = "failed", "forced"
        return res

    monkeypatch.setattr(native, "_solve_from", first_fails)
    res = native.solve(pb)
    assert seen == [100.0, 1.0]
    want = real(native.compile_problem(pb), z0=1.0, tol=native.DEFAULT_TOL,
                tol_feas=native.DEFAULT_TOL_FEAS, max_iter=100, warm=None, verbose=False,
                qr_size=None, engine="auto", t0=0.0)
    assert res.status == "optimal"
    assert abs(res.objective - want.objective) <= 1e-12 * abs(want.objective)
    first = real(native.compile_problem(pb), z0=100.0, tol=native.DEFAULT_TOL,
                 tol_feas=native.DEFAULT_TOL_FEAS, max_iter=100, warm=None,
                 verbose=False, qr_size=None, engine="auto", t0=0.0)
    assert res.iterations == want.iterations + first.iterations
    assert "solved again from z0 = 1" in res.message
    # negative control: both solves without a verdict -> the first one is returned
    seen.clear()

    def both_fail(cp_, *, z0, **kw):
        seen.append(z0)
        res = real(cp_, z0=z0, **kw)
        res.status, res.message = "failed", f"forced at {z0:g}"
        return res

    monkeypatch.setattr(native, "_solve_from", both_fail)
    res = native.solve(pb)
    assert seen == [100.0, 1.0] and res.message == "forced at 100"
    # negative control: a warm start is not repeated
    seen.clear()
    monkeypatch.setattr(native, "_solve_from", first_fails)
    res = native.solve(pb, warm=want)
    assert seen == [100.0] and res.status == "failed"
