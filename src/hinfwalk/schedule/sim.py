"""``hinfwalk simulate --schedule DIR --engine nonlinear|mujoco --scenario sweep-height``.

The library function :func:`simulate_schedule` runs a schedule's law (see
:mod:`hinfwalk.schedule.feedback`) on a robot engine; the command writes the same
files as ``hinfwalk simulate --controller`` (``trajectory.npz``, ``.csv``, ``.png``,
``summary.json``), with the reference and measured poses added to the npz
(``pose_reference``, ``pose_measured``, one column per schedule axis) and a
``schedule`` block in the metrics: the height range visited, the largest tracking
error ``max |h - h_ref|``, the grid's range.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from hinfwalk.errors import InputError
from hinfwalk.schedule.feedback import ScheduledController, start_pose, sweep_reference
from hinfwalk.schedule.grid import point_model
from hinfwalk.schedule.law import GainSchedule

__all__ = ["simulate_schedule", "run_schedule", "SWEEP_DURATION"]

#: Default duration of ``sweep-height`` [s] (lowest to highest grid height and back).
SWEEP_DURATION = 20.0


def simulate_schedule(schedule_dir: str | Path, engine: str = "nonlinear",
                      scenario: str = "sweep-height", *, duration: float | None = None,
                      rate: float = 1000.0, delay_samples: int = 1):
    """Run a schedule on the nonlinear robot or MuJoCo.

    Returns
    -------
    (SimResult, ScheduledController)
        The run and the controller (its ``feedbacks[-1].log`` holds the poses).
    """
    from hinfwalk.simulate.scenarios import make_scenario

    sched = GainSchedule.load(schedule_dir)
    robot = sched.meta.get("model", "")
    if robot != "flat-quadruped":
        raise InputError(f"the robot engines simulate the flat quadruped; this schedule is for "
                         f"{robot!r}")
    if engine not in ("nonlinear", "mujoco"):
        raise InputError(f"--schedule runs on the robot engines (nonlinear, mujoco), not "
                         f"{engine!r}")
    pose0 = start_pose(sched)
    mopts = {**(sched.meta.get("model_options") or {}), "uncertainty": None}
    model = point_model(robot, pose0, mopts)
    if scenario == "sweep-height":
        T = float(duration or SWEEP_DURATION)
        reference = sweep_reference(sched, T)
        lo, hi = sched.axes["height"][0], sched.axes["height"][-1]
        sc = make_scenario("rest", model, duration=T).replace(
            name="sweep-height",
            description=f"reference body height {lo:g} -> {hi:g} -> {lo:g} m over {T:g} s "
            "(1 - cos profile), the schedule's law at the measured pose")
    else:
        kw = {} if duration is None else {"duration": float(duration)}
        sc = make_scenario(scenario, model, **kw)

        def reference(t: float, _p=pose0) -> dict[str, float]:
            return _p

    ctrl = ScheduledController(sched, reference)
    if engine == "nonlinear":
        from hinfwalk.simulate.nonlinear import simulate_nonlinear

        res = simulate_nonlinear(ctrl, model, sc, rate=rate, delay_samples=delay_samples)
    else:
        from hinfwalk.simulate.mujoco_sim import simulate_mujoco

        res = simulate_mujoco(ctrl, model, sc, rate=rate, delay_samples=delay_samples)
    log = ctrl.feedbacks[-1].log
    n = res.t.size
    ref = np.asarray(log["reference"], float)[:n]
    meas = np.asarray(log["measured"], float)[:n]
    names = list(sched.axes)
    info: dict[str, Any] = {"axes": names, "grid": {k: [float(v[0]), float(v[-1])]
                                                   for k, v in sched.axes.items()}}
    if "height" in names and n:
        j = names.index("height")
        info.update(height_visited=[float(res.q[:, 1].min()), float(res.q[:, 1].max())],
                    height_reference=[float(ref[:, j].min()), float(ref[:, j].max())],
                    max_height_error=float(np.max(np.abs(res.q[:, 1] - ref[:, j]))))
    res.metrics["schedule"] = info
    res.extra["pose_reference"] = ref
    res.extra["pose_measured"] = meas
    return res, ctrl


def run_schedule(args) -> int:
    """The ``--schedule`` branch of ``hinfwalk simulate``."""
    from hinfwalk.commands.simulate import write_robot_run

    if getattr(args, "controller", None):
        raise InputError("give either --controller or --schedule, not both")
    duration = args.duration
    if duration is not None and not (duration > 0 and math.isfinite(duration)):
        raise InputError(f"--duration must be a positive number of seconds, got {duration}")
    res, _ = simulate_schedule(args.schedule, args.engine, args.scenario, duration=duration,
                               rate=getattr(args, "rate", None) or 1000.0,
                               delay_samples=1 if getattr(args, "delay", None) is None
                               else args.delay)
    out = Path(args.out)
    title = f"gain schedule {args.schedule}, {args.engine} engine, scenario '{args.scenario}'"
    write_robot_run(res, out, title)
    with np.load(out / "trajectory.npz") as z:
        arrays = dict(z)
    np.savez(out / "trajectory.npz", **arrays, pose_reference=res.extra["pose_reference"],
             pose_measured=res.extra["pose_measured"])
    m = res.metrics
    s = m["schedule"]
    state = ("DIVERGED (fell) at t = {:.3f} s".format(m["divergence"]["time"]) if m["diverged"]
             else f"stood, ss error {m['ss_error']:.4g}")
    extra = ""
    if "height_visited" in s:
        extra = (f", height {s['height_visited'][0]:.4f} .. {s['height_visited'][1]:.4f} m "
                 f"(max |h - h_ref| {s['max_height_error']:.2e} m)")
    flag = "contacts feasible" if m["contact_feasible"] else (
        f"FOOT LIFT/SLIP at t = {m['lift_or_slip_time']:.3f} s")
    print(f"{args.engine} {args.scenario} with the schedule: {state}{extra}, peak torque "
          f"{m['peak_torque']:.4g} N m, {flag}; wrote {out}")
    return 0 if not m["diverged"] else 1
