"""Measured RMS gains (Sections 2, 5.2) and the BRL bound beside the exact norm
(Section 4.3), and the disturbance-attenuation claim."""

from __future__ import annotations

import math
import time
from typing import Any

from hinfwalk.errors import HinfwalkError
from hinfwalk.experiments.sections.designs import _ok
from hinfwalk.experiments.sections.records import Claim, _f, _get, collector
from hinfwalk.experiments.sections.settings import Settings, Setup
from hinfwalk.simulate.linear import closed_loop_of

__all__ = ["rms_gains", "brl_vs_exact", "disturbance_claims"]


def rms_gains(setup_: Setup, designs: dict, settings: Settings) -> dict[str, Any]:
    """Section 2 / 5.2: measured ``||z||_M / ||w||_M`` beside the H-infinity norm and gamma."""
    from hinfwalk.simulate.rms_study import rms_gain_study

    out: dict[str, Any] = {}
    names = ("proposed", "proposed_conditioned", "proposed_rate", "clqr", "observer")
    for name in names[:1] + names[3:4] if settings.quick else names:
        ctrl = _ok(designs, name)
        if ctrl is None:
            continue
        system = closed_loop_of(ctrl, setup_.model)
        periods = 2 if settings.quick else 4
        # a 5 ms grid: the FOH error of the sines is O((omega h)^2) ~ 1e-4, the square
        # wave's switching error O(h / period) ~ 2e-4 of the RMS norms
        out[name] = rms_gain_study(system, setup_.rho, gamma=ctrl.gamma,
                                   direction=settings.direction, periods=periods,
                                   dt=max(settings.dt, 5e-3))
    return out


def brl_vs_exact(designs: dict, settings: Settings) -> dict[str, Any]:
    """Section 4.3: the BRL bound of each closed loop (K fixed) beside its exact norm."""
    from hinfwalk.analysis.brl import brl_bound

    out: dict[str, Any] = {}
    for name, entry in designs.items():
        ctrl = entry.get("controller")
        if ctrl is None:
            continue
        cl = ctrl.closed_loop
        t0 = time.perf_counter()
        try:
            kw = {} if settings.solver is None else {"solver": settings.solver}
            b = brl_bound(cl.A, cl.B, cl.C, cl.D, **kw)
            out[name] = {"brl_gamma": b.gamma, "exact_norm": b.exact_norm,
                         "design_gamma": float(ctrl.gamma), "status": b.status,
                         "solver": b.solver, "lmi_margin": b.lmi_margin,
                         "ratio_brl_to_exact": (b.gamma / b.exact_norm if b.exact_norm > 0
                                                else math.nan),
                         "time_s": time.perf_counter() - t0}
        except HinfwalkError as exc:
            out[name] = {"error": f"{type(exc).__name__}: {exc}", "exact_norm":
                         float(ctrl.certificate.hinf_norm), "design_gamma": float(ctrl.gamma)}
    return out


def disturbance_claims(results: dict[str, Any]) -> list[Claim]:
    """The disturbance claim (Figs. 5-8) from the measured RMS gains."""
    out: list[Claim] = []
    add = collector(out)

    r0n = _get(results, "model", "r0_norm")
    parts, oks = [], []
    for var in ("proposed", "proposed_conditioned", "proposed_rate"):
        rg = _get(results, "rms_gain", var, default=[]) or []
        if not rg:
            continue
        d_only = [r for r in rg if r["input"] == "d"]
        below = all(r["below_bound"] for r in rg)
        attenuated = all(r["gain"] < 1 for r in d_only)
        dominated = all(r0n is not None and r["rms_z"] < r0n for r in d_only)
        oks.append(below and attenuated and dominated)
        parts.append(f"{var}: RMS gain of d alone "
                     + ", ".join(f"{r['disturbance']} {_f(r['gain'])}" for r in d_only)
                     + f" (<= ||G||inf = {_f(rg[0]['hinf_norm'])}: {'yes' if below else 'NO'}); "
                     "RMS error caused by d "
                     + ", ".join(f"{_f(r['rms_z'])}" for r in d_only)
                     + f" vs ||r(0)|| = {_f(r0n)}")
    if oks:
        ok = bool(oks[0])
        why = ("for problem (14) the disturbances come out attenuated (RMS gain < 1, under the "
               "H-inf norm) and the error they cause is smaller than the initial error"
               if ok else "for problem (14) a disturbance is not attenuated (RMS gain >= 1) or "
               "causes an error larger than the initial one")
        if len(oks) > 1 and not all(oks):
            why += "; not so for every variant (see the RMS-gain table)"
        ours = "; ".join(parts)
    else:
        ok, why, ours = None, "the proposed design is missing", "n/a"
    add("disturbances", "disturbances d(t) = 0.1 sin t + 0.1 sin 2t and 0.1 sign(sin(sin 0.2t)) "
        "on top of rho are attenuated; the error is dominated by the initial transient",
        "Figs. 5-8: attenuated", ours, ok, why)

    return out
