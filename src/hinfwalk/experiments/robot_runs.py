"""Every design on the nonlinear robot and in MuJoCo, at one rate, delay and torque limit.

:func:`robot_runs` runs each controller through each scenario of
:mod:`hinfwalk.simulate.scenarios` on each engine and returns plain data for
``report.json`` / ``report.md``:

* ``rows``: one per engine x scenario x design, with ``ss_error`` (mean ``||r||`` over
  the final window), ``ss_error_linear`` (the linear model's prediction of the same
  experiment: ``||(A_r + B K)^-1 A_rho rho||`` for the constant offset, or the
  observer loop's steady state), ``peak_torque`` [N m], ``contact_feasible``,
  ``lift_or_slip_time`` [s] and ``lift_or_slip`` (which foot, which kind),
  ``max_drift`` (nonlinear: constraint residual carried by the simulation),
  ``diverged`` / ``diverged_time`` (the robot fell), ``mujoco_vs_nonlinear_gap``
  (max joint-angle difference [rad] between the two engines while the contacts hold
  in both, up to :data:`GAP_HORIZON`) and ``gap_0p2s`` (over the first 0.2 s);
* ``designs``: per design, the spectral radius of its loop sampled at the rate with
  the computation delay (above 1: the design cannot run at that rate and the robot is
  expected to fall), ``||K||_2`` and the largest feedback torque;
* ``fallback``: a design that fell at the control rate *because its sampled loop is
  unstable there* is run once more on the ``offset`` scenario at
  :data:`FALLBACK_RATE` (when its sampled loop is stable there), so that its
  steady-state error can still be compared;
* ``claims``: the paper's claim "the H-infinity design leaves far less steady-state
  error than CLQR" evaluated on each engine (offset scenario) among the runs at the
  control rate, like for like (integral designs against integral designs, the others
  against the others) and only at matched ``||K||_2`` (:func:`_claims`); the matched-effort
  comparison of whole sweeps is :mod:`hinfwalk.experiments.fronts`;
* ``responses``: per engine and design, ``||r(t)||`` and the largest torque of the
  ``offset`` run (thinned to about 400 points) for the sampled-loop figure;
* ``settings``: every choice (rate, delay, offset, scale, durations, friction, contact
  parameters).

Speed: the nonlinear runs dominate (RK4 at 1 kHz with the KKT solve, ~0.3 ms per
step); ``quick=True`` runs the ``offset`` and ``push`` scenarios only, with short
horizons.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from hinfwalk.errors import HinfwalkError

__all__ = ["robot_runs", "table_markdown", "claim_rows", "GAP_HORIZON", "FALLBACK_RATE",
           "FULL_SCENARIOS", "QUICK_SCENARIOS", "MATCHED_EFFORT"]

FULL_SCENARIOS = ("offset", "sine", "square", "push", "mismatch")
QUICK_SCENARIOS = ("offset", "push")
#: Horizon of the MuJoCo / nonlinear comparison [s].
GAP_HORIZON = 2.0
#: Rate of the re-run of a design that falls at the control rate [Hz].
FALLBACK_RATE = 5000.0


def _linear_prediction(ctrl, model, rho: np.ndarray) -> float | None:
    """``||r(inf)||`` of the linear closed loop for the constant ``rho`` (a sampled law: of
    its sampled loop, ``C (I - A)^-1 E rho``)."""
    if getattr(ctrl, "sampling", None):
        try:
            from hinfwalk.simulate.linear import law_loop

            _, _, sysd = law_loop(ctrl, model)
            xi = np.linalg.solve(np.eye(sysd.A.shape[0]) - sysd.A, sysd.B @ rho)
            return float(np.linalg.norm(sysd.C @ xi))
        except Exception:  # noqa: BLE001 - a prediction is optional
            return None
    try:
        from hinfwalk.simulate.linear import closed_loop_of, steady_state

        sys = closed_loop_of(ctrl, model)
        _, z = steady_state(sys, rho)
        return float(np.linalg.norm(z))
    except Exception:  # noqa: BLE001 - a prediction is optional
        try:
            A = model.A_r + model.B @ np.asarray(ctrl.K)
            return float(np.linalg.norm(np.linalg.solve(A, model.A_rho @ rho)))
        except Exception:  # noqa: BLE001
            return None


def _gap(a, b, horizon: float) -> tuple[float | None, float | None, float]:
    """Max joint-angle difference while the contacts hold in both runs."""
    n = min(a.t.size, b.t.size)
    if n < 2:
        return None, None, 0.0
    t_end = min(float(a.t[n - 1]), horizon)
    for r in (a, b):
        tv = r.metrics.get("lift_or_slip_time")
        if tv is not None:
            t_end = min(t_end, float(tv))
        if r.metrics.get("diverged"):
            t_end = min(t_end, float(r.metrics["divergence"]["time"]))
    keep = a.t[:n] <= t_end + 1e-12
    if keep.sum() < 2:
        return None, None, t_end
    d = np.abs(a.q[:n][keep, 3:] - b.q[:n][keep, 3:])
    short = a.t[:n][keep] <= 0.2 + 1e-12
    return float(d.max()), float(d[short].max()), t_end


def _events_text(metrics: dict) -> str:
    ev = (metrics.get("contact") or {}).get("events") or []
    return "; ".join(f"{e['foot']} {e['kind']} at {e['time']:.3f} s" for e in ev[:4])


def _run_job(job) -> Any:
    """One simulation (top level, so that a process pool can run it)."""
    engine, ctrl, model, sc, rate, delay, lim = job
    from hinfwalk.simulate.mujoco_sim import simulate_mujoco
    from hinfwalk.simulate.nonlinear import simulate_nonlinear

    sim = simulate_nonlinear if engine == "nonlinear" else simulate_mujoco
    try:
        return sim(ctrl, model, sc, rate=rate, delay_samples=delay, torque_limit=lim)
    except HinfwalkError as exc:
        return f"{type(exc).__name__}: {exc}"


def _row(engine: str, scen, name: str, ctrl, res, lin_pred) -> dict[str, Any]:
    m = res.metrics
    return {
        "engine": engine,
        "scenario": scen.name,
        "design": name,
        "method": getattr(ctrl, "method", "gain"),
        "ss_error": None if m["diverged"] else m["ss_error"],
        "ss_error_linear": lin_pred,
        "peak_torque": m["peak_torque"],
        "peak_torque_feedback": m["peak_torque_feedback"],
        "contact_feasible": bool(m["contact_feasible"]),
        "lift_or_slip_time": m["lift_or_slip_time"],
        "lift_or_slip": _events_text(m),
        "min_normal_force": (m.get("contact") or {}).get("min_normal_force"),
        "max_friction_ratio": (m.get("contact") or {}).get("max_friction_ratio"),
        "max_drift": m.get("max_drift"),
        "foot_displacement_max": m.get("foot_displacement_max"),
        "diverged": bool(m["diverged"]),
        "diverged_time": (m.get("divergence") or {}).get("time"),
        "duration_s": scen.duration,
        "rate_hz": m.get("rate_hz"),
        "sampled_law": bool(getattr(ctrl, "sampling", None)),
        "integral": bool((getattr(ctrl, "sampling", None) or {}).get("integral")),
        "torque_limit": (m.get("torque_limit") or [None])[0],
        "wall_time_s": m.get("wall_time_s"),
    }


def robot_runs(
    controllers: dict[str, Any],
    model,
    *,
    engines: Sequence[str] = ("nonlinear", "mujoco"),
    scenarios: Sequence[str] | None = None,
    quick: bool = False,
    rate: float = 1000.0,
    delay_samples: int = 1,
    fallback_rate: float | None = FALLBACK_RATE,
    progress: Callable[[str], None] | None = None,
    workers: int | None = None,
    torque_limit: float | None = None,
) -> dict[str, Any]:
    """Run every design on the robot engines.

    Parameters
    ----------
    controllers : dict of name -> Controller (or a bare gain K)
    model : ConstrainedLinearModel
        The flat quadruped's model the designs were made on.
    engines : sequence of {"nonlinear", "mujoco"}
    scenarios : sequence of str, optional
        Default :data:`FULL_SCENARIOS` (:data:`QUICK_SCENARIOS` with ``quick``).
    quick : bool
        Short horizons (CI).
    rate, delay_samples
        Control rate [Hz] and computation delay of every run.
    fallback_rate : float or None
        Re-run a design that fell on the ``offset`` scenario at this rate (skipped with
        ``quick`` or ``None``).
    progress : callable, optional
        Called with a one-line message per run.
    workers : int, optional
        Local processes for the runs (``2`` halves the time on two free cores; the
        results do not depend on it: each run is the same function of the same inputs in
        a forked copy of this process). Default: one per core
        (:func:`hinfwalk.experiments.lanes.default_jobs`) for the full run, 1 with
        ``quick`` (its runs are short and the report's other stages keep the cores busy).
    torque_limit : float, optional
        Motor saturation [N m], the same for every design and joint (the law clips its
        command, :class:`~hinfwalk.simulate.feedback.Feedback`).

    Returns
    -------
    dict
        ``rows``, ``designs``, ``fallback``, ``claims``, ``settings``, ``errors``,
        ``wall_time_s`` (see the module docstring).
    """
    from hinfwalk.simulate.feedback import sampled_spectral_radius
    from hinfwalk.simulate.mjcf import SOLIMP, SOLREF, TIMESTEP
    from hinfwalk.simulate.mujoco_sim import simulate_mujoco
    from hinfwalk.simulate.nonlinear import BAUMGARTE, simulate_nonlinear
    from hinfwalk.simulate.scenarios import (
        MISMATCH,
        OFFSET_SIZE,
        PUSH_DURATION,
        PUSH_FORCE,
        PUSH_START,
        make_scenario,
    )

    t0 = time.perf_counter()
    say = progress or (lambda msg: None)
    scen_names = list(scenarios or (QUICK_SCENARIOS if quick else FULL_SCENARIOS))
    scen = {s: make_scenario(s, model, quick=quick) for s in scen_names}
    sims = {"nonlinear": simulate_nonlinear, "mujoco": simulate_mujoco}
    bad = [e for e in engines if e not in sims]
    if bad:
        from hinfwalk.errors import InputError

        raise InputError(f"unknown engine(s) {bad}; robot engines are nonlinear and mujoco")

    designs: dict[str, dict] = {}
    errors: dict[str, str] = {}
    for name, ctrl in controllers.items():
        try:
            K = np.asarray(getattr(ctrl, "K", ctrl), dtype=float)
            designs[name] = {
                "method": getattr(ctrl, "method", "gain"),
                "gain_norm_2": float(np.linalg.norm(K, 2)),
                "sampled_spectral_radius": sampled_spectral_radius(ctrl, model, rate,
                                                                   delay_samples),
                "rate_hz": rate,
                "delay_samples": delay_samples,
            }
            designs[name]["stable_at_rate"] = designs[name]["sampled_spectral_radius"] < 1.0
        except (HinfwalkError, np.linalg.LinAlgError, ValueError) as exc:
            errors[name] = f"{type(exc).__name__}: {exc}"

    rows: list[dict] = []
    results: dict[tuple[str, str, str], Any] = {}
    jobs = [(engine, sname, name) for sname in scen for name in controllers
            if name not in errors for engine in engines]
    args = [(engine, controllers[name], model, scen[sname], rate, delay_samples, torque_limit)
            for engine, sname, name in jobs]
    from hinfwalk._progress import track

    if workers is None:
        from hinfwalk.experiments.lanes import default_jobs

        workers = 1 if quick else default_jobs()
    if workers > 1 and len(jobs) > 1:
        from concurrent.futures import ProcessPoolExecutor

        from hinfwalk.experiments.lanes import _worker_init

        with ProcessPoolExecutor(max_workers=min(int(workers), len(jobs)),
                                 initializer=_worker_init) as ex:
            outs = list(track(ex.map(_run_job, args), desc="robot runs", total=len(args),
                              unit="run"))
    else:
        outs = [_run_job(a) for a in track(args, desc="robot runs", unit="run")]
    lin_cache: dict[tuple[str, str], float | None] = {}
    responses: dict[str, dict[str, dict]] = {}
    for (engine, sname, name), out in zip(jobs, outs, strict=True):
        if isinstance(out, str):
            errors[f"{engine}/{sname}/{name}"] = out
            continue
        sc, ctrl = scen[sname], controllers[name]
        if (sname, name) not in lin_cache:
            lin_cache[(sname, name)] = (_linear_prediction(ctrl, model, sc.rho)
                                        if sc.rho is not None and np.any(sc.rho) else None)
        results[(engine, sname, name)] = out
        if sname == "offset":  # the sampled-loop responses, thinned, for the figure
            step = max(1, out.t.size // 400)
            responses.setdefault(engine, {})[name] = {
                "t": out.t[::step].tolist(),
                "r_norm": np.linalg.norm(out.r, axis=1)[::step].tolist(),
                "u_max": np.max(np.abs(out.u), axis=1)[::step].tolist(),
                "diverged": bool(out.metrics["diverged"]),
            }
        row = _row(engine, sc, name, ctrl, out, lin_cache[(sname, name)])
        rows.append(row)
        say(f"robot {engine:9s} {sname:8s} {name:22s} "
            + ("FELL" if row["diverged"] else f"ss {row['ss_error']:.3g}")
            + ("" if row["contact_feasible"] else " lift/slip")
            + f" ({row['wall_time_s']:.1f} s)")
    # the two engines against each other
    if "nonlinear" in engines and "mujoco" in engines:
        for row in rows:
            if row["engine"] != "mujoco":
                continue
            a = results.get(("mujoco", row["scenario"], row["design"]))
            b = results.get(("nonlinear", row["scenario"], row["design"]))
            if a is None or b is None:
                continue
            g, g02, t_end = _gap(a, b, GAP_HORIZON)
            row["mujoco_vs_nonlinear_gap"] = g
            row["gap_0p2s"] = g02
            row["gap_window_s"] = t_end
            for r2 in rows:
                if (r2["engine"] == "nonlinear" and r2["scenario"] == row["scenario"]
                        and r2["design"] == row["design"]):
                    r2["mujoco_vs_nonlinear_gap"], r2["gap_0p2s"] = g, g02
                    r2["gap_window_s"] = t_end

    # designs that fell: once more at a rate where their sampled loop is stable
    fallback: list[dict] = []
    if fallback_rate and not quick and "offset" in scen:
        # only the designs whose sampled loop is unstable at the rate (a design that fell
        # because a foot lifted would fall at any rate)
        fell = sorted({r["design"] for r in rows if r["diverged"] and r["scenario"] == "offset"
                       and not designs.get(r["design"], {}).get("stable_at_rate", True)
                       and not r.get("sampled_law")})
        for name in fell:
            ctrl = controllers[name]
            try:
                rho_f = sampled_spectral_radius(ctrl, model, fallback_rate, delay_samples)
            except (HinfwalkError, np.linalg.LinAlgError, ValueError):
                continue
            entry = {"design": name, "rate_hz": fallback_rate,
                     "sampled_spectral_radius": rho_f}
            if rho_f >= 1.0:
                entry["skipped"] = "unstable at this rate too"
                fallback.append(entry)
                continue
            sc = scen["offset"]
            for engine in engines:
                try:
                    res = sims[engine](ctrl, model, sc, rate=fallback_rate,
                                       delay_samples=delay_samples, torque_limit=torque_limit,
                                       **({"timestep": 1.0 / fallback_rate}
                                          if engine == "mujoco" else {}))
                except HinfwalkError as exc:
                    errors[f"{engine}/offset/{name}@{fallback_rate:g}"] = str(exc)
                    continue
                r = _row(engine, sc, name, ctrl, res,
                         _linear_prediction(ctrl, model, sc.rho))
                r["design"] = f"{name} @ {fallback_rate:g} Hz"
                fallback.append(r)
                say(f"robot {engine:9s} offset   {r['design']:22s} "
                    + ("FELL" if r["diverged"] else f"ss {r['ss_error']:.3g}"))

    claims = _claims(rows, designs)
    out = {
        "rows": rows,
        "responses": responses,
        "designs": designs,
        "fallback": fallback,
        "claims": claims,
        "settings": {
            "engines": list(engines),
            "scenarios": {s: sc.summary()["description"] for s, sc in scen.items()},
            "durations_s": {s: sc.duration for s, sc in scen.items()},
            "quick": quick,
            "rate_hz": rate,
            "delay_samples": delay_samples,
            "torque_limit_Nm": torque_limit,
            "offset_m": np.asarray(next(iter(scen.values())).offset).tolist() if scen else None,
            "offset_size_m": OFFSET_SIZE,
            "rho_norm": next((float(np.linalg.norm(sc.rho)) for sc in scen.values()
                              if sc.rho is not None and np.any(sc.rho)), None),
            "rho_scale_vs_paper": next((sc.rho_scale for sc in scen.values()), None),
            "push": {"force_N": PUSH_FORCE, "duration_s": PUSH_DURATION, "start_s": PUSH_START},
            "mismatch_factors": MISMATCH,
            "friction": 0.7,
            "nonlinear": {"integrator": "RK4 fixed step at the control rate, ZOH",
                          "baumgarte": list(BAUMGARTE),
                          "projection": "Gauss-Newton on h(q), Euclidean on J v"},
            "mujoco": {"timestep_s": TIMESTEP, "solref": list(SOLREF), "solimp": list(SOLIMP),
                       "cone": "elliptic", "condim": 3},
            "gap_horizon_s": GAP_HORIZON,
        },
        "errors": errors,
        "wall_time_s": time.perf_counter() - t0,
    }
    return out


#: Two designs count as of matched effort when their ||K||_2 differ by at most this factor.
MATCHED_EFFORT = 1.25


def _claims(rows: list[dict], designs: dict) -> dict[str, Any]:
    """H-infinity against (D)LQR on each engine, offset scenario, like for like.

    Every row compared ran at the control rate with the same delay and torque limit (the
    fallback runs at another rate are left out). Per engine two groups: the designs
    without integral action (key ``engine``) and those with it (``engine_integral``):
    integral action removes the constant offset's DC error, so an integral design is
    compared only with an integral one. In each group the best H-infinity design (least
    error) is set against the (D)LQR design nearest to it in ``||K||_2``; the verdict
    ``holds`` (the H-infinity design leaves far less error, ratio above 2) is given only
    when the two gains are within :data:`MATCHED_EFFORT` of each other, else it is None:
    a single tuning per method cannot say which method is better at the same effort (the
    trade-off fronts, :mod:`hinfwalk.experiments.fronts`, compare whole sweeps).
    """
    out: dict[str, Any] = {}
    engines = sorted({r["engine"] for r in rows})

    def gain(r):
        return (designs.get(r["design"]) or {}).get("gain_norm_2")

    for engine in engines:
        offs = [r for r in rows if r["engine"] == engine and r["scenario"] == "offset"]
        for key, integral in (("", False), ("_integral", True)):
            sel = [r for r in offs if bool(r.get("integral")) is integral]
            hinf = [r for r in sel if r["method"] in ("hinf", "robust") and not r["diverged"]]
            lqr = [r for r in sel if r["method"] == "clqr"]
            lqr_ok = [r for r in lqr if not r["diverged"]]
            rate = next((r.get("rate_hz") for r in offs), None)
            group = "with integral action" if integral else "without integral action"
            entry: dict[str, Any] = {
                "claim": ("the H-infinity design leaves far less steady-state error than "
                          f"(D)LQR on the same loop at the same effort ({group})"),
                "rate_hz": rate,
                "integral": integral,
                "hinf_designs": {r["design"]: r["ss_error"] for r in hinf},
                "clqr": {r["design"]: (None if r["diverged"] else r["ss_error"]) for r in lqr},
                "gain_norm_2": {r["design"]: gain(r) for r in hinf + lqr},
            }
            if not hinf or not lqr_ok:
                entry.update(holds=None, why=f"{engine} at {rate} Hz, {group}: "
                             + ("no H-infinity design stood" if not hinf
                                else "no LQR design stood") + ": nothing to compare")
                out[engine + key] = entry
                continue
            best_h = min(hinf, key=lambda r: r["ss_error"])
            kh = gain(best_h) or math.nan
            ref = min(lqr_ok, key=lambda r: abs(math.log(max(gain(r) or math.nan, 1e-300)
                                                         / max(kh, 1e-300)))
                      if gain(r) and math.isfinite(kh) else math.inf)
            kq = gain(ref) or math.nan
            ratio = ref["ss_error"] / max(best_h["ss_error"], 1e-300)
            effort = kh / kq if kq else math.nan
            matched = bool(math.isfinite(effort)
                           and 1 / MATCHED_EFFORT <= effort <= MATCHED_EFFORT)
            entry.update(
                best_hinf=best_h["design"], clqr_design=ref["design"],
                ratio_clqr_over_hinf=ratio, effort_ratio=effort, matched_effort=matched,
                holds=bool(ratio > 2.0) if matched else None,
                hinf_beats_lqr=bool(ratio > 1.0),
                why=(f"{engine} at {rate:g} Hz, one sample late, {group}: {ref['design']} "
                     f"(||K||_2 {kq:.3g}) ss error {ref['ss_error']:.3g} vs "
                     f"{best_h['design']} (||K||_2 {kh:.3g}) {best_h['ss_error']:.3g}: ratio "
                     f"{ratio:.3g} (counted as 'far less' above 2)"
                     + ("" if matched else
                        f"; the gains differ {effort:.3g}x: not the same effort, so no verdict "
                        "(the trade-off fronts compare at matched effort)")),
            )
            out[engine + key] = entry
    return out


def claim_rows(robot: dict[str, Any] | None) -> list[dict[str, Any]]:
    """The report's claim rows of :func:`robot_runs`' ``claims`` (keyword arguments of the
    report's ``add(cid, claim, paper, ours, ok, why)``)."""
    rob = robot or {}
    rc = rob.get("claims") if rob.get("available") else None
    if not isinstance(rc, dict) or not rc:
        return [{"cid": "steady_state_robot", "claim": "the H-inf design leaves far less "
                 "steady-state error than CLQR on the nonlinear robot and in MuJoCo",
                 "paper": "linear model only (Table 2)", "ours": "n/a", "ok": None,
                 "why": rob.get("reason", "robot section not available")}]
    rows = []
    for engine, c in rc.items():
        if not isinstance(c, dict):
            continue
        hd = c.get("hinf_designs") or {}
        cl = c.get("clqr") or {}
        kn = c.get("gain_norm_2") or {}

        def item(k, v, kn=kn):
            g = kn.get(k)
            return f"{k} {_fmt(v)}" + (f" (||K||_2 {_fmt(g)})" if g is not None else "")

        ours = ("H-inf designs " + ", ".join(item(k, v) for k, v in hd.items())
                + "; (D)LQR " + ", ".join(item(k, v) for k, v in cl.items()))
        rows.append({"cid": f"steady_state_{engine}",
                     "claim": f"{c.get('claim', 'H-inf beats CLQR')} ({engine} robot, offset "
                     "feet)", "paper": "linear model only (Table 2)", "ours": ours,
                     "ok": c.get("holds"), "why": str(c.get("why", ""))})
    return rows


def _fmt(x: Any) -> str:
    if x is None:
        return "-"
    if isinstance(x, bool):
        return "yes" if x else "NO"
    if isinstance(x, float):
        if math.isnan(x):
            return "nan"
        return f"{x:.3g}"
    return str(x)


def table_markdown(result: dict[str, Any]) -> str:
    """A Markdown table of :func:`robot_runs`' rows (and fallback runs)."""
    cols = [("engine", "engine"), ("scenario", "scenario"), ("design", "design"),
            ("rate_hz", "rate [Hz]"), ("sampled_law", "sampled law"),
            ("ss_error", "ss error ||r||"), ("ss_error_linear", "linear prediction"),
            ("peak_torque", "peak torque [N m]"), ("contact_feasible", "contacts feasible"),
            ("lift_or_slip", "first lift/slip"), ("diverged_time", "fell at [s]"),
            ("max_drift", "max drift"), ("mujoco_vs_nonlinear_gap", "MuJoCo gap [rad]")]
    lines = ["| " + " | ".join(c[1] for c in cols) + " |",
             "|" + "---|" * len(cols)]
    for r in list(result.get("rows", [])) + [f for f in result.get("fallback", [])
                                              if "engine" in f]:
        lines.append("| " + " | ".join(_fmt(r.get(c[0])) for c in cols) + " |")
    return "\n".join(lines) + "\n"
