"""The periodic law of a gait's gains in both robot engines (``docs/walking.md``,
section *Walking in the engines*), each check against an independent route."""

from __future__ import annotations

import dataclasses
import types

import numpy as np
import pinocchio as pin
import pytest

from hinfwalk.errors import InputError
from hinfwalk.model import robots

try:
    robots.robots_dir()
except InputError:
    pytest.skip('example-robot-data is not installed (pip install "hinfwalk[robots]")',
                allow_module_level=True)

from hinfwalk.gait import generate_gait, save_gait  # noqa: E402
from hinfwalk.gait.linear import linearize_gait  # noqa: E402
from hinfwalk.gait.reference import gait_robot  # noqa: E402
from hinfwalk.simulate import periodic as P  # noqa: E402


@pytest.fixture(scope="module", autouse=True)
def _one_blas_thread():
    try:
        from threadpoolctl import threadpool_limits
    except ImportError:  # pragma: no cover - an optional speed-up only
        yield
        return
    with threadpool_limits(limits=1, user_api="blas"):
        yield


@pytest.fixture(scope="module")
def case(tmp_path_factory):
    """A 500 Hz trot (250 knots) with its periodic DLQR gains, through the CLI's code."""
    from hinfwalk.commands.design_periodic import run_periodic

    folder = tmp_path_factory.mktemp("walk")
    g = generate_gait("go2", "trot", rate=500.0)
    save_gait(g, folder / "g")
    run_periodic(types.SimpleNamespace(gait=str(folder / "g"), method="clqr",
                                       out=str(folder / "c")))
    robot, _ = gait_robot("go2")
    lim = np.asarray(robot.model.effortLimit[-robot.nu:], dtype=float)
    law, g = P.load_periodic(folder / "c", torque_limit=lim)
    return law, g, robot


class _OffByOne(P.PeriodicLaw):
    """A broken law: the phase clock one knot ahead (negative control)."""

    def knot(self, j: int) -> int:
        return (int(j) + 1) % self.knots


def _broken(law, cls=_OffByOne, **kw):
    return cls(**{**{f.name: getattr(law, f.name) for f in dataclasses.fields(law)}, **kw})


def _law_residual(law, robot, run) -> float:
    """Largest gap between the recorded torques and the law recomputed from the records.

    Independent of the engine's clock: knot ``j mod N`` by hand, the reference moved by
    whole strides, ``r = N^T [v - v_ref; q - q_ref]``, ``u_{j+1}`` from ``r_j`` and ``u_j``."""
    Nk = law.knots
    worst = 0.0
    for j in range(run.t.size - 1):
        k, c = j % Nk, j // Nk
        qr = law.q[k].copy()
        qr[:3] += c * law.shift
        dx = np.concatenate([run.v[j] - law.v[k], pin.difference(robot.model, qr, run.q[j])])
        n = int(law.n_active[k])
        r = law.N[k][:, :n].T @ dx
        u = law.u[(j + 1) % Nk] + law.K[k][:, :n] @ r + law.K_u[k] @ (run.u[j] - law.u[k])
        u = np.clip(u, -law.torque_limit, law.torque_limit)
        worst = max(worst, float(np.max(np.abs(u - run.u[j + 1]))))
    return worst


@pytest.mark.parametrize("engine", ["nonlinear", "mujoco"])
def test_law_applies_the_knots_gain_at_the_right_sample(case, engine):
    law, g, robot = case
    sim = P.simulate_periodic_nonlinear if engine == "nonlinear" else P.simulate_periodic_mujoco
    run = sim(law, robot, duration=0.3, speed=g.speed, mu=g.mu)  # across a touchdown
    assert np.allclose(run.u[0], np.clip(law.u[0], -law.torque_limit, law.torque_limit))
    assert _law_residual(law, robot, run) < 1e-9
    # negative controls: the phase one knot off, the delay dropped
    for bad in (_broken(law), dataclasses.replace(law, delay_samples=0)):
        run_bad = sim(bad, robot, duration=0.3, speed=g.speed, mu=g.mu)
        assert _law_residual(law, robot, run_bad) > 1e-3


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
def test_feedforward_falls_and_dlqr_walks(case, engine):
    law, g, robot = case
    sim = P.simulate_periodic_nonlinear if engine == "nonlinear" else P.simulate_periodic_mujoco
    ff = sim(law.feedforward_only(), robot, duration=3.0, speed=g.speed, mu=g.mu)
    assert ff.metrics["fell"] and ff.metrics["time_to_fall_s"] < 3.0
    run = sim(law, robot, duration=3.0, speed=g.speed, mu=g.mu)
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
    assert d < 5e-3  # the tolerance of docs/walking.md
    # negative control: feed-forward alone in MuJoCo is farther than that
    c = P.simulate_periodic_mujoco(law.feedforward_only(), robot, duration=0.5)
    assert np.abs(a.q[:, :3] - c.q[:, :3]).max() > d


def test_terrain_heights_at_the_footholds(case):
    law, g, robot = case
    ground = P.Ground("terrain", bump=0.01, step=0.015, step_x=0.3, seed=3)
    run = P.simulate_periodic_nonlinear(law, robot, duration=1.0, ground=ground)
    assert run.footholds
    for f in run.footholds:
        assert f["z"] == ground.height(f["x"], f["y"])
        i = [c.frame for c in robot.contacts].index(f["leg"])
        k = int(np.argmin(np.abs(run.feet[:, i, 0] - f["x"]) + np.abs(run.feet[:, i, 1] - f["y"])))
        assert abs(run.feet[k, i, 2] - f["z"]) < 1e-6  # the foot stands on that ground
    zs = {round(f["z"], 9) for f in run.footholds}
    assert len(zs) > 1  # not flat
