"""Periodic DLQR with the stance feet's position errors as states (re-planned footholds).

The periodic plant of :mod:`hinfwalk.design.periodic` treats the static states ``rho``
(the stance feet's position errors) as a disturbance. On a walking robot they are not
exogenous: a landing foot's error comes from the swing leg's error,
``rho_{k+1} = S_r r_k + S_rho rho_k``, and a law on ``xi = [r; u]`` alone leaves that
loop unstable (``certificate.periodic.floquet_radius_with_static_states`` > 1 for go2's
trot). Here ``rho`` joins the state,

    [xi; rho]_{k+1} = [[F_k, E_k], [S_k]] [xi; rho]_k + [G_k; 0] w_k,

with the same cost on ``r`` and ``w`` (nothing on ``rho``: the feet's errors are not
penalized, only the motion they cause), and periodic gains per knot
``w_k = K_k [r; u; rho]``: the law then also corrects where the feet land.

* :func:`periodic_dlqr_feet`: the periodic DLQR, through the period's Riccati map as one
  DARE (the H-infinity game of :mod:`hinfwalk.design.periodic` without a disturbance,
  checked by one exact sweep); :func:`hinfwalk.design.periodic.periodic_dlqr`'s sweeps
  on :func:`foothold_plant` are the slower independent route (they converge with the
  square of the loop's Floquet radius, close to 1 here).
* :func:`periodic_hinf_feet`: the periodic H-infinity game with an unknown perturbation
  of the feet's errors at every knot, ``rho_{k+1} = S [xi; rho]_k + d_k`` (terrain and
  foothold offsets as they arrive), to ``z``; the lifted norm ``d -> z`` is its
  certificate (:func:`hinfwalk.design.periodic.lifted_gain_below_fast`, bisection).
"""

from __future__ import annotations

import numpy as np

from hinfwalk.design import periodic as per
from hinfwalk.design.periodic import PeriodicPlant, closed_loop_maps, monodromy

__all__ = ["foothold_plant", "periodic_dlqr_feet", "periodic_hinf_feet", "feet_lifted_norm",
           "feet_floquet_radius"]


def foothold_plant(plant: PeriodicPlant, *, disturbance: bool = False) -> PeriodicPlant:
    """The plant with the static states in the state (module text); with
    ``disturbance`` the perturbation ``d_k`` of the next knot's feet errors, else none."""
    F, G, E, C, D, S = [], [], [], [], [], []
    for k in range(plant.knots):
        Fk, Gk, Ek, Sk = plant.F[k], plant.G[k], plant.E[k], plant.S[k]
        n1 = Fk.shape[0]
        m0, m1 = Ek.shape[1], Sk.shape[0]
        F.append(np.block([[Fk, Ek], [Sk]]))
        G.append(np.vstack([Gk, np.zeros((m1, Gk.shape[1]))]))
        E.append(np.vstack([np.zeros((n1, m1)), np.eye(m1)]) if disturbance
                 else np.zeros((n1 + m1, 0)))
        C.append(np.hstack([plant.C[k], np.zeros((plant.C[k].shape[0], m0))]))
        D.append(plant.D[k])
        S.append(np.zeros((0, Fk.shape[1] + m0)))
    return PeriodicPlant(F, G, E, C, D, S, plant.nu, plant.rate)


def periodic_dlqr_feet(plant: PeriodicPlant):
    """``(P, K, sweeps)`` of the periodic DLQR on :func:`foothold_plant` (``K_k`` on
    ``[r_k; u_k; rho_k]``), by one DARE of the period's map, checked by one sweep."""
    return per._game_fast(foothold_plant(plant), 1.0)


def feet_lifted_norm(plant: PeriodicPlant, K: list, *, rtol: float = 1e-3) -> tuple:
    """``(norm, lower)``: the lifted H-infinity norm ``d -> z`` of the loop under ``K``
    (bisection on :func:`~hinfwalk.design.periodic.lifted_gain_below_fast`)."""
    ap = foothold_plant(plant, disturbance=True)
    hi = 1.0
    while per.lifted_gain_below_fast(ap, K, hi) is None and hi < 1e12:
        hi *= 2.0
    lo = 0.0 if hi == 1.0 else hi / 2.0
    while hi - lo > rtol * hi:
        mid = 0.5 * (lo + hi)
        if per.lifted_gain_below_fast(ap, K, mid) is not None:
            hi = mid
        else:
            lo = mid
    return hi, lo


def periodic_hinf_feet(plant: PeriodicPlant, *, rtol: float = 1e-3, progress=None):
    """``(gamma, K, P, info)`` of the periodic H-infinity game on the plant with the feet's
    errors as states and their perturbation as the disturbance (module text); the
    bisection starts at 1.5 times the periodic DLQR's norm."""
    _, Kl, _ = periodic_dlqr_feet(plant)
    top, _ = feet_lifted_norm(plant, Kl, rtol=0.1)
    return per.periodic_hinf(foothold_plant(plant, disturbance=True), rtol=rtol,
                             gamma_max=1.5 * top, progress=progress)


def feet_floquet_radius(plant: PeriodicPlant, K: list) -> float:
    """Spectral radius of the monodromy of ``[xi; rho]`` under gains ``K`` on it."""
    mono = monodromy(closed_loop_maps(foothold_plant(plant), K))
    return float(np.max(np.abs(np.linalg.eigvals(mono))))
