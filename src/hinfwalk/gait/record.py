"""A reference gait as data: the :class:`Gait` record (one period at its knots), the
built-in quadruped it is for (:func:`gait_robot`) and its files (:func:`save_gait`,
:func:`load_gait`: ``gait.json`` and ``trajectory.npz``). The generator is
:mod:`hinfwalk.gait.reference`, the check :mod:`hinfwalk.gait.check`.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from hinfwalk._io import read_json
from hinfwalk.errors import InputError

__all__ = ["Gait", "gait_robot", "save_gait", "load_gait"]


@dataclass
class Gait:
    """One period of a reference gait at its knots ``t_k = k / rate``, ``k = 0 .. N-1``.

    Attributes
    ----------
    robot : str
        Built-in robot name (rebuilt by :func:`gait_robot`).
    gait : str
        ``"trot"`` or ``"crawl"``.
    period, duty, speed, rate, step_height, mu : float
    phases : ndarray, shape (n_legs,)
        Liftoff phase of each leg in ``[0, 1)``.
    legs : list of str
        Foot frames, the order of the leg axes below.
    t : ndarray, shape (N,)
    q, v, a : ndarray, shapes (N, nq), (N, nv), (N, nv)
        Configuration, velocity and acceleration (Pinocchio's conventions).
    u : ndarray, shape (N, nu)
        Joint torques.
    forces : ndarray, shape (N, n_legs, 3)
        Ground force on each foot (world axes; zero in swing).
    contact : ndarray of bool, shape (N, n_legs)
    q_end, v_end : ndarray
        The state at ``t = T`` (the next period's first knot less the stride), for the
        periodicity check.
    info : dict
        What the generator measured (iterations, sway amplitude, ...).
    """

    robot: str
    gait: str
    period: float
    duty: float
    speed: float
    rate: float
    step_height: float
    mu: float
    phases: np.ndarray
    legs: list[str]
    t: np.ndarray
    q: np.ndarray
    v: np.ndarray
    a: np.ndarray
    u: np.ndarray
    forces: np.ndarray
    contact: np.ndarray
    q_end: np.ndarray
    v_end: np.ndarray
    info: dict = field(default_factory=dict)

    @property
    def knots(self) -> int:
        return int(self.t.size)

    @property
    def stride(self) -> float:
        """Forward distance of one period [m]."""
        return float(self.speed * self.period)

    def rebuild_command(self) -> str:
        return (
            f"hinfwalk gait {self.robot} --gait {self.gait} --speed {self.speed:g} "
            f"--period {self.period:g} --duty {self.duty:g} --step-height {self.step_height:g} "
            f"--rate {self.rate:g} --mu {self.mu:g}"
        )

    def schedule(self) -> list[dict]:
        """Per leg: liftoff and touchdown phase and the stance intervals in knots."""
        out = []
        for i, leg in enumerate(self.legs):
            c = self.contact[:, i]
            out.append({
                "leg": leg,
                "liftoff_phase": float(self.phases[i]),
                "touchdown_phase": float((self.phases[i] + 1.0 - self.duty) % 1.0),
                "stance_knots": int(c.sum()),
                "touchdown_knots": [int(k) for k in np.flatnonzero(c & ~np.roll(c, 1))],
                "liftoff_knots": [int(k) for k in np.flatnonzero(~c & np.roll(c, 1))],
            })
        return out


# ---------------------------------------------------------------------------------------
# the robot


def gait_robot(name: str):
    """``(robot, q0)`` of a built-in quadruped on point feet, standing (the gait's start).

    Raises
    ------
    InputError
        If the robot is not a built-in quadruped on four point feet.
    """
    from hinfwalk.model.robots import ROBOTS, builtin_robot

    spec = ROBOTS.get(name)
    if spec is None or spec.contact_type != "point" or len(spec.contacts) != 4:
        quads = [n for n, s in ROBOTS.items() if s.contact_type == "point" and len(s.contacts) == 4]
        raise InputError(
            f"gaits are for the built-in quadrupeds on point feet ({', '.join(quads)}); "
            f"got {name!r}"
        )
    robot, q0, _ = builtin_robot(name)
    return robot, q0


# ---------------------------------------------------------------------------------------
# files


def save_gait(g: Gait, out: str | Path) -> tuple[Path, Path]:
    """Write ``out/gait.json`` and ``out/trajectory.npz``."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    meta = {
        "format": "hinfwalk-gait",
        "version": 1,
        "robot": g.robot,
        "rebuild": g.rebuild_command(),
        "gait": g.gait,
        "period_s": g.period,
        "duty": g.duty,
        "speed_m_s": g.speed,
        "stride_m": g.stride,
        "rate_hz": g.rate,
        "knots": g.knots,
        "step_height_m": g.step_height,
        "mu": g.mu,
        "legs": g.legs,
        "schedule": g.schedule(),
        "trajectory": "trajectory.npz",
        "arrays": {
            "t": "knot times [s], (N,)",
            "q": "configurations (pinocchio, base free flyer xyz + quaternion xyzw), (N, nq)",
            "v": "velocities (base linear/angular in the base frame), (N, nv)",
            "a": "accelerations, (N, nv)",
            "u": "joint torques [N m], (N, nu)",
            "forces": "ground force on each foot, world axes [N], (N, legs, 3)",
            "contact": "stance flags, (N, legs)",
            "q_end, v_end": "the state at t = period",
        },
        "info": g.info,
    }
    p_json = out / "gait.json"
    p_npz = out / "trajectory.npz"
    np.savez(p_npz, t=g.t, q=g.q, v=g.v, a=g.a, u=g.u, forces=g.forces, contact=g.contact,
             q_end=g.q_end, v_end=g.v_end, phases=g.phases)
    p_json.write_text(json.dumps(meta, indent=2) + "\n")
    return p_json, p_npz


def load_gait(path: str | Path) -> Gait:
    """Read a gait folder (or its ``gait.json``) written by :func:`save_gait`."""
    p = Path(path)
    if p.is_dir():
        p = p / "gait.json"
    meta = read_json(p, "the gait", InputError)
    if meta.get("format") != "hinfwalk-gait":
        raise InputError(f"{p} is not a gait file written by 'hinfwalk gait'")
    try:
        z = np.load(p.parent / meta.get("trajectory", "trajectory.npz"))
    except OSError as exc:
        raise InputError(f"cannot read the trajectory of {p}: {exc}") from None
    return Gait(
        robot=meta["robot"], gait=meta["gait"], period=float(meta["period_s"]),
        duty=float(meta["duty"]), speed=float(meta["speed_m_s"]), rate=float(meta["rate_hz"]),
        step_height=float(meta["step_height_m"]), mu=float(meta["mu"]),
        phases=np.asarray(z["phases"], dtype=float), legs=list(meta["legs"]),
        t=z["t"], q=z["q"], v=z["v"], a=z["a"], u=z["u"], forces=z["forces"],
        contact=z["contact"].astype(bool), q_end=z["q_end"], v_end=z["v_end"],
        info=meta.get("info", {}),
    )
