"""The closed loop on the nonlinear multibody robot (Pinocchio, KKT dynamics).

The *true* robot is a :class:`~hinfwalk.model.contact_robot.ContactRobot` whose contact
targets are the modelled ones plus the scenario's offset (and whose masses and
lengths may differ from the model's). Its constrained dynamics
(:meth:`ContactRobot.constrained_dynamics`, the KKT system of Section 3) are
integrated with a fixed-step classical Runge-Kutta scheme at the control rate
(default 1 kHz, optionally several substeps per control period); the controller is a
zero-order hold: it samples the state at ``t_k``, computes ``u_k`` and holds it for one
period, applied one sample later by default (``delay_samples=1``: the computation
delay assumed by the design's sampled-data certificate) or at once
(``delay_samples=0``).

**What the controller sees.** Like a controller on the robot, it measures ``q`` and
``v`` (encoders and a base estimator) and knows only its model: ``x0 = [0; q0]``,
``u0``, ``N``. It computes ``r = N^T [v; difference(q0, q)]`` and applies
``u = u0 + K r``; the observer-based design runs its observer (discretized exactly
for the held input) on the measurement ``y = r`` and applies
``u = u0 + K r_hat + K_rho rho_hat``. It never sees the true contact points.

**Constraint drift.** Two mechanisms keep the state on the true constraint manifold
``h(q) = 0, J(q) v = 0``:

* Baumgarte stabilization inside the dynamics, ``J qdd + Jdot v = -kd J v - kp h``
  with ``kp = 2500 s^-2``, ``kd = 100 s^-1`` (a critically damped 50 rad/s
  correction; ``h`` and ``Jv`` are zero on the manifold, so it changes nothing there);
* a projection after every integration step: Gauss-Newton on the positions,
  ``q <- q - J^+ h(q)`` until ``||h||_inf < 1e-13`` (at most 6 iterations), then the
  Euclidean projection of the velocity onto ``J v = 0``, ``v <- v - J^+ J v``.

The largest residuals before and after the projection are measured at every step
and reported (``max_drift_position`` [m], ``max_drift_velocity`` [m/s] after the
projection: what the simulation carries; ``max_step_drift_*`` before it: what one
Runge-Kutta step makes).

**Contacts.** The constraints are bilateral (the KKT system can pull the foot
down); whether a real foot would stay is checked on the multipliers at every
sample: the contact force on the robot ``(f_x, f_z)`` must have ``f_z > 0`` (else the
foot would *lift*) and ``|f_x| <= mu f_z`` (else it would *slip*). A violation is
reported with the foot, the kind and the first time; the simulation goes on (it is
the bilateral model's answer), and the flag is never cleared.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pinocchio as pin
import scipy.linalg as sla
from scipy.linalg.lapack import dgesv

from hinfwalk.errors import InputError, RobotError
from hinfwalk.model.contact_robot import Contact, ContactRobot

__all__ = [
    "BAUMGARTE",
    "Feedback",
    "SimResult",
    "robot_from_model",
    "true_robot",
    "consistent_state",
    "project_state",
    "simulate_nonlinear",
    "contact_check",
    "run_metrics",
    "sampled_spectral_radius",
    "is_flat_quadruped",
    "default_torque_limit",
    "contact_wrenches",
    "contact_check_wrench",
    "robot_soles",
]

#: Baumgarte gains (kp [1/s^2], kd [1/s]) of the nonlinear simulation.
BAUMGARTE = (2500.0, 100.0)
#: A state this far from the modelled equilibrium (max |dq|, m or rad) counts as a fall.
DIVERGENCE_LIMIT = 1.0
FOOT_NAMES = ("front", "rear")
_LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED


# ----------------------------------------------------------------------------- robots
def _flat_params(model, params: dict | None = None):
    from hinfwalk.model.flat_quadruped import FlatQuadrupedParams

    p = model.parameters or {}
    need = ("l1", "m1", "l2", "m2")
    if model.name != "flat-quadruped" or any(k not in p for k in need) or "pose" not in p:
        raise InputError(
            f"the nonlinear and MuJoCo engines simulate the built-in flat quadruped; model "
            f"{model.name!r} has no flat-quadruped parameters/pose (use --engine linear, or a "
            "model.json written by 'hinfwalk model flat-quadruped')"
        )
    vals = {k: float(p[k]) for k in need}
    vals["gravity"] = float(p.get("gravity", 9.81))
    if params:
        vals.update({k: float(v) for k, v in params.items()})
    return FlatQuadrupedParams(**vals)


def _pose(model):
    from hinfwalk.model.flat_quadruped import Pose

    pd = dict(model.parameters["pose"])
    feet = pd.get("feet_x")
    return Pose(
        height=float(pd.get("height", 0.45)),
        pitch=float(pd.get("pitch", 0.0)),
        feet_x=None if feet is None else (float(feet[0]), float(feet[1])),
        knees=tuple(pd.get("knees", ("forward", "backward"))),
        body_x=float(pd.get("body_x", 0.0)),
    )


def is_flat_quadruped(model) -> bool:
    """Whether ``model`` is the built-in flat quadruped's (its parameters and pose)."""
    p = model.parameters or {}
    return model.name == "flat-quadruped" and all(k in p for k in ("l1", "m1", "l2", "m2",
                                                                    "pose"))


#: Scenario parameter of a URDF robot's mismatch: true / modelled base mass (and inertia).
BASE_MASS_FACTOR = "base_mass_factor"


def _scaled_base(robot: ContactRobot, factor: float) -> ContactRobot:
    """The robot with its base body's mass and rotational inertia times ``factor``."""
    if not (factor > 0 and math.isfinite(factor)):
        raise InputError(f"{BASE_MASS_FACTOR} must be positive; got {factor}")
    m2 = robot.model.copy()
    # the base body: the first joint with unactuated velocities (free flyer or URDF base)
    jb = next(j for j in range(1, m2.njoints)
              if m2.joints[j].nv and not robot.actuated[m2.joints[j].idx_v])
    while any(m2.parents[k] == jb and not robot.actuated[m2.joints[k].idx_v]
              for k in range(1, m2.njoints) if m2.joints[k].nv):
        jb = next(k for k in range(1, m2.njoints)
                  if m2.parents[k] == jb and m2.joints[k].nv and
                  not robot.actuated[m2.joints[k].idx_v])
    In = m2.inertias[jb]
    m2.inertias[jb] = pin.Inertia(In.mass * factor, In.lever.copy(), In.inertia * factor)
    return ContactRobot(m2, robot.contacts, robot.actuated, robot.name, robot.parameters)


def robot_from_model(model, params: dict | None = None) -> tuple[ContactRobot, np.ndarray]:
    """The modelled robot (contacts at the modelled targets) of a model.

    The built-in flat quadruped is rebuilt from its parameters and pose, a URDF robot
    from the URDF and the contacts recorded in ``model.parameters``
    (:func:`hinfwalk.model.urdf.robot_of_model`). Returns ``(robot, q0)`` with ``q0``
    the model's equilibrium configuration. ``params``: the true physical parameters
    (flat quadruped: ``l1, m1, l2, m2, gravity``; URDF robot: ``base_mass_factor``).

    Raises
    ------
    InputError
        If the model has no robot behind it (a bare matrices model), naming what is missing.
    """
    if not is_flat_quadruped(model):
        from hinfwalk.model.urdf import robot_of_model

        if model.name == "flat-quadruped" and "urdf" not in (model.parameters or {}):
            _flat_params(model)  # its own message: which flat-quadruped fields are missing
        robot, q0 = robot_of_model(model)
        if params:
            bad = set(params) - {BASE_MASS_FACTOR}
            if bad:
                raise InputError(
                    f"a URDF robot's true parameters are {BASE_MASS_FACTOR!r}; got "
                    f"{', '.join(sorted(bad))}"
                )
            robot = _scaled_base(robot, float(params[BASE_MASS_FACTOR]))
        return robot, q0
    from hinfwalk.model.flat_quadruped import flat_quadruped_robot

    p = _flat_params(model, None)
    robot, q0 = flat_quadruped_robot(_pose(model), p)
    if model.x0 is not None:
        qm = np.asarray(model.x0, dtype=float)[robot.nv :]
        if qm.shape == q0.shape and np.max(np.abs(qm - q0)) > 1e-9:
            raise InputError(
                "the model's x0 does not match its pose (the robot rebuilt from the pose stands "
                f"at q = {np.round(q0, 6).tolist()}, model.x0 has {np.round(qm, 6).tolist()})"
            )
    if params:
        from hinfwalk.model.flat_quadruped import build_flat_quadruped

        true_model = build_flat_quadruped(_flat_params(model, params))
        robot = ContactRobot(true_model, robot.contacts, robot.actuated, robot.name,
                             robot.parameters)
    return robot, q0


def true_robot(model, offset: np.ndarray, params: dict | None = None) -> tuple[ContactRobot,
                                                                                np.ndarray]:
    """The true robot: true parameters, contact targets = modelled + ``offset``.

    ``offset`` stacks the constrained rows of each contact (``[dx, dz]`` per foot of the
    flat quadruped; a flat foot's angular rows are a world rotation vector).
    Returns ``(robot, q0)`` with ``q0`` the *modelled* equilibrium (the controller's
    reference; it need not satisfy the true constraints).
    """
    robot, q0 = robot_from_model(model, params)
    offset = np.asarray(offset, dtype=float).ravel()
    if offset.shape != (robot.n_constraints,):
        raise InputError(
            f"contact offset must have {robot.n_constraints} entries; got {offset.size}"
        )
    contacts, i = [], 0
    for c in robot.contacts:
        tgt = np.array(c.target, dtype=float)
        rot = np.zeros(3)
        for row in c.rows:
            if row < 3:
                tgt[row] += offset[i]
            else:  # a flat foot's orientation rows: a world rotation vector
                rot[row - 3] += offset[i]
            i += 1
        R = pin.exp3(rot) @ np.asarray(c.target_rotation, dtype=float)
        contacts.append(Contact(c.frame, c.rows, tgt, R))
    return robot.with_contacts(contacts), q0


class _KKT:
    """The KKT dynamics of :meth:`ContactRobot.constrained_dynamics` with preallocated
    buffers and one kinematics pass (the same equations, about 2-3x faster;
    ``tests/test_nonlinear.py`` checks it against the robot's own method).

    Point contacts constrain rows of the frame's linear velocity, flat feet also of its
    angular velocity (LOCAL_WORLD_ALIGNED); the Baumgarte and projection residual of a
    flat foot's orientation is the world-frame rotation vector
    ``log3(R R_target^T)``, whose derivative is the angular velocity the Jacobian's
    angular rows give (to first order)."""

    def __init__(self, robot: ContactRobot) -> None:
        self.robot = robot
        self.model = robot.model
        self.data = robot.model.createData()
        self.fids = list(robot.frame_ids)
        self.rows = [list(c.rows) for c in robot.contacts]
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

    def dynamics(self, q, v, tau, baumgarte=None, external=None):
        """``(qdd, lam)`` as :meth:`ContactRobot.constrained_dynamics`."""
        model, data, nv = self.model, self.data, self.nv
        pin.forwardKinematics(model, data, q, v, self.zero)
        pin.updateFramePlacements(model, data)
        pin.computeJointJacobians(model, data)
        K, rhs = self.kkt, self.rhs
        i = nv
        for fid, rows, tgt, Rt in zip(self.fids, self.rows, self.targets, self.rot_targets,
                                      strict=True):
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
        _, _, sol, info = dgesv(K, rhs)  # LU with partial pivoting (what np.linalg.solve does)
        if info != 0:
            raise np.linalg.LinAlgError("singular KKT matrix")
        return sol[:nv], sol[nv:]

    @staticmethod
    def _residual(M, rows, tgt, Rt):
        if Rt is None:
            return M.translation[rows] - tgt[rows]
        return np.concatenate([M.translation - tgt, pin.log3(M.rotation @ Rt)])[rows]

    def constraints(self, q):
        """``(h(q), J(q))``."""
        model, data = self.model, self.data
        pin.computeJointJacobians(model, data, q)
        pin.updateFramePlacements(model, data)
        hs, Js = [], []
        for fid, rows, tgt, Rt in zip(self.fids, self.rows, self.targets, self.rot_targets,
                                      strict=True):
            hs.append(self._residual(data.oMf[fid], rows, tgt, Rt))
            Js.append(pin.getFrameJacobian(model, data, fid, _LWA)[rows])
        return np.concatenate(hs), np.vstack(Js)


def _pinv_rows(J: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Least-norm solution of ``J x = b`` for a full-row-rank ``J``."""
    return J.T @ np.linalg.solve(J @ J.T, b)


def project_state(
    robot: ContactRobot,
    q: np.ndarray,
    v: np.ndarray,
    *,
    tol: float = 1e-13,
    max_iter: int = 6,
    kkt: _KKT | None = None,
    hJ: tuple[np.ndarray, np.ndarray] | None = None,
) -> tuple[np.ndarray, np.ndarray, float, float]:
    """Project ``(q, v)`` onto ``h(q) = 0``, ``J(q) v = 0``.

    Gauss-Newton ``q <- q - J^+ h(q)`` until ``||h||_inf < tol``, then
    ``v <- v - J^+ J v``. Returns ``(q, v, |h|_inf, |J v|_inf)`` after the projection.
    ``hJ`` may pass ``(h(q), J(q))`` already computed.
    """
    kkt = kkt or _KKT(robot)
    h, J = kkt.constraints(q) if hJ is None else hJ
    for _ in range(max_iter):
        if np.max(np.abs(h)) < tol:
            break
        q = robot.integrate(q, -_pinv_rows(J, h))
        h, J = kkt.constraints(q)
    v = v - _pinv_rows(J, J @ v)
    return q, v, float(np.max(np.abs(h))), float(np.max(np.abs(J @ v)))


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
    kkt = _KKT(robot)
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


# ----------------------------------------------------------------------------- controller
class Feedback:
    """The controller as it would run on the robot, sampled at ``rate``.

    Parameters
    ----------
    controller : Controller or ndarray
        A :class:`~hinfwalk.design.types.Controller` or a bare gain ``K`` (m x n).
        An ``"observer"`` controller (``extra`` with ``K_rho`` and ``L``) runs its
        observer.
    model : ConstrainedLinearModel
        The controller's model (``N``, ``x0``, ``u0``).
    rate : float
        Control rate [Hz].
    difference : callable
        ``difference(q0, q)`` of the robot (tangent-space error).
    delay_samples : {0, 1}
        Computation delay of :meth:`__call__` / :meth:`sample`: with 1 (default) the
        torque computed from the sample at ``t_k`` is applied from ``t_{k+1}`` (the first
        sample applies its own command); with 0 at once. A controller designed for the
        sampled loop (``controller.sampling``) runs its own law
        ``u[k+1] = K r[k] + K_u u[k] + K_i zeta[k]``, ``zeta[k+1] = zeta[k] + T r[k][rows]``
        (one sample late by construction; it starts holding ``u0 + K r[0]`` and
        ``zeta[0] = 0``), and needs ``delay_samples = 1`` and its own rate.
    torque_limit : float or array, optional
        Motor saturation: every command is clipped to ``+-torque_limit`` (per joint or one
        value) before it is held; the sampled law's ``K_u`` sees the clipped command.

    Raises
    ------
    InputError
        If ``K`` does not fit the model or the model lacks ``N``/``x0``/``u0``, or a
        sampled law is run at another rate or delay.
    """

    def __init__(self, controller, model, rate: float, difference=None, *,
                 delay_samples: int = 1, torque_limit=None) -> None:
        if model.N is None or model.x0 is None or model.u0 is None:
            raise InputError("the model needs N, x0 and u0 to run a controller on the robot")
        K = np.asarray(getattr(controller, "K", controller), dtype=float)
        n, m = model.n_active, model.n_input
        if K.shape != (m, n):
            raise InputError(
                f"the controller's K is {K.shape[0]} x {K.shape[1]} but the model needs "
                f"{m} x {n} (inputs x active states): was it designed for another model?"
            )
        if not np.all(np.isfinite(K)):
            raise InputError("the controller's K contains NaN or Inf")
        self.K = K
        self.method = getattr(controller, "method", "gain")
        self.N = np.asarray(model.N, dtype=float)
        nv = self.N.shape[0] // 2
        self.nv = nv
        self.q0 = np.asarray(model.x0, dtype=float)[nv:]
        self.u0 = np.asarray(model.u0, dtype=float)
        self.rate = float(rate)
        self._diff = difference or (lambda a, b: b - a)
        extra = getattr(controller, "extra", {}) or {}
        if delay_samples not in (0, 1):
            raise InputError(f"delay_samples must be 0 or 1, got {delay_samples!r}")
        self.delay_samples = int(delay_samples)
        self.torque_limit = None
        if torque_limit is not None:
            lim = np.broadcast_to(np.asarray(torque_limit, dtype=float), (m,)).copy()
            if not np.all(lim > 0):
                raise InputError(f"torque_limit must be positive, got {lim.tolist()}")
            self.torque_limit = lim
        self.sampling = getattr(controller, "sampling", None)
        if self.sampling:
            srate = float(self.sampling["rate_hz"])
            if abs(srate - self.rate) > 1e-9 * srate:
                raise InputError(
                    f"the controller's law is designed for {srate:g} Hz; run it at that rate "
                    f"(asked {self.rate:g} Hz)"
                )
            if self.delay_samples != 1:
                raise InputError("a sampled law computes u[k+1] from r[k]: it runs one sample "
                                 "late (delay_samples=1)")
            self.K_u = np.asarray(self.sampling["K_u"], dtype=float)
            integ = self.sampling.get("integral")
            self.rows = list(integ["rows"]) if integ else []
            self.K_i = (np.asarray(integ["K_i"], dtype=float) if integ
                        else np.zeros((m, 0)))
            if self.K_u.shape != (m, m) or self.K_i.shape != (m, len(self.rows)):
                raise InputError(f"sampling.K_u {self.K_u.shape} / K_i {self.K_i.shape} do not "
                                 f"fit {m} inputs and {len(self.rows)} integral rows")
        self.observer = self.method == "observer" or ("K_rho" in extra and "L" in extra)
        if self.observer:
            if "K_rho" not in extra or "L" not in extra:
                raise InputError("an observer controller needs extra['K_rho'] and extra['L']")
            s = model.n_static
            self.K_rho = np.asarray(extra["K_rho"], dtype=float)
            L = np.asarray(extra["L"], dtype=float)
            if self.K_rho.shape != (m, s) or L.shape != (n + s, n):
                raise InputError(
                    f"observer gains K_rho {self.K_rho.shape} / L {L.shape} do not fit the model "
                    f"(need ({m}, {s}) / ({n + s}, {n}))"
                )
            opts = getattr(controller, "options", {}) or {}
            self.feedback_mode = extra.get("feedback", opts.get("feedback", "estimate"))
            A_r, B, A_rho = (np.asarray(a, dtype=float) for a in (model.A_r, model.B, model.A_rho))
            L_r, L_rho = L[:n], L[n:]
            # xi_hat = [r_hat; rho_hat]; xi_hat' = F xi_hat + E [y; u~]
            F = np.block([[A_r - L_r, A_rho], [-L_rho, np.zeros((s, s))]])
            E = np.block([[L_r, B], [L_rho, np.zeros((s, m))]])
            nx, ne = F.shape[0], E.shape[1]
            Mx = np.zeros((nx + ne, nx + ne))
            Mx[:nx, :nx], Mx[:nx, nx:] = F, E
            Md = sla.expm(Mx / self.rate)
            self._Phi, self._Gam = Md[:nx, :nx], Md[:nx, nx:]
            self._n, self._s = n, s
        self.reset()

    def reset(self) -> None:
        """Forget the observer state (estimate = the model's equilibrium), the held
        command and the integral state."""
        if self.observer:
            self.xi = np.zeros(self._n + self._s)
        self._held: np.ndarray | None = None  # the torque now held (clipped, absolute)
        if self.sampling:
            self.zeta = np.zeros(len(self.rows))

    def _clip(self, u: np.ndarray) -> np.ndarray:
        return u if self.torque_limit is None else np.clip(u, -self.torque_limit,
                                                           self.torque_limit)

    def sample(self, r: np.ndarray) -> np.ndarray:
        """The torque applied over the period that starts at this sample (measured ``r``).

        Advances the law one period: the delay buffer, the sampled law's held torque and
        integral state, the observer.
        """
        if self.sampling:
            if self._held is None:  # start from the law at rest: u[0] = u0 + K r[0]
                self._held = self._clip(self.u0 + self.K @ r)
            applied = self._held
            nxt = self.K @ r + self.K_u @ (self._held - self.u0)  # (D2)
            if self.rows:
                nxt = nxt + self.K_i @ self.zeta
                self.zeta = self.zeta + r[self.rows] / self.rate  # (D3)
            self._held = self._clip(self.u0 + nxt)
            return applied
        cmd = self._clip(self.step(r))
        if self.delay_samples == 0:
            return cmd
        applied = cmd if self._held is None else self._held
        self._held = cmd
        return applied

    def active_state(self, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        """``r = N^T [v; difference(q0, q)]`` from the measured state."""
        return self.N.T @ np.concatenate([v, self._diff(self.q0, q)])

    def __call__(self, q: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """One control sample: returns ``(u, r)``, ``u`` the torque applied from now on
        (:meth:`sample`: delay, sampled law, clipping)."""
        r = self.active_state(q, v)
        return self.sample(r), r

    def step(self, r: np.ndarray) -> np.ndarray:
        """The static command ``u0 + K r`` for a measured active state ``r``, without delay
        or clipping (advances the observer one period). A sampled law: use :meth:`sample`."""
        if self.sampling:
            raise InputError("a sampled law has a state (held torque, integral): use sample()")
        if not self.observer:
            return self.u0 + self.K @ r
        r_hat, rho_hat = self.xi[: self._n], self.xi[self._n :]
        base = r if self.feedback_mode == "measured" else r_hat
        du = self.K @ base + self.K_rho @ rho_hat
        self.xi = self._Phi @ self.xi + self._Gam @ np.concatenate([r, du])
        return self.u0 + du


class _HeldLaw:
    """A law object's own feedback (a gain schedule) run as :class:`Feedback` runs a gain:
    its command clipped at ``torque_limit`` and applied ``delay_samples`` samples late."""

    def __init__(self, feedback, m: int, delay_samples: int, torque_limit) -> None:
        if delay_samples not in (0, 1):
            raise InputError(f"delay_samples must be 0 or 1, got {delay_samples!r}")
        self._fb = feedback
        self.delay_samples = int(delay_samples)
        self.torque_limit = None if torque_limit is None else np.broadcast_to(
            np.asarray(torque_limit, dtype=float), (m,)).copy()
        self.sampling = None
        self._held: np.ndarray | None = None

    def __getattr__(self, name: str):  # u0, active_state, ... of the law object
        return getattr(self._fb, name)

    def reset(self) -> None:
        """Forget the held command (and the law object's own state)."""
        self._held = None
        if hasattr(self._fb, "reset"):
            self._fb.reset()

    def __call__(self, q: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        u, r = self._fb(q, v)
        if self.torque_limit is not None:
            u = np.clip(u, -self.torque_limit, self.torque_limit)
        applied = u if self.delay_samples == 0 or self._held is None else self._held
        self._held = u
        return applied, r


def make_feedback(controller, model, rate: float, difference=None, *, delay_samples: int = 1,
                  torque_limit=None):
    """The law a robot engine runs: ``fb(q, v) -> (u applied over this period, r)``.

    A :class:`Feedback` for a controller (a gain, the observer, a sampled law); a
    controller that builds its own feedback (``make_feedback``, a gain schedule) gets the
    same delay and clipping around it (:class:`_HeldLaw`).
    """
    make = getattr(controller, "make_feedback", None)
    if make is None:
        return Feedback(controller, model, rate, difference, delay_samples=delay_samples,
                        torque_limit=torque_limit)
    if getattr(controller, "sampling", None):  # a sampled law: its own delay and clipping
        if delay_samples != 1:
            raise InputError("a sampled law computes u[k+1] from r[k]: it runs one sample "
                             "late (delay_samples=1)")
        return make(model, rate, difference, torque_limit=torque_limit)
    return _HeldLaw(make(model, rate, difference), np.size(model.u0), delay_samples,
                    torque_limit)


def sampled_spectral_radius(controller, model, rate: float, delay_samples: int = 1) -> float:
    """Spectral radius of the linear model's loop as :class:`Feedback` runs it.

    Plant ``r' = A_r r + B u~`` discretized exactly with zero-order hold at ``rate``;
    the controller of :class:`Feedback` (state feedback, or the sampled observer) with
    ``delay_samples`` samples of computation delay. Below 1: the sampled loop is stable.
    """
    fb = Feedback(controller, model, rate, delay_samples=1 if getattr(
        controller, "sampling", None) else delay_samples)
    if fb.sampling:  # the sampled law on [r; u; zeta] (D4), at its own rate (fb checked it)
        from hinfwalk.analysis.sampled import spectral_radius
        from hinfwalk.simulate.linear import law_loop

        return spectral_radius(law_loop(controller, model)[2].A)
    A, B = np.asarray(model.A_r, dtype=float), np.asarray(model.B, dtype=float)
    n, m = B.shape
    M = np.zeros((n + m, n + m))
    M[:n, :n], M[:n, n:] = A, B
    E = sla.expm(M / float(rate))
    Phi, Gam = E[:n, :n], E[:n, n:]
    if not fb.observer:
        # state [r_k] (delay 0) or [r_k; u~_{k-1}] (delay 1)
        if delay_samples == 0:
            Acl = Phi + Gam @ fb.K
        else:
            Acl = np.block([[Phi, Gam], [fb.K, np.zeros((m, m))]])
    else:
        nx = fb._n + fb._s
        Kx = np.hstack([fb.K, fb.K_rho])  # u~ = K r_hat + K_rho rho_hat
        Gy, Gu = fb._Gam[:, :n], fb._Gam[:, n:]
        if fb.feedback_mode == "measured":
            Kr, Kxi = fb.K, np.hstack([np.zeros((m, fb._n)), fb.K_rho])
        else:
            Kr, Kxi = np.zeros((m, n)), Kx
        # observer update uses the computed u~_k = Kr r_k + Kxi xi_k
        obs_r = Gy + Gu @ Kr
        obs_xi = fb._Phi + Gu @ Kxi
        if delay_samples == 0:
            Acl = np.block([[Phi + Gam @ Kr, Gam @ Kxi], [obs_r, obs_xi]])
        else:
            Acl = np.block([
                [Phi, np.zeros((n, nx)), Gam],
                [obs_r, obs_xi, np.zeros((nx, m))],
                [Kr, Kxi, np.zeros((m, m))],
            ])
        # rho_hat components outside the row space of A_rho are never excited (eigenvalue 1
        # of an unobservable, uncontrolled direction): drop them
        ev = np.abs(np.linalg.eigvals(Acl))
        return float(np.max(ev[np.abs(ev - 1.0) > 1e-9])) if np.any(
            np.abs(ev - 1.0) > 1e-9) else 1.0
    return float(np.max(np.abs(np.linalg.eigvals(Acl))))


# ----------------------------------------------------------------------------- results
@dataclass
class SimResult:
    """A simulated closed loop on the robot.

    Attributes
    ----------
    engine : str
        ``"nonlinear"`` or ``"mujoco"``.
    scenario : dict
        :meth:`Scenario.summary`.
    method : str
        The controller's method.
    t : ndarray (T,)
        Sample times [s] (the control samples).
    q, v : ndarray (T, 7)
        Configuration ``[x, z, pitch, hip_f, knee_f, hip_r, knee_r]`` (m, rad) and velocity.
    r : ndarray (T, 6)
        The controller's active-state error ``N^T [v; q - q0]``.
    u : ndarray (T, 4)
        Joint torques [N m] (held over each period).
    forces : ndarray (T, 4)
        Contact forces on the robot ``[fx_front, fz_front, fx_rear, fz_rear]`` [N].
    d : ndarray (T,)
        Scaled disturbance ``s d(t)`` (0 without one).
    metrics : dict
        See :func:`run_metrics`.
    extra : dict
        Engine-specific records.
    """

    engine: str
    scenario: dict
    method: str
    t: np.ndarray
    q: np.ndarray
    v: np.ndarray
    r: np.ndarray
    u: np.ndarray
    forces: np.ndarray
    d: np.ndarray
    metrics: dict = field(default_factory=dict)
    extra: dict = field(default_factory=dict)

    COLUMNS = (
        ["t"]
        + [f"q_{c}" for c in ("x", "z", "pitch", "hip_f", "knee_f", "hip_r", "knee_r")]
        + [f"v_{c}" for c in ("x", "z", "pitch", "hip_f", "knee_f", "hip_r", "knee_r")]
        + [f"r_{i}" for i in range(6)]
        + [f"u_{c}" for c in ("hip_f", "knee_f", "hip_r", "knee_r")]
        + ["fx_front", "fz_front", "fx_rear", "fz_rear", "d"]
    )

    def table(self) -> np.ndarray:
        """All records side by side, columns :attr:`COLUMNS` (for a generic robot, the
        q/v/r/u blocks have the robot's sizes)."""
        return np.column_stack([self.t, self.q, self.v, self.r, self.u, self.forces, self.d])

    def columns(self) -> list[str]:
        if self.q.shape[1] == 7 and self.r.shape[1] == 6 and self.u.shape[1] == 4:
            return list(self.COLUMNS)
        return (
            ["t"]
            + [f"q_{i}" for i in range(self.q.shape[1])]
            + [f"v_{i}" for i in range(self.v.shape[1])]
            + [f"r_{i}" for i in range(self.r.shape[1])]
            + [f"u_{i}" for i in range(self.u.shape[1])]
            + [f"f_{i}" for i in range(self.forces.shape[1])]
            + ["d"]
        )


def contact_check(
    t: np.ndarray, forces: np.ndarray, mu: float, *, normal_tol: float = 0.0
) -> dict[str, Any]:
    """Feasibility of contact forces: ``f_z > normal_tol`` and ``|f_x| <= mu f_z`` per foot.

    Parameters
    ----------
    t : (T,)
    forces : (T, 2 n_feet)
        ``[fx, fz]`` per foot, the force of the ground on the robot.
    mu : float
        Friction coefficient.

    Returns
    -------
    dict
        ``feasible`` (bool), ``first_violation_time`` (s or None), ``events`` (per foot
        and kind, the first time), ``min_normal_force`` [N], ``max_friction_ratio``
        (``max |f_x| / f_z``; > mu means slip).
    """
    t = np.asarray(t, dtype=float)
    F = np.asarray(forces, dtype=float)
    events = []
    first = None
    fz_min = math.inf
    ratio_max = 0.0
    for i in range(F.shape[1] // 2):
        fx, fz = F[:, 2 * i], F[:, 2 * i + 1]
        fz_min = min(fz_min, float(np.min(fz))) if fz.size else fz_min
        with np.errstate(divide="ignore", invalid="ignore"):
            ratio = np.where(fz > 0, np.abs(fx) / np.where(fz > 0, fz, 1.0), math.inf)
        ratio_max = max(ratio_max, float(np.max(ratio))) if ratio.size else ratio_max
        name = FOOT_NAMES[i] if i < len(FOOT_NAMES) else f"foot{i}"
        lift = np.flatnonzero(~(fz > normal_tol))
        slip = np.flatnonzero((fz > normal_tol) & (np.abs(fx) > mu * fz))
        for kind, idx in (("lift", lift), ("slip", slip)):
            if idx.size:
                tt = float(t[idx[0]])
                events.append({"foot": name, "kind": kind, "time": tt, "samples": int(idx.size)})
                first = tt if first is None else min(first, tt)
    events.sort(key=lambda e: e["time"])
    return {
        "feasible": not events,
        "first_violation_time": first,
        "events": events,
        "min_normal_force": fz_min,
        "max_friction_ratio": ratio_max,
        "friction": mu,
    }


def run_metrics(
    t: np.ndarray,
    r: np.ndarray,
    u: np.ndarray,
    u0: np.ndarray,
    ss_window: float,
) -> dict[str, Any]:
    """Steady-state error (mean ``||r||`` over the final window) and torque peaks."""
    t = np.asarray(t, dtype=float)
    rn = np.linalg.norm(r, axis=1)
    if t.size == 0:
        return {"ss_error": math.nan, "peak_torque": math.nan}
    keep = t >= t[-1] - ss_window - 1e-12
    return {
        "ss_error": float(np.mean(rn[keep])),
        "ss_window_s": [float(t[keep][0]), float(t[-1])],
        "r_final": float(rn[-1]),
        "r_peak": float(np.max(rn)),
        "peak_torque": float(np.max(np.abs(u))),
        "peak_torque_per_joint": np.max(np.abs(u), axis=0).tolist(),
        "peak_torque_feedback": float(np.max(np.abs(u - np.asarray(u0)[None, :]))),
    }


# ----------------------------------------------------------------------------- simulation
def _setup(model, scenario, robot=None):
    """True robot and consistent initial state of a scenario."""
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
    return robot_t, q0, q_init, v_init


def default_torque_limit(robot: ContactRobot, model) -> np.ndarray | None:
    """The motors' effort limits of a URDF robot (``None``: the flat quadruped, unlimited).

    Joints whose URDF gives no (or a non-finite) effort limit are unlimited (``inf``).
    """
    if is_flat_quadruped(model):
        return None
    eff = np.asarray(robot.model.effortLimit, dtype=float)[robot.actuated]
    eff = np.where(np.isfinite(eff) & (eff > 0) & (eff < 1e300), eff, np.inf)
    return None if np.all(np.isinf(eff)) else eff


def contact_wrenches(robot: ContactRobot, lam: np.ndarray) -> np.ndarray:
    """``[fx, fy, fz, mx, my, mz]`` per contact (ground on robot, world axes, at the
    contact frame), stacked: shape ``(6 n_contacts,)``."""
    return np.concatenate(robot.contact_forces(lam)) if robot.contacts else np.zeros(0)


def contact_check_wrench(
    t: np.ndarray,
    wrenches: np.ndarray,
    mu: float,
    names: list[str],
    soles: list[tuple[np.ndarray, np.ndarray, np.ndarray] | None] | None = None,
    *,
    normal_tol: float = 0.0,
) -> dict[str, Any]:
    """Feasibility of 3-D contact wrenches: lift, slip and (flat feet) tilt.

    Parameters
    ----------
    t : (T,)
    wrenches : (T, 6 n_contacts)
        :func:`contact_wrenches` per sample.
    mu : float
        Friction coefficient: a contact *slips* when ``hypot(fx, fy) > mu fz``.
    names : list of str
        Contact names (frames).
    soles : list of (R, center, half) or None
        Per flat foot its sole (orientation ``R`` of the contact frame, centre and half
        sizes in that frame): it *tilts* when the centre of pressure
        ``(-m_y / f_z, m_x / f_z)`` (for a level sole) leaves the sole. ``None``: point.

    Returns
    -------
    dict
        As :func:`contact_check`, events of kind ``lift`` (``f_z <= normal_tol``),
        ``slip`` and ``tilt``.
    """
    t = np.asarray(t, dtype=float)
    W = np.asarray(wrenches, dtype=float)
    nc = len(names)
    W = W.reshape(W.shape[0], nc, 6)
    events: list[dict] = []
    fz_min, ratio_max = math.inf, 0.0
    soles = soles or [None] * nc
    for i, name in enumerate(names):
        f, m = W[:, i, :3], W[:, i, 3:]
        fz = f[:, 2]
        ft = np.hypot(f[:, 0], f[:, 1])
        if fz.size:
            fz_min = min(fz_min, float(np.min(fz)))
            with np.errstate(divide="ignore", invalid="ignore"):
                ratio = np.where(fz > 0, ft / np.where(fz > 0, fz, 1.0), math.inf)
            ratio_max = max(ratio_max, float(np.max(ratio)))
        up = fz > normal_tol
        kinds = [("lift", np.flatnonzero(~up)), ("slip", np.flatnonzero(up & (ft > mu * fz)))]
        if soles[i] is not None:
            R, c, h = soles[i]
            with np.errstate(divide="ignore", invalid="ignore"):
                cop_w = np.column_stack([-m[:, 1] / np.where(up, fz, 1.0),
                                         m[:, 0] / np.where(up, fz, 1.0), np.zeros(fz.size)])
            cop = cop_w @ np.asarray(R)  # world offsets in the sole's axes (R^T p per row)
            out = (np.abs(cop[:, 0] - c[0]) > h[0]) | (np.abs(cop[:, 1] - c[1]) > h[1])
            kinds.append(("tilt", np.flatnonzero(up & out)))
        for kind, idx in kinds:
            if idx.size:
                events.append({"foot": name, "kind": kind, "time": float(t[idx[0]]),
                               "samples": int(idx.size)})
    events.sort(key=lambda e: e["time"])
    return {
        "feasible": not events,
        "first_violation_time": events[0]["time"] if events else None,
        "events": events,
        "min_normal_force": fz_min,
        "max_friction_ratio": ratio_max,
        "friction": mu,
    }


def robot_soles(robot: ContactRobot) -> list:
    """Per contact ``(R, center, half)`` of a flat foot's sole (``None`` for a point)."""
    so = robot.parameters.get("soles") or {}
    from hinfwalk.model.urdf import DEFAULT_SOLE

    c = np.asarray(so.get("center", DEFAULT_SOLE[0]), dtype=float)
    h = np.asarray(so.get("half_size", DEFAULT_SOLE[1]), dtype=float)
    return [(np.asarray(k.target_rotation), c, h) if k.kind == "flat" else None
            for k in robot.contacts]


def simulate_nonlinear(
    controller,
    model,
    scenario,
    *,
    rate: float = 1000.0,
    substeps: int = 1,
    baumgarte: tuple[float, float] | None = BAUMGARTE,
    project: bool = True,
    torque_limit: float | np.ndarray | None = None,
    initial_state: tuple[np.ndarray, np.ndarray] | None = None,
    stop_on_divergence: bool = True,
    delay_samples: int = 1,
) -> SimResult:
    """Closed loop of a controller on the nonlinear flat quadruped.

    Parameters
    ----------
    controller : Controller or ndarray
        The design (or a bare ``K``; ``K = 0`` applies ``u0``).
    model : ConstrainedLinearModel
        The controller's model (the flat quadruped's).
    scenario : Scenario or str
        See :mod:`hinfwalk.simulate.scenarios`.
    rate : float
        Control rate [Hz]; the integration step is ``1 / (rate * substeps)``.
    substeps : int
        Runge-Kutta steps per control period.
    baumgarte : (kp, kd) or None
        Baumgarte gains (see the module docstring).
    project : bool
        Project onto the constraint manifold after every step.
    torque_limit : float or array, optional
        Clip the torques to ``+-torque_limit`` (motor saturation); default: a URDF
        robot's effort limits (:func:`default_torque_limit`), none for the flat
        quadruped (the peak is reported instead); ``numpy.inf``: none.
    initial_state : (q, v), optional
        Start here instead of the scenario's state (it is projected onto the true
        constraints).
    stop_on_divergence : bool
        Stop when the robot falls (``max |dq| > 1``) or the dynamics become singular.
    delay_samples : {0, 1}
        Computation delay: with 1 (default, the assumption of the design's sampled-data
        certificate) the torque computed from the sample at ``t_k`` is applied over
        ``[t_{k+1}, t_{k+2})``; with 0 over ``[t_k, t_{k+1})``.

    Returns
    -------
    SimResult
        ``metrics`` holds ``ss_error``, ``peak_torque``, ``contact_feasible``,
        ``lift_or_slip_time``, ``contact`` (events), ``max_drift_position``,
        ``max_drift_velocity``, ``max_step_drift_position``, ``diverged``, ``wall_time_s``.
    """
    from hinfwalk.simulate.scenarios import resolve_run

    t_wall = time.perf_counter()
    scenario, rate = resolve_run(scenario, model, rate, delay_samples)
    substeps = int(substeps)
    if substeps < 1:
        raise InputError("substeps must be >= 1")
    robot, q0, q, v = _setup(model, scenario)
    if initial_state is not None:
        q, v = (np.asarray(a, dtype=float) for a in initial_state)
        q, v, _, _ = project_state(robot, q, v)
    flat = is_flat_quadruped(model)
    lim = default_torque_limit(robot, model) if torque_limit is None else torque_limit
    fb = make_feedback(controller, model, rate, robot.difference,
                       delay_samples=delay_samples, torque_limit=lim)
    if fb.u0.shape != (robot.nu,):
        raise InputError(f"model u0 has {fb.u0.size} entries, the robot {robot.nu} motors")

    n_steps = int(round(scenario.duration * rate))
    h = 1.0 / (rate * substeps)
    nv, nq = robot.nv, robot.nq
    T = n_steps + 1
    rec_t = np.zeros(T)
    rec_q, rec_v = np.zeros((T, nq)), np.zeros((T, nv))
    rec_r, rec_u = np.zeros((T, model.n_active)), np.zeros((T, robot.nu))
    rec_f = np.zeros((T, robot.n_constraints if flat else 6 * len(robot.contacts)))
    rec_d = np.zeros(T)
    bg = baumgarte

    kkt = _KKT(robot)

    def f(qq, vv, uu, tt):
        return kkt.dynamics(qq, vv, uu, bg, scenario.external_force(tt, nv))

    max_h = max_jv = 0.0
    max_step_h = max_step_jv = 0.0
    diverged = None
    k_end = n_steps
    for k in range(n_steps + 1):
        tk = k / rate
        u, r = fb(q, v)  # the torque held over [t_k, t_k+1): delay, law, clipping
        try:
            a1, lam = f(q, v, u, tk)
        except np.linalg.LinAlgError:
            diverged = {"time": tk, "reason": "singular contact dynamics"}
            k_end = k - 1
            break
        rec_t[k], rec_q[k], rec_v[k], rec_r[k], rec_u[k] = tk, q, v, r, u
        # flat quadruped: rows (x, z) per foot; else the 6-D wrench per contact
        rec_f[k] = lam if flat else contact_wrenches(robot, lam)
        rec_d[k] = scenario.disturbance_value(tk)
        dq_norm = float(np.max(np.abs(robot.difference(q0, q))))
        if not np.all(np.isfinite(q)) or dq_norm > DIVERGENCE_LIMIT:
            diverged = {"time": tk, "reason": f"max |q - q0| = {dq_norm:.3g} > {DIVERGENCE_LIMIT}"}
            k_end = k
            if stop_on_divergence:
                break
        if k == n_steps:
            break
        try:
            for j in range(substeps):
                ts = tk + j * h
                if j > 0:
                    a1, _ = f(q, v, u, ts)
                # classical RK4 on (q, v), q integrated in the tangent space
                k1q, k1v = v, a1
                q2, v2 = robot.integrate(q, 0.5 * h * k1q), v + 0.5 * h * k1v
                k2v, _ = f(q2, v2, u, ts + 0.5 * h)
                k2q = v2
                q3, v3 = robot.integrate(q, 0.5 * h * k2q), v + 0.5 * h * k2v
                k3v, _ = f(q3, v3, u, ts + 0.5 * h)
                k3q = v3
                q4, v4 = robot.integrate(q, h * k3q), v + h * k3v
                k4v, _ = f(q4, v4, u, ts + h)
                k4q = v4
                q = robot.integrate(q, h / 6.0 * (k1q + 2 * k2q + 2 * k3q + k4q))
                v = v + h / 6.0 * (k1v + 2 * k2v + 2 * k3v + k4v)
                hq, Jq = kkt.constraints(q)
                hres, jv = float(np.max(np.abs(hq))), float(np.max(np.abs(Jq @ v)))
                max_step_h, max_step_jv = max(max_step_h, hres), max(max_step_jv, jv)
                if project:
                    q, v, hres, jv = project_state(robot, q, v, kkt=kkt, hJ=(hq, Jq))
                max_h, max_jv = max(max_h, hres), max(max_jv, jv)
        except np.linalg.LinAlgError:
            diverged = {"time": tk, "reason": "singular contact dynamics"}
            k_end = k
            break
    sl = slice(0, k_end + 1)
    res = SimResult(
        engine="nonlinear",
        scenario=scenario.summary(),
        method=fb.method,
        t=rec_t[sl],
        q=rec_q[sl],
        v=rec_v[sl],
        r=rec_r[sl],
        u=rec_u[sl],
        forces=rec_f[sl],
        d=rec_d[sl],
    )
    metrics = run_metrics(res.t, res.r, res.u, fb.u0, scenario.ss_window)
    if flat:
        cc = contact_check(res.t, res.forces, scenario.friction)
    else:
        cc = contact_check_wrench(res.t, res.forces, scenario.friction,
                                  [c.frame for c in robot.contacts], robot_soles(robot))
    metrics.update(
        contact_feasible=cc["feasible"],
        lift_or_slip_time=cc["first_violation_time"],
        contact=cc,
        max_drift_position=max_h,
        max_drift_velocity=max_jv,
        max_drift=max(max_h, max_jv),
        max_step_drift_position=max_step_h,
        max_step_drift_velocity=max_step_jv,
        diverged=diverged is not None,
        divergence=diverged,
        completed=bool(diverged is None and res.t.size == n_steps + 1),
        rate_hz=rate,
        delay_samples=delay_samples,
        sampled_law=bool(fb.sampling),
        torque_limit=None if fb.torque_limit is None else fb.torque_limit.tolist(),
        substeps=substeps,
        integrator="RK4 fixed step, ZOH control",
        baumgarte=None if baumgarte is None else list(baumgarte),
        projection=project,
        wall_time_s=time.perf_counter() - t_wall,
    )
    if diverged is not None:
        metrics["ss_error"] = math.inf
    res.metrics = metrics
    res.extra = {"q0_model": q0, "u0_model": fb.u0, "targets": [c.target.tolist() for c in
                                                                 robot.contacts],
                 "contacts": [c.frame for c in robot.contacts]}
    return res
