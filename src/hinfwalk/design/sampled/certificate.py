"""The certificate of a sampled law on the exactly discretized loop.

The mirror of :mod:`hinfwalk.design.continuous.certificate`; both end in the checks of
:mod:`hinfwalk.design.certificate`.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from hinfwalk.design.sampled.plant import (
    AugmentedPlant,
    augmented_plant,
    exact_realization,
    law_closed_loop,
)
from hinfwalk.design.types import Certificate, StateSpace
from hinfwalk.lti.sampled import discrete_hinf_norm, discrete_hinf_norm_batch, spectral_radius

__all__ = [
    "law_certificate",
    "robust_law_samples",
]

# ----------------------------------------------------------------------------- certificate
def _spectral_radius(A: np.ndarray) -> float:
    return spectral_radius(A)


def _dnorm(cl: StateSpace) -> float:
    return float(discrete_hinf_norm(cl.A, cl.B, cl.C, cl.D))


def _draw_F(rng, k: int, l: int, i: int, kappa: float = 1.0) -> np.ndarray:
    F = rng.normal(size=(k, 1)) @ rng.normal(size=(1, l)) if i % 2 == 0 else rng.normal(size=(k, l))
    nF = np.linalg.norm(F, 2)
    return kappa * F / nF if nF > 0 else F


def robust_law_samples(model, Kxi, gamma: float, rate: float, rows=(), *, n: int = 16,
                            seed: int = 0, kappa: float = 1.0) -> dict[str, Any]:
    """Realizations ``||F_i|| = kappa`` of (10), each discretized exactly at ``rate``:
    Schur stability and exact discrete norms of the sampled loop under ``Kxi``.

    Each realization is sampled by its own ZOH; the spectral radii come from one batched
    eigenvalue call and the norms from one
    :func:`hinfwalk.lti.sampled.discrete_hinf_norm_batch` call on the stack of loops
    (``inf`` where a loop is not Schur stable).
    """
    rng = np.random.default_rng(seed)
    unc = model.uncertainty
    loops = []
    for i in range(n):
        F1 = _draw_F(rng, unc.M1.shape[1], unc.N1.shape[0], i, kappa)
        F2 = _draw_F(rng, unc.M2.shape[1], unc.N2.shape[0], i, kappa)
        F3 = _draw_F(rng, unc.M3.shape[1], unc.N3.shape[0], i, kappa)
        Ai, Bi, Ri = exact_realization(model.A_r, model.B, model.A_rho, unc, F1, F2, F3)
        loops.append(law_closed_loop(augmented_plant(Ai, Bi, Ri, model.C, rate, rows), Kxi))
    A = np.stack([cl.A for cl in loops])
    radii = np.abs(np.linalg.eigvals(A)).max(axis=1)
    norms = np.full(n, math.inf)
    ok = np.flatnonzero(radii < 1.0)
    if ok.size:
        norms[ok] = discrete_hinf_norm_batch(A[ok], np.stack([loops[i].B for i in ok]),
                                             np.stack([loops[i].C for i in ok]),
                                             np.stack([loops[i].D for i in ok]))[0]
    return {"n": n, "kappa": kappa, "all_stable": bool(radii.max() < 1),
            "max_spectral_radius": float(radii.max()), "max_hinf_norm": float(norms.max()),
            "min_hinf_norm": float(norms.min()), "discretized": "exactly (ZOH of each realization)"}


def law_certificate(plant: AugmentedPlant, Kxi, gamma: float, *, lmi_margin: float = math.nan,
                         P=None, rtol: float = 1e-5, extra: dict | None = None
                         ) -> tuple[StateSpace, Certificate]:
    """Certificate of a sampled law on the exactly discretized loop.

    ``max_real_eig`` is ``ln(spectral radius) / T`` (the real part of the equivalent
    continuous eigenvalue: ``< 0`` iff the loop is Schur stable), ``hinf_norm`` the exact
    discrete H-infinity norm rho -> z, ``lmi_margin`` the largest eigenvalue of (D6)/(D7)
    at the returned variables in scaled coordinates. ``extra["discrete"]`` holds
    ``spectral_radius``, ``hinf_norm`` and ``lmi_margin``.
    """
    cl = law_closed_loop(plant, Kxi)
    rad = _spectral_radius(cl.A)
    stable = rad < 1.0
    norm = _dnorm(cl) if stable else math.inf
    ex = dict(extra or {})
    failed = list(ex.get("checks_failed", []))
    if not stable:
        failed.append(f"sampled loop not Schur stable (spectral radius {rad:.6g} >= 1)")
    elif not norm <= gamma * (1 + rtol):
        failed.append(f"exact discrete H-infinity norm {norm:.6g} exceeds gamma = {gamma:.6g}")
    ex["checks_failed"] = failed
    ex["rtol"] = rtol
    ex["discrete"] = {"spectral_radius": rad, "hinf_norm": norm, "lmi_margin": lmi_margin,
                      "rate_hz": 1.0 / plant.T, "delay_samples": 1}
    mre = math.log(rad) / plant.T if rad > 0 else -math.inf
    condP = float(np.linalg.cond(P)) if P is not None else math.nan
    return cl, Certificate(max_real_eig=mre, hinf_norm=norm, lmi_margin=lmi_margin, cond_P=condP,
                           gamma=float(gamma), valid=not failed, extra=ex)
