"""The flat quadruped's mechanics and linear model, cross-checked by an independent derivation."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from hinfwalk.errors import ModelFormatError, RobotError
from hinfwalk.model.flat_quadruped import (
    FlatQuadrupedParams,
    Pose,
    flat_quadruped_model,
    flat_quadruped_robot,
)
from hinfwalk.model.linear import load_model, model_from_dict, model_to_dict, save_model
from hinfwalk.model.linearize import (
    constraint_bases,
    linearize,
    solve_statics,
    static_state_from_contact_offset,
    tangent_dynamics,
)
from hinfwalk.model.uncertainty import fit_block

P = FlatQuadrupedParams()


# --- an independent Lagrangian of the planar robot (no Pinocchio) -----------------------
def _points(q, p=P):
    """World (x, z) of the bodies' centres of mass and the feet, and each body's world angle."""
    x, z, th = q[:3]
    e = np.array([np.cos(th), -np.sin(th)])
    c = np.array([x, z])

    def d(phi):  # a link at world angle phi points along (-sin, -cos)
        return np.array([-np.sin(phi), -np.cos(phi)])

    coms, angles, feet = [c], [th], []
    for i, s in enumerate((1.0, -1.0)):
        hip = c + s * p.l2 / 2 * e
        p1 = th + q[3 + 2 * i]
        p2 = p1 + q[4 + 2 * i]
        knee = hip + p.l1 * d(p1)
        coms += [hip + p.l1 / 2 * d(p1), knee + p.l1 / 2 * d(p2)]
        angles += [p1, p2]
        feet.append(knee + p.l1 * d(p2))
    return coms, angles, feet


def _jac(fun, q, h=1e-30):
    """Complex-step derivative: exact to rounding, no subtractive cancellation."""
    q = np.asarray(q, dtype=complex)
    return np.array([np.imag(fun(q + 1j * h * e)) / h for e in np.eye(q.size)]).T


def lagrangian_mass_gravity(q, p=P):
    masses = [p.m2, p.m1, p.m1, p.m1, p.m1]
    inert = [p.m2 * p.l2**2 / 12] + [p.m1 * p.l1**2 / 12] * 4
    M = np.zeros((7, 7))
    for k in range(5):
        Jc = _jac(lambda qq, k=k: _points(qq, p)[0][k], q)
        Ja = _jac(lambda qq, k=k: np.array([_points(qq, p)[1][k]]), q)
        M += masses[k] * Jc.T @ Jc + inert[k] * Ja.T @ Ja

    def V(qq):
        return np.array(
            [sum(m * p.gravity * c[1] for m, c in zip(masses, _points(qq, p)[0], strict=True))]
        )

    g = _jac(V, q)[0]
    return M, g


def lagrangian_feet_jacobian(q):
    return _jac(lambda qq: np.concatenate(_points(qq)[2]), q)


@pytest.fixture(scope="module")
def robot_q0():
    return flat_quadruped_robot()


@pytest.fixture(scope="module")
def model():
    return flat_quadruped_model()


POSES = [
    np.array([0.0, 0.45, 0.0, -0.7, 1.4, 0.7, -1.4]),
    np.array([0.1, 0.3, 0.2, 0.3, -0.5, 1.1, 0.4]),
]


@pytest.mark.parametrize("q", POSES + [np.random.default_rng(1).uniform(-1, 1, 7)])
def test_mass_matrix_and_gravity_against_lagrangian(robot_q0, q):
    robot, _ = robot_q0
    M_ref, g_ref = lagrangian_mass_gravity(q)
    # the body's tiny roll inertias (1e-9) are the only non-planar terms
    np.testing.assert_allclose(robot.mass_matrix(q), M_ref, atol=1e-6)
    np.testing.assert_allclose(robot.gravity(q), g_ref, atol=1e-6)


@pytest.mark.parametrize("q", POSES)
def test_contact_jacobian_against_finite_differences(robot_q0, q):
    robot, _ = robot_q0
    J = robot.constraint_jacobian(q)
    J_fd = np.array(
        [
            (robot.contact_positions(q + 1e-6 * e) - robot.contact_positions(q - 1e-6 * e))[
                :, [0, 2]
            ].ravel()
            / 2e-6
            for e in np.eye(7)
        ]
    ).T
    np.testing.assert_allclose(J, J_fd, atol=1e-7)
    np.testing.assert_allclose(J, lagrangian_feet_jacobian(q), atol=1e-7)


def test_default_pose_is_as_documented(model):
    pose = model.pose
    assert pose["pitch"] == 0.0
    np.testing.assert_allclose(pose["body"], [0.0, 0.45])
    for hip, foot in zip(pose["hips"], pose["feet"], strict=True):
        assert abs(hip[0] - foot[0]) < 1e-12 and abs(foot[1]) < 1e-12  # foot under its hip
    assert pose["knees"][0][0] > pose["hips"][0][0]  # front knee forward
    assert pose["knees"][1][0] < pose["hips"][1][0]  # rear knee backward


def test_statics_hold_the_pose(robot_q0):
    robot, q0 = robot_q0
    st = solve_statics(robot, q0)
    qdd, lam = robot.constrained_dynamics(q0, np.zeros(7), st.u0)
    assert np.abs(qdd).max() < 1e-10
    np.testing.assert_allclose(lam, st.lam, atol=1e-8)
    assert all(f[2] > 0 for f in st.forces)  # the ground pushes up on both feet
    total = sum(f[2] for f in st.forces)
    np.testing.assert_allclose(total, (P.m2 + 4 * P.m1) * P.gravity, rtol=1e-10)


def test_statics_is_least_norm_torque(robot_q0):
    robot, q0 = robot_q0
    st = solve_statics(robot, q0)
    g = robot.gravity(q0)
    J = robot.constraint_jacobian(q0)
    # any other solution lam + t z (z internal force) has a larger torque
    import scipy.linalg as sla

    z = sla.null_space(J[:, :3].T)[:, 0]
    for t in (-1.0, 1.0):
        lam = st.lam + t * z
        u = g[3:] - J[:, 3:].T @ lam
        assert np.linalg.norm(u) > np.linalg.norm(st.u0)


def _independent_dynamics(q, v, u):
    """KKT dynamics from the test's own Lagrangian (Coriolis and Jdot omitted: they are
    quadratic in v and do not enter the linearization at v = 0)."""
    M, g = (np.real(a) for a in lagrangian_mass_gravity(q))
    J = np.real(lagrangian_feet_jacobian(q))
    S = np.eye(7)[:, 3:]
    kkt = np.block([[M, -J.T], [J, np.zeros((4, 4))]])
    return np.linalg.solve(kkt, np.concatenate([S @ u - g, np.zeros(4)]))[:7]


def test_linearization_against_independent_finite_differences(robot_q0):
    robot, q0 = robot_q0
    st = solve_statics(robot, q0)
    A, Bx, err = linearize(robot, q0, st.u0)
    assert err < 1e-6
    h = 1e-5
    Aq = np.array(
        [
            (
                _independent_dynamics(q0 + h * e, np.zeros(7), st.u0)
                - _independent_dynamics(q0 - h * e, np.zeros(7), st.u0)
            )
            / (2 * h)
            for e in np.eye(7)
        ]
    ).T
    Bu = np.array(
        [
            (
                _independent_dynamics(q0, np.zeros(7), st.u0 + h * e)
                - _independent_dynamics(q0, np.zeros(7), st.u0 - h * e)
            )
            / (2 * h)
            for e in np.eye(4)
        ]
    ).T
    np.testing.assert_allclose(A[:7, 7:], Aq, atol=1e-6)
    np.testing.assert_allclose(A[:7, :7], 0.0, atol=1e-6)  # d qdd / dv = 0 at rest
    np.testing.assert_allclose(A[7:, :7], np.eye(7), atol=1e-12)
    np.testing.assert_allclose(Bx[:7], Bu, atol=1e-6)


def test_linearization_taylor_remainder_is_quadratic(robot_q0):
    robot, q0 = robot_q0
    st = solve_statics(robot, q0)
    A, Bx, _ = linearize(robot, q0, st.u0)
    d = np.random.default_rng(0).normal(size=14)
    res = []
    for eps in (1e-2, 5e-3, 2.5e-3):
        f = tangent_dynamics(robot, q0, eps * d, st.u0)
        res.append(np.linalg.norm(f - eps * A @ d))
    ratios = np.array(res[:-1]) / np.array(res[1:])
    assert np.all(np.abs(ratios - 4.0) < 0.4), ratios


def test_bases_orthonormal_and_complementary(robot_q0, model):
    robot, q0 = robot_q0
    G, N, Np = constraint_bases(robot, q0)
    assert N.shape == (14, 6) and Np.shape == (14, 8)
    np.testing.assert_allclose(N.T @ N, np.eye(6), atol=1e-12)
    np.testing.assert_allclose(Np.T @ Np, np.eye(8), atol=1e-12)
    np.testing.assert_allclose(N.T @ Np, 0, atol=1e-12)
    np.testing.assert_allclose(N @ N.T + Np @ Np.T, np.eye(14), atol=1e-12)
    np.testing.assert_allclose(G @ N, 0, atol=1e-12)
    assert np.linalg.matrix_rank(G @ Np) == 8
    np.testing.assert_allclose(model.N, N)


def test_dimensions_match_the_paper(model):
    assert model.dims == {"n_active": 6, "n_input": 4, "n_static": 8, "n_output": 6}
    np.testing.assert_array_equal(model.C, np.eye(6))
    assert model.uncertainty.M1.shape == (6, 3) and model.uncertainty.N1.shape == (3, 6)


def test_rho_is_static_when_its_velocity_part_is_zero(model):
    A = np.array(model.extra["A_full"])
    rng = np.random.default_rng(2)
    r = rng.normal(size=6)
    rho = np.concatenate([np.zeros(4), rng.normal(size=4)])  # velocity half zero
    x = model.N @ r + model.N_perp @ rho
    rho_dot = model.N_perp.T @ A @ x
    assert np.abs(rho_dot).max() < 1e-6 * np.abs(A @ x).max()


def test_active_eigenvalues_come_in_pairs(model):
    ev = np.linalg.eigvals(model.A_r)
    np.testing.assert_allclose(np.sort_complex(ev), np.sort_complex(-ev), atol=1e-6)
    assert np.max(ev.real) > 1.0  # standing on two point feet is unstable without control


def test_changed_pose_and_unreachable_pose():
    m = flat_quadruped_model(Pose(height=0.4, pitch=0.1, feet_x=(0.2, -0.1)), uncertainty=None)
    assert m.pose["pitch"] == pytest.approx(0.1)
    np.testing.assert_allclose([f[0] for f in m.pose["feet"]], [0.2, -0.1], atol=1e-12)
    np.testing.assert_allclose([f[1] for f in m.pose["feet"]], [0.0, 0.0], atol=1e-12)
    with pytest.raises(RobotError, match="reaches"):
        flat_quadruped_model(Pose(height=0.7), uncertainty=None)


def test_uncertainty_covers_every_sample():
    rng = np.random.default_rng(3)
    U, V = rng.normal(size=(6, 3)), rng.normal(size=(4, 8))
    samples = [U @ rng.normal(size=(3, 4)) @ V for _ in range(20)]
    M, N, info = fit_block(samples)
    assert info["uncovered"] < 1e-10
    for D in samples:
        F = np.linalg.pinv(M) @ D @ np.linalg.pinv(N)
        np.testing.assert_allclose(M @ F @ N, D, atol=1e-9)
        assert np.linalg.norm(F, 2) <= 1 + 1e-9


def test_default_uncertainty_is_documented(model):
    info = model.parameters["uncertainty"]
    assert info["samples"] > 0
    # (max_F <= 1 is not asserted: the fit scales M so that it is 1 by construction; the
    # covering is tested independently in test_uncertainty_covers_every_sample)
    for block in info["blocks"].values():
        assert block["uncovered"] < 1e-8


def test_static_state_of_a_foot_offset(model):
    rho = static_state_from_contact_offset(model, [0.01, 0.0, -0.01, 0.0])
    assert rho.shape == (8,)
    np.testing.assert_allclose(rho[:4], 0, atol=1e-14)  # a position offset, no velocity
    assert np.linalg.norm(rho) > 0


def _cli(*args: str) -> subprocess.CompletedProcess:
    """Run ``python -m hinfwalk ARGS`` and capture its output."""
    return subprocess.run(
        [sys.executable, "-m", "hinfwalk", *args], capture_output=True, text=True, check=False
    )


# --- model.json --------------------------------------------------------------------
def test_model_json_round_trip(model, tmp_path):
    path = save_model(model, tmp_path / "model.json")
    back = load_model(path)
    for key in ("A_r", "B", "A_rho", "C", "N", "N_perp", "x0", "u0"):
        np.testing.assert_array_equal(getattr(back, key), getattr(model, key))
    for key in ("M1", "N1", "M2", "N2", "M3", "N3"):
        np.testing.assert_array_equal(
            getattr(back.uncertainty, key), getattr(model.uncertainty, key)
        )
    assert back.pose == json.loads(json.dumps(model.pose))
    data = json.loads(path.read_text())
    assert data["dims"] == model.dims and data["name"] == "flat-quadruped"
    for key in ("body", "pitch", "hips", "knees", "feet"):
        assert key in data["pose"]


def test_minimal_model_file(tmp_path):
    p = tmp_path / "m.json"
    p.write_text(
        json.dumps(
            {"A_r": [[0, 1], [2, 0]], "B": [[0], [1]], "A_rho": [[1], [0]], "C": [[1, 0], [0, 1]]}
        )
    )
    m = load_model(p)
    assert m.dims == {"n_active": 2, "n_input": 1, "n_static": 1, "n_output": 2}
    assert m.uncertainty is None


def _base():
    return {"A_r": [[0, 1], [2, 0]], "B": [[0], [1]], "A_rho": [[1], [0]], "C": [[1, 0], [0, 1]]}


@pytest.mark.parametrize(
    "change, pattern",
    [
        (lambda d: d.pop("B"), r"'B' is missing"),
        (lambda d: d.update(A_r=[[0, 1, 2], [2, 0, 1]]), r"'A_r' must be square"),
        (lambda d: d.update(B=[[0], [1], [2]]), r"'B' has shape \(3, 1\), expected \(2 x n\)"),
        (lambda d: d.update(A_rho=[[1, 2], [3]]), r"'A_rho' must be a numeric matrix"),
        (lambda d: d.update(C=[[1, 0, 0]]), r"'C' has shape \(1, 3\), expected \(n x 2\)"),
        (lambda d: d.update(B=[[float("nan")], [1]]), r"'B' contains NaN or Inf"),
        (lambda d: d.update(A_r="hello"), r"'A_r' must be a numeric matrix"),
        (lambda d: d.update(A_r=[1.0, 2.0]), r"'A_r' must be a 2-D matrix"),
        (lambda d: d.update(uncertainty={"M1": [[1], [0]]}), r"uncertainty.N1"),
        (
            lambda d: d.update(
                uncertainty={
                    "M1": [[1], [0]],
                    "N1": [[1, 0, 0]],
                    "M2": [[1], [0]],
                    "N2": [[1]],
                    "M3": [[1], [0]],
                    "N3": [[1]],
                }
            ),
            r"'uncertainty.N1' has shape \(1, 3\), expected \(1 x 2\)",
        ),
        (lambda d: d.update(dims={"n_active": 3}), r"dims.n_active"),
    ],
)
def test_malformed_model_gives_clear_error(change, pattern):
    d = _base()
    change(d)
    with pytest.raises(ModelFormatError, match=pattern):
        model_from_dict(d)


def test_malformed_files(tmp_path):
    with pytest.raises(ModelFormatError, match="cannot read"):
        load_model(tmp_path / "absent.json")
    bad = tmp_path / "bad.json"
    bad.write_text("{not json")
    with pytest.raises(ModelFormatError, match="not valid JSON"):
        load_model(bad)
    bad.write_text("[1, 2]")
    with pytest.raises(ModelFormatError, match="top level"):
        load_model(bad)


def test_model_dict_keeps_extra_fields(model):
    d = model_to_dict(model)
    d["my_tool_note"] = "kept"
    assert model_to_dict(model_from_dict(d))["my_tool_note"] == "kept"


def test_cli_model_writes_the_file(tmp_path):
    out = tmp_path / "m"
    res = _cli("model", "flat-quadruped", "--out", str(out))
    assert res.returncode == 0, res.stderr
    data = json.loads((out / "model.json").read_text())
    for key in (
        "name",
        "dims",
        "A_r",
        "B",
        "A_rho",
        "C",
        "N",
        "N_perp",
        "x0",
        "u0",
        "uncertainty",
        "parameters",
        "pose",
    ):
        assert key in data
    assert np.array(data["A_r"]).shape == (6, 6) and np.array(data["A_rho"]).shape == (6, 8)
    res = _cli("model", "flat-quadruped", "--height", "0.9", "--out", str(out))
    assert res.returncode == 2 and "error:" in res.stderr and "Traceback" not in res.stderr


def test_cli_model_with_user_uncertainty(tmp_path):
    rng = np.random.default_rng(4)
    blocks = {
        "M1": rng.normal(size=(6, 2)) * 1e-3,
        "N1": rng.normal(size=(2, 6)),
        "M2": rng.normal(size=(6, 1)) * 1e-3,
        "N2": rng.normal(size=(1, 4)),
        "M3": rng.normal(size=(6, 2)) * 1e-3,
        "N3": rng.normal(size=(2, 8)),
    }
    f = tmp_path / "blocks.json"
    f.write_text(json.dumps({k: v.tolist() for k, v in blocks.items()}))
    out = tmp_path / "m"
    res = _cli("model", "flat-quadruped", "--uncertainty", str(f), "--out", str(out))
    assert res.returncode == 0, res.stderr
    m = load_model(out / "model.json")
    for k, v in blocks.items():
        np.testing.assert_array_equal(getattr(m.uncertainty, k), v)
    blocks["N3"] = blocks["N3"][:, :5]  # wrong number of static states
    f.write_text(json.dumps({k: v.tolist() for k, v in blocks.items()}))
    res = _cli("model", "flat-quadruped", "--uncertainty", str(f), "--out", str(out))
    assert res.returncode == 2 and "uncertainty.N3" in res.stderr and "Traceback" not in res.stderr
