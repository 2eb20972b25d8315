"""The gait's sampled linearization against finite differences of one simulated period."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from gait_common import one_blas_thread, require_robots  # noqa: F401 (fixture)

require_robots()

from hinfwalk.gait import generate_gait  # noqa: E402
from hinfwalk.gait.linear import knot_robot, linearize_gait  # noqa: E402
from hinfwalk.gait.reference import gait_robot  # noqa: E402

NV = 18


@pytest.fixture(scope="module")
def setup():
    g = generate_gait("go2", "trot", rate=100.0)
    robot, _ = gait_robot("go2")
    td = [k for k in range(g.knots) if (g.contact[(k + 1) % g.knots] & ~g.contact[k]).any()]
    inside = next(k for k in range(g.knots) if g.contact[k].sum() == 2
                  and np.array_equal(g.contact[k], g.contact[k + 1]))
    ks = [inside, td[0]]
    return g, robot, ks, linearize_gait(g, robot, knots=ks)


def _impact(robot, q, v):
    """Plastic impact written out: the post-impact velocity solves the impulse KKT system."""
    H = robot.mass_matrix(q)
    J = robot.constraint_jacobian(q)
    k = J.shape[0]
    kkt = np.block([[H, -J.T], [J, np.zeros((k, k))]])
    return np.linalg.solve(kkt, np.concatenate([H @ v, np.zeros(k)]))[:NV]


def _flow(g, robot, k, dx, du, sub=10, impact=True):
    """One control period simulated: Lie-group RK4 with the knot's contacts, then the impact."""
    rk = knot_robot(robot, g, k)
    q = pin.integrate(robot.model, g.q[k], dx[NV:])
    v, u, dt = g.v[k] + dx[:NV], g.u[k] + du, 1.0 / g.rate / sub

    def acc(q, v):
        return rk.constrained_dynamics(q, v, u)[0]

    for _ in range(sub):
        a1 = acc(q, v)
        q2, v2 = pin.integrate(robot.model, q, 0.5 * dt * v), v + 0.5 * dt * a1
        a2 = acc(q2, v2)
        q3, v3 = pin.integrate(robot.model, q, 0.5 * dt * v2), v + 0.5 * dt * a2
        a3 = acc(q3, v3)
        q4, v4 = pin.integrate(robot.model, q, dt * v3), v + dt * a3
        a4 = acc(q4, v4)
        q = pin.integrate(robot.model, q, dt / 6 * (v + 2 * v2 + 2 * v3 + v4))
        v = v + dt / 6 * (a1 + 2 * a2 + 2 * a3 + a4)
    k1 = (k + 1) % g.knots
    if impact and (g.contact[k1] & ~g.contact[k]).any():
        v = _impact(knot_robot(robot, g, k1), q, v)
    return np.concatenate([v - g.v[k1], pin.difference(robot.model, g.q[k1], q)])


def _fd(g, robot, k, eps=1e-6, sub=10):
    P = np.zeros((2 * NV, 2 * NV))
    Gm = np.zeros((2 * NV, 12))
    z, zu = np.zeros(2 * NV), np.zeros(12)
    for i, e in enumerate(np.eye(2 * NV)):
        P[:, i] = (_flow(g, robot, k, eps * e, zu, sub)
                   - _flow(g, robot, k, -eps * e, zu, sub)) / (2 * eps)
    for i, e in enumerate(np.eye(12)):
        Gm[:, i] = (_flow(g, robot, k, z, eps * e, sub)
                    - _flow(g, robot, k, z, -eps * e, sub)) / (2 * eps)
    return P, Gm


def _phase_knots(g):
    """A knot in the middle of each phase (the runs of one contact set) and each knot whose
    period ends in a touchdown."""
    from hinfwalk.design.periodic_robust import gait_phases

    ph = gait_phases(g.contact)
    inside = []
    for j in np.unique(ph):
        ks = [k for k in np.flatnonzero(ph == j) if ph[(k + 1) % g.knots] == j]
        inside.append(int(ks[len(ks) // 2]))
    td = [k for k in range(g.knots) if (g.contact[(k + 1) % g.knots] & ~g.contact[k]).any()]
    return inside, td


@pytest.mark.parametrize("name", ["trot", "crawl"])
def test_inside_every_phase_and_across_every_touchdown(name, setup):
    """The linearization against finite differences of one simulated control period at a
    knot inside each phase (trot: 4, crawl: 8) and across each touchdown (2, 4); across
    a touchdown without the impact it is far off (negative control, trot)."""
    g, robot = (setup[0], setup[1]) if name == "trot" else (
        generate_gait("go2", "crawl", rate=100.0), setup[1])
    inside, td = _phase_knots(g)
    assert (len(inside), len(td)) == ((4, 2) if name == "trot" else (8, 4))
    L = linearize_gait(g, robot, knots=inside + td)
    # the ZOH map over 10 ms, second order in the period: 0.3 % inside a phase; across a
    # touchdown the impact map (norm ~16) amplifies the flow's part of it (the reference:
    # RK4 in 3 steps of 3.3 ms, the impact after)
    for k, tol in [(k, 5e-3) for k in inside] + [(k, 3e-2) for k in td]:
        P, Gm = _fd(g, robot, k, sub=3)
        assert L.touchdown[k] == (k in td)
        rel = np.abs(P - L.Phi[k]).max() / np.abs(P - np.eye(2 * NV)).max()
        assert rel <= tol, (k, rel)
        assert np.abs(Gm - L.Gamma[k]).max() <= tol * np.abs(Gm).max()
        N0, N1 = L.N[k], L.N[(k + 1) % g.knots]
        Ar = N1.T @ P @ N0
        assert np.abs(Ar - L.A_r[k]).max() <= tol * np.abs(Ar - np.eye(*Ar.shape)).max() * 2
        if name == "trot" and k == td[0]:  # negative control: the map without the impact
            P0 = np.array([(_flow(g, robot, k, 1e-6 * e, np.zeros(12), 3, impact=False)
                            - _flow(g, robot, k, -1e-6 * e, np.zeros(12), 3, impact=False))
                           / 2e-6 for e in np.eye(2 * NV)]).T
            assert np.abs(P0 - L.Phi[k]).max() > 20 * np.abs(P - L.Phi[k]).max()


def test_split_dimensions_and_static_states(setup):
    g, robot, (k_in, k_td), L = setup
    for k in (k_in, k_td):
        m = 3 * int(g.contact[k].sum())
        assert L.n_static[k] == m and L.n_active[k] == 2 * NV - 2 * m
        N, M = L.N[k], L.M[k]
        assert np.allclose(N.T @ N, np.eye(N.shape[1]), atol=1e-10)
        assert np.abs(N.T @ M).max() < 1e-10  # r and rho are independent coordinates
        # rho is the stance feet's position error [m]: M rho moves the feet by rho
        rk = knot_robot(robot, g, k)
        J = rk.constraint_jacobian(g.q[k])
        assert np.allclose(J @ M[NV:], np.eye(m), atol=1e-9)
    # in a phase the stance feet's errors stay: rho+ = rho
    S = L.S_rho[k_in]
    assert np.allclose(S, np.eye(S.shape[0]), atol=1e-3) and np.abs(L.S_r[k_in]).max() < 1e-3
    # across touchdown the active dimension drops (24 -> 12) and A_r is rectangular
    assert L.A_r[k_td].shape == (L.n_active[k_td + 1], L.n_active[k_td])
    F, Gu, Gr = L.augmented(k_in)
    assert F.shape == (L.n_active[k_in + 1] + 12, L.n_active[k_in] + 12)


def test_analytical_and_finite_difference_linearizations_agree(setup):
    g, robot, (k_in, k_td), L = setup
    F = linearize_gait(g, robot, knots=[k_in, k_td], method="fd")
    for k in (k_in, k_td):
        assert np.abs(F.Phi[k] - L.Phi[k]).max() <= 1e-6 * np.abs(L.Phi[k]).max()
        assert np.abs(F.Gamma[k] - L.Gamma[k]).max() <= 1e-6 * np.abs(L.Gamma[k]).max()
