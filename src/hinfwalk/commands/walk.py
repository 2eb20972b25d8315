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
import pinocchio as pin

from hinfwalk import _progress
from hinfwalk._io import dumps, write_atomic
from hinfwalk.errors import InputError

__all__ = ["WALK_SCENARIOS", "walk_scenario", "run_walk", "is_periodic"]

WALK_SCENARIOS = ("walk", "push", "mismatch", "terrain", "slip")
PUSH_N_PER_22KG = 40.0
PUSH_S = 0.1
PUSH_EVERY_S = 2.0
SLIP_MU = 0.4
TERRAIN = {"bump": 0.01, "step": 0.015, "step_x": 1.0, "cell": 0.1}


def is_periodic(controller: str | Path) -> bool:
    """Whether a ``controller.json`` (or its folder) holds a periodic controller."""
    import json

    p = Path(controller)
    p = p / "controller.json" if p.is_dir() else p
    try:
        return "periodic" in json.loads(p.read_text())
    except (OSError, ValueError):
        return False


def _heavier_base(robot, factor: float):
    """The robot with its base's mass and inertia times ``factor``."""
    from hinfwalk.model.contact_robot import ContactRobot

    model = robot.model.copy()
    I0 = model.inertias[1]
    model.inertias[1] = pin.Inertia(I0.mass * factor, I0.lever, I0.inertia * factor)
    return ContactRobot(model, robot.contacts, robot.actuated, robot.name, robot.parameters)


def walk_scenario(name: str, robot, law, g, seed: int, duration: float) -> dict:
    """Keywords of the engines for a walking scenario, and its description."""
    from hinfwalk.simulate.periodic import Ground

    if name not in WALK_SCENARIOS:
        raise InputError(f"a periodic controller runs the walking scenarios "
                         f"{', '.join(WALK_SCENARIOS)}; got {name!r}")
    kw: dict = {"mu": g.mu, "ground": Ground(), "push": None, "true_robot": None}
    desc: dict = {"name": name, "seed": seed, "friction": g.mu}
    if name == "push":
        mass = float(sum(robot.model.inertias[i].mass for i in range(robot.model.njoints)))
        force = PUSH_N_PER_22KG * mass / 22.0
        rng = np.random.default_rng(seed)
        starts = [PUSH_EVERY_S * (i + 0.5) + float(rng.uniform(0, law.period))
                  for i in range(int(duration // PUSH_EVERY_S) + 1)]
        starts = [s for s in starts if s < duration]
        signs = rng.choice([-1.0, 1.0], size=len(starts))

        def push(t, _s=starts, _g=signs):
            for s, sg in zip(_s, _g, strict=True):
                if s <= t < s + PUSH_S:
                    return np.array([0.0, sg * force, 0.0])
            return None

        kw["push"] = push
        desc.update(push_force_n=force, push_s=PUSH_S, push_starts_s=starts,
                    push_phases=[(s % law.period) / law.period for s in starts],
                    push_directions=signs.tolist())
    elif name == "mismatch":
        kw["true_robot"] = _heavier_base(robot, 1.1)
        desc["base_mass_and_inertia_factor"] = 1.1
    elif name == "terrain":
        kw["ground"] = Ground("terrain", seed=seed, **TERRAIN)
    elif name == "slip":
        kw["mu"] = SLIP_MU
        desc["friction"] = SLIP_MU
    desc["ground"] = kw["ground"].to_dict()
    return {"kw": kw, "desc": desc}


def run_walk(args) -> int:
    """Run a periodic controller in a robot engine (``hinfwalk simulate``)."""
    from hinfwalk.gait.reference import gait_robot
    from hinfwalk.simulate.periodic import (
        load_periodic,
        simulate_periodic_mujoco,
        simulate_periodic_nonlinear,
    )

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
    sim = simulate_periodic_nonlinear if args.engine == "nonlinear" else simulate_periodic_mujoco
    run = sim(law, robot, duration=duration, speed=g.speed,
              replan=not getattr(args, "no_replan", False),
              progress=lambda t: _progress.say(f"simulate: {args.engine} {args.scenario} "
                                               f"t = {t:.1f} s"),
              **sc["kw"])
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
