"""The periodic law of a gait's gains in both robot engines (``docs/walking.md``,
section *Walking in the engines*), each check against an independent route."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pinocchio as pin
import pytest
from gait_common import one_blas_thread, require_robots  # noqa: F401 (fixture)

require_robots()

from hinfwalk.gait import generate_gait, save_gait  # noqa: E402
from hinfwalk.gait.linear import linearize_gait  # noqa: E402
from hinfwalk.gait.reference import gait_robot  # noqa: E402
from hinfwalk.simulate import periodic as P  # noqa: E402


@pytest.fixture(scope="module")
def designs():
    """A 500 Hz trot (250 knots) with its periodic DLQR gains, on the active states alone
    and with the feet's errors (``design_law``: the design without the files)."""
    g = generate_gait("go2", "trot", rate=500.0)
    robot, _ = gait_robot("go2")
    lim = np.asarray(robot.model.effortLimit[-robot.nu:], dtype=float)
    lin = linearize_gait(g, robot)
    laws = {m: P.design_law(g, m, lin=lin, torque_limit=lim)
            for m in ("clqr", "clqr-feedback")}
    return laws, g, robot


@pytest.fixture(scope="module")
def case(designs):
    laws, g, robot = designs
    return laws["clqr"], g, robot


class _OffByOne(P.PeriodicLaw):
    """A broken law: the phase clock one knot ahead (negative control)."""

    def knot(self, j: int) -> int:
        return (int(j) + 1) % self.knots


def _broken(law, cls=_OffByOne, **kw):
    return cls(**{**{f.name: getattr(law, f.name) for f in dataclasses.fields(law)}, **kw})


def _constrained(robot, legs, q, v):
    """``v`` after the plastic impact of the feet ``legs`` (the robot's own constraint
    Jacobian, an independent route to the law's)."""
    from hinfwalk.model.robot import Contact

    rk = robot.with_contacts([Contact(c.frame, (0, 1, 2), np.zeros(3))
                              for i, c in enumerate(robot.contacts) if legs[i]])
    J, H = rk.constraint_jacobian(q), rk.mass_matrix(q)
    return v - np.linalg.solve(H, J.T @ np.linalg.solve(J @ np.linalg.solve(H, J.T), J @ v))


def _law_residual(law, robot, run) -> float:
    """Largest gap between the recorded torques and the law recomputed from the records.

    Independent of the engine's clock: knot ``j mod N`` by hand, the reference moved by
    whole strides and (without ``K_rho``) by the mean of the legs' latest stance errors,
    ``r = N^T [v_c - v_ref; q - q_ref]`` with ``v_c`` the velocity after the scheduled
    contacts' plastic impact, the stance feet's errors ``rho`` (with ``K_rho``),
    ``u_{j+1}`` from ``r_j``, ``rho_j`` and ``u_j``."""
    Nk = law.knots
    ref_feet = [np.array(robot.contact_positions(qk)) for qk in law.q]
    errors = np.zeros((law.contact.shape[1], 3))
    worst = 0.0
    for j in range(run.t.size - 1):
        k, c = j % Nk, j // Nk
        legs = np.flatnonzero(law.contact[k])
        fe = np.array(robot.contact_positions(run.q[j]))
        err = fe - (ref_feet[k] + c * law.shift)
        errors[legs] = err[legs]
        qr = law.q[k].copy()
        qr[:3] += c * law.shift
        if law.K_rho is None:
            qr[:3] += errors.mean(axis=0)
        vj = _constrained(robot, law.contact[k], run.q[j], run.v[j])
        dx = np.concatenate([vj - law.v[k], pin.difference(robot.model, qr, run.q[j])])
        n = int(law.n_active[k])
        r = law.N[k][:, :n].T @ dx
        u = law.u[(j + 1) % Nk] + law.K[k][:, :n] @ r + law.K_u[k] @ (run.u[j] - law.u[k])
        if law.K_rho is not None:
            rho = err[legs].ravel()
            u = u + law.K_rho[k][:, : rho.size] @ rho
        u = np.clip(u, -law.torque_limit, law.torque_limit)
        worst = max(worst, float(np.max(np.abs(u - run.u[j + 1]))))
    return worst


@pytest.mark.parametrize("engine", ["nonlinear", "mujoco"])
def test_law_applies_the_knots_gain_at_the_right_sample(designs, engine):
    laws, g, robot = designs
    sim = P.simulate_periodic_nonlinear if engine == "nonlinear" else P.simulate_periodic_mujoco
    for name in ("clqr", "clqr-feedback"):  # the feet's errors fed back in the second
        # the periodic law on every leg (the contact events' legs are checked apart)
        lw = dataclasses.replace(laws[name], contact_events=False)
        run = sim(lw, robot, duration=0.22, speed=g.speed, mu=g.mu)  # across a touchdown
        assert np.allclose(run.u[0], np.clip(lw.u[0], -lw.torque_limit, lw.torque_limit))
        assert _law_residual(lw, robot, run) < 1e-9
        # negative controls: the phase one knot off, the delay dropped
        bads = (_broken(lw), dataclasses.replace(lw, delay_samples=0)) if name == "clqr" \
            else (_broken(lw),)
        for bad in bads:
            run_bad = sim(bad, robot, duration=0.22, speed=g.speed, mu=g.mu)
            assert _law_residual(lw, robot, run_bad) > 1e-3
    # the feet's errors are measured and used: without that term the records differ
    lw = dataclasses.replace(laws["clqr-feedback"], contact_events=False)
    assert _law_residual(dataclasses.replace(lw, K_rho=0.0 * lw.K_rho), robot, run) > 1e-6
    if engine == "mujoco":  # the velocity's projection is applied (MuJoCo's is not on the
        # constraint; the nonlinear engine's is, and there the projection is the identity)
        run_bad = sim(dataclasses.replace(lw, project_velocity=False), robot, duration=0.22,
                      speed=g.speed, mu=g.mu)
        assert _law_residual(lw, robot, run_bad) > 1e-3


def test_nonlinear_engine_against_the_linear_periodic_loop(case):
    """A perturbation along the active states: the engine's response against the design's
    linear periodic loop (``xi+ = (F_k + G_k K_k) xi``) over 15 knots."""
    law, g, robot = case
    W = 15
    lin = linearize_gait(g, robot, knots=range(W))
    n0 = int(law.n_active[0])
    rng = np.random.default_rng(0)
    r0 = rng.standard_normal(n0)
    r0 /= np.linalg.norm(r0)
    nv = robot.nv

    def engine(eps, lw):
        dx = law.N[0][:, :n0] @ (eps * r0)
        q0 = pin.integrate(robot.model, law.q[0], dx[nv:])
        run = P.simulate_periodic_nonlinear(lw, robot, duration=W / law.rate, q0=q0,
                                            v0=law.v[0] + dx[:nv], substeps=4)
        return [law.active(robot.model, j, run.q[j], run.v[j]) for j in range(W + 1)]

    def linear(eps):
        xi = np.concatenate([eps * r0, np.zeros(robot.nu)])
        out = [xi[:n0]]
        for k in range(W):
            F, G, _ = lin.augmented(k)
            n = int(law.n_active[k])
            xi = (F + G @ np.hstack([law.K[k][:, :n], law.K_u[k]])) @ xi
            out.append(xi[: int(law.n_active[k + 1])])
        return out

    def gap(eps, lw):
        e, b, ln = engine(eps, lw), engine(0.0, lw), linear(eps)
        size = max(np.linalg.norm(x) for x in ln)
        return max(np.linalg.norm(e[j] - b[j] - ln[j]) for j in range(W + 1)) / size

    g1, g2 = gap(2e-3, law), gap(1e-3, law)
    assert g1 < 0.03 and g2 < 0.03  # measured 2.0 % (docs/walking.md)
    assert abs(g1 - g2) < 0.2 * g2  # the gap is first order in the perturbation
    assert gap(1e-3, dataclasses.replace(law, delay_samples=0)) > 0.1
    assert gap(1e-3, _broken(law)) > 0.03


@pytest.mark.parametrize("engine", ["nonlinear", "mujoco"])
def test_feedforward_falls_and_dlqr_walks(designs, engine):
    """Feed-forward alone falls within 3 s; the feet-feedback DLQR walks (2 s here, 10 s in
    the slow test)."""
    laws, g, robot = designs
    law = laws["clqr-feedback"]
    sim = P.simulate_periodic_nonlinear if engine == "nonlinear" else P.simulate_periodic_mujoco
    ff = sim(law.feedforward_only(), robot, duration=3.0, speed=g.speed, mu=g.mu)
    assert ff.metrics["fell"] and ff.metrics["time_to_fall_s"] < 3.0
    run = sim(law, robot, duration=2.0, speed=g.speed, mu=g.mu)
    m = run.metrics
    assert not m["fell"] and m["time_to_fall_s"] is None
    assert abs(m["mean_speed_m_s"] - g.speed) < 0.02
    assert m["peak_torque_nm"] <= float(law.torque_limit.max()) + 1e-9
    # the metrics recomputed from the records
    assert m["distance_m"] == pytest.approx(run.q[-1, 0] - run.q[0, 0])
    assert m["peak_torque_nm"] == pytest.approx(np.abs(run.u).max())


def test_engines_agree_on_the_first_half_second(case):
    law, g, robot = case
    a = P.simulate_periodic_nonlinear(law, robot, duration=0.5, speed=g.speed, mu=g.mu)
    b = P.simulate_periodic_mujoco(law, robot, duration=0.5, speed=g.speed, mu=g.mu)
    d = np.abs(a.q[:, :3] - b.q[:, :3]).max()
    assert d < 1e-3  # 1 mm, the tolerance of docs/walking.md (measured 0.2 mm)
    # negative control: feed-forward alone in MuJoCo leaves that tolerance
    c = P.simulate_periodic_mujoco(law.feedforward_only(), robot, duration=0.5)
    assert np.abs(a.q[:, :3] - c.q[:, :3]).max() > 1e-3


def test_terrain_heights_at_the_footholds(case):
    """The nonlinear engine's feet stand on the recorded ground; MuJoCo's height field,
    probed by rays, has the same heights there (less the foot sphere's radius)."""
    import mujoco as mj

    from hinfwalk.simulate.mjcf import FOOT_RADIUS, robot_mjcf

    law, g, robot = case
    ground = P.Ground("terrain", bump=0.01, step=0.015, step_x=0.6, seed=3)
    run = P.simulate_periodic_nonlinear(law, robot, duration=1.5, ground=ground)
    inside = [f for f in run.footholds if f["x"] >= ground.x_min]
    assert len({round(f["z"], 9) for f in inside}) > 2  # not flat
    frames = [c.frame for c in robot.contacts]
    for f in run.footholds:
        assert f["z"] == ground.height(f["x"], f["y"])
        i = frames.index(f["leg"])
        k = int(np.argmin(np.hypot(run.feet[:, i, 0] - f["x"], run.feet[:, i, 1] - f["y"])))
        assert abs(run.feet[k, i, 2] - f["z"]) < 1e-6  # the foot stands on that ground
    m = mj.MjModel.from_xml_string(P._terrain_xml(robot_mjcf(robot, visuals=False), ground))
    d = mj.MjData(m)
    mj.mj_forward(m, d)
    gid = np.zeros(1, np.int32)
    checked = 0
    for f in inside:
        # away from a cell edge (the height field ramps within one sample of it)
        fx = (f["x"] - ground.x_min) / ground.cell
        fy = (f["y"] + ground.half_width) / ground.cell
        if min(fx % 1, 1 - fx % 1, fy % 1, 1 - fy % 1) * ground.cell < 2 * ground.resolution:
            continue
        top = mj.mj_ray(m, d, np.array([f["x"], f["y"], 1.0]), np.array([0.0, 0.0, -1.0]),
                        None, 1, -1, gid)
        assert abs((1.0 - top) - (f["z"] - FOOT_RADIUS)) < 1e-6
        checked += 1
    assert checked >= 3
    # negative control: another seed's ground differs at those footholds
    other = P.Ground("terrain", bump=0.01, step=0.015, step_x=0.6, seed=4)
    assert any(abs(other.height(f["x"], f["y"]) - f["z"]) > 1e-3 for f in inside)


@pytest.fixture(scope="module")
def gait_folder(designs, tmp_path_factory):
    """The module's 500 Hz trot written as a gait folder (one generation for both tests)."""
    folder = tmp_path_factory.mktemp("walk") / "g"
    save_gait(designs[1], folder)
    return folder


@pytest.mark.slow
@pytest.mark.parametrize("method", ["clqr", "hinf"])
def test_walks_ten_seconds_in_both_engines(tmp_path, gait_folder, method):
    """10 s of walk in both engines through the CLI (about 50 to 60 s per method on 2
    cores)."""
    from hinfwalk.cli import main

    assert main(["design", "--gait", str(gait_folder), "--method", method,
                 "--static-states", "feedback", "--out", str(tmp_path / "c")]) == 0
    for engine in ("nonlinear", "mujoco"):
        out = tmp_path / engine
        assert main(["simulate", "--controller", str(tmp_path / "c"), "--engine", engine,
                     "--scenario", "walk", "--duration", "10", "--out", str(out)]) == 0
        s = json.loads((out / "summary.json").read_text())
        assert not s["fell"] and s["distance_m"] > 2.9
        assert (out / "trajectory.npz").is_file()
        assert (out / "robot.xml").is_file() == (engine == "mujoco")


def test_walk_options_are_one_dataclass_for_both_engines(case):
    """Both entry points take the same :class:`WalkOptions`; keywords beside it replace its
    fields and give the same run; a misspelt option is refused."""
    law, g, robot = case
    opts = P.WalkOptions(duration=0.04, speed=g.speed, mu=g.mu)
    for engine in ("nonlinear", "mujoco"):
        a = P.simulate_walk(law, robot, opts, engine=engine)
        sim = P.simulate_periodic_nonlinear if engine == "nonlinear" else \
            P.simulate_periodic_mujoco
        b = sim(law, robot, duration=0.04, speed=g.speed, mu=g.mu)
        c = sim(law, robot, dataclasses.replace(opts, duration=1.0), duration=0.04)
        assert np.array_equal(a.q, b.q) and np.array_equal(a.q, c.q) and a.t.size == 21
    with pytest.raises(TypeError, match="unknown walking options"):
        P.simulate_periodic_mujoco(law, robot, duration=0.04, time_step=1e-3)
    with pytest.raises(P.InputError):
        P.simulate_walk(law, robot, opts, engine="bullet")


def test_mujoco_survives_the_measured_push_and_terrain(designs):
    """The feet-feedback DLQR in MuJoCo at the levels ``benchmarks/bench_walking_survival.py``
    found survived on every seed (a 20 N lateral push for 0.1 s; +-1 cm cells), and falls
    far above them (400 N; +-8 cm: negative controls; with the contact events it survives
    150 N and +-5 cm here)."""
    laws, g, robot = designs
    law = laws["clqr-feedback"]
    opts = P.WalkOptions(duration=2.5, speed=g.speed, mu=g.mu)

    def push(force):
        return lambda t: np.array([0.0, force, 0.0]) if 1.1 <= t < 1.2 else None

    def fell(**kw):
        return P.simulate_walk(law, robot, dataclasses.replace(opts, **kw),
                               engine="mujoco").metrics["fell"]

    assert not fell(push=push(20.0)) and fell(push=push(400.0))
    assert not fell(ground=P.Ground("terrain", bump=0.01, seed=0)) and \
        fell(ground=P.Ground("terrain", bump=0.08, seed=0))


def test_contact_events_replace_a_late_and_an_early_legs_torque(designs):
    """The contact events (``docs/walking.md``, *Contact events*): a foot in stance that is
    not touching gets the descending foot impedance, a descending swing foot that touches
    while its plan is still above the ground is held with the press force; the other legs
    keep the periodic law. The foot force is recovered from the torque by the leg's
    Jacobian and its gravity torque (negative control: without the events every leg has
    the law's torque)."""
    laws, g, robot = designs
    law = laws["clqr-feedback"]
    model = robot.model
    desc = P._second_half_of_swing(law.contact)
    ref_feet = np.array([robot.contact_positions(q) for q in law.q])
    # a knot with a leg in stance now and next, and a descending leg planned high
    k = next(k for k in range(law.knots - 1)
             if (law.contact[k] & law.contact[k + 1]).any()
             and (desc[k + 1] & (ref_feet[k + 1, :, 2] > 2 * law.early_height)).any())
    late = int(np.flatnonzero(law.contact[k] & law.contact[k + 1])[0])
    early = int(np.flatnonzero(desc[k + 1] & (ref_feet[k + 1, :, 2] > 2 * law.early_height))[0])
    touching = law.contact[k].copy()
    touching[late], touching[early] = False, True
    q, v = law.q[k].copy(), law.v[k].copy()
    q[0] += 0.01  # the base, and so the feet, 1 cm ahead of the plan
    on = P._Clock(law, robot)
    on(k, q, v, touching)
    off = P._Clock(dataclasses.replace(law, contact_events=False), robot)
    off(k, q, v, touching)
    pin.computeJointJacobians(model, robot.data, q)
    pin.updateFramePlacements(model, robot.data)
    grav = pin.rnea(model, robot.data, q, np.zeros(model.nv), np.zeros(model.nv))
    feet = np.array(robot.contact_positions(q))
    changed = set()
    for i in range(len(robot.contacts)):
        cols = 3 * i + np.arange(3)  # go2: three joints per leg, in leg order
        if np.abs(on.u_held[cols] - off.u_held[cols]).max() > 1e-9:
            changed.add(i)
        J = pin.getFrameJacobian(model, robot.data, robot.frame_ids[i],
                                 pin.LOCAL_WORLD_ALIGNED)[:3, 6 + cols]
        f = np.linalg.solve(J.T, on.u_held[cols] - grav[6 + cols])
        vz = float((J @ v[6 + cols] + pin.getFrameJacobian(
            model, robot.data, robot.frame_ids[i], pin.LOCAL_WORLD_ALIGNED)[:3, :6]
            @ v[:6])[2])
        if i == late:  # toward the planned foothold (1 cm behind), descending
            assert f[0] == pytest.approx(-law.leg_stiffness * 0.01, rel=1e-6)
            assert f[2] == pytest.approx(law.leg_damping * (-law.descent_speed - vz), rel=1e-6)
        if i == early:  # held where it touched, pressing
            assert f[2] == pytest.approx(-law.leg_damping * vz - law.press_force, rel=1e-6)
            assert not np.allclose(feet[i], ref_feet[k + 1, i])
    assert changed == {late, early}
    assert {e["kind"] for e in on.events} == {"late foot", "early foot"} and not off.events


def test_contact_events_keep_go2_walking_after_a_push(designs):
    """The push scenario of one seed in MuJoCo: with the contact events the feet-feedback
    DLQR walks 2.5 s (late feet recorded); the same law without them falls (a late foot
    gets the stance torques in the air: negative control)."""
    from hinfwalk.simulate.walk_scenarios import walk_scenario

    laws, g, robot = designs
    law = laws["clqr-feedback"]
    runs = {}
    for ev in (True, False):
        lw = dataclasses.replace(law, contact_events=ev)
        spec = walk_scenario("push", robot, lw, g, 3, 2.5)
        runs[ev] = P.simulate_walk(lw, robot, P.WalkOptions(duration=2.5, speed=g.speed,
                                                            **spec["kw"]), engine="mujoco")
    assert not runs[True].metrics["fell"] and runs[True].metrics["late_feet"] > 0
    assert runs[False].metrics["fell"] and runs[False].metrics["late_feet"] == 0


def test_exogenous_loop_with_the_replanned_footholds(designs):
    """The Floquet radius of an exogenous design's loop as the engines run it (the
    re-planned footholds and the static states' own update,
    ``walking.replan_loop_maps``) against the growth of that loop simulated knot by knot
    through the reference shift itself (``pin.difference`` to the shifted reference, the
    legs' held errors and their mean), renormalized each period (power iteration)."""
    from hinfwalk.design import periodic as per
    from hinfwalk.experiments.walking import replan_loop_maps

    laws, g, robot = designs
    law = laws["clqr"]
    lin = linearize_gait(g, robot)
    plant = per.periodic_plant(lin, static="feedback")
    radius = float(np.abs(np.linalg.eigvals(per.monodromy(
        replan_loop_maps(plant, law, robot)))).max())
    model, nv, nu, nleg = robot.model, robot.model.nv, plant.nu, law.contact.shape[1]
    rng = np.random.default_rng(0)
    xi = rng.standard_normal(plant.F[0].shape[1])
    e = rng.standard_normal((nleg, 3))
    eps, logs = 1e-6, []
    for _period in range(40):
        for k in range(law.knots):
            n = int(law.n_active[k])
            legs = np.flatnonzero(law.contact[k])
            r, u, rho = xi[:n], xi[n:n + nu], xi[n + nu:]
            e[legs] = rho.reshape(-1, 3)
            o = e.mean(axis=0)
            # the measured state, and r taken against the reference shifted by o
            dx = lin.N[k] @ r + lin.M[k] @ rho
            q = pin.integrate(model, law.q[k], eps * dx[nv:])
            q_ref = law.q[k].copy()
            q_ref[:3] += eps * o
            r_law = law.N[k][:, :n].T @ np.concatenate(
                [dx[:nv], pin.difference(model, q_ref, q) / eps])
            w = law.K[k][:, :n] @ r_law + law.K_u[k] @ u
            xi = plant.F[k] @ xi + plant.G[k] @ w
        s = np.linalg.norm(np.concatenate([xi, e.ravel()]))
        logs.append(np.log(s))
        xi, e = xi / s, e / s
    growth = float(np.exp(np.mean(logs[-10:])))  # each period starts from a unit state
    assert growth == pytest.approx(radius, rel=0.03)
    assert radius > 1.2  # the exogenous loop is not stable with its static states
