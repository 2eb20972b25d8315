"""A rigid-body robot in contact: Pinocchio model, contact frames, constrained dynamics.

:class:`ContactRobot` is the one code path shared by the built-in flat quadruped
and URDF robots. It wraps a ``pinocchio.Model`` (what the robot is) and knows

* which generalized velocities are actuated (selection matrix ``S``, ``nv x nu``),
* which frames touch the ground and how (the rows of each contact's linear and,
  for flat feet, angular velocity that the contact fixes),
* the ground positions (and, for flat feet, orientations) the model assumes.

The constrained dynamics (Section 3 of the paper) are the KKT system::

    [ H  -J^T ] [ qdd ]   [ S tau - V(q, v) v - g(q) ]
    [ J   0   ] [ lam ] = [ -Jdot v                  ]

solved with numpy (Pinocchio's own ``forwardDynamics`` with constraints exists,
but solving the small KKT system by hand keeps the same equations for the
linearization, the simulation and the statics, and gives the multipliers in the
sign convention of the paper: ``J^T lam`` is the contact force on the robot).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin

from hinfwalk.errors import RobotError

__all__ = ["Contact", "ContactRobot"]

_LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED


@dataclass(frozen=True)
class Contact:
    """One contact: a frame, the rows of its spatial velocity it fixes, and its ground target.

    Attributes
    ----------
    frame : str
        Frame name in the Pinocchio model.
    rows : tuple of int
        Rows of the 6-D spatial velocity ``[linear; angular]`` (LOCAL_WORLD_ALIGNED) that
        the contact constrains: ``(0, 2)`` for a point foot of a planar robot in the
        x-z plane, ``(0, 1, 2)`` for a point foot in space, ``(0, .., 5)`` for a flat foot.
    target : ndarray, shape (3,)
        Ground position of the contact point assumed by the model (world frame).
    target_rotation : ndarray, shape (3, 3)
        Foot orientation assumed by the model (used by flat feet only).
    """

    frame: str
    rows: tuple[int, ...]
    target: np.ndarray
    target_rotation: np.ndarray = field(default_factory=lambda: np.eye(3))

    @property
    def kind(self) -> str:
        return "flat" if len(self.rows) == 6 else "point"


class ContactRobot:
    """A Pinocchio robot with contact constraints.

    Parameters
    ----------
    model : pinocchio.Model
        The multibody model.
    contacts : list of Contact
        The contacts, in the order of the constraint rows (front leg first).
    actuated : ndarray of bool, shape (nv,)
        Which velocity coordinates carry a motor torque; the rest form the
        unactuated (floating) base.
    name : str
        Robot name.
    parameters : dict
        Physical parameters (for reports and model.json).

    Raises
    ------
    RobotError
        If a contact frame does not exist or ``actuated`` has the wrong size.
    """

    def __init__(
        self,
        model: pin.Model,
        contacts: list[Contact],
        actuated: np.ndarray,
        name: str = "robot",
        parameters: dict | None = None,
    ) -> None:
        self.model = model
        self.data = model.createData()
        self.name = name
        self.parameters = dict(parameters or {})
        actuated = np.asarray(actuated, dtype=bool)
        if actuated.shape != (model.nv,):
            raise RobotError(
                f"'actuated' must have one flag per velocity coordinate, shape ({model.nv},); "
                f"got {actuated.shape}"
            )
        self.actuated = actuated
        self.S = np.eye(model.nv)[:, actuated]
        self.contacts = list(contacts)
        self.frame_ids = []
        for c in self.contacts:
            if not model.existFrame(c.frame):
                frames = [f.name for f in model.frames]
                near = ", ".join(f for f in frames if f and not f.startswith("universe"))[:400]
                raise RobotError(f"contact frame '{c.frame}' is not in the model; frames: {near}")
            self.frame_ids.append(model.getFrameId(c.frame))
        self.n_constraints = sum(len(c.rows) for c in self.contacts)

    # sizes ----------------------------------------------------------------
    @property
    def nq(self) -> int:
        return self.model.nq

    @property
    def nv(self) -> int:
        return self.model.nv

    @property
    def nu(self) -> int:
        return int(self.actuated.sum())

    def with_contacts(self, contacts: list[Contact]) -> ContactRobot:
        """Same robot, other contact targets."""
        return ContactRobot(self.model, contacts, self.actuated, self.name, self.parameters)

    def with_model(
        self, model: pin.Model, q: np.ndarray | None = None, parameters: dict | None = None
    ) -> ContactRobot:
        """The same robot (actuation, contact frames and rows, name) on another ``model``.

        For a Pinocchio model of the same kinematic tree with other lengths or inertias
        (an uncertainty sample): cheaper than a new :class:`ContactRobot`, which looks
        the frames up again.

        Parameters
        ----------
        model : pinocchio.Model
            Same joints and frames as ``self.model``.
        q : ndarray, optional
            A configuration: the contact targets (and flat feet's orientations) become
            the contact frames' placements at ``q``. Default: the targets are kept.
        parameters : dict, optional
            The new robot's parameters (default: a copy of this robot's).

        Raises
        ------
        RobotError
            If ``model`` has other sizes or frames.
        """
        old = self.model
        if (model.nq, model.nv, model.njoints, model.nframes) != (
            old.nq, old.nv, old.njoints, old.nframes
        ):
            raise RobotError(
                f"with_model: the model has nq={model.nq}, nv={model.nv}, "
                f"{model.njoints} joints, {model.nframes} frames; this robot's has nq={old.nq}, "
                f"nv={old.nv}, {old.njoints} joints, {old.nframes} frames"
            )
        # this robot's attributes (the frames not looked up again), without its cached
        # derivative work space, on the new model with a work space of its own
        new = object.__new__(type(self))
        new.__dict__.update((k, v) for k, v in self.__dict__.items()
                            if not k.startswith("_derivatives"))
        new.model, new.data = model, model.createData()
        new.parameters = dict(self.parameters if parameters is None else parameters)
        new.contacts, new.frame_ids = list(self.contacts), list(self.frame_ids)
        if q is not None:
            pin.framesForwardKinematics(model, new.data, q)
            oMf = new.data.oMf
            new.contacts = [
                Contact(c.frame, c.rows, oMf[fid].translation.copy(),
                        oMf[fid].rotation.copy() if c.kind == "flat" else c.target_rotation)
                for c, fid in zip(self.contacts, self.frame_ids, strict=True)
            ]
        return new

    # kinematics -------------------------------------------------------------
    def frame_placements(self, q: np.ndarray) -> list[pin.SE3]:
        pin.framesForwardKinematics(self.model, self.data, q)
        return [self.data.oMf[i].copy() for i in self.frame_ids]

    def contact_positions(self, q: np.ndarray) -> np.ndarray:
        """World positions of the contact frames, shape (n_contacts, 3)."""
        return np.array([M.translation for M in self.frame_placements(q)])

    def constraint_residual(self, q: np.ndarray) -> np.ndarray:
        """``h(q)``: the constrained rows of (contact placement - target), stacked."""
        out = []
        for c, M in zip(self.contacts, self.frame_placements(q), strict=True):
            err = np.zeros(6)
            err[:3] = M.translation - c.target
            if c.kind == "flat":
                err[3:] = pin.log3(c.target_rotation.T @ M.rotation)
            out.append(err[list(c.rows)])
        return np.concatenate(out) if out else np.zeros(0)

    def constraint_jacobian(self, q: np.ndarray) -> np.ndarray:
        """``J = dh/dq`` (in the tangent space: ``J v`` is the constrained contact velocity)."""
        pin.computeJointJacobians(self.model, self.data, q)
        pin.updateFramePlacements(self.model, self.data)
        rows = []
        for c, fid in zip(self.contacts, self.frame_ids, strict=True):
            Jf = pin.getFrameJacobian(self.model, self.data, fid, _LWA)
            rows.append(Jf[list(c.rows), :])
        return np.vstack(rows) if rows else np.zeros((0, self.nv))

    def constraint_drift(self, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        """``Jdot v``: constrained rows of the contacts' classical acceleration at ``qdd = 0``."""
        pin.forwardKinematics(self.model, self.data, q, v, np.zeros(self.nv))
        pin.updateFramePlacements(self.model, self.data)
        out = []
        for c, fid in zip(self.contacts, self.frame_ids, strict=True):
            acc = pin.getFrameClassicalAcceleration(self.model, self.data, fid, _LWA)
            out.append(np.concatenate([acc.linear, acc.angular])[list(c.rows)])
        return np.concatenate(out) if out else np.zeros(0)

    # dynamics -----------------------------------------------------------------
    def mass_matrix(self, q: np.ndarray) -> np.ndarray:
        H = pin.crba(self.model, self.data, q)
        return np.triu(H) + np.triu(H, 1).T

    def gravity(self, q: np.ndarray) -> np.ndarray:
        return pin.computeGeneralizedGravity(self.model, self.data, q).copy()

    def bias(self, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        """``V(q, v) v + g(q)``."""
        return pin.nonLinearEffects(self.model, self.data, q, v).copy()

    def constrained_dynamics(
        self,
        q: np.ndarray,
        v: np.ndarray,
        tau: np.ndarray,
        *,
        baumgarte: tuple[float, float] | None = None,
        external: np.ndarray | None = None,
    ) -> tuple[np.ndarray, np.ndarray]:
        """Accelerations and contact multipliers from the KKT system.

        Parameters
        ----------
        q, v : ndarray
            Configuration (size nq) and velocity (size nv).
        tau : ndarray, shape (nu,)
            Joint torques.
        baumgarte : (kp, kd), optional
            Baumgarte stabilization: the acceleration constraint becomes
            ``J qdd + Jdot v = -kd J v - kp h(q)`` (used by the nonlinear simulation).
        external : ndarray, shape (nv,), optional
            Extra generalized force (e.g. a push on the body).

        Returns
        -------
        qdd : ndarray, shape (nv,)
        lam : ndarray, shape (n_constraints,)
            ``J^T lam`` is the generalized contact force.
        """
        H = self.mass_matrix(q)
        rhs_dyn = self.S @ tau - self.bias(q, v)
        if external is not None:
            rhs_dyn = rhs_dyn + external
        J = self.constraint_jacobian(q)
        gamma = -self.constraint_drift(q, v)
        if baumgarte is not None:
            kp, kd = baumgarte
            gamma = gamma - kd * (J @ v) - kp * self.constraint_residual(q)
        k = J.shape[0]
        kkt = np.block([[H, -J.T], [J, np.zeros((k, k))]])
        sol = np.linalg.solve(kkt, np.concatenate([rhs_dyn, gamma]))
        return sol[: self.nv], sol[self.nv :]

    def contact_forces(self, lam: np.ndarray) -> list[np.ndarray]:
        """Split the multipliers into one 6-D [force; torque] per contact (unconstrained rows 0)."""
        out, i = [], 0
        for c in self.contacts:
            w = np.zeros(6)
            w[list(c.rows)] = lam[i : i + len(c.rows)]
            i += len(c.rows)
            out.append(w)
        return out

    # tangent-space helpers ------------------------------------------------------
    def integrate(self, q: np.ndarray, dq: np.ndarray) -> np.ndarray:
        return pin.integrate(self.model, q, dq)

    def difference(self, q0: np.ndarray, q1: np.ndarray) -> np.ndarray:
        return pin.difference(self.model, q0, q1)
