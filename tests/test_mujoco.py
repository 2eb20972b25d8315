"""The flat quadruped in MuJoCo (hinfwalk.simulate.mujoco_sim).

MuJoCo is the independent route here: its rigid-body dynamics are checked against
Pinocchio's, and its closed loop (real frictional contact, no constraint solved by
this project) against the project's nonlinear simulation.
"""

from __future__ import annotations

import mujoco
import numpy as np
import pytest
import scipy.linalg as sla

from hinfwalk.model.flat_quadruped import flat_quadruped_model
from hinfwalk.simulate.mujoco_sim import (
    FOOT_RADIUS,
    default_mjcf_path,
    load_mjmodel,
    mjcf_xml,
    simulate_mujoco,
)
from hinfwalk.simulate.nonlinear import robot_from_model, simulate_nonlinear
from hinfwalk.simulate.scenarios import Push, make_scenario

#: Stated tolerance of the MuJoCo / nonlinear agreement: max joint-angle difference over
#: 0.2 s [rad] (measured ~5e-5 with the 0.2 mm feet; the soft contact sinks ~8 um).
GAP_TOL_0P2S = 3e-4


@pytest.fixture(scope="module")
def model():
    return flat_quadruped_model()


@pytest.fixture(scope="module")
def K(model):
    X = sla.solve_continuous_are(model.A_r, model.B, 200 * np.eye(6), np.eye(4))
    return -model.B.T @ X


def test_shipped_mjcf_is_the_generated_default():
    assert default_mjcf_path().read_text() == mjcf_xml()
    m = load_mjmodel()
    assert (m.nq, m.nv, m.nu) == (7, 7, 4)
    assert m.opt.timestep == 0.0005
    ground = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "ground")
    assert m.geom_friction[ground, 0] == 0.7
    assert m.geom_type[ground] == mujoco.mjtGeom.mjGEOM_PLANE


def test_mujoco_rigid_body_dynamics_equal_pinocchio(model):
    robot, q0 = robot_from_model(model)
    m = load_mjmodel()
    d = mujoco.MjData(m)
    rng = np.random.default_rng(0)
    H = np.zeros((7, 7))
    for _ in range(4):
        q = q0 + 0.2 * rng.normal(size=7)
        v = rng.normal(size=7)
        d.qpos[:], d.qvel[:] = q, v
        mujoco.mj_forward(m, d)
        mujoco.mj_fullM(m, H, d.qM) if hasattr(d, "qM") else mujoco.mj_fullM(m, d, H)
        np.testing.assert_allclose(H, robot.mass_matrix(q), atol=1e-12)
        np.testing.assert_allclose(d.qfrc_bias, robot.bias(q, v), atol=1e-10)
        sites = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, f"{n}_foot_site")
                 for n in ("front", "rear")]
        np.testing.assert_allclose(d.site_xpos[sites], robot.contact_positions(q), atol=1e-12)


def test_stands_at_equilibrium_with_u0_and_controller(model, K):
    res = simulate_mujoco(K, model, make_scenario("rest", model, duration=1.0))
    m = res.metrics
    assert m["completed"] and m["contact_feasible"]
    # it stands: the soft contact settles in the first ~0.1 s (it sinks ~8 um), then the
    # error stays far below that of any scenario
    rn = np.linalg.norm(res.r, axis=1)
    assert rn.max() < 1e-2
    assert rn[res.t > 0.2].max() < 5e-4
    np.testing.assert_allclose(res.u, np.broadcast_to(model.u0, res.u.shape), atol=0.05)
    lam = np.asarray(model.parameters["statics"]["lambda"])
    np.testing.assert_allclose(res.forces[-1], lam, rtol=0.01)
    assert m["foot_displacement_max"] < 1e-3


def test_mujoco_agrees_with_nonlinear_over_a_short_horizon(model, K):
    sc = make_scenario("offset", model, duration=0.2)
    mj_res = simulate_mujoco(K, model, sc)
    nl_res = simulate_nonlinear(K, model, sc)
    assert mj_res.metrics["contact_feasible"] and nl_res.metrics["contact_feasible"]
    joint_gap = np.max(np.abs(mj_res.q[:, 3:] - nl_res.q[:, 3:]))
    assert joint_gap < GAP_TOL_0P2S
    # and the response is far larger than the gap: it is a real comparison
    assert np.max(np.abs(nl_res.q[:, 3:] - nl_res.q[0, 3:])) > 20 * joint_gap
    # the contact forces agree too (N)
    assert np.max(np.abs(mj_res.forces[5:] - nl_res.forces[5:])) < 2.0


def test_offset_puts_a_step_under_the_higher_foot(model, K):
    sc = make_scenario("offset", model, duration=0.05)
    xml = mjcf_xml(feet=[(0.17, 0.02), (-0.17, 0.0)])
    assert 'name="front_step"' in xml and 'name="rear_step"' not in xml
    m = load_mjmodel(xml)
    g = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "front_step")
    top = m.geom_pos[g, 2] + m.geom_size[g, 2]
    assert top == pytest.approx(0.02 - FOOT_RADIUS)
    res = simulate_mujoco(K, model, sc)
    assert res.metrics["contact_feasible"]


def test_slip_with_low_friction_is_measured(model, K):
    sc = make_scenario("rest", model, duration=0.5, friction=0.1)
    res = simulate_mujoco(K, model, sc)
    m = res.metrics
    assert not m["contact_feasible"]
    assert any(e["kind"] == "slip" for e in m["contact"]["events"])
    assert m["foot_displacement_max"] > 0.002


def test_big_push_lifts_a_foot(model, K):
    sc = make_scenario("rest", model, duration=0.3, push=Push(0.1, 0.05, np.array([0.0, 3000.0])))
    res = simulate_mujoco(K, model, sc)
    m = res.metrics
    assert not m["contact_feasible"]
    assert any(e["kind"] == "lift" for e in m["contact"]["events"])
    assert 0.1 <= m["lift_or_slip_time"] <= 0.2


def test_u0_alone_holds_the_pose_until_the_open_loop_instability_grows(model):
    """With u = u0 the MuJoCo robot starts in equilibrium: the contact forces are the
    statics' and it stays put, until the open loop's unstable modes (+-5.4 /s) grow
    the soft contact's micrometre settling (no controller: it must eventually fall)."""
    res = simulate_mujoco(np.zeros((4, 6)), model, make_scenario("rest", model, duration=0.6))
    q0 = model.x0[7:]
    lam = np.asarray(model.parameters["statics"]["lambda"])
    err = np.max(np.abs(res.forces - lam[None, :]), axis=1)
    assert err[res.t <= 0.1].max() < 1.5  # the soft contact settles in a few ms (~1 N)
    assert err[(res.t >= 0.02) & (res.t <= 0.1)].max() < 0.3
    dev = np.max(np.abs(res.q - q0[None, :]), axis=1)
    assert dev[res.t <= 0.3].max() < 1e-3
    assert dev[-1] > 10 * dev[res.t <= 0.1].max()  # the instability is there


@pytest.mark.slow
def test_mujoco_agrees_with_nonlinear_over_the_cited_horizon(model, K):
    """docs/simulation.md's agreement over 3 s of the offset scenario. Measured: largest
    joint-angle difference 1.87e-4 rad (bound 3e-4, the stated tolerance), contact forces
    within 0.20 N after the first 5 ms (bound 0.5 N), steady errors (mean ||r|| over the
    last 0.5 s, computed here from the trajectories) 0.043152 vs 0.043121, 0.071 % apart
    (bound 0.1 %, the cited figure)."""
    sc = make_scenario("offset", model, duration=3.0)
    mj_res = simulate_mujoco(K, model, sc)
    nl_res = simulate_nonlinear(K, model, sc)
    assert mj_res.metrics["contact_feasible"] and nl_res.metrics["contact_feasible"]
    assert mj_res.t[-1] == pytest.approx(3.0) and nl_res.t[-1] == pytest.approx(3.0)
    joint_gap = np.max(np.abs(mj_res.q[:, 3:] - nl_res.q[:, 3:]))
    assert joint_gap < GAP_TOL_0P2S
    assert np.max(np.abs(nl_res.q[:, 3:] - nl_res.q[0, 3:])) > 20 * joint_gap
    assert np.max(np.abs(mj_res.forces[5:] - nl_res.forces[5:])) < 0.5
    window = nl_res.t > nl_res.t[-1] - 0.5
    ss = [np.linalg.norm(res.r[window], axis=1).mean() for res in (mj_res, nl_res)]
    assert ss[0] == pytest.approx(ss[1], rel=1e-3)
    # the engines' own steady-error metric is that mean
    assert mj_res.metrics["ss_error"] == pytest.approx(ss[0], rel=1e-3)
    assert nl_res.metrics["ss_error"] == pytest.approx(ss[1], rel=1e-3)
