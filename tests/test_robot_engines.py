"""The nonlinear engine and MuJoCo for URDF robots (go2, g1), and the generated MJCF.

Independent routes: MuJoCo's own mass matrix and bias forces against Pinocchio's CRBA /
RNEA; the exact ZOH discretization of the linear model against both engines; the two
engines against each other; the shipped flat-quadruped MJCF against the generated one.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pinocchio as pin
import pytest
import scipy.linalg as sla

pytest.importorskip("mujoco")
import mujoco as mj  # noqa: E402

from hinfwalk.errors import InputError  # noqa: E402
from hinfwalk.model.linear import ConstrainedLinearModel  # noqa: E402
from hinfwalk.simulate.mjcf import mjcf_map, robot_mjcf  # noqa: E402
from hinfwalk.simulate.mujoco_robot import simulate_mujoco_robot  # noqa: E402
from hinfwalk.simulate.mujoco_sim import simulate_mujoco  # noqa: E402
from hinfwalk.simulate.nonlinear import (  # noqa: E402
    project_state,
    robot_from_model,
    sampled_spectral_radius,
    simulate_nonlinear,
)
from hinfwalk.simulate.scenarios import Push, make_scenario  # noqa: E402

robots = pytest.importorskip("hinfwalk.model.robots")
try:
    robots.robots_dir()
except InputError:  # pragma: no cover - the optional extra is missing
    pytest.skip("example-robot-data is not installed", allow_module_level=True)

ROBOTS = ("go2", "g1")


@pytest.fixture(scope="module")
def models():
    return {n: robots.builtin_model(n, uncertainty=None) for n in ROBOTS}


def _lqr(model) -> np.ndarray:
    """A gentle stabilizing gain (LQR, Q = I, R = I); stable at 1 kHz with one sample delay."""
    P = sla.solve_continuous_are(model.A_r, model.B, np.eye(model.n_active),
                                 np.eye(model.n_input))
    K = -model.B.T @ P
    assert sampled_spectral_radius(K, model, 1000.0, 1) < 1.0
    return K


def _compare(robot, q0, xml, v):
    """Relative mass-matrix and bias-force errors of MuJoCo against Pinocchio, and the mass."""
    m = mj.MjModel.from_xml_string(xml)
    d = mj.MjData(m)
    mp = mjcf_map(robot, m)
    d.qpos[:], d.qvel[:] = mp.to_mujoco(q0, v, m.nq, m.nv)
    mj.mj_forward(m, d)
    M = np.zeros((m.nv, m.nv))
    mj.mj_fullM(m, d, M)
    T = mp.velocity_matrix(q0, m.nv)
    H = pin.crba(robot.model, robot.data, q0)
    H = np.triu(H) + np.triu(H, 1).T
    b = pin.rnea(robot.model, robot.data, q0, v, np.zeros(robot.nv))
    eH = np.abs(T.T @ M @ T - H).max() / np.abs(H).max()
    eb = np.abs(mp.bias_to_pinocchio(d.qfrc_bias, M, q0, v) - b).max() / np.abs(b).max()
    return eH, eb, float(np.sum(m.body_mass))


@pytest.mark.parametrize("name", ROBOTS)
def test_generated_mjcf_matches_pinocchio(models, name):
    robot, q0 = robot_from_model(models[name])
    rng = np.random.default_rng(0)
    v = rng.normal(size=robot.nv)  # bias = Coriolis + gravity
    xml = robot_mjcf(robot, visuals=False)
    eH, eb, mass = _compare(robot, q0, xml, v)
    # both are exact recursive algorithms on the same numbers: round-off (1e-13 measured)
    assert eH < 1e-6 and eb < 1e-6
    # away from the standing pose too (a turned base: the free flyer's frame conversion)
    q1 = robot.integrate(q0, 0.3 * rng.normal(size=robot.nv))
    eH1, eb1, _ = _compare(robot, q1, xml, v)
    assert eH1 < 1e-6 and eb1 < 1e-6
    assert mass == pytest.approx(sum(i.mass for i in robot.model.inertias), rel=1e-9)
    # negative control: one link's mass 1 % off must show at this tolerance
    bad = robot.model.copy()
    j = 3
    In = bad.inertias[j]
    bad.inertias[j] = pin.Inertia(In.mass * 1.01, In.lever, In.inertia * 1.01)
    from hinfwalk.model.robot import ContactRobot

    xml_bad = robot_mjcf(ContactRobot(bad, robot.contacts, robot.actuated, robot.name,
                                      robot.parameters), visuals=False)
    eH2, eb2, _ = _compare(robot, q0, xml_bad, v)
    assert max(eH2, eb2) > 1e-4


@pytest.mark.parametrize("name", ROBOTS)
def test_contact_dynamics_hold_the_acceleration_constraint(models, name):
    """``J qdd + Jdot v = 0`` with ``Jdot v`` by central differences of ``J(q) v`` along v
    (an independent route to the drift term, angular rows of the flat feet included)."""
    from hinfwalk.simulate.constrained import KKTDynamics

    model = models[name]
    robot, q0 = robot_from_model(model)
    rng = np.random.default_rng(2)
    q = robot.integrate(q0, 0.05 * rng.normal(size=robot.nv))
    v = rng.normal(size=robot.nv)
    qdd, _ = KKTDynamics(robot).dynamics(q, v, np.asarray(model.u0))
    h = 1e-6
    Jv = [robot.constraint_jacobian(robot.integrate(q, s * h * v)) @ v for s in (1, -1)]
    jdot_v = (Jv[0] - Jv[1]) / (2 * h)
    J = robot.constraint_jacobian(q)
    # central differences: O(h^2) truncation, ~1e-9 / h round-off -> ~1e-6 on O(1) terms
    assert np.abs(J @ qdd + jdot_v).max() < 1e-5 * max(1.0, np.abs(jdot_v).max())
    assert np.abs(jdot_v).max() > 1e-2  # the test sees the drift term


def test_flat_quadruped_shipped_and_generated_mjcf_give_the_same_run():
    from hinfwalk.model.flat_quadruped import flat_quadruped_model

    model = flat_quadruped_model()
    K = _lqr(model)
    sc = make_scenario("offset", model, duration=0.3)
    shipped = simulate_mujoco(K, model, sc)  # the shipped-style MJCF of mujoco_sim
    generated = simulate_mujoco_robot(K, model, sc)  # robot_mjcf of the Pinocchio model
    # the same equations in the same order: equal to round-off (2e-15 measured)
    assert np.abs(shipped.q - generated.q).max() < 1e-9
    # negative control: a different ground friction changes nothing at rest but a heavier
    # body does: the comparison is able to see a wrong model
    heavier = sc.replace(params={"l1": 0.3, "m1": 3.0, "l2": 0.3, "m2": 11.0})
    other = simulate_mujoco_robot(K, model, heavier)
    assert np.abs(shipped.q - other.q).max() > 1e-5


@pytest.mark.parametrize("name", ROBOTS)
def test_standing_pose_is_an_equilibrium_of_both_engines(models, name):
    model = models[name]
    robot, q0 = robot_from_model(model)
    u0 = np.asarray(model.u0)
    qdd, lam = robot.constrained_dynamics(q0, np.zeros(robot.nv), u0)
    assert np.abs(qdd).max() <= 1e-6
    # MuJoCo's equations at q0 with u0 and the statics' contact forces at the contact sites
    m = mj.MjModel.from_xml_string(robot_mjcf(robot, visuals=False))
    d = mj.MjData(m)
    mp = mjcf_map(robot, m)
    d.qpos[:], d.qvel[:] = mp.to_mujoco(q0, np.zeros(robot.nv), m.nq, m.nv)
    d.ctrl[:] = u0
    mj.mj_forward(m, d)
    f_c = np.zeros(m.nv)
    for c, w in zip(robot.contacts, robot.contact_forces(lam), strict=True):
        sid = mj.mj_name2id(m, mj.mjtObj.mjOBJ_SITE, f"{c.frame}_site")
        jp, jr = np.zeros((3, m.nv)), np.zeros((3, m.nv))
        mj.mj_jacSite(m, d, jp, jr, sid)
        f_c += jp.T @ w[:3] + jr.T @ w[3:]
    M = np.zeros((m.nv, m.nv))
    mj.mj_fullM(m, d, M)
    resid = np.linalg.solve(M, d.qfrc_actuator + f_c - d.qfrc_bias)
    assert np.abs(resid).max() <= 1e-6
    # negative control: without the contact forces it falls at g
    assert np.abs(np.linalg.solve(M, d.qfrc_actuator - d.qfrc_bias)).max() > 1.0


def _linear_response(model, K, r0, n, rate=1000.0):
    """The engines' sampled loop on the linear model: exact ZOH, one sample of delay."""
    A, B = model.A_r, model.B
    nn, mm = B.shape
    M = np.zeros((nn + mm, nn + mm))
    M[:nn, :nn], M[:nn, nn:] = A, B
    E = sla.expm(M / rate)
    Phi, Gam = E[:nn, :nn], E[:nn, nn:]
    r, u_prev = [r0], None
    for k in range(n):
        u = K @ r[-1]
        r.append(Phi @ r[-1] + Gam @ (u if k == 0 else u_prev))
        u_prev = u
    return np.array(r)


@pytest.mark.parametrize("name", ROBOTS)
def test_engines_agree_with_the_linear_model(models, name):
    """Small initial errors: the nonlinear gap shrinks like eps^2; MuJoCo's is first order.

    MuJoCo's contacts are compliant (solref 4 ms): its response differs from the rigid
    model at first order in the error (measured 8 % of the response for go2, 15 % for
    g1, halving with the error); the responses are taken relative to the unperturbed run
    (MuJoCo's feet sink a few micrometres under the load).
    """
    model = models[name]
    K = _lqr(model)
    robot, q0 = robot_from_model(model)
    rng = np.random.default_rng(1)
    direction = rng.normal(size=robot.nv)
    direction /= np.abs(direction).max()
    rest = make_scenario("rest", model, duration=0.15)
    ref = {"nl": simulate_nonlinear(K, model, rest),
           "mj": simulate_mujoco_robot(K, model, rest, visuals=False)}
    gaps: dict[str, list[float]] = {"nl": [], "mj": []}
    size = []
    for eps in (2e-3, 1e-3):
        q, v, _, _ = project_state(robot, robot.integrate(q0, eps * direction),
                                   np.zeros(robot.nv))
        for key, fun in (("nl", simulate_nonlinear), ("mj", simulate_mujoco_robot)):
            kw = {"visuals": False} if key == "mj" else {}
            res = fun(K, model, rest, initial_state=(q, v), **kw)
            lin = _linear_response(model, K, res.r[0], res.t.size - 1)
            gaps[key].append(float(np.abs(res.r - ref[key].r - lin).max()))
            if key == "nl":
                size.append(float(np.abs(lin).max()))
    ratio_nl = gaps["nl"][0] / gaps["nl"][1]
    assert 3.5 < ratio_nl < 4.5  # quadratic (measured 4.00)
    assert gaps["nl"][1] < 1e-2 * size[1]
    ratio_mj = gaps["mj"][0] / gaps["mj"][1]
    assert 1.7 < ratio_mj < 2.3  # first order (measured 2.00)
    assert gaps["mj"][1] < 0.25 * size[1]


@pytest.mark.parametrize("name", ROBOTS)
def test_nonlinear_and_mujoco_agree_over_one_second(models, name):
    model = models[name]
    K = _lqr(model)
    sc = make_scenario("offset", model, duration=1.0, contact_offset=(0.005, 0.0, 0.0))
    a = simulate_nonlinear(K, model, sc)
    b = simulate_mujoco_robot(K, model, sc, visuals=False)
    assert a.metrics["completed"] and b.metrics["completed"]
    assert a.metrics["contact_feasible"] and b.metrics["contact_feasible"]
    gap = np.abs(a.q[:, 7:] - b.q[:, 7:]).max()  # joint angles [rad]
    swing = np.abs(a.q[:, 7:] - a.q[0, 7:]).max()
    # measured: go2 3.9e-4 rad of 3.1e-2, g1 3.0e-5 rad of 4.0e-2 (MuJoCo contact compliance)
    assert gap < 0.05 * swing
    # negative control: 10 % more base mass in one engine only is visible
    c = simulate_nonlinear(K, model, sc.replace(params={"base_mass_factor": 1.1}))
    assert np.abs(a.q[:, 7:] - c.q[:, 7:]).max() > 3 * gap


def test_a_push_that_lifts_a_foot_is_reported_in_both_engines(models):
    model = models["go2"]
    K = _lqr(model)
    # 200 N sideways on the base for 50 ms (go2 weighs 158 N): the right feet unload
    sc = make_scenario("rest", model, duration=0.2,
                       push=Push(0.05, 0.05, np.array([0.0, 200.0, 0.0])))
    times = {}
    for res in (simulate_nonlinear(K, model, sc),
                simulate_mujoco_robot(K, model, sc, visuals=False)):
        lifts = [e for e in res.metrics["contact"]["events"] if e["kind"] == "lift"]
        assert lifts, res.engine
        assert lifts[0]["foot"] == "FR_foot"
        assert 0.05 < lifts[0]["time"] < 0.11
        assert res.metrics["lift_or_slip_time"] <= lifts[0]["time"]
        times[res.engine] = lifts[0]["time"]
    assert abs(times["nonlinear"] - times["mujoco"]) < 0.01  # measured 0.087 / 0.083 s
    # negative control: no push, no event
    quiet = simulate_nonlinear(K, model, make_scenario("rest", model, duration=0.2))
    assert quiet.metrics["contact_feasible"]


def test_bad_input_names_what_is_missing(models, tmp_path):
    from types import SimpleNamespace

    from hinfwalk.commands.simulate import resolve_model
    from hinfwalk.model.linear import load_model, save_model

    go2, g1 = models["go2"], models["g1"]
    # a go2 controller on the g1 model: the sizes match (12 x 12), the model name does not
    ctrl = SimpleNamespace(K=np.zeros((12, 12)), method="gain", model_name="go2")
    save_model(g1, tmp_path / "g1.json")
    with pytest.raises(InputError, match="designed on model 'go2'.*'g1'"):
        resolve_model(ctrl, str(tmp_path / "g1.json"))
    # a gain of the wrong size
    with pytest.raises(InputError, match=r"12 x 12"):
        simulate_nonlinear(np.zeros((4, 6)), go2, "rest")
    with pytest.raises(InputError, match=r"12 x 12"):
        simulate_mujoco(np.zeros((4, 6)), g1, "rest")
    # a bare matrices model: nothing to rebuild a robot from
    bare = ConstrainedLinearModel(name="mine", A_r=go2.A_r, B=go2.B, A_rho=go2.A_rho,
                                  C=np.eye(go2.n_active))
    for fun in (simulate_nonlinear, simulate_mujoco):
        with pytest.raises(InputError, match=r"parameters\.urdf.*x0.*N.*u0"):
            fun(np.zeros((12, 12)), bare, "rest")
    # a model.json whose URDF went away
    save_model(go2, tmp_path / "go2.json")
    d = json.loads((tmp_path / "go2.json").read_text())
    d["parameters"]["urdf"] = str(tmp_path / "gone.urdf")
    (tmp_path / "moved.json").write_text(json.dumps(d))
    with pytest.raises(InputError, match="not there any more"):
        simulate_nonlinear(np.zeros((12, 12)), load_model(tmp_path / "moved.json"), "rest")
    # positive control: the saved model.json rebuilds the robot and runs
    ok = simulate_nonlinear(np.zeros((12, 12)), load_model(tmp_path / "go2.json"),
                            make_scenario("rest", go2, duration=0.01))
    assert ok.metrics["completed"]


def test_robot_urdf_report_section_quick(models, tmp_path):
    from hinfwalk.experiments.robot_urdf import plot_robot_urdf, robot_urdf_section

    # hinf (the fast SDP): norm(K) <= 500 does not stand on go2 at 1 kHz (radius 1.01),
    # norm(K) <= 200 does (0.997)
    sec = robot_urdf_section(quick=True, robots=("go2",), methods=("hinf",),
                             gain_bounds=(500.0, 200.0), models=models, duration=0.6)
    assert sec["available"]
    falls, stands = sec["designs"]
    assert not falls["stands"] and falls["spectral_radius"] > 1.0
    assert stands["stands"] and stands["spectral_radius"] < 1.0
    assert {r["design"] for r in sec["rows"]} == {"hinf, norm(K) <= 200"}
    engines = {(r["scenario"], r["engine"]) for r in sec["rows"]}
    assert engines == {(s, e) for s in ("offset", "push") for e in ("nonlinear", "mujoco")}
    assert all(math.isfinite(r["ss_error"]) for r in sec["rows"])
    assert "| go2 |" in sec["markdown"]
    assert plot_robot_urdf(sec, tmp_path / "f.png").stat().st_size > 1000


def test_torques_are_clipped_at_the_urdf_effort_limits(models):
    model = models["go2"]
    robot, _ = robot_from_model(model)
    effort = np.asarray(robot.model.effortLimit)[robot.actuated]  # 23.7 / 45.43 N m
    K = 1e5 * np.ones((model.n_input, model.n_active))  # absurd: saturates at once
    sc = make_scenario("offset", model, duration=0.003)
    for res in (simulate_nonlinear(K, model, sc, stop_on_divergence=False),
                simulate_mujoco_robot(K, model, sc, visuals=False, stop_on_divergence=False)):
        assert np.all(np.abs(res.u) <= effort + 1e-12)
        assert np.any(np.isclose(np.abs(res.u), effort))  # the limit is reached
        assert res.metrics["torque_limit"] == pytest.approx(effort.tolist())
    # an explicit limit overrides them; inf removes them (negative control)
    assert np.abs(simulate_nonlinear(K, model, sc, torque_limit=5.0).u).max() == 5.0
    assert np.abs(simulate_nonlinear(K, model, sc, torque_limit=np.inf).u).max() > 100
    m = mj.MjModel.from_xml_string(robot_mjcf(robot, visuals=False))
    assert np.allclose(m.actuator_ctrlrange[:, 1], effort)


def test_flat_quadruped_from_its_urdf_runs_like_the_builtin():
    """A URDF base (planar x, z, pitch joints with effort 0) through the generic path --
    robot rebuilt from model.json, URDF scenarios, generated MJCF -- against the built-in
    flat quadruped's own path: the same runs (measured 0 and 4e-15)."""
    from importlib import resources

    from hinfwalk.model.flat_quadruped import flat_quadruped_model
    from hinfwalk.model.urdf import urdf_model

    flat = flat_quadruped_model()
    path = str(resources.files("hinfwalk") / "data" / "flat_quadruped.urdf")
    mu = urdf_model(path, ["front_foot", "rear_foot"], "point", uncertainty=None,
                    q=np.asarray(flat.x0)[7:])
    assert mu.parameters["base"] == "urdf"
    K = _lqr(flat)
    sf = make_scenario("push", flat, duration=0.6)
    su = make_scenario("push", mu, duration=0.6, offset=sf.offset)
    for fun in (simulate_nonlinear, simulate_mujoco):
        a, b = fun(K, flat, sf), fun(K, mu, su)
        assert np.abs(a.q - b.q).max() < 1e-9
    # negative control: the URDF robot's own default offset (2 cm along x only) differs
    c = simulate_nonlinear(K, mu, make_scenario("push", mu, duration=0.6))
    assert np.abs(c.q - b.q).max() > 1e-4


@pytest.mark.filterwarnings("ignore:clqr design is NOT stable")
def test_simulate_command_on_urdf_robots(models, tmp_path, capsys):
    """``hinfwalk simulate --model <go2 model.json> --engine mujoco --scenario offset``
    runs, reports and writes the MJCF that ran (it opens in MuJoCo). (The nonlinear engine
    and g1 take the same command path: the other tests run them through the library.)"""
    from hinfwalk.cli import main
    from hinfwalk.design.api import design
    from hinfwalk.design.types import save_controller
    from hinfwalk.model.linear import save_model

    for name, engine in (("go2", "mujoco"),):
        model = models[name]
        save_model(model, tmp_path / name / "model.json")
        save_controller(design(model, "clqr"), tmp_path / name / "c.json")
        out = tmp_path / name / "s"
        rc = main(["simulate", "--model", str(tmp_path / name / "model.json"), "--controller",
                   str(tmp_path / name / "c.json"), "--engine", engine, "--scenario", "offset",
                   "--duration", "0.02", "--out", str(out)])
        assert rc == 0, capsys.readouterr().err
        assert f"{engine} offset:" in capsys.readouterr().out
        summary = json.loads((out / "summary.json").read_text())
        assert summary["contacts"] == [c.frame for c in robot_from_model(model)[0].contacts]
        assert len(summary["metrics"]["torque_limit"]) == 12
        m = mj.MjModel.from_xml_path(str(out / "robot.xml"))
        assert (m.nq, m.nu) == (19, 12)
