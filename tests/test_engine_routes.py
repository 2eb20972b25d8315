"""The robot engines' per-step routes against the routes they replaced, bit for bit.

The KKT right-hand side formed once for all contacts (``KKTDynamics.dynamics``), the
constraint rows gathered into preallocated arrays (``KKTDynamics.constraints``), the
projection's least-norm step through LAPACK's ``dgesv`` (``constrained._pinv_rows``) and
MuJoCo's contact moment written out (``mujoco_sim._cross``) perform the same
floating-point operations as the code before them, so every value must be equal, not
close. The references: ``KKTDynamics.dynamics_reference`` (contact by contact, kept in
the module) and the previous bodies of the other three, copied below. Whole runs of both
engines are compared with the references patched in. Negative controls: a one-ulp change
of one input, or of the start, changes the result, so equality is a sharp test.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pinocchio as pin
import pytest

from hinfwalk.model.flat_quadruped import flat_quadruped_model
from hinfwalk.model.rebuild import true_robot
from hinfwalk.simulate import constrained, mujoco_sim
from hinfwalk.simulate.constrained import KKTDynamics
from hinfwalk.simulate.mujoco_sim import simulate_mujoco
from hinfwalk.simulate.nonlinear import simulate_nonlinear
from hinfwalk.simulate.scenarios import make_scenario

_LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED


def _constraints_reference(self, q):
    """The previous ``KKTDynamics.constraints``."""
    model, data = self.model, self.data
    pin.computeJointJacobians(model, data, q)
    pin.updateFramePlacements(model, data)
    hs, Js = [], []
    for fid, rows, tgt, Rt in zip(self.fids, self.rows, self.targets, self.rot_targets,
                                  strict=True):
        rows = list(rows)
        hs.append(self._residual(data.oMf[fid], rows, tgt, Rt))
        Js.append(pin.getFrameJacobian(model, data, fid, _LWA)[rows])
    return np.concatenate(hs), np.vstack(Js)


def _pinv_rows_reference(J, b):
    """The previous ``constrained._pinv_rows``."""
    return J.T @ np.linalg.solve(J @ J.T, b)


@pytest.fixture(scope="module")
def model():
    return flat_quadruped_model()


@pytest.fixture(scope="module")
def robots(model):
    """The flat quadruped (point feet, rows x and z) and g1 (two flat feet, 6 rows each)."""
    from hinfwalk.model.robots import builtin_model

    flat, q_flat = true_robot(model, np.array([0.01, 0.005, -0.01, 0.0]))
    g1, q_g1 = true_robot(builtin_model("g1"), np.zeros(12))
    return [(flat, q_flat), (g1, q_g1)]


def _states(robot, q0, rng, n=4):
    for _ in range(n):
        q = robot.integrate(q0, 0.03 * rng.normal(size=robot.nv))
        yield q, rng.normal(size=robot.nv), 5 * rng.normal(size=robot.nu), \
            rng.normal(size=robot.nv)


def test_kkt_dynamics_and_constraints_equal_their_references(robots):
    rng = np.random.default_rng(7)
    for robot, q0 in robots:
        kkt = KKTDynamics(robot)
        for q, v, u, f in _states(robot, q0, rng):
            for bg, ext in (((2500.0, 100.0), f), ((2500.0, 100.0), None), (None, None)):
                a1, l1 = (x.copy() for x in kkt.dynamics(q, v, u, bg, ext))
                a2, l2 = (x.copy() for x in kkt.dynamics_reference(q, v, u, bg, ext))
                assert np.array_equal(a1, a2) and np.array_equal(l1, l2)
            h1, J1 = kkt.constraints(q)
            h2, J2 = _constraints_reference(kkt, q)
            assert np.array_equal(h1, h2) and np.array_equal(J1, J2)
            b = rng.normal(size=J1.shape[0])
            assert np.array_equal(constrained._pinv_rows(J1, b), _pinv_rows_reference(J1, b))
        # negative control: 1e-12 more torque on one joint changes the accelerations
        u2 = u.copy()
        u2[0] += 1e-12 * abs(u2[0])
        a3, _ = kkt.dynamics(q, v, u2, (2500.0, 100.0), f)
        a4, _ = kkt.dynamics_reference(q, v, u, (2500.0, 100.0), f)
        assert not np.array_equal(a3, a4)


def test_cross_equals_numpy_cross():
    rng = np.random.default_rng(2)
    for _ in range(200):
        a, b = rng.normal(size=3) * 10.0 ** rng.integers(-4, 4), rng.normal(size=3)
        assert np.array_equal(np.array(mujoco_sim._cross(a.tolist(), b.tolist())),
                              np.cross(a, b))
    # negative control: the other order is the other sign
    assert not np.array_equal(np.array(mujoco_sim._cross(b.tolist(), a.tolist())),
                              np.cross(a, b))


def _records(res):
    return [res.t, res.q, res.v, res.u, res.r, res.forces]


def test_engine_runs_equal_the_reference_route(model, monkeypatch):
    """0.2 s of the push scenario (pushed from 0.05 s) on both engines, with a torque
    limit that the push makes the law reach, against the same run on the references."""
    from hinfwalk.design import design

    ctrl = design(model, "clqr", discrete=True, rate=1000.0)
    sc = make_scenario("push", model, quick=True, duration=0.2)
    sc = sc.replace(push=dataclasses.replace(sc.push, start=0.05))
    runs = {}
    for route in ("new", "reference"):
        if route == "reference":
            monkeypatch.setattr(KKTDynamics, "dynamics", KKTDynamics.dynamics_reference)
            monkeypatch.setattr(KKTDynamics, "constraints", _constraints_reference)
            monkeypatch.setattr(constrained, "_pinv_rows", _pinv_rows_reference)
            monkeypatch.setattr(mujoco_sim, "_cross",
                                lambda a, b: np.cross(np.asarray(a), np.asarray(b)))
        runs[route] = [simulate_nonlinear(ctrl, model, sc, torque_limit=20.0),
                       simulate_mujoco(ctrl, model, sc, torque_limit=20.0)]
    for new, ref in zip(runs["new"], runs["reference"], strict=True):
        for x, y in zip(_records(new), _records(ref), strict=True):
            assert np.array_equal(x, y)
        keep = {k: v for k, v in new.metrics.items() if k != "wall_time_s"}
        assert keep == {k: v for k, v in ref.metrics.items() if k != "wall_time_s"}
    for res in runs["new"]:  # the push drives the law to the limit
        assert np.max(np.abs(res.u)) == 20.0
    # negative control: a limit one ulp higher gives other trajectories
    up = np.nextafter(20.0, 21.0)
    moved = [simulate_nonlinear(ctrl, model, sc, torque_limit=up),
             simulate_mujoco(ctrl, model, sc, torque_limit=up)]
    for a, b in zip(moved, runs["reference"], strict=True):
        assert not np.array_equal(a.q, b.q)


def test_robot_runs_in_processes_equal_the_serial_runs(model):
    """The robot table's runs on a pool of two processes give the serial rows exactly;
    negative control: a gain 1e-12 apart gives another row."""
    import scipy.linalg as sla

    from hinfwalk.experiments.robot_runs import robot_runs

    X = sla.solve_continuous_are(model.A_r, model.B, 200 * np.eye(6), np.eye(4))
    K = -model.B.T @ X  # stable sampled at 1 kHz with one sample of delay
    ctrls = {"lqr": K, "lqr_nudged": K * (1 + 1e-12)}
    kw = dict(engines=("mujoco",), scenarios=("offset",), quick=True)
    serial = robot_runs(ctrls, model, workers=1, **kw)
    pooled = robot_runs(ctrls, model, workers=2, **kw)

    def rows(res):
        return [{k: v for k, v in r.items() if k != "wall_time_s"} for r in res["rows"]]

    assert rows(serial) == rows(pooled) and serial["responses"] == pooled["responses"]
    a, b = rows(serial)
    assert a["ss_error"] != b["ss_error"]
