"""The continuous ``hinf`` (problem (14), LMI (13)) and ``robust`` (problem (21), LMI (15))
designs, certified on the returned gain.

The mirror of :mod:`hinfwalk.design.sampled.design`.
"""

from __future__ import annotations

import dataclasses
import time
import warnings
from typing import Any

import numpy as np

from hinfwalk.design import certificate as cert_mod
from hinfwalk.design.continuous.certificate import certify_brl
from hinfwalk.design.continuous.solve import COND_WARN, solve_brl
from hinfwalk.design.gain_fit import meet_gain_bound
from hinfwalk.design.spec import DesignSpec
from hinfwalk.design.types import Controller, SolverInfo
from hinfwalk.errors import (
    InputError,
)

__all__ = [
    "brl_controller",
    "design_hinf",
    "design_robust",
]

def brl_controller(model, spec: DesignSpec) -> Controller:
    """Solve, certify and package (14) / (21) for a validated model.

    ``spec.solve.warm``: a native solution of an earlier solve
    (``Controller.native_solution``) to warm-start the native solver with.
    """
    t0 = time.perf_counter()
    robust = spec.robust
    unc = model.uncertainty if robust else None
    sol = solve_brl(model.A_r, model.B, model.A_rho, model.C, unc, spec=spec)
    max_torque = spec.bounds.max_torque
    method = "robust" if robust else "hinf"
    cl, cert = certify_brl(sol, model.A_r, model.B, model.A_rho, model.C, unc, robust=robust,
                           rtol=spec.certificate.rtol,
                           robust_samples=spec.certificate.robust_samples, max_torque=max_torque)
    cert_mod.require_valid(cert, method)
    if sol.cond_P_scaled > COND_WARN:
        warnings.warn(
            f"{method} design: cond(P) = {sol.cond_P_scaled:.2e} in scaled coordinates; "
            f"K = U P^-1 is large (||K||_2 = {np.linalg.norm(sol.K, 2):.3g}). The certificate "
            "holds, but consider max_gain or max_cond for a gain a robot can use.",
            stacklevel=3,
        )
    o = sol.outcome
    info = SolverInfo(
        name=o.name, status=o.status, solve_time_s=o.solve_time_s,
        wall_time_s=time.perf_counter() - t0, iterations=o.iterations,
        n_variables=o.n_variables, tried=o.tried, messages=o.messages, n_solves=sol.n_solves,
    )
    so = spec.solve
    options = {
        "objective": spec.weights.objective, "margin": so.margin, "scale": so.scale,
        "tol": so.tol, "eta_min": spec.bounds.eta_min,
        **{k: v for k, v in sol.bounds.items()},
    }
    extra = {
        "P": sol.P, "U": sol.U, "eta": sol.eta, "scaling": sol.scaling.to_dict(),
        "objective_value": o.value,
    }
    if sol.eps is not None:
        extra["eps"] = list(sol.eps)
    return Controller(
        method=method, K=sol.K, gamma=sol.gamma, alpha=float(spec.weights.alpha),
        beta=float(spec.weights.beta),
        closed_loop=cl, certificate=cert, solver=info, model_name=model.name,
        options=options, extra=extra, native_solution=getattr(o, "native", None),
    )


def design_hinf(model, spec: DesignSpec | None = None, **options: Any) -> Controller:
    """Nominal H-infinity design: problem (14) with LMI (13). See :func:`hinfwalk.design.design`.

    ``spec`` or the options by name (:class:`~hinfwalk.design.spec.DesignSpec`).
    """
    spec = DesignSpec.of(spec, options)
    return _fitted(model, dataclasses.replace(spec, robust=False))


def design_robust(model, spec: DesignSpec | None = None, **options: Any) -> Controller:
    """Robust design, problem (21). See :func:`hinfwalk.design.design`.

    ``spec`` or the options by name (:class:`~hinfwalk.design.spec.DesignSpec`).

    Raises
    ------
    InputError
        If the model has no uncertainty blocks.
    """
    if model.uncertainty is None:
        raise InputError(
            f"model '{model.name}' has no uncertainty blocks (M1..N3); the robust design "
            "needs them: add 'uncertainty' to model.json or use method='hinf'"
        )
    spec = DesignSpec.of(spec, options)
    return _fitted(model, dataclasses.replace(spec, robust=True))


def _fitted(model, spec: DesignSpec) -> Controller:
    """:func:`brl_controller` with the gain bound met (:func:`meet_gain_bound`)."""
    k = spec.bounds.max_gain
    if k is None:
        return brl_controller(model, spec)
    return meet_gain_bound(lambda kk: brl_controller(model, spec.replace(max_gain=kk)), k,
                           fill=spec.bounds.gain_fill)
