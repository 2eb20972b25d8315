"""URDF robots on the robot: go2 and the g1 humanoid (legs) in both robot engines.

:func:`robot_urdf_section` builds each robot's model (``hinfwalk model <robot>``, the
default fitted uncertainty), designs every method of :data:`METHODS` with the gain bounds
of :data:`GAIN_BOUNDS` (500 and 200; 100 only if neither stands) -- a design whose loop
sampled at :data:`RATE` with one sample of computation delay is stable (spectral radius
< 1) stands, the others are listed as not standing -- and runs each standing design
through every
scenario of :mod:`hinfwalk.simulate.scenarios` on the nonlinear engine and in MuJoCo
(the MJCF generated from the robot's Pinocchio model). It returns plain data for
``report.json`` / ``report.md`` and the arrays of :func:`plot_robot_urdf`'s figure.

``quick=True``: the robust design only (the first gain bound that stands), the
``offset`` and ``push`` scenarios, the quick durations. The observer-based design is
left out: its SDP takes about 190 s on go2 (830 variables; run by hand it stands at
1 kHz, sampled radius 0.9988, and both engines give ss error 0.180 on ``offset``).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["ROBOTS", "METHODS", "GAIN_BOUNDS", "RATE", "robot_urdf_section", "plot_robot_urdf",
           "FIGURE"]

ROBOTS = ("go2", "g1")
METHODS = ("robust", "hinf", "clqr")
#: Gain bounds ``||K||_2 <=`` tried in order for the LMI designs (CLQR has none).
GAIN_BOUNDS = (500.0, 200.0, 100.0)
RATE = 1000.0
FULL_SCENARIOS = ("rest", "offset", "sine", "square", "push", "mismatch")
QUICK_SCENARIOS = ("offset", "push")
FIGURE = "fig_robot_urdf.png"


def _designs(model, method: str, say, all_bounds: bool,
             gain_bounds: tuple[float, ...] = GAIN_BOUNDS) -> list[tuple[Any, dict]]:
    """The designs of ``method`` tried (one per gain bound), with whether each stands.

    The bounds of :data:`GAIN_BOUNDS` in order until one stands; with ``all_bounds``
    every bound but the last (the last only when none of the others stands).
    """
    import warnings

    from hinfwalk.design.api import design
    from hinfwalk.simulate.feedback import sampled_spectral_radius

    out: list[tuple[Any, dict]] = []
    bounds = (None,) if method == "clqr" else tuple(gain_bounds)
    for i, b in enumerate(bounds):
        if i == len(bounds) - 1 and i > 0 and any(d["stands"] for _, d in out):
            break
        t0 = time.perf_counter()
        try:
            with warnings.catch_warnings():  # "not stable when sampled": recorded below
                warnings.simplefilter("ignore", UserWarning)
                c = design(model, method, max_gain=b, rate=RATE)
        except Exception as exc:  # noqa: BLE001 - a failed design is reported
            out.append((None, {"method": method, "max_gain": b, "stands": False,
                               "error": str(exc)[:200]}))
            continue
        rho = sampled_spectral_radius(c, model, RATE, 1)
        info = {"method": method, "max_gain": b, "stands": bool(rho < 1.0),
                "spectral_radius": rho, "gain_norm_2": float(np.linalg.norm(c.K, 2)),
                "gamma": c.gamma, "time_s": time.perf_counter() - t0}
        out.append((c if rho < 1.0 else None, info))
        say(f"[robot-urdf] {model.name} {method} max_gain={b}: sampled radius {rho:.5f}")
        if not all_bounds and rho < 1.0:
            break
    return out


def robot_urdf_section(quick: bool = False, progress: Callable[[str], None] | None = None,
                       robots: tuple[str, ...] = ROBOTS, all_bounds: bool = True,
                       methods: tuple[str, ...] | None = None,
                       gain_bounds: tuple[float, ...] = GAIN_BOUNDS,
                       models: dict | None = None, duration: float | None = None,
                       workers: int | None = None) -> dict[str, Any]:
    """Every standing design of every robot, every scenario, both engines.

    Per method every gain bound of :data:`GAIN_BOUNDS` but the smallest is designed (the
    smallest only when none of the others stands) and each design that stands is run;
    ``all_bounds=False`` (and ``quick``): only the first bound that stands. ``methods``
    (default :data:`METHODS`, ``quick``: robust) and ``gain_bounds`` choose others;
    ``models`` (name -> model) replaces ``builtin_model(name)``, ``duration`` every
    scenario's default duration. ``workers``: local processes for the simulations
    (:func:`hinfwalk.experiments.lanes.run_each`; the rows do not depend on it), default
    one per core for the full run and 1 with ``quick``.

    Returns
    -------
    dict
        ``available``, ``rows`` (robot, design, engine, scenario, ss_error, peak torque,
        contact events, divergence, engine gap), ``designs``, ``agreement`` (per robot
        the largest joint-angle gap between the engines while the contacts hold),
        ``settings``, ``markdown`` and ``_arrays`` (responses for the figure).
    """
    from hinfwalk.model.robots import builtin_model
    from hinfwalk.simulate.mujoco_sim import simulate_mujoco_robot
    from hinfwalk.simulate.nonlinear import simulate_nonlinear
    from hinfwalk.simulate.scenarios import make_scenario

    say = progress or (lambda m: None)
    t_start = time.perf_counter()
    if methods is None:
        methods = ("robust",) if quick else METHODS
    scenarios = QUICK_SCENARIOS if quick else FULL_SCENARIOS
    from hinfwalk.experiments.lanes import default_jobs, run_each

    engines = (("nonlinear", simulate_nonlinear, {}),
               ("mujoco", simulate_mujoco_robot, {"visuals": False}))
    rows, designs, agreement, arrays = [], [], {}, {}
    plan = []  # (robot, label, scenario name), in the report's order
    calls = []  # both engines' runs of each entry of plan
    for name in robots:
        model = (models or {}).get(name) or builtin_model(name)
        kept = []
        for method in methods:
            for ctrl, info in _designs(model, method, say, all_bounds and not quick,
                                       gain_bounds):
                designs.append({"robot": name, **info})
                if ctrl is not None:
                    kept.append((ctrl, info))
        for ctrl, info in kept:
            method = info["method"]
            label = method if method == "clqr" else f"{method}, norm(K) <= {info['max_gain']:g}"
            for sc_name in scenarios:
                kw = {} if duration is None else {"duration": duration}
                sc = make_scenario(sc_name, model, quick=quick, **kw)
                plan.append((name, label, sc_name))
                calls += [(fun, (ctrl, model, sc), {"rate": RATE, "delay_samples": 1, **ekw})
                          for _, fun, ekw in engines]
    outs = iter(run_each(calls, (1 if quick else default_jobs()) if workers is None
                         else int(workers)))
    for name, label, sc_name in plan:  # both engines' runs of each entry
        runs = {}
        for engine, _, _ in engines:
            res = next(outs)
            runs[engine] = res
            m = res.metrics
            ev = m["contact"]["events"]
            rows.append({
                "robot": name, "design": label, "engine": engine, "scenario": sc_name,
                "ss_error": m["ss_error"], "peak_torque": m["peak_torque"],
                "contact_feasible": m["contact_feasible"],
                "first_event": (f"{ev[0]['kind']} {ev[0]['foot']} at {ev[0]['time']:.3f} s"
                                if ev else None),
                "diverged_time": (m["divergence"] or {}).get("time"),
                "wall_time_s": m["wall_time_s"],
            })
        a, b = runs["nonlinear"], runs["mujoco"]
        gap = _gap(a, b)
        rows[-1]["engine_gap_rad"] = rows[-2]["engine_gap_rad"] = gap
        if gap is not None:
            agreement[name] = max(agreement.get(name, 0.0), gap)
        if sc_name == "offset":
            arrays[(name, label)] = {e: (r.t, np.linalg.norm(r.r, axis=1))
                                     for e, r in runs.items()}
        say(f"[robot-urdf] {name} {label} {sc_name}: ss {a.metrics['ss_error']:.3g} / "
            f"{b.metrics['ss_error']:.3g} (nonlinear / MuJoCo)")
    out = {
        "available": True,
        "rows": rows,
        "designs": designs,
        "agreement_max_joint_gap_rad": agreement,
        "settings": {"rate_hz": RATE, "delay_samples": 1, "gain_bounds": list(gain_bounds),
                     "scenarios": list(scenarios), "quick": quick, "robots": list(robots),
                     "engines": ["nonlinear (Pinocchio KKT, RK4)",
                                 "mujoco (MJCF generated from the Pinocchio model)"]},
        "time_s": time.perf_counter() - t_start,
        "_arrays": arrays,
    }
    out["markdown"] = _markdown(out)
    return out


def _gap(a, b) -> float | None:
    """Largest joint-angle difference [rad] while both runs hold their contacts."""
    n = min(a.t.size, b.t.size)
    t_end = float(a.t[n - 1]) if n else 0.0
    for r in (a, b):
        tv = r.metrics.get("lift_or_slip_time")
        if tv is not None:
            t_end = min(t_end, float(tv))
    keep = a.t[:n] <= t_end + 1e-12
    if keep.sum() < 2:
        return None
    nj = a.u.shape[1]
    return float(np.max(np.abs(a.q[:n][keep, -nj:] - b.q[:n][keep, -nj:])))


def _fmt(x) -> str:
    if x is None:
        return "-"
    if isinstance(x, float):
        return "inf" if math.isinf(x) else f"{x:.3g}"
    return str(x)


def _markdown(sec: dict) -> str:
    L = ["Every design that stands at 1 kHz with one sample of delay (its loop sampled "
         "with zero-order hold and one sample of delay has spectral radius < 1; norm(K) is "
         "the spectral norm), on the nonlinear engine and in MuJoCo "
         "on the MJCF generated from the same Pinocchio model. ss error: mean ||r|| over the "
         "final window; first event: lift / slip / tilt (nonlinear: from the contact "
         "wrench; MuJoCo: measured); engine gap: largest joint-angle difference while "
         "both hold their contacts.", ""]
    L += ["| robot | method | stands | bound on norm(K) | sampled radius | norm(K) | "
          "design time [s] |",
          "|---|---|---|---|---|---|---|"]
    for d in sec["designs"]:
        L.append(f"| {d['robot']} | {d['method']} | {'yes' if d['stands'] else 'no'} | "
                 f"{_fmt(d.get('max_gain'))} | {_fmt(d.get('spectral_radius'))} | "
                 f"{_fmt(d.get('gain_norm_2'))} | {_fmt(d.get('time_s'))} |")
    L += ["", "| robot | design | scenario | engine | ss error | peak torque [N m] | "
          "first event | fell at [s] | engine gap [rad] |",
          "|---|---|---|---|---|---|---|---|---|"]
    for r in sec["rows"]:
        L.append(f"| {r['robot']} | {r['design']} | {r['scenario']} | {r['engine']} | "
                 f"{_fmt(r['ss_error'])} | {_fmt(r['peak_torque'])} | "
                 f"{r['first_event'] or 'none'} | {_fmt(r['diverged_time'])} | "
                 f"{_fmt(r.get('engine_gap_rad'))} |")
    L.append("")
    L.append(f"Section time {sec['time_s']:.1f} s.")
    return "\n".join(L)


def plot_robot_urdf(sec: dict, path: str | Path) -> Path:
    """Offset-scenario responses ``||r(t)||`` per robot and design, both engines."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from hinfwalk.experiments import plotting

    arrays = sec.get("_arrays") or {}
    robots = [r for r in ROBOTS if any(k[0] == r for k in arrays)]
    robots += sorted({k[0] for k in arrays} - set(robots))
    if not robots:
        raise ValueError("no offset-scenario runs to plot")
    fig, axes = plt.subplots(1, len(robots), figsize=(6.5 * len(robots), 4.2), squeeze=False)
    for ax, name in zip(axes[0], robots, strict=True):
        for i, (key, runs) in enumerate(sorted((k, v) for k, v in arrays.items()
                                               if k[0] == name)):
            for engine, ls in (("nonlinear", "-"), ("mujoco", "--")):
                t, rn = runs[engine]
                ax.plot(t, rn, ls, color=f"C{i}", lw=1.2, label=f"{key[1]}, {engine}")
                if t.size and t[-1] < max(runs["nonlinear"][0][-1], runs["mujoco"][0][-1]):
                    ax.plot(t[-1], rn[-1], "x", color=f"C{i}", ms=8)  # the run fell here
        ax.set_yscale("log")
        ax.set_xlabel("time t [s]")
        ax.set_ylabel(r"active-state error $\|r\|$")
        ax.set_title(f"{name}: feet 2 cm off the model (offset), 1 kHz, delay 1; x: fell")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path, dpi=plotting.dpi())
    plt.close(fig)
    return path
