"""The experiments of Section 5 of the paper, each a function returning plain data.

Every function takes what earlier stages produced (the model, the controllers) and
returns dictionaries of numbers, lists and numpy arrays; nothing here plots or
writes files (see :mod:`hinfwalk.experiments.figures` and
:mod:`hinfwalk.experiments.report`). :func:`run_all` chains them for
``hinfwalk reproduce``. Each section of the report lives in its own module of
:mod:`hinfwalk.experiments.sections` (its experiments and the claim rows it decides,
as :class:`~hinfwalk.experiments.sections.records.Claim` records); this module
re-exports their names.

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

import platform
import sys
import time
import traceback
from collections.abc import Callable
from typing import Any

from hinfwalk.experiments.sections.claims import claim_records, claims
from hinfwalk.experiments.sections.designs import (
    _ok,
    _suggested_scale,
    controller_summary,
    run_designs,
)
from hinfwalk.experiments.sections.norms import brl_vs_exact, rms_gains
from hinfwalk.experiments.sections.realizations import (
    _linear_fit,
    _relative_uncertainty,
    _stability_margin,
    _study_controller,
    _worst_case_bracket,
    kappa_sweep,
    realizations,
    share_bracket,
)
from hinfwalk.experiments.sections.records import Claim, _f, _get, _monotone
from hinfwalk.experiments.sections.responses import responses
from hinfwalk.experiments.sections.robots import robot_section, spatial_section
from hinfwalk.experiments.sections.settings import (
    DESIGNS,
    PAPER,
    SAMPLED_DESIGNS,
    Settings,
    Setup,
    _solver_kw,
    setup,
)
from hinfwalk.experiments.sections.sweeps import _alpha_shift, alpha_sweeps, pareto
from hinfwalk.experiments.sections.table2 import (
    GAMMA_AGREE_RTOL,
    _cost_points,
    _fit_exponent,
    _solver_run,
    solver_comparison,
    table2,
)
from hinfwalk.model.linear import ConstrainedLinearModel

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

#: Names kept importable from here for code written against the one-module layout
#: (the private helpers the tests use among them).
_REEXPORTED = (Claim, claim_records, SAMPLED_DESIGNS, Setup, GAMMA_AGREE_RTOL, _ok,
               _suggested_scale, _solver_kw, _solver_run, _study_controller,
               _worst_case_bracket, _stability_margin, _relative_uncertainty, _linear_fit,
               _alpha_shift, _get, _f, _monotone, _cost_points, _fit_exponent)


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
    order, same numbers; its time in ``stage_times_s`` is its compute time there). With
    lanes, this process's own stages that need no worker's result (the alpha sweeps, the
    Pareto front, the paper's own model) run before it waits for the first worker's.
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
    # the kappa sweep takes its bracket at kappa = 1 from the realization study
    shared = {"shared_bracket": True}
    arrays["designs"] = designs
    if lanes is not None:
        for name, fn, wants, kw in (("robot", robot_section, True, {}),
                                    ("realizations", realizations, False, {}),
                                    ("kappa_sweep", kappa_sweep, False, shared)):
            if name != "robot" or "robot" in settings.sections:
                tasks[name] = lanes.submit(name, fn, su, designs, settings, progress=wants,
                                           **kw)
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
    # the main process's own later stages need no worker's result: with lanes they run now,
    # while the workers compute (else the main process would wait idle for the realization
    # study and the kappa sweep), and each value is put at its place below
    own_stages: dict[str, tuple[Callable[[], Any], Any]] = {
        "alpha_sweeps": (lambda: alpha_sweeps(su, settings, say), []),
        "pareto": (lambda: pareto(su, designs, settings),
                   {"method": "hinf", "rows": [], "error": "stage failed"}),
        "paper_model": (lambda: _paper_model_stage(settings, designs, say),
                        {"available": False, "reason": "stage failed"}),
    }
    early = ({name: stage(name, fn, default) for name, (fn, default) in own_stages.items()}
             if lanes is not None else {})

    def own(name: str) -> Any:
        """Stage ``name`` of ``own_stages``: its early value, else run here."""
        if name in early:
            return early.pop(name)
        fn, default = own_stages[name]
        return stage(name, fn, default)

    results["realizations"] = stage("realizations", laned(
        "realizations", lambda: realizations(su, designs, settings)),
        {"available": False, "reason": "stage failed"})
    sweep = laned("kappa_sweep", lambda: kappa_sweep(su, designs, settings, **shared))
    results["kappa_sweep"] = stage("kappa_sweep", lambda: share_bracket(
        sweep(), results["realizations"], su, designs, settings),
        {"available": False, "reason": "stage failed"})
    results["alpha_sweeps"] = own("alpha_sweeps")
    results["pareto"] = own("pareto")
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
    results["paper_model"] = own("paper_model")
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
