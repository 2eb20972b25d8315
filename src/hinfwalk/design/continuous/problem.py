"""The continuous design's LMIs (13), (15) and problems (14) / (21), stated once as data.

The mirror of :mod:`hinfwalk.design.sampled.problem`. :mod:`hinfwalk.design.lmi`
evaluates the same statements with numbers or CVXPY expressions.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from hinfwalk.design.problem import BOUND_SAFETY, Lmi, Problem, torque_bound_specs
from hinfwalk.design.scaling import Scaling
from hinfwalk.design.spec import DesignSpec
from hinfwalk.errors import InputError

__all__ = [
    "BRL_START_SCALE",
    "brl_problem",
    "lmi13_spec",
    "lmi15_spec",
]

def lmi13_spec(A_r, B, A_rho, C, *, margin: float = 0.0) -> Lmi:
    """The Bounded-Real-Lemma LMI (13) in ``P``, ``U``, ``gamma`` (``< 0``).

    ``[[He(A_r P + B U), A_rho, (C P)^T], [A_rho^T, -gamma I, 0], [C P, 0, -gamma I]]``.
    """
    n, s, p = A_r.shape[0], A_rho.shape[1], C.shape[0]
    lm = Lmi("LMI (13)", [n, s, p], "<<", margin, "brl")
    lm.mat(0, 0, "P", A_r, np.eye(n), he=True)  # He(A_r P)       (13)
    lm.mat(0, 0, "U", B, np.eye(n), he=True)  # He(B U)
    lm.const(0, 1, A_rho)  # A_rho
    lm.mat(2, 0, "P", C, np.eye(n))  # C P
    lm.scalar(1, 1, "gamma", -np.eye(s))  # -gamma I
    lm.scalar(2, 2, "gamma", -np.eye(p))  # -gamma I
    return lm


def lmi15_spec(A_r, B, A_rho, C, unc, *, margin: float = 0.0) -> Lmi:
    """Theorem 1's LMI (15) in ``P``, ``U``, ``gamma``, ``eps1..eps3`` (``< 0``).

    Blocks ``r, rho, z, N1 P, N2 U, N3`` of sizes ``n, s, p, k1, k2, k3``; the (1, 1)
    block is ``Pi = He(A_r P + B U) + sum eps_i M_i M_i^T``.
    """
    n, s, p = A_r.shape[0], A_rho.shape[1], C.shape[0]
    M1, N1, M2, N2, M3, N3 = unc.M1, unc.N1, unc.M2, unc.N2, unc.M3, unc.N3
    k1, k2, k3 = N1.shape[0], N2.shape[0], N3.shape[0]
    lm = Lmi("LMI (15)", [n, s, p, k1, k2, k3], "<<", margin, "brl")
    lm.mat(0, 0, "P", A_r, np.eye(n), he=True)  # Pi: He(A_r P + B U)   (15)
    lm.mat(0, 0, "U", B, np.eye(n), he=True)
    lm.scalar(0, 0, "eps1", M1 @ M1.T)  # + eps_i M_i M_i^T
    lm.scalar(0, 0, "eps2", M2 @ M2.T)
    lm.scalar(0, 0, "eps3", M3 @ M3.T)
    lm.const(0, 1, A_rho)  # A_rho
    lm.mat(2, 0, "P", C, np.eye(n))  # C P
    lm.mat(3, 0, "P", N1, np.eye(n))  # N1 P
    lm.mat(4, 0, "U", N2, np.eye(n))  # N2 U
    lm.const(5, 1, N3)  # N3
    lm.scalar(1, 1, "gamma", -np.eye(s))  # -gamma I
    lm.scalar(2, 2, "gamma", -np.eye(p))
    lm.scalar(3, 3, "eps1", -np.eye(k1))  # -eps_i I
    lm.scalar(4, 4, "eps2", -np.eye(k2))
    lm.scalar(5, 5, "eps3", -np.eye(k3))
    return lm




#: Cold-start multiplier scale of problems (14) / (21) (:attr:`Problem.start_scale`): in
#: the normalized units of :class:`~hinfwalk.design.scaling.Scaling` their optimal LMI
#: multipliers are large, and a start at that scale saves iterations. The sampled-loop
#: and observer problems start at 1, where this scale did not help (the iteration counts
#: are in ``docs/solver.md``, "Cold-start scale").
BRL_START_SCALE = 100.0


def brl_problem(
    As, Bs, Rs, Cs, us, sc: Scaling, *, spec: DesignSpec | None = None, **options: Any,
) -> Problem:
    """Problem (14) (or (21) with ``robust``) with the optional bounds, in scaled data.

    The data ``As .. us`` are those of ``sc.scale_data``; the variables are the scaled
    ``P~, U~, gamma~, eta~ (= eta / kappa), eps~`` of :class:`Scaling`, and each bound
    is stated on the original ``P = kappa T P~ T``, ``U = kappa S U~ T`` (the derivation
    of each bound is in ``docs/design.md``, B1-B5). The options are ``spec``
    (:class:`~hinfwalk.design.spec.DesignSpec`) or keywords by field name (``robust``,
    ``alpha``, ``beta``, ``objective``, the bounds, ``margin``).
    """
    spec = DesignSpec.of(spec, options)
    robust, bd = spec.robust, spec.bounds
    alpha, beta, objective = spec.weights.alpha, spec.weights.beta, spec.weights.objective
    margin = spec.solve.margin
    max_gain, max_torque, max_cond, p_max = bd.max_gain, bd.max_torque, bd.max_cond, bd.p_max
    ellipsoid_points, max_pole, eta_min = bd.ellipsoid_points, bd.max_pole, bd.eta_min
    n = As.shape[0]
    m = Bs.shape[1]
    kap = sc.kappa
    T, S = np.asarray(sc.T, float), np.asarray(sc.S, float)
    Tm, Sm = np.diag(T), np.diag(S)
    name = ("problem (21) (robust H-infinity, LMI (15))" if robust
            else "problem (14) (H-infinity, LMI (13))")
    pb = Problem(name, start_scale=BRL_START_SCALE)
    pb.var("P", (n, n), "symmetric")
    pb.var("U", (m, n), "full")
    pb.var("gamma")
    pb.var("eta")
    if robust:
        for i in (1, 2, 3):
            pb.var(f"eps{i}")
        pb.add(lmi15_spec(As, Bs, Rs, Cs, us, margin=margin))  # (15) < 0
    else:
        pb.add(lmi13_spec(As, Bs, Rs, Cs, margin=margin))  # (13) < 0
    # P > eta I  (P = kappa T P~ T, eta = kappa eta~):  P~ - eta~ T^-2 >= 0
    pb.add(Lmi("P > eta I", [n], ">>", 0.0, "brl")
           .mat(0, 0, "P", 0.5 * np.eye(n), np.eye(n), he=True)
           .scalar(0, 0, "eta", -np.diag(1.0 / T**2)))
    pb.scalar_ge({"eta": 1.0}, max(margin, eta_min), name="eta > 0")
    pb.scalar_ge({"gamma": 1.0}, margin, name="gamma > 0")
    if robust:
        for i in (1, 2, 3):
            pb.scalar_ge({f"eps{i}": 1.0}, margin, name=f"eps{i} > 0")
    if max_gain is not None:
        # ||U||_2 <= k eta and P >= eta I  =>  ||K||_2 <= k           (docs/design.md, B1)
        # (slack g: the LMI keeps O(1) data and the bound is one linear row, which stays
        # well conditioned when the bound is huge and inactive)
        pb.var("gain_slack")
        pb.add(Lmi("||U|| <= g", [m, n], ">>", 0.0, "max_gain")
               .scalar(0, 0, "gain_slack", np.eye(m))
               .scalar(1, 1, "gain_slack", np.eye(n))
               .mat(0, 1, "U", Sm, Tm))  # [[g I, S U~ T], [., g I]] >= 0
        pb.scalar_ge({"eta": float(max_gain) * (1 - BOUND_SAFETY), "gain_slack": -1.0}, 0.0,
                     name="g <= max_gain eta", group="max_gain")
    if max_torque is not None:
        ut = np.broadcast_to(np.asarray(max_torque, dtype=float), (m,)) * (1 - BOUND_SAFETY)
        # [[u_i^2, U_i], [U_i^T, P]] >= 0, congruence diag(1, T^-1) and / kappa      (B2)
        for lm in torque_bound_specs(Sm * math.sqrt(kap), ut, n):  # (S U~)_i sqrt(kappa) / u_i
            pb.add(lm)
    if max_cond is not None:
        # eta I <= P <= max_cond eta I  =>  cond(P) <= max_cond            (B3)
        pb.add(Lmi("P <= max_cond eta I", [n], ">>", 0.0, "max_cond")
               .scalar(0, 0, "eta", float(max_cond) * (1 - BOUND_SAFETY) * np.eye(n))
               .mat(0, 0, "P", -0.5 * Tm, Tm, he=True))
    if p_max is not None:
        pb.add(Lmi("P <= p_max I", [n], ">>", 0.0, "p_max")
               .const(0, 0, (float(p_max) / kap) * np.eye(n))
               .mat(0, 0, "P", -0.5 * Tm, Tm, he=True))
    if ellipsoid_points is not None:
        pts = np.atleast_2d(np.asarray(ellipsoid_points, dtype=float))
        for k, r0 in enumerate(pts):
            rt = (r0 / T).reshape(-1, 1)
            # r0^T P^-1 r0 <= 1: [[kappa, rt^T], [rt, P~]] >= 0                 (B4)
            pb.add(Lmi(f"ellipsoid point {k}", [1, n], ">>", 0.0, "ellipsoid_points")
                   .const(0, 0, [[kap]]).const(1, 0, rt)
                   .mat(1, 1, "P", 0.5 * np.eye(n), np.eye(n), he=True))
    if max_pole is not None:
        # disk region |lambda| <= w: [[-w P, A P + B U], [., -w P]] < 0          (B5)
        w = float(max_pole) * (1 - BOUND_SAFETY) * sc.tau
        pb.add(Lmi("pole disk", [n, n], "<<", margin, "max_pole")
               .mat(0, 0, "P", -0.5 * w * np.eye(n), np.eye(n), he=True)
               .mat(1, 1, "P", -0.5 * w * np.eye(n), np.eye(n), he=True)
               .mat(0, 1, "P", As, np.eye(n))
               .mat(0, 1, "U", Bs, np.eye(n)))
    if objective == "paper":
        # alpha gamma + beta tr(U^T U) - eta in the original coordinates         (14)
        pb.linear = {"gamma": alpha * sc.c / sc.a, "eta": -kap}
        if beta:
            pb.quadratic = [("U", float(beta) * kap**2, Sm, Tm)]
    elif objective == "gamma":
        pb.linear = {"gamma": 1.0}
    else:  # pragma: no cover - Weights admits no other objective
        raise InputError(f"objective must be 'paper' or 'gamma', got {objective!r}")
    return pb
