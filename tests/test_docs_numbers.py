"""Numbers quoted in docs/model.md, docs/simulation.md and docs/design.md, recomputed.

Each is checked by a route other than the code that produced it where one exists (a
closed form of the statics, the robot's own KKT dynamics for the disturbance wrench,
Slycot for norms, a linear solve for steady states). Tolerances: the digits the docs
show (half a unit of the last one), or 1e-2 relative where the optimum is flat (the
gains of the designs move by ~1e-3 between solvers).
"""

from __future__ import annotations

import warnings

import control
import numpy as np
import pytest

from hinfwalk.design.api import design
from hinfwalk.model.flat_quadruped import flat_quadruped_model


@pytest.fixture(scope="module")
def fq():
    return flat_quadruped_model()


def _slycot(model, K):
    A = model.A_r + model.B @ K
    return float(control.linfnorm(control.ss(A, model.A_rho, model.C, 0), tol=1e-10)[0])


# ------------------------------------------------------------------ docs/model.md


def test_statics_of_the_default_pose(fq):
    """u0 = [6.23, -12.46, -6.23, 12.46] N m, 107.9 N per foot, weight 215.8 N, internal
    horizontal force +-26.8 N; the least-norm-torque rule."""
    p = fq.parameters
    weight = (p["m2"] + 4 * p["m1"]) * p["gravity"]  # closed form: body + four links
    assert weight == pytest.approx(215.8, abs=0.05)
    lam = np.asarray(p["statics"]["lambda"])  # [fx_f, fz_f, fx_r, fz_r]
    # the pose is mirror symmetric: each foot carries half the weight, no net fx
    assert lam[1] == pytest.approx(weight / 2, rel=1e-9) and lam[3] == pytest.approx(
        weight / 2, rel=1e-9)
    assert lam[0] + lam[2] == pytest.approx(0, abs=1e-9)
    assert lam[1] == pytest.approx(107.9, abs=0.05) and abs(lam[0]) == pytest.approx(
        26.8, abs=0.05)
    np.testing.assert_allclose(fq.u0, [6.23, -12.46, -6.23, 12.46], atol=5e-3)
    # statics by Pinocchio's gravity vector: g(q0) = S u0 + J^T lambda
    import pinocchio as pin

    from hinfwalk.simulate.nonlinear import robot_from_model

    robot, q0 = robot_from_model(fq)
    g = pin.computeGeneralizedGravity(robot.model, robot.data, q0)
    J = robot.constraint_jacobian(q0)
    S = np.vstack([np.zeros((3, 4)), np.eye(4)])
    np.testing.assert_allclose(S @ fq.u0 + J.T @ lam, g, atol=1e-9 * np.abs(g).max())
    # least norm: moving along the internal force (fx_f, -fx_r) that keeps the base in
    # balance changes the torques by d = -(J_a^T e) t; the norm is stationary at t = 0
    e = np.array([1.0, 0.0, -1.0, 0.0])
    assert np.allclose((J.T @ e)[:3], 0, atol=1e-12)  # the base does not feel it
    d = -(J.T @ e)[3:]
    assert abs(fq.u0 @ d) < 1e-9 * np.linalg.norm(fq.u0) * np.linalg.norm(d)


def test_linearization_error_and_uncertainty_shapes(fq):
    """"rounding ... 2.3e-11" (analytical, the default), "Richardson ... 4.9e-9" (fd);
    block shapes M1 6x3, N1 3x6, M2 6x4, N2 4x4, M3 6x4, N3 4x8."""
    lin = fq.parameters["linearization"]
    assert lin["kind"] == "analytical"
    assert 1e-11 < lin["error_estimate"] < 5e-11  # measured 2.3e-11
    fd = flat_quadruped_model(uncertainty=None, linearization="fd")
    err = fd.parameters["linearization"]["error_estimate"]
    assert 4e-9 < err < 6e-9  # measured 4.9e-9
    u = fq.uncertainty
    shapes = [getattr(u, k).shape for k in ("M1", "N1", "M2", "N2", "M3", "N3")]
    assert shapes == [(6, 3), (3, 6), (6, 4), (4, 4), (6, 4), (4, 8)]


# ------------------------------------------------------------- docs/simulation.md


def test_robot_offset_and_disturbance_wrench(fq):
    """2 cm per component is ||rho|| = 0.0762, s = 0.0762 / 0.412 = 0.185; the paper's
    0.412 is 10.8 cm; s F = [-4.72 N, 13.0 N, 0.88 N m] per unit of d, and its effect on
    the active states is, to first order, s A_rho rho_hat (checked on the robot's own
    KKT dynamics, not on the formula that produced F)."""
    from hinfwalk.model.linearize import static_state_from_contact_offset
    from hinfwalk.simulate.nonlinear import robot_from_model
    from hinfwalk.simulate.scenarios import make_scenario

    sc = make_scenario("sine", fq)
    np.testing.assert_allclose(sc.offset, [0.02, 0.02, -0.02, 0.0])
    rho = np.asarray(sc.rho)
    assert np.linalg.norm(rho) == pytest.approx(0.0762, abs=5e-5)
    assert sc.rho_scale == pytest.approx(0.185, abs=5e-4)
    # the static state is linear in the offset: 0.412 is reached at 10.8 cm
    big = static_state_from_contact_offset(fq, [0.108, 0.108, -0.108, 0.0])
    assert np.linalg.norm(big) == pytest.approx(0.412, rel=5e-3)
    np.testing.assert_allclose(sc.wrench, [-4.72, 13.0, 0.88], atol=5e-3)
    robot, q0 = robot_from_model(fq)
    f = np.zeros(7)
    f[:3] = sc.wrench
    a0, _ = robot.constrained_dynamics(q0, np.zeros(7), fq.u0)
    a1, _ = robot.constrained_dynamics(q0, np.zeros(7), fq.u0, external=f)
    Z = np.asarray(fq.N)[:7, :3]  # N = diag(Z, Z): the velocity block
    rho_hat = rho / np.linalg.norm(rho)
    target = np.asarray(fq.A_rho) @ rho_hat
    assert np.allclose(target[3:], 0, atol=1e-12)  # the position rows are zero
    np.testing.assert_allclose(Z.T @ (a1 - a0), sc.rho_scale * target[:3],
                               atol=1e-9 * np.abs(target).max())


def test_development_designs_of_the_robot_page(fq):
    """"An H-inf design with its poles in |lambda| <= 200 rad/s (||K||_2 = 515) ... its
    steady error on offset ... linear prediction 0.070"; CLQR's linear prediction at the
    robot's offset 0.013."""
    from hinfwalk.simulate.scenarios import physical_offset

    _, rho = physical_offset(fq)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        h = design(fq, "hinf", max_pole=200.0, rate=None)
    assert np.linalg.norm(h.K, 2) == pytest.approx(515, rel=1e-2)
    assert np.abs(np.linalg.eigvals(fq.A_r + fq.B @ h.K)).max() <= 200 * (1 + 1e-6)
    r_inf = np.linalg.solve(fq.A_r + fq.B @ h.K, fq.A_rho @ rho)
    assert np.linalg.norm(r_inf) == pytest.approx(0.070, rel=2e-2)


# ----------------------------------------------------------------- docs/design.md

#: (method, alpha) -> (gamma, exact norm, ||K||_2) of the alpha table
ALPHA_ROWS = {
    ("hinf", 100.0): ("1.74", "0.051", "10700"),  # docs had 0.050; measured 0.0506
    ("robust", 0.01): ("36.4", "0.254", "1974"),
}


def _shown(x: float, quoted: str) -> bool:
    """x agrees with a number quoted to the digits shown (half a unit of the last one),
    or within 1e-2 relative where that is looser (the flat optimum: gains move ~1e-3)."""
    dec = len(quoted.split(".")[1]) if "." in quoted else 0
    q = float(quoted)
    return abs(x - q) <= max(0.5 * 10.0**-dec * (1 + 1e-9), 1e-2 * abs(q))


@pytest.mark.parametrize("key", list(ALPHA_ROWS))
def test_alpha_table_rows(fq, key):
    method, alpha = key
    gamma, norm, gain = ALPHA_ROWS[key]
    # the table was measured with CLARABEL (docs/design.md says so); on the flat optimum the
    # native solver reaches the same objective at another K (alpha = 100: 0.0503 vs 0.0506)
    ctrl = design(fq, method, alpha=alpha, rate=None, solver="CLARABEL")
    assert _shown(ctrl.gamma, gamma)
    assert _shown(_slycot(fq, ctrl.K), norm)
    assert _shown(np.linalg.norm(ctrl.K, 2), gain)


def test_conditioning_floor_barely_moves_gamma(fq):
    """"it changes gamma by less than 0.1 % (5.7155 vs 5.7165 at alpha = 1) and brings
    ||K||_2 from 2e7 to 566"."""
    a = design(fq, "hinf", rate=None)
    b = design(fq, "hinf", rate=None, max_cond=None)
    assert abs(a.gamma / b.gamma - 1) < 1e-3
    assert np.linalg.norm(a.K, 2) == pytest.approx(566, rel=1e-2)
    assert np.linalg.norm(b.K, 2) > 5e6


def _radius_1khz(model, K):
    """Spectral radius at 1 kHz with one sample of delay, the loop rebuilt here: scipy's
    ZOH of (A_r, B), state [r; u_held], u_held[k+1] = K r[k]."""
    import scipy.signal

    n, m = model.B.shape
    Phi, Gam, *_ = scipy.signal.cont2discrete((model.A_r, model.B, np.eye(n), 0), 1e-3)
    return float(np.abs(np.linalg.eigvals(np.block([[Phi, Gam], [K, np.zeros((m, m))]]))).max())


def test_hinf_max_gain_150_is_stable_at_1khz(fq):
    """docs/design.md: hinf with max_gain=150 is stable at 1 kHz (gamma 12.8, norm 10.3,
    ||r_inf|| 1.79 in the gain table; the page notes 10.35 / 1.80 in a later run)."""
    ctrl = design(fq, "hinf", max_gain=150.0, rate=None)
    assert _radius_1khz(fq, ctrl.K) < 1
    assert _shown(ctrl.gamma, "12.8")
    assert _slycot(fq, ctrl.K) == pytest.approx(10.3, rel=1e-2)
    assert _r_inf(fq, ctrl.K) == pytest.approx(1.79, rel=1e-2)


def _r_inf(model, K):
    rho = 0.412 * np.ones(model.n_static) / np.sqrt(model.n_static)  # the sweep's default
    return float(np.linalg.norm(np.linalg.solve(model.A_r + model.B @ K, model.A_rho @ rho)))


#: bound -> (gamma, exact norm, ||r_inf||) rows of the gain and torque tables
BOUND_ROWS = {
    ("hinf", "max_gain", 300.0): ("6.18", "1.72", "0.051"),
    ("robust", "max_gain", 1000.0): ("8.79", "0.51", "0.011"),
    ("hinf", "max_torque", 50.0): ("9.90", "2.18", "0.110"),
    ("robust", "max_torque", 200.0): ("8.21", "0.239", "0.0079"),
}


@pytest.mark.parametrize("key", list(BOUND_ROWS))
def test_bound_table_rows(fq, key):
    method, option, value = key
    gamma, norm, r_inf = BOUND_ROWS[key]
    ctrl = design(fq, method, rate=None, **{option: value})
    assert _shown(ctrl.gamma, gamma)
    assert _shown(_slycot(fq, ctrl.K), norm)
    assert _shown(_r_inf(fq, ctrl.K), r_inf)
    if option == "max_gain":
        assert np.linalg.norm(ctrl.K, 2) <= value
        # docs/design.md: "robust with max_gain=500 ... (with 1000 it is not [stable at
        # 1 kHz]), hinf with max_gain=150 (with 300 it is not)": the loop rebuilt from K
        assert _radius_1khz(fq, ctrl.K) > 1
    else:  # the worst torque over E = {r^T P^-1 r <= 1}: sqrt(K_i P K_i^T)
        P = ctrl.extra["P"]
        worst = np.sqrt(np.einsum("ij,jk,ik->i", ctrl.K, P, ctrl.K))
        assert worst.max() <= value * (1 + 1e-6)
