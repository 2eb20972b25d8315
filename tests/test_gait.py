"""Reference gaits: exact at every knot (forward KKT dynamics as the independent route)."""

from __future__ import annotations

import json

import numpy as np
import pinocchio as pin
import pytest
from gait_common import one_blas_thread, require_robots  # noqa: F401 (fixture)

from hinfwalk.errors import InputError
from hinfwalk.gait import check_gait, generate_gait, load_gait, save_gait
from hinfwalk.gait.reference import gait_robot
from hinfwalk.model.contact_robot import Contact

require_robots()


@pytest.fixture(scope="module")
def robot():
    return gait_robot("go2")[0]


@pytest.fixture(scope="module", params=["trot", "crawl"])
def gait(request):
    rate = 100.0 if request.param == "trot" else 50.0  # coarse: 50 and 80 knots
    return generate_gait("go2", request.param, rate=rate)


def _stance_robot(robot, g, k):
    feet = robot.contact_positions(g.q[k])
    cs = [Contact(c.frame, (0, 1, 2), feet[i]) for i, c in enumerate(robot.contacts)
          if g.contact[k, i]]
    return robot.with_contacts(cs)


def test_forward_dynamics_reproduce_every_knot(robot, gait):
    """The KKT forward dynamics at (q, v, u) with the knot's contacts give back a and the forces."""
    g = gait
    worst_a = worst_f = 0.0
    for k in range(g.knots):
        r = _stance_robot(robot, g, k)
        qdd, lam = r.constrained_dynamics(g.q[k], g.v[k], g.u[k])
        worst_a = max(worst_a, np.abs(qdd - g.a[k]).max() / max(1.0, np.abs(g.a[k]).max()))
        f = g.forces[k][g.contact[k]].ravel()
        worst_f = max(worst_f, np.abs(lam - f).max() / (9.81 * 16.0))
        Jv = r.constraint_jacobian(g.q[k]) @ g.v[k]
        assert np.abs(Jv).max() <= 1e-6, k  # stance feet still [m/s]
    assert worst_a <= 1e-6 and worst_f <= 1e-6


def test_check_figures(gait):
    c = check_gait(gait)
    assert c.ok and c.feasible, c.reason
    assert c.dynamics_residual <= 1e-6
    assert c.stance_velocity <= 1e-6 and c.stance_drift <= 1e-6
    assert c.cone_ratio <= 1 + 1e-9 and c.min_normal_force > 0
    assert c.torque_ratio <= 1.0 and c.joint_limit_violation == 0.0
    assert c.periodicity <= 1e-6


def test_schedule_and_periodicity(gait, robot):
    g = gait
    n_stance = g.contact.sum(axis=1)
    if g.gait == "trot":  # diagonal pairs, both pairs at the switches
        assert set(n_stance) == {2, 4}
        two = g.contact[n_stance == 2]
        assert all((r[0] == r[3]) and (r[1] == r[2]) and r[0] != r[1] for r in two)
    else:  # one leg in swing at a time
        assert set(n_stance) == {3, 4}
    # periodic up to the stride: the state at T is the first knot moved forward
    q_shift = g.q[0].copy()
    q_shift[0] += g.speed * g.period
    assert np.abs(pin.difference(robot.model, q_shift, g.q_end)).max() <= 1e-9
    assert np.abs(g.v_end - g.v[0]).max() <= 1e-9
    # the base goes forward at the speed
    assert np.allclose(g.q[:, 0], g.speed * g.t, atol=1e-12)


def test_foot_moved_in_stance_fails(gait):
    """Negative controls: each figure catches its own fault."""
    g = gait
    k, i = next((k, i) for k in range(2, g.knots - 2) for i in range(4)
                if g.contact[k - 1:k + 2, i].all())
    bad = load_like(g)
    bad.q[k, 7 + 3 * i + 1] += 1e-3  # thigh joint of a stance leg: the foot moves ~0.2 mm
    c = check_gait(bad)
    assert not c.ok and c.stance_drift > 1e-6 and c.dynamics_residual > 1e-6
    bad = load_like(g)
    bad.u[k, 0] += 0.01
    assert check_gait(bad).dynamics_residual > 1e-6
    bad = load_like(g)
    bad.forces[k, i, 0] += 10 * bad.forces[k, i, 2]
    assert not check_gait(bad).feasible


def load_like(g):
    import copy

    return copy.deepcopy(g)


def test_infeasible_requests_name_the_reason():
    with pytest.raises(InputError, match="friction mu >="):
        generate_gait("go2", "trot", rate=100, mu=0.1)
    with pytest.raises(InputError, match="duty"):
        generate_gait("go2", "crawl", duty=0.6, rate=50)
    with pytest.raises(InputError, match="reach"):
        generate_gait("go2", "trot", speed=2.0, rate=100)
    with pytest.raises(InputError, match="whole number"):
        generate_gait("go2", "trot", period=0.5, rate=101)
    with pytest.raises(InputError, match="quadrupeds"):
        generate_gait("talos", "trot")


def test_files_and_cli(tmp_path, gait):
    from hinfwalk.cli import main

    save_gait(gait, tmp_path / "a")
    back = load_gait(tmp_path / "a")
    assert np.array_equal(back.q, gait.q) and np.array_equal(back.contact, gait.contact)
    if gait.gait != "trot":
        return
    assert main(["gait", "go2", "--gait", "trot", "--rate", "100", "--out",
                 str(tmp_path / "c"), "-q"]) == 0
    meta = json.loads((tmp_path / "c" / "gait.json").read_text())
    for key in ("robot", "rebuild", "gait", "period_s", "duty", "speed_m_s", "rate_hz",
                "knots", "schedule"):
        assert key in meta
    assert meta["knots"] == 50 and (tmp_path / "c" / "gait.png").is_file()
    z = np.load(tmp_path / "c" / "trajectory.npz")
    assert z["q"].shape == (50, 19) and z["forces"].shape == (50, 4, 3)
    assert np.array_equal(z["u"], gait.u)  # the same request gives the same gait
