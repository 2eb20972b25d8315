"""The paper in one page: the flat quadruped, the H-infinity designs against CLQR,
and the robust design's bound over random realizations of the uncertainty.

    python examples/paper_in_one_page.py [--realizations 200]

Prints, for each design, the bound gamma, the exact H-infinity norm rho -> z, the
steady-state error for the paper's foot offset (||rho|| = 0.412) and CVXPY's count of
decision variables (Table 2 of the paper); then the exact norms of random closed
loops of the uncertain model (10) with ||F_i|| <= 1 against the robust bound (Fig. 9).
"""

import argparse

import numpy as np

import hinfwalk
from hinfwalk.analysis import realization_study
from hinfwalk.model.flat_quadruped import flat_quadruped_model
from hinfwalk.simulate.linear import static_state

parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
parser.add_argument("--realizations", type=int, default=200, help="random closed loops")
args = parser.parse_args()

model = flat_quadruped_model()  # Section 5: 7 DoF, two feet on the ground
rho = static_state(model)  # the feet 0.412 (in rho's norm) away from where the model has them
print(f"{model.name}: n = {model.n_active}, m = {model.n_input}, s = {model.n_static}, "
      f"||rho|| = {np.linalg.norm(rho):.3f}")

print(f"{'design':8s} {'gamma':>8s} {'||G||inf':>9s} {'ss error':>9s} {'variables':>9s}")
designs = {}
for method in ("hinf", "robust", "clqr"):
    ctrl = hinfwalk.design(model, method=method, rate=None)  # problem (14), (21), LQR
    designs[method] = ctrl
    r_ss = -np.linalg.solve(model.A_r + model.B @ ctrl.K, model.A_rho @ rho)  # r(inf)
    print(f"{method:8s} {ctrl.gamma:8.4f} {ctrl.certificate.hinf_norm:9.4f} "
          f"{np.linalg.norm(r_ss):9.4f} {ctrl.solver.n_variables:9d}")

robust = designs["robust"]
study = realization_study(model, robust.K, kappa=1.0, count=args.realizations, seed=0,
                          with_brl=False)
h = study["hinf_norm_stats"]
print(f"robust design, {h['count']} realizations with ||F_i|| <= 1: exact norms in "
      f"[{h['min']:.4f}, {h['max']:.4f}], all below gamma = {robust.gamma:.4f}: "
      f"{h['max'] <= robust.gamma}")
