"""The sampled-loop SDPs (D6)-(D8), (B1'), torque) as one problem description, solved
by both backends. Independent routes: (D7) against the Young-relaxed condition it is the
Schur complement of; the native optimum against Clarabel's on the same description, both
points checked on :meth:`Lmi.slack` (numbers, not a solver's compiled operator) and both
gains certified on the exactly discretized loop (Schur stability, exact discrete norm)."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from hinfwalk.design import discrete as d
from hinfwalk.design.api import random_model
from hinfwalk.design.backends import native
from hinfwalk.design.backends.cvxpy_backend import to_cvxpy, values
from hinfwalk.design.lmi import schur_complement
from hinfwalk.design.sampled import solve as sampled_solve
from hinfwalk.model.flat_quadruped import flat_quadruped_model

RATE = 1000.0


def _problem(model, robust: bool, **kw):
    pl = d.augmented_plant(model.A_r, model.B, model.A_rho, model.C, RATE)
    unc = model.uncertainty if robust else None
    data = d._scaled(pl, model.A_r, model.B, model.A_rho, model.C, unc, robust, 1.0, 8.0)
    pb, _ = d.sampled_problem(pl, *data, robust=robust, **kw)
    return pl, data, pb


def _gain(data, vals):
    sc, D, Sv = data[0], data[1], data[2]
    P, Y = np.asarray(vals["P"]), np.asarray(vals["Y"])
    Ks = np.linalg.solve((P + P.T) / 2, Y.T).T
    return Sv[:, None] * Ks / D[None, :], sc.c / sc.a * float(vals["gamma"])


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


def _design_problem(model, method, monkeypatch):
    """The last description the sampled design solves (after its balancing and retries)."""
    seen = []
    orig = sampled_solve.solve_problem

    def spy(pb, *a, **k):
        seen.append(pb)
        return orig(pb, *a, **k)

    monkeypatch.setattr(sampled_solve, "solve_problem", spy)
    # gain_fill=None: one solve at the LMI's bound, so the last description is the design's
    ctrl = d.design_discrete(model, method, rate=RATE, max_gain=500.0, solver="CLARABEL",
                             gain_fill=None)
    monkeypatch.undo()
    return ctrl, seen[-1]


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_native_and_clarabel_on_random_sampled_problems(seed, monkeypatch):
    model = random_model(seed, n_dof=1 + seed % 2, m=1 + seed % 2, s=2)
    method = "robust"  # (hinf: Clarabel ends inaccurate on seeds 0-2 at every time scale)
    ctrl, pb = _design_problem(model, method, monkeypatch)
    sc = ctrl.extra["scaling"]
    res = native.solve(pb)
    prob, vs = to_cvxpy(pb)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        prob.solve(solver="CLARABEL", tol_gap_abs=1e-8, tol_gap_rel=1e-8, tol_feas=1e-8)
    assert res.status == "optimal"
    for vals, tol in ((res.values, 1e-7), (values(vs), 1e-6)):
        # every LMI of the description holds at both points (to the solvers' feasibility
        # tolerance on O(1) scaled data)
        for lm in pb.lmis:
            assert np.linalg.eigvalsh(lm.slack(vals)).min() > -tol, lm.name
    # the native optimum is at least as good as Clarabel's point: Clarabel stops well
    # above the optimum on these (measured 1.6x-41x higher objectives, docs/sampled.md)
    assert res.objective <= prob.value + 1e-6 * max(1.0, abs(prob.value))
    assert abs(pb.objective(res.values) - res.objective) <= 1e-9 * max(1.0, abs(res.objective))
    # the native gain, mapped back like the design's, is certified on the exact loop
    D = np.asarray(sc["D"])
    Sv = np.asarray(sc["S"]) * sc["u_scale"]
    P, Y = res.values["P"], res.values["Y"]
    Kxi = Sv[:, None] * np.linalg.solve((P + P.T) / 2, Y.T).T / D[None, :]
    gamma = sc["c"] / sc["a"] * float(res.values["gamma"])
    rows = ctrl.sampling["integral"]["rows"] if ctrl.sampling["integral"] else ()
    pl = d.augmented_plant(model.A_r, model.B, model.A_rho, model.C, RATE, rows)
    cl, cert = d.discrete_certificate(pl, Kxi, gamma)
    assert cert.valid, cert.extra["checks_failed"]
    assert np.linalg.norm(Kxi[:, :pl.n], 2) <= 500.0 * (1 + 1e-6)


def test_native_and_clarabel_agree_on_flat_quadruped_robust():
    # the description the design solves (u_scale from the balancing solve: 64)
    model = flat_quadruped_model()
    pl = d.augmented_plant(model.A_r, model.B, model.A_rho, model.C, RATE)
    data = d._scaled(pl, model.A_r, model.B, model.A_rho, model.C, model.uncertainty, True,
                     64.0, 8.0)
    pb, _ = d.sampled_problem(pl, *data, robust=True, max_gain=500.0)
    res = native.solve(pb)
    prob, vs = to_cvxpy(pb)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        prob.solve(solver="CLARABEL", tol_gap_abs=1e-8, tol_gap_rel=1e-8, tol_feas=1e-8)
    assert prob.status == "optimal"
    # Clarabel stops above the optimum here: measured (Clarabel 0.11.1) 17.8330712, also
    # with its tolerances at 1e-10 (then "optimal_inaccurate"), against the native
    # 17.8330422 whose own dual objective (17.8330421) bounds the optimum from below:
    # the native optimum is at least as good as Clarabel's and within 1e-5 of it, and
    # where native reports "optimal" its primal-dual gap certifies it to 1e-8
    assert res.status in ("optimal", "optimal_inaccurate")
    assert res.objective <= prob.value + 1e-6 * abs(prob.value)
    assert abs(res.objective - prob.value) <= 1e-5 * abs(prob.value)
    if res.status == "optimal":
        assert res.residuals["pobj"] - res.residuals["dobj"] <= 1e-8 * abs(res.objective)
        assert max(res.residuals["primal"], res.residuals["dual"]) <= native.ACCEPT_FEAS
    for vals in (res.values, values(vs)):
        Kxi, gamma = _gain(data, vals)
        cl, cert = d.discrete_certificate(pl, Kxi, gamma)
        assert cert.valid, cert.extra["checks_failed"]


def _certify_values(pl, pb_scaling, vals):
    D = np.asarray(pb_scaling["D"])
    Sv = np.asarray(pb_scaling["S"]) * pb_scaling["u_scale"]
    P, Y = vals["P"], vals["Y"]
    Kxi = Sv[:, None] * np.linalg.solve((P + P.T) / 2, Y.T).T / D[None, :]
    gamma = pb_scaling["c"] / pb_scaling["a"] * float(vals["gamma"])
    return d.discrete_certificate(pl, Kxi, gamma)[1]


@pytest.mark.parametrize("linearization", [
    "fd",
    # on the analytical model (A_r within 1e-8 of the fd one) the balanced problem's native
    # optimum sits 1.4e-6 relative from Clarabel's (CVXOPT, the referee, fails on it): the
    # sampled problem's conditioning, not the linearization, is what decides (docs/sampled.md)
    pytest.param("analytical", marks=pytest.mark.xfail(
        strict=True, reason="native and Clarabel 1.4e-6 apart on this ill-conditioned problem")),
])
def test_flat_quadruped_hinf_native_after_balancing(monkeypatch, linearization):
    # the native solver stalls on the first coordinates (relative gap ~3e-5) and solves
    # once xi is balanced on the failed iterate's diag(P~); Clarabel on the same balanced
    # description reaches the same optimum
    model = flat_quadruped_model(linearization=linearization)
    seen = []
    orig = sampled_solve.solve_problem

    def spy(pb, *a, **k):
        seen.append(pb)
        return orig(pb, *a, **k)

    monkeypatch.setattr(sampled_solve, "solve_problem", spy)
    ctrl = d.design_discrete(model, "hinf", rate=RATE, max_gain=500.0, max_cond=1e3,
                             solver="native", gain_fill=None)
    monkeypatch.undo()
    sc = ctrl.extra["scaling"]
    assert ctrl.solver.name == "NATIVE" and sc["balance"] is not None
    assert ctrl.certificate.valid
    pb = seen[-1]
    prob, vs = to_cvxpy(pb)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        prob.solve(solver="CLARABEL", tol_gap_abs=1e-8, tol_gap_rel=1e-8, tol_feas=1e-8)
    assert prob.status == "optimal"
    obj = ctrl.extra["objective_value"]
    # measured 8.5e-8 relative; 1e-6 is the agreement the native solver's tests ask
    assert abs(obj - prob.value) <= 1e-6 * abs(prob.value)
    pl = d.augmented_plant(model.A_r, model.B, model.A_rho, model.C, RATE)
    assert _certify_values(pl, sc, values(vs)).valid
