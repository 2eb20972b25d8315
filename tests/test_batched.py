"""The batched statics and linearizations of the uncertainty samples (model/batched.py).

Independent route: the per-robot one, :func:`solve_statics` then :func:`linearize`
(analytical, itself checked against finite differences in test_derivatives.py), on the
same robots; the batched path must agree to 1e-12 of the largest entry. The sampled
robots (copies of the nominal Pinocchio model with their geometry set) are compared
with robots built from scratch. Negative controls: the batch compared with the loop
one sample off, and the statics' internal-force step left out, are both caught.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from test_urdf import needs_erd

from hinfwalk.errors import InputError, RobotError
from hinfwalk.model import batched
from hinfwalk.model.batched import rest_linearizations
from hinfwalk.model.flat_quadruped import (
    FlatQuadrupedParams,
    Pose,
    default_flat_quadruped_uncertainty,
    flat_quadruped_robot,
    sampled_flat_quadrupeds,
)
from hinfwalk.model.linearize import constraint_bases, linearize, solve_statics
from hinfwalk.model.uncertainty import fit_uncertainty, project_changes

POSE = Pose(height=0.43, pitch=0.04)


@pytest.fixture(scope="module")
def samples():
    return sampled_flat_quadrupeds(POSE, count=24, seed=7)


def _loop(robots, qs, method=None):
    """The per-robot route: statics, then linearization, one robot at a time."""
    sts = [solve_statics(r, q) for r, q in zip(robots, qs, strict=True)]
    lins = [linearize(r, q, st.u0, method=method) for r, q, st in zip(robots, qs, sts,
                                                                     strict=True)]
    return (np.array([s.u0 for s in sts]), np.array([s.lam for s in sts]),
            np.array([a for a, _, _ in lins]), np.array([b for _, b, _ in lins]))


def _rel(a, b):
    return np.abs(a - b).max() / np.abs(b).max()


def test_batched_equals_the_per_robot_loop(samples):
    robots, qs = [r for r, _ in samples], [q for _, q in samples]
    got = rest_linearizations(robots, qs)
    u0, lam, A, Bx = _loop(robots, qs)
    for name, a, b in (("u0", got.u0, u0), ("lam", got.lam, lam), ("A", got.A, A),
                       ("Bx", got.Bx, Bx)):
        assert a.shape == b.shape, name
        assert _rel(a, b) < 1e-12, name
    # negative control: the resolution of the comparison, one sample off
    assert _rel(got.A[1:], A[:-1]) > 1e-6
    assert _rel(got.u0[1:], u0[:-1]) > 1e-6


def test_negative_control_internal_forces_left_out(samples, monkeypatch):
    """The least-norm torque needs the step along the null space of ``J_b^T`` (the
    internal forces); without it the minimum-norm multipliers hold the base with
    other torques, and the comparison with the loop catches it."""
    robots, qs = [r for r, _ in samples], [q for _, q in samples]
    u0 = _loop(robots, qs)[0]
    monkeypatch.setattr(batched, "_null_spaces",
                        lambda a: np.zeros((a.shape[0], a.shape[2], 0)))
    wrong = rest_linearizations(robots, qs)
    assert _rel(wrong.u0, u0) > 1e-3


def test_fd_route_and_input_errors(samples):
    robots, qs = [r for r, _ in samples[:3]], [q for _, q in samples[:3]]
    got = rest_linearizations(robots, qs, method="fd")
    u0, _, A, Bx = _loop(robots, qs, method="fd")
    np.testing.assert_array_equal(got.A, A)
    np.testing.assert_array_equal(got.u0, u0)
    with pytest.raises(InputError, match="2 poses"):
        rest_linearizations(robots, qs[:2])
    with pytest.raises(InputError, match="no robots"):
        rest_linearizations([], [])
    other, q_other = flat_quadruped_robot()
    other = other.with_contacts(other.contacts[:1])
    with pytest.raises(InputError, match="robot 1 differs"):
        rest_linearizations([robots[0], other], [qs[0], q_other])


def test_the_base_that_cannot_be_held_is_named():
    robot, q = flat_quadruped_robot(Pose(feet_x=(0.1, 0.2)))  # both feet ahead of the body
    one = robot.with_contacts(robot.contacts[:1])  # one foot cannot hold a planar base
    with pytest.raises(RobotError, match="robot 0 of the batch"):
        rest_linearizations([one, one], [q, q])
    with pytest.raises(RobotError, match="cannot hold the base"):  # the per-robot route's
        solve_statics(one, q)


def test_sampled_robots_are_the_robots_built_from_scratch():
    params = FlatQuadrupedParams()
    got = sampled_flat_quadrupeds(POSE, params, count=4, seed=3)
    rng = np.random.default_rng(3)
    draws = rng.uniform(-1, 1, (4, 9))
    nominal, q0 = flat_quadruped_robot(POSE, params)
    feet = nominal.contact_positions(q0)[:, 0]
    for (rob, q), row in zip(got, draws, strict=True):
        p2 = FlatQuadrupedParams(l1=0.3 * (1 + 0.005 * row[5]), l2=0.3 * (1 + 0.005 * row[6]))
        pose2 = Pose(POSE.height, POSE.pitch, tuple(feet + 0.003 * row[7:9]))
        ref, q_ref = flat_quadruped_robot(pose2, p2, mass_factors=tuple(1 + 0.03 * row[:5]))
        np.testing.assert_array_equal(q, q_ref)
        for j in range(1, ref.model.njoints):
            np.testing.assert_array_equal(rob.model.jointPlacements[j].homogeneous,
                                          ref.model.jointPlacements[j].homogeneous)
            np.testing.assert_array_equal(rob.model.inertias[j].matrix(),
                                          ref.model.inertias[j].matrix())
        for fa, fb in zip(rob.model.frames, ref.model.frames, strict=True):
            assert (fa.name, fa.parentJoint) == (fb.name, fb.parentJoint)
            np.testing.assert_array_equal(fa.placement.homogeneous, fb.placement.homogeneous)
        for ca, cb in zip(rob.contacts, ref.contacts, strict=True):
            np.testing.assert_array_equal(ca.target, cb.target)
        # the feet stand where the draw put them
        np.testing.assert_allclose(rob.contact_positions(q)[:, [0, 2]],
                                   np.c_[feet + 0.003 * row[7:9], [0, 0]], atol=1e-12)
    # negative control: the nominal masses are not the sample's
    ref_nominal_mass, _ = flat_quadruped_robot(pose2, p2)
    assert not np.allclose(rob.model.inertias[3].mass, ref_nominal_mass.model.inertias[3].mass)
    with pytest.raises(RobotError, match="5 entries"):
        flat_quadruped_robot(mass_factors=(1.0, 1.0))


def test_default_uncertainty_equals_the_loop_fit():
    """The blocks the model carries are the fit of the per-robot route's samples."""
    unc, info = default_flat_quadruped_uncertainty(POSE, count=16, seed=2)
    robot, q0 = flat_quadruped_robot(POSE)
    st = solve_statics(robot, q0)
    A, Bx, _ = linearize(robot, q0, st.u0)
    _, N, Np = constraint_bases(robot, q0)
    s = sampled_flat_quadrupeds(POSE, count=16, seed=2)
    _, _, As, Bs = _loop([r for r, _ in s], [q for _, q in s])
    ref, _ = fit_uncertainty(*project_changes((A, Bx), list(zip(As, Bs, strict=True)), N, Np))
    for k in ("M1", "N1", "M2", "N2", "M3", "N3"):
        a, b = getattr(unc, k), getattr(ref, k)
        assert a.shape == b.shape, k
        assert _rel(a, b) < 1e-10, k
    assert info["samples"] == 16


def test_with_model_checks_the_structure():
    robot, q0 = flat_quadruped_robot()
    other = pin.Model()
    with pytest.raises(RobotError, match="with_model"):
        robot.with_model(other)
    same = robot.with_model(pin.Model(robot.model))
    assert same.model is not robot.model and same.contacts == robot.contacts


@needs_erd
def test_batched_flat_feet_and_a_repeated_robot():
    """g1 stands on flat feet (the angular rows); the same robot object twice in one
    batch at two configurations (its data is reused between the passes)."""
    from hinfwalk.model.robots import builtin_robot

    robot, q0, _ = builtin_robot("g1")
    rng = np.random.default_rng(4)
    q1 = pin.integrate(robot.model, q0, 0.03 * rng.normal(size=robot.nv))
    got = rest_linearizations([robot, robot, robot], [q0, q1, q0])
    _, _, A, Bx = _loop([robot] * 3, [q0, q1, q0])
    assert _rel(got.A, A) < 1e-12 and _rel(got.Bx, Bx) < 1e-12
    assert _rel(got.A[1], A[0]) > 1e-6  # negative control: another pose
