"""Trade-off fronts: every design family swept along its own knob on the robot's loop.

One tuning per method cannot say which method is better: a design with a larger gain
leaves less steady-state error whatever its method. This module sweeps each family
along its own knob, on the same loop (the flat quadruped's model sampled at
:attr:`FrontSettings.rate` with zero-order hold, one sample of computation delay, the
same torque limit on the robot engines), and compares families at *matched effort*:

========================  ==============================================================
family                    knob
========================  ==============================================================
``dlqr``                  scale ``q`` of ``Q = q I`` (DLQR on the sampled loop, R = 0.5 I)
``dlqr_integral``         the same, with integral action (D3)
``hinf``                  the LMI's gain bound ``max_gain`` of the minimum-gamma (D6)
                          design (``objective="gamma"``)
``robust``                ``max_gain`` of the robust design (D7) (the paper's objective)
``robust_integral``       the same, with integral action
``observer``              ``alpha`` of the observer-based design; it has no sampled-loop
                          synthesis, so its continuous design runs at the rate (its
                          observer discretized exactly for the held input, as the robot
                          engines run it)
========================  ==============================================================

:func:`compare` reads two fronts at matched effort (``||K||_2`` or the peak torque) by
interpolating ``log error`` against ``log effort`` and says which family dominates where;
:func:`like_for_like` makes the comparisons of the report (integral against integral,
no integral against no integral) and :func:`claim_rows` the claim rows.

This module runs the sweep (:func:`fronts`, :func:`fronts_section`) and re-exports the
names of its parts: :mod:`~hinfwalk.experiments.fronts_settings` (the families and
:class:`FrontSettings`), :mod:`~hinfwalk.experiments.fronts_loop` (the figures of one
point: :func:`evaluate_point`), :mod:`~hinfwalk.experiments.fronts_compare` (fronts at
matched effort, the claim rows) and :mod:`~hinfwalk.experiments.fronts_report` (the
table and the figure).
"""

# ruff: noqa: F401 - the parts' names re-exported: this module is the fronts' public API
from __future__ import annotations

import dataclasses
import math
import time
import warnings
from collections.abc import Callable
from typing import Any

import numpy as np

from hinfwalk.errors import HinfwalkError, InputError
from hinfwalk.experiments.fronts_compare import (
    COMPARISONS,
    MIN_ENGINE_POINTS,
    claim_rows,
    compare,
    engine_front_points,
    like_for_like,
    pareto_curve,
)
from hinfwalk.experiments.fronts_loop import (
    dc_response,
    evaluate_point,
    initial_error,
    sampled_loop_of,
    sampled_uncertain_loop,
    settling_steps,
    simulate_linear_loop,
)
from hinfwalk.experiments.fronts_report import fmt, markdown, plot_fronts
from hinfwalk.experiments.fronts_settings import (
    FAMILIES,
    FIGURE,
    Family,
    FrontSettings,
    family_design,
)

__all__ = [
    "FAMILIES",
    "FIGURE",
    "Family",
    "FrontSettings",
    "claim_rows",
    "initial_error",
    "compare",
    "evaluate_point",
    "family_design",
    "fronts",
    "fronts_section",
    "like_for_like",
    "markdown",
    "plot_fronts",
    "sampled_loop_of",
    "sampled_uncertain_loop",
    "simulate_linear_loop",
]


def _pick(n: int, k: int) -> list[int]:
    """``k`` of ``n`` indices: the two ends first, then spread between."""
    if k <= 0 or n == 0:
        return []
    if k >= n:
        return list(range(n))
    if k == 1:
        return [n - 1]
    return sorted({int(round(i)) for i in np.linspace(0, n - 1, k)})


def fronts(model, settings: FrontSettings | None = None, *,
           progress: Callable[[str], None] | None = None) -> dict[str, Any]:
    """Every family of ``settings.families`` swept along its knob on the sampled loop.

    Parameters
    ----------
    model : ConstrainedLinearModel
        The flat quadruped's model (the engines need it; a model the robot engines cannot
        run gets no engine points, ``engines=()``).
    settings : FrontSettings, optional
        Default :class:`FrontSettings`.
    progress : callable, optional
        Called with one line per point.

    Returns
    -------
    dict
        ``families`` (name -> ``label``, ``integral``, ``knob``, ``points``: one dict per
        knob value with the figures of :func:`evaluate_point`, ``design_cpu_s``,
        ``error`` for a design that failed and ``engines`` for the engine points),
        ``comparisons`` (:func:`like_for_like`), ``settings``, ``rho``, ``cpu_s``.
    """
    from hinfwalk.simulate.scenarios import make_scenario

    st = settings or FrontSettings()
    say = progress or (lambda msg: None)
    unknown = [f for f in st.families if f not in FAMILIES]
    if unknown:
        raise InputError(f"unknown famil(ies) {unknown}; known: {', '.join(FAMILIES)}")
    t_all = time.process_time()
    scen = None
    rho = None
    window_s = duration_s = None
    try:
        scen = make_scenario("offset", model, quick=st.quick)
        rho = np.asarray(scen.rho, float)
        window_s, duration_s = float(scen.ss_window), float(scen.duration)
    except HinfwalkError:
        from hinfwalk.design.api import default_rho

        rho = default_rho(model)
    r0 = initial_error(model, scen)
    fam_out: dict[str, Any] = {}
    for fname in st.families:
        fam = st.family(fname)
        pts: list[dict[str, Any]] = []
        ctrls: list[Any] = []
        for value in fam.values(st.points):
            t0 = time.process_time()
            entry: dict[str, Any] = {"knob": value}
            try:
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore")
                    ctrl = family_design(model, fam, value, rate=st.rate, solver=st.solver)
            except HinfwalkError as exc:
                entry.update(ok=False, error=f"{type(exc).__name__}: {exc}"[:300],
                             design_cpu_s=time.process_time() - t0)
                pts.append(entry)
                ctrls.append(None)
                say(f"front {fname:16s} {fam.knob} {value:.4g}: {entry['error'][:100]}")
                continue
            entry.update(ok=True, design_cpu_s=time.process_time() - t0,
                         solver=getattr(ctrl.solver, "name", None))
            pts.append(entry)
            ctrls.append(ctrl)
        ok_idx = [i for i, c in enumerate(ctrls) if c is not None]
        # effort order of the designs that stand (the knob is monotone in effort, but the
        # subset choice should not depend on it)
        wc_idx = {ok_idx[i] for i in _pick(len(ok_idx), st.worst_case_points)}
        for i in ok_idx:
            t0 = time.process_time()
            try:
                pts[i].update(evaluate_point(ctrls[i], model, rho, rate=st.rate, r0=r0,
                                             window_s=window_s, duration_s=duration_s,
                                             worst_case=i in wc_idx, seed=st.seed))
            except (HinfwalkError, np.linalg.LinAlgError, ValueError) as exc:
                pts[i].update(ok=False, error=f"{type(exc).__name__}: {exc}"[:300])
            pts[i]["evaluate_cpu_s"] = time.process_time() - t0
            p = pts[i]
            say(f"front {fname:16s} {fam.knob} {p['knob']:.4g}: ||K||_2 "
                f"{p.get('gain_norm_2', math.nan):.4g}, DC {p.get('dc_gain', math.nan):.4g}, "
                f"peak {p.get('peak_torque', math.nan):.4g} N m")
        stand = [i for i in ok_idx if pts[i].get("stable")]
        if (scen is not None and st.engines and st.engine_points > 0
                and (st.engine_families is None or fname in st.engine_families)):
            for i in [stand[j] for j in _pick(len(stand), st.engine_points)]:
                pts[i]["engines"] = _engine_runs(ctrls[i], model, scen, st)
                say(f"front {fname:16s} {fam.knob} {pts[i]['knob']:.4g} engines: " + ", ".join(
                    f"{e} {fmt(r.get('ss_error'))}" for e, r in pts[i]["engines"].items()))
        fam_out[fname] = {"label": fam.label, "method": fam.method, "integral": fam.integral,
                          "knob": fam.knob, "points": pts}
    res = {
        "available": True,
        "families": fam_out,
        "rho": rho.tolist(),
        "rho_norm": float(np.linalg.norm(rho)),
        "r0": r0.tolist(),
        "window_s": window_s, "duration_s": duration_s,
        "settings": dataclasses.asdict(st),
        "loop": (f"{st.rate:g} Hz, zero-order hold, one sample of delay; engines with a "
                 f"torque limit of {st.torque_limit} N m"),
        "observer_note": ("the observer-based design has no sampled-loop synthesis: its "
                          "continuous design runs at the rate, its observer discretized "
                          "exactly for the held input, one sample late"),
    }
    res["comparisons"] = like_for_like(res)
    res["cpu_s"] = time.process_time() - t_all
    res["markdown"] = markdown(res)
    return res


def _engine_runs(ctrl, model, scen, st: FrontSettings) -> dict[str, dict[str, Any]]:
    from hinfwalk.simulate.mujoco_sim import simulate_mujoco
    from hinfwalk.simulate.nonlinear import simulate_nonlinear

    sims = {"nonlinear": simulate_nonlinear, "mujoco": simulate_mujoco}
    out: dict[str, dict[str, Any]] = {}
    for engine in st.engines:
        t0 = time.process_time()
        try:
            r = sims[engine](ctrl, model, scen, rate=st.rate, delay_samples=1,
                             torque_limit=st.torque_limit)
        except (HinfwalkError, KeyError) as exc:
            out[engine] = {"error": f"{type(exc).__name__}: {exc}"[:300]}
            continue
        m = r.metrics
        out[engine] = {"ss_error": None if m["diverged"] else float(m["ss_error"]),
                       "peak_torque": float(m["peak_torque_feedback"]),
                       "diverged": bool(m["diverged"]),
                       "contact_feasible": bool(m["contact_feasible"]),
                       "cpu_s": time.process_time() - t0}
    return out




def fronts_section(quick: bool = False, progress: Callable[[str], None] | None = None,
                   **kw: Any) -> dict[str, Any]:
    """The report's fronts section on the flat quadruped (``hinfwalk reproduce``).

    Other Parameters
    ----------------
    **kw : Any
        Fields of :class:`FrontSettings` (``points``, ``engine_points``, ...).
    """
    from hinfwalk.model.flat_quadruped import flat_quadruped_model

    return fronts(flat_quadruped_model(), FrontSettings.make(quick=quick, **kw),
                  progress=progress)
