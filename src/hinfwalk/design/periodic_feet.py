"""Periodic DLQR with the stance feet's position errors as states (re-planned footholds).

The periodic plant of :mod:`hinfwalk.design.periodic` treats the static states ``rho``
(the stance feet's position errors) as a disturbance. On a walking robot they are not
exogenous: a landing foot's error comes from the swing leg's error,
``rho_{k+1} = S_r r_k + S_rho rho_k``, and a law on ``xi = [r; u]`` alone leaves that
loop unstable (``certificate.periodic.floquet_radius_with_static_states`` > 1 for go2's
trot). Here ``rho`` joins the state,

    [xi; rho]_{k+1} = [[F_k, E_k], [S_k]] [xi; rho]_k + [G_k; 0] w_k,

with the same cost on ``r`` and ``w`` (nothing on ``rho``: the feet's errors are not
penalized, only the motion they cause), and the periodic DLQR of
:func:`hinfwalk.design.periodic.periodic_dlqr` gives per knot ``w_k = K_k [r; u; rho]``:
the law then also corrects where the feet land. The stance feet's errors are marginal
modes (multiplier 1: a whole-robot translation changes nothing), so the sweeps converge
slowly; ``docs/walking.md``, section *Re-planned footholds*, gives the cost.
"""

from __future__ import annotations

import numpy as np

from hinfwalk.design.periodic import PeriodicPlant, closed_loop_maps, monodromy, periodic_dlqr

__all__ = ["foothold_plant", "periodic_dlqr_feet", "feet_floquet_radius"]


def foothold_plant(plant: PeriodicPlant) -> PeriodicPlant:
    """The plant with the static states in the state (module text); no disturbance."""
    F, G, E, C, D, S = [], [], [], [], [], []
    for k in range(plant.knots):
        Fk, Gk, Ek, Sk = plant.F[k], plant.G[k], plant.E[k], plant.S[k]
        n1 = Fk.shape[0]
        m0, m1 = Ek.shape[1], Sk.shape[0]
        F.append(np.block([[Fk, Ek], [Sk]]))
        G.append(np.vstack([Gk, np.zeros((m1, Gk.shape[1]))]))
        E.append(np.zeros((n1 + m1, 0)))
        C.append(np.hstack([plant.C[k], np.zeros((plant.C[k].shape[0], m0))]))
        D.append(plant.D[k])
        S.append(np.zeros((0, Fk.shape[1] + m0)))
    return PeriodicPlant(F, G, E, C, D, S, plant.nu, plant.rate)


def periodic_dlqr_feet(plant: PeriodicPlant, *, tol: float = 1e-8, max_sweeps: int = 5000):
    """``(P, K, sweeps)`` of the periodic DLQR on :func:`foothold_plant` (``K_k`` on
    ``[r_k; u_k; rho_k]``)."""
    return periodic_dlqr(foothold_plant(plant), tol=tol, max_sweeps=max_sweeps)


def feet_floquet_radius(plant: PeriodicPlant, K: list) -> float:
    """Spectral radius of the monodromy of ``[xi; rho]`` under gains ``K`` on it."""
    mono = monodromy(closed_loop_maps(foothold_plant(plant), K))
    return float(np.max(np.abs(np.linalg.eigvals(mono))))
