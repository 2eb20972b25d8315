"""What both robot engines report, built once (hinfwalk.simulate.results) and checked here
against the records themselves: the fall, the steady error, the torque peaks.

Independent route: every figure is recomputed from the returned trajectory (``q``,
``r``, ``u``) with plain numpy, not through the engines' own helpers.
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg as sla

from hinfwalk.errors import InputError
from hinfwalk.model.flat_quadruped import flat_quadruped_model
from hinfwalk.simulate.mujoco_sim import simulate_mujoco
from hinfwalk.simulate.nonlinear import simulate_nonlinear
from hinfwalk.simulate.results import DIVERGENCE_LIMIT
from hinfwalk.simulate.scenarios import make_scenario


@pytest.fixture(scope="module")
def model():
    return flat_quadruped_model()


@pytest.fixture(scope="module")
def K_bad(model):
    """A destabilizing gain (an LQR gain with the wrong sign): the robot falls in ~60 ms."""
    X = sla.solve_continuous_are(model.A_r, model.B, 200 * np.eye(6), np.eye(4))
    return 0.3 * model.B.T @ X


def _fallen(res, q0):
    return np.max(np.abs(res.q - q0[None, :]), axis=1) > DIVERGENCE_LIMIT


@pytest.mark.parametrize("engine", [simulate_nonlinear, simulate_mujoco])
def test_a_fall_is_reported_where_the_trajectory_leaves_the_limit(model, K_bad, engine):
    sc = make_scenario("offset", model, duration=0.1)
    q0 = np.asarray(model.x0)[7:]
    going = engine(K_bad, model, sc, stop_on_divergence=False)
    fallen = _fallen(going, q0)
    assert fallen.any() and not fallen[0]
    # the run goes on to the end and reports the latest sample beyond the limit
    assert going.t[-1] == pytest.approx(0.1)
    assert going.metrics["divergence"]["time"] == going.t[np.flatnonzero(fallen)[-1]]
    assert going.metrics["diverged"] and not going.metrics["completed"]
    assert going.metrics["ss_error"] == np.inf
    # stopping: the same trajectory up to the first sample beyond the limit, and no further
    stopped = engine(K_bad, model, sc)
    k = int(np.flatnonzero(fallen)[0])
    assert stopped.t.size == k + 1
    np.testing.assert_array_equal(stopped.q, going.q[: k + 1])
    assert stopped.metrics["divergence"]["time"] == going.t[k]
    # negative control: a stabilizing run never reaches the limit and reports no fall
    calm = engine(np.zeros((4, 6)), model, make_scenario("rest", model, duration=0.1))
    assert not _fallen(calm, q0).any() and not calm.metrics["diverged"]
    assert calm.metrics["completed"] and calm.metrics["divergence"] is None


@pytest.mark.parametrize("engine", [simulate_nonlinear, simulate_mujoco])
def test_steady_error_and_peaks_are_those_of_the_records(model, engine):
    X = sla.solve_continuous_are(model.A_r, model.B, 200 * np.eye(6), np.eye(4))
    sc = make_scenario("offset", model, duration=0.3)
    res = engine(-model.B.T @ X, model, sc)
    m = res.metrics
    keep = res.t >= res.t[-1] - sc.ss_window - 1e-12
    rn = np.sqrt(np.sum(res.r**2, axis=1))
    assert m["ss_error"] == pytest.approx(rn[keep].mean(), rel=1e-12)
    assert m["r_peak"] == pytest.approx(rn.max(), rel=1e-12)
    assert m["peak_torque"] == np.abs(res.u).max()
    assert m["peak_torque_feedback"] == np.abs(res.u - np.asarray(model.u0)).max()
    assert m["peak_torque_feedback"] < m["peak_torque"]  # the feedback part, not u0's
    assert m["completed"] and m["rate_hz"] == 1000.0 and m["delay_samples"] == 1


def test_the_mjcf_choice_is_checked(model):
    sc = make_scenario("rest", model, duration=0.01)
    with pytest.raises(InputError, match="mjcf must be one of"):
        simulate_mujoco(np.zeros((4, 6)), model, sc, mjcf="shipped")
    # the flat quadruped's own MJCF and the generated one run the same robot
    own = simulate_mujoco(np.zeros((4, 6)), model, sc, mjcf="flat-quadruped")
    gen = simulate_mujoco(np.zeros((4, 6)), model, sc, mjcf="generated", visuals=False)
    assert own.forces.shape[1] == 4 and gen.forces.shape[1] == 12  # [fx, fz] / 6-D wrench
    np.testing.assert_allclose(own.forces, gen.forces[:, [0, 2, 6, 8]], atol=1e-6)
    assert "mjcf" in gen.extra and "mjcf" not in own.extra
