"""The closed loop on the nonlinear flat quadruped (hinfwalk.simulate.nonlinear).

Independent routes: the robot's own KKT method (for the fast KKT), the linear model's
exact zero-order-hold discretization (scipy expm) for the small-error response,
python-free closed forms for the contact check, scipy's pole placement for an
observer whose continuous closed loop is the design module's.
"""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest
import scipy.linalg as sla
from scipy.signal import place_poles

from hinfwalk.errors import InputError
from hinfwalk.model.flat_quadruped import flat_quadruped_model
from hinfwalk.simulate.constrained import KKTDynamics
from hinfwalk.simulate.nonlinear import (
    Feedback,
    consistent_state,
    contact_check,
    robot_from_model,
    simulate_nonlinear,
    true_robot,
)
from hinfwalk.simulate.scenarios import Push, make_scenario


@pytest.fixture(scope="module")
def model():
    return flat_quadruped_model()


@pytest.fixture(scope="module")
def K(model):
    """An LQR gain (Q = 200 I, R = I) that is stable sampled at 1 kHz with a delay."""
    X = sla.solve_continuous_are(model.A_r, model.B, 200 * np.eye(6), np.eye(4))
    return -model.B.T @ X


def test_fast_kkt_equals_robot_method(model):
    robot, q0 = true_robot(model, np.array([0.01, 0.005, -0.01, 0.0]))
    kkt = KKTDynamics(robot)
    rng = np.random.default_rng(3)
    for _ in range(5):
        q = q0 + 0.05 * rng.normal(size=7)
        v = rng.normal(size=7)
        u = rng.normal(size=4) * 5
        f = rng.normal(size=7)
        a1, l1 = kkt.dynamics(q, v, u, (2500.0, 100.0), f)
        a2, l2 = robot.constrained_dynamics(q, v, u, baumgarte=(2500.0, 100.0), external=f)
        np.testing.assert_allclose(a1, a2, rtol=1e-12, atol=1e-10)
        np.testing.assert_allclose(l1, l2, rtol=1e-12, atol=1e-10)
        h, J = kkt.constraints(q)
        np.testing.assert_allclose(h, robot.constraint_residual(q), atol=1e-15)
        np.testing.assert_allclose(J, robot.constraint_jacobian(q), atol=1e-15)


def test_u0_without_offset_stays_at_equilibrium(model):
    res = simulate_nonlinear(np.zeros((4, 6)), model, make_scenario("rest", model, duration=1.0))
    q0 = model.x0[7:]
    assert res.metrics["completed"]
    # the open loop is unstable (eigenvalues +-5.4 /s): round-off grows as e^{5.4 t}
    assert np.max(np.abs(res.q - q0[None, :])) < 1e-9
    assert np.max(np.abs(res.v)) < 1e-8
    np.testing.assert_allclose(res.u, np.broadcast_to(model.u0, res.u.shape), atol=1e-12)
    # the contact forces are the statics' (least-norm torque rule)
    lam = np.asarray(model.parameters["statics"]["lambda"])
    np.testing.assert_allclose(res.forces[-1], lam, rtol=1e-8)
    assert res.metrics["contact_feasible"]
    assert res.metrics["max_drift"] < 1e-12


def _linear_zoh(model, K, r0, n, h):
    """Exact ZOH discretization of r' = A_r r + B K r_k (independent of the robot code)."""
    A, B = model.A_r, model.B
    nx, nu = B.shape
    M = np.zeros((nx + nu, nx + nu))
    M[:nx, :nx], M[:nx, nx:] = A, B
    E = sla.expm(M * h)
    Phi, Gam = E[:nx, :nx], E[:nx, nx:]
    out = [r0]
    for _ in range(n):
        out.append(Phi @ out[-1] + Gam @ (K @ out[-1]))
    return np.array(out)


def test_small_errors_match_linear_model_with_quadratic_gap(model, K):
    """The gap to the linear model shrinks like eps^2 (nonlinear terms are second order)."""
    base = np.array([0.01, 0.02, 0.05])  # the linear experiments' initial error
    eps = [0.1, 0.2, 0.4]
    gaps, sizes = [], []
    for e in eps:
        sc = make_scenario("rest", model, duration=0.4, body_error=e * base)
        res = simulate_nonlinear(K, model, sc, delay_samples=0)
        lin = _linear_zoh(model, K, res.r[0], len(res.t) - 1, 1e-3)
        gaps.append(np.max(np.linalg.norm(res.r - lin, axis=1)))
        sizes.append(np.linalg.norm(res.r[0]))
        assert res.metrics["max_drift"] < 1e-8
    gaps, sizes = np.array(gaps), np.array(sizes)
    # the response itself is of the size of r0; the gap is far smaller
    assert np.all(gaps / sizes < 0.05)
    slope = np.polyfit(np.log(sizes), np.log(gaps), 1)[0]
    assert 1.8 < slope < 2.2, (slope, gaps, sizes)


def _linear_zoh_delayed(model, K, r0, n, h):
    """The sampled law with one sample of delay on the linear model, step by step: the
    torque computed from r_k acts over [t_{k+1}, t_{k+2}); over the first period the
    engine holds the first computed torque K r_0 (its start-up convention)."""
    A, B = model.A_r, model.B
    nx, nu = B.shape
    M = np.zeros((nx + nu, nx + nu))
    M[:nx, :nx], M[:nx, nx:] = A, B
    E = sla.expm(M * h)
    Phi, Gam = E[:nx, :nx], E[:nx, nx:]
    out, held = [r0], K @ r0
    for _ in range(n):
        r = out[-1]
        out.append(Phi @ r + Gam @ held)
        held = K @ r
    return np.array(out)


def test_delayed_engine_matches_the_delayed_linear_loop(model, K):
    """The engine's default (one sample of delay) against the delayed linear sampled loop.
    Measured relative gaps: 0.0056 (eps 0.1), 0.0112 (eps 0.2): linear in eps, i.e. the
    absolute gap is second order. The same run against the loop without delay is off by
    0.21: dropping the delay in the engine (or counting it twice) fails this test."""
    base = np.array([0.01, 0.02, 0.05])
    rel = []
    for e in (0.1, 0.2):
        sc = make_scenario("rest", model, duration=0.2, body_error=e * base)
        res = simulate_nonlinear(K, model, sc, delay_samples=1)
        n, size = len(res.t) - 1, np.linalg.norm(res.r[0])
        lin1 = _linear_zoh_delayed(model, K, res.r[0], n, 1e-3)
        lin0 = _linear_zoh(model, K, res.r[0], n, 1e-3)
        rel.append(np.max(np.linalg.norm(res.r - lin1, axis=1)) / size)
        assert rel[-1] < 0.02, rel  # 2x the measured gap at eps = 0.2
        assert np.max(np.linalg.norm(res.r - lin0, axis=1)) / size > 0.1
    assert 1.7 < rel[1] / rel[0] < 2.3  # second-order nonlinearity: relative gap ~ eps


def test_drift_below_1e8_under_a_push(model, K):
    sc = make_scenario("push", model, duration=2.0)
    res = simulate_nonlinear(K, model, sc)
    m = res.metrics
    assert m["completed"] and not m["diverged"]
    assert m["max_drift_position"] < 1e-8 and m["max_drift_velocity"] < 1e-8
    # one RK4 step alone (before the projection) drifts more, yet stays small
    assert m["max_step_drift_position"] >= m["max_drift_position"]
    # the robot stands on its true contacts the whole time
    robot, _ = true_robot(model, sc.offset)
    assert np.max(np.abs(robot.constraint_residual(res.q[-1]))) < 1e-8
    # the push is there: 4 N s on 22 kg, minus what the feet and the controller take
    i0, i1 = np.searchsorted(res.t, [0.5, 0.6])
    assert res.v[i1, 0] - res.v[i0, 0] > 0.05


def test_offset_equilibrium_close_to_linear_prediction(model):
    """The nonlinear steady error of the 2 cm offset is the linear model's
    -(A_r + B K)^-1 A_rho rho up to second-order terms (measured: 6 % at 2 cm, 2 % at
    0.5 cm; the loop's slowest pole is -1 /s, hence 6 s)."""
    X = sla.solve_continuous_are(model.A_r, model.B, 2000 * np.eye(6), 5 * np.eye(4))
    Kf = -model.B.T @ X / 5
    sc = make_scenario("offset", model, duration=6.0, body_error=np.zeros(3))
    res = simulate_nonlinear(Kf, model, sc)
    r_lin = -np.linalg.solve(model.A_r + model.B @ Kf, model.A_rho @ sc.rho)
    assert np.linalg.norm(res.r[-1] - r_lin) < 0.08 * np.linalg.norm(r_lin)
    assert res.metrics["ss_error"] == pytest.approx(np.linalg.norm(r_lin), rel=0.08)


def test_slip_with_tiny_friction_is_reported(model, K):
    sc = make_scenario("rest", model, duration=0.2, friction=0.1)
    res = simulate_nonlinear(K, model, sc)
    m = res.metrics
    assert not m["contact_feasible"]
    assert m["lift_or_slip_time"] == 0.0
    kinds = {(e["foot"], e["kind"]) for e in m["contact"]["events"]}
    assert kinds == {("front", "slip"), ("rear", "slip")}
    # |fx| / fz of the statics = 26.82 / 107.91
    assert m["contact"]["max_friction_ratio"] == pytest.approx(26.82 / 107.91, rel=1e-3)


def test_big_push_reports_lift_or_slip(model, K):
    push = Push(0.1, 0.05, np.array([0.0, 3000.0]))  # a violent upward kick
    sc = make_scenario("rest", model, duration=0.4, push=push)
    res = simulate_nonlinear(K, model, sc)
    m = res.metrics
    assert not m["contact_feasible"]
    assert 0.1 <= m["lift_or_slip_time"] <= 0.16
    assert any(e["kind"] == "lift" for e in m["contact"]["events"])


def test_contact_check_closed_form():
    t = np.arange(5) * 0.1
    F = np.array([[1, 10, 1, 10], [8, 10, 1, 10], [1, 10, 1, -1], [1, 10, 1, 10], [1, 10, 1, 10]])
    c = contact_check(t, F, 0.7)
    assert not c["feasible"]
    assert c["events"] == [
        {"foot": "front", "kind": "slip", "time": 0.1, "samples": 1},
        {"foot": "rear", "kind": "lift", "time": 0.2, "samples": 1},
    ]
    assert c["min_normal_force"] == -1
    assert c["first_violation_time"] == 0.1
    assert contact_check(t, np.abs(F) * [0, 1, 0, 1], 0.7)["feasible"]


def test_consistent_state_satisfies_true_constraints(model):
    robot, q0 = true_robot(model, np.array([0.02, 0.02, -0.02, 0.0]))
    q_guess = q0.copy()
    q_guess[:3] += [0.01, 0.02, 0.05]
    q, v = consistent_state(robot, q_guess, np.ones(7))
    assert np.max(np.abs(robot.constraint_residual(q))) < 1e-12
    assert np.max(np.abs(robot.constraint_jacobian(q) @ v)) < 1e-12
    np.testing.assert_allclose(q[:3], q_guess[:3])  # the body is where it was put
    feet = robot.contact_positions(q)
    np.testing.assert_allclose(feet[0, [0, 2]], [0.17, 0.02], atol=1e-12)
    np.testing.assert_allclose(feet[1, [0, 2]], [-0.17, 0.0], atol=1e-12)


def test_mismatch_robot_has_true_parameters(model, K):
    sc = make_scenario("mismatch", model, duration=0.3)
    robot, _ = robot_from_model(model, sc.params)
    masses = [robot.model.inertias[i].mass for i in range(1, robot.model.njoints)]
    assert masses[2] == pytest.approx(9.0) and masses[3] == pytest.approx(3.3)
    res = simulate_nonlinear(K, model, sc)
    assert res.metrics["completed"] and res.metrics["max_drift"] < 1e-8
    # the model's u0 no longer holds the heavier legs: the loop moves off q0
    assert res.metrics["ss_error"] > 1e-3


def test_bad_inputs(model):
    with pytest.raises(InputError, match="4 x 6"):
        Feedback(np.zeros((3, 6)), model, 1000.0)
    with pytest.raises(InputError, match="unknown scenario"):
        make_scenario("moonwalk", model)
    with pytest.raises(InputError, match="unknown scenario field"):
        make_scenario("offset", model, speed=3)
    other = model.__class__(
        name="other", A_r=model.A_r, B=model.B, A_rho=model.A_rho, C=model.C,
        uncertainty=None,
    )
    with pytest.raises(InputError, match="flat quadruped"):
        simulate_nonlinear(np.zeros((4, 6)), other, "rest")


def test_observer_feedback_matches_continuous_closed_loop(model, K):
    """The sampled observer (exact ZOH of its ODE) on the linear plant converges to the
    design module's continuous closed loop as the rate grows."""
    from hinfwalk.design.observer import observer_closed_loop, static_basis

    A_r, B, A_rho = model.A_r, model.B, model.A_rho
    n, s = A_r.shape[0], A_rho.shape[1]
    V = static_basis(A_rho)
    q = V.shape[1]
    A_w = A_rho @ V
    A_a = np.block([[A_r, A_w], [np.zeros((q, n)), np.zeros((q, q))]])
    C_a = np.hstack([np.eye(n), np.zeros((n, q))])
    poles = -np.linspace(20, 40, n + q)
    L_a = place_poles(A_a.T, C_a.T, poles).gain_matrix.T
    L = np.vstack([L_a[:n], V @ L_a[n:]])
    K_rho = -np.linalg.pinv(B) @ A_rho
    ctrl = SimpleNamespace(method="observer", K=K, extra={"K_rho": K_rho, "L": L}, options={})
    cl = observer_closed_loop(model, K, K_rho, L, basis=V)
    rho = 0.05 * np.ones(s) / math.sqrt(s)
    r0 = 0.02 * np.ones(n)
    T = 1.0
    # continuous reference
    x0 = np.concatenate([r0, np.zeros(n + q)])
    xinf = -np.linalg.solve(cl.A, cl.B @ rho)
    ref = xinf + sla.expm(cl.A * T) @ (x0 - xinf)
    errs = []
    for rate in (1000.0, 4000.0):
        fb = Feedback(ctrl, model, rate)
        h = 1.0 / rate
        # exact ZOH of the linear plant r' = A_r r + B u~ + A_rho rho
        M = np.zeros((n + 4 + 1, n + 4 + 1))
        M[:n, :n], M[:n, n : n + 4], M[:n, n + 4] = A_r, B, A_rho @ rho
        E = sla.expm(M * h)
        Phi, Gam, Er = E[:n, :n], E[:n, n : n + 4], E[:n, n + 4]
        r = r0.copy()
        for _ in range(int(round(T * rate))):
            u_tilde = fb.step(r) - fb.u0
            r = Phi @ r + Gam @ u_tilde + Er
        errs.append(np.linalg.norm(r - ref[:n]))
    # the sampled loop converges to the continuous one at first order in the period
    assert errs[1] < 0.4 * errs[0]
    assert errs[1] < 0.05 * np.linalg.norm(x0[:n] - xinf[:n])
