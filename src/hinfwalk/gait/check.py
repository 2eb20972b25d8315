"""The check of a reference gait by routes of its own (:func:`check_gait`): the inverse
dynamics of Pinocchio (RNEA), the frames' velocities and accelerations, the friction
cones, the URDF's effort and position limits and periodicity (``docs/walking.md``).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin

from hinfwalk.gait.record import Gait, gait_robot

__all__ = ["GaitCheck", "check_gait"]

_LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED


@dataclass
class GaitCheck:
    """What :func:`check_gait` measured; every figure is the largest over the knots."""

    dynamics_residual: float  #: ||RNEA(q, v, a) - S u - J_c^T f|| / ||RNEA(q, v, a)||
    stance_velocity: float  #: m/s, stance feet
    stance_acceleration: float  #: m/s^2, stance feet (classical)
    stance_drift: float  #: m, a stance foot between consecutive knots
    cone_ratio: float  #: max ||f_t|| / (mu f_n) over stance feet (<= 1 inside)
    min_normal_force: float  #: N, over stance feet
    swing_force: float  #: N, largest force on a swing foot (must be 0)
    torque_ratio: float  #: max |u| / effort limit (<= 1 inside)
    joint_limit_violation: float  #: rad beyond the URDF's position limits
    periodicity: float  #: max |state(T) - state(0) - stride| (q in the tangent space, v)
    derivative_consistency: float  #: max |(v[k+1] - v[k-1]) / 2dt - a[k]| (O(dt^2))
    worst: dict = field(default_factory=dict)  #: knot and leg of each largest figure
    tol: float = 1e-6

    @property
    def ok(self) -> bool:
        """Every consistency figure within ``tol`` (the feasibility figures aside)."""
        return (self.dynamics_residual <= self.tol and self.stance_velocity <= self.tol
                and self.stance_acceleration <= self.tol and self.stance_drift <= self.tol
                and self.swing_force <= self.tol and self.periodicity <= self.tol)

    @property
    def feasible(self) -> bool:
        """Consistent and inside the cones and the torque and joint limits."""
        return self.ok and self.reason == ""

    @property
    def reason(self) -> str:
        w = self.worst
        out = []
        if 1 + 1e-9 < self.cone_ratio < np.inf:
            out.append(f"the {w.get('cone_leg')} foot needs friction mu >= "
                       f"{self.cone_ratio * w.get('mu', 0):.3g} at t = {w.get('cone_t', 0):.4f} s")
        if self.min_normal_force <= 0:
            out.append(f"the {w.get('normal_leg')} foot would pull on the ground at "
                       f"t = {w.get('normal_t', 0):.4f} s")
        if self.torque_ratio > 1 + 1e-9:
            out.append(f"{w.get('torque_joint')} needs {self.torque_ratio:.3g} x its URDF effort "
                       f"limit at t = {w.get('torque_t', 0):.4f} s")
        if self.joint_limit_violation > 1e-9:
            out.append(f"{w.get('limit_joint')} leaves its URDF position range by "
                       f"{self.joint_limit_violation:.3g} rad")
        if not self.ok:
            out.append("the trajectory is not consistent (" + ", ".join(
                f"{k} {getattr(self, k):.3g}" for k in (
                    "dynamics_residual", "stance_velocity", "stance_acceleration",
                    "stance_drift", "swing_force", "periodicity")
                if getattr(self, k) > self.tol) + ")")
        if out:
            out.append("lower --speed or --step-height, or change --period / --duty")
        return "; ".join(out)

    def to_dict(self) -> dict:
        d = {k: float(getattr(self, k)) for k in (
            "dynamics_residual", "stance_velocity", "stance_acceleration", "stance_drift",
            "cone_ratio", "min_normal_force", "swing_force", "torque_ratio",
            "joint_limit_violation", "periodicity", "derivative_consistency", "tol")}
        d["ok"] = bool(self.ok)
        d["feasible"] = bool(self.feasible)
        d["worst"] = self.worst
        return d


def check_gait(g: Gait, robot=None, *, tol: float = 1e-6) -> GaitCheck:
    """Check a gait with routes of its own: RNEA, frame velocities/accelerations, the limits.

    ``robot`` is the :class:`~hinfwalk.model.robot.ContactRobot` of ``g.robot`` (rebuilt
    when not given). The stance drift compares a stance foot's position at consecutive
    knots (and across the period's end, less the stride): a foot moved during stance fails.
    """
    if robot is None:
        robot, _ = gait_robot(g.robot)
    model = robot.model
    data = model.createData()
    fids = list(robot.frame_ids)
    N = g.knots
    lim = np.asarray(model.effortLimit[6:], dtype=float)
    names = list(model.names)[2:]
    res = vel = acc = drift = swingf = 0.0
    cone, fn_min, tq = 0.0, np.inf, 0.0
    worst: dict = {"mu": g.mu}
    feet = np.zeros((N + 1, len(fids), 3))
    for k in range(N + 1):
        q = g.q[k] if k < N else g.q_end
        pin.framesForwardKinematics(model, data, q)
        feet[k] = [data.oMf[f].translation for f in fids]
    for k in range(N):
        q, v, a, u = g.q[k], g.v[k], g.a[k], g.u[k]
        tau = pin.rnea(model, data, q, v, a)
        pin.computeJointJacobians(model, data, q)
        gen = robot.S @ u
        for i, f in enumerate(fids):
            Jf = pin.getFrameJacobian(model, data, f, _LWA)[:3]
            gen = gen + Jf.T @ g.forces[k, i]
        r = float(np.linalg.norm(tau - gen) / max(1e-12, np.linalg.norm(tau)))
        if r > res:
            res, worst["residual_knot"] = r, k
        pin.forwardKinematics(model, data, q, v, a)
        pin.updateFramePlacements(model, data)
        for i, f in enumerate(fids):
            if not g.contact[k, i]:
                swingf = max(swingf, float(np.abs(g.forces[k, i]).max()))
                continue
            fv = float(np.linalg.norm(pin.getFrameVelocity(model, data, f, _LWA).linear))
            fa = float(np.linalg.norm(
                pin.getFrameClassicalAcceleration(model, data, f, _LWA).linear))
            vel, acc = max(vel, fv), max(acc, fa)
            # feet[N] is at t = T itself (q_end), so no stride to subtract there
            if g.contact[(k + 1) % N, i]:
                dd = float(np.linalg.norm(feet[k + 1, i] - feet[k, i]))
                if dd > drift:
                    drift, worst["drift_knot"], worst["drift_leg"] = dd, k, g.legs[i]
            fx, fy, fz = g.forces[k, i]
            ratio = float(np.hypot(fx, fy) / (g.mu * fz)) if fz > 0 else np.inf
            if ratio > cone:
                cone, worst["cone_leg"], worst["cone_t"] = ratio, g.legs[i], float(g.t[k])
            if fz < fn_min:
                fn_min, worst["normal_leg"], worst["normal_t"] = float(fz), g.legs[i], float(g.t[k])
        j = int(np.argmax(np.abs(u) / lim))
        if abs(u[j]) / lim[j] > tq:
            tq, worst["torque_joint"], worst["torque_t"] = float(abs(u[j]) / lim[j]), names[j], \
                float(g.t[k])
    lo = np.asarray(model.lowerPositionLimit[7:], dtype=float)
    hi = np.asarray(model.upperPositionLimit[7:], dtype=float)
    over = np.maximum(g.q[:, 7:] - hi, lo - g.q[:, 7:]).max(axis=0)
    jl = float(max(0.0, over.max()))
    worst["limit_joint"] = names[int(np.argmax(over))]
    q_shift = g.q[0].copy()
    q_shift[0] += g.stride
    per = max(float(np.abs(pin.difference(model, q_shift, g.q_end)).max()),
              float(np.abs(g.v_end - g.v[0]).max()))
    dt = 1.0 / g.rate
    vv = np.vstack([g.v, g.v_end])
    dv = (np.roll(vv[:N], -1, axis=0) - np.roll(vv[:N], 1, axis=0)) / (2 * dt)
    dcons = float(np.abs(dv[1:-1] - g.a[1:-1]).max()) if N > 2 else 0.0
    return GaitCheck(
        dynamics_residual=res, stance_velocity=vel, stance_acceleration=acc,
        stance_drift=drift, cone_ratio=cone, min_normal_force=float(fn_min),
        swing_force=swingf, torque_ratio=tq, joint_limit_violation=jl, periodicity=per,
        derivative_consistency=dcons, worst=worst, tol=tol,
    )
