"""The walking scenarios of a periodic controller (``docs/walking.md``, *Walking scenarios*).

``walk`` (flat ground), ``push`` (a lateral push of 40 N x mass / 22 kg for 0.1 s every
2 s, its phase in the gait and its direction drawn from the seed), ``mismatch`` (+10 %
base mass and inertia, unknown to the controller), ``terrain`` (seeded +-1 cm bumps on
10 cm cells and a 1.5 cm step at x = 1 m: a MuJoCo height field, or the landing feet's
contact heights in the nonlinear engine) and ``slip`` (friction mu = 0.4).
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from hinfwalk.errors import InputError
from hinfwalk.simulate.periodic import Ground

__all__ = ["WALK_SCENARIOS", "walk_scenario"]

WALK_SCENARIOS = ("walk", "push", "mismatch", "terrain", "slip")
PUSH_N_PER_22KG = 40.0
PUSH_S = 0.1
PUSH_EVERY_S = 2.0
SLIP_MU = 0.4
TERRAIN = {"bump": 0.01, "step": 0.015, "step_x": 1.0, "cell": 0.1}


def _heavier_base(robot, factor: float):
    """The robot with its base's mass and inertia times ``factor``."""
    from hinfwalk.model.contact_robot import ContactRobot

    model = robot.model.copy()
    I0 = model.inertias[1]
    model.inertias[1] = pin.Inertia(I0.mass * factor, I0.lever, I0.inertia * factor)
    return ContactRobot(model, robot.contacts, robot.actuated, robot.name, robot.parameters)


def walk_scenario(name: str, robot, law, g, seed: int, duration: float) -> dict:
    """Keywords of the engines for a walking scenario, and its description."""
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
