"""python-control in and out: a model to control.StateSpace and back, a design on the
imported model, and the closed loop's norm from python-control (Slycot) against the
design's certificate.

    python examples/python_control_roundtrip.py
"""

import control
import numpy as np

import hinfwalk
from hinfwalk.interop import sampled_loop
from hinfwalk.model import from_control
from hinfwalk.model.flat_quadruped import flat_quadruped_model

model = flat_quadruped_model()
plant = model.to_control()  # inputs [u; rho], output z = C r
print(plant.input_labels[:5], "...", plant.output_labels[:2], "...")

back = from_control(plant)  # n_input read from the names u[..], rho[..]
exact = all(np.array_equal(getattr(back, k), getattr(model, k)) for k in ("A_r", "B", "A_rho", "C"))
print(f"model -> control -> model exact: {exact}")

ctrl = hinfwalk.design(back, method="hinf", max_pole=200.0)  # runnable at 1 kHz
loop = ctrl.to_control()  # rho -> z
print(f"H-inf norm: python-control {control.norm(loop, 'inf', tol=1e-12):.8f}, "
      f"certificate {ctrl.certificate.hinf_norm:.8f}")
print(f"closed-loop poles: slowest {max(control.poles(loop).real):.3f} rad/s")
print(f"DC gain rho -> z (largest singular value): "
      f"{np.linalg.svd(control.dcgain(loop), compute_uv=False)[0]:.4f}")

# the same law at 1 kHz, one sample late: a discrete system with its dt
sampled = sampled_loop(back, ctrl.K, {"rate_hz": 1000.0, "delay_samples": 1})
dloop = control.ss(*sampled, dt=1e-3)
print(f"sampled at 1 kHz: spectral radius {max(abs(control.poles(dloop))):.5f}, "
      f"norm {control.norm(dloop, 'inf', tol=1e-12):.6f}")
