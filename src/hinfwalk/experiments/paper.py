"""The experiments of Section 5 of the paper, each a function returning plain data.

Every function takes what earlier stages produced (the model, the controllers) and
returns dictionaries of numbers, lists and numpy arrays; nothing here plots or
writes files (see :mod:`hinfwalk.experiments.figures` and
:mod:`hinfwalk.experiments.report`). :func:`run_all` chains them for
``hinfwalk reproduce``.

The set-up (documented in ``docs/experiments.md``):

* **static states** ``rho``: the feet stand where the model does not put them, the
  offset ``[dx_f, dz_f, dx_r, dz_r]`` along
  :data:`~hinfwalk.simulate.linear.DEFAULT_CONTACT_OFFSET` (front foot on a step
  and ahead, rear foot behind: a wider stance than modelled) scaled so that
  ``||rho|| = 0.412`` (the paper's value);
* **initial error** ``r(0)``: the body 2 cm high, 1 cm forward and pitched by
  0.05 rad, the legs following with the feet on the ground
  (:data:`~hinfwalk.simulate.linear.DEFAULT_CONFIGURATION_ERROR`);
* **disturbances** ``d(t)`` enter along ``rho / ||rho||`` on top of ``rho``;
* **designs**: ``proposed`` is problem (14) at the default weights (the paper's
  Section 5.1, ``max_cond=None``), ``proposed_conditioned`` the library default
  (``cond(P) <= 1e3``), ``proposed_rate`` with the closed-loop poles in
  ``|lambda| <= 200`` rad/s (runnable at 1 kHz), ``robust`` problem (21)
  (on a scaled-down uncertainty if the full one is infeasible), ``clqr`` the
  constrained LQR (``Q = 2000 I``, ``R = 0.5 I``), ``observer`` the rebuilt
  observer-based baseline [26]; all SDPs with one solver, each hinf / robust design
  solved again by the other SDP solver for Table 2's solver columns.
"""

from __future__ import annotations

import math
import platform
import sys
import time
import traceback
import warnings
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from hinfwalk.errors import HinfwalkError
from hinfwalk.model.linear import ConstrainedLinearModel
from hinfwalk.simulate.linear import (
    DEFAULT_CONFIGURATION_ERROR,
    DEFAULT_CONTACT_OFFSET,
    RHO_NORM,
    closed_loop_of,
    initial_active_state,
    simulate,
    static_state,
)
from hinfwalk.simulate.signals import DISTURBANCES

__all__ = [
    "Settings",
    "DESIGNS",
    "PAPER",
    "setup",
    "run_designs",
    "controller_summary",
    "responses",
    "solver_comparison",
    "table2",
    "rms_gains",
    "brl_vs_exact",
    "realizations",
    "kappa_sweep",
    "alpha_sweeps",
    "pareto",
    "robot_section",
    "spatial_section",
    "claims",
    "run_all",
]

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


# ------------------------------------------------------------------------ designs
def controller_summary(ctrl) -> dict[str, Any]:
    """The scalars of a :class:`~hinfwalk.design.types.Controller` (no matrices but K)."""
    c = ctrl.certificate
    sampled = c.extra.get("sampled") if isinstance(c.extra, dict) else None
    K = np.asarray(ctrl.K, dtype=float)
    return {
        "method": ctrl.method,
        "alpha": ctrl.alpha,
        "beta": ctrl.beta,
        "gamma": float(ctrl.gamma),
        "K": K.tolist(),
        "gain_fro": float(np.linalg.norm(K)),
        "gain_2": float(np.linalg.norm(K, 2)),
        "closed_loop_states": int(np.asarray(ctrl.closed_loop.A).shape[0]),
        "certificate": {
            "valid": bool(c.valid),
            "max_real_eig": float(c.max_real_eig),
            "hinf_norm": float(c.hinf_norm),
            "lmi_margin": float(c.lmi_margin),
            "cond_P": float(c.cond_P),
            "sampled": sampled,
        },
        "solver": {
            "name": ctrl.solver.name,
            "status": ctrl.solver.status,
            "solve_time_s": float(ctrl.solver.solve_time_s),
            "wall_time_s": float(ctrl.solver.wall_time_s),
            "iterations": ctrl.solver.iterations,
            "n_variables": int(ctrl.solver.n_variables),
            "n_solves": int(getattr(ctrl.solver, "n_solves", 1)),
            "tried": list(ctrl.solver.tried),
        },
        "options": dict(ctrl.options),
        "observer": (
            {"eps_best": ctrl.extra.get("eps_best"), "eps_grid": ctrl.extra.get("eps_grid"),
             "state": ctrl.extra.get("state")}
            if ctrl.method == "observer" else None
        ),
    }


def _suggested_scale(message: str) -> float | None:
    """The uncertainty scale a design error message suggests ("scaled by about 0.156")."""
    import re

    m = re.search(r"scaled by about ([0-9]*\.?[0-9]+(?:[eE][-+]?[0-9]+)?)", message)
    if not m:
        return None
    try:
        f = float(m.group(1))
    except ValueError:
        return None
    return f if 0 < f < 1 else None


def run_designs(setup_: Setup, settings: Settings,
                progress: Callable[[str], None] | None = None) -> dict[str, dict[str, Any]]:
    """Design every controller of :data:`DESIGNS` once, with the run's solver.

    The robust design is first tried on the model's full uncertainty; if problem
    (21) is infeasible there, it is retried with the ``M`` blocks scaled down (the
    factor the design error suggests, else halving, at most three retries), and the
    entry records the scale (``uncertainty_scale``) and the model it was certified
    for (``model``); the realization studies then use that model.

    Returns
    -------
    dict
        name -> ``{"label", "method", "ok", "controller" (Controller or None),
        "summary" (dict or None), "error" (str or None), "wall_time_s",
        "uncertainty_scale", "attempts", "model"}``. A design that raises a
        :class:`~hinfwalk.errors.HinfwalkError` is reported with ``ok = False`` and
        the message.
    """
    from hinfwalk.design import design
    from hinfwalk.design.backends import native, native_jit

    # load the native solver's compiled iteration before the first timed design (the
    # first solve of a process would otherwise carry its 0.25-0.6 s load); where it is
    # not compiled yet, a background process compiles it and the numpy loop answers
    t_load = native.warm_up() if native_jit.ready() else 0.0
    if progress and t_load > 1.0:
        progress(f"native solver's compiled iteration loaded in {t_load:.1f} s")
    out: dict[str, dict[str, Any]] = {}
    for name, method, extra, label in DESIGNS:
        kw: dict[str, Any] = dict(extra)
        for bound in ("max_pole", "max_gain"):
            if bound in kw:
                kw[bound] = getattr(settings, bound)
                label = label.replace(bound, f"{kw[bound]:g}")
        if method != "clqr":
            kw.update(_solver_kw(settings))
        t0 = time.perf_counter()
        entry: dict[str, Any] = {"label": label, "method": method, "options": kw,
                                 "uncertainty_scale": 1.0, "attempts": [],
                                 "model": setup_.model}
        scale = 1.0
        model = setup_.model
        for _attempt in range(4):
            ta = time.perf_counter()
            try:
                with warnings.catch_warnings(record=True) as caught:
                    warnings.simplefilter("always")
                    ctrl = design(model, method, **kw)
                entry.update(ok=True, controller=ctrl, summary=controller_summary(ctrl),
                             error=None, warnings=[str(w.message) for w in caught],
                             uncertainty_scale=scale, model=model)
                entry["attempts"].append({"uncertainty_scale": scale, "ok": True,
                                          "time_s": time.perf_counter() - ta})
                break
            except HinfwalkError as exc:
                msg = f"{type(exc).__name__}: {exc}"
                entry["attempts"].append({"uncertainty_scale": scale, "ok": False,
                                          "time_s": time.perf_counter() - ta,
                                          "error": msg[:400]})
                if not entry["attempts"][0].get("error_full"):
                    entry["attempts"][0]["error_full"] = msg
                entry.update(ok=False, controller=None, summary=None,
                             error=entry["attempts"][0]["error_full"], warnings=[])
                if method != "robust" or model.uncertainty is None:
                    break
                nxt = _suggested_scale(str(exc))
                scale = 0.9 * nxt * scale if nxt is not None else 0.5 * scale
                model = setup_.model.with_uncertainty(setup_.model.uncertainty.scaled(scale))
                if progress:
                    progress(f"design {name}: infeasible at uncertainty scale "
                             f"{entry['attempts'][-1]['uncertainty_scale']:.3g}; retrying at "
                             f"{scale:.3g}")
        for a in entry["attempts"]:
            a.pop("error_full", None)
        entry["wall_time_s"] = time.perf_counter() - t0
        out[name] = entry
        if progress:
            if entry["ok"]:
                s = entry["summary"]
                sc = (f", uncertainty scaled by {scale:.3g}" if scale != 1.0 else "")
                progress(f"design {name}: gamma {s['gamma']:.4g}, ||K||_F {s['gain_fro']:.3g}, "
                         f"{s['solver']['n_variables']} variables, solver "
                         f"{s['solver']['solve_time_s']:.3f} s{sc} [{entry['wall_time_s']:.2f} s]")
            else:
                progress(f"design {name}: FAILED ({entry['error'][:160]})")
    return out


def _ok(designs: dict, name: str):
    d = designs.get(name)
    return d["controller"] if d and d.get("ok") else None


# ---------------------------------------------------------------------- responses
def responses(setup_: Setup, designs: dict, settings: Settings) -> dict[str, dict[str, Any]]:
    """Figs. 3-8: every design's response to ``rho`` alone and with each disturbance.

    Returns
    -------
    dict
        name -> disturbance -> ``{"t", "z", "w", "d" (arrays), "summary" (dict),
        "label", "formula"}``.
    """
    out: dict[str, dict[str, Any]] = {}
    for name, entry in designs.items():
        ctrl = entry.get("controller")
        if ctrl is None:
            continue
        system = closed_loop_of(ctrl, setup_.model)
        out[name] = {}
        for dname, dist in DISTURBANCES.items():
            if settings.quick and dname != "none" and name not in ("proposed", "clqr"):
                continue  # quick: the disturbed runs of the figures only
            res = simulate(system, setup_.rho, disturbance=dname, direction=settings.direction,
                           x0=setup_.r0, t_final=20.0 if dname == "none" else 60.0,
                           dt=settings.dt)
            out[name][dname] = {
                "t": res.t, "z": res.z, "w": res.w, "d": res.d,
                "summary": res.summary(), "label": entry["label"], "formula": dist.formula,
            }
    return out


#: Relative gamma difference within which the native solver and CVXPY+Clarabel are said
#: to agree. Both stop at relative gaps of ~1e-8; on a well-posed optimum their gammas then
#: agree to ~1e-6 (docs/solver.md, "Benchmark": 1.5e-6 hinf, 1.9e-6 robust on the flat
#: quadruped), but where gamma sits on a flat optimum of the objective (the max_gain
#: design: objective to 1.2e-4, gamma to 5.8e-5 there) only the objective is pinned down.
GAMMA_AGREE_RTOL = 1e-4


def _solver_run(ctrls: list) -> dict[str, Any]:
    """The first of repeated solves of one problem, with the median times of all."""
    ctrl = ctrls[0]
    s = ctrl.solver
    return {"solver": s.name, "status": s.status,
            "solve_time_s": float(np.median([c.solver.solve_time_s for c in ctrls])),
            "wall_time_s": float(np.median([c.solver.wall_time_s for c in ctrls])),
            "repeats": len(ctrls), "iterations": s.iterations,
            "n_solves": int(getattr(s, "n_solves", 1)), "gamma": float(ctrl.gamma),
            "certificate_valid": all(bool(c.certificate.valid) for c in ctrls),
            "objective_value": ctrl.extra.get("objective_value")}


def solver_comparison(designs: dict, progress: Callable[[str], None] | None = None,
                      repeats: int = 1) -> dict[str, dict[str, Any]]:
    """Table 2's solver columns: each SDP design solved by both SDP solvers.

    Every ``hinf`` / ``robust`` design of :func:`run_designs` is designed again, on
    the same model (the uncertainty scale it was certified at) with the same options,
    ``repeats`` times by each solver in turn: the native interior-point solver
    (``solver="native"``) and CVXPY+Clarabel (``solver="CLARABEL"``). Both are timed here,
    after the designs stage has paid the one-off costs (imports, first calls), so that
    neither solver's time includes them; the times are the medians over the repeats.
    The observer-based baseline (13 SDPs, run with the run's solver; its native /
    Clarabel comparison is ``benchmarks/bench_observer.py``) and CLQR (a Riccati
    equation) have no second run.

    Returns
    -------
    dict
        name -> ``{"native": run, "clarabel": run, "gamma_rel_diff",
        "objective_rel_diff", "gamma_agree" (within :data:`GAMMA_AGREE_RTOL`),
        "both_valid", "time_ratio_native_over_clarabel"}``, each run ``{"solver",
        "status", "solve_time_s", "wall_time_s" (``hinfwalk.design`` end to end,
        certificate included), "repeats", "iterations", "n_solves", "gamma",
        "certificate_valid", "objective_value"}``; ``{"error": ...}`` where a solver
        failed on the problem.
    """
    from hinfwalk.design import design
    from hinfwalk.design.backends import native, native_jit

    # the native times are the compiled iteration's: a compile started in the background
    # by the designs stage is waited for (the numpy loop answered the designs meanwhile)
    if native_jit.AVAILABLE:
        native_jit.wait_for_background()
        native.warm_up()

    out: dict[str, dict[str, Any]] = {}
    for name, entry in designs.items():
        if entry.get("method") not in ("hinf", "robust") or not entry.get("ok"):
            continue
        kw = {k: v for k, v in entry.get("options", {}).items() if k != "solver"}
        runs: dict[str, list] = {"native": [], "clarabel": []}
        failed = None
        for _ in range(max(1, int(repeats))):
            for key, sname in (("native", "native"), ("clarabel", "CLARABEL")):
                try:
                    with warnings.catch_warnings():
                        warnings.simplefilter("ignore")  # the first run recorded the warnings
                        runs[key].append(design(entry["model"], entry["method"], solver=sname,
                                                **kw))
                except HinfwalkError as exc:
                    failed = f"{sname}: {type(exc).__name__}: {exc}"[:400]
                    break
            if failed is not None:
                break
        if failed is not None:
            out[name] = {"error": failed}
            continue
        first = {k: v[0] for k, v in runs.items()}
        g_n, g_c = float(first["native"].gamma), float(first["clarabel"].gamma)
        rel = abs(g_n - g_c) / max(abs(g_n), abs(g_c), 1e-300)
        o_n = first["native"].extra.get("objective_value")
        o_c = first["clarabel"].extra.get("objective_value")
        obj_rel = (abs(o_n - o_c) / max(abs(o_n), abs(o_c), 1e-300)
                   if o_n is not None and o_c is not None else None)
        row: dict[str, Any] = {k: _solver_run(c) for k, c in runs.items()}
        row.update(
            gamma_rel_diff=rel,
            objective_rel_diff=obj_rel,
            gamma_agree=bool(rel <= GAMMA_AGREE_RTOL),
            both_valid=bool(row["native"]["certificate_valid"]
                            and row["clarabel"]["certificate_valid"]),
            time_ratio_native_over_clarabel=(
                row["native"]["solve_time_s"] / row["clarabel"]["solve_time_s"]
                if row["clarabel"]["solve_time_s"] > 0 else None),
        )
        out[name] = row
        if progress:
            progress(f"solvers {name}: native {row['native']['solve_time_s'] * 1e3:.2f} ms, "
                     f"Clarabel {row['clarabel']['solve_time_s'] * 1e3:.2f} ms, gamma "
                     f"relative difference {rel:.2e}")
    return out


def table2(designs: dict, resp: dict, comparison: dict | None = None) -> dict[str, Any]:
    """Table 2: steady-state error, decision variables and solver time per design.

    The steady-state error is ``||r(t_end)||`` of the simulated response to ``rho``
    (``d = 0``) after the transients have decayed, beside the closed form
    ``||C (A_r + B K)^{-1} A_rho rho||``. ``comparison`` (from
    :func:`solver_comparison`) adds each SDP design's ``solvers`` entry: the native
    solver's and CVXPY+Clarabel's times on the same problem.
    """
    rows: dict[str, Any] = {}
    comparison = comparison or {}
    for name, entry in designs.items():
        row: dict[str, Any] = {"label": entry["label"], "ok": entry["ok"]}
        if name in comparison:
            row["solvers"] = comparison[name]
        if entry["ok"]:
            s = entry["summary"]
            r = resp.get(name, {}).get("none", {}).get("summary", {})
            row.update(
                steady_state_error=r.get("z_final"),
                steady_state_error_closed_form=r.get("z_steady_closed_form"),
                t_end_s=r.get("t_end"),
                transients_decayed=r.get("transients_decayed"),
                n_variables=s["solver"]["n_variables"],
                solve_time_s=s["solver"]["solve_time_s"],
                wall_time_s=s["solver"]["wall_time_s"],
                n_solves=s["solver"]["n_solves"],
                iterations=s["solver"]["iterations"],
                solver=s["solver"]["name"],
                status=s["solver"]["status"],
                gamma=s["gamma"],
                hinf_norm=s["certificate"]["hinf_norm"],
                gain_fro=s["gain_fro"],
                stable_at_rate=(s["certificate"]["sampled"] or {}).get("stable"),
                uncertainty_scale=entry.get("uncertainty_scale", 1.0),
            )
        else:
            row["error"] = entry["error"]
        rows[name] = row
    return {"rows": rows, "paper": {k: PAPER[k] for k in
                                    ("n_variables", "solve_time_s", "steady_state_error")}}


def rms_gains(setup_: Setup, designs: dict, settings: Settings) -> dict[str, Any]:
    """Section 2 / 5.2: measured ``||z||_M / ||w||_M`` beside the H-infinity norm and gamma."""
    from hinfwalk.simulate.rms_study import rms_gain_study

    out: dict[str, Any] = {}
    names = ("proposed", "proposed_conditioned", "proposed_rate", "clqr", "observer")
    for name in names[:1] + names[3:4] if settings.quick else names:
        ctrl = _ok(designs, name)
        if ctrl is None:
            continue
        system = closed_loop_of(ctrl, setup_.model)
        periods = 2 if settings.quick else 4
        # a 5 ms grid: the FOH error of the sines is O((omega h)^2) ~ 1e-4, the square
        # wave's switching error O(h / period) ~ 2e-4 of the RMS norms
        out[name] = rms_gain_study(system, setup_.rho, gamma=ctrl.gamma,
                                   direction=settings.direction, periods=periods,
                                   dt=max(settings.dt, 5e-3))
    return out


def brl_vs_exact(designs: dict, settings: Settings) -> dict[str, Any]:
    """Section 4.3: the BRL bound of each closed loop (K fixed) beside its exact norm."""
    from hinfwalk.analysis.brl import brl_bound

    out: dict[str, Any] = {}
    for name, entry in designs.items():
        ctrl = entry.get("controller")
        if ctrl is None:
            continue
        cl = ctrl.closed_loop
        t0 = time.perf_counter()
        try:
            kw = {} if settings.solver is None else {"solver": settings.solver}
            b = brl_bound(cl.A, cl.B, cl.C, cl.D, **kw)
            out[name] = {"brl_gamma": b.gamma, "exact_norm": b.exact_norm,
                         "design_gamma": float(ctrl.gamma), "status": b.status,
                         "solver": b.solver, "lmi_margin": b.lmi_margin,
                         "ratio_brl_to_exact": (b.gamma / b.exact_norm if b.exact_norm > 0
                                                else math.nan),
                         "time_s": time.perf_counter() - t0}
        except HinfwalkError as exc:
            out[name] = {"error": f"{type(exc).__name__}: {exc}", "exact_norm":
                         float(ctrl.certificate.hinf_norm), "design_gamma": float(ctrl.gamma)}
    return out


# ------------------------------------------------------------------- uncertainty
def _study_controller(designs: dict, setup_: Setup) -> tuple[str | None, Any, str, Any, float]:
    """(name, controller, note, model, uncertainty scale) of the realization studies."""
    rob = designs.get("robust") or {}
    ctrl = _ok(designs, "robust")
    if ctrl is not None:
        scale = float(rob.get("uncertainty_scale", 1.0))
        note = ""
        if scale != 1.0:
            note = (f"problem (21) is infeasible for the model's full uncertainty; the robust "
                    f"design and the realizations use the M blocks scaled by {scale:.3g}")
        return "robust", ctrl, note, rob.get("model", setup_.model), scale
    for alt in ("proposed_conditioned", "proposed"):
        ctrl = _ok(designs, alt)
        if ctrl is not None:
            return alt, ctrl, (
                f"the robust design failed ({(rob.get('error') or '')[:200]}); the study uses "
                f"the '{alt}' design's K instead, whose gamma is a bound for the nominal model "
                "only"
            ), setup_.model, 1.0
    return None, None, "no design available", setup_.model, 1.0


def _worst_case_bracket(model: ConstrainedLinearModel, K, kappa: float,
                        settings: Settings) -> dict[str, Any]:
    """Upper and lower bounds on the worst case over ``||F_i||_2 <= kappa`` (no sampling;
    :mod:`hinfwalk.analysis.worstcase`)."""
    from hinfwalk.analysis.worstcase import uncertain_loop, worst_case_loop

    r = worst_case_loop(uncertain_loop(model, K), kappa, samples=0, seed=settings.seed,
                        restarts=2 if settings.quick else 6, solver=settings.solver,
                        margin=False)
    return {"kappa": float(kappa), "lower": r.lower, "upper": r.upper,
            "upper_method": r.upper_method, "upper_fixed_K_lmi": r.upper_fixed_K_lmi,
            "upper_mu": r.upper_mu, "peak_frequency_rad_s": r.peak_frequency_rad_s,
            "lower_F": [np.asarray(F).tolist() for F in r.lower_F]}


def realizations(setup_: Setup, designs: dict, settings: Settings) -> dict[str, Any]:
    """Section 5.3, Fig. 9: the design's gamma against the BRL bounds gamma_i of
    ``settings.realizations`` realizations with ``||F_i||_2 <= 1``, and the worst case over
    all of them bracketed without sampling (with the robust stability margin)."""
    from hinfwalk.analysis.realizations import realization_study

    name, ctrl, note, model, scale = _study_controller(designs, setup_)
    if ctrl is None or model.uncertainty is None:
        return {"available": False, "reason": note or "the model has no uncertainty blocks"}
    solver = settings.solver or ("CLARABEL", "CVXOPT")
    st = realization_study(model, ctrl.K, 1.0, settings.realizations, settings.seed,
                           solver, with_brl=True)
    g = [x for x in st["gamma_brl"] if x is not None and math.isfinite(x)]
    ex = st["hinf_norm"]
    pairs = [(gi, ei) for gi, ei in zip(st["gamma_brl"], ex, strict=True)
             if gi is not None and math.isfinite(gi)]
    gs = st["gamma_brl_stats"]
    gamma = float(ctrl.gamma)
    return {
        "available": True,
        "design": name,
        "note": note,
        "uncertainty_scale": scale,
        "kappa": 1.0,
        "gamma": gamma,
        "count": st["count"],
        "count_brl": len(g),
        "seed": settings.seed,
        "gammas": g,
        "exact": ex,
        "min": gs["min"], "max": gs["max"], "mean": gs["mean"], "std": gs["std"],
        "relative_spread": (gs["max"] - gs["min"]) / gs["mean"] if g else math.nan,
        "exact_stats": st["hinf_norm_stats"],
        "nominal_hinf_norm": st["nominal_hinf_norm"],
        "n_unstable": st["n_unstable"],
        "uncertainty_relative": _relative_uncertainty(model),
        "all_below_gamma": bool(g and max(g) <= gamma * (1 + 1e-6)),
        "all_above_exact": bool(pairs and all(gi >= ei * (1 - 1e-6) for gi, ei in pairs)),
        "gamma_over_mean": gamma / gs["mean"] if g else math.nan,
        "brl_failures": st["brl_failures"][:10],
        "n_brl_failures": len(st["brl_failures"]),
        "worst_case": _worst_case_bracket(model, ctrl.K, 1.0, settings),
        "stability_margin": _stability_margin(model, ctrl.K, settings),
    }


def _stability_margin(model: ConstrainedLinearModel, K, settings: Settings) -> dict[str, Any]:
    from hinfwalk.analysis.worstcase import stability_margin, uncertain_loop

    sm = stability_margin(uncertain_loop(model, K), seed=settings.seed, solver=settings.solver)
    return {"lower": sm["lower"], "upper": sm["upper"]}


def _relative_uncertainty(model: ConstrainedLinearModel) -> dict[str, float]:
    """Largest relative change each block allows: ``||M_i|| ||N_i|| / ||nominal||`` (2-norms)."""
    unc = model.uncertainty
    out: dict[str, float] = {}
    for name, M, N, X in (("A_r", unc.M1, unc.N1, model.A_r), ("B", unc.M2, unc.N2, model.B),
                          ("A_rho", unc.M3, unc.N3, model.A_rho)):
        M, N, X = (np.asarray(v, float) for v in (M, N, X))
        if M.size and N.size and np.linalg.norm(X, 2) > 0:
            out[name] = float(np.linalg.norm(M, 2) * np.linalg.norm(N, 2) / np.linalg.norm(X, 2))
    return out


def _linear_fit(x: np.ndarray, y: np.ndarray) -> dict[str, float]:
    ok = np.isfinite(x) & np.isfinite(y)
    x, y = x[ok], y[ok]
    if x.size < 2:
        return {"slope": math.nan, "intercept": math.nan, "r2": math.nan}
    A = np.vstack([x, np.ones_like(x)]).T
    (a, b), *_ = np.linalg.lstsq(A, y, rcond=None)
    res = y - (a * x + b)
    tot = float(np.sum((y - y.mean()) ** 2))
    r2 = 1.0 - float(np.sum(res**2)) / tot if tot > 0 else math.nan
    return {"slope": float(a), "intercept": float(b), "r2": r2}


def kappa_sweep(setup_: Setup, designs: dict, settings: Settings) -> dict[str, Any]:
    """Fig. 10: BRL bounds of realizations for growing ``kappa``, same K (designed for 1)."""
    from hinfwalk.analysis.realizations import kappa_sweep as _sweep

    name, ctrl, note, model, scale = _study_controller(designs, setup_)
    if ctrl is None or model.uncertainty is None:
        return {"available": False, "reason": note or "the model has no uncertainty blocks"}
    solver = settings.solver or ("CLARABEL", "CVXOPT")
    if settings.workers or settings.scheduler:
        from hinfwalk.analysis.chunked import kappa_sweep_distributed as _sweep  # same numbers

        dist = {"workers": settings.workers, "scheduler": settings.scheduler}
    else:
        dist = {}
    sw = _sweep(model, ctrl.K, settings.kappas, settings.count_per_kappa, settings.seed,
                with_brl=True, solver=solver, **dist)
    gammas = [[x for x in st["gamma_brl"] if x is not None and math.isfinite(x)]
              for st in sw["studies"]]
    spread = [float(np.ptp(g)) if g else math.nan for g in gammas]
    kap = np.asarray(sw["kappas"], float)
    return {
        "available": True,
        "design": name,
        "note": note,
        "uncertainty_scale": scale,
        "gamma": float(ctrl.gamma),
        "kappas": sw["kappas"],
        "count_per_kappa": sw["count_per_kappa"],
        "seed": settings.seed,
        "gammas": gammas,
        "min": [min(g) if g else math.nan for g in gammas],
        "max": [max(g) if g else math.nan for g in gammas],
        "mean": [float(np.mean(g)) if g else math.nan for g in gammas],
        "spread": spread,
        "exact_spread": sw["spread"],
        "n_unstable": sw["n_unstable"],
        "fit": _linear_fit(kap, np.asarray(spread, float)),
        "fit_le1": (_linear_fit(kap[kap <= 1 + 1e-12], np.asarray(spread, float)[kap <= 1 + 1e-12])
                    if int(np.sum(kap <= 1 + 1e-12)) >= 3 else None),
        "exact_fit": _linear_fit(kap, np.asarray(sw["spread"], float)),
        "nominal_hinf_norm": sw.get("nominal_hinf_norm"),
        "worst_case": [{k: v for k, v in _worst_case_bracket(model, ctrl.K, k, settings).items()
                        if k != "lower_F"} for k in sw["kappas"]],
    }


# ---------------------------------------------------------------------- sweeps
def alpha_sweeps(setup_: Setup, settings: Settings,
                 progress: Callable[[str], None] | None = None) -> list[dict[str, Any]]:
    """Figs. 11-12: ``||K||_F`` and ``gamma`` against ``alpha`` for each ``beta``."""
    from hinfwalk.analysis.sweeps import alpha_sweep

    dist: dict[str, Any] = {}
    if settings.workers or settings.scheduler:
        from hinfwalk.analysis.chunked import alpha_sweep_distributed as alpha_sweep  # same

        dist = {"workers": settings.workers, "scheduler": settings.scheduler}
    else:
        dist = {"progress": progress}
    out = []
    for b in settings.betas:
        sw = alpha_sweep(setup_.model, settings.alphas, b, method="hinf", rho=setup_.rho,
                         **dist, **_solver_kw(settings))
        sw["options"] = "library defaults of method 'hinf' (cond(P) <= 1e3)"
        out.append(sw)
    return out


def _alpha_shift(sweeps: list[dict]) -> float:
    """Median ratio alpha(beta_2) / alpha(beta_1) giving the same gamma (log interpolation)."""
    if len(sweeps) < 2:
        return math.nan
    s1, s2 = sweeps[0], sweeps[1]

    def pts(s):
        return [(math.log(a), g) for a, g, o in zip(s["alpha"], s["gamma"], s["ok"], strict=True)
                if o and g is not None and math.isfinite(g) and g > 0]

    p1, p2 = pts(s1), pts(s2)
    if len(p1) < 2 or not p2:
        return math.nan
    la1 = np.array([p[0] for p in p1])
    g1 = np.log(np.array([p[1] for p in p1]))
    order = np.argsort(g1)
    ratios = []
    for la2, g in p2:
        lg = math.log(g)
        if g1.min() <= lg <= g1.max():
            ratios.append(math.exp(la2 - float(np.interp(lg, g1[order], la1[order]))))
    return float(np.median(ratios)) if ratios else math.nan


def pareto(setup_: Setup, designs: dict, settings: Settings) -> dict[str, Any]:
    """Gamma, exact norm and steady-state error against ``max_gain`` / ``max_torque``.

    The gain bounds are ``settings.pareto_gain_factors`` times ``||K||_2`` of the
    library-default design (``proposed_conditioned``; factors above 1 leave the bound
    inactive and show the unbounded end of the front).
    """
    from hinfwalk.design.api import pareto_sweep

    ref = _ok(designs, "proposed_conditioned") or _ok(designs, "proposed")
    k_ref = float(np.linalg.norm(ref.K, 2)) if ref is not None else 1e3
    gains = [float(f * k_ref) for f in settings.pareto_gain_factors]
    rows = pareto_sweep(setup_.model, "hinf", max_gains=gains,
                        max_torques=list(settings.pareto_torques), rho=setup_.rho,
                        **_solver_kw(settings))
    for r in rows:
        if "K" in r:
            r["K"] = np.asarray(r["K"]).tolist()
    return {"method": "hinf", "reference_gain_2": k_ref, "rows": rows}


# -------------------------------------------------------------- other sections
def robot_section(setup_: Setup, designs: dict, settings: Settings,
                  progress: Callable[[str], None] | None = None) -> dict[str, Any]:
    """The nonlinear-robot and MuJoCo table (:mod:`hinfwalk.experiments.robot_runs`)."""
    from hinfwalk.design import design
    from hinfwalk.experiments import robot_runs as rr

    ctrls = {n: e["controller"] for n, e in designs.items() if e.get("ok")}
    sampled: dict[str, dict[str, Any]] = {}
    if settings.robot_sampled:
        for name, method, extra, label in SAMPLED_DESIGNS:
            t0 = time.perf_counter()
            kw = dict(extra)
            if method != "clqr":
                kw.update(_solver_kw(settings))
            try:
                ctrl = design(setup_.model, method, discrete=True, rate=settings.robot_rate,
                              **kw)
            except HinfwalkError as exc:
                sampled[name] = {"label": label, "ok": False,
                                 "error": f"{type(exc).__name__}: {exc}"[:400]}
                continue
            ctrls[name] = ctrl
            sampled[name] = {"label": label, "ok": True, "summary": controller_summary(ctrl),
                             "discrete": ctrl.certificate.extra.get("discrete"),
                             "wall_time_s": time.perf_counter() - t0}
            if progress:
                progress(f"design {name}: {time.perf_counter() - t0:.1f} s")
    data = rr.robot_runs(ctrls, setup_.model, quick=settings.quick, progress=progress,
                         rate=settings.robot_rate, torque_limit=settings.robot_torque_limit)
    data["markdown"] = rr.table_markdown(data)
    return {"available": True, "sampled_designs": sampled, **data}


def spatial_section(settings: Settings) -> dict[str, Any]:
    """The spatial-quadruped section (:mod:`hinfwalk.experiments.spatial`)."""
    from hinfwalk.experiments.spatial import spatial_section as _spatial

    return {"available": True, **_spatial(robot="go2", quick=settings.quick)}


# ---------------------------------------------------------------------- claims
def _get(d: Any, *keys: Any, default: Any = None) -> Any:
    for k in keys:
        if isinstance(d, dict) and k in d:
            d = d[k]
        elif isinstance(d, list) and isinstance(k, int) and -len(d) <= k < len(d):
            d = d[k]
        else:
            return default
    return d


def _f(x: Any, digits: int = 3) -> str:
    try:
        v = float(x)
    except (TypeError, ValueError):
        return "n/a"
    if not math.isfinite(v):
        return str(v)
    if v != 0 and (abs(v) < 1e-3 or abs(v) >= 1e4):
        return f"{v:.{max(digits - 1, 1)}e}"
    return f"{v:.{digits}g}"


def _monotone(y: list[float], increasing: bool, rtol: float = 1e-3) -> bool:
    v = [x for x in y if x is not None and math.isfinite(x)]
    if len(v) < 2:
        return False
    steps = np.diff(v)
    tol = rtol * np.maximum(np.abs(v[:-1]), 1e-300)
    return bool(np.all(steps >= -tol) if increasing else np.all(steps <= tol))


def claims(results: dict[str, Any]) -> list[dict[str, Any]]:
    """Each row of NOTES.md's table of the paper's claims, beside our numbers.

    Returns
    -------
    list of dict
        ``id``, ``claim``, ``paper``, ``ours``, ``reproduced`` (True / False / None when
        it could not be tested), ``why`` (one sentence where they differ).
    """
    t2 = _get(results, "table2", "rows", default={})
    out: list[dict[str, Any]] = []

    def add(cid: str, claim: str, paper: str, ours: str, ok: bool | None, why: str) -> None:
        out.append({"id": cid, "claim": claim, "paper": paper, "ours": ours,
                    "reproduced": ok, "why": why})

    nv = {k: _get(t2, k, "n_variables") for k in ("proposed", "clqr", "observer")}
    ok = None
    why = "a design is missing"
    if nv["proposed"] is not None and nv["observer"] is not None:
        ok = nv["proposed"] == PAPER["n_variables"]["proposed"] and nv["observer"] > 2 * nv[
            "proposed"]
        why = (f"proposed {nv['proposed']} (paper 62: CVXPY counts P 6x6, U 4x6, gamma, eta); "
               f"our CLQR solves the Riccati equation, not an SDP ({nv['clqr']} SDP variables); "
               f"our observer rebuild of [26] has {nv['observer']} "
               f"({_f(nv['observer'] / max(nv['proposed'], 1))}x the proposed, paper 6x)")
    add("n_variables", "CVXPY-counted decision variables: proposed / CLQR / observer-based",
        "62 / 60 / 369", " / ".join(str(nv[k]) for k in ("proposed", "clqr", "observer")), ok, why)

    st = {k: _get(t2, k, "solve_time_s") for k in ("proposed", "clqr", "observer")}
    ok, why = None, "a design is missing"
    if st["proposed"] is not None and st["observer"] is not None:
        r_obs = st["observer"] / st["proposed"] if st["proposed"] else math.nan
        ok = bool(r_obs > 10)
        solver = _get(t2, "proposed", "solver")
        why = (f"with {solver} (not MOSEK) the observer-based design takes {_f(r_obs)}x the "
               f"proposed one's solver time (paper 280x; it sums its "
               f"{_get(t2, 'observer', 'n_solves')} grid SDPs)")
        if st["clqr"]:
            why += (f"; the proposed takes {_f(st['proposed'] / st['clqr'])}x CLQR (paper 5x), "
                    "but our CLQR is a Riccati solve, not an SDP, so that ratio is not comparable")
    add("solve_time", "solver time: proposed / CLQR / observer-based",
        "0.103 s / 0.022 s / 28.207 s", " / ".join(f"{_f(st[k])} s" if st[k] is not None
                                                   else "n/a" for k in st), ok, why)

    ss = {k: _get(t2, k, "steady_state_error") for k in ("proposed", "clqr", "observer")}
    ok, why = None, "a design is missing"
    if ss["proposed"] is not None and ss["clqr"] is not None:
        ratio = ss["clqr"] / max(ss["proposed"], 1e-300)
        ok = bool(ratio > 10)
        why = (f"CLQR leaves {_f(ratio)}x the error of problem (14) (paper 58x), whose gain "
               f"||K||_F = {_f(_get(t2, 'proposed', 'gain_fro'))} is far larger than the paper's "
               "must have been")
        for var, text in (("proposed_conditioned", "with cond(P) <= 1e3 (library default)"),
                          ("proposed_rate", "with the poles in |lambda| <= "
                           f"{_f(_get(results, 'settings', 'max_pole'))} rad/s")):
            v = _get(t2, var, "steady_state_error")
            if v is not None:
                r = ss["clqr"] / max(v, 1e-300)
                rel = f"{_f(r)}x below CLQR" if r >= 1 else f"{_f(1 / r)}x above CLQR"
                why += (f"; {text} the error is {_f(v)} ({rel}, "
                        f"||K||_F = {_f(_get(t2, var, 'gain_fro'))})")
        if ss["observer"] is not None:
            why += ("; the observer-based design, which compensates rho, leaves "
                    f"{_f(ss['observer'])} "
                    f"({'below' if ss['observer'] < ss['proposed'] else 'above'} problem (14), "
                    "paper below)")
    add("steady_state", "steady-state error ||r(inf)||, ||rho|| = 0.412: proposed / CLQR / "
        "observer-based", "0.0036 / 0.2094 / 0.0007",
        " / ".join(_f(ss[k]) for k in ss), ok, why)

    opts = _get(results, "designs", "clqr", "options", default={}) or {}
    add("clqr_weights", "CLQR weights", "Q = 2000 I6, R = 0.5 I (I4: B has 4 columns)",
        "Q = 2000 I6, R = 0.5 I4 (the defaults of method 'clqr')",
        True if _get(results, "designs", "clqr", "ok") else None,
        "same weights; the paper's text says I3x3, which cannot multiply 4 inputs" + (
            f" (options {opts})" if opts else ""))

    r0n = _get(results, "model", "r0_norm")
    parts, oks = [], []
    for var in ("proposed", "proposed_conditioned", "proposed_rate"):
        rg = _get(results, "rms_gain", var, default=[]) or []
        if not rg:
            continue
        d_only = [r for r in rg if r["input"] == "d"]
        below = all(r["below_bound"] for r in rg)
        attenuated = all(r["gain"] < 1 for r in d_only)
        dominated = all(r0n is not None and r["rms_z"] < r0n for r in d_only)
        oks.append(below and attenuated and dominated)
        parts.append(f"{var}: RMS gain of d alone "
                     + ", ".join(f"{r['disturbance']} {_f(r['gain'])}" for r in d_only)
                     + f" (<= ||G||inf = {_f(rg[0]['hinf_norm'])}: {'yes' if below else 'NO'}); "
                     "RMS error caused by d "
                     + ", ".join(f"{_f(r['rms_z'])}" for r in d_only)
                     + f" vs ||r(0)|| = {_f(r0n)}")
    if oks:
        ok = bool(oks[0])
        why = ("for problem (14) the disturbances come out attenuated (RMS gain < 1, under the "
               "H-inf norm) and the error they cause is smaller than the initial error"
               if ok else "for problem (14) a disturbance is not attenuated (RMS gain >= 1) or "
               "causes an error larger than the initial one")
        if len(oks) > 1 and not all(oks):
            why += "; not so for every variant (see the RMS-gain table)"
        ours = "; ".join(parts)
    else:
        ok, why, ours = None, "the proposed design is missing", "n/a"
    add("disturbances", "disturbances d(t) = 0.1 sin t + 0.1 sin 2t and 0.1 sign(sin(sin 0.2t)) "
        "on top of rho are attenuated; the error is dominated by the initial transient",
        "Figs. 5-8: attenuated", ours, ok, why)

    rz = _get(results, "realizations", default={}) or {}
    if rz.get("available"):
        spread = rz["relative_spread"]
        ours = (f"gamma = {_f(rz['gamma'])} ({rz['design']}); {rz['count_brl']} gamma_i in "
                f"[{_f(rz['min'], 5)}, {_f(rz['max'], 5)}], mean {_f(rz['mean'], 5)}")
        ok = bool(rz["all_below_gamma"] and rz["gamma_over_mean"] > 1.2)
        why = (f"gamma overestimates the mean gamma_i by {_f(rz['gamma_over_mean'])}x (paper "
               f"4.2x) and bounds {'every' if rz['all_below_gamma'] else 'NOT every'} gamma_i"
               + (f"; {rz['n_unstable']} realizations unstable" if rz.get("n_unstable") else ""))
        if rz.get("note"):
            why += "; " + rz["note"]
        add("realizations_gap", "the robust design's gamma significantly overestimates the "
            "realizations' bounds gamma_i (kappa = 1)", "gamma = 0.092 vs gamma_i ~ 0.0217",
            ours, ok, why)
        ok = bool(spread < 0.02)
        rel = rz.get("uncertainty_relative") or {}
        why = (f"the gamma_i spread by {_f(100 * spread)} % of their mean (paper 0.5 %)")
        if not ok and rel:
            why += ("; our uncertainty blocks (fitted to a few per cent of physical uncertainty) "
                    "allow relative changes ||M_i|| ||N_i|| / ||nominal|| of "
                    + ", ".join(f"{k} {_f(100 * v)} %" for k, v in rel.items())
                    + "; they move this closed loop's norm by that much (the paper's blocks, "
                    "Appendix A, cannot be used: their signs were lost)")
        add("realizations_spread", "the gamma_i have a narrow distribution (differ in the third "
            "significant figure)", "all gamma_i in [0.02167, 0.02178]",
            f"relative spread (max - min) / mean = {_f(spread)}", ok, why)
    else:
        for cid, claim in (("realizations_gap", "the robust design's gamma significantly "
                            "overestimates the realizations' bounds gamma_i (kappa = 1)"),
                           ("realizations_spread", "the gamma_i have a narrow distribution")):
            add(cid, claim, "gamma = 0.092; all gamma_i in [0.02167, 0.02178]", "n/a", None,
                rz.get("reason", "not run"))

    wc = rz.get("worst_case") if rz.get("available") else None
    if wc:
        g, lo, up = rz["gamma"], wc["lower"], wc["upper"]
        fin = math.isfinite(lo) and math.isfinite(up)
        ours = (f"gamma = {_f(g)}; worst case over ||F_i||_2 <= 1 in [{_f(lo, 4)}, {_f(up, 4)}] "
                f"(lower: exact norm of a worst F found; upper: {wc['upper_method']}, fixed-K "
                f"LMI (15) {_f(wc['upper_fixed_K_lmi'], 4)}, scaled small gain "
                f"{_f(wc['upper_mu'], 4)})")
        ok = bool(fin and lo <= up * (1 + 1e-6) and up <= g * (1 + 1e-6))
        if fin:
            why = (f"gamma is {_f(g / up)}x to {_f(g / lo)}x the true worst case; the "
                   f"{rz['count']} samples reach at most {_f(rz['exact_stats']['max'], 4)} "
                   f"({_f(100 * (1 - rz['exact_stats']['max'] / lo))} % below the worst case)")
        else:
            why = "the worst case is unbounded (a destabilizing F exists)"
        sm = rz.get("stability_margin") or {}
        if sm:
            why += (f"; robust stability margin kappa in [{_f(sm.get('lower'), 4)}, "
                    f"{_f(sm.get('upper'), 4)}]")
        add("worst_case", "how conservative is the design's gamma (worst case over all "
            "admissible F, not samples)", "gamma bounds every realization (Theorem 1; the "
            "paper checks it on sampled gamma_i only)", ours, ok,
            why)

    kz = _get(results, "kappa_sweep", default={}) or {}
    if kz.get("available"):
        fit = kz["fit"]
        ok = bool(fit["r2"] > 0.95 and fit["slope"] > 0)
        ours = (f"spread of gamma_i over kappa {kz['kappas']}: "
                f"{', '.join(_f(s) for s in kz['spread'])}; linear fit slope {_f(fit['slope'])}, "
                f"R^2 = {_f(fit['r2'], 4)}")
        why = ("the spread grows linearly with kappa (R^2 > 0.95)" if ok else
               "the spread is not linear in kappa over the whole range (R^2 <= 0.95 or not "
               "growing)")
        f1 = kz.get("fit_le1") or {}
        if f1.get("r2") is not None and math.isfinite(float(f1["r2"])):
            why += (f"; over kappa <= 1 (inside the design's guarantee) R^2 = {_f(f1['r2'], 4)}"
                    + (" and it grows faster beyond" if not ok and f1["r2"] > 0.95 else ""))
    else:
        ok, ours, why = None, "n/a", kz.get("reason", "not run")
    add("kappa", "spread of gamma_i grows linearly with kappa (K designed for kappa = 1)",
        "Fig. 10: linear growth", ours, ok, why)

    sw = _get(results, "alpha_sweeps", default=[]) or []
    if sw:
        parts, oks = [], []
        for s in sw:
            okm = [k for k, o in zip(s["gain_fro"], s["ok"], strict=True) if o]
            gm = [g for g, o in zip(s["gamma"], s["ok"], strict=True) if o]
            inc = _monotone(okm, True)
            dec = _monotone(gm, False)
            oks.append(inc and dec)
            parts.append(f"beta {s['beta']:g}: ||K||_F {_f(min(okm) if okm else math.nan)}.."
                         f"{_f(max(okm) if okm else math.nan)} "
                         f"({'increasing' if inc else 'not monotone'}), gamma "
                         f"{_f(max(gm) if gm else math.nan)}..{_f(min(gm) if gm else math.nan)} "
                         f"({'decreasing' if dec else 'not monotone'}), "
                         f"{sum(s['ok'])}/{len(s['ok'])} designs ok")
        ok = bool(all(oks))
        why = ("alpha trades gamma against ||K|| for both beta" if ok else
               "along the alpha grid ||K||_F or gamma is not monotone, or designs failed")
        shift = _alpha_shift(sw)
        if math.isfinite(shift) and len(sw) > 1:
            why += (f"; beta = {sw[1]['beta']:g} reaches the same gamma as beta = "
                    f"{sw[0]['beta']:g} at {_f(shift)}x the alpha (beta / beta = "
                    f"{_f(sw[1]['beta'] / sw[0]['beta'])}): beta rescales the slider")
        add("alpha", "alpha is a slider between attenuation and gain; beta its sensitivity",
            "Figs. 11-12 (beta = 0.001, 0.01)", "; ".join(parts), ok, why)
        s0 = sw[0]
        gm = [g for g, o in zip(s0["gamma"], s0["ok"], strict=True) if o]
        ok = bool(_monotone(gm, False) and len(gm) >= 2 and max(gm) / max(min(gm), 1e-300) > 2)
        add("recommendation", "fix beta = 0.001 and choose alpha for the wanted gamma",
            "beta = 0.001", f"at beta = {s0['beta']:g} gamma spans {_f(min(gm) if gm else None)}"
            f"..{_f(max(gm) if gm else None)} over alpha in [{_f(min(s0['alpha']))}, "
            f"{_f(max(s0['alpha']))}]", ok,
            "gamma decreases monotonically with alpha over a wide range, so alpha selects gamma"
            if ok else "gamma does not span a usable range monotonically at beta = 0.001")
    else:
        add("alpha", "alpha is a slider between attenuation and gain; beta its sensitivity",
            "Figs. 11-12", "n/a", None, "not run")
        add("recommendation", "fix beta = 0.001 and choose alpha for the wanted gamma",
            "beta = 0.001", "n/a", None, "not run")

    # steady-state claims like for like: the robot runs at the report's tunings (a verdict
    # only at matched ||K||_2) and the trade-off fronts (whole sweeps at matched effort)
    from hinfwalk.experiments import fronts as _fronts
    from hinfwalk.experiments import robot_runs as _rr

    for row in _rr.claim_rows(_get(results, "robot")) + _fronts.claim_rows(
            _get(results, "fronts")):
        add(**row)

    sp = _get(results, "spatial", default={}) or {}
    nvs = None
    for path in (("designs", "hinf", "n_variables"), ("designs", "proposed", "n_variables"),
                 ("n_variables", "hinf"), ("n_variables",)):
        v = _get(sp, *path)
        if isinstance(v, int | float) and not isinstance(v, bool):
            nvs = int(v)
            break
    dims = _get(sp, "dims", default={}) or {}
    if nvs is None:
        add("spatial_variables", "a spatial quadruped (12 active states) gives 288 decision "
            "variables", "288", "n/a", None, sp.get("reason", "spatial section not available"))
    else:
        n, m = dims.get("n_active"), dims.get("n_input")
        ok = nvs == PAPER["spatial_n_variables"] or nvs - 2 == PAPER["spatial_n_variables"]
        why = (f"{sp.get('robot', 'spatial robot')}: n = {n}, m = {m}: P (n x n) + U (m x n) "
               f"+ gamma + eta = {nvs}")
        if ok and nvs != PAPER["spatial_n_variables"]:
            why += ("; the paper's 288 is P + U without the two scalars (its flat count 62 "
                    "includes them)")
        add("spatial_variables", "a spatial quadruped (12 active states) gives 288 decision "
            "variables", "288", str(nvs), bool(ok), why)

    pts = _cost_points(t2, sp)
    exps = _fit_exponent(pts)
    ok = None if not math.isfinite(exps) else bool(3.0 <= exps <= 5.0)
    ours = (f"solver time ~ p^{_f(exps)} fitted over {len(pts)} SDP designs ("
            + ", ".join(f"{name}: p = {p}, {_f(t)} s" for name, p, t in pts) + ")")
    why = ("not enough SDP designs to fit" if ok is None else
           f"fitted exponent {_f(exps)} {'within' if ok else 'outside'} [3, 5]; small problems "
           "are dominated by the solver's fixed costs, so the fit is rough")
    add("cost", "computational cost grows as O(p^4) in the decision variables p",
        "O(p^4)", ours, ok, why)
    pm = _get(results, "paper_model", default={}) or {}
    for i, row in enumerate(pm.get("rows") or []):
        add(f"paper_model_{i}", f"{row['quantity']} (the paper's own model)", row["paper"],
            row["paper_model"], row["agree"],
            f"{row['why']}; derived model: {row['derived_model']}")
    return out


def _cost_points(t2: dict, sp: dict) -> list[tuple[str, int, float]]:
    """(name, decision variables, solver time per SDP) of every SDP design of the run."""
    pts = []
    for name in ("proposed", "robust", "observer"):
        r = _get(t2, name) or {}
        if r.get("ok") and r.get("n_variables") and r.get("solve_time_s"):
            pts.append((name, int(r["n_variables"]),
                        float(r["solve_time_s"]) / max(int(r.get("n_solves") or 1), 1)))
    for name, d in (_get(sp, "designs", default={}) or {}).items():
        if isinstance(d, dict) and d.get("n_variables") and d.get("solve_time_s"):
            pts.append((f"spatial {name}", int(d["n_variables"]), float(d["solve_time_s"])))
    return pts


def _fit_exponent(pts: list[tuple[str, int, float]]) -> float:
    """Least-squares slope of log(time) against log(p)."""
    p = np.array([x[1] for x in pts], float)
    t = np.array([x[2] for x in pts], float)
    ok = (p > 0) & (t > 0)
    p, t = p[ok], t[ok]
    if p.size < 2 or np.ptp(np.log(p)) < 1e-9:
        return math.nan
    return float(np.polyfit(np.log(p), np.log(t), 1)[0])


# ---------------------------------------------------------------------- run_all
def _versions() -> dict[str, str]:
    out = {"python": sys.version.split()[0], "platform": platform.platform()}
    for mod in ("numpy", "scipy", "cvxpy", "clarabel", "control", "pinocchio", "mujoco",
                "matplotlib"):
        try:
            m = __import__(mod)
            out[mod] = str(getattr(m, "__version__", "?"))
        except Exception:  # noqa: BLE001 - a missing optional module is just reported
            out[mod] = "not installed"
    try:
        from importlib.metadata import version

        out["hinfwalk"] = version("hinfwalk")
    except Exception:  # noqa: BLE001
        out["hinfwalk"] = "?"
    return out


def _paper_model_stage(settings: Settings, designs: dict,
                       say: Callable[[str], None]) -> dict[str, Any]:
    """Table 2 and the claims on the paper's own model (:mod:`.paper_model`)."""
    from hinfwalk.experiments.paper_model import paper_model_section

    return paper_model_section(settings, designs, say)


def run_all(settings: Settings, progress: Callable[[str], None] | None = None,
            model: ConstrainedLinearModel | None = None, lanes: Any = None) -> dict[str, Any]:
    """Run every experiment; return all results as plain data.

    Each stage is timed; a stage that raises an unexpected exception is recorded
    under ``errors`` (with its traceback's last line) and the run goes on, so the
    report says what failed instead of not being written.

    Returns
    -------
    dict
        ``settings``, ``meta`` (versions, stage timings), ``model``, ``designs``
        (summaries), ``table2``, ``responses`` (summaries), ``rms_gain``,
        ``brl_vs_exact``, ``realizations``, ``kappa_sweep``, ``alpha_sweeps``,
        ``pareto``, ``robot``, ``spatial``, ``claims``, ``errors``, and under
        ``_arrays`` the time series and the Controller objects for the figures
        (not written to report.json).

    ``lanes`` (a :class:`hinfwalk.experiments.lanes.Lanes`): the spatial section, the
    realization studies and the robot section are computed in its worker processes
    while the other stages run here; each is collected at its place (same keys, same
    order, same numbers; its time in ``stage_times_s`` is its compute time there).
    """
    say = progress or (lambda msg: None)
    t_start = time.perf_counter()
    results: dict[str, Any] = {"settings": settings.to_dict(), "errors": {}}
    timings: dict[str, float] = {}
    arrays: dict[str, Any] = {}

    from hinfwalk._progress import track

    n_stages = 11 + sum(s in settings.sections for s in ("robot", "spatial"))
    bar = iter(track(range(n_stages), desc="reproduce", unit="stage", leave=True))

    def stage(name: str, fn: Callable[[], Any], default: Any = None) -> Any:
        next(bar, None)
        say(f"[{name}] ...")
        t0 = time.perf_counter()
        try:
            value = fn()
        except Exception as exc:  # noqa: BLE001 - recorded in the report, run goes on
            tb = traceback.format_exc().strip().splitlines()
            where = tb[-3].strip() if len(tb) > 2 else ""
            results["errors"][name] = f"{type(exc).__name__}: {exc} ({where})"
            value = default
            say(f"[{name}] FAILED: {type(exc).__name__}: {exc}")
        timings[name] = lane_times.pop(name, time.perf_counter() - t0)
        say(f"[{name}] done in {timings[name]:.1f} s")
        return value

    lane_times: dict[str, float] = {}
    tasks: dict[str, Any] = {}

    def laned(name: str, fn: Callable[[], Any]) -> Callable[[], Any]:
        """The stage's value from its lane (where it was handed out), else ``fn()``."""
        if name not in tasks:
            return fn

        def take() -> Any:
            from hinfwalk.experiments.lanes import collect

            value, lane_times[name] = collect(tasks.pop(name), say)
            return value
        return take

    if lanes is not None and "spatial" in settings.sections:
        tasks["spatial"] = lanes.submit("spatial", spatial_section, settings)

    su = stage("model", lambda: setup(settings, model))
    if su is None:
        results["meta"] = {"versions": _versions(), "stage_times_s": timings}
        results["claims"] = []
        results["_arrays"] = arrays
        return results
    results["model"] = su.info
    arrays["setup"] = su
    designs = stage("designs", lambda: run_designs(su, settings, say), {}) or {}
    arrays["designs"] = designs
    if lanes is not None:
        for name, fn, wants in (("robot", robot_section, True), ("realizations", realizations,
                                                                   False),
                                ("kappa_sweep", kappa_sweep, False)):
            if name != "robot" or "robot" in settings.sections:
                tasks[name] = lanes.submit(name, fn, su, designs, settings, progress=wants)
    results["designs"] = {
        n: {"label": e["label"], "method": e["method"], "ok": e["ok"], "error": e["error"],
            "warnings": e.get("warnings", []), "wall_time_s": e["wall_time_s"],
            "options": {k: v for k, v in e.get("options", {}).items()},
            **({"summary": e["summary"]} if e["ok"] else {})}
        for n, e in designs.items()
    }
    resp = stage("responses", lambda: responses(su, designs, settings), {}) or {}
    arrays["responses"] = resp
    results["responses"] = {n: {d: r["summary"] for d, r in v.items()} for n, v in resp.items()}
    comp = stage("solver_comparison", lambda: solver_comparison(
        designs, say, repeats=1 if settings.quick else 3), {}) or {}
    results["table2"] = table2(designs, resp, comp)
    results["rms_gain"] = stage("rms_gain", lambda: rms_gains(su, designs, settings), {})
    results["brl_vs_exact"] = stage("brl_vs_exact", lambda: brl_vs_exact(designs, settings), {})
    results["realizations"] = stage("realizations", laned(
        "realizations", lambda: realizations(su, designs, settings)),
        {"available": False, "reason": "stage failed"})
    results["kappa_sweep"] = stage("kappa_sweep", laned(
        "kappa_sweep", lambda: kappa_sweep(su, designs, settings)),
        {"available": False, "reason": "stage failed"})
    results["alpha_sweeps"] = stage("alpha_sweeps", lambda: alpha_sweeps(su, settings, say), [])
    results["pareto"] = stage("pareto", lambda: pareto(su, designs, settings),
                              {"method": "hinf", "rows": [], "error": "stage failed"})
    if "robot" in settings.sections:
        results["robot"] = stage("robot", laned(
            "robot", lambda: robot_section(su, designs, settings, say)),
            {"available": False, "reason": "stage failed"})
    else:
        results["robot"] = {"available": False, "reason": "section skipped (--skip robot)"}
    if "spatial" in settings.sections:
        results["spatial"] = stage("spatial", laned("spatial", lambda: spatial_section(settings)),
                                   {"available": False, "reason": "stage failed"})
    else:
        results["spatial"] = {"available": False, "reason": "section skipped (--skip spatial)"}
    results["paper_model"] = stage(
        "paper_model", lambda: _paper_model_stage(settings, designs, say),
        {"available": False, "reason": "stage failed"})
    for _ in bar:  # close the bar
        pass
    results["claims"] = claims(results)
    results["meta"] = {
        "versions": _versions(),
        "stage_times_s": timings,
        "total_time_s": time.perf_counter() - t_start,
        "deterministic": "every number but the timings is a function of the settings",
    }
    results["_arrays"] = arrays
    return results
