"""The sampled-loop ``hinf`` / ``robust`` design (D6) / (D7), certified on the returned law.

The mirror of :mod:`hinfwalk.design.continuous.design`.
"""

from __future__ import annotations

import dataclasses
import time
import warnings
from typing import Any

import numpy as np

from hinfwalk.design.gain_fit import bound_infeasibility, meet_gain_bound
from hinfwalk.design.sampled.certificate import law_certificate, robust_law_samples
from hinfwalk.design.sampled.plant import (
    AugmentedPlant,
    augmented_plant,
    integral_rows,
)
from hinfwalk.design.sampled.solve import solve_sampled
from hinfwalk.design.spec import DesignSpec
from hinfwalk.design.types import Controller, SolverInfo
from hinfwalk.errors import CertificateError, InfeasibleError, InputError, SolverError

__all__ = [
    "DEFAULT_INTEGRAL_DECAY",
    "design_sampled",
    "sampling_dict",
]

#: Decay rate [1/s] asked of the loop with integral action when none is given (D8).
DEFAULT_INTEGRAL_DECAY = 0.5


def sampling_dict(plant: AugmentedPlant, Kxi: np.ndarray) -> dict[str, Any]:
    """The ``"sampling"`` entry of controller.json for the law (D2)-(D3)."""
    n, m = plant.n, plant.m
    Kxi = np.asarray(Kxi, dtype=float)
    integ = None
    if plant.rows:
        integ = {"K_i": Kxi[:, n + m:].tolist(), "rows": list(plant.rows)}
    return {"rate_hz": 1.0 / plant.T, "delay_samples": 1, "K_u": Kxi[:, n:n + m].tolist(),
            "integral": integ,
            "law": "u[k+1] = K r[k] + K_u u[k] + K_i zeta[k], zeta[k+1] = zeta[k] + T r[k][rows]"}


# ----------------------------------------------------------------------------- design
def design_sampled(model, method: str, spec: DesignSpec | None = None,
                    **options: Any) -> Controller:
    """Sampled-loop ``hinf`` / ``robust`` design (D6) / (D7), certified on the returned law.

    ``spec`` (:class:`~hinfwalk.design.spec.DesignSpec` with a ``sampling`` part) or the
    options by field name: see :func:`hinfwalk.design.design` (``discrete=True``).
    """
    spec = DesignSpec.of(spec, options, sampled=True)
    if method not in ("hinf", "robust"):
        raise InputError(f"design_sampled handles 'hinf' and 'robust', not {method!r}")
    k = spec.bounds.max_gain
    what = f"sampled {method} design at {spec.sampling.rate:g} Hz"

    def at(kk: float) -> Controller:
        return _design_sampled_once(model, method, spec.replace(max_gain=kk))

    try:
        if k is None:
            return _design_sampled_once(model, method, spec)
        return meet_gain_bound(at, k, fill=spec.bounds.gain_fill)
    except (InfeasibleError, SolverError) as exc:  # not "unbounded": no bound causes that
        # which bound makes it fail: the gain bound relaxed alone, then the conditioning
        # bound alone, each verified by a certified design where it becomes feasible
        why = None if k is None else bound_infeasibility(at, k, exc, what=what)
        ok = getattr(why, "design", None)
        if ok is not None and float(np.linalg.norm(ok.K, 2)) <= k:
            # the solve failed at the asked bound, but a relaxed LMI bound gives a law that
            # meets the asked one: that is the answer (the failure was not the bound's)
            info = dataclasses.replace(ok.solver, messages=[
                *ok.solver.messages, f"at the LMI's gain bound {k:.6g}: {str(exc)[:200]}; "
                f"the LMI's bound {why.feasible_at:.6g} gives ||K||_2 = "
                f"{float(np.linalg.norm(ok.K, 2)):.6g} <= {k:.6g}"])
            return dataclasses.replace(ok, solver=info, options={
                **ok.options, "max_gain": float(k), "max_gain_lmi": float(why.feasible_at)})
        c = spec.bounds.max_cond
        if why is None and c is not None:
            def at_cond(cc: float) -> Controller:
                return _design_sampled_once(model, method, spec.replace(max_cond=cc))

            why = bound_infeasibility(at_cond, c, exc, what=what, bound="max_cond",
                                      factor=10.0)
        if why is None and k is not None and c is not None:
            # neither alone: both relaxed by one factor f
            def at_both(f: float) -> Controller:
                return _design_sampled_once(model, method,
                                            spec.replace(max_gain=k * f, max_cond=c * f))

            why = bound_infeasibility(
                at_both, 1.0, exc, what=what, factor=10.0,
                bound="the factor on max_gain and max_cond together",
                options_at=lambda f: {"max_gain": k * f, "max_cond": c * f})
        if why is None:
            raise
        raise why from exc


def _design_sampled_once(model, method: str, spec: DesignSpec) -> Controller:
    """One solve and certificate of the sampled design at ``spec``'s bounds."""
    t0 = time.perf_counter()
    robust = method == "robust"
    if robust and model.uncertainty is None:
        raise InputError("method 'robust' needs the model's uncertainty blocks (M1..N3)")
    spec = dataclasses.replace(spec, robust=robust)
    rate, integral = spec.sampling.rate, spec.sampling.integral
    if integral and spec.bounds.min_decay is None:
        spec = spec.replace(min_decay=DEFAULT_INTEGRAL_DECAY)
    rows = integral_rows(model) if integral else ()
    plant = augmented_plant(model.A_r, model.B, model.A_rho, model.C, rate, rows)
    unc = model.uncertainty if robust else None
    sol = solve_sampled(plant, model.A_r, model.B, model.A_rho, model.C, unc, spec=spec)
    cl, cert = _certify(model, plant, sol, spec, robust, rows)
    if not cert.valid and sol.outcome.status.endswith(", certified"):
        # the native solver's stalled iterate passed the nominal checks but not the whole
        # certificate (the robust realizations): the next solvers of the order decide
        from hinfwalk.design.sampled.solve import SAMPLED_SOLVERS
        from hinfwalk.design.sdp import solver_list

        order = (list(SAMPLED_SOLVERS) if spec.solve.solver is None
                 else solver_list(spec.solve.solver))
        rest = [s for s in order if s != "NATIVE"]
        if rest:
            first = "; ".join(cert.extra["checks_failed"])
            sol = solve_sampled(plant, model.A_r, model.B, model.A_rho, model.C, unc,
                                spec=spec, solvers=rest)
            sol.outcome.messages.insert(0, "NATIVE's stalled iterate failed the certificate ("
                                        + first + ")")
            sol.outcome.tried = ["NATIVE", *sol.outcome.tried]
            cl, cert = _certify(model, plant, sol, spec, robust, rows)
    if not cert.valid:
        raise CertificateError(
            f"sampled {method} design at {rate:g} Hz: the returned law fails its certificate ("
            + "; ".join(cert.extra["checks_failed"])
            + f"; lmi_margin {sol.lmi_margin_scaled:.3e}). Try another solver (CVXOPT), a "
            "conditioning bound (max_cond) or a lower rate"
        )
    n = plant.n
    o = sol.outcome
    info = SolverInfo(name=o.name, status=o.status, solve_time_s=o.solve_time_s,
                      wall_time_s=time.perf_counter() - t0, iterations=o.iterations,
                      n_variables=o.n_variables, tried=o.tried, messages=o.messages)
    options = {"discrete": True, "rate": float(rate), "integral": bool(integral),
               "objective": spec.weights.objective, "margin": spec.solve.margin,
               "tol": spec.solve.tol, **sol.bounds}
    ex = {"P": sol.P, "Y": sol.Y, "eta": sol.eta, "scaling": sol.scaling,
          "objective_value": o.value,
          "lmi": "delta-form BRL (D6)" + (" with Young's relation (D7)" if robust else "")}
    if cert.cond_P > 1e12:
        warnings.warn(f"sampled {method} design: cond(P) = {cert.cond_P:.2e}", stacklevel=3)
    return Controller(method=method, K=sol.Kxi[:, :n].copy(), gamma=sol.gamma,
                      alpha=float(spec.weights.alpha), beta=float(spec.weights.beta),
                      closed_loop=cl, certificate=cert, solver=info,
                      model_name=model.name, options=options, extra=ex,
                      sampling=sampling_dict(plant, sol.Kxi))


def _certify(model, plant: AugmentedPlant, sol, spec: DesignSpec, robust: bool, rows):
    """The certificate of the solved law: bounds, robust realizations, exact loop."""
    from hinfwalk.design import certificate as cert_mod

    max_gain, max_torque = spec.bounds.max_gain, spec.bounds.max_torque
    rtol, robust_samples = spec.certificate.rtol, spec.certificate.robust_samples
    rate = spec.sampling.rate
    n = plant.n
    extra: dict[str, Any] = cert_mod.gain_checks(sol.Kxi, sol.P, max_torque)
    extra["gain_norm_2"] = float(np.linalg.norm(sol.Kxi[:, :n], 2))  # ||K|| of the r part
    extra["gain_norm_fro"] = float(np.linalg.norm(sol.Kxi[:, :n], "fro"))
    extra["law_gain_norm_2"] = float(np.linalg.norm(sol.Kxi, 2))
    failed = cert_mod.bound_failures(
        extra, None if max_gain is None else float(max_gain), max_torque)
    extra["lmi_margin_scaled"] = sol.lmi_margin_scaled
    extra["cond_P_scaled"] = sol.cond_P_scaled
    extra["eta"] = sol.eta
    if sol.eps is not None:
        extra["eps"] = sol.eps
    if robust and robust_samples > 0:
        rs = robust_law_samples(model, sol.Kxi, sol.gamma, rate, rows, n=robust_samples)
        extra["robust_samples"] = rs
        if not rs["all_stable"]:
            failed.append("an uncertain realization (||F_i|| = 1, discretized exactly) is not "
                          "Schur stable")
        elif rs["max_hinf_norm"] > sol.gamma * (1 + rtol):
            failed.append(f"an uncertain realization has norm {rs['max_hinf_norm']:.6g} > gamma")
    extra["checks_failed"] = failed
    return law_certificate(plant, sol.Kxi, sol.gamma, lmi_margin=sol.lmi_margin_scaled,
                           P=sol.P, rtol=rtol, extra=extra)
