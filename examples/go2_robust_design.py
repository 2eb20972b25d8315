"""go2 from its URDF: the robust design and its linear check.

    python examples/go2_robust_design.py [--samples 32]

Needs the `robots` extra (example-robot-data). Builds go2's model standing on four
feet (12 active states, 12 joint torques, 24 static states), designs the robust gain
of problem (21) with ||K||_2 bounded (without the bound the gain is not stable when
sampled at 1 kHz with one sample of delay), and checks it on the linear model: the
steady-state error of a 5 mm foot offset, from the closed form and from a simulation
of the closed loop, and the sampled-data check at 1 kHz.

The same check in MuJoCo (go2's own MJCF, real frictional contact) comes with a
MuJoCo engine for URDF robots, which this version does not have yet: `hinfwalk
simulate --engine mujoco` runs the built-in flat quadruped only.
"""

import argparse

import numpy as np

import hinfwalk
from hinfwalk.experiments.spatial import contact_offset_rho
from hinfwalk.model.robots import builtin_model
from hinfwalk.simulate.linear import closed_loop, simulate

parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
parser.add_argument("--samples", type=int, default=32, help="uncertainty samples of the model")
parser.add_argument("--max-gain", type=float, default=150.0, help="bound on ||K||_2")
args = parser.parse_args()

model = builtin_model("go2", samples=args.samples)
print(f"go2: {model.dims}")
ctrl = hinfwalk.design(model, method="robust", max_gain=args.max_gain, rate=1000.0)
c = ctrl.certificate
print(f"robust design: gamma = {ctrl.gamma:.4g}, exact norm {c.hinf_norm:.4g}, "
      f"||K||_2 = {np.linalg.norm(ctrl.K, 2):.0f}, certificate "
      f"{'valid' if c.valid else 'INVALID'}, {ctrl.solver.wall_time_s:.1f} s")

rho = contact_offset_rho(model, offset_mm=5.0)  # every foot 5 mm off along x
r_ss = -np.linalg.solve(model.A_r + model.B @ ctrl.K, model.A_rho @ rho)
resp = simulate(closed_loop(model, ctrl.K), rho, t_final=5.0)
print(f"5 mm foot offset: steady-state error {np.linalg.norm(r_ss):.3e} (closed form), "
      f"{resp.z_final:.3e} (simulated)")

s = c.extra["sampled"]  # the certificate's sampled-data check at rate=1000
print(f"at 1 kHz, one sample of delay: spectral radius {s['spectral_radius']:.4f} "
      f"({'stable' if s['stable'] else 'NOT stable'})")
