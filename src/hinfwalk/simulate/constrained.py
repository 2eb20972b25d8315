"""Constrained dynamics of the robot on its contacts, and the projection onto them.

:class:`KKTDynamics` solves the KKT system of Section 3 (the equations of
:meth:`~hinfwalk.model.contact_robot.ContactRobot.constrained_dynamics`) with Baumgarte
stabilization, ``J qdd + Jdot v = -kd J v - kp h``; :func:`project_state` brings a
state back onto the constraint manifold ``h(q) = 0, J(q) v = 0`` (Gauss-Newton on the
positions, ``q <- q - J^+ h(q)`` until ``||h||_inf < 1e-13``, at most 6 iterations,
then ``v <- v - J^+ J v``); :func:`consistent_state` places a robot on its contacts
from a guess, and :func:`scenario_start` is the state a robot engine's run starts from.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
from scipy.linalg.lapack import dgesv

from hinfwalk.errors import InputError, RobotError
from hinfwalk.model.contact_robot import ContactRobot
from hinfwalk.model.rebuild import true_robot

__all__ = ["KKTDynamics", "project_state", "consistent_state", "scenario_start"]

_LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED


class KKTDynamics:
    """The KKT dynamics of :meth:`ContactRobot.constrained_dynamics` with preallocated
    buffers and one kinematics pass (the same equations with fewer allocations; its timing
    is in ``docs/simulation.md``; ``tests/test_nonlinear.py`` checks it against the robot's
    own method).

    Point contacts constrain rows of the frame's linear velocity, flat feet also of its
    angular velocity (LOCAL_WORLD_ALIGNED); the Baumgarte and projection residual of a
    flat foot's orientation is the world-frame rotation vector
    ``log3(R R_target^T)``, whose derivative is the angular velocity the Jacobian's
    angular rows give (to first order).

    The right-hand side of the constraint rows is formed once for all contacts
    (elementwise, so the same floating-point operations as contact by contact), and each
    contact's ``J_f v`` is its own product, as before: the values are equal bit for bit
    to :meth:`dynamics_reference` (the per-contact route), which
    ``tests/test_engine_routes.py`` checks."""

    def __init__(self, robot: ContactRobot) -> None:
        self.robot = robot
        self.model = robot.model
        self.data = robot.model.createData()
        self.fids = list(robot.frame_ids)
        self.rows = [np.asarray(c.rows, dtype=np.intp) for c in robot.contacts]
        self.targets = [np.asarray(c.target, dtype=float) for c in robot.contacts]
        self.rot_targets = [np.asarray(c.target_rotation, dtype=float).T
                            if any(r >= 3 for r in c.rows) else None for c in robot.contacts]
        nv, k = robot.nv, robot.n_constraints
        self.nv, self.k = nv, k
        self.kkt = np.zeros((nv + k, nv + k))
        self.rhs = np.zeros(nv + k)
        self.S = robot.S
        self.il = np.tril_indices(nv, -1)
        self.zero = np.zeros(nv)
        # per contact: frame, rows, its rows among the constraints, target rows (a point
        # contact) or target and rotation (a flat foot)
        self._items = []
        i = 0
        for fid, rows, tgt, Rt in zip(self.fids, self.rows, self.targets, self.rot_targets,
                                      strict=True):
            self._items.append((fid, rows, slice(i, i + rows.size),
                                tgt[rows] if Rt is None else None, tgt, Rt))
            i += rows.size
        self._acc, self._jv, self._res = np.zeros(k), np.zeros(k), np.zeros(k)

    def dynamics(self, q, v, tau, baumgarte=None, external=None):
        """``(qdd, lam)`` as :meth:`ContactRobot.constrained_dynamics`."""
        model, data, nv = self.model, self.data, self.nv
        pin.forwardKinematics(model, data, q, v, self.zero)
        pin.updateFramePlacements(model, data)
        pin.computeJointJacobians(model, data)
        K, rhs, oMf = self.kkt, self.rhs, data.oMf
        acc, jv, res = self._acc, self._jv, self._res
        Jc = K[nv:, :nv]
        for fid, rows, s, tr, tgt, Rt in self._items:
            Jf = pin.getFrameJacobian(model, data, fid, _LWA)[rows]
            Jc[s] = Jf
            a6 = pin.getFrameClassicalAcceleration(model, data, fid, _LWA)
            if Rt is None:
                acc[s] = a6.linear[rows]
            else:
                acc[s] = np.concatenate([a6.linear, a6.angular])[rows]
            if baumgarte is not None:
                jv[s] = Jf @ v
                if Rt is None:
                    res[s] = oMf[fid].translation[rows] - tr
                else:
                    res[s] = self._residual(oMf[fid], rows, tgt, Rt)
        if baumgarte is not None:
            kp, kd = baumgarte
            rhs[nv:] = -acc - kd * jv - kp * res
        else:
            rhs[nv:] = -acc
        K[:nv, nv:] = -Jc.T
        M = pin.crba(model, data, q)
        K[:nv, :nv] = M
        K[self.il] = M.T[self.il]
        rhs[:nv] = self.S @ tau - pin.nonLinearEffects(model, data, q, v)
        if external is not None:
            rhs[:nv] += external
        _, _, sol, info = dgesv(K, rhs)  # LU with partial pivoting (what np.linalg.solve does)
        if info != 0:
            raise np.linalg.LinAlgError("singular KKT matrix")
        return sol[:nv], sol[nv:]

    def dynamics_reference(self, q, v, tau, baumgarte=None, external=None):
        """:meth:`dynamics` contact by contact (the route it replaced, kept as the
        reference its tests compare with bit for bit)."""
        model, data, nv = self.model, self.data, self.nv
        pin.forwardKinematics(model, data, q, v, self.zero)
        pin.updateFramePlacements(model, data)
        pin.computeJointJacobians(model, data)
        K, rhs = self.kkt, self.rhs
        i = nv
        for fid, rows, tgt, Rt in zip(self.fids, self.rows, self.targets, self.rot_targets,
                                      strict=True):
            rows = list(rows)
            Jf = pin.getFrameJacobian(model, data, fid, _LWA)[rows]
            a6 = pin.getFrameClassicalAcceleration(model, data, fid, _LWA)
            acc = (a6.linear[rows] if Rt is None
                   else np.concatenate([a6.linear, a6.angular])[rows])
            nr = len(rows)
            K[i : i + nr, :nv] = Jf
            K[:nv, i : i + nr] = -Jf.T
            g = -acc
            if baumgarte is not None:
                kp, kd = baumgarte
                g = g - kd * (Jf @ v) - kp * self._residual(data.oMf[fid], rows, tgt, Rt)
            rhs[i : i + nr] = g
            i += nr
        M = pin.crba(model, data, q)
        K[:nv, :nv] = M
        K[self.il] = M.T[self.il]
        rhs[:nv] = self.S @ tau - pin.nonLinearEffects(model, data, q, v)
        if external is not None:
            rhs[:nv] += external
        _, _, sol, info = dgesv(K, rhs)
        if info != 0:
            raise np.linalg.LinAlgError("singular KKT matrix")
        return sol[:nv], sol[nv:]

    @staticmethod
    def _residual(M, rows, tgt, Rt):
        if Rt is None:
            return M.translation[rows] - tgt[rows]
        return np.concatenate([M.translation - tgt, pin.log3(M.rotation @ Rt)])[rows]

    def constraints(self, q):
        """``(h(q), J(q))`` (new arrays)."""
        model, data = self.model, self.data
        pin.computeJointJacobians(model, data, q)
        pin.updateFramePlacements(model, data)
        oMf = data.oMf
        h, J = np.empty(self.k), np.empty((self.k, self.nv))
        for fid, rows, s, tr, tgt, Rt in self._items:
            h[s] = (oMf[fid].translation[rows] - tr if Rt is None
                    else self._residual(oMf[fid], rows, tgt, Rt))
            J[s] = pin.getFrameJacobian(model, data, fid, _LWA)[rows]
        return h, J


def _pinv_rows(J: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Least-norm solution of ``J x = b`` for a full-row-rank ``J``."""
    _, _, x, info = dgesv(J @ J.T, b)  # LU with partial pivoting (what np.linalg.solve does)
    if info != 0:
        raise np.linalg.LinAlgError("singular matrix")
    return J.T @ x


def project_state(
    robot: ContactRobot,
    q: np.ndarray,
    v: np.ndarray,
    *,
    tol: float = 1e-13,
    max_iter: int = 6,
    kkt: KKTDynamics | None = None,
    hJ: tuple[np.ndarray, np.ndarray] | None = None,
) -> tuple[np.ndarray, np.ndarray, float, float]:
    """Project ``(q, v)`` onto ``h(q) = 0``, ``J(q) v = 0``.

    Gauss-Newton ``q <- q - J^+ h(q)`` until ``||h||_inf < tol``, then
    ``v <- v - J^+ J v``. Returns ``(q, v, |h|_inf, |J v|_inf)`` after the projection.
    ``hJ`` may pass ``(h(q), J(q))`` already computed.
    """
    kkt = kkt or KKTDynamics(robot)
    h, J = kkt.constraints(q) if hJ is None else hJ
    for _ in range(max_iter):
        if np.abs(h).max() < tol:
            break
        q = robot.integrate(q, -_pinv_rows(J, h))
        h, J = kkt.constraints(q)
    v = v - _pinv_rows(J, J @ v)
    return q, v, float(np.abs(h).max()), float(np.abs(J @ v).max())


def consistent_state(
    robot: ContactRobot,
    q_guess: np.ndarray,
    v_guess: np.ndarray | None = None,
    *,
    keep_base: bool = True,
    tol: float = 1e-13,
) -> tuple[np.ndarray, np.ndarray]:
    """A state satisfying the robot's constraints near ``(q_guess, v_guess)``.

    With ``keep_base`` the base coordinates are kept and the actuated joints solve
    ``h(q) = 0`` (Newton on ``J_a``): the body is where it was put, the legs reach the
    true feet. Then the velocity is projected onto ``J v = 0``.

    Raises
    ------
    RobotError
        If the legs cannot reach the contacts from there.
    """
    q = np.array(q_guess, dtype=float)
    act = robot.actuated
    kkt = KKTDynamics(robot)
    for _ in range(50):
        h, J = kkt.constraints(q)
        if np.max(np.abs(h)) < tol:
            break
        if keep_base:
            Ja = J[:, act]
            try:
                step_a = np.linalg.solve(Ja, h) if Ja.shape[0] == Ja.shape[1] else _pinv_rows(Ja, h)
            except np.linalg.LinAlgError:
                raise RobotError("the legs are singular at the initial pose") from None
            dq = np.zeros(robot.nv)
            dq[act] = -step_a
        else:
            dq = -_pinv_rows(J, h)
        q = robot.integrate(q, dq)
    else:
        raise RobotError(
            "cannot place the robot on its true contacts from the requested initial pose "
            f"(residual {np.max(np.abs(kkt.constraints(q)[0])):.3g} m): reduce the "
            "offset or the initial error"
        )
    v = np.zeros(robot.nv) if v_guess is None else np.asarray(v_guess, dtype=float)
    J = robot.constraint_jacobian(q)
    v = v - _pinv_rows(J, J @ v)
    return q, v


def scenario_start(
    model, scenario, initial_state: tuple[np.ndarray, np.ndarray] | None = None
) -> tuple[ContactRobot, np.ndarray, np.ndarray, np.ndarray]:
    """The true robot of a scenario and the state a run starts from.

    The robot is :func:`~hinfwalk.model.rebuild.true_robot`'s (true parameters, displaced
    contacts); the state is the modelled equilibrium moved by the scenario's
    ``body_error`` and placed on the true contacts (:func:`consistent_state`), or
    ``initial_state`` projected onto them (:func:`project_state`).

    Returns
    -------
    robot, q0, q, v
        ``q0`` the modelled equilibrium (the controller's reference), ``(q, v)`` the start.

    Raises
    ------
    InputError
        If ``body_error`` does not have one entry per base velocity coordinate.
    """
    robot_t, q0 = true_robot(model, scenario.offset, scenario.params)
    err = np.asarray(scenario.body_error, dtype=float).ravel()
    base = ~robot_t.actuated
    if err.size != int(base.sum()):
        raise InputError(
            f"body_error must have one entry per base velocity coordinate ({int(base.sum())} "
            f"for {robot_t.name}); got {err.size}"
        )
    dq = np.zeros(robot_t.nv)
    dq[base] = err  # flat quadruped: [x, z, pitch]; free flyer: [v_lin; w] (base axes)
    q_guess = robot_t.integrate(np.array(q0, dtype=float), dq)
    q_init, v_init = consistent_state(robot_t, q_guess, scenario.initial_velocity)
    if initial_state is not None:
        q_init, v_init, _, _ = project_state(
            robot_t, *(np.asarray(a, dtype=float) for a in initial_state))
    return robot_t, q0, q_init, v_init
