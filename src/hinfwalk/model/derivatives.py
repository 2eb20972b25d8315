"""Analytical derivatives of the contact KKT dynamics, from Pinocchio's derivative routines.

:meth:`hinfwalk.model.contact_robot.ContactRobot.constrained_dynamics` solves, for ``qdd``
and ``lam``, the residual equations::

    R_dyn = ID(q, v, qdd) - J(q)^T lam - S tau - external = 0     (ID = H qdd + V v + g)
    R_con = a_c(q, v, qdd) [+ kd J v + kp h(q)]            = 0     (a_c = J qdd + Jdot v)

where ``a_c`` stacks the constrained rows of each contact frame's *classical*
acceleration (LOCAL_WORLD_ALIGNED: linear rows are the contact point's acceleration
in world axes, angular rows the frame's angular acceleration) and ``lam`` the
contact wrench, constant in world axes, applied at the frame origin. Differentiating
at the solution (implicit function theorem)::

    [ H  -J^T ] [ d qdd ]      [ dR_dyn/d(q, v, tau) ]
    [ J   0   ] [ d lam ]  = - [ dR_con/d(q, v, tau) ]

with the same KKT matrix as the dynamics. Derivatives with respect to ``q`` are in
the tangent space (``q (+) dq``, Pinocchio's ``integrate``), as Pinocchio defines them.
Which routine gives which term:

* ``dID/dq``, ``dID/dv`` and the part of ``d(J^T lam)/dq`` that moves with the body:
  ``computeRNEADerivatives`` at ``(q, v, qdd)`` with the contact wrenches passed as
  external forces (``fext``, expressed in the joint frames, hence *fixed in the body*);
* the rest of ``d(J^T lam)/dq`` (``lam`` is fixed in world axes, not in the body):
  ``J_f^T [[f_F]x; [t_F]x] J_f,ang`` with the frame's LOCAL Jacobian ``J_f``
  (``getFrameJacobian``) and the wrench ``(f_F, t_F)`` in frame axes;
* the linear rows of ``da_c/dq``, ``da_c/dv`` (and ``d(J v)/dq``):
  ``getPointClassicAccelerationDerivatives`` (LOCAL_WORLD_ALIGNED), after
  ``computeForwardKinematicsDerivatives(q, v, qdd)``;
* the angular rows: ``getFrameAccelerationDerivatives`` in the LOCAL frame, rotated
  to world axes with the rotation's own derivative (``R (dX_L/dq - [x_L]x J_f,ang)``).
  (The LOCAL_WORLD_ALIGNED output of that routine is not the derivative of the
  LOCAL_WORLD_ALIGNED quantity when the frame rotates, so it is not used.)

``computeConstraintDynamicsDerivatives`` differentiates Pinocchio's own
``constraintDynamics``; it is not used here because it knows only full 3-D and 6-D
contacts (a planar robot fixes 2 or 3 rows) and its own constraint definitions,
while this module differentiates exactly the equations the simulation integrates.
The tests compare the two where both apply.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin
import scipy.linalg.lapack as sla_lapack

from hinfwalk.model.contact_robot import ContactRobot

__all__ = [
    "KKTDerivatives",
    "contact_rate_derivatives",
    "contact_layout",
    "contact_wrench_terms",
    "constrained_dynamics_derivatives",
]

_LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
_LOCAL = pin.ReferenceFrame.LOCAL


@dataclass(frozen=True)
class KKTDerivatives:
    """The solution of the KKT dynamics at one ``(q, v, tau)`` and its derivatives.

    Attributes
    ----------
    qdd, lam : ndarray
        Accelerations (nv) and contact multipliers (n_constraints).
    dqdd_dq, dqdd_dv : ndarray, shape (nv, nv)
    dqdd_dtau : ndarray, shape (nv, nu)
    dlam_dq, dlam_dv : ndarray, shape (n_constraints, nv)
    dlam_dtau : ndarray, shape (n_constraints, nu)
    kkt : ndarray
        The KKT matrix ``[[H, -J^T], [J, 0]]``.
    kkt_rcond : float
        LAPACK's estimate of its reciprocal 1-norm condition number.
    """

    qdd: np.ndarray
    lam: np.ndarray
    dqdd_dq: np.ndarray
    dqdd_dv: np.ndarray
    dqdd_dtau: np.ndarray
    dlam_dq: np.ndarray
    dlam_dv: np.ndarray
    dlam_dtau: np.ndarray
    kkt: np.ndarray
    kkt_rcond: float

    def rounding_estimate(self) -> float:
        """``eps * cond_1(KKT) * max |d qdd|``: the size of the rounding error of an entry."""
        big = max(np.abs(self.dqdd_dq).max(), np.abs(self.dqdd_dv).max(),
                  np.abs(self.dqdd_dtau).max(initial=0.0))
        return float(np.finfo(float).eps * big / max(self.kkt_rcond, 1e-300))


def _workspace(robot: ContactRobot):
    """A ``pinocchio.Data`` of ``robot.model`` kept with the robot for these routines
    (``robot.data`` is left as the robot's own methods use it)."""
    data = getattr(robot, "_derivatives_data", None)
    if data is None or getattr(robot, "_derivatives_model", None) is not robot.model:
        data = robot.model.createData()
        robot._derivatives_data, robot._derivatives_model = data, robot.model
    return data


def _frame_rows(c) -> tuple[list[int], list[int]]:
    return [r for r in c.rows if r < 3], [r - 3 for r in c.rows if r >= 3]


@dataclass(frozen=True)
class _ContactRows:
    """What the derivative routines need of one contact, worked out once per robot."""

    fid: int  # its frame
    rows: list[int]  # the fixed rows of [linear; angular]
    span: slice  # its rows among the constraints
    lin: list[int]  # the linear rows (0..2)
    ang: list[int]  # the angular rows (0..2)
    flat: bool


def contact_layout(robot: ContactRobot) -> list[_ContactRows]:
    """The contacts' frames and rows as :func:`contact_rate_derivatives` and
    :func:`contact_wrench_terms` use them (robots of one structure share one layout)."""
    out, i = [], 0
    for c, fid in zip(robot.contacts, robot.frame_ids, strict=True):
        lin, ang = _frame_rows(c)
        k = len(c.rows)
        out.append(_ContactRows(fid, list(c.rows), slice(i, i + k), lin, ang, c.kind == "flat"))
        i += k
    return out


def contact_rate_derivatives(
    robot: ContactRobot, q: np.ndarray, v: np.ndarray, a: np.ndarray, data=None, *,
    layout: list[_ContactRows] | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Derivatives of the constrained rows of the contacts' velocity and classical acceleration.

    Parameters
    ----------
    robot : ContactRobot
    q, v, a : ndarray
        Configuration, velocity and acceleration.
    data : pinocchio.Data, optional
        Work space (a fresh one by default; ``robot.data`` is not touched).
    layout : list, optional
        :func:`contact_layout` of ``robot`` (computed when not given).

    Returns
    -------
    dJv_dq : ndarray, shape (n_constraints, nv)
        ``d(J(q) v)/dq`` (tangent space), ``v`` fixed.
    dac_dq, dac_dv : ndarray, shape (n_constraints, nv)
        Derivatives of ``a_c = J qdd + Jdot v`` (the rows ``constraint_drift`` and
        ``constraint_jacobian`` give), ``a`` fixed.
    """
    model = robot.model
    nv = model.nv
    data = model.createData() if data is None else data
    layout = contact_layout(robot) if layout is None else layout
    pin.computeForwardKinematicsDerivatives(model, data, q, v, a)
    if any(c.ang for c in layout):
        pin.updateFramePlacements(model, data)
    k = robot.n_constraints
    out_v, out_q, out_dv = np.zeros((k, nv)), np.zeros((k, nv)), np.zeros((k, nv))
    frames = model.frames
    for c in layout:
        fr = frames[c.fid]
        if not c.ang:  # a point contact: the point's derivatives, its rows in order
            vpq, apq, apv, _ = pin.getPointClassicAccelerationDerivatives(
                model, data, fr.parentJoint, fr.placement, _LWA
            )
            out_v[c.span], out_q[c.span], out_dv[c.span] = vpq[c.lin], apq[c.lin], apv[c.lin]
            continue
        vq = np.zeros((6, nv))
        aq = np.zeros((6, nv))
        av = np.zeros((6, nv))
        if c.lin:
            vpq, apq, apv, _ = pin.getPointClassicAccelerationDerivatives(
                model, data, fr.parentJoint, fr.placement, _LWA
            )
            vq[:3], aq[:3], av[:3] = vpq, apq, apv
        lvq, laq, lav, JL = pin.getFrameAccelerationDerivatives(model, data, c.fid, _LOCAL)
        R = data.oMf[c.fid].rotation
        Jw = JL[3:]
        w_loc = Jw @ v
        alpha_loc = pin.getFrameAcceleration(model, data, c.fid, _LOCAL).angular
        vq[3:] = R @ (lvq[3:] - pin.skew(w_loc) @ Jw)
        aq[3:] = R @ (laq[3:] - pin.skew(alpha_loc) @ Jw)
        av[3:] = R @ lav[3:]
        out_v[c.span], out_q[c.span], out_dv[c.span] = vq[c.rows], aq[c.rows], av[c.rows]
    return out_v, out_q, out_dv


def contact_wrench_terms(
    robot: ContactRobot, data, lam: np.ndarray, *, layout: list[_ContactRows] | None = None
) -> tuple[list, np.ndarray]:
    """The contact wrenches as Pinocchio external forces, and their world-axes correction.

    Parameters
    ----------
    robot : ContactRobot
    data : pinocchio.Data
        Holds the joint Jacobians and frame placements of the configuration
        (:meth:`ContactRobot.constraint_jacobian` leaves them in ``robot.data``).
    lam : ndarray, shape (n_constraints,)
        Contact multipliers (world axes, at the frame origins).
    layout : list, optional
        :func:`contact_layout` of ``robot`` (computed when not given).

    Returns
    -------
    fext : list of pinocchio.Force
        Per joint, the wrenches in the joint frames (what ``computeRNEADerivatives``
        takes: forces *fixed in the body*).
    corr : ndarray, shape (nv, nv)
        ``sum J_f^T [[f_F]x; [t_F]x] J_f,ang``: the part of ``d(J^T lam)/dq`` that comes
        from ``lam`` being held in world axes (subtracted from ``dID/dq``).
    """
    model = robot.model
    layout = contact_layout(robot) if layout is None else layout
    fext = [pin.Force.Zero() for _ in range(model.njoints)]
    corr = np.zeros((model.nv, model.nv))
    frames = model.frames
    for c in layout:
        w = np.zeros(6)
        w[c.rows] = lam[c.span]
        fr = frames[c.fid]
        Rt = data.oMf[c.fid].rotation.T
        f_loc, t_loc = Rt @ w[:3], Rt @ w[3:]
        fext[fr.parentJoint] += fr.placement.act(pin.Force(f_loc, t_loc))
        JL = pin.getFrameJacobian(model, data, c.fid, _LOCAL)
        Jw = JL[3:]
        corr += JL[:3].T @ (pin.skew(f_loc) @ Jw)
        if c.flat:
            corr += Jw.T @ (pin.skew(t_loc) @ Jw)
    return fext, corr


def _residual_h_jacobian(robot: ContactRobot, q: np.ndarray, J: np.ndarray, data) -> np.ndarray:
    """``dh/dq`` of :meth:`ContactRobot.constraint_residual` (linear rows: ``J``)."""
    model = robot.model
    pin.framesForwardKinematics(model, data, q)
    pin.computeJointJacobians(model, data, q)
    out, i = [], 0
    for c, fid in zip(robot.contacts, robot.frame_ids, strict=True):
        k = len(c.rows)
        blk = J[i : i + k].copy()
        lin, ang = _frame_rows(c)
        if ang:
            R = data.oMf[fid].rotation
            Jw = pin.getFrameJacobian(model, data, fid, _LOCAL)[3:]
            Dlog = pin.Jlog3(c.target_rotation.T @ R) @ Jw
            blk[len(lin) :] = Dlog[ang]
        out.append(blk)
        i += k
    return np.vstack(out) if out else np.zeros((0, model.nv))


def constrained_dynamics_derivatives(
    robot: ContactRobot,
    q: np.ndarray,
    v: np.ndarray,
    tau: np.ndarray,
    *,
    baumgarte: tuple[float, float] | None = None,
    external: np.ndarray | None = None,
) -> KKTDerivatives:
    """``qdd``, ``lam`` of :meth:`ContactRobot.constrained_dynamics` and their derivatives.

    Same arguments as ``constrained_dynamics`` (``external`` is a constant force: it
    moves the point, not the derivative formulas). See the module docstring for the
    equations and the Pinocchio routine behind each term.
    """
    model = robot.model
    nv, nu = robot.nv, robot.nu
    q = np.asarray(q, dtype=float)
    v = np.asarray(v, dtype=float)
    tau = np.asarray(tau, dtype=float)
    qdd, lam = robot.constrained_dynamics(q, v, tau, baumgarte=baumgarte, external=external)
    H = robot.mass_matrix(q)
    J = robot.constraint_jacobian(q)  # also leaves the frame placements in robot.data
    k = J.shape[0]
    data = _workspace(robot)

    fext, corr = contact_wrench_terms(robot, robot.data, lam)
    dtau_dq, dtau_dv, _ = pin.computeRNEADerivatives(model, data, q, v, qdd, fext)

    dJv_dq, dac_dq, dac_dv = contact_rate_derivatives(robot, q, v, qdd, data)
    kkt = np.zeros((nv + k, nv + k))
    kkt[:nv, :nv] = H
    kkt[:nv, nv:] = -J.T
    kkt[nv:, :nv] = J
    rhs = np.zeros((nv + k, 2 * nv + nu))
    rhs[:nv, :nv] = dtau_dq - corr  # the wrench is held in world axes, not in the body
    rhs[:nv, nv : 2 * nv] = dtau_dv
    rhs[:nv, 2 * nv :] = -robot.S
    rhs[nv:, :nv] = dac_dq
    rhs[nv:, nv : 2 * nv] = dac_dv
    if baumgarte is not None:
        kp, kd = baumgarte
        rhs[nv:, :nv] += kd * dJv_dq + kp * _residual_h_jacobian(robot, q, J, data)
        rhs[nv:, nv : 2 * nv] += kd * J
    sol = -np.linalg.solve(kkt, rhs)
    lu, _, _ = sla_lapack.dgetrf(kkt)
    rcond, _ = sla_lapack.dgecon(lu, np.abs(kkt).sum(axis=0).max(), "1")
    return KKTDerivatives(
        qdd=qdd,
        lam=lam,
        dqdd_dq=sol[:nv, :nv],
        dqdd_dv=sol[:nv, nv : 2 * nv],
        dqdd_dtau=sol[:nv, 2 * nv :],
        dlam_dq=sol[nv:, :nv],
        dlam_dv=sol[nv:, nv : 2 * nv],
        dlam_dtau=sol[nv:, 2 * nv :],
        kkt=kkt,
        kkt_rcond=float(rcond),
    )
