"""A walking run's settings, ground and records: :class:`WalkOptions`, :class:`Ground`,
:class:`WalkRun`, the fall test :func:`fell` and :func:`walk_metrics` (``summary.json``),
shared by both engines of :mod:`hinfwalk.simulate.periodic`.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pinocchio as pin

from hinfwalk.simulate.periodic_law import PeriodicLaw

__all__ = ["Ground", "WalkOptions", "WalkRun", "fell", "walk_metrics"]

#: Fall: base height below this fraction of its nominal, or roll/pitch beyond FALL_TILT.
FALL_HEIGHT = 0.5
FALL_TILT = 0.6  # rad
#: A scheduled touchdown whose foot is higher than this above the ground is late [m].
TOUCHDOWN_TOL = 0.005
#: A swing foot this far below the ground has met it (nonlinear engine) [m].
EARLY_DEPTH = 1e-4
#: With the contact events, a foot this high above the ground at its scheduled touchdown
#: stays in the air and lands when it meets the ground (nonlinear engine) [m].
LATE_GAP = 1e-3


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
        "late_feet": sum(e["kind"] == "late foot" for e in run.events),
        "early_feet": sum(e["kind"] == "early foot" for e in run.events),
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


def _feet(robot, q):
    return np.asarray(robot.contact_positions(q), dtype=float)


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
