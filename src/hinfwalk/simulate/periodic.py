"""A periodic controller on the robot engines: a gait's gains per knot, on a phase clock.

The law of a periodic design (``hinfwalk design --gait``; ``docs/walking.md``, section
*Walking in the engines*) runs on a **time-based phase clock** at the controller's rate:
sample ``j`` is knot ``k = j mod N`` of cycle ``c = j div N``, whatever the feet do (a
touchdown measured early or late is reported, the clock is not reset). The reference of
sample ``j`` is the gait's knot ``k`` moved forward by ``c`` strides. With the one
sample of delay the torque held over ``[t_j, t_{j+1})`` is ``u_j``, computed at sample
``j - 1``:

    u_{j+1} = u_ref[k+1] + K_k r_j + K_u,k (u_j - u_ref[k]),   r_j = N_k^T dx_j,

``dx_j = [v_c - v_ref; difference(q_ref, q)]`` (Pinocchio's tangent-space difference at
the knot; ``v_c`` the measured velocity after the plastic-impact map of the contacts
scheduled at the knot, :meth:`PeriodicLaw.constrained_velocity`), clipped to the URDF's
effort limits (the clipped value is the one held and fed back through ``K_u``). ``K = 0``
is the feed-forward-only law (``u_ref`` alone).

Two engines run it, with the same :class:`WalkOptions` (:func:`simulate_walk`):

* :func:`simulate_periodic_nonlinear`: the constrained (KKT) dynamics by Lie-group RK4
  (:func:`~hinfwalk.simulate.rk4.rk4_step`) with the contact set switched on the gait's
  schedule: a foot that lands at sample ``j`` becomes a contact where it is
  horizontally, at the ground's height there (the state projected onto it by
  :func:`~hinfwalk.simulate.constrained.project_state`), with the plastic impact on the
  velocity; a foot that lifts leaves the set. The feet cannot slip or lift in these
  dynamics: a stance foot whose contact force pulls (``f_n < 0``) is reported as a lift,
  one whose force leaves the friction cone as a slip.
* :func:`simulate_periodic_mujoco`: MuJoCo on the MJCF generated from the Pinocchio
  model (:func:`~hinfwalk.simulate.mjcf.robot_mjcf`), friction as given; lift and slip
  are then real and measured.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pinocchio as pin

from hinfwalk.errors import InputError

__all__ = [
    "PeriodicLaw",
    "load_periodic",
    "design_law",
    "WalkRun",
    "Ground",
    "WalkOptions",
    "simulate_walk",
    "simulate_periodic_nonlinear",
    "simulate_periodic_mujoco",
    "walk_metrics",
]

#: Fall: base height below this fraction of its nominal, or roll/pitch beyond FALL_TILT.
FALL_HEIGHT = 0.5
FALL_TILT = 0.6  # rad
#: A scheduled touchdown whose foot is higher than this above the ground is late [m].
TOUCHDOWN_TOL = 0.005
#: A swing foot this far below the ground has met it (nonlinear engine) [m].
EARLY_DEPTH = 1e-4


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
        return PeriodicLaw(np.zeros_like(self.K), np.zeros_like(self.K_u), self.N,
                           self.n_active, self.q, self.v, self.u, self.contact, self.shift,
                           self.rate, self.torque_limit, self.delay_samples, "feedforward",
                           {}, None, self.project_velocity)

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


class _Clock:
    """The phase clock, the delay and the re-planned footholds of a run.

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
        self.ref_feet = np.array([robot.contact_positions(qk) for qk in law.q]) \
            if (self.replan or self.feet_law) else None
        nleg = law.contact.shape[1]
        self.errors = np.zeros((nleg, 3))
        self.offset = np.zeros(3)

    def __call__(self, j: int, q: np.ndarray, v: np.ndarray):
        """``(u_j, r_j)``: the torque over ``[t_j, t_{j+1})`` and the active states."""
        law = self.law
        if self.replan:
            k = law.knot(j)
            legs = np.flatnonzero(law.contact[k])
            if legs.size:
                feet = np.asarray(self.robot.contact_positions(q), dtype=float)
                ref = self.ref_feet[k] + (int(j) // law.knots) * law.shift
                self.errors[legs] = feet[legs] - ref[legs]
                self.offset = self.errors.mean(axis=0)
        off = self.offset if self.replan else None
        if law.project_velocity:
            v = law.constrained_velocity(self.robot, j, q, v)
        r = law.active(self.model, j, q, v, off)
        rho = None
        if self.feet_law:
            k = law.knot(j)
            legs = np.flatnonzero(law.contact[k])
            feet = np.asarray(self.robot.contact_positions(q), dtype=float)
            ref = self.ref_feet[k] + (int(j) // law.knots) * law.shift
            rho = (feet[legs] - ref[legs]).ravel()
        if law.delay_samples == 0:
            k = law.knot(j)
            n = int(law.n_active[k])
            u = law.clip(law.u[k] + law.K[k][:, :n] @ r)
            return u, r
        u = self.u_held
        self.u_held = law.next_torque(j, r, u, rho)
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


# ---------------------------------------------------------------------------------------
# ground


@dataclass
class Ground:
    """The ground a run simulates: flat, or bumps and a step the controller does not know.

    ``height(x, y)`` [m]: on ``[x_min, x_max] x [-half_width, half_width]`` (flat before
    ``x_min``, where go2 starts) a grid of
    square cells of ``cell`` metres, each at a height drawn uniformly in ``+-bump``
    (seeded), plus ``step`` for ``x >= step_x``; zero outside. MuJoCo gets it as a height
    field sampled every ``resolution`` metres (the surface between samples is MuJoCo's
    interpolation: within ``resolution`` of a cell edge it ramps, elsewhere it is the
    cell's height exactly).
    """

    kind: str = "flat"
    bump: float = 0.0
    step: float = 0.0
    step_x: float = 0.0
    cell: float = 0.1
    seed: int = 0
    x_min: float = 0.4
    x_max: float = 5.0
    half_width: float = 0.5
    resolution: float = 0.01
    _grid: np.ndarray | None = None

    def __post_init__(self) -> None:
        nx = int(np.ceil((self.x_max - self.x_min) / self.cell))
        ny = int(np.ceil(2 * self.half_width / self.cell))
        rng = np.random.default_rng(self.seed)
        self._grid = (rng.uniform(-self.bump, self.bump, (nx, ny)) if self.bump > 0
                      else np.zeros((nx, ny)))

    def height(self, x: float, y: float) -> float:
        if self.kind == "flat":
            return 0.0
        if not (self.x_min <= x < self.x_max and -self.half_width <= y < self.half_width):
            return 0.0
        i = min(int((x - self.x_min) // self.cell), self._grid.shape[0] - 1)
        jj = min(int((y + self.half_width) // self.cell), self._grid.shape[1] - 1)
        return float(self._grid[i, jj] + (self.step if x >= self.step_x else 0.0))

    def to_dict(self) -> dict:
        return {"kind": self.kind, "bump_m": self.bump, "step_m": self.step,
                "step_x_m": self.step_x, "cell_m": self.cell, "seed": self.seed,
                "x_range_m": [self.x_min, self.x_max], "half_width_m": self.half_width,
                "mujoco_resolution_m": self.resolution}


# ---------------------------------------------------------------------------------------
# records and metrics


@dataclass
class WalkRun:
    """A walking run's records (one row per control sample) and its metrics."""

    engine: str
    t: np.ndarray
    q: np.ndarray
    v: np.ndarray
    u: np.ndarray
    r_norm: np.ndarray
    forces: np.ndarray  #: (T, n_legs, 3) ground force on each foot, world axes
    feet: np.ndarray  #: (T, n_legs, 3) foot positions
    contact: np.ndarray  #: (T, n_legs) measured (MuJoCo) or scheduled (nonlinear)
    touchdowns: list  #: per touchdown: leg, scheduled and measured time
    events: list
    footholds: list  #: per touchdown: leg, x, y, ground height
    offset: np.ndarray | None = None  #: (T, 3) the re-planned footholds' shift
    metrics: dict = field(default_factory=dict)
    extra: dict = field(default_factory=dict)

    def save(self, out: str | Path) -> Path:
        p = Path(out)
        np.savez_compressed(p, t=self.t, q=self.q, v=self.v, u=self.u, r_norm=self.r_norm,
                            forces=self.forces, feet=self.feet, contact=self.contact,
                            offset=np.zeros((self.t.size, 3)) if self.offset is None
                            else self.offset)
        return p


def _rpy(q: np.ndarray) -> np.ndarray:
    x, y, z, w = q[3:7]
    return pin.rpy.matrixToRpy(pin.Quaternion(w, x, y, z).normalized().toRotationMatrix())


def fell(q: np.ndarray, z_nominal: float, ground: float = 0.0) -> bool:
    """Base height below half its nominal above the ground, or roll/pitch beyond 0.6 rad."""
    rpy = _rpy(q)
    return bool(q[2] - ground < FALL_HEIGHT * z_nominal or abs(rpy[0]) > FALL_TILT
                or abs(rpy[1]) > FALL_TILT)


def walk_metrics(run: WalkRun, law: PeriodicLaw, *, speed: float, z_nominal: float,
                 fall_time: float | None, duration: float) -> dict:
    """``summary.json`` metrics of a walking run (``docs/walking.md``)."""
    t, q = run.t, run.q
    x0 = q[0, 0]
    dist = float(q[-1, 0] - x0)
    T = float(t[-1] - t[0]) if t.size > 1 else 0.0
    mean_speed = dist / T if T > 0 else 0.0
    rpy = np.array([_rpy(qq) for qq in q])
    ref_z = np.array([law.reference(j)[0][2] for j in range(t.size)])
    slip = 0.0
    # stance slip: a foot's horizontal motion while in measured contact, per stance
    for i in range(run.contact.shape[1]):
        c = run.contact[:, i]
        start = None
        for j in range(t.size):
            if c[j] and start is None:
                start = run.feet[j, i, :2].copy()
            elif c[j]:
                slip = max(slip, float(np.hypot(*(run.feet[j, i, :2] - start))))
            else:
                start = None
    td_err = [abs(e["measured"] - e["scheduled"]) for e in run.touchdowns
              if e["measured"] is not None]
    cert = law.certificate.get("extra", {}).get("periodic", {}) if law.certificate else {}
    return {
        "distance_m": dist,
        "mean_speed_m_s": mean_speed,
        "speed_error_m_s": abs(mean_speed - speed),
        "fell": fall_time is not None,
        "time_to_fall_s": fall_time,
        "duration_s": duration,
        "max_stance_slip_m": slip,
        "peak_torque_nm": float(np.max(np.abs(run.u))) if run.u.size else 0.0,
        "base_height_rms_m": float(np.sqrt(np.mean((q[:, 2] - ref_z) ** 2))),
        "attitude_rms_rad": float(np.sqrt(np.mean(rpy[:, 0] ** 2 + rpy[:, 1] ** 2))),
        "touchdown_timing_error_s": float(max(td_err)) if td_err else None,
        "touchdown_timing_error_mean_s": float(np.mean(td_err)) if td_err else None,
        "touchdowns": len(run.touchdowns),
        "touchdowns_missed": sum(e["measured"] is None for e in run.touchdowns),
        "events": run.events[:50],
        "events_total": len(run.events),
        "z_nominal_m": z_nominal,
        "certificate": {k: cert[k] for k in ("floquet_radius", "lifted_hinf_norm", "gamma",
                                             "floquet_radius_with_static_states")
                        if k in cert},
        "method": law.method,
        "rate_hz": law.rate,
        "delay_samples": law.delay_samples,
        "torque_limit": None if law.torque_limit is None else law.torque_limit.tolist(),
    }


# ---------------------------------------------------------------------------------------
# the run's options


@dataclass
class WalkOptions:
    """The settings of a walking run, for both engines (:func:`simulate_walk`).

    Attributes
    ----------
    duration : float
        Seconds to run.
    q0, v0 : ndarray, optional
        Start state (default the reference of sample 0).
    ground : Ground, optional
        The ground (default flat): the landing feet's heights (nonlinear engine), a
        height field (MuJoCo).
    mu : float
        Friction coefficient: MuJoCo's floor, the nonlinear engine's slip report.
    push : callable, optional
        ``push(t) -> ndarray (3,)`` or ``None``: a world force on the base [N].
    true_robot : ContactRobot, optional
        The plant (for a model mismatch), default the controller's robot.
    speed : float
        The gait's speed, for ``speed_error_m_s``.
    stop_on_fall : bool
        End the run at a fall.
    replan : bool
        Shift the reference by the feet's common error (laws without ``K_rho``).
    progress : callable, optional
        Called with the time once per simulated second.
    substeps : int
        Nonlinear engine: RK4 steps per control sample.
    baumgarte : tuple of float, optional
        Nonlinear engine: the constraint stabilization's gains.
    timestep : float, optional
        MuJoCo: the physics step (default :data:`~hinfwalk.simulate.mjcf.TIMESTEP`).
    visuals : bool
        MuJoCo: meshes in the MJCF (for rendering).
    """

    duration: float
    q0: np.ndarray | None = None
    v0: np.ndarray | None = None
    ground: Ground | None = None
    mu: float = 0.8
    push: object = None
    true_robot: object = None
    speed: float = 0.0
    stop_on_fall: bool = True
    replan: bool = True
    progress: object = None
    substeps: int = 2
    baumgarte: tuple[float, float] | None = (400.0, 40.0)
    timestep: float | None = None
    visuals: bool = False


def _walk_options(options: WalkOptions | None, kwargs: dict) -> WalkOptions:
    import dataclasses

    names = {f.name for f in dataclasses.fields(WalkOptions)}
    bad = sorted(set(kwargs) - names)
    if bad:
        raise TypeError(f"unknown walking options {bad} (the fields of WalkOptions)")
    if options is None:
        if "duration" not in kwargs:
            raise TypeError("a walking run needs a duration")
        return WalkOptions(**kwargs)
    return dataclasses.replace(options, **kwargs)


ENGINES = ("nonlinear", "mujoco")


def simulate_walk(law: PeriodicLaw, robot, options: WalkOptions, *,
                  engine: str = "nonlinear") -> WalkRun:
    """Run the periodic ``law`` on ``robot`` in ``engine`` (``nonlinear`` or ``mujoco``).

    Parameters
    ----------
    law : PeriodicLaw
    robot : ContactRobot
        The gait's robot (its contacts name the feet, in the gait's leg order).
    options : WalkOptions
    engine : {"nonlinear", "mujoco"}

    Returns
    -------
    WalkRun
    """
    if engine == "nonlinear":
        return _nonlinear(law, robot, options)
    if engine == "mujoco":
        return _mujoco(law, robot, options)
    raise InputError(f"a periodic controller runs in the engines {', '.join(ENGINES)}; got "
                     f"{engine!r}")


# ---------------------------------------------------------------------------------------
# the nonlinear engine


def _stance_robot(robot, legs_in: np.ndarray, targets: list):
    from hinfwalk.model.robot import Contact

    cs = [Contact(c.frame, (0, 1, 2), targets[i]) for i, c in enumerate(robot.contacts)
          if legs_in[i]]
    return robot.with_contacts(cs)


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


def _impact(robot, kkt, q, v):
    """Plastic impact of every contact of ``robot`` at ``q`` (velocity after)."""
    _, J = kkt.constraints(q)
    H = robot.mass_matrix(q)
    HiJt = np.linalg.solve(H, J.T)
    return v - HiJt @ np.linalg.solve(J @ HiJt, J @ v)


def _feet(robot, q):
    return np.asarray(robot.contact_positions(q), dtype=float)


def simulate_periodic_nonlinear(law: PeriodicLaw, robot, options: WalkOptions | None = None,
                                **kwargs) -> WalkRun:
    """The periodic law on the constrained nonlinear dynamics (module text).

    Parameters
    ----------
    law : PeriodicLaw
    robot : ContactRobot
        The gait's robot (its contacts name the feet, in the gait's leg order).
    options : WalkOptions, optional
        The run's settings; keywords given beside it replace its fields.

    Other Parameters
    ----------------
    **kwargs
        Any field of :class:`WalkOptions` (``duration`` is required without ``options``).

    Returns
    -------
    WalkRun
    """
    return simulate_walk(law, robot, _walk_options(options, kwargs), engine="nonlinear")


def _nonlinear(law: PeriodicLaw, robot, o: WalkOptions) -> WalkRun:
    """The nonlinear engine's loop (:func:`simulate_periodic_nonlinear`)."""
    from hinfwalk.simulate.constrained import KKTDynamics, project_state
    from hinfwalk.simulate.rk4 import rk4_step

    duration, q0, v0, ground, mu, push, true_robot = (
        o.duration, o.q0, o.v0, o.ground, o.mu, o.push, o.true_robot)
    substeps, baumgarte, speed, stop_on_fall, replan, progress = (
        o.substeps, o.baumgarte, o.speed, o.stop_on_fall, o.replan, o.progress)

    plant = robot if true_robot is None else true_robot
    ground = ground or Ground()
    model = plant.model
    nleg = len(robot.contacts)
    qr, vr, _ = law.reference(0)
    q = qr.copy() if q0 is None else np.asarray(q0, dtype=float).copy()
    v = vr.copy() if v0 is None else np.asarray(v0, dtype=float).copy()
    z_nom = float(law.q[:, 2].mean())
    n_steps = int(round(duration * law.rate))
    h = 1.0 / (law.rate * substeps)
    clock = _Clock(law, robot, replan)
    feet = _feet(plant, q)
    targets = [np.array([f[0], f[1], ground.height(f[0], f[1])]) for f in feet]
    legs = law.contact[0].copy()
    landed_early = -np.ones(nleg)  # time a swing foot met the ground, -1: it has not
    descending = _second_half_of_swing(law.contact)
    end_reason = None
    rk = _stance_robot(plant, legs, targets)
    kkt = KKTDynamics(rk)
    q, v, _, _ = project_state(rk, q, v, kkt=kkt)
    rows = {"t": [], "q": [], "v": [], "u": [], "r": [], "F": [], "feet": [], "c": [],
            "off": []}
    touchdowns, events, footholds = [], [], []
    fall_time = None
    for j in range(n_steps + 1):
        tj = j / law.rate
        u, r = clock(j, q, v)
        ext = None
        if push is not None:
            fw = push(tj)
            if fw is not None and np.any(fw):
                R = pin.Quaternion(q[6], q[3], q[4], q[5]).normalized().toRotationMatrix()
                ext = np.zeros(model.nv)
                ext[:3] = R.T @ fw
        try:
            a1, lam = kkt.dynamics(q, v, u, baumgarte, ext)
        except np.linalg.LinAlgError:
            fall_time = tj
            end_reason = "singular contact dynamics"
            break
        F = np.zeros((nleg, 3))
        F[np.flatnonzero(legs)] = lam.reshape(-1, 3)
        for i in np.flatnonzero(legs):
            fn, ft = F[i, 2], float(np.hypot(F[i, 0], F[i, 1]))
            if fn < 0:
                events.append({"kind": "lift", "leg": robot.contacts[i].frame, "time": tj})
            elif ft > mu * fn:
                events.append({"kind": "slip", "leg": robot.contacts[i].frame, "time": tj})
        rows["t"].append(tj)
        rows["q"].append(q)
        rows["v"].append(v)
        rows["u"].append(u)
        rows["r"].append(float(np.linalg.norm(r)))
        rows["off"].append(clock.offset.copy())
        rows["F"].append(F)
        rows["feet"].append(_feet(plant, q))
        rows["c"].append(legs.copy())
        if fell(q, z_nom, 0.0):
            fall_time = tj
            end_reason = "fell"
            if stop_on_fall:
                break
        if j == n_steps:
            break
        try:
            for s in range(substeps):
                ts = tj + s * h
                if s:
                    a1, _ = kkt.dynamics(q, v, u, baumgarte, ext)

                def fdyn(qq, vv, uu, tt, _ext=ext, _kkt=kkt):
                    return _kkt.dynamics(qq, vv, uu, baumgarte, _ext)

                q, v = rk4_step(rk, fdyn, q, v, u, ts, h, a1)
                q, v, _, _ = project_state(rk, q, v, kkt=kkt)
            # a swing foot that reached the ground lands now (an early touchdown); it
            # stays a contact until the schedule lifts it
            fe = _feet(plant, q)
            nxt = law.contact[law.knot(j + 1)]
            early = np.zeros_like(legs)
            for i in np.flatnonzero(~legs & ~nxt & descending[law.knot(j + 1)]):
                gz = ground.height(fe[i, 0], fe[i, 1])
                if fe[i, 2] < gz - EARLY_DEPTH:
                    early[i] = True
                    targets[i] = np.array([fe[i, 0], fe[i, 1], gz])
                    landed_early[i] = (j + 1) / law.rate
                    events.append({"kind": "early touchdown", "leg": robot.contacts[i].frame,
                                   "time": (j + 1) / law.rate})
                    footholds.append({"leg": robot.contacts[i].frame, "x": float(fe[i, 0]),
                                      "y": float(fe[i, 1]), "z": gz})
            want = nxt | early | (legs & ~nxt & (landed_early >= 0))
            if not np.array_equal(want, legs):
                new = want & ~legs
                for i in np.flatnonzero(nxt & ~law.contact[law.knot(j)]):
                    # a scheduled touchdown: measured early, or now (late if in the air)
                    sched_t = (j + 1) / law.rate
                    if landed_early[i] >= 0 and not new[i]:
                        td = {"leg": robot.contacts[i].frame, "scheduled": sched_t,
                              "measured": float(landed_early[i]), "height_m": 0.0}
                    else:
                        gz = ground.height(fe[i, 0], fe[i, 1])
                        targets[i] = np.array([fe[i, 0], fe[i, 1], gz])
                        hgt = float(fe[i, 2] - gz)
                        # late by the foot's height over the base's speed (an estimate)
                        vb = float(np.linalg.norm(v[:3])) + 1e-9
                        td = {"leg": robot.contacts[i].frame, "scheduled": sched_t,
                              "measured": sched_t + max(hgt, 0.0) / vb, "height_m": hgt}
                        if hgt > TOUCHDOWN_TOL:
                            events.append({"kind": "late touchdown", "leg": td["leg"],
                                           "time": sched_t, "height_m": hgt})
                        footholds.append({"leg": td["leg"], "x": float(fe[i, 0]),
                                          "y": float(fe[i, 1]), "z": gz})
                    touchdowns.append(td)
                    landed_early[i] = -1.0
                landed_early[~want] = -1.0
                legs = want.copy()
                rk = _stance_robot(plant, legs, targets)
                kkt = KKTDynamics(rk)
                q, v, _, _ = project_state(rk, q, v, kkt=kkt)
                if new.any():
                    v = _impact(rk, kkt, q, v)
            else:
                for i in np.flatnonzero(nxt & ~law.contact[law.knot(j)]):
                    touchdowns.append({"leg": robot.contacts[i].frame,
                                       "scheduled": (j + 1) / law.rate,
                                       "measured": float(landed_early[i]), "height_m": 0.0})
                    landed_early[i] = -1.0
        except np.linalg.LinAlgError:
            fall_time = tj
            end_reason = "singular contact dynamics"
            break
        if progress is not None and j % int(law.rate) == 0:
            progress(tj)
    run = WalkRun(
        "nonlinear", np.array(rows["t"]), np.array(rows["q"]), np.array(rows["v"]),
        np.array(rows["u"]), np.array(rows["r"]), np.array(rows["F"]),
        np.array(rows["feet"]), np.array(rows["c"]), touchdowns, events, footholds)
    run.offset = np.array(rows["off"])
    run.metrics = walk_metrics(run, law, speed=speed, z_nominal=z_nom, fall_time=fall_time,
                               duration=duration)
    run.metrics["end_reason"] = end_reason
    run.metrics["settings"] = {"integrator": "RK4 fixed step, ZOH control",
                               "substeps": substeps, "baumgarte": list(baumgarte or []),
                               "contacts": "switched on the gait's schedule",
                               "friction_reported": mu}
    return run


# ---------------------------------------------------------------------------------------
# MuJoCo


def _terrain_xml(xml: str, ground: Ground) -> str:
    """Replace the generated MJCF's ground plane by a height field of ``ground`` on its
    patch (sampled every ``ground.resolution``), the plane kept around it."""
    import re

    if ground.kind == "flat":
        return xml
    res = ground.resolution
    xs = np.arange(ground.x_min - 1.5, ground.x_max + 0.5 * res, res)  # flat start in it
    ys = np.arange(-ground.half_width, ground.half_width + 0.5 * res, res)
    # a sample at a cell edge takes the lower neighbour's height, so that the ramp lies
    # inside the lower cell's margin and every cell's interior is exact
    zs = np.array([[min(ground.height(x, y), ground.height(x - 1e-9, y),
                        ground.height(x, y - 1e-9), ground.height(x - 1e-9, y - 1e-9))
                    for x in xs] for y in ys[::-1]])  # MuJoCo's first row is at +y
    lo = float(zs.min())  # MuJoCo normalizes the samples to [0, 1]: min 0, max 1
    span = max(float(zs.max()) - lo, 1e-6)
    data = " ".join(f"{(z - lo) / span:.9g}" for z in zs.ravel())
    rx = 0.5 * (xs[-1] - xs[0])
    ry = 0.5 * (ys[-1] - ys[0])
    cx = 0.5 * (xs[-1] + xs[0])
    asset = (f'<asset><hfield name="terrain" nrow="{ys.size}" ncol="{xs.size}" '
             f'size="{rx:.9g} {ry:.9g} {span:.9g} 0.02" elevation="{data}"/></asset>')
    m = re.search(r'<geom name="ground"[^>]*/>', xml)
    if m is None:
        raise InputError("the generated MJCF has no ground plane to replace")
    plane = m.group(0)
    # the plane sits a foot radius below the contact points' zero: so does the field
    z0 = float(re.search(r'pos="[^" ]* [^" ]* ([^"]*)"', plane).group(1))
    lo_geom = lo + z0
    field = re.sub(r'name="ground"', 'name="terrain"', plane)
    field = re.sub(r'type="plane"', 'type="hfield" hfield="terrain"', field)
    field = re.sub(r'pos="[^"]*"', f'pos="{cx:.9g} 0 {lo_geom:.9g}"', field)
    field = re.sub(r'\ssize="[^"]*"', "", field)
    # the plane stays below, at the lowest sample: the ground beyond the patch
    plane_low = re.sub(r'pos="([^" ]*) ([^" ]*) ([^"]*)"', lambda g: f'pos="{g.group(1)} '
                       f'{g.group(2)} {lo_geom - 0.02:.9g}"', plane)
    xml = xml.replace(plane, plane_low + "\n    " + field)
    return xml.replace("<worldbody>", asset + "\n  <worldbody>", 1)


def simulate_periodic_mujoco(law: PeriodicLaw, robot, options: WalkOptions | None = None,
                             **kwargs) -> WalkRun:
    """The periodic law in MuJoCo on the MJCF generated from the robot (module text).

    ``options.timestep`` is MuJoCo's step (default
    :data:`~hinfwalk.simulate.mjcf.TIMESTEP`), a whole number of which make one control
    period. ``run.extra['mjcf']`` is the MJCF text.

    Parameters
    ----------
    law : PeriodicLaw
    robot : ContactRobot
    options : WalkOptions, optional
        The run's settings; keywords given beside it replace its fields.

    Other Parameters
    ----------------
    **kwargs
        Any field of :class:`WalkOptions`.

    Returns
    -------
    WalkRun
    """
    return simulate_walk(law, robot, _walk_options(options, kwargs), engine="mujoco")


def _mujoco(law: PeriodicLaw, robot, o: WalkOptions) -> WalkRun:
    """MuJoCo's loop (:func:`simulate_periodic_mujoco`)."""
    import mujoco as mj

    from hinfwalk.simulate.mjcf import TIMESTEP, mjcf_map, mjcf_name, robot_mjcf
    from hinfwalk.simulate.mujoco_sim import _contact_wrenches, control_substeps, load_mjmodel

    duration, q0, v0, ground, mu, push, true_robot = (
        o.duration, o.q0, o.v0, o.ground, o.mu, o.push, o.true_robot)
    timestep, speed, stop_on_fall, replan, visuals, progress = (
        o.timestep, o.speed, o.stop_on_fall, o.replan, o.visuals, o.progress)

    plant = robot if true_robot is None else true_robot
    ground = ground or Ground()
    timestep = TIMESTEP if timestep is None else float(timestep)
    n_sub = control_substeps(law.rate, timestep)
    xml = robot_mjcf(plant, friction=mu, timestep=timestep, torque_limit=law.torque_limit,
                     visuals=visuals)
    xml = _terrain_xml(xml, ground)
    m = load_mjmodel(xml)
    d = mj.MjData(m)
    mp = mjcf_map(plant, m)
    qr, vr, _ = law.reference(0)
    q = qr.copy() if q0 is None else np.asarray(q0, dtype=float)
    v = vr.copy() if v0 is None else np.asarray(v0, dtype=float)
    if ground.kind != "flat":  # start on the ground under the feet
        fe = _feet(plant, q)
        q = q.copy()
        q[2] += float(np.mean([ground.height(f[0], f[1]) for f in fe[law.contact[0]]]))
    d.qpos[:], d.qvel[:] = mp.to_mujoco(q, v, m.nq, m.nv)
    mj.mj_forward(m, d)
    frames = [c.frame for c in plant.contacts]
    geoms = [mj.mj_name2id(m, mj.mjtObj.mjOBJ_GEOM, f"{mjcf_name(n)}_contact") for n in frames]
    sites = [mj.mj_name2id(m, mj.mjtObj.mjOBJ_SITE, f"{mjcf_name(n)}_site") for n in frames]
    if min(geoms + sites) < 0:
        raise InputError("the generated MJCF lacks a contact geometry or site per foot")
    z_nom = float(law.q[:, 2].mean())
    n_steps = int(round(duration * law.rate))
    clock = _Clock(law, robot, replan)
    rows = {"t": [], "q": [], "v": [], "u": [], "r": [], "F": [], "feet": [], "c": [],
            "off": []}
    touchdowns, events, footholds = [], [], []
    pending: dict[int, dict] = {}
    was = None
    fall_time = None
    for j in range(n_steps + 1):
        tj = j / law.rate
        qk, vk = mp.to_pinocchio(d.qpos, d.qvel)
        u, r = clock(j, qk, vk)
        d.ctrl[:] = u
        fw = None if push is None else push(tj)
        d.xfrc_applied[:] = 0.0
        if fw is not None and np.any(fw):
            d.xfrc_applied[1, :3] = fw  # body 1: the base
        mj.mj_forward(m, d)
        origins = [d.site_xpos[s].copy() for s in sites]
        W, touching = _contact_wrenches(mj, m, d, geoms, origins)
        touching = np.array(touching)
        sched = law.contact[law.knot(j)]
        # touchdowns: scheduled at a knot whose foot enters the schedule; measured at the
        # first contact of a foot that was in the air
        if was is not None:
            prev_sched = law.contact[law.knot(j - 1)]
            for i in np.flatnonzero(sched & ~prev_sched):
                if i in pending and pending[i]["scheduled"] is None:
                    pending[i]["scheduled"] = tj  # the foot met the ground early
                else:
                    pending[i] = {"leg": frames[i], "scheduled": tj, "measured": None}
            for i in np.flatnonzero(touching & ~was):
                if i in pending and pending[i]["measured"] is None:
                    pending[i]["measured"] = tj
                elif not sched[i]:
                    # an early touchdown: record it against the next scheduled one
                    pending.setdefault(i, {"leg": frames[i], "scheduled": None,
                                           "measured": tj})
                footholds.append({"leg": frames[i], "x": float(origins[i][0]),
                                  "y": float(origins[i][1]),
                                  "z": ground.height(origins[i][0], origins[i][1])})
            for i in list(pending):
                e = pending[i]
                if e["scheduled"] is not None and (
                        e["measured"] is not None or tj - e["scheduled"] > 0.5 * law.period):
                    touchdowns.append(e)
                    late = e["measured"] is None or abs(e["measured"] - e["scheduled"])
                    if late is True or late > 1.5 / law.rate:
                        events.append({"kind": "touchdown timing", **e})
                    del pending[i]
            for i in np.flatnonzero(sched & ~touching):
                if was[i]:
                    events.append({"kind": "lift", "leg": frames[i], "time": tj})
        was = touching.copy()
        F = W[:, :3]
        rows["t"].append(tj)
        rows["q"].append(qk)
        rows["v"].append(vk)
        rows["u"].append(u)
        rows["r"].append(float(np.linalg.norm(r)))
        rows["off"].append(clock.offset.copy())
        rows["F"].append(F)
        rows["feet"].append(np.array(origins))
        rows["c"].append(touching)
        gz = 0.0 if ground.kind == "flat" else ground.height(qk[0], qk[1])
        if fell(qk, z_nom, gz):
            fall_time = tj
            if stop_on_fall:
                break
        if j == n_steps:
            break
        for _ in range(n_sub):
            mj.mj_step(m, d)
        if progress is not None and j % int(law.rate) == 0:
            progress(tj)
    for e in pending.values():
        if e["scheduled"] is not None:
            touchdowns.append(e)
    run = WalkRun(
        "mujoco", np.array(rows["t"]), np.array(rows["q"]), np.array(rows["v"]),
        np.array(rows["u"]), np.array(rows["r"]), np.array(rows["F"]), np.array(rows["feet"]),
        np.array(rows["c"]), touchdowns, events, footholds)
    run.offset = np.array(rows["off"])
    run.metrics = walk_metrics(run, law, speed=speed, z_nominal=z_nom, fall_time=fall_time,
                               duration=duration)
    run.metrics["end_reason"] = None if fall_time is None else "fell"
    run.metrics["settings"] = {"timestep_s": timestep, "mjcf": "generated from the "
                               "Pinocchio model", "friction": mu}
    run.extra["mjcf"] = xml
    return run

