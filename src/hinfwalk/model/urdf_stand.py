"""The standing pose of a URDF robot: Gauss-Newton on the base and contact tasks with a
null-space pull to the reference, and the check that it stands (see
:mod:`hinfwalk.model.urdf`)."""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from hinfwalk.errors import RobotError
from hinfwalk.model.contact_robot import ContactRobot
from hinfwalk.model.urdf_load import LWA, LoadedURDF


def _rot_y(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])


def gauss_newton(robot: ContactRobot, q: np.ndarray, q_ref: np.ndarray, tasks, what: str):
    """Solve ``e(q) = 0`` (stacked ``tasks``) nearest ``q_ref``: Gauss-Newton + null-space pull."""
    model, data = robot.model, robot.data
    err = np.inf
    for _ in range(200):
        pin.computeJointJacobians(model, data, q)
        pin.updateFramePlacements(model, data)
        es, Js = zip(*(t(model, data) for t in tasks), strict=True)
        e, J = np.concatenate(es), np.vstack(Js)
        Jp = np.linalg.pinv(J, rcond=1e-10)
        pull = robot.difference(q, q_ref)
        dq = -Jp @ e + (pull - Jp @ (J @ pull))
        err = float(np.abs(e).max())
        if err < 1e-11 and np.abs(dq).max() < 1e-10:
            return q
        step = dq
        big = np.abs(step).max()
        if big > 0.3:
            step = step * (0.3 / big)
        q = robot.integrate(q, step)
    if err < 1e-9:
        return q
    hint = ""
    if J.shape[0] > np.linalg.matrix_rank(J):
        hint = (
            f" ({J.shape[0]} conditions, only {np.linalg.matrix_rank(J)} independent: e.g. flat "
            "feet need legs that can level them -- use point contacts)"
        )
    raise RobotError(
        f"{what}: inverse kinematics did not converge (largest residual {err:.3g} after 200 "
        f"iterations){hint}; the pose is out of reach: change the height, the reference "
        "configuration or the contacts, or give the pose with --q"
    )


def _base_tasks(lu: LoadedURDF, R_target, p_target, pos_rows):
    jb = lu.base_joint

    def orient(model, data):
        R = data.oMi[jb].rotation
        e = pin.log3(R @ R_target.T)  # world-frame rotation from the target to R
        Jw = pin.getJointJacobian(model, data, jb, LWA)[3:]
        return e, Jw

    def pos(model, data):
        p = data.oMi[jb].translation
        Jv = pin.getJointJacobian(model, data, jb, LWA)[:3]
        return (p - p_target)[pos_rows], Jv[pos_rows]

    return [orient, pos] if pos_rows else [orient]


def _level_contact_tasks(robot: ContactRobot, feet_xy: np.ndarray, planar: bool):
    tasks = []
    rows = [0, 2] if planar else [0, 1, 2]
    for c, fid, xy in zip(robot.contacts, robot.frame_ids, feet_xy, strict=True):

        def height(model, data, fid=fid, xy=xy):
            p = data.oMf[fid].translation
            J = pin.getFrameJacobian(model, data, fid, LWA)
            return (p - np.array([xy[0], xy[1], 0.0]))[rows], J[rows]

        tasks.append(height)
        if 4 in c.rows:  # a flat foot (spatial: rows 0..5, planar: 0, 2, 4)

            def level(model, data, fid=fid):
                zf = data.oMf[fid].rotation[:, 2]
                axis = np.cross(zf, [0.0, 0.0, 1.0])
                s = np.linalg.norm(axis)
                ang = np.arctan2(s, zf[2])
                w = axis / s * ang if s > 1e-15 else np.zeros(3)
                J = pin.getFrameJacobian(model, data, fid, LWA)
                return -w[:2], J[3:5]  # rotate by w to level the sole

            tasks.append(level)
    return tasks


def stand(
    lu: LoadedURDF,
    robot: ContactRobot,
    *,
    height: float | None = None,
    pitch: float = 0.0,
) -> np.ndarray:
    """A standing configuration: base level (or pitched), contacts at z = 0, flat feet level.

    See the module docstring. Returns ``q0`` (the contacts' targets are not changed here).
    """
    q = lu.q_ref.copy()
    feet_xy = robot.contact_positions(lu.q_feet if lu.q_feet is not None else q)[:, :2]
    pin.forwardKinematics(robot.model, robot.data, q)
    p_ref = robot.data.oMi[lu.base_joint].translation.copy()
    rows = [0] if lu.planar else [0, 1]
    if height is not None:
        if height <= 0:
            raise RobotError(f"base height must be positive; got {height}")
        p_ref[2] = height
        rows = rows + [2]
    tasks = _base_tasks(lu, _rot_y(pitch), p_ref, rows) + _level_contact_tasks(
        robot, feet_xy, lu.planar
    )
    q_ref = q.copy()
    if height is not None:  # start the search at the asked height
        q = gauss_newton(robot, q, q_ref, _base_tasks(lu, _rot_y(pitch), p_ref, rows), "base")
        q_ref = q.copy()
    return gauss_newton(robot, q, q_ref, tasks, f"standing pose of {robot.name}")


def check_standing(robot: ContactRobot, q0: np.ndarray):
    """Least-norm-torque statics at ``q0``; every contact's normal force must push up.

    Returns
    -------
    Statics

    Raises
    ------
    RobotError
        If a normal force is not positive, naming the contact and the force.
    """
    from hinfwalk.model.linearize import solve_statics

    st = solve_statics(robot, q0)
    for c, f in zip(robot.contacts, st.forces, strict=True):
        if not f[2] > 1e-9:
            com = pin.centerOfMass(robot.model, robot.data, q0)
            feet = robot.contact_positions(q0)
            raise RobotError(
                f"{robot.name} cannot stand in this pose: contact '{c.frame}' would pull the "
                f"ground (normal force {f[2]:.3g} N); centre of mass at {np.round(com, 3).tolist()}"
                f", contacts at {np.round(feet, 3).tolist()}: move the feet around the centre of "
                "mass, change the reference configuration or give another pose"
            )
    return st

