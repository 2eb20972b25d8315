"""Walking comparison: go2's trot in both robot engines under the walking scenarios.

Methods on the same loop (the gait's rate, one sample of delay, the URDF's torque
limits): periodic H-infinity and periodic DLQR with the stance feet's errors fed back
(``hinf-feedback``, ``clqr-feedback``: ``hinfwalk design --gait --static-states
feedback``), the same two with the static states exogenous (``hinf``, ``clqr``: the
engines then shift the reference by the feet's common error, ``docs/walking.md``) and
the reference torques alone (``feedforward``, the negative control), and the robust
periodic design (``robust``, static states exogenous, and ``robust-feedback``, the feet's
errors fed back: the per-knot uncertainty, the certificate checked on 100
realizations). Crocoddyl's gains are not among them:
Crocoddyl is not installable beside this project's example-robot-data
(``docs/walking.md``).

Seeds change the push phases and directions and the terrain; ``walk``, ``mismatch`` and
``slip`` are deterministic and run once per method and engine.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

__all__ = ["METHODS", "REPORT_METHODS", "FULL", "QUICK", "CRAWL_FULL", "CRAWL_QUICK",
           "SCENARIOS", "walking_comparison",
           "plot_walking", "claims", "table", "floquet", "replan_loop_maps", "summary",
           "write_markdown"]

METHODS = ("robust-feedback", "robust", "hinf-feedback", "clqr-feedback", "hinf", "clqr",
           "feedforward")
#: The report's methods: the designs on the full loop (the feet's errors fed back), the
#: robust design of the paper's split (static states exogenous) and feed-forward alone.
REPORT_METHODS = ("robust-feedback", "hinf-feedback", "clqr-feedback", "robust",
                  "feedforward")
SCENARIOS = ("walk", "push", "mismatch", "terrain", "slip")
#: The claim rows' pairs ``(a, b)``: "a walks where b falls", "a leaves less error" (the
#: pairs whose methods both ran).
CLAIM_PAIRS = (("robust-feedback", "clqr-feedback"), ("robust-feedback", "hinf-feedback"),
               ("hinf-feedback", "clqr-feedback"), ("robust", "clqr"), ("robust", "hinf"),
               ("hinf", "clqr"), ("robust-feedback", "robust"))
SEEDED = ("push", "terrain")
ENGINES = ("nonlinear", "mujoco")
FIGURE_TIME = "fig_walking_time.png"
FIGURE_FLOQUET = "fig_walking_floquet.png"
FIGURE_STRIP = "fig_walking_strip.png"
FIGURE_CRAWL_TIME = "fig_walking_crawl_time.png"
FIGURE_CRAWL_STRIP = "fig_walking_crawl_strip.png"
#: The strip's interval per gait (the crawl walks 0.1 m/s: 0.5 s would overlap).
STRIP_EVERY_S = {"trot": 0.5, "crawl": 2.0}
_KEYS = ("distance_m", "fell", "time_to_fall_s", "speed_error_m_s", "max_stance_slip_m",
         "peak_torque_nm", "base_height_rms_m", "attitude_rms_rad", "touchdown_timing_error_s",
         "late_feet", "early_feet")


#: The crawl's part of the section (``walking_comparison(crawl=...)``), at the rate the
#: crawl walks in both engines with the feet fed back (``docs/walking.md``, *Walking
#: comparison*, *Crawl*): ``walk`` 10 s for every method; the seeded scenarios for the
#: methods and the run length that fit the section's budget (feed-forward alone falls
#: in 1.3 s, before the first push and the terrain: its seeded runs would repeat
#: ``walk``'s), the robust design's bound checked on 40 realizations.
CRAWL_FULL = {"rate": 500.0, "duration": 10.0, "seeds": 5,
              "methods": ("robust-feedback", "hinf-feedback", "clqr-feedback", "feedforward"),
              "scenarios": ("walk", "push", "terrain"),
              "seeded_methods": ("robust-feedback", "clqr-feedback"),
              "seeded_duration": 3.5, "realizations": 40}
#: ``--quick``: the crawl's ``walk`` for 2 s, the fed-back DLQR alone, both engines.
CRAWL_QUICK = {"rate": 500.0, "duration": 2.0, "seeds": 1, "methods": ("clqr-feedback",),
               "scenarios": ("walk",)}

#: The report's walking section: ``reproduce`` (10 s runs, 5 seeds per seeded scenario,
#: both engines) and ``reproduce --quick`` (2 s runs, one seed, the fed-back designs).
FULL = {"duration": 10.0, "seeds": 5, "methods": REPORT_METHODS, "scenarios": SCENARIOS,
        "crawl": CRAWL_FULL}
QUICK = {"duration": 2.0, "seeds": 1,
         "methods": ("hinf-feedback", "clqr-feedback", "feedforward"),
         "scenarios": ("walk", "push", "terrain"), "crawl": CRAWL_QUICK}

_WORK: dict = {}  # the designed laws and the robot, inherited by the forked run workers


def _design(g, lin, m, lim, realizations: int = 100):
    from hinfwalk.simulate import periodic as P

    with _one_blas_thread():
        return P.design_law(g, m, lin=lin, torque_limit=lim, realizations=realizations)


def _one_blas_thread():
    try:
        from threadpoolctl import threadpool_limits

        return threadpool_limits(limits=1, user_api="blas")
    except ImportError:  # pragma: no cover
        import contextlib

        return contextlib.nullcontext()


def _run(sc: str, s: int, eng: str, m: str, duration: float,
         gait: str = "trot") -> tuple[dict, tuple | None]:
    """One run of the matrix (in a worker): its row and, for the figures, its trace."""
    from hinfwalk.simulate import periodic as P
    from hinfwalk.simulate.walk_scenarios import walk_scenario

    work = _WORK[gait]
    g, robot, law = work["g"], work["robot"], work["laws"][m]
    sim = P.simulate_periodic_nonlinear if eng == "nonlinear" else P.simulate_periodic_mujoco
    spec = walk_scenario(sc, robot, law, g, s, duration)
    c0, t1 = time.process_time(), time.perf_counter()
    with _one_blas_thread():
        run = sim(law, robot, duration=duration, speed=g.speed, **spec["kw"])
    row = {"method": m, "scenario": sc, "seed": s, "engine": eng, "duration_s": duration,
           "wall_s": time.perf_counter() - t1, "cpu_s": time.process_time() - c0,
           **{k: run.metrics[k] for k in _KEYS}}
    trace = None
    if s == 0 and sc in ("push", "terrain"):
        dt = np.diff(run.t)
        vx = np.diff(run.q[:, 0]) / np.where(dt > 0, dt, 1)
        trace = ("trace", run.t[1:], vx, run.q[1:, 2])
    elif sc == "walk" and eng == "mujoco" and not row["fell"]:
        every = STRIP_EVERY_S.get(gait, 0.5)
        trace = ("strip", run.q[:: max(1, int(law.rate * every))].copy())
    return row, trace


def walking_comparison(folder: str | Path, *, rate: float = 500.0, duration: float = 10.0,
                       seeds: int = 5, methods=METHODS, scenarios=SCENARIOS,
                       engines=ENGINES, progress=None, jobs: int | None = None,
                       crawl: dict | None = None) -> dict:
    """Design the controllers along a go2 trot at ``rate`` and run the matrix.

    ``jobs``: worker processes (forked) for the designs and the runs, default one per
    core (at most :data:`~hinfwalk.experiments.lanes.MAX_DEFAULT_JOBS`); 1: all in this
    process. The rows do not depend on it (each run is the same function of the same
    law).

    ``crawl``: the crawl's matrix as well (keywords of :data:`CRAWL_FULL`: ``rate``,
    ``duration``, ``seeds``, ``methods``, ``scenarios``, and ``seeded_methods``,
    ``seeded_duration`` for the seeded scenarios, ``realizations``), in the same kind of
    forked workers; its result is under ``"crawl"``, with the same keys as the trot's. A
    ``crawl`` with ``"skip"`` (a reason) records the reason instead.

    Returns ``{"runs": [...], "controllers": {...}, "settings": {...}, "_traces": {...}}``
    (``_traces``: base forward speed and height over time of seed 0 in ``push`` and
    ``terrain``, and the positions of one run for the strip). ``settings`` has the
    section's CPU time (``cpu_s``: this process and its workers) and wall time, the
    trot's alone (the crawl's are in its own ``settings``).
    """
    res = _comparison(folder, "trot", rate=rate, duration=duration, seeds=seeds,
                      methods=methods, scenarios=scenarios, engines=engines,
                      progress=progress, jobs=jobs)
    if crawl is not None and crawl.get("skip"):
        res["crawl"] = {"skipped": str(crawl["skip"])}
    elif crawl is not None:
        kw = {k: v for k, v in crawl.items() if k != "skip"}
        kw.setdefault("engines", engines)
        res["crawl"] = _comparison(Path(folder) / "crawl", "crawl", progress=progress,
                                   jobs=jobs, **kw)
    return res


def _comparison(folder: str | Path, gait: str, *, rate: float, duration: float, seeds: int,
                methods, scenarios, engines, progress=None, jobs: int | None = None,
                seeded_methods=None, seeded_duration: float | None = None,
                realizations: int = 100) -> dict:
    """One gait's matrix (:func:`walking_comparison`): the designs and the runs in forked
    workers. ``seeded_methods``, ``seeded_duration``: the methods and the run length of
    the seeded scenarios (default all of ``methods``, ``duration``); ``realizations``: of
    the per-knot uncertainty, on which the robust designs' bound is checked."""
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor

    from hinfwalk.experiments.lanes import default_jobs
    from hinfwalk.gait import generate_gait, save_gait
    from hinfwalk.gait.linear import linearize_gait
    from hinfwalk.gait.reference import gait_robot

    say = progress or (lambda m: None)
    jobs = default_jobs() if jobs is None else max(1, int(jobs))
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    t0, c0 = time.perf_counter(), time.process_time()
    g = generate_gait("go2", gait, rate=rate)
    save_gait(g, folder / "gait")
    robot, _ = gait_robot("go2")
    lim = np.asarray(robot.model.effortLimit[-robot.nu:], dtype=float)
    say(f"walking: linearizing the {gait} at {g.knots} knots")
    lin = linearize_gait(g, robot)
    designed = [m for m in methods if m != "feedforward"]
    ctx = multiprocessing.get_context("fork" if "fork" in
                                      multiprocessing.get_all_start_methods() else "spawn")
    worker_cpu = 0.0
    say(f"walking: designing the {gait}'s {', '.join(designed)} ({jobs} processes)")
    if jobs > 1 and len(designed) > 1:
        with ProcessPoolExecutor(min(jobs, len(designed)), mp_context=ctx) as ex:
            futs = {m: ex.submit(_timed, _design, g, lin, m, lim, realizations)
                    for m in designed}
            out = {m: f.result() for m, f in futs.items()}
        laws = {m: v[0] for m, v in out.items()}
        worker_cpu += sum(v[1] for v in out.values())
    else:
        laws = {m: _design(g, lin, m, lim, realizations) for m in designed}
    ctrl = {}
    for m in designed:
        cert = laws[m].certificate["extra"]["periodic"]
        ctrl[m] = {k: v for k, v in cert.items() if isinstance(v, float | int | bool)}
        if "realizations" in cert:  # the robust design's check
            ctrl[m]["realizations"] = {k: v for k, v in cert["realizations"].items()
                                       if isinstance(v, float | int | bool)}
    if "feedforward" in methods:
        base = next(iter(laws.values()))
        laws["feedforward"] = base.feedforward_only()
    seeded_methods = methods if seeded_methods is None else [
        m for m in methods if m in seeded_methods]
    seeded_duration = duration if seeded_duration is None else float(seeded_duration)
    tasks = [(sc, s, eng, m, seeded_duration if sc in SEEDED else duration)
             for sc in scenarios
             for s in (range(seeds) if sc in SEEDED else [0])
             for eng in engines for m in (seeded_methods if sc in SEEDED else methods)]
    _WORK[gait] = {"g": g, "robot": robot, "laws": laws}
    results = [None] * len(tasks)
    if jobs > 1:
        with ProcessPoolExecutor(jobs, mp_context=ctx) as ex:
            futs = [ex.submit(_run, *t, gait) for t in tasks]
            for i, f in enumerate(futs):
                results[i] = f.result()
                _say_row(say, results[i][0], gait)
    else:
        for i, t in enumerate(tasks):
            results[i] = _run(*t, gait)
            _say_row(say, results[i][0], gait)
    runs, traces = [], {}
    for (sc, _s, eng, m, _d), (row, trace) in zip(tasks, results, strict=True):
        runs.append(row)
        if jobs > 1:
            worker_cpu += row["cpu_s"]
        if trace is None:
            continue
        if trace[0] == "trace":
            traces[(sc, eng, m)] = trace[1:]
        elif "strip" not in traces:  # the first method that walks
            traces["strip"] = trace[1]
            traces["strip_method"] = m
    settings = {"robot": "go2", "gait": gait, "rate_hz": rate,
                "duration_s": duration, "seeds": seeds, "methods": list(methods),
                "scenarios": list(scenarios), "engines": list(engines),
                "jobs": jobs, "wall_s": time.perf_counter() - t0,
                "cpu_s": time.process_time() - c0 + worker_cpu}
    if realizations != 100:
        settings["realizations"] = realizations
    if list(seeded_methods) != list(methods) or seeded_duration != duration:
        settings.update(seeded_methods=list(seeded_methods),
                        seeded_duration_s=seeded_duration)
    return {"runs": runs, "controllers": ctrl, "settings": settings,
            "_traces": traces, "_laws": laws, "_robot": robot, "_lin": lin}


def _timed(fn, *args):
    c0 = time.process_time()
    value = fn(*args)
    return value, time.process_time() - c0


def _say_row(say, row: dict, gait: str = "trot") -> None:
    state = f"fell at {row['time_to_fall_s']:.2f} s" if row["fell"] else "walked"
    say(f"walking: {gait} {row['engine']} {row['scenario']} seed {row['seed']} {row['method']}: "
        f"{state} {row['distance_m']:.2f} m")


def _mean(rows, key):
    vals = [r[key] for r in rows if r[key] is not None]
    return float(np.mean(vals)) if vals else None


def table(res: dict) -> list[dict]:
    """Per method, scenario and engine: runs, falls, mean distance and errors."""
    out = []
    rows = res["runs"]
    for sc in res["settings"]["scenarios"]:
        for eng in res["settings"]["engines"]:
            for m in res["settings"]["methods"]:
                sel = [r for r in rows if r["scenario"] == sc and r["engine"] == eng
                       and r["method"] == m]
                if not sel:
                    continue
                out.append({"scenario": sc, "engine": eng, "method": m, "runs": len(sel),
                            "falls": sum(r["fell"] for r in sel),
                            **{k: _mean(sel, k) for k in
                               ("distance_m", "speed_error_m_s", "max_stance_slip_m",
                                "peak_torque_nm", "base_height_rms_m", "attitude_rms_rad")}})
    return out


def claims(res: dict) -> list[dict]:
    """Like-for-like claim rows, with the numbers whichever way they fall."""
    t = table(res)

    def cell(sc, eng, m):
        return next((r for r in t if r["scenario"] == sc and r["engine"] == eng
                     and r["method"] == m), None)

    gait = res["settings"].get("gait", "trot")
    pre = "" if gait == "trot" else f"{gait}: "  # the trot's rows keep their text
    out = []
    for eng in res["settings"]["engines"]:
        for a, b in CLAIM_PAIRS:
            if a not in res["settings"]["methods"] or b not in res["settings"]["methods"]:
                continue
            # like for like: the same scenario, seed and engine
            fell = {(r["method"], r["scenario"], r["seed"]): r["fell"] for r in res["runs"]
                    if r["engine"] == eng}
            pairs = [(fell[(a, sc, s)], fell[(b, sc, s)]) for (mm, sc, s) in fell
                     if mm == a and (b, sc, s) in fell]
            a_only = sum(fb and not fa for fa, fb in pairs)
            b_only = sum(fa and not fb for fa, fb in pairs)
            out.append({"claim": f"{pre}{a} walks where {b} falls ({eng})",
                        "value": f"of {len(pairs)} runs: {a} walks where {b} falls in "
                                 f"{a_only}, the reverse in {b_only}; falls {a} "
                                 f"{sum(fa for fa, _ in pairs)}, {b} "
                                 f"{sum(fb for _, fb in pairs)}",
                        "holds": a_only > b_only})
            ta, tb = cell("terrain", eng, a), cell("terrain", eng, b)
            if ta and tb and ta["base_height_rms_m"] is not None:
                ha, hb = ta["base_height_rms_m"], tb["base_height_rms_m"]
                aa, ab = ta["attitude_rms_rad"], tb["attitude_rms_rad"]
                out.append({"claim": f"{pre}{a} leaves less height and attitude error than "
                                     f"{b} on "
                                     f"unknown terrain ({eng})",
                            "value": f"height rms {ha * 1e3:.2f} vs {hb * 1e3:.2f} mm, attitude "
                                     f"rms {aa * 1e3:.2f} vs {ab * 1e3:.2f} mrad",
                            "holds": ha < hb and aa < ab})
        ff = cell("walk", eng, "feedforward")
        if ff:
            out.append({"claim": f"{pre}feed-forward alone falls in walk ({eng}; negative "
                                 "control)",
                        "value": f"{ff['falls']} of {ff['runs']} runs fell",
                        "holds": ff["falls"] == ff["runs"]})
    return out


def plot_walking(res: dict, folder: Path) -> dict[str, str]:
    """The figures: speed and height over time (terrain, push), Floquet multipliers, the
    strip of link drawings; the crawl's speed, height and strip too where it ran."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from hinfwalk.experiments import plotting

    written = {}
    _plot_time(res, folder / FIGURE_TIME)
    written["walking_time"] = FIGURE_TIME
    # Floquet multipliers of each loop with the feet's errors as states
    fig, ax = plt.subplots(figsize=(5, 5))
    th = np.linspace(0, 2 * np.pi, 400)
    ax.plot(np.cos(th), np.sin(th), "k-", lw=0.8)
    for pre, r, mark in (("", res, "."), ("crawl ", res.get("crawl", {}), "x")):
        for m, v in r.get("_laws_mono", {}).items():
            mu = v["floquet"]
            ax.plot(mu.real, mu.imag, mark, ms=4, label=pre + m)
    ax.set_aspect("equal")
    ax.set_title("Floquet multipliers (with the feet's errors)")
    ax.legend(fontsize=7)
    fig.savefig(folder / FIGURE_FLOQUET, dpi=plotting.dpi())
    plt.close(fig)
    written["walking_floquet"] = FIGURE_FLOQUET
    if _plot_strip(res, folder / FIGURE_STRIP):
        written["walking_strip"] = FIGURE_STRIP
    cr = res.get("crawl", {})
    if "runs" in cr:
        if any(k[0] in ("terrain", "push") for k in cr["_traces"] if isinstance(k, tuple)):
            _plot_time(cr, folder / FIGURE_CRAWL_TIME)
            written["walking_crawl_time"] = FIGURE_CRAWL_TIME
        if _plot_strip(cr, folder / FIGURE_CRAWL_STRIP):
            written["walking_crawl_strip"] = FIGURE_CRAWL_STRIP
    return written


def _plot_time(res: dict, path: Path) -> None:
    """Forward speed and base height over time, MuJoCo, seed 0 of terrain and push."""
    import matplotlib.pyplot as plt

    from hinfwalk.experiments import plotting

    tr = res["_traces"]
    gait = res["settings"].get("gait", "trot")
    fig, ax = plt.subplots(2, 2, figsize=(11, 6), sharex=True)
    for c, sc in enumerate(("terrain", "push")):
        for m in res["settings"]["methods"]:
            key = (sc, "mujoco", m)
            if key not in tr:
                continue
            t, vx, z = tr[key]
            ax[0, c].plot(t, vx, lw=0.8, label=m)
            ax[1, c].plot(t, z, lw=0.8, label=m)
        ax[0, c].set_title(f"go2 {gait} in MuJoCo, {sc} (seed 0)")
        ax[0, c].set_ylabel("forward speed [m/s]")
        ax[1, c].set_ylabel("base height [m]")
        ax[1, c].set_xlabel("time [s]")
    ax[0, 0].legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=plotting.dpi())
    plt.close(fig)


def _plot_strip(res: dict, path: Path) -> bool:
    """The strip: links drawn from the simulated positions (side view), every 0.5 s of
    the first method that walked ``walk`` in MuJoCo; False when none did."""
    import matplotlib.pyplot as plt
    import pinocchio as pin

    from hinfwalk.experiments import plotting

    tr = res["_traces"]
    if "strip" not in tr:
        return False
    robot = res["_robot"]
    model = robot.model
    data = model.createData()
    fig, ax = plt.subplots(figsize=(12, 2.6))
    feet_joint = [model.frames[f].parentJoint for f in robot.frame_ids]
    for q in tr["strip"]:
        pin.forwardKinematics(model, data, q)
        for j in range(2, model.njoints):
            a = data.oMi[model.parents[j]].translation
            b = data.oMi[j].translation
            ax.plot([a[0], b[0]], [a[2], b[2]], "-", color="0.3", lw=0.8)
        for jf, p in zip(feet_joint, robot.contact_positions(q), strict=True):
            a = data.oMi[jf].translation
            ax.plot([a[0], p[0]], [a[2], p[2]], "-", color="0.3", lw=0.8)
            ax.plot(p[0], p[2], "o", color="tab:red", ms=2)
    ax.axhline(0, color="k", lw=0.5)
    ax.set_aspect("equal")
    ax.set_title(f"go2 {res['settings'].get('gait', 'trot')} in MuJoCo, "
                 f"{tr.get('strip_method', '')}, every "
                 f"{STRIP_EVERY_S.get(res['settings'].get('gait', 'trot'), 0.5):g} s "
                 "(links from the simulated positions)")
    ax.set_xlabel("x [m]")
    fig.tight_layout()
    fig.savefig(path, dpi=plotting.dpi())
    plt.close(fig)
    return True


def floquet(res: dict) -> None:
    """The multipliers of each designed loop with the feet's errors as states (the plant
    of ``--static-states feedback``; zero gains on them for the exogenous designs), and
    for the exogenous designs also the loop the engines run: with the re-planned
    footholds (:func:`replan_loop_maps`)."""
    from hinfwalk.design import periodic as per

    plant = per.periodic_plant(res["_lin"], static="feedback")
    out = {}
    for m, law in res["_laws"].items():
        if m == "feedforward":
            continue
        K = []
        for k in range(law.knots):
            n = int(law.n_active[k])
            ms = plant.F[k].shape[1] - n - plant.nu
            Kr = law.K_rho[k][:, :ms] if law.K_rho is not None else np.zeros((plant.nu, ms))
            K.append(np.hstack([law.K[k][:, :n], law.K_u[k], Kr]))
        mono = per.monodromy(per.closed_loop_maps(plant, K))
        out[m] = {"floquet": np.linalg.eigvals(mono)}
        if law.K_rho is None:
            mono = per.monodromy(replan_loop_maps(plant, law, res["_robot"]))
            out[m]["replan_radius"] = float(np.abs(np.linalg.eigvals(mono)).max())
    res["_laws_mono"] = out
    if "_laws" in res.get("crawl", {}):
        floquet(res["crawl"])


def replan_loop_maps(plant, law, robot) -> list[np.ndarray]:
    """The closed loop of an exogenous design as the engines run it, per knot.

    The re-planned footholds shift the reference by ``o``, the mean over the legs of
    each leg's latest stance error (``_Clock``): the law then acts on
    ``r - N_k^T T_k o`` (``T_k = d difference(q_ref + o, q) / d o``, by central
    differences), i.e. on the feet's errors through ``-K_r N_k^T T_k``. The errors of the
    legs in swing are held from their last stance: the state is ``[r; u; rho; e]`` with
    ``e`` (3 per leg) those held errors, ``e^+`` the stance legs' ``rho`` and the swing
    legs' ``e``. Its monodromy's spectral radius is the Floquet radius of the loop with
    the static states' own update and the re-planning.
    """
    import pinocchio as pin

    model = robot.model
    nv, nu = model.nv, plant.nu
    nleg = law.contact.shape[1]
    maps = []
    for k in range(law.knots):
        n = int(law.n_active[k])
        F, G = plant.F[k], plant.G[k]
        n0, n1 = F.shape[1], F.shape[0]
        m = n0 - n - nu
        legs = list(np.flatnonzero(law.contact[k]))
        T = np.zeros((2 * nv, 3))
        for a in range(3):
            d = np.zeros(model.nq)
            d[a] = 1e-6
            T[nv:, a] = (pin.difference(model, law.q[k] + d, law.q[k])
                         - pin.difference(model, law.q[k] - d, law.q[k])) / 2e-6
        L = -law.K[k][:, :n] @ (law.N[k][:, :n].T @ T)  # the command's change per metre of o
        W_rho, W_e = np.zeros((3, m)), np.zeros((3, 3 * nleg))
        held = np.zeros((3 * nleg, n0 + 3 * nleg))
        for i in range(nleg):
            if i in legs:
                b = n + nu + 3 * legs.index(i)
                W_rho[:, b - n - nu: b - n - nu + 3] = np.eye(3) / nleg
                held[3 * i: 3 * i + 3, b: b + 3] = np.eye(3)
            else:
                W_e[:, 3 * i: 3 * i + 3] = np.eye(3) / nleg
                held[3 * i: 3 * i + 3, n0 + 3 * i: n0 + 3 * i + 3] = np.eye(3)
        A = np.zeros((n1 + 3 * nleg, n0 + 3 * nleg))
        K = np.hstack([law.K[k][:, :n], law.K_u[k], np.zeros((nu, m))])
        A[:n1, :n0] = F + G @ K
        A[:n1, n + nu: n0] += G @ L @ W_rho
        A[:n1, n0:] += G @ L @ W_e
        A[n1:] = held
        maps.append(A)
    return maps


def summary(res: dict) -> dict:
    """The JSON part of the section: settings, table, claims, runs, certificates; the
    crawl's under ``"crawl"`` (the same keys, or ``{"skipped": reason}``)."""
    out = _summary(res)
    if "crawl" in res:
        cr = res["crawl"]
        out["crawl"] = dict(cr) if "skipped" in cr else _summary(cr)
    return out


def _summary(res: dict) -> dict:
    return {"available": True, "settings": res["settings"], "table": table(res),
            "claims": claims(res), "runs": res["runs"], "controllers": res["controllers"],
            "floquet_radius_with_feet": {m: float(np.abs(v["floquet"]).max())
                                         for m, v in res.get("_laws_mono", {}).items()},
            "floquet_radius_with_replan": {m: v["replan_radius"]
                                           for m, v in res.get("_laws_mono", {}).items()
                                           if "replan_radius" in v}}


def write_markdown(sec: dict, path: Path) -> Path:
    """``walking.md``: the table method x scenario x engine and the claim rows, the
    trot's and then the crawl's (*Crawl*)."""
    lines = _markdown(sec, f"# Walking: go2 {sec['settings']['gait']}")
    cr = sec.get("crawl")
    if cr and "skipped" in cr:
        lines += ["## Crawl", "", f"Not run: {cr['skipped']}.", ""]
    elif cr:
        lines += _markdown(cr, "## Crawl: go2 crawl")
    for key, name in sec.get("figures", {}).items():
        lines.append(f"![{key}]({name})")
    path.write_text("\n".join(lines) + "\n")
    return path


def _markdown(sec: dict, title: str) -> list[str]:
    st = sec["settings"]
    lines = [f"{title} at {st['rate_hz']:g} Hz, {st['duration_s']:g} s runs", "",
             f"Seeds per seeded scenario (push, terrain): {st['seeds']}.", ""]
    if "seeded_methods" in st:
        lines += [f"The seeded scenarios run {', '.join(st['seeded_methods'])} for "
                  f"{st['seeded_duration_s']:g} s.", ""]
    lines += ["| scenario | engine | method | runs | falls | distance [m] | speed error [m/s] "
              "| slip [mm] | peak torque [N m] | height rms [mm] | attitude rms [mrad] |",
              "|---|---|---|---|---|---|---|---|---|---|---|"]

    def f(x, scale=1.0, fmt=".3g"):
        return "-" if x is None else format(x * scale, fmt)

    for r in sec["table"]:
        lines.append(f"| {r['scenario']} | {r['engine']} | {r['method']} | {r['runs']} | "
                     f"{r['falls']} | {f(r['distance_m'])} | {f(r['speed_error_m_s'])} | "
                     f"{f(r['max_stance_slip_m'], 1e3)} | {f(r['peak_torque_nm'])} | "
                     f"{f(r['base_height_rms_m'], 1e3)} | {f(r['attitude_rms_rad'], 1e3)} |")
    lines += ["", "| claim | numbers | holds |", "|---|---|---|"]
    lines += [f"| {c['claim']} | {c['value']} | {'yes' if c['holds'] else 'no'} |"
              for c in sec["claims"]]
    lines += ["", "Floquet radius with the feet's errors as states: " + ", ".join(
        f"{m} {v:.4f}" for m, v in sec.get("floquet_radius_with_feet", {}).items()), ""]
    if sec.get("floquet_radius_with_replan"):
        lines += ["Floquet radius of the exogenous designs as run (the re-planned "
                  "footholds included): " + ", ".join(
                      f"{m} {v:.4f}" for m, v in sec["floquet_radius_with_replan"].items()), ""]
    if "cpu_s" in st:
        lines += [f"Section cost: {st['cpu_s']:.0f} s of CPU time, {st['wall_s']:.0f} s wall "
                  f"on {st.get('jobs', 1)} processes.", ""]
    for m, c in sec.get("controllers", {}).items():
        rz = c.get("realizations")
        if rz:
            lines.append(f"Certificate of {m}: gamma {c.get('gamma', float('nan')):.5g}, Floquet "
                         f"radius {c.get('floquet_radius', float('nan')):.4f}; "
                         f"{rz['count'] - rz['exceeding']} of {rz['count']} realizations of "
                         f"the per-knot uncertainty below gamma, Floquet radius up to "
                         f"{rz['floquet_radius_max']:.4f}.")
            lines.append("")
    return lines
