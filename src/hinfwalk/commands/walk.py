"""``hinfwalk simulate --controller C`` for a periodic controller: go2 walking.

Scenarios (``docs/walking.md``, section *Walking scenarios*): ``walk`` (flat ground),
``push`` (a lateral push of 40 N x mass / 22 kg for 0.1 s every 2 s, its phase in the
gait drawn from the seed), ``mismatch`` (+10 % base mass and inertia, unknown to the
controller), ``terrain`` (seeded +-1 cm bumps on 10 cm cells and a 1.5 cm step at
x = 1 m: a MuJoCo height field, or the landing feet's contact heights in the nonlinear
engine) and ``slip`` (friction mu = 0.4). Writes ``OUT/summary.json``,
``OUT/trajectory.npz`` and (MuJoCo) ``OUT/robot.xml``.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from hinfwalk import _progress
from hinfwalk._io import dumps, write_atomic
from hinfwalk.errors import InputError

__all__ = ["run_walk", "is_periodic"]


def is_periodic(controller: str | Path) -> bool:
    """Whether a ``controller.json`` (or its folder) holds a periodic controller."""
    import json

    p = Path(controller)
    p = p / "controller.json" if p.is_dir() else p
    try:
        return "periodic" in json.loads(p.read_text())
    except (OSError, ValueError):
        return False


def run_walk(args) -> int:
    """Run a periodic controller in a robot engine (``hinfwalk simulate``)."""
    from hinfwalk.gait.reference import gait_robot
    from hinfwalk.simulate.periodic import WalkOptions, load_periodic, simulate_walk
    from hinfwalk.simulate.walk_scenarios import walk_scenario

    if args.engine not in ("nonlinear", "mujoco"):
        raise InputError("a periodic controller runs in the robot engines (--engine nonlinear "
                         "or mujoco)")
    robot, _ = gait_robot(_gait_robot_name(args.controller))
    lim = np.asarray(robot.model.effortLimit[-robot.nu:], dtype=float)
    if args.torque_limit:
        lim = np.broadcast_to(np.asarray(args.torque_limit, dtype=float), (robot.nu,)).copy()
    law, g = load_periodic(args.controller, torque_limit=lim)
    if getattr(args, "feedforward", False):
        law = law.feedforward_only()
    duration = 10.0 if args.duration is None else float(args.duration)
    seed = int(getattr(args, "seed", 0) or 0)
    sc = walk_scenario(args.scenario, robot, law, g, seed, duration)
    opts = WalkOptions(duration=duration, speed=g.speed,
                       replan=not getattr(args, "no_replan", False),
                       progress=lambda t: _progress.say(f"simulate: {args.engine} "
                                                        f"{args.scenario} t = {t:.1f} s"),
                       **sc["kw"])
    run = simulate_walk(law, robot, opts, engine=args.engine)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    run.save(out / "trajectory.npz")
    summary = {"engine": run.engine, "scenario": sc["desc"], "controller": str(args.controller),
               "gait": {"robot": g.robot, "gait": g.gait, "speed_m_s": g.speed,
                        "period_s": g.period, "rate_hz": g.rate},
               "replan": not getattr(args, "no_replan", False),
               "footholds": run.footholds, **run.metrics}
    if run.engine == "mujoco":
        write_atomic(out / "robot.xml", run.extra["mjcf"])
    write_atomic(out / "summary.json", dumps(_finite(summary)))
    m = run.metrics
    state = (f"fell at {m['time_to_fall_s']:.2f} s" if m["fell"] else
             f"walked {m['distance_m']:.2f} m")
    print(f"{run.engine} {args.scenario} ({law.method}): {state}, mean speed "
          f"{m['mean_speed_m_s']:.3f} m/s, peak torque {m['peak_torque_nm']:.3g} N m, "
          f"base height rms {m['base_height_rms_m'] * 1000:.2f} mm -> {out}/summary.json")
    return 0


def _gait_robot_name(controller) -> str:
    import json

    from hinfwalk.gait.reference import load_gait

    p = Path(controller)
    p = p / "controller.json" if p.is_dir() else p
    per = json.loads(p.read_text())["periodic"]
    return load_gait(per["gait"]).robot


def _finite(x):
    if isinstance(x, dict):
        return {k: _finite(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [_finite(v) for v in x]
    if isinstance(x, float) and not math.isfinite(x):
        return None
    if isinstance(x, np.generic):
        return x.item()
    return x
