"""Scenarios of the closed loop on the robot (nonlinear multibody and MuJoCo).

A :class:`Scenario` says what the *true* robot is and what happens to it; the
controller knows none of it (it only knows the linear model it was designed on).
The same scenario drives the project's nonlinear simulation
(:mod:`hinfwalk.simulate.nonlinear`) and MuJoCo (:mod:`hinfwalk.simulate.mujoco_sim`).

Scenarios (names usable from ``hinfwalk simulate --scenario``):

``rest``
    The modelled robot at its equilibrium, no offset, no error: with ``u = u0`` it
    must stay put (a check of the machinery).
``offset``
    Figs. 3-4 of the paper: the feet stand where the model does not put them. The
    true contact points are the modelled ones plus ``offset = [dx_front, dz_front,
    dx_rear, dz_rear]`` (m), an unknown static state for the controller. The
    direction is the linear experiments' (:data:`hinfwalk.simulate.linear.
    DEFAULT_CONTACT_OFFSET`, 1 : 1 : -1 : 0: the ground under the front foot higher
    than modelled, the stance wider). In the linear model the paper's
    ``||rho|| = 0.412`` in this direction is a foot offset of about 11 cm on legs of
    2 x 30 cm, far outside the range where the linearization holds, so the robot runs
    get the same direction scaled to **2 cm** per offset component
    (:data:`OFFSET_SIZE`; ``||rho|| = 0.076``); the scale factor
    ``s = ||rho_robot|| / 0.412`` is kept in ``Scenario.rho_scale`` so that the
    linear prediction of the same experiment is ``s`` times the paper's.
    The robot starts at rest with a body error of :data:`INITIAL_ERROR_SCALE` = 0.2
    times the linear experiments' initial error
    (:data:`hinfwalk.simulate.linear.DEFAULT_CONFIGURATION_ERROR`: body 1 cm forward,
    2 cm high, pitched 0.05 rad; so here 2 mm, 4 mm, 0.01 rad: with the full error the
    first torque sample of the stiffer designs, ``u0 + K r(0)``, already lifts a foot),
    made consistent with the *true* contacts (the legs, not the feet, absorb the
    error: the body pose is kept and the four joint angles solve the true foot
    constraints).
``sine``, ``square``
    Figs. 5-8: the offset above plus the disturbance ``d(t)`` of
    :mod:`hinfwalk.simulate.signals` (``0.1 sin t + 0.1 sin 2t`` and
    ``0.1 sign(sin(sin 0.2t))``), scaled by the same ``s``. In the linear model it
    enters as ``A_rho (rho + d(t) rho_hat)``. On the robot it enters as a physical
    disturbance with the same first-order effect: a **wrench on the body** (a force at
    the body's centre and a pitch torque, generalized force on ``x, z, pitch``)
    ``f(t) = s d(t) F``, with ``F`` solving ``Z^T P S_b F = (A_rho rho_hat)_v`` where
    ``P = H^-1 - H^-1 J^T (J H^-1 J^T)^-1 J H^-1`` maps a generalized force to the
    constrained acceleration, ``S_b`` selects the base rows and ``(.)_v`` the velocity
    rows of ``r`` (the position rows of ``A_rho rho_hat`` are zero). A wrench needs no
    moving ground, so MuJoCo gets exactly the same input (``qfrc_applied``).
``push``
    The offset robot, pushed: a horizontal force of :data:`PUSH_FORCE` N on the body
    centre for :data:`PUSH_DURATION` s starting at ``t = 0.5 s`` (an impulse of
    4 N s on a 22 kg robot, 0.18 m/s).
``mismatch``
    Model mismatch: the true link masses and lengths are off by up to 10 %
    (:data:`MISMATCH`: legs 10 % heavier and 5 % shorter, body 10 % lighter and
    10 % longer), feet where the model puts them (no offset); the controller keeps
    the model's ``u0``, ``N`` and ``q0``.

Every quantity is in SI units (m, rad, N, N m, s).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

import numpy as np

from hinfwalk.errors import InputError
from hinfwalk.model.linearize import static_state_from_contact_offset
from hinfwalk.model.rebuild import BASE_MASS_FACTOR, is_flat_quadruped, robot_from_model
from hinfwalk.simulate.linear import DEFAULT_CONFIGURATION_ERROR, DEFAULT_CONTACT_OFFSET, RHO_NORM

__all__ = [
    "SCENARIOS",
    "ALIASES",
    "OFFSET_SIZE",
    "INITIAL_ERROR_SCALE",
    "PUSH_FORCE",
    "PUSH_DURATION",
    "PUSH_START",
    "MISMATCH",
    "Push",
    "Scenario",
    "make_scenario",
    "physical_offset",
    "disturbance_wrench",
    "scenario_names",
]

#: Largest component of the foot offset of the robot runs [m].
OFFSET_SIZE = 0.02
#: The robot runs start from this fraction of the linear experiments' initial error.
INITIAL_ERROR_SCALE = 0.2
#: Push: horizontal force on the body centre [N], its duration [s] and start [s].
PUSH_FORCE = 40.0
PUSH_DURATION = 0.1
PUSH_START = 0.5
#: Mismatch: true / modelled factors of the physical parameters (each within +-10 %).
MISMATCH = {"m1": 1.10, "l1": 0.95, "m2": 0.90, "l2": 1.10}

#: Scenario names and their one-line descriptions.
SCENARIOS: dict[str, str] = {
    "rest": "modelled robot at its equilibrium, no offset, no initial error",
    "offset": "feet 2 cm off the modelled contacts (Figs. 3-4), initial configuration error",
    "sine": "offset + body wrench s*d(t) F, d = 0.1 sin t + 0.1 sin 2t (Figs. 5-6)",
    "square": "offset + body wrench s*d(t) F, d = 0.1 sign(sin(sin 0.2t)) (Figs. 7-8)",
    "push": "offset + 40 N horizontal push on the body for 0.1 s at t = 0.5 s",
    "mismatch": "true masses and lengths off by up to 10 %, feet on the modelled contacts",
}
ALIASES = {"sines": "sine", "feet-offset": "offset", "impulse": "push"}

# default durations [s]: full run / quick run
_DURATION = {
    "rest": (1.0, 0.5),
    "offset": (5.0, 2.0),
    "sine": (3 * math.pi, 2 * math.pi),
    "square": (18.0, 2.0),
    "push": (3.0, 1.5),
    "mismatch": (5.0, 2.0),
}


@dataclass(frozen=True)
class Push:
    """A constant force on the body centre over ``[start, start + duration)``.

    Attributes
    ----------
    start, duration : float
        [s].
    force : ndarray, shape (2,)
        ``[Fx, Fz]`` in world axes [N].
    """

    start: float
    duration: float
    force: np.ndarray

    @property
    def impulse(self) -> np.ndarray:
        return np.asarray(self.force, dtype=float) * self.duration

    def active(self, t: float) -> bool:
        return self.start <= t < self.start + self.duration


@dataclass(frozen=True)
class Scenario:
    """What the true robot is and what happens to it.

    Attributes
    ----------
    name, description : str
    duration : float
        Simulated time [s].
    offset : ndarray, shape (n_constraints,)
        True contact targets minus modelled ones (``[dx_f, dz_f, dx_r, dz_r]``) [m].
    body_error : ndarray, shape (3,)
        Initial displacement of the body ``[dx, dz, dpitch]`` from the modelled pose
        (m, m, rad); the legs solve the true contact constraints, at rest.
    initial_velocity : ndarray or None
        Initial generalized velocity (projected onto the true constraints); default rest.
    disturbance : str
        Name of ``d(t)`` in :mod:`hinfwalk.simulate.signals` (``"none"``, ``"sines"``,
        ``"square"``).
    wrench : ndarray, shape (3,)
        Body wrench ``[Fx, Fz, My]`` per unit ``d`` (already multiplied by ``rho_scale``).
    push : Push or None
    params : dict or None
        True physical parameters (keys of
        :class:`~hinfwalk.model.flat_quadruped.FlatQuadrupedParams`); ``None``: the model's.
    friction : float
        Friction coefficient of the feasibility check (and of MuJoCo's contacts).
    rho : ndarray
        The linear model's static state of ``offset`` (first order).
    rho_scale : float
        ``||rho|| / 0.412``: the factor between this run and the paper's linear one.
    ss_window : float
        Length of the final window over which the steady-state error is averaged [s].
    """

    name: str
    description: str
    duration: float
    offset: np.ndarray
    body_error: np.ndarray
    initial_velocity: np.ndarray | None = None
    disturbance: str = "none"
    wrench: np.ndarray = field(default_factory=lambda: np.zeros(3))
    push: Push | None = None
    params: dict | None = None
    friction: float = 0.7
    rho: np.ndarray | None = None
    rho_scale: float = 0.0
    ss_window: float = 0.5

    def replace(self, **changes) -> Scenario:
        """A copy with some fields changed."""
        return dataclasses.replace(self, **changes)

    def _d(self):
        fun = self.__dict__.get("_dfun")
        if fun is None:
            from hinfwalk.simulate.signals import get_disturbance

            fun = get_disturbance(self.disturbance).fun
            object.__setattr__(self, "_dfun", fun)
        return fun

    def external_force(self, t: float, nv: int) -> np.ndarray | None:
        """Generalized force on the robot at time ``t`` (``None`` when zero)."""
        f = None
        if self.disturbance != "none":
            d = float(self._d()(t))
            if d != 0.0:
                f = np.zeros(nv)
                f[: self.wrench.size] = d * self.wrench
        p = self.push
        if p is not None and p.start <= t < p.start + p.duration:
            f = np.zeros(nv) if f is None else f
            F = np.asarray(p.force, dtype=float)
            f[: F.size] += F
        return f

    def disturbance_value(self, t: float) -> float:
        """``s d(t)``: the scalar disturbance in the scaled static-state units."""
        if self.disturbance == "none":
            return 0.0
        return self.rho_scale * float(self._d()(t))

    def summary(self) -> dict:
        """Plain-dict description (for reports and the npz/CSV header)."""
        return {
            "name": self.name,
            "description": self.description,
            "duration_s": self.duration,
            "offset_m": np.asarray(self.offset).tolist(),
            "body_error": np.asarray(self.body_error).tolist(),
            "disturbance": self.disturbance,
            "wrench_per_unit_d": np.asarray(self.wrench).tolist(),
            "push": None
            if self.push is None
            else {
                "start_s": self.push.start,
                "duration_s": self.push.duration,
                "force_N": np.asarray(self.push.force).tolist(),
            },
            "params": self.params,
            "friction": self.friction,
            "rho_norm": None if self.rho is None else float(np.linalg.norm(self.rho)),
            "rho_scale": self.rho_scale,
            "ss_window_s": self.ss_window,
        }


def scenario_names() -> list[str]:
    """The scenario names, in the report's order."""
    return list(SCENARIOS)


def physical_offset(model, size: float = OFFSET_SIZE) -> tuple[np.ndarray, np.ndarray]:
    """The foot offset of the robot runs and its static state ``rho``.

    The direction is the linear experiments'
    (:data:`hinfwalk.simulate.linear.DEFAULT_CONTACT_OFFSET`), scaled so that its
    largest component is ``size`` metres.

    Returns
    -------
    offset : ndarray, shape (4,)
    rho : ndarray, shape (s,)
        ``static_state_from_contact_offset(model, offset)``.
    """
    direction = np.asarray(DEFAULT_CONTACT_OFFSET, dtype=float)
    offset = direction * (size / np.abs(direction).max())
    rho = static_state_from_contact_offset(model, offset)
    return offset, rho


def _initial_body_error() -> np.ndarray:
    """:data:`INITIAL_ERROR_SCALE` times the linear experiments' initial body error."""
    base = np.asarray(DEFAULT_CONFIGURATION_ERROR[:3], dtype=float)
    return INITIAL_ERROR_SCALE * base


def disturbance_wrench(model, robot, q0: np.ndarray, rho_hat: np.ndarray) -> np.ndarray:
    """Base wrench ``F`` whose first-order effect on ``r`` is ``A_rho rho_hat``.

    ``F`` is a generalized force on the base coordinates: ``[Fx, Fz, My]`` for the flat
    quadruped, ``[f; m]`` in the base frame for a free-flyer base.

    Solves ``Z^T P S_b F = (A_rho rho_hat)_v`` (see the module docstring). ``Z`` is read
    from ``model.N`` (its velocity block).
    """
    nv = robot.nv
    N = np.asarray(model.N, dtype=float)
    n = model.n_active
    Zv = N[:nv, : n // 2]  # velocity block of N = diag(Z, Z)
    H = robot.mass_matrix(q0)
    J = robot.constraint_jacobian(q0)
    Hi = np.linalg.inv(H)
    P = Hi - Hi @ J.T @ np.linalg.solve(J @ Hi @ J.T, J @ Hi)
    target = (np.asarray(model.A_rho) @ rho_hat)[: n // 2]
    M = Zv.T @ P[:, ~robot.actuated]  # the base rows (3 planar, 6 free flyer)
    F, *_ = np.linalg.lstsq(M, target, rcond=None)
    return F


def make_scenario(
    name: str, model, *, quick: bool = False, robot=None, q0=None,
    contact_offset=None, **overrides
) -> Scenario:
    """Build a named scenario for a model (the flat quadruped's or a URDF robot's).

    For a URDF robot see :func:`_urdf_scenario` (``contact_offset``: the displacement of
    every contact, default :data:`URDF_CONTACT_OFFSET`).

    Parameters
    ----------
    name : str
        One of :data:`SCENARIOS` (or an alias in :data:`ALIASES`).
    model : ConstrainedLinearModel
        The controller's model (the flat quadruped's; it gives the contact Jacobian
        for ``rho`` and the pose).
    quick : bool
        Shorter default durations (for CI).
    robot, q0 : optional
        The modelled :class:`~hinfwalk.model.contact_robot.ContactRobot` and its ``q0``
        (rebuilt from the model when not given).
    **overrides
        Any :class:`Scenario` field (e.g. ``duration=1.0``, ``friction=0.1``,
        ``push=Push(...)``).

    Raises
    ------
    InputError
        For an unknown name or field.
    """
    key = ALIASES.get(name, name)
    if key not in SCENARIOS:
        raise InputError(
            f"unknown scenario {name!r}; choose one of {', '.join(SCENARIOS)}"
        )
    fields = {f.name for f in dataclasses.fields(Scenario)}
    bad = set(overrides) - fields
    if bad:
        raise InputError(
            f"unknown scenario field(s) {', '.join(sorted(bad))}; "
            f"known: {', '.join(sorted(fields))}"
        )
    if not is_flat_quadruped(model):
        return _urdf_scenario(key, model, quick, robot, q0, contact_offset, overrides)
    n_c = 4
    zero_offset = np.zeros(n_c)
    duration = _DURATION[key][1 if quick else 0]
    if key in ("rest", "mismatch"):
        offset, rho = zero_offset, np.zeros(model.n_static)
    else:
        offset, rho = physical_offset(model)
    rho_norm = float(np.linalg.norm(rho))
    if key in ("rest", "mismatch"):
        scale = physical_offset(model)[1]
        scale = float(np.linalg.norm(scale)) / RHO_NORM
    else:
        scale = rho_norm / RHO_NORM
    kw: dict = {
        "name": key,
        "description": SCENARIOS[key],
        "duration": duration,
        "offset": offset,
        "body_error": np.zeros(3) if key == "rest" else _initial_body_error(),
        "rho": rho,
        "rho_scale": scale,
    }
    if key in ("sine", "square"):
        if robot is None or q0 is None:
            robot, q0 = robot_from_model(model)
        rho_hat = rho / rho_norm
        kw["disturbance"] = "sines" if key == "sine" else "square"
        kw["wrench"] = scale * disturbance_wrench(model, robot, q0, rho_hat)
        # sine: the last period; square: the last second (it switches at t = 5 pi)
        kw["ss_window"] = 2 * math.pi if key == "sine" else 1.0
        if quick:
            kw["ss_window"] = 1.0
    if key == "push":
        kw["push"] = Push(PUSH_START, PUSH_DURATION, np.array([PUSH_FORCE, 0.0]))
    if key == "mismatch":
        p = model.parameters
        kw["params"] = {k: float(p[k]) * MISMATCH.get(k, 1.0) for k in ("l1", "m1", "l2", "m2")}
        kw["params"]["gravity"] = float(p.get("gravity", 9.81))
    kw.update(overrides)
    kw.setdefault("wrench", np.zeros(3))
    for k in ("offset", "body_error", "wrench"):
        kw[k] = np.asarray(kw[k], dtype=float).ravel()
    sc = Scenario(**kw)
    if sc.offset.shape != (n_c,):
        raise InputError(f"offset must have {n_c} entries [dx_f, dz_f, dx_r, dz_r]")
    if sc.body_error.shape != (3,):
        raise InputError("body_error must have 3 entries [dx, dz, dpitch]")
    if sc.wrench.shape != (3,):
        raise InputError("wrench must have 3 entries [Fx, Fz, My]")
    if not (sc.duration > 0 and math.isfinite(sc.duration)):
        raise InputError(f"duration must be positive and finite, got {sc.duration}")
    if not (sc.friction > 0 and math.isfinite(sc.friction)):
        raise InputError(f"friction must be positive, got {sc.friction}")
    return sc.replace(ss_window=min(float(sc.ss_window), float(sc.duration)))


#: URDF robots, ``offset``: every contact displaced by this vector (world) [m].
URDF_CONTACT_OFFSET = (OFFSET_SIZE, 0.0, 0.0)
#: URDF robots, ``mismatch``: true / modelled mass (and inertia) of the base body.
URDF_BASE_MASS_FACTOR = 1.10
#: Mass of the flat quadruped [kg]: a URDF robot's push is :data:`PUSH_FORCE` times its
#: mass over this one (the same velocity change, 0.18 m/s).
FLAT_QUADRUPED_MASS = 22.0


def _check_vec(sc: Scenario, name: str, n: int, what: str) -> None:
    if getattr(sc, name).shape != (n,):
        raise InputError(f"{name} must have {n} entries ({what}); got "
                         f"{getattr(sc, name).size}")


def _urdf_scenario(key, model, quick, robot, q0, contact_offset, overrides) -> Scenario:
    """A named scenario of a URDF robot.

    * ``offset``: every contact displaced by ``contact_offset`` (default 2 cm along x;
      a flat foot keeps its orientation): ``Scenario.offset`` holds the constrained rows;
    * ``body_error``: the base's tangent coordinates (free flyer ``[v_lin, w]`` in the
      base frame): :data:`INITIAL_ERROR_SCALE` x (1 cm forward, 2 cm up, 0.05 rad pitch);
    * ``sine`` / ``square``: the base wrench of :func:`disturbance_wrench` (6 entries,
      base frame), scaled like the flat quadruped's;
    * ``push``: a force along the base's x axis, :data:`PUSH_FORCE` x mass / 22 kg, for
      :data:`PUSH_DURATION` s from :data:`PUSH_START`;
    * ``mismatch``: the base body's mass and inertia x :data:`URDF_BASE_MASS_FACTOR`,
      contacts where the model puts them.
    """
    if robot is None or q0 is None:
        robot, q0 = robot_from_model(model)
    d = np.asarray(URDF_CONTACT_OFFSET if contact_offset is None else contact_offset,
                   dtype=float).ravel()
    if d.shape != (3,) or not np.all(np.isfinite(d)):
        raise InputError(f"contact_offset must be 3 finite numbers [dx, dy, dz] (m); got {d}")
    rows = []
    for c in robot.contacts:
        rows.append(np.concatenate([d, np.zeros(3)])[list(c.rows)])
    offset_full = np.concatenate(rows)
    rho_full = static_state_from_contact_offset(model, offset_full)
    n_base = int((~robot.actuated).sum())
    fields = {f.name for f in dataclasses.fields(Scenario)}
    bad = set(overrides) - fields
    if bad:
        raise InputError(
            f"unknown scenario field(s) {', '.join(sorted(bad))}; "
            f"known: {', '.join(sorted(fields))}"
        )
    still = key in ("rest", "mismatch")
    offset = np.zeros_like(offset_full) if still else offset_full
    rho = np.zeros(model.n_static) if still else rho_full
    scale = float(np.linalg.norm(rho_full)) / RHO_NORM
    err3 = _initial_body_error()  # [dx, dz, dpitch]
    err = np.zeros(n_base)
    if n_base == 6:
        err[[0, 2, 4]] = err3
    elif n_base == 3:
        err[:] = err3
    mass = float(sum(i.mass for i in robot.model.inertias))
    kw: dict = {
        "name": key,
        "description": SCENARIOS[key],
        "duration": _DURATION[key][1 if quick else 0],
        "offset": offset,
        "body_error": np.zeros(n_base) if key == "rest" else err,
        "rho": rho,
        "rho_scale": scale,
        "wrench": np.zeros(n_base),
    }
    if key in ("sine", "square"):
        kw["disturbance"] = "sines" if key == "sine" else "square"
        rho_hat = rho_full / np.linalg.norm(rho_full)
        kw["wrench"] = scale * disturbance_wrench(model, robot, q0, rho_hat)
        kw["ss_window"] = 1.0 if quick else (2 * math.pi if key == "sine" else 1.0)
    if key == "push":
        force = np.zeros(min(n_base, 3))
        force[0] = PUSH_FORCE * mass / FLAT_QUADRUPED_MASS
        kw["push"] = Push(PUSH_START, PUSH_DURATION, force)
    if key == "mismatch":
        kw["params"] = {BASE_MASS_FACTOR: URDF_BASE_MASS_FACTOR}
    kw.update(overrides)
    for k in ("offset", "body_error", "wrench"):
        kw[k] = np.asarray(kw[k], dtype=float).ravel()
    sc = Scenario(**kw)
    _check_vec(sc, "offset", robot.n_constraints, "the constrained rows of every contact")
    _check_vec(sc, "body_error", n_base, "the base's velocity coordinates")
    _check_vec(sc, "wrench", n_base, "a generalized force on the base coordinates")
    if not (sc.duration > 0 and math.isfinite(sc.duration)):
        raise InputError(f"duration must be positive and finite, got {sc.duration}")
    if not (sc.friction > 0 and math.isfinite(sc.friction)):
        raise InputError(f"friction must be positive, got {sc.friction}")
    return sc.replace(ss_window=min(float(sc.ss_window), float(sc.duration)))


def resolve_run(scenario, model, rate: float, delay_samples: int) -> tuple[Scenario, float]:
    """Check the arguments both robot engines share; return ``(scenario, rate)``.

    Raises
    ------
    InputError
        Unknown scenario type, a non-positive rate, or ``delay_samples`` not 0 or 1.
    """
    if isinstance(scenario, str):
        scenario = make_scenario(scenario, model)
    if not isinstance(scenario, Scenario):
        raise InputError(f"scenario must be a Scenario or a name, got {type(scenario).__name__}")
    rate = float(rate)
    if delay_samples not in (0, 1):
        raise InputError(f"delay_samples must be 0 or 1, got {delay_samples!r}")
    if not (rate > 0 and math.isfinite(rate)):
        raise InputError(f"rate must be positive, got {rate}")
    return scenario, rate
