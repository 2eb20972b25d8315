"""The sampled-loop SDPs (D6)-(D8), (B1'), torque) as one problem description, solved
by both backends. Independent routes: (D7) against the Young-relaxed condition it is the
Schur complement of; the native optimum against Clarabel's on the same description, both
points checked on :meth:`Lmi.slack` (numbers, not a solver's compiled operator) and both
gains certified on the exactly discretized loop (Schur stability, exact discrete norm);
the closed-form coordinates (:func:`reference_balance`) against the plain ones on the
conditioning of the same returned ``P``."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from hinfwalk.design import discrete as d
from hinfwalk.design.api import random_model
from hinfwalk.design.backends import native
from hinfwalk.design.backends.cvxpy_backend import to_cvxpy, values
from hinfwalk.design.lmi import schur_complement
from hinfwalk.design.problem import Problem
from hinfwalk.design.sampled import design as sampled_design_mod
from hinfwalk.design.sampled import problem as sampled_problem_mod
from hinfwalk.design.sampled import solve as sampled_solve
from hinfwalk.design.scaling import Scaling
from hinfwalk.model.flat_quadruped import flat_quadruped_model

RATE = 1000.0


def test_d7_is_the_schur_form_of_young_relaxed_d6():
    model = flat_quadruped_model()
    pl = d.augmented_plant(model.A_r, model.B, model.A_rho, model.C, RATE)
    ch = d.delta_uncertainty(pl, model.A_r, model.B, model.A_rho, model.uncertainty)
    rng = np.random.default_rng(5)
    nx = pl.nx
    X = rng.normal(size=(nx, nx))
    P, Y, g, eps = X @ X.T + np.eye(nx), rng.normal(size=(pl.m, nx)), 0.8, [0.3, 0.5, 0.7]
    L7 = np.asarray(d.lmi_delta_robust(pl.Ad_aug, pl.Bd_aug, pl.Ed_aug, pl.C, pl.T, ch, P, Y,
                                       g, eps))
    L6 = np.asarray(d.lmi_delta(pl.Ad_aug, pl.Bd_aug, pl.Ed_aug, pl.C, pl.T, P, Y, g))
    # Young: L6 + sum eps e e^T + g^T g / eps, e = [Em; 0], g = [Hx P, sqrt(T) Hx P, Hw, 0]
    ref = L6.copy()
    rt = np.sqrt(pl.T)
    for c, e in zip(ch, eps, strict=True):
        E = np.zeros((L6.shape[0], c.Em.shape[1]))
        E[:nx] = c.Em
        G = np.hstack([c.Hx @ P, rt * c.Hx @ P, c.Hw, np.zeros((c.Hx.shape[0], pl.C.shape[0]))])
        ref += e * E @ E.T + G.T @ G / e
    k = L6.shape[0]
    got = schur_complement(L7, k)
    # entries up to ~1e6 (1/T scaled data times P): rounding of the products
    assert np.allclose(got, ref, rtol=1e-9, atol=1e-10 * np.abs(ref).max())


def _design_problem(model, method, monkeypatch, **kw):
    """The design (default solver order) and every description it solved."""
    seen = []
    orig = sampled_solve.solve_problem

    def spy(pb, *a, **k):
        seen.append(pb)
        return orig(pb, *a, **k)

    monkeypatch.setattr(sampled_solve, "solve_problem", spy)
    # gain_fill=None: one solve at the LMI's bound, so the last description is the design's
    ctrl = d.design_discrete(model, method, rate=RATE, max_gain=500.0, gain_fill=None, **kw)
    monkeypatch.undo()
    return ctrl, seen


def _uncapped(pb: Problem, res) -> Problem:
    """``pb`` without the cap on the -eta reward, where the native optimum leaves it
    inactive (then both have the same optimum; Clarabel fails on the capped form of the
    flat quadruped's problems, docs/sampled.md)."""
    assert float(res.values["eta"]) <= 1e-2 * sampled_problem_mod.ETA_MAX_SCALED
    return Problem(pb.name, pb.variables, [lm for lm in pb.lmis if lm.name != "eta <= eta_max"],
                   pb.linear, pb.quadratic, pb.constant)


def _clarabel(pb: Problem):
    prob, vs = to_cvxpy(pb)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        try:  # the referee's tolerance: at 1e-8 Clarabel stops ~1e-6 above the optimum
            prob.solve(solver="CLARABEL", tol_gap_abs=1e-9, tol_gap_rel=1e-9, tol_feas=1e-9,
                       max_iter=300)
        except Exception:  # noqa: BLE001 - a failed referee is a result here
            return None, None
    return prob, vs


def _certify_values(pl, scaling, vals):
    D = np.asarray(scaling["D"])
    Sv = D[pl.n:pl.n + pl.m]
    P, Y = vals["P"], vals["Y"]
    Kxi = Sv[:, None] * np.linalg.solve((P + P.T) / 2, Y.T).T / D[None, :]
    gamma = scaling["c"] / scaling["a"] * float(vals["gamma"])
    return d.discrete_certificate(pl, Kxi, gamma)[1], Kxi


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_native_and_clarabel_on_random_sampled_problems(seed, monkeypatch):
    model = random_model(seed, n_dof=1 + seed % 2, m=1 + seed % 2, s=2)
    ctrl, seen = _design_problem(model, "robust", monkeypatch)
    assert len(seen) == 1 and ctrl.solver.name == "NATIVE"  # one solve, native first
    pb = seen[-1]
    res = native.solve(pb)
    assert res.status == "optimal"
    prob, vs = _clarabel(_uncapped(pb, res))
    # every LMI of the description holds at the native point (numbers, not the solver's
    # compiled operator)
    for lm in pb.lmis:
        assert np.linalg.eigvalsh(lm.slack(res.values)).min() > -1e-7, lm.name
    if prob is not None and prob.status == "optimal":
        for lm in pb.lmis:
            if lm.name != "eta <= eta_max":
                assert np.linalg.eigvalsh(lm.slack(values(vs))).min() > -1e-6, lm.name
        # the native optimum is at least as good as Clarabel's point: Clarabel stops well
        # above the optimum on these (measured 17 %-47 % higher objectives, docs/sampled.md)
        assert res.objective <= prob.value + 1e-6 * max(1.0, abs(prob.value))
    assert abs(pb.objective(res.values) - res.objective) <= 1e-9 * max(1.0, abs(res.objective))
    # the native gain, mapped back like the design's, is certified on the exact loop
    pl = d.augmented_plant(model.A_r, model.B, model.A_rho, model.C, RATE)
    cert, Kxi = _certify_values(pl, ctrl.extra["scaling"], res.values)
    assert cert.valid, cert.extra["checks_failed"]
    assert np.linalg.norm(Kxi[:, :pl.n], 2) <= 500.0 * (1 + 1e-6)


@pytest.mark.parametrize("method", ["hinf", "robust"])
@pytest.mark.parametrize("linearization", ["fd", "analytical"])
def test_flat_quadruped_native_and_clarabel_agree(monkeypatch, linearization, method):
    # the description the design solves, once (no pre-solve, no retries), in the closed-form
    # coordinates; the native optimum and Clarabel's (as referee, at 1e-9) on it agree
    # where Clarabel answers (hinf, measured 7e-8 relative on both linearizations; the
    # analytical case was 1.4e-6 apart in the former coordinates); on the robust problem
    # Clarabel does not answer, and the native point's LMIs and certificate are checked
    model = flat_quadruped_model(linearization=linearization)
    ctrl, seen = _design_problem(model, method, monkeypatch)
    assert len(seen) == 1 and ctrl.solver.name == "NATIVE" and ctrl.certificate.valid
    pb = seen[-1]
    obj = ctrl.extra["objective_value"]
    res = native.solve(pb)
    prob, vs = _clarabel(_uncapped(pb, res))
    pl = d.augmented_plant(model.A_r, model.B, model.A_rho, model.C, RATE)
    if method == "hinf":
        assert prob is not None and prob.status == "optimal"
        assert abs(obj - prob.value) <= 1e-6 * abs(prob.value)
        assert _certify_values(pl, ctrl.extra["scaling"], values(vs))[0].valid
    for lm in pb.lmis:
        assert np.linalg.eigvalsh(lm.slack(res.values)).min() > -1e-7, lm.name
    assert _certify_values(pl, ctrl.extra["scaling"], res.values)[0].valid


def _plain_D(model, rows, robust):
    sc = Scaling.for_model(model.A_r, model.B, model.A_rho, model.C,
                           model.uncertainty if robust else None)
    return np.concatenate([sc.T, sc.S, sc.tau * sc.T[list(rows)]])


@pytest.mark.parametrize("method,integral", [("hinf", False), ("robust", True)])
def test_closed_form_coordinates_condition_p(monkeypatch, method, integral):
    # the same returned P in the design's coordinates and in the plain ones of Scaling
    # (the held torque scaled by the input's column norm only, the time scale 1/||A_r||):
    # measured cond 4e4 / 7e3 against 8e8 / 5e6 (benchmarks/bench_sampled.py)
    model = flat_quadruped_model()
    ctrl = d.design_discrete(model, method, rate=RATE, integral=integral, max_gain=500.0,
                             max_cond=1e3, gain_fill=None)
    sc = ctrl.extra["scaling"]
    D = np.asarray(sc["D"])
    P = np.asarray(ctrl.extra["P"])
    kap = 1.0 / (sc["tau"] * sc["a"] * sc["c"])
    Ps = P / (kap * np.outer(D, D))
    assert np.isclose(np.linalg.cond(Ps), ctrl.certificate.extra["cond_P_scaled"], rtol=1e-6)
    rows = ctrl.sampling["integral"]["rows"] if integral else []
    Dp = _plain_D(model, rows, method == "robust")
    cond_plain = np.linalg.cond(P / np.outer(Dp, Dp))
    assert np.linalg.cond(Ps) <= 1e5
    assert cond_plain >= 1e2 * np.linalg.cond(Ps)  # the negative control: plain coordinates
    # the torque block of P~ is O(1) against r's (the reference balance's point), and
    # 1e3 times larger or more in the plain coordinates
    nr, mu = model.B.shape
    dg, dp = np.diag(Ps), np.diag(P / np.outer(Dp, Dp))
    assert dg[nr:nr + mu].max() / dg[:nr].max() <= 1e2
    assert dp[nr:nr + mu].max() / dp[:nr].max() >= 1e3


def test_reference_balance_closed_form():
    # sqrt(diag(X^-1)) of the sampled loop's Riccati solution, checked against python's
    # own DARE residual and against the optimal P's torque-to-position ratio order
    import scipy.linalg

    model = flat_quadruped_model()
    pl = d.augmented_plant(model.A_r, model.B, model.A_rho, model.C, RATE)
    b = sampled_problem_mod.reference_balance(pl, model.A_r, model.B, model.A_rho, model.C,
                                              None, False)
    assert b.shape == (pl.nx,) and np.all(np.log2(b) == np.round(np.log2(b)))
    assert b[:pl.n].min() == 1.0
    # the held torque is balanced ~1e3 above r (P_uu / P_rr ~ 1e6 at the optimum)
    assert b[pl.n:].min() >= 2.0**8
    # an independent Riccati route: python-control's dare on the same weights
    sc = Scaling.for_model(model.A_r, model.B, model.A_rho, model.C)
    D0 = np.concatenate([sc.T, sc.S])
    A = pl.A / D0[:, None] * D0[None, :]
    B = pl.B / D0[:, None] * sc.S[None, :]
    Cs = pl.C * D0[None, :]
    Q = Cs.T @ Cs
    Q = Q / np.linalg.norm(Q, 2)
    Q = Q + sampled_problem_mod.REFERENCE_EPS * np.linalg.norm(Q, 2) * np.eye(pl.nx)
    control = pytest.importorskip("control")
    X, _, _ = control.dare(A, B, Q, np.eye(pl.m))
    ref = np.sqrt(np.diag(np.linalg.inv(X)))
    ref = 2.0 ** np.round(np.log2(ref / ref[:pl.n].min()))
    assert np.array_equal(ref, b)
    X2 = scipy.linalg.solve_discrete_are(A, B, Q, np.eye(pl.m))
    assert np.allclose(X, X2, rtol=1e-8, atol=1e-12 * np.abs(X2).max())


def test_the_eta_cap_bounds_an_objective_that_has_no_minimum(monkeypatch):
    # a 2-state plant with 4 inputs: the paper's -eta reward alone has no minimum on its
    # sampled problem (the former "unbounded"); with the cap the design answers, certified,
    # at eta~ = cap, and raising the cap lowers the objective by about kappa * (the rise)
    from hinfwalk.design.api import random_plant

    model = random_plant(0, 2, 4)
    ctrl, seen = _design_problem(model, "hinf", monkeypatch)
    assert ctrl.certificate.valid
    assert any("cap on the -eta reward binds" in msg for msg in ctrl.solver.messages)
    cap = sampled_problem_mod.ETA_MAX_SCALED
    kap = ctrl.extra["scaling"]["eta_max"] / cap
    assert ctrl.extra["eta"] == pytest.approx(kap * cap, rel=1e-5)
    pb = seen[-1]
    uncapped = Problem(pb.name, pb.variables,
                       [lm for lm in pb.lmis if lm.name != "eta <= eta_max"],
                       pb.linear, pb.quadratic, pb.constant)
    assert native.solve(uncapped).status != "optimal"  # negative control: no minimum
    monkeypatch.setattr(sampled_problem_mod, "ETA_MAX_SCALED", 2 * cap)
    higher = d.design_discrete(model, "hinf", rate=RATE, max_gain=500.0, gain_fill=None)
    drop = ctrl.extra["objective_value"] - higher.extra["objective_value"]
    assert drop == pytest.approx(kap * cap, rel=0.05)


def test_a_stalled_native_iterate_is_returned_only_with_its_certificate(monkeypatch):
    # the robust design with integral action: the native solver stalls at a relative gap
    # ~1e-6 (measured), and its gain passes the certificate; with the certificate forced
    # to fail, the stalled iterate is not returned (the next solver decides, or a typed
    # error), the gate the status "..., certified" stands for
    from hinfwalk.errors import DesignError

    model = flat_quadruped_model()
    kw = dict(rate=RATE, integral=True, max_gain=500.0, max_cond=1e3, gain_fill=None)
    ctrl = d.design_discrete(model, "robust", **kw)
    assert ctrl.certificate.valid and ctrl.solver.name == "NATIVE"
    assert ctrl.solver.status == "optimal_inaccurate, certified"
    assert any("passes the certificate" in m for m in ctrl.solver.messages)
    monkeypatch.setattr(sampled_solve, "_passes", lambda *a, **k: ["forced to fail"])
    # (no search over relaxed bounds where the other solvers fail too: seconds of solves)
    monkeypatch.setattr(sampled_design_mod, "bound_infeasibility", lambda *a, **k: None)
    monkeypatch.setattr(sampled_solve, "SAMPLED_SOLVERS", ("NATIVE", "CLARABEL"))
    try:
        other = d.design_discrete(model, "robust", **kw)
    except DesignError:
        return
    assert not other.solver.status.endswith("certified") and other.solver.name != "NATIVE"
    assert other.certificate.valid
