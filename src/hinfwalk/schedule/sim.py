"""A gain schedule's law on a robot engine (``hinfwalk simulate --schedule DIR``).

:func:`simulate_schedule` runs a schedule's law (see :mod:`hinfwalk.schedule.feedback`)
on a robot engine; the command (:func:`hinfwalk.commands.simulate.run_schedule`) writes
the same files as ``hinfwalk simulate --controller`` (``trajectory.npz``, ``.csv``, ``.png``,
``summary.json``), with the reference and measured poses added to the npz
(``pose_reference``, ``pose_measured``, one column per schedule axis) and a
``schedule`` block in the metrics: the height range visited, the largest tracking
error ``max |h - h_ref|``, the grid's range.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from hinfwalk.errors import InputError
from hinfwalk.schedule.feedback import ScheduledController, start_pose, sweep_reference
from hinfwalk.schedule.grid import point_model
from hinfwalk.schedule.law import GainSchedule

__all__ = ["simulate_schedule", "SWEEP_DURATION"]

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
