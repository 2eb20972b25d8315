"""The certificate of a continuous design: bounds, nominal loop, uncertain realizations.

The mirror of :mod:`hinfwalk.design.sampled.certificate`; both end in the checks of
:mod:`hinfwalk.design.certificate`.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from hinfwalk.design import certificate as cert_mod
from hinfwalk.design.continuous.solve import BrlSolution
from hinfwalk.design.types import StateSpace

__all__ = [
    "certify_brl",
]

def certify_brl(sol: BrlSolution, A_r, B, A_rho, C, unc=None, *, robust: bool,
                rtol: float = cert_mod.DEFAULT_RTOL, robust_samples: int = 16,
                max_torque=None) -> tuple[StateSpace, Any]:
    """Closed loop and certificate of a :class:`BrlSolution` (checks bounds too)."""
    Acl = A_r + B @ sol.K
    cl = StateSpace(Acl, np.array(A_rho, dtype=float), np.array(C, dtype=float),
                    np.zeros((C.shape[0], A_rho.shape[1])))
    extra: dict[str, Any] = cert_mod.gain_checks(sol.K, sol.P, max_torque)
    btol = 1e-6  # the SDP used the bounds tightened by BOUND_SAFETY = 1e-5
    failed = cert_mod.bound_failures(extra, sol.bounds.get("max_gain"), max_torque, btol)
    if "max_cond" in sol.bounds:
        # a numerical guard, not a property of the gain: reported, not a failed check
        extra["max_cond_met"] = bool(np.linalg.cond(sol.P) <= sol.bounds["max_cond"] * 1.001)
    extra["max_abs_pole"] = float(np.max(np.abs(np.linalg.eigvals(Acl))))
    if "max_pole" in sol.bounds and extra["max_abs_pole"] > sol.bounds["max_pole"] * (1 + btol):
        failed.append(f"a closed-loop pole has |lambda| = {extra['max_abs_pole']:.6g} > max_pole")
    extra["eta"] = sol.eta
    extra["lmi_margin_scaled"] = float(np.max(np.linalg.eigvalsh(
        (sol.lmi_value_scaled + sol.lmi_value_scaled.T) / 2)))
    extra["cond_P_scaled"] = sol.cond_P_scaled
    # informative: the LMI holds at the returned variables (scaled coordinates, where the
    # data have unit norm); validity is decided on the exact norm and stability
    extra["lmi_satisfied"] = bool(extra["lmi_margin_scaled"] < 0)
    if sol.eps is not None:
        extra["eps"] = list(sol.eps)
    # the nominal loop's stability and exact norm, once (certify() below reuses the norm)
    mre0 = cert_mod.max_real_eig(Acl)
    hn0 = cert_mod.hinf_norm(Acl, cl.B, cl.C, cl.D) if mre0 < 0 else math.inf
    if robust and unc is not None and robust_samples > 0 and mre0 < 0:
        rs = cert_mod.robust_samples(A_r, B, A_rho, C, unc, sol.K, sol.gamma, n=robust_samples)
        extra["robust_samples"] = rs
        if not rs["all_stable"]:
            failed.append("an uncertain realization (||F_i|| = 1) is unstable")
        elif rs["max_hinf_norm"] > sol.gamma * (1 + rtol):
            failed.append(f"an uncertain realization has norm {rs['max_hinf_norm']:.6g} > gamma")
    extra["checks_failed"] = failed  # certify() appends its own (stability, norm)
    cert = cert_mod.certify(cl, sol.gamma, lmi_value=sol.lmi_value, P=sol.P, rtol=rtol,
                            extra=extra, norm=hn0)
    return cl, cert
