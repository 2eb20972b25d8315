"""URDF robots: structural checks of the linear model, the flat quadruped through URDF,
a spatial quadruped from example-robot-data through a robust design.

Independent routes: the nonlinear constrained dynamics are recomputed here by the
Schur complement of the contact constraints (not the KKT solve of the package) from
Pinocchio's frame Jacobians and classical accelerations; the flat quadruped loaded from
its URDF is compared against the built-in model built joint by joint in Python.
"""

from __future__ import annotations

import importlib.metadata as md
import json

import numpy as np
import pinocchio as pin
import pytest

from hinfwalk.errors import InputError, RobotError
from hinfwalk.model import robots
from hinfwalk.model.flat_quadruped import Pose, flat_quadruped_model, solve_pose
from hinfwalk.model.linear import load_model
from hinfwalk.model.urdf import (
    load_urdf,
    urdf_model,
    urdf_robot,
    write_flat_quadruped_urdf,
)

_LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED

try:
    robots.robots_dir()
    HAVE_ERD = True
except InputError:
    HAVE_ERD = False
needs_erd = pytest.mark.skipif(
    not HAVE_ERD, reason='example-robot-data is not installed (pip install "hinfwalk[robots]")'
)


@pytest.fixture(scope="module")
def flat_urdf(tmp_path_factory):
    return write_flat_quadruped_urdf(tmp_path_factory.mktemp("urdf") / "flat_quadruped.urdf")


@pytest.fixture(scope="module")
def go2():
    robot, q0, lu = robots.builtin_robot("go2")
    return robot, q0, robots.builtin_model("go2", samples=12)


@pytest.fixture(scope="module")
def talos():
    robot, q0, lu = robots.builtin_robot("talos")
    return robot, q0, robots.builtin_model("talos", samples=8)


# --- an independent nonlinear constrained dynamics ----------------------------------------
def schur_dynamics(robot, q, v, tau):
    """qdd of ``H qdd = S tau - nle + J^T lam``, ``J qdd + Jdot v = 0`` (Schur complement)."""
    model = robot.model
    data = model.createData()
    H = pin.crba(model, data, q)
    H = np.triu(H) + np.triu(H, 1).T
    rhs = robot.S @ tau - pin.rnea(model, data, q, v, np.zeros(model.nv))
    pin.forwardKinematics(model, data, q, v, np.zeros(model.nv))
    pin.computeJointJacobians(model, data, q)
    pin.updateFramePlacements(model, data)
    Js, drift = [], []
    for c in robot.contacts:
        fid = model.getFrameId(c.frame)
        J6 = pin.getFrameJacobian(model, data, fid, _LWA)
        a = pin.getFrameClassicalAcceleration(model, data, fid, _LWA)
        Js.append(J6[list(c.rows)])
        drift.append(np.concatenate([a.linear, a.angular])[list(c.rows)])
    J, d = np.vstack(Js), np.concatenate(drift)
    Hi_rhs = np.linalg.solve(H, rhs)
    Hi_JT = np.linalg.solve(H, J.T)
    lam = np.linalg.solve(J @ Hi_JT, -d - J @ Hi_rhs)
    return Hi_rhs + Hi_JT @ lam


def _structural_checks(robot, q0, model, *, seed=0):
    nv = robot.nv
    N, Np = model.N, model.N_perp
    n, s = N.shape[1], Np.shape[1]
    # orthonormal and complementary bases of the state space
    assert n + s == 2 * nv
    np.testing.assert_allclose(N.T @ N, np.eye(n), atol=1e-10)
    np.testing.assert_allclose(Np.T @ Np, np.eye(s), atol=1e-10)
    np.testing.assert_allclose(N.T @ Np, 0, atol=1e-10)
    G = np.array(model.extra["G"])
    assert np.abs(G @ N).max() < 1e-9
    assert np.linalg.matrix_rank(G) == s
    # statics: at rest under u0 the accelerations vanish, the ground pushes up
    u0 = model.u0
    qdd = schur_dynamics(robot, q0, np.zeros(nv), u0)
    assert np.abs(qdd).max() < 1e-8
    assert min(model.parameters["normal_forces"]) > 0
    total = sum(model.parameters["normal_forces"])
    mass = sum(i.mass for i in robot.model.inertias)
    assert total == pytest.approx(mass * 9.81, rel=1e-9)
    # +- eigenvalue pairs of a conservative system at a static equilibrium
    ev = np.linalg.eigvals(model.A_r)
    np.testing.assert_allclose(np.sort_complex(ev), np.sort_complex(-ev), atol=1e-5)
    # the linearization against central differences of the independent dynamics
    A = np.array(model.extra["A_full"])
    Bx = np.array(model.extra["B_full"])
    np.testing.assert_allclose(N.T @ A @ N, model.A_r, atol=1e-12)
    np.testing.assert_allclose(N.T @ Bx, model.B, atol=1e-12)
    rng = np.random.default_rng(seed)
    h = 1e-6

    def f(x, u):
        v, dq = x[:nv], x[nv:]
        q = pin.integrate(robot.model, q0, dq)
        return np.concatenate([schur_dynamics(robot, q, v, u), v])

    x0 = np.zeros(2 * nv)
    for _ in range(3):
        dx = rng.standard_normal(2 * nv)
        du = rng.standard_normal(robot.nu)
        fd = (f(x0 + h * dx, u0 + h * du) - f(x0 - h * dx, u0 - h * du)) / (2 * h)
        lin = A @ dx + Bx @ du
        assert np.abs(fd - lin).max() < 1e-5 * max(1.0, np.abs(lin).max())


# --- the flat quadruped written as URDF ---------------------------------------------------
def test_flat_quadruped_urdf_is_the_builtin_model(flat_urdf):
    lu = load_urdf(flat_urdf)
    assert lu.base_kind == "urdf" and lu.planar
    assert lu.actuated.tolist() == [False, False, False, True, True, True, True]
    ref = flat_quadruped_model(uncertainty=None)
    q0 = solve_pose(Pose())
    m = urdf_model(flat_urdf, ["front_foot", "rear_foot"], q=q0, uncertainty=None)
    # the same coordinates: the same full linearization, bases and projected model
    np.testing.assert_allclose(m.extra["A_full"], ref.extra["A_full"], atol=1e-9)
    np.testing.assert_allclose(m.extra["B_full"], ref.extra["B_full"], atol=1e-9)
    np.testing.assert_allclose(m.N @ m.N.T, ref.N @ ref.N.T, atol=1e-10)
    np.testing.assert_allclose(m.A_r, ref.A_r, atol=1e-9)
    np.testing.assert_allclose(m.u0, ref.u0, atol=1e-9)


def test_flat_quadruped_urdf_standing_search(flat_urdf):
    """No pose given: knees bent by the heuristic, feet under the hips at z = 0."""
    m = urdf_model(flat_urdf, ["front_foot", "rear_foot"], height=0.45, uncertainty=None)
    ref = flat_quadruped_model(Pose(knees=("forward", "forward")), uncertainty=None)
    np.testing.assert_allclose(m.pose["q"], ref.pose["q"], atol=1e-8)
    # invariants of the projected model (bases may differ by a rotation)
    np.testing.assert_allclose(
        np.sort(np.linalg.eigvals(m.A_r).real), np.sort(np.linalg.eigvals(ref.A_r).real), atol=1e-6
    )
    np.testing.assert_allclose(
        np.linalg.svd(m.B, compute_uv=False), np.linalg.svd(ref.B, compute_uv=False), atol=1e-6
    )
    np.testing.assert_allclose(
        np.linalg.svd(m.A_rho, compute_uv=False),
        np.linalg.svd(ref.A_rho, compute_uv=False),
        atol=1e-6,
    )


def test_flat_quadruped_urdf_structure(flat_urdf):
    robot, q0, _ = urdf_robot(flat_urdf, ["front_foot", "rear_foot"], height=0.45)
    m = urdf_model(flat_urdf, ["front_foot", "rear_foot"], height=0.45, samples=8)
    _structural_checks(robot, q0, m)
    # the fitted blocks cover every sample
    # (max_F <= 1 is not asserted: the fit scales M so that it is 1 by construction; the
    # covering itself is tested on fit_block in test_model.py)
    blocks = m.parameters["uncertainty"]["blocks"]
    assert all(b["uncovered"] < 1e-6 for b in blocks.values())


def test_pose_that_cannot_stand(flat_urdf):
    q = solve_pose(Pose(feet_x=(-0.2, -0.45)))  # both feet behind the centre of mass
    with pytest.raises(RobotError, match="cannot stand.*rear_foot.*pull the ground"):
        urdf_model(flat_urdf, ["front_foot", "rear_foot"], q=q, uncertainty=None)


def test_unknown_frame_and_missing_file(flat_urdf, tmp_path):
    with pytest.raises(RobotError, match="'toe' is not in the model"):
        urdf_model(flat_urdf, ["front_foot", "toe"], uncertainty=None)
    with pytest.raises(InputError, match="not found"):
        urdf_model(tmp_path / "none.urdf", ["a"])


def test_missing_example_robot_data(monkeypatch):
    def nope(name):
        raise md.PackageNotFoundError(name)

    monkeypatch.setattr(robots.md, "files", nope)
    monkeypatch.setitem(__import__("sys").modules, "example_robot_data", None)
    with pytest.raises(InputError, match=r'pip install "hinfwalk\[robots\]"'):
        robots.builtin_model("go2")


# --- robots from example-robot-data ---------------------------------------------------------
@needs_erd
def test_go2_structure(go2):
    robot, q0, m = go2
    assert m.dims == {"n_active": 12, "n_input": 12, "n_static": 24, "n_output": 12}
    _structural_checks(robot, q0, m)
    feet = robot.contact_positions(q0)
    assert np.abs(feet[:, 2]).max() < 1e-9  # on level ground
    pin.forwardKinematics(robot.model, robot.data, q0)
    R = robot.data.oMi[1].rotation
    np.testing.assert_allclose(R, np.eye(3), atol=1e-9)  # base level


@needs_erd
def test_talos_flat_feet_structure(talos):
    robot, q0, m = talos
    assert m.n_static == 24 and m.n_active == 12  # 12 leg joints, 2 flat feet
    _structural_checks(robot, q0, m)
    for M in robot.frame_placements(q0):
        assert abs(M.translation[2]) < 1e-9
        np.testing.assert_allclose(M.rotation[:, 2], [0, 0, 1], atol=1e-9)  # soles level


@needs_erd
def test_go2_robust_design_certificate(go2):
    import control

    from hinfwalk.design import design

    _, _, m = go2
    ctrl = design(m, "robust", rate=None)
    cert = ctrl.certificate
    Acl = m.A_r + m.B @ ctrl.K
    assert np.linalg.eigvals(Acl).real.max() < 0
    # the H-infinity norm of rho -> z by slycot (python-control) is below the design's bound
    g = control.linfnorm(control.ss(Acl, m.A_rho, m.C, np.zeros((m.n_output, m.n_static))))[0]
    assert float(g) <= ctrl.gamma * (1 + 1e-5)
    assert float(g) == pytest.approx(cert.hinf_norm, rel=1e-4)


@needs_erd
def test_cli_model_go2(tmp_path):
    from hinfwalk.cli import main

    assert main(["model", "go2", "--samples", "4", "--out", str(tmp_path)]) == 0
    m = load_model(tmp_path / "model.json")
    assert m.dims["n_active"] == 12 and m.uncertainty is not None
    data = json.loads((tmp_path / "model.json").read_text())
    assert set(data["pose"]["contacts"]) == {"FL_foot", "FR_foot", "RL_foot", "RR_foot"}


@needs_erd
def test_spatial_section_quick(monkeypatch):
    import scipy.linalg as sla

    import hinfwalk.design as hd
    import hinfwalk.experiments.spatial as sp

    seen = {}
    real_design, real_rho = hd.design, sp.contact_offset_rho

    def spy_design(model, method, **kw):
        seen[method] = ctrl = real_design(model, method, **kw)
        seen["model"] = model
        return ctrl

    def spy_rho(model, offset_mm=5.0):
        seen["rho"] = real_rho(model, offset_mm)
        return seen["rho"]

    monkeypatch.setattr(hd, "design", spy_design)
    monkeypatch.setattr(sp, "contact_offset_rho", spy_rho)
    r = sp.spatial_section("go2", quick=True)
    assert r["dims"]["n_active"] == 12 and r["rho_norm"] > 0
    # docs/urdf.md: 290 (hinf) / 293 (robust) CVXPY decision variables; the count by hand:
    # P 12 x 12 (counted n^2, as CVXPY does) + U 12 x 12 + gamma + eta (+ eps1..3)
    assert r["designs"]["hinf"]["n_variables"] == 144 + 144 + 2 == 290
    assert r["designs"]["robust"]["n_variables"] == 290 + 3
    m, rho = seen["model"], seen["rho"]
    for meth in ("hinf", "robust", "clqr"):
        d = r["designs"][meth]
        Acl = m.A_r + m.B @ seen[meth].K
        assert d["certificate"]["max_real_eig"] == pytest.approx(
            np.linalg.eigvals(Acl).real.max(), rel=1e-6)
        # the steady state by another route: the response to the constant rho from rest,
        # integrated exactly (matrix exponential) over 40 slowest time constants, where
        # the transient is e^-40 ~ 4e-18 of it
        T = 40.0 / -np.linalg.eigvals(Acl).real.max()
        n = Acl.shape[0]
        big = np.zeros((n + 1, n + 1))
        big[:n, :n], big[:n, n] = Acl, m.A_rho @ rho
        r_T = sla.expm(big * T)[:n, n]
        assert d["steady_state"]["norm"] == pytest.approx(np.linalg.norm(r_T), rel=1e-6)
        assert 0 < d["steady_state"]["norm"] < 1e-2


def test_cli_urdf_with_user_pose(flat_urdf, tmp_path):
    from hinfwalk.cli import main

    q = solve_pose(Pose())
    (tmp_path / "q.json").write_text(json.dumps(q.tolist()))
    argv = ["model", "urdf", str(flat_urdf), "--contacts", "front_foot", "rear_foot"]
    out = tmp_path / "m"
    argv += ["--q", str(tmp_path / "q.json"), "--no-uncertainty", "--out", str(out)]
    assert main(argv) == 0
    m = load_model(out / "model.json")
    np.testing.assert_allclose(m.A_r, flat_quadruped_model(uncertainty=None).A_r, atol=1e-9)
    (tmp_path / "bad.json").write_text("[0.1, 0.2]")
    with pytest.raises(InputError, match="needs 7 finite numbers"):
        from hinfwalk.model.urdf import read_configuration

        read_configuration(str(tmp_path / "bad.json"), load_urdf(flat_urdf).model)
