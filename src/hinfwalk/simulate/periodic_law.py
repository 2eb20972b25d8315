"""The periodic law of a gait's gains and its phase clock (``docs/walking.md``, section
*Walking in the engines*; the engines that run it are :mod:`hinfwalk.simulate.periodic`).

:class:`PeriodicLaw` holds the per-knot gains and the reference; its phase clock, the
sample of delay and the re-planned footholds of a run are ``_Clock``. The law is read
from a ``controller.json`` (:func:`load_periodic`) or designed in memory along a gait
(:func:`design_law`).
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pinocchio as pin

from hinfwalk.errors import InputError

__all__ = ["PeriodicLaw", "load_periodic", "design_law"]


@dataclass
class PeriodicLaw:
    """The per-knot law of a periodic controller (module text).

    Attributes
    ----------
    K : ndarray, shape (N, nu, n_max)
        Gains on the active states (zero-padded beyond ``n_active[k]``).
    K_u : ndarray, shape (N, nu, nu)
        Gains on the held torque deviation.
    N : ndarray, shape (N, 2 nv, n_max)
        Active bases ``r = N_k^T dx``.
    n_active : ndarray of int
    q, v, u : ndarray
        Reference per knot (one period).
    contact : ndarray of bool, shape (N, n_legs)
    shift : ndarray (3,)
        Base translation per period (the stride).
    rate : float
    torque_limit : ndarray or None
    delay_samples : {0, 1}
        With 0 the torque computed from sample ``j`` is applied at once (not the
        design's loop; for comparison only).
    method : str
    """

    K: np.ndarray
    K_u: np.ndarray
    N: np.ndarray
    n_active: np.ndarray
    q: np.ndarray
    v: np.ndarray
    u: np.ndarray
    contact: np.ndarray
    shift: np.ndarray
    rate: float
    torque_limit: np.ndarray | None = None
    delay_samples: int = 1
    method: str = "periodic"
    certificate: dict = field(default_factory=dict)
    K_rho: np.ndarray | None = None  #: (N, nu, m_max) gains on the stance feet's errors
    #: measure ``r`` from the velocity projected onto the scheduled contacts' constrained
    #: motion (their plastic-impact map), as the design's coordinates assume
    project_velocity: bool = True
    #: contact events (``_Clock``): a foot scheduled in stance that is not touching (a
    #: late touchdown, or a stance foot that lost the ground) keeps descending at
    #: ``descent_speed`` toward its planned foothold, and a descending swing foot that
    #: touches the ground while its plan is still ``early_height`` above it (an early
    #: touchdown) is held where it landed, pressing with ``press_force``: that leg's
    #: torques are a foot impedance (``leg_stiffness``, ``leg_damping``) with its gravity
    #: torque instead of the periodic law's; ``False``: the periodic law on every leg
    contact_events: bool = True
    descent_speed: float = 0.6  #: [m/s]
    early_height: float = 0.003  #: [m]
    leg_stiffness: float = 400.0  #: [N/m]
    leg_damping: float = 20.0  #: [N s/m]
    press_force: float = 10.0  #: [N]

    @property
    def knots(self) -> int:
        return int(self.q.shape[0])

    @property
    def period(self) -> float:
        return self.knots / self.rate

    def knot(self, j: int) -> int:
        """The knot of sample ``j`` (the phase clock)."""
        return int(j) % self.knots

    def reference(self, j: int, offset: np.ndarray | None = None
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(q_ref, v_ref, u_ref)`` of sample ``j`` (knot moved by whole strides, and by
        ``offset`` [m, world axes], the re-planned footholds' shift)."""
        k = self.knot(j)
        c = int(j) // self.knots
        q = self.q[k].copy()
        q[:3] += c * self.shift
        if offset is not None:
            q[:3] += offset
        return q, self.v[k], self.u[k]

    def deviation(self, model, j: int, q: np.ndarray, v: np.ndarray,
                  offset: np.ndarray | None = None) -> np.ndarray:
        """``dx = [v - v_ref; difference(q_ref, q)]`` at sample ``j``."""
        qr, vr, _ = self.reference(j, offset)
        return np.concatenate([v - vr, pin.difference(model, qr, q)])

    def active(self, model, j: int, q: np.ndarray, v: np.ndarray,
               offset: np.ndarray | None = None) -> np.ndarray:
        """The active states ``r_j = N_k^T dx_j`` (length ``n_active[k]``)."""
        k = self.knot(j)
        n = int(self.n_active[k])
        return self.N[k][:, :n].T @ self.deviation(model, j, q, v, offset)

    def clip(self, u: np.ndarray) -> np.ndarray:
        return u if self.torque_limit is None else np.clip(u, -self.torque_limit,
                                                           self.torque_limit)

    def next_torque(self, j: int, r: np.ndarray, u_held: np.ndarray,
                    rho: np.ndarray | None = None) -> np.ndarray:
        """``u_{j+1}`` from ``r_j``, the torque held over ``[t_j, t_{j+1})`` and (with
        ``K_rho``) the stance feet's position errors ``rho_j``."""
        k = self.knot(j)
        n = int(self.n_active[k])
        u_next = self.u[self.knot(j + 1)]
        u = u_next + self.K[k][:, :n] @ r + self.K_u[k] @ (u_held - self.u[k])
        if self.K_rho is not None and rho is not None and rho.size:
            u = u + self.K_rho[k][:, : rho.size] @ rho
        return self.clip(u)

    def feedforward_only(self) -> PeriodicLaw:
        """The same reference with no feedback (``K = 0``, ``K_u = 0``)."""
        import dataclasses

        return dataclasses.replace(self, K=np.zeros_like(self.K), K_u=np.zeros_like(self.K_u),
                                   method="feedforward", certificate={}, K_rho=None)

    def constrained_velocity(self, robot, j: int, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        """``v`` projected onto the motion allowed by the contacts scheduled at sample ``j``:
        ``(I - H^-1 J^T (J H^-1 J^T)^-1 J) v``, the plastic-impact map of those contacts.

        The design's coordinates ``dx = N_k r + M_k rho`` hold on the constrained motion,
        and its touchdown map is this impact; a compliant contact (MuJoCo's) spreads the
        impact over milliseconds, and measured during it ``v`` still has the landing
        feet's approach speed, which ``N_k^T`` would read as a large active error
        (``docs/walking.md``, section *The measured velocity*). On a velocity the
        contacts allow it is the identity."""
        legs = self.contact[self.knot(j)]
        if not legs.any():
            return v
        J = _stance_jacobian(robot, legs, q)
        H = robot.mass_matrix(q)
        HiJt = np.linalg.solve(H, J.T)
        return v - HiJt @ np.linalg.solve(J @ HiJt, J @ v)


def _stance_jacobian(robot, legs: np.ndarray, q: np.ndarray) -> np.ndarray:
    """The world-frame translation Jacobian of the feet ``legs`` (rows stacked per foot)."""
    model, data = robot.model, robot.data
    pin.computeJointJacobians(model, data, q)
    pin.updateFramePlacements(model, data)
    rows = []
    for i in np.flatnonzero(legs):
        fid = robot.frame_ids[i]
        rows.append(pin.getFrameJacobian(model, data, fid, pin.LOCAL_WORLD_ALIGNED)[:3])
    return np.vstack(rows)


def _second_half_of_swing(contact: np.ndarray) -> np.ndarray:
    """Per knot and leg: in swing, and nearer its touchdown than its liftoff (a foot that
    has just lifted is not landing)."""
    N, nleg = contact.shape
    out = np.zeros_like(contact)
    for i in range(nleg):
        c = contact[:, i]
        if c.all() or not c.any():
            continue
        for k in range(N):
            if c[k]:
                continue
            since = next(d for d in range(1, N + 1) if c[(k - d) % N])
            until = next(d for d in range(1, N + 1) if c[(k + d) % N])
            out[k, i] = until < since
    return out


class _Clock:
    """The phase clock, the delay, the contact events and the re-planned footholds of a
    run.

    The clock is time-based: sample ``j`` is knot ``j mod N`` of stride ``j div N``. With
    ``law.contact_events`` and the feet's contacts measured, the legs whose measured
    contact disagrees with the schedule at the torque's knot get a foot impedance instead
    of the periodic law (``docs/walking.md``, section *Contact events*):

    * late (scheduled in stance at this sample and the next, not touching):
      ``f = K_p [x_td - x, y_td - y, 0] +
      K_d ([0, 0, -descent_speed] - v_foot)``, toward the planned foothold and down;
    * early (in the second half of its swing, touching, its plan still above
      ``early_height``): ``f = K_p (p_touch - p) - K_d v_foot - [0, 0, press_force]``,
      held where it landed;

    the leg's torques ``g_leg(q) + J_legᵀ f`` (its gravity torque and the foot force by
    its Jacobian). The other legs keep the periodic law.

    With ``replan`` the reference is shifted by the mean over the legs of each leg's
    foothold error (its measured foot position less the reference's, taken at the leg's
    latest scheduled stance sample, relative to the unshifted reference): the stance
    feet's common position error, which the law on the active states alone does not
    correct (``docs/walking.md``, section *Re-planned footholds*).
    """

    def __init__(self, law: PeriodicLaw, robot, replan: bool = True) -> None:
        self.law, self.robot, self.model = law, robot, robot.model
        self.u_held = law.clip(law.u[0].copy())
        self.feet_law = law.K_rho is not None and bool(np.any(law.K_rho))
        self.replan = replan and not self.feet_law  # a law on rho corrects the feet itself
        self.ref_feet = np.array([robot.contact_positions(qk) for qk in law.q])
        nleg = law.contact.shape[1]
        self.errors = np.zeros((nleg, 3))
        self.offset = np.zeros(3)
        self.descending = _second_half_of_swing(law.contact)
        # per knot and leg: the planned foothold of the leg's next (or current) stance
        N = law.knots
        self.foothold = np.zeros((N, nleg, 3))
        for i in range(nleg):
            c = law.contact[:, i]
            for k in range(N):
                d = next((d for d in range(N) if c[(k + d) % N]), 0)
                self.foothold[k, i] = self.ref_feet[(k + d) % N, i] + \
                    ((k + d) // N) * law.shift
        self.touch = np.full((nleg, 3), np.nan)  # where an early foot landed
        self.events: list[dict] = []
        self.mode = np.zeros(nleg, dtype=int)  # per leg: 0 law, 1 late, -1 early

    def _legs(self, j: int, q: np.ndarray, v: np.ndarray, touching, u: np.ndarray
              ) -> np.ndarray:
        """The torque ``u`` for knot ``j + 1`` with the contact events' legs replaced."""
        law = self.law
        k1 = law.knot(j + 1)
        touching = np.asarray(touching, dtype=bool)
        sched = law.contact[k1]
        k0 = law.knot(j)
        # late: in stance at this knot already (a foot scheduled to land at the next knot
        # cannot have been sensed yet) and not touching: a late touchdown, or a stance
        # foot that lost the ground (it is pushed back down too; keeping the law on such
        # a foot made the robust design fall on every terrain seed in MuJoCo)
        late = sched & law.contact[k0] & ~touching
        plan_z = self.ref_feet[k1, :, 2]
        early = ~sched & touching & self.descending[k1] & (plan_z > law.early_height)
        mode = np.where(late, 1, np.where(early, -1, 0))
        for i in np.flatnonzero(mode != self.mode):
            if mode[i]:
                self.events.append({"kind": "late foot" if mode[i] > 0 else "early foot",
                                    "leg": self.robot.contacts[i].frame,
                                    "time": (j + 1) / law.rate})
        self.mode = mode
        if not mode.any():
            self.touch[:] = np.nan
            return u
        model, data = self.model, self.robot.data
        pin.computeJointJacobians(model, data, q)
        pin.updateFramePlacements(model, data)
        grav = pin.computeGeneralizedGravity(model, data, q)
        feet = np.asarray(self.robot.contact_positions(q), dtype=float)
        u = u.copy()
        nv6 = model.nv - law.u.shape[1]  # the unactuated base's velocity coordinates
        shift = (int(j + 1) // law.knots) * law.shift + (self.offset if self.replan else 0.0)
        for i in np.flatnonzero(mode):
            J = pin.getFrameJacobian(model, data, self.robot.frame_ids[i],
                                     pin.LOCAL_WORLD_ALIGNED)[:3]
            cols = np.flatnonzero(np.abs(J[:, nv6:]).sum(axis=0) > 1e-12) + nv6
            vf = J @ v
            if mode[i] > 0:
                target = self.foothold[k1, i] + shift
                f = law.leg_stiffness * np.array([target[0] - feet[i, 0],
                                                  target[1] - feet[i, 1], 0.0]) + \
                    law.leg_damping * (np.array([0.0, 0.0, -law.descent_speed]) - vf)
            else:
                if np.isnan(self.touch[i, 0]):
                    self.touch[i] = feet[i]
                f = law.leg_stiffness * (self.touch[i] - feet[i]) - law.leg_damping * vf
                f[2] -= law.press_force
            u[cols - nv6] = grav[cols] + J[:, cols].T @ f
        self.touch[mode >= 0] = np.nan
        return law.clip(u)

    def __call__(self, j: int, q: np.ndarray, v: np.ndarray, touching=None):
        """``(u_j, r_j)``: the torque over ``[t_j, t_{j+1})`` and the active states;
        ``touching``: the feet measured in contact (the contact events' sensors)."""
        law = self.law
        k = law.knot(j)
        if self.replan:
            legs = np.flatnonzero(law.contact[k])
            if legs.size:
                feet = np.asarray(self.robot.contact_positions(q), dtype=float)
                ref = self.ref_feet[k] + (int(j) // law.knots) * law.shift
                self.errors[legs] = feet[legs] - ref[legs]
                self.offset = self.errors.mean(axis=0)
        off = self.offset if self.replan else None
        v_meas = v
        if law.project_velocity:
            v = law.constrained_velocity(self.robot, j, q, v)
        r = law.active(self.model, j, q, v, off)
        rho = None
        if self.feet_law:
            legs = np.flatnonzero(law.contact[k])
            feet = np.asarray(self.robot.contact_positions(q), dtype=float)
            ref = self.ref_feet[k] + (int(j) // law.knots) * law.shift
            rho = (feet[legs] - ref[legs]).ravel()
        if law.delay_samples == 0:
            n = int(law.n_active[k])
            u = law.clip(law.u[k] + law.K[k][:, :n] @ r)
            return u, r
        u = self.u_held
        self.u_held = law.next_torque(j, r, u, rho)
        if law.contact_events and touching is not None:
            self.u_held = self._legs(j, q, v_meas, touching, self.u_held)
        return u, r


def load_periodic(controller: str | Path, *, torque_limit=None) -> tuple[PeriodicLaw, object]:
    """The :class:`PeriodicLaw` of a ``controller.json`` with a ``periodic`` entry, and its
    :class:`~hinfwalk.gait.Gait`.

    Raises
    ------
    InputError
        If the controller is not periodic or its files are missing.
    """
    from hinfwalk.gait.reference import load_gait

    path = Path(controller)
    if path.is_dir():
        path = path / "controller.json"
    if not path.is_file():
        raise InputError(f"no controller file {path}")
    data = json.loads(path.read_text())
    per = data.get("periodic")
    if not per:
        raise InputError(f"{path} is not a periodic controller (no 'periodic' entry: design "
                         "it with 'hinfwalk design --gait')")
    gfile = path.parent / per["gains"]
    if not gfile.is_file():
        raise InputError(f"the periodic controller's gains {gfile} are missing")
    gpath = Path(per["gait"])
    if not gpath.exists():
        gpath = Path(data.get("options", {}).get("gait", ""))
    if not gpath.exists():
        raise InputError(f"the periodic controller's gait {per['gait']} is missing")
    g = load_gait(gpath)
    z = np.load(gfile)
    if z["K"].shape[0] != g.knots:
        raise InputError(f"{gfile} has {z['K'].shape[0]} knots, the gait {g.knots}")
    law = PeriodicLaw(
        K=z["K"], K_u=z["K_u"], N=z["N"], n_active=z["n_active"], q=g.q, v=g.v, u=g.u,
        contact=g.contact, shift=np.asarray(g.q_end[:3] - g.q[0][:3], dtype=float),
        rate=float(per["rate_hz"]), torque_limit=torque_limit,
        method=f"periodic {data.get('method', '')}".strip(),
        certificate=data.get("certificate", {}),
        K_rho=z["K_rho"] if "K_rho" in z.files and np.any(z["K_rho"]) else None,
    )
    return law, g


def design_law(g, method: str, *, lin=None, torque_limit=None,
               gamma_margin: float | None = None, realizations: int = 100) -> PeriodicLaw:
    """The :class:`PeriodicLaw` of a periodic design along gait ``g`` in memory (what
    ``hinfwalk design --gait`` writes, without the files): ``method`` one of ``clqr``,
    ``hinf`` (the static states exogenous) or ``clqr-feedback``, ``hinf-feedback``
    (``--static-states feedback``: the stance feet's errors fed back), or ``robust``,
    ``robust-feedback`` (the robust periodic design, checked on ``realizations``
    realizations of the per-knot uncertainty: ``certificate['extra']['periodic']
    ['realizations']``, as ``hinfwalk design --method robust``). ``lin``: the gait's
    linearization when already computed. ``gamma_margin``: the H-infinity gains at
    ``(1 + gamma_margin)`` times the least gamma (default
    :data:`~hinfwalk.design.periodic.GAMMA_MARGIN`, as ``hinfwalk design``).
    ``certificate['extra']['periodic']`` holds the Floquet radii and the lifted norm."""
    from hinfwalk.design import periodic as per
    from hinfwalk.gait.linear import linearize_gait

    base, _, static = method.partition("-")
    static = static or "exogenous"
    if base not in ("clqr", "hinf", "robust") or static not in ("exogenous", "feedback"):
        raise InputError(f"unknown periodic method {method!r} (clqr, hinf, robust, "
                         "clqr-feedback, hinf-feedback, robust-feedback)")
    if lin is None:
        lin = linearize_gait(g)
    plant = per.periodic_plant(lin, static=static)
    robust = None
    if base == "clqr":
        _, K, _ = per.periodic_dlqr(plant)
        gamma = None
    elif base == "robust":
        from hinfwalk.design import periodic_robust as pr

        gn, _, _, ninfo = per.periodic_hinf(plant)
        unc = pr.fit_gait_uncertainty(g, lin)
        if static == "feedback":
            unc = pr.feedback_uncertainty(unc, plant)
        gamma, K, _, rinfo = pr.robust_periodic_hinf(plant, unc,
                                                     nominal=(gn, ninfo["gamma_lower"]))
        robust = {"realizations": pr.check_realizations(plant, unc, K, gamma,
                                                        count=realizations),
                  "uncertainty": unc.info, "gamma_nominal": float(gn),
                  "eps": float(rinfo["eps"])}
    else:
        gamma, K, _, _ = per.periodic_hinf(
            plant, margin=per.GAMMA_MARGIN if gamma_margin is None else gamma_margin)
    cert = per.periodic_certificate(plant, K, gamma_hint=gamma)
    cert["gamma"] = float(cert["lifted_hinf_norm"] if gamma is None else gamma)
    if robust is not None:
        cert.update(robust)
    n = lin.n_active
    nu = plant.nu
    N_ = len(K)
    nmax, mmax = int(n.max()), int(lin.n_static.max())
    Kp, Kr = np.zeros((N_, nu, nmax)), np.zeros((N_, nu, mmax))
    Np = np.zeros((N_, lin.N[0].shape[0], nmax))
    for k in range(N_):
        Kp[k, :, : n[k]] = K[k][:, : n[k]]
        rest = K[k][:, n[k] + nu:]
        Kr[k, :, : rest.shape[1]] = rest
        Np[k, :, : n[k]] = lin.N[k]
    return PeriodicLaw(
        K=Kp, K_u=np.array([K[k][:, n[k]: n[k] + nu] for k in range(N_)]), N=Np,
        n_active=n, q=g.q, v=g.v, u=g.u, contact=g.contact,
        shift=np.asarray(g.q_end[:3] - g.q[0][:3], dtype=float), rate=float(g.rate),
        torque_limit=torque_limit, method=f"periodic {method}",
        certificate={"extra": {"periodic": cert}}, K_rho=Kr if static == "feedback" else None,
    )
