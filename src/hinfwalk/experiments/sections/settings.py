"""What defines a run: the settings, the designs compared, the paper's numbers, the set-up.

The set-up (documented in ``docs/experiments.md``) is described in
:mod:`hinfwalk.experiments.paper`.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from hinfwalk.errors import HinfwalkError
from hinfwalk.model.linear import ConstrainedLinearModel
from hinfwalk.simulate.linear import (
    DEFAULT_CONFIGURATION_ERROR,
    DEFAULT_CONTACT_OFFSET,
    RHO_NORM,
    initial_active_state,
    static_state,
)

__all__ = ["DESIGNS", "SAMPLED_DESIGNS", "PAPER", "Settings", "Setup", "setup"]

#: The designs compared, in report order: (name, method, extra design options, label).
DESIGNS: tuple[tuple[str, str, dict, str], ...] = (
    ("proposed", "hinf", {"max_cond": None}, "proposed H-inf, problem (14) as in the paper"),
    ("proposed_conditioned", "hinf", {}, "proposed H-inf, library default (cond(P) <= 1e3)"),
    ("proposed_rate", "hinf", {"max_pole": None},
     "proposed H-inf, poles |lambda| <= max_pole rad/s (for a 1 kHz controller)"),
    ("robust", "robust", {}, "robust H-inf, problem (21)"),
    ("robust_bounded", "robust", {"max_gain": None},
     "robust H-inf, ||K||_2 <= max_gain (gains for the motors and a 1 kHz controller)"),
    ("clqr", "clqr", {}, "CLQR (Q = 2000 I, R = 0.5 I)"),
    ("observer", "observer", {}, "observer-based H-inf [26] (rebuilt)"),
)

#: The designs for the sampled loop the robot runs (rate ``Settings.robot_rate``, one
#: sample of delay), added to the robot section: (name, method, options, label).
SAMPLED_DESIGNS: tuple[tuple[str, str, dict, str], ...] = (
    ("hinf_sampled", "hinf", {}, "H-inf for the sampled loop (D6), ||K||_2 <= 500"),
    ("robust_sampled", "robust", {}, "robust H-inf for the sampled loop (D7), ||K||_2 <= 500"),
    ("robust_sampled_integral", "robust", {"integral": True},
     "robust H-inf for the sampled loop with integral action, ||K||_2 <= 500"),
    ("dlqr", "clqr", {}, "DLQR on the sampled loop (Q = 2000 I, R = 0.5 I)"),
    ("dlqr_integral", "clqr", {"integral": True},
     "DLQR on the sampled loop with integral action (Q = 2000 I, R = 0.5 I)"),
)

#: The paper's numbers (NOTES.md's table), for the report's comparison. They are the
#: paper's claims, never our results.
PAPER: dict[str, Any] = {
    "n_variables": {"proposed": 62, "clqr": 60, "observer": 369},
    "solve_time_s": {"proposed": 0.103, "clqr": 0.022, "observer": 28.207},
    "steady_state_error": {"proposed": 0.0036, "clqr": 0.2094, "observer": 0.0007},
    "rho_norm": 0.412,
    "clqr_weights": {"Q": "2000 I6", "R": "0.5 I4"},
    "robust_gamma": 0.092,
    "realization_range": [0.02167, 0.02178],
    "betas": [0.001, 0.01],
    "spatial_n_variables": 288,
    "cost_exponent": 4,
}


@dataclass(frozen=True)
class Settings:
    """Everything that defines a run of the experiments (all of it goes in report.json).

    Attributes
    ----------
    seed : int
        Seed of the random realizations (the only random draw).
    quick : bool
        Reduced grids and counts (CI).
    solver : str or None
        The SDP solver of every design and analysis (None: each module's default, the
        native solver with Clarabel as fallback). Table 2 solves each hinf /
        robust design a second time with the other solver (:func:`solver_comparison`).
    offset : tuple of 4 floats
        Direction of the foot offset that defines ``rho``.
    rho_norm : float
        ``||rho||``.
    configuration_error : tuple of 7 floats
        Initial configuration error (projected onto the constraint tangent).
    direction : {"rho", "ones"}
        How the scalar disturbance enters the static-state channels.
    dt : float
        Simulation grid step [s].
    max_pole : float
        Pole-radius bound [rad/s] of the ``proposed_rate`` design (a closed loop a
        1 kHz sampled controller with one sample of delay can run).
    max_gain : float
        Gain bound ``||K||_2`` of the ``robust_bounded`` design (gains the
        motors can produce, stable at 1 kHz).
    realizations, kappas, count_per_kappa, alphas, betas, pareto_gain_factors, pareto_torques
        Sizes of the studies.
    """

    seed: int = 0
    quick: bool = False
    solver: str | None = None
    offset: tuple[float, ...] = DEFAULT_CONTACT_OFFSET
    rho_norm: float = RHO_NORM
    configuration_error: tuple[float, ...] = DEFAULT_CONFIGURATION_ERROR
    direction: str = "rho"
    dt: float = 1e-3
    max_pole: float = 200.0
    max_gain: float = 500.0
    pareto_gain_factors: tuple[float, ...] = (0.3, 0.45, 0.6, 0.75, 0.9, 1.0, 1.5)
    realizations: int = 200
    kappas: tuple[float, ...] = (0.25, 0.5, 0.75, 1.0, 1.5, 2.0)
    count_per_kappa: int = 30
    alphas: tuple[float, ...] = tuple(float(a) for a in np.logspace(-3, 3, 13))
    betas: tuple[float, ...] = (1e-3, 1e-2)
    pareto_torques: tuple[float, ...] = (10.0, 30.0, 100.0, 300.0, 1000.0)
    sections: tuple[str, ...] = ("robot", "spatial")
    #: where the alpha / kappa sweeps run (hinfwalk.distributed.Executor); same numbers
    workers: int | None = None
    scheduler: str | None = None
    #: The robot section's loop, the same for every design: rate [Hz] (one sample of delay)
    #: and motor saturation [N m] (every joint, every design; ``None``: none).
    robot_rate: float = 1000.0
    robot_torque_limit: float | None = 50.0
    #: Add the designs for the sampled loop (SAMPLED_DESIGNS) to the robot section.
    robot_sampled: bool = True

    @classmethod
    def make(cls, *, seed: int = 0, quick: bool = False, solver: str | None = None,
             **kw: Any) -> Settings:
        """Defaults for a full or a ``quick`` run, overridden by ``kw``."""
        base: dict[str, Any] = {"seed": seed, "quick": quick, "solver": solver}
        if quick:
            base.update(
                dt=5e-3,
                realizations=20,
                kappas=(0.5, 1.0, 2.0),
                count_per_kappa=6,
                alphas=tuple(float(a) for a in np.logspace(-2, 2, 5)),
                pareto_gain_factors=(0.4, 0.7, 1.0),
                pareto_torques=(30.0, 300.0),
            )
        base.update(kw)
        return cls(**base)

    def to_dict(self) -> dict[str, Any]:
        return {k: (list(v) if isinstance(v, tuple) else v) for k, v in asdict(self).items()}


@dataclass
class Setup:
    """The model and the experiment's fixed inputs (from :func:`setup`)."""

    model: ConstrainedLinearModel
    rho: np.ndarray
    r0: np.ndarray
    offset_m: np.ndarray
    info: dict = field(default_factory=dict)


def _solver_kw(settings: Settings) -> dict[str, Any]:
    return {} if settings.solver is None else {"solver": settings.solver}


def setup(settings: Settings, model: ConstrainedLinearModel | None = None) -> Setup:
    """Build the flat quadruped (unless given), ``rho`` and ``r(0)``.

    Returns
    -------
    Setup
        ``offset_m`` is the foot offset [m] whose static state is ``rho``.
    """
    from hinfwalk.model.flat_quadruped import flat_quadruped_model
    from hinfwalk.model.linearize import static_state_from_contact_offset

    model = model if model is not None else flat_quadruped_model()
    rho = static_state(model, settings.offset, settings.rho_norm)
    try:
        unit = static_state_from_contact_offset(model, np.asarray(settings.offset, float))
        offset_m = np.asarray(settings.offset, float) * settings.rho_norm / np.linalg.norm(unit)
    except HinfwalkError:
        offset_m = np.full(len(settings.offset), math.nan)
    r0 = initial_active_state(model, settings.configuration_error)
    info = {
        "name": model.name,
        "dims": {"n_active": model.n_active, "n_input": model.n_input,
                 "n_static": model.n_static, "n_output": model.n_output},
        "pose": model.pose,
        "parameters": {k: v for k, v in (model.parameters or {}).items()
                       if k in ("l1", "m1", "l2", "m2", "gravity")},
        "u0": None if model.u0 is None else np.asarray(model.u0).tolist(),
        "open_loop_eigenvalues_real": sorted(np.linalg.eigvals(model.A_r).real.tolist()),
        "rho": rho.tolist(),
        "rho_norm": float(np.linalg.norm(rho)),
        "contact_offset_direction": list(settings.offset),
        "contact_offset_m": offset_m.tolist(),
        "r0": r0.tolist(),
        "r0_norm": float(np.linalg.norm(r0)),
        "configuration_error": list(settings.configuration_error),
        "disturbance_direction": settings.direction,
    }
    return Setup(model, rho, r0, offset_m, info)

