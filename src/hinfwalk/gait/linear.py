"""The gait linearized at its knots: sampled, with the active/static split and impact maps.

Per knot ``k`` (``docs/walking.md``, section *Linearization along the gait*):

* **state** ``x = [dv; dq]``: ``dv = v - v_k`` and ``dq = difference(q_k, q)`` in the
  tangent space at the knot's configuration (Pinocchio's Lie-group difference);
* **continuous linearization** ``dx' = A dx + B du`` of the constrained dynamics with
  the knot's contacts and torque, at the gait's state (with its velocity) in the middle
  of the control period (Magnus' midpoint rule: second order in the period for the
  time-varying flow): ``A`` and ``B`` from Pinocchio's analytical derivatives of the
  KKT dynamics (:mod:`hinfwalk.model.derivatives`) plus the chart's own term (where
  ``dq' = dDifference(q_mid, q) v``), or by central differences (``method="fd"``);
* **exact ZOH** over one control period ``h``: ``[Phi Gamma] = expm([[A, B], [0, 0]] h)``,
  with the charts moved from ``q_k`` to the midpoint and from there to ``q_{k+1}``
  (``dDifference``, ``dIntegrate``);
* **touchdown** (a foot in contact at ``k+1`` that was not at ``k``): the plastic impact
  ``v+ = (I - H^-1 J^T (J H^-1 J^T)^-1 J) v`` with the contacts of ``k+1``, linearized in
  ``q`` and ``v`` at the knot, multiplied in after the flow;
* **active/static split**: ``G_k dx = [dh; 0]`` holds on the constrained motion (``dh``
  the stance feet's position errors, constant in stance). ``N_k`` is an orthonormal basis
  of ``null(G_k)``, aligned with ``N_{k-1}`` (orthogonal Procrustes) when the contact set
  is the same so that it varies smoothly along a phase; ``M_k = G_k^+ [I; 0]``. Then
  ``dx = N_k r + M_k rho`` with the **static states** ``rho = dh`` [m] (unknown terrain
  height and foothold offsets) and the **active states** ``r = N_k^T dx``.

The map from knot ``k`` to ``k+1`` in these coordinates is
``r+ = A_r r + A_rho rho + B u`` (rectangular when the contact set changes) and
``rho+ = S_r r + S_rho rho``, which is the identity on the feet that stay in stance.
With the one-sample delay the controller's state is ``xi = [r; u]`` and
``xi+ = [[A_r, B], [0, 0]] xi + [0; I] u_cmd + [A_rho; 0] rho``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin
import scipy.linalg as sla

from hinfwalk.gait.reference import Gait, gait_robot
from hinfwalk.model.contact_robot import Contact

__all__ = ["GaitLinearization", "linearize_gait", "knot_robot", "chart_dynamics",
           "impact_matrix", "perturbed_robot"]

_A1 = pin.ArgumentPosition.ARG1


def perturbed_robot(robot, rel: float, rng: np.random.Generator, length_rel: float = 0.0):
    """The robot with its masses (and, optionally, its link lengths) perturbed.

    Every body's mass and rotational inertia is scaled by ``1 + U(-rel, rel)``. With
    ``length_rel > 0`` every joint's placement in its parent (the hips' offsets on the
    trunk, the thighs' on the hips, the knees') and every contact frame's placement in its
    joint (the calf's length to the foot) is then scaled by its own ``1 + U(-length_rel,
    length_rel)`` (the masses' draws come first, so ``length_rel = 0`` gives the same
    robot for the same generator). Linearized along the nominal gait (its states and
    torques; with the nominal bases, ``linearize_gait(..., bases=)``, when the lengths
    change), such a robot gives one realization of the per-knot model error.
    """
    model = robot.model.copy()
    for i in range(1, model.njoints):
        f = 1.0 + rng.uniform(-rel, rel)
        I = model.inertias[i]
        model.inertias[i] = pin.Inertia(I.mass * f, I.lever.copy(), I.inertia * f)
    if length_rel > 0:
        for i in range(2, model.njoints):  # the root's placement is the world's origin
            M = model.jointPlacements[i]
            model.jointPlacements[i] = pin.SE3(
                M.rotation.copy(), M.translation * (1.0 + rng.uniform(-length_rel, length_rel)))
        for c in robot.contacts:
            fid = model.getFrameId(c.frame)
            fr = model.frames[fid]
            fr.placement = pin.SE3(fr.placement.rotation.copy(), fr.placement.translation
                                   * (1.0 + rng.uniform(-length_rel, length_rel)))
            model.frames[fid] = fr
    return type(robot)(model, robot.contacts, robot.actuated, robot.name, robot.parameters)


def knot_robot(robot, g: Gait, k: int):
    """The robot with the contacts of knot ``k`` (point feet, targets where the feet are)."""
    feet = robot.contact_positions(g.q[k])
    cs = [Contact(c.frame, (0, 1, 2), feet[i]) for i, c in enumerate(robot.contacts)
          if g.contact[k, i]]
    return robot.with_contacts(cs)


def chart_dynamics(robot, q0: np.ndarray, v0: np.ndarray, dx: np.ndarray, u: np.ndarray):
    """``d(dx)/dt`` of the constrained dynamics in the chart at ``q0`` (``dx = [dv; dq]``)."""
    nv = robot.nv
    q = pin.integrate(robot.model, q0, dx[nv:])
    v = v0 + dx[:nv]
    qdd, _ = robot.constrained_dynamics(q, v, u)
    return np.concatenate([qdd, pin.dDifference(robot.model, q0, q, _A1) @ v])


def _continuous(robot, q0, v0, u0, method: str = "analytical"):
    """``A``, ``B`` of the chart dynamics at ``(q0, v0, u0)``: analytical or ``"fd"``."""
    if method == "fd":
        return _continuous_fd(robot, q0, v0, u0)
    from hinfwalk.model.derivatives import constrained_dynamics_derivatives

    nv = robot.nv
    d = constrained_dynamics_derivatives(robot, q0, v0, u0)
    # d/d(dq) of dDifference(q0, q0 (+) dq) v0 at dq = 0: the chart's own second-order
    # term (kinematics only, central differences)
    h = 1e-6
    Dk = np.zeros((nv, nv))
    for i in range(nv):
        e = np.zeros(nv)
        e[i] = h
        Dk[:, i] = (pin.dDifference(robot.model, q0, pin.integrate(robot.model, q0, e), _A1)
                    - pin.dDifference(robot.model, q0, pin.integrate(robot.model, q0, -e), _A1)
                    ) @ v0 / (2 * h)
    A = np.block([[d.dqdd_dv, d.dqdd_dq], [np.eye(nv), Dk]])
    B = np.vstack([d.dqdd_dtau, np.zeros((nv, robot.nu))])
    return A, B


def _continuous_fd(robot, q0, v0, u0, step=1e-6):
    nv, nu = robot.nv, robot.nu
    n = 2 * nv
    A = np.zeros((n, n))
    for i in range(n):
        e = np.zeros(n)
        e[i] = step
        A[:, i] = (chart_dynamics(robot, q0, v0, e, u0)
                   - chart_dynamics(robot, q0, v0, -e, u0)) / (2 * step)
    H = robot.mass_matrix(q0)
    J = robot.constraint_jacobian(q0)
    k = J.shape[0]
    kkt = np.block([[H, -J.T], [J, np.zeros((k, k))]])
    rhs = np.vstack([robot.S, np.zeros((k, nu))])
    B = np.vstack([np.linalg.solve(kkt, rhs)[:nv], np.zeros((nv, nu))])
    return A, B


def _impact_v(robot, q, v):
    """Velocity after a plastic impact of every contact of ``robot`` at ``q``."""
    H = robot.mass_matrix(q)
    J = robot.constraint_jacobian(q)
    HiJt = np.linalg.solve(H, J.T)
    return v - HiJt @ np.linalg.solve(J @ HiJt, J @ v)


def impact_matrix(robot, q0: np.ndarray, v0: np.ndarray, step: float = 1e-6) -> np.ndarray:
    """Linearization of ``[v; q] -> [impact(q, v); q]`` at ``(q0, v0)`` in the chart at ``q0``."""
    nv = robot.nv
    H = robot.mass_matrix(q0)
    J = robot.constraint_jacobian(q0)
    HiJt = np.linalg.solve(H, J.T)
    P = np.eye(nv) - HiJt @ np.linalg.solve(J @ HiJt, J)
    Dq = np.zeros((nv, nv))
    for i in range(nv):
        e = np.zeros(nv)
        e[i] = step
        Dq[:, i] = (_impact_v(robot, pin.integrate(robot.model, q0, e), v0)
                    - _impact_v(robot, pin.integrate(robot.model, q0, -e), v0)) / (2 * step)
    return np.block([[P, Dq], [np.zeros((nv, nv)), np.eye(nv)]])


def _chart_move(model, q_from, q_to) -> np.ndarray:
    """``d difference(q_to, integrate(q_from, d)) / dd`` at ``d = difference(q_from, q_to)``."""
    d = pin.difference(model, q_from, q_to)
    Ji = pin.dIntegrate(model, q_from, d, pin.ArgumentPosition.ARG1)
    Jd = pin.dDifference(model, q_to, q_to, _A1)
    return Jd @ Ji


def _split(robot, q0, v0, n_stance: int):
    """``G``, ``N`` (orthonormal null space) and ``M = G^+ [I; 0]`` at the knot."""
    from hinfwalk.model.linearize import constraint_bases

    nv = robot.nv
    if n_stance == 0:
        return np.zeros((0, 2 * nv)), np.eye(2 * nv), np.zeros((2 * nv, 0))
    G, N, _ = constraint_bases(robot, q0, v0)
    m = G.shape[0] // 2
    M = np.linalg.pinv(G) @ np.vstack([np.eye(m), np.zeros((m, m))])
    return G, N, M


@dataclass
class GaitLinearization:
    """One period of the gait's sampled linear model (see the module text).

    Every list has one entry per knot ``k = 0 .. N-1``; entry ``k`` maps knot ``k`` to
    ``k + 1`` (``N`` is the next period's knot 0).

    Attributes
    ----------
    rate : float
    Phi, Gamma : list of ndarray
        Full tangent-space maps ``dx_{k+1} = Phi_k dx_k + Gamma_k du_k`` (impact included).
    A_r, A_rho, B : list of ndarray
        Active-state maps, shapes ``(n_{k+1}, n_k)``, ``(n_{k+1}, m_k)``, ``(n_{k+1}, nu)``.
    S_r, S_rho : list of ndarray
        Static-state maps ``rho_{k+1} = S_r r_k + S_rho rho_k``.
    N, M : list of ndarray
        Bases ``dx = N_k r + M_k rho`` at each knot.
    n_active, n_static : ndarray of int
    touchdown : ndarray of bool
        Whether a foot lands between knot ``k`` and ``k + 1`` (impact in entry ``k``).
    """

    rate: float
    Phi: list
    Gamma: list
    A_r: list
    A_rho: list
    B: list
    S_r: list
    S_rho: list
    N: list
    M: list
    n_active: np.ndarray
    n_static: np.ndarray
    touchdown: np.ndarray
    info: dict = field(default_factory=dict)
    #: the gait's stance flags per knot, (N, legs): which rows of rho belong to which foot
    contact: np.ndarray | None = None

    @property
    def knots(self) -> int:
        return len(self.A_r)

    def augmented(self, k: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Knot ``k``'s sampled loop with one sample of delay, ``xi = [r; u]``.

        Returns ``F`` (``(n_{k+1}+nu) x (n_k+nu)``), ``G_u`` (the command's input, ``[0; I]``)
        and ``G_rho`` (``[A_rho; 0]``).
        """
        nu = self.B[k].shape[1]
        n1, n0 = self.A_r[k].shape
        F = np.block([[self.A_r[k], self.B[k]], [np.zeros((nu, n0)), np.zeros((nu, nu))]])
        Gu = np.vstack([np.zeros((n1, nu)), np.eye(nu)])
        Gr = np.vstack([self.A_rho[k], np.zeros((nu, self.A_rho[k].shape[1]))])
        return F, Gu, Gr


def linearize_gait(g: Gait, robot=None, *, knots=None, method: str = "analytical",
                   bases: GaitLinearization | None = None) -> GaitLinearization:
    """Linearize a gait at every knot (or at ``knots``, a list of knot indices).

    ``method``: ``"analytical"`` (Pinocchio's derivatives of the KKT dynamics,
    :mod:`hinfwalk.model.derivatives`) or ``"fd"`` (central differences of the chart
    dynamics, step 1e-6).

    ``robot`` is the gait's :class:`~hinfwalk.model.robot.ContactRobot` (rebuilt when not
    given). With ``knots`` given, the entries not asked for are ``None`` (and the bases
    are not aligned across them). ``bases``: a linearization of the same gait whose bases
    ``N_k``, ``M_k`` are used instead of the robot's own (the nominal coordinates, in
    which a perturbed robot's linearization is a realization of the model error: the
    controller knows only the nominal bases).
    """
    from hinfwalk import _progress

    if robot is None:
        robot, _ = gait_robot(g.robot)
    model = robot.model
    N = g.knots
    h = 1.0 / g.rate
    which = range(N) if knots is None else sorted(set(int(k) % N for k in knots))
    need = sorted(set(which) | {(k + 1) % N for k in which})
    given_bases = bases
    bases: dict[int, tuple] = {}
    for k in need:
        rk = knot_robot(robot, g, k)
        if given_bases is not None:
            if given_bases.N[k] is None:
                raise ValueError(f"the given bases have no entry for knot {k}")
            bases[k] = (given_bases.N[k], given_bases.M[k], rk)
            continue
        _, Nk, Mk = _split(rk, g.q[k], g.v[k], int(g.contact[k].sum()))
        bases[k] = (Nk, Mk, rk)
    # smooth bases along a phase: rotate N_k onto N_{k-1} (orthogonal Procrustes)
    prev = None
    for k in need if given_bases is None else ():
        if prev is not None and k == prev + 1 and np.array_equal(g.contact[k], g.contact[prev]):
            Nk = bases[k][0]
            U, _, Vt = np.linalg.svd(Nk.T @ bases[prev][0])
            bases[k] = (Nk @ (U @ Vt), *bases[k][1:])
        prev = k
    nv, nu = robot.nv, robot.nu
    out = {key: [None] * N for key in ("Phi", "Gamma", "A_r", "A_rho", "B", "S_r", "S_rho")}
    td = np.zeros(N, dtype=bool)
    for k in _progress.track(which, desc="linearize gait", total=len(which)):
        k1 = (k + 1) % N
        Nk, Mk, rk = bases[k]
        q_next = g.q_end if k == N - 1 else g.q[k1]
        v_next = g.v_end if k == N - 1 else g.v[k1]
        # the midpoint of the step (Magnus' second-order rule): its chart and state
        q_mid = pin.integrate(model, g.q[k], 0.5 * pin.difference(model, g.q[k], q_next))
        A, Bc = _continuous(rk, q_mid, 0.5 * (g.v[k] + v_next), g.u[k], method)
        E = sla.expm(np.block([[A, Bc], [np.zeros((nu, 2 * nv + nu))]]) * h)
        Phi, Gam = E[: 2 * nv, : 2 * nv], E[: 2 * nv, 2 * nv:]
        T0, T1 = np.eye(2 * nv), np.eye(2 * nv)
        T0[nv:, nv:] = pin.dDifference(model, q_mid, g.q[k], _A1)
        T1[nv:, nv:] = _chart_move(model, q_mid, q_next)
        Phi, Gam = T1 @ Phi @ T0, T1 @ Gam
        if (g.contact[k1] & ~g.contact[k]).any():
            td[k] = True
            Imp = impact_matrix(bases[k1][2], g.q[k1], g.v[k1])
            Phi, Gam = Imp @ Phi, Imp @ Gam
        N1, M1, r1 = bases[k1]
        m1 = M1.shape[1]
        Pos = np.zeros((m1, 2 * nv))  # dh = J dq: the new knot's stance feet position errors
        if m1:
            Pos[:, nv:] = r1.constraint_jacobian(g.q[k1])
        out["Phi"][k], out["Gamma"][k] = Phi, Gam
        out["A_r"][k] = N1.T @ Phi @ Nk
        out["A_rho"][k] = N1.T @ Phi @ Mk
        out["B"][k] = N1.T @ Gam
        out["S_r"][k] = Pos @ Phi @ Nk
        out["S_rho"][k] = Pos @ Phi @ Mk
    return GaitLinearization(
        rate=g.rate,
        **out,
        N=[bases[k][0] if k in bases else None for k in range(N)],
        M=[bases[k][1] if k in bases else None for k in range(N)],
        n_active=np.array([bases[k][0].shape[1] if k in bases else -1 for k in range(N)]),
        n_static=np.array([bases[k][1].shape[1] if k in bases else -1 for k in range(N)]),
        touchdown=td,
        contact=g.contact.copy(),
        info={"method": f"{method} derivatives of the KKT dynamics at the step's midpoint in "
                        "its chart, exact ZOH, linearized plastic impact at touchdown"},
    )
