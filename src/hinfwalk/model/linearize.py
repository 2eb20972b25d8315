"""Statics and the projected linearization of Section 3 of the paper.

State ``x = [v; dq]`` where ``dq = difference(q0, q)`` lives in the tangent space
(for the planar robot simply ``q - q0``; for a free-flyer base Pinocchio's Lie-group
difference, so that the quaternion adds no spurious direction). The nonlinear
constrained dynamics ``x' = f(x, u) = [qdd(q, v, u); v]`` come from the KKT system of
:meth:`ContactRobot.constrained_dynamics`.

``A = df/dx`` and ``B_x = df/du`` at ``(x0, u0)``, ``x0 = [v0; 0]``, come one of two ways
(``method``):

* ``"analytical"`` (the default): implicit differentiation of that same KKT system
  with Pinocchio's analytical derivatives
  (:func:`hinfwalk.model.derivatives.constrained_dynamics_derivatives`); its error is
  rounding, estimated as ``eps cond(KKT) max |entry|``;
* ``"fd"``: central differences of the KKT solve at the steps ``h`` and ``2h``, with
  Richardson's estimate ``max |D_h - D_2h| / 3`` of the error (the cross-check, and the
  route for robots the analytical one does not cover).

:func:`linearization` switches the default for a block of code (e.g. the URDF robots'
uncertainty sampling, which calls :func:`linearize` without a method).

The constraint matrix ``G = [[0, J], [J, d(J v)/dq]]`` maps ``x - x0`` to the
first-order violation of ``[h(q); J v]``. ``N`` spans its null space, ``N_perp`` its
row space, both orthonormal, and ``x - x0 = N r + N_perp rho``. At a static
equilibrium ``d(J v)/dq = 0`` and both bases are block diagonal,
``N = diag(Z, Z)``, ``N_perp = diag(W, W)`` with ``Z`` an orthonormal basis of
``null(J)`` and ``W`` one of ``range(J^T)``: the first half of ``r`` are velocities,
the second half positions, and likewise for ``rho``.
"""

from __future__ import annotations

import contextlib
import contextvars
from collections.abc import Iterator

import numpy as np
import scipy.linalg as sla

from hinfwalk.errors import InputError, RobotError
from hinfwalk.model.contact_robot import ContactRobot
from hinfwalk.model.derivatives import constrained_dynamics_derivatives, contact_rate_derivatives
from hinfwalk.model.linear import ConstrainedLinearModel, Uncertainty

__all__ = [
    "Statics",
    "solve_statics",
    "tangent_dynamics",
    "linearize",
    "LINEARIZATIONS",
    "linearization",
    "default_linearization",
    "constraint_bases",
    "linear_model_from_robot",
    "static_state_from_contact_offset",
]


def _null_space(a: np.ndarray) -> np.ndarray:
    """Orthonormal basis of ``null(a)`` (:func:`scipy.linalg.null_space`'s rule, numpy's SVD)."""
    _, s, vh = np.linalg.svd(a, full_matrices=True)
    tol = np.finfo(float).eps * max(a.shape) * (s[0] if s.size else 0.0)
    return vh[int(np.sum(s > tol)) :].T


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
    Z = _null_space(Jb.T)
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


#: The linearization methods: Pinocchio's analytical derivatives, central differences.
LINEARIZATIONS = ("analytical", "fd")
_METHOD: contextvars.ContextVar[str] = contextvars.ContextVar(
    "hinfwalk_linearization", default="analytical"
)
_DESCRIPTION = {
    "analytical": "implicit differentiation of the KKT dynamics with Pinocchio's analytical "
    "derivatives (RNEA, point and frame acceleration derivatives)",
    "fd": "central differences of the KKT dynamics, step {step:g}",
}
_ERROR_KIND = {
    "analytical": "rounding: eps * cond(KKT) * max |entry|",
    "fd": "Richardson: max |D_h - D_2h| / 3",
}


def _check_method(method: str | None) -> str:
    method = _METHOD.get() if method is None else method
    if method not in LINEARIZATIONS:
        raise InputError(
            f"linearization must be one of {', '.join(LINEARIZATIONS)}; got {method!r}"
        )
    return method


def default_linearization() -> str:
    """The method :func:`linearize` uses when none is given (``"analytical"`` unless set)."""
    return _METHOD.get()


@contextlib.contextmanager
def linearization(method: str) -> Iterator[str]:
    """Make ``method`` (one of :data:`LINEARIZATIONS`) the default inside a ``with`` block.

    Every model built inside, including the uncertainty samples of the URDF robots,
    is linearized by ``method`` (the model caches of
    :func:`~hinfwalk.model.flat_quadruped.flat_quadruped_model` and
    :func:`~hinfwalk.model.robots.builtin_model` keep the methods apart).
    """
    token = _METHOD.set(_check_method(method))
    try:
        yield method
    finally:
        _METHOD.reset(token)


def linearize(
    robot: ContactRobot,
    q0: np.ndarray,
    u0: np.ndarray,
    *,
    v0: np.ndarray | None = None,
    step: float = 1e-5,
    method: str | None = None,
) -> tuple[np.ndarray, np.ndarray, float]:
    """``A = df/dx`` (2nv x 2nv) and ``B_x = df/du`` (2nv x nu) at ``x0 = [v0; 0]``, ``u0``.

    Parameters
    ----------
    robot : ContactRobot
    q0 : ndarray, shape (nq,)
        Configuration (``dq = 0``).
    u0 : ndarray, shape (nu,)
        Joint torques.
    v0 : ndarray, shape (nv,), optional
        Velocity (default 0: a pose at rest).
    step : float
        Central-difference step of ``method="fd"``.
    method : {"analytical", "fd"}, optional
        Default: :func:`default_linearization` (``"analytical"``).

    Returns
    -------
    A, Bx : ndarray
    error : float
        ``"fd"``: Richardson estimate of the largest absolute error of an entry,
        ``max |D_h - D_2h| / 3``; ``"analytical"``: the rounding estimate
        ``eps cond(KKT) max |entry|``.
    """
    method = _check_method(method)
    nv = robot.nv
    v0 = np.zeros(nv) if v0 is None else np.asarray(v0, dtype=float)
    u0 = np.asarray(u0, dtype=float)
    if v0.shape != (nv,) or u0.shape != (robot.nu,):
        raise InputError(
            f"linearize: v0 needs {nv} entries and u0 {robot.nu}; got {v0.size} and {u0.size}"
        )
    if method == "analytical":
        d = constrained_dynamics_derivatives(robot, q0, v0, u0)
        A = np.zeros((2 * nv, 2 * nv))
        A[:nv, :nv] = d.dqdd_dv
        A[:nv, nv:] = d.dqdd_dq  # q = q0 (+) dq: d q / d dq = I at dq = 0
        A[nv:, :nv] = np.eye(nv)
        Bx = np.zeros((2 * nv, robot.nu))
        Bx[:nv] = d.dqdd_dtau
        return A, Bx, d.rounding_estimate()
    x0 = np.concatenate([v0, np.zeros(nv)])

    def fx(x):
        return tangent_dynamics(robot, q0, x, u0)

    def fu(u):
        return tangent_dynamics(robot, q0, x0, u)

    A, A2 = _jac_central(fx, x0, step), _jac_central(fx, x0, 2 * step)
    Bx, Bx2 = _jac_central(fu, u0, step), _jac_central(fu, u0, 2 * step)
    err = max(np.abs(A - A2).max(), np.abs(Bx - Bx2).max()) / 3.0
    return A, Bx, float(err)


def constraint_bases(
    robot: ContactRobot,
    q0: np.ndarray,
    v0: np.ndarray | None = None,
    *,
    method: str | None = None,
):
    """``G``, ``N`` and ``N_perp`` at ``(q0, v0)`` (``v0 = 0`` at an equilibrium).

    ``d(J v0)/dq`` is 0 at rest; with a velocity it comes from Pinocchio's velocity
    derivatives (``method="analytical"``) or central differences (``"fd"``).

    Raises
    ------
    RobotError
        If the constraints are not independent (``J`` rank deficient).
    """
    method = _check_method(method)
    nv = robot.nv
    v0 = np.zeros(nv) if v0 is None else np.asarray(v0, dtype=float)
    J = robot.constraint_jacobian(q0)
    k = J.shape[0]
    rank = np.linalg.matrix_rank(J)
    if rank < k:
        raise RobotError(
            f"the {k} contact constraints are not independent (rank {rank}); "
            "remove redundant contacts or use point instead of flat feet"
        )
    if not v0.any():
        Jv_q = np.zeros((k, nv))
    elif method == "analytical":
        Jv_q = contact_rate_derivatives(robot, q0, v0, np.zeros(nv))[0]
    else:  # d(J(q) v0)/dq by central differences in the tangent space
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
    if np.abs(Jv_q).max(initial=0.0) == 0.0:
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
    linearization: str | None = None,
) -> ConstrainedLinearModel:
    """Statics, linearization and projection (9): the robot's :class:`ConstrainedLinearModel`.

    ``linearization`` is the method of :func:`linearize` (default
    :func:`default_linearization`); ``parameters.linearization`` records it with its
    error estimate.
    """
    method = _check_method(linearization)
    st = solve_statics(robot, q0)
    step = 1e-5
    A, Bx, err = linearize(robot, q0, st.u0, step=step, method=method)
    G, N, N_perp = constraint_bases(robot, q0, method=method)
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
            "method": _DESCRIPTION[method].format(step=step),
            "kind": method,
            "error_estimate": err,
            "error_kind": _ERROR_KIND[method],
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
