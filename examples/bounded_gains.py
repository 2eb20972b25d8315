"""Gains the motors can produce: the H-infinity design with a bound on ||K||_2 and on
the joint torques, and the attenuation each bound costs (a Pareto front).

    python examples/bounded_gains.py [--points 5]

Every returned gain is certified: the exact norm, the achieved ||K||_2 and the worst
torque over the ellipsoid {r' P^-1 r <= 1} are computed on the returned K, and the
sampled-data check says whether the gain stands at 1 kHz with one sample of delay.
"""

import argparse

import numpy as np

import hinfwalk
from hinfwalk.design.api import pareto_sweep
from hinfwalk.model.flat_quadruped import flat_quadruped_model

parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
parser.add_argument("--points", type=int, default=5, help="gain bounds on the front")
args = parser.parse_args()

model = flat_quadruped_model()
free = hinfwalk.design(model, method="hinf", rate=None)
print(f"unbounded: ||K||_2 = {np.linalg.norm(free.K, 2):.0f}, gamma = {free.gamma:.4f}")

capped = hinfwalk.design(model, method="robust", max_gain=500)  # rate=1000 Hz by default
c = capped.certificate
print(f"robust, ||K||_2 <= 500: achieved {c.extra['gain_norm_2']:.1f}, gamma = "
      f"{capped.gamma:.4f}, exact norm {c.hinf_norm:.4f}, at 1 kHz "
      f"{'stable' if c.extra['sampled']['stable'] else 'NOT stable'}")

torque = hinfwalk.design(model, method="hinf", max_torque=30.0, rate=None)
print(f"hinf, |u_i| <= 30 N m over the ellipsoid: worst torque "
      f"{max(torque.certificate.extra['worst_torque']):.1f} N m, gamma = {torque.gamma:.4f}")

bounds = np.geomspace(100, np.linalg.norm(free.K, 2), args.points)
print(f"{'max ||K||_2':>11s} {'gamma':>8s} {'||G||inf':>9s} {'ss error':>9s}")
for row in pareto_sweep(model, "hinf", max_gains=list(bounds)):
    if not row["feasible"]:
        print(f"{row['value']:11.0f}  infeasible")
        continue
    print(f"{row['value']:11.0f} {row['gamma']:8.4f} {row['hinf_norm']:9.4f} "
          f"{row['steady_state_error']:9.4f}")
