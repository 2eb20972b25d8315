"""Statics and the projected linearization of Section 3 of the paper.

State ``x = [v; dq]`` where ``dq = difference(q0, q)`` lives in the tangent space
(for the planar robot simply ``q - q0``; for a free-flyer base Pinocchio's Lie-group
difference, so that the quaternion adds no spurious direction). The nonlinear
constrained dynamics ``x' = f(x, u) = [qdd(q, v, u); v]`` come from the KKT system of
:meth:`ContactRobot.constrained_dynamics`.

``A = df/dx`` and ``B_x = df/du`` at ``(x0, u0)`` are central differences; their
error is measured by Richardson's comparison of the steps ``h`` and ``2h`` and kept
in the model's parameters. (Pinocchio's analytic constrained-dynamics derivatives
would serve too; central differences of our own KKT solve keep the linearization
on exactly the equations the simulation integrates, and the measured error, ~1e-9,
is far below anything the designs see.)

The constraint matrix ``G = [[0, J], [J, d(J v)/dq]]`` maps ``x - x0`` to the
first-order violation of ``[h(q); J v]``. ``N`` spans its null space, ``N_perp`` its
row space, both orthonormal, and ``x - x0 = N r + N_perp rho``. At a static
equilibrium ``d(J v)/dq = 0`` and both bases are block diagonal,
``N = diag(Z, Z)``, ``N_perp = diag(W, W)`` with ``Z`` an orthonormal basis of
``null(J)`` and ``W`` one of ``range(J^T)``: the first half of ``r`` are velocities,
the second half positions, and likewise for ``rho``.
"""

from __future__ import annotations

import numpy as np
import scipy.linalg as sla

from hinfwalk.errors import RobotError
from hinfwalk.model.contact_robot import ContactRobot
from hinfwalk.model.linear import ConstrainedLinearModel, Uncertainty

__all__ = [
    "Statics",
    "solve_statics",
    "tangent_dynamics",
    "linearize",
    "constraint_bases",
    "linear_model_from_robot",
    "static_state_from_contact_offset",
]


class Statics:
    """Torques and contact forces that hold a pose.

    Attributes
    ----------
    u0 : ndarray, shape (nu,)
        Joint torques.
    lam : ndarray, shape (n_constraints,)
        Contact multipliers (``J^T lam`` is the generalized contact force on the robot).
    forces : list of ndarray, shape (6,)
        Per contact ``[force; torque]`` on the robot, world axes.
    residual : float
        ``||g(q0) - S u0 - J^T lam||``.
    rule : str
        The rule that picked one solution of the underdetermined statics.
    """

    def __init__(self, u0, lam, forces, residual, rule):
        self.u0, self.lam, self.forces, self.residual, self.rule = u0, lam, forces, residual, rule

    def to_dict(self) -> dict:
        return {
            "u0": self.u0.tolist(),
            "lambda": self.lam.tolist(),
            "contact_forces": [f.tolist() for f in self.forces],
            "residual": float(self.residual),
            "rule": self.rule,
        }


def solve_statics(robot: ContactRobot, q0: np.ndarray) -> Statics:
    """Torques ``u0`` and contact forces that hold ``q0`` at rest.

    At rest ``g(q0) = S u0 + J^T lam``. The unactuated (base) rows fix ``lam``
    up to the internal forces (``J_b^T lam = g_b``); among those solutions the
    rule **least-norm torque** picks the one that minimizes ``||u0||``, with
    ``u0 = g_a - J_a^T lam``.

    Raises
    ------
    RobotError
        If the contacts cannot hold the base (``J_b^T lam = g_b`` has no solution).
    """
    g = robot.gravity(q0)
    J = robot.constraint_jacobian(q0)
    act = robot.actuated
    Jb, Ja = J[:, ~act], J[:, act]
    gb, ga = g[~act], g[act]
    lam_p, *_ = np.linalg.lstsq(Jb.T, gb, rcond=None)
    base_res = np.linalg.norm(Jb.T @ lam_p - gb)
    if base_res > 1e-8 * max(1.0, np.linalg.norm(g)):
        raise RobotError(
            f"the contacts cannot hold the base in this pose (residual {base_res:.3g} N): "
            "add contacts or change the pose"
        )
    Z = sla.null_space(Jb.T)
    if Z.shape[1]:
        c, *_ = np.linalg.lstsq(Ja.T @ Z, ga - Ja.T @ lam_p, rcond=None)
        lam = lam_p + Z @ c
    else:
        lam = lam_p
    u0 = ga - Ja.T @ lam
    residual = float(np.linalg.norm(g - robot.S @ u0 - J.T @ lam))
    return Statics(u0, lam, robot.contact_forces(lam), residual, "least-norm torque")


def tangent_dynamics(
    robot: ContactRobot, q0: np.ndarray, x: np.ndarray, u: np.ndarray
) -> np.ndarray:
    """``f(x, u) = [qdd; v]`` with ``x = [v; dq]`` in the tangent space at ``q0``."""
    nv = robot.nv
    v, dq = x[:nv], x[nv:]
    q = robot.integrate(q0, dq)
    qdd, _ = robot.constrained_dynamics(q, v, u)
    return np.concatenate([qdd, v])


def _jac_central(fun, x0: np.ndarray, h: float) -> np.ndarray:
    cols = []
    for i in range(x0.size):
        e = np.zeros_like(x0)
        e[i] = h
        cols.append((fun(x0 + e) - fun(x0 - e)) / (2 * h))
    return np.array(cols).T


def linearize(
    robot: ContactRobot, q0: np.ndarray, u0: np.ndarray, *, step: float = 1e-5
) -> tuple[np.ndarray, np.ndarray, float]:
    """``A = df/dx`` (2nv x 2nv) and ``B_x = df/du`` (2nv x nu) by central differences.

    Returns
    -------
    A, Bx : ndarray
    error : float
        Richardson estimate of the largest absolute error of an entry,
        ``max |D_h - D_2h| / 3``.
    """
    x0 = np.zeros(2 * robot.nv)
    u0 = np.asarray(u0, dtype=float)

    def fx(x):
        return tangent_dynamics(robot, q0, x, u0)

    def fu(u):
        return tangent_dynamics(robot, q0, x0, u)

    A, A2 = _jac_central(fx, x0, step), _jac_central(fx, x0, 2 * step)
    Bx, Bx2 = _jac_central(fu, u0, step), _jac_central(fu, u0, 2 * step)
    err = max(np.abs(A - A2).max(), np.abs(Bx - Bx2).max()) / 3.0
    return A, Bx, float(err)


def constraint_bases(robot: ContactRobot, q0: np.ndarray, v0: np.ndarray | None = None):
    """``G``, ``N`` and ``N_perp`` at ``(q0, v0)`` (``v0 = 0`` at an equilibrium).

    Raises
    ------
    RobotError
        If the constraints are not independent (``J`` rank deficient).
    """
    nv = robot.nv
    v0 = np.zeros(nv) if v0 is None else v0
    J = robot.constraint_jacobian(q0)
    k = J.shape[0]
    if np.linalg.matrix_rank(J) < k:
        raise RobotError(
            f"the {k} contact constraints are not independent (rank {np.linalg.matrix_rank(J)}); "
            "remove redundant contacts or use point instead of flat feet"
        )
    # d(J(q) v0)/dq by central differences in the tangent space
    h = 1e-6
    Jv_q = np.array(
        [
            (
                robot.constraint_jacobian(robot.integrate(q0, h * e)) @ v0
                - robot.constraint_jacobian(robot.integrate(q0, -h * e)) @ v0
            )
            / (2 * h)
            for e in np.eye(nv)
        ]
    ).T
    G = np.block([[np.zeros((k, nv)), J], [J, Jv_q]])
    if np.abs(Jv_q).max() == 0.0:
        Z = sla.null_space(J)
        W = sla.orth(J.T)
        N = sla.block_diag(Z, Z)
        N_perp = sla.block_diag(W, W)
    else:
        N = sla.null_space(G)
        N_perp = sla.orth(G.T)
    return G, N, N_perp


def linear_model_from_robot(
    robot: ContactRobot,
    q0: np.ndarray,
    *,
    uncertainty: Uncertainty | None = None,
    pose: dict | None = None,
    extra_parameters: dict | None = None,
) -> ConstrainedLinearModel:
    """Statics, linearization and projection (9): the robot's :class:`ConstrainedLinearModel`."""
    st = solve_statics(robot, q0)
    A, Bx, err = linearize(robot, q0, st.u0)
    G, N, N_perp = constraint_bases(robot, q0)
    A_r = N.T @ A @ N
    B = N.T @ Bx
    A_rho = N.T @ A @ N_perp
    n = A_r.shape[0]
    x0 = np.concatenate([np.zeros(robot.nv), q0])
    params = {
        **robot.parameters,
        "n_dof": robot.nv,
        "n_constraints": robot.n_constraints,
        "contacts": [
            {"frame": c.frame, "kind": c.kind, "rows": list(c.rows), "target": c.target.tolist()}
            for c in robot.contacts
        ],
        "statics": st.to_dict(),
        "linearization": {
            "method": "central differences of the KKT dynamics, step 1e-5",
            "error_estimate": err,
            "state": "x = [v; dq], dq = pinocchio.difference(q0, q)",
        },
        **(extra_parameters or {}),
    }
    return ConstrainedLinearModel(
        name=robot.name,
        A_r=A_r,
        B=B,
        A_rho=A_rho,
        C=np.eye(n),
        uncertainty=uncertainty,
        N=N,
        N_perp=N_perp,
        x0=x0,
        u0=st.u0,
        parameters=params,
        pose=pose,
        extra={
            "A_full": A.tolist(),
            "B_full": Bx.tolist(),
            "G": G.tolist(),
            "contact_jacobian": robot.constraint_jacobian(q0).tolist(),
        },
    )


def static_state_from_contact_offset(
    model: ConstrainedLinearModel, offset: np.ndarray
) -> np.ndarray:
    """Static state ``rho`` of a robot whose real contacts sit at ``offset`` from the modelled ones.

    ``offset`` stacks the constrained rows of the contact displacement (for the flat
    quadruped ``[dx_front, dz_front, dx_rear, dz_rear]``). The robot then rests at a
    configuration with ``J dq = offset``; the least-norm ``dq = J^+ offset`` (the rest of
    ``dq`` is an active state) gives ``rho = N_perp^T [0; dq]``.
    """
    if "contact_jacobian" not in model.extra or model.N_perp is None:
        raise RobotError(
            "this model has no contact Jacobian / N_perp (a minimal model.json): "
            "give rho directly instead of a contact offset"
        )
    J = np.asarray(model.extra["contact_jacobian"], dtype=float)
    offset = np.asarray(offset, dtype=float).ravel()
    if offset.shape != (J.shape[0],):
        raise RobotError(f"contact offset must have {J.shape[0]} entries; got {offset.shape}")
    dq = np.linalg.pinv(J) @ offset
    dx = np.concatenate([np.zeros(J.shape[1]), dq])
    return model.N_perp.T @ dx
