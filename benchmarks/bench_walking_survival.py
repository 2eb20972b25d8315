"""What the periodic gains survive in both robot engines (prints JSON).

go2's trot at 500 Hz, the designs of the walking comparison with the feet's errors fed
back (``clqr-feedback``, ``hinf-feedback``). Three measurements, each over seeds:

* ``fragility``: the run started from the reference with a random joint and base velocity
  error of ``--kick`` m/s or rad/s (per coordinate, Gaussian); does it walk ``--duration``?
* ``push``: one lateral push of F newtons for 0.1 s, starting at 1 s plus a phase drawn in
  one period, direction drawn; does it walk ``--duration``?
* ``terrain``: cells of +-b (drawn per 10 cm cell, from x = 0.4 m), no step;
* ``scenarios``: the walking scenarios themselves (``hinfwalk.simulate.walk_scenarios``:
  ``push``, ``terrain``, ``mismatch``, ``slip``), seeded for push and terrain.

``--events on off`` runs each with the law's contact events and without them, in one run
(the before/after of *Contact events* in ``docs/walking.md``).

``python benchmarks/bench_walking_survival.py [--seeds 3] [--duration 3]``
``python benchmarks/bench_walking_survival.py --only scenarios --engines mujoco --seeds 5
--duration 10 --methods clqr-feedback hinf-feedback robust-feedback --events on off``
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np
from threadpoolctl import threadpool_limits


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--duration", type=float, default=3.0)
    ap.add_argument("--rate", type=float, default=500.0)
    ap.add_argument("--methods", nargs="+", default=["clqr-feedback", "hinf-feedback"])
    ap.add_argument("--engines", nargs="+", default=["nonlinear", "mujoco"])
    ap.add_argument("--kicks", nargs="+", type=float, default=[0.0, 1e-4, 1e-3, 1e-2])
    ap.add_argument("--forces", nargs="+", type=float, default=[2.0, 5.0, 10.0, 20.0, 29.2])
    ap.add_argument("--bumps", nargs="+", type=float, default=[0.001, 0.002, 0.005, 0.01])
    ap.add_argument("--only", nargs="+", default=["fragility", "push", "terrain"])
    ap.add_argument("--scenarios", nargs="+", default=["push", "terrain", "mismatch", "slip"])
    ap.add_argument("--events", nargs="+", default=["on"], choices=["on", "off"])
    args = ap.parse_args()
    from hinfwalk.gait import generate_gait
    from hinfwalk.gait.linear import linearize_gait
    from hinfwalk.gait.reference import gait_robot
    from hinfwalk.simulate import periodic as P

    g = generate_gait("go2", "trot", rate=args.rate)
    robot, _ = gait_robot("go2")
    lim = np.asarray(robot.model.effortLimit[-robot.nu:], dtype=float)
    lin = linearize_gait(g, robot)
    import dataclasses

    from hinfwalk.simulate.walk_scenarios import walk_scenario

    laws = {}
    for m in args.methods:
        law = P.design_law(g, m, lin=lin, torque_limit=lim)
        for ev in args.events:
            key = m if args.events == ["on"] else f"{m} events {ev}"
            laws[key] = dataclasses.replace(law, contact_events=ev == "on")
    sims = {"nonlinear": P.simulate_periodic_nonlinear, "mujoco": P.simulate_periodic_mujoco}
    out = {"settings": vars(args), "rows": []}

    def run(kind, level, eng, m, s, _mu=None, **kw):
        c0 = time.process_time()
        r = sims[eng](laws[m], robot, duration=args.duration, speed=g.speed,
                      mu=g.mu if _mu is None else _mu, **kw)
        row = {"kind": kind, "level": level, "engine": eng, "method": m, "seed": s,
               "fell": r.metrics["fell"], "time_to_fall_s": r.metrics["time_to_fall_s"],
               "cpu_s": time.process_time() - c0}
        out["rows"].append(row)
        print(json.dumps(row), flush=True)

    for eng in args.engines:
        for m in laws:
            law = laws[m]
            if "scenarios" in args.only:
                for sc in args.scenarios:
                    for s in (range(args.seeds) if sc in ("push", "terrain") else [0]):
                        spec = walk_scenario(sc, robot, law, g, s, args.duration)
                        kw = {k: v for k, v in spec["kw"].items() if k != "mu"}
                        sims_mu = spec["kw"]["mu"]
                        run("scenario", sc, eng, m, s, _mu=sims_mu, **kw)
            for s in range(args.seeds):
                rng = np.random.default_rng(s)
                if "fragility" in args.only:
                    e = rng.standard_normal(law.v[0].size)
                    for a in args.kicks:
                        run("fragility", a, eng, m, s, v0=law.v[0] + a * e)
                if "push" in args.only:
                    t0 = 1.0 + float(rng.uniform(0, law.period))
                    sign = float(rng.choice([-1.0, 1.0]))
                    for f in args.forces:
                        def push(t, _t0=t0, _f=f * sign):
                            return np.array([0.0, _f, 0.0]) if _t0 <= t < _t0 + 0.1 else None
                        run("push", f, eng, m, s, push=push)
                if "terrain" in args.only:
                    for b in args.bumps:
                        run("terrain", b, eng, m, s,
                            ground=P.Ground("terrain", bump=b, seed=s, cell=0.1))
    # the largest level every seed survived, per kind, engine and method
    summary = {}
    for row in out["rows"]:
        key = f"{row['kind']} {row['engine']} {row['method']}"
        summary.setdefault(key, {}).setdefault(row["level"], []).append(not row["fell"])
    out["survived_all_seeds"] = {
        k: max([lv for lv, ok in v.items() if all(ok)], default=None) for k, v in summary.items()}
    out["survived_fraction"] = {k: {str(lv): float(np.mean(ok)) for lv, ok in sorted(v.items())}
                                for k, v in summary.items()}
    print(json.dumps({k: out[k] for k in ("survived_all_seeds", "survived_fraction")}, indent=1))


if __name__ == "__main__":
    with threadpool_limits(limits=1, user_api="blas"):
        main()
