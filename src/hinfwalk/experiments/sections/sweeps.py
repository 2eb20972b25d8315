"""Figs. 11-12: the alpha sweeps for each beta, the gain / torque front, and the
alpha-slider claims."""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np

from hinfwalk.experiments.sections.designs import _ok
from hinfwalk.experiments.sections.records import Claim, _f, _get, _monotone, collector
from hinfwalk.experiments.sections.settings import Settings, Setup, _solver_kw

__all__ = ["alpha_sweeps", "pareto", "alpha_claims"]


def alpha_sweeps(setup_: Setup, settings: Settings,
                 progress: Callable[[str], None] | None = None) -> list[dict[str, Any]]:
    """Figs. 11-12: ``||K||_F`` and ``gamma`` against ``alpha`` for each ``beta``."""
    from hinfwalk.analysis.sweeps import alpha_sweep

    dist: dict[str, Any] = {}
    if settings.workers or settings.scheduler:
        from hinfwalk.analysis.chunked import alpha_sweep_distributed as alpha_sweep  # same

        dist = {"workers": settings.workers, "scheduler": settings.scheduler}
    else:
        dist = {"progress": progress}
    out = []
    for b in settings.betas:
        sw = alpha_sweep(setup_.model, settings.alphas, b, method="hinf", rho=setup_.rho,
                         **dist, **_solver_kw(settings))
        sw["options"] = "library defaults of method 'hinf' (cond(P) <= 1e3)"
        out.append(sw)
    return out


def _alpha_shift(sweeps: list[dict]) -> float:
    """Median ratio alpha(beta_2) / alpha(beta_1) giving the same gamma (log interpolation)."""
    if len(sweeps) < 2:
        return math.nan
    s1, s2 = sweeps[0], sweeps[1]

    def pts(s):
        return [(math.log(a), g) for a, g, o in zip(s["alpha"], s["gamma"], s["ok"], strict=True)
                if o and g is not None and math.isfinite(g) and g > 0]

    p1, p2 = pts(s1), pts(s2)
    if len(p1) < 2 or not p2:
        return math.nan
    la1 = np.array([p[0] for p in p1])
    g1 = np.log(np.array([p[1] for p in p1]))
    order = np.argsort(g1)
    ratios = []
    for la2, g in p2:
        lg = math.log(g)
        if g1.min() <= lg <= g1.max():
            ratios.append(math.exp(la2 - float(np.interp(lg, g1[order], la1[order]))))
    return float(np.median(ratios)) if ratios else math.nan


def pareto(setup_: Setup, designs: dict, settings: Settings) -> dict[str, Any]:
    """Gamma, exact norm and steady-state error against ``max_gain`` / ``max_torque``.

    The gain bounds are ``settings.pareto_gain_factors`` times ``||K||_2`` of the
    library-default design (``proposed_conditioned``; factors above 1 leave the bound
    inactive and show the unbounded end of the front).
    """
    from hinfwalk.design.api import pareto_sweep

    ref = _ok(designs, "proposed_conditioned") or _ok(designs, "proposed")
    k_ref = float(np.linalg.norm(ref.K, 2)) if ref is not None else 1e3
    gains = [float(f * k_ref) for f in settings.pareto_gain_factors]
    rows = pareto_sweep(setup_.model, "hinf", max_gains=gains,
                        max_torques=list(settings.pareto_torques), rho=setup_.rho,
                        **_solver_kw(settings))
    for r in rows:
        if "K" in r:
            r["K"] = np.asarray(r["K"]).tolist()
    return {"method": "hinf", "reference_gain_2": k_ref, "rows": rows}


def alpha_claims(results: dict[str, Any]) -> list[Claim]:
    """The claims of Figs. 11-12: alpha as a slider, and the recommendation to fix beta =
    0.001.
    """
    out: list[Claim] = []
    add = collector(out)

    sw = _get(results, "alpha_sweeps", default=[]) or []
    if sw:
        parts, oks = [], []
        for s in sw:
            okm = [k for k, o in zip(s["gain_fro"], s["ok"], strict=True) if o]
            gm = [g for g, o in zip(s["gamma"], s["ok"], strict=True) if o]
            inc = _monotone(okm, True)
            dec = _monotone(gm, False)
            oks.append(inc and dec)
            parts.append(f"beta {s['beta']:g}: ||K||_F {_f(min(okm) if okm else math.nan)}.."
                         f"{_f(max(okm) if okm else math.nan)} "
                         f"({'increasing' if inc else 'not monotone'}), gamma "
                         f"{_f(max(gm) if gm else math.nan)}..{_f(min(gm) if gm else math.nan)} "
                         f"({'decreasing' if dec else 'not monotone'}), "
                         f"{sum(s['ok'])}/{len(s['ok'])} designs ok")
        ok = bool(all(oks))
        why = ("alpha trades gamma against ||K|| for both beta" if ok else
               "along the alpha grid ||K||_F or gamma is not monotone, or designs failed")
        shift = _alpha_shift(sw)
        if math.isfinite(shift) and len(sw) > 1:
            why += (f"; beta = {sw[1]['beta']:g} reaches the same gamma as beta = "
                    f"{sw[0]['beta']:g} at {_f(shift)}x the alpha (beta / beta = "
                    f"{_f(sw[1]['beta'] / sw[0]['beta'])}): beta rescales the slider")
        add("alpha", "alpha is a slider between attenuation and gain; beta its sensitivity",
            "Figs. 11-12 (beta = 0.001, 0.01)", "; ".join(parts), ok, why)
        s0 = sw[0]
        gm = [g for g, o in zip(s0["gamma"], s0["ok"], strict=True) if o]
        ok = bool(_monotone(gm, False) and len(gm) >= 2 and max(gm) / max(min(gm), 1e-300) > 2)
        add("recommendation", "fix beta = 0.001 and choose alpha for the wanted gamma",
            "beta = 0.001", f"at beta = {s0['beta']:g} gamma spans {_f(min(gm) if gm else None)}"
            f"..{_f(max(gm) if gm else None)} over alpha in [{_f(min(s0['alpha']))}, "
            f"{_f(max(s0['alpha']))}]", ok,
            "gamma decreases monotonically with alpha over a wide range, so alpha selects gamma"
            if ok else "gamma does not span a usable range monotonically at beta = 0.001")
    else:
        add("alpha", "alpha is a slider between attenuation and gain; beta its sensitivity",
            "Figs. 11-12", "n/a", None, "not run")
        add("recommendation", "fix beta = 0.001 and choose alpha for the wanted gamma",
            "beta = 0.001", "n/a", None, "not run")

    return out
