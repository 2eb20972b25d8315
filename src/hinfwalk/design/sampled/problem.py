"""The sampled design's LMIs (D6), (D7), (D8) and the gain bound, stated once as data, and the
sampled-loop SDP (:func:`sampled_problem`) in scaled coordinates.

The mirror of :mod:`hinfwalk.design.continuous.problem` ((13), (15), problems (14) /
(21)). The numeric builders (:func:`lmi_delta`, ...) evaluate the same statements with
numbers or CVXPY expressions.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from typing import Any

import numpy as np
import scipy.linalg

from hinfwalk.design.problem import BOUND_SAFETY, Lmi, Problem, torque_bound_specs
from hinfwalk.design.sampled.plant import (
    AugmentedPlant,
    DeltaChannel,
    delta_uncertainty,
)
from hinfwalk.design.scaling import Scaling
from hinfwalk.design.spec import DesignSpec
from hinfwalk.errors import InputError

__all__ = [
    "ETA_MAX_SCALED",
    "REFERENCE_EPS",
    "gain_bound_delta_specs",
    "gain_bound_lmis_delta",
    "lmi_decay",
    "lmi_decay_spec",
    "lmi_delta",
    "lmi_delta_robust",
    "lmi_delta_robust_spec",
    "lmi_delta_spec",
    "reference_balance",
    "sampled_problem",
    "scaled_data",
]

#: The floor of the reference Riccati weight on every coordinate of ``xi``, relative to
#: the largest weight (:func:`reference_balance`; docs/sampled.md, "Coordinates").
REFERENCE_EPS = 1e-4
#: The cap on the ``-eta`` reward in the scaled coordinates, ``eta~ <= ETA_MAX_SCALED``:
#: it makes the objective bounded below by ``-kappa ETA_MAX_SCALED`` (docs/sampled.md,
#: "A bounded objective", where the designs' optima ``eta~`` are given).
ETA_MAX_SCALED = 1e3
#: The native solver's centrality correctors per iteration on the sampled-loop problems
#: (:attr:`~hinfwalk.design.problem.Problem.correctors`): they lengthen its short steps
#: and about halve its iterations here (docs/solver.md, "Centrality correctors on small
#: problems").
SAMPLED_CORRECTORS = 2
#: The factor on the native solver's centering parameter on the sampled-loop problems
#: (:attr:`~hinfwalk.design.problem.Problem.centering`): with the correctors keeping the
#: steps long, a target 5x lower than Mehrotra's ``(1 - alpha_a)^3`` takes 1-3
#: iterations fewer on each of the flat quadruped's four designs and go2 / g1 (factors
#: 0.2-0.4 measured; docs/solver.md, "Why the sampled-loop problems take 17–28
#: iterations").
SAMPLED_CENTERING = 0.2

# ----------------------------------------------------------------------------- LMIs
# Each LMI is stated once, as data (:class:`hinfwalk.design.problem.Lmi`), by the
# ``*_spec`` functions; :func:`sampled_problem` assembles them into the SDP that both
# backends solve, and the numeric builders below evaluate the same description.
def lmi_delta_spec(Ad, Bd, Ed, C, T: float, *, margin: float = 0.0) -> Lmi:
    """The delta-form Bounded-Real LMI (D6) in ``P``, ``Y``, ``gamma`` (``< margin``).

    Blocks ``[nx, nx, s, p]``; see :func:`lmi_delta`.
    """
    nx, s, p = Ed.shape[0], Ed.shape[1], C.shape[0]
    rt = math.sqrt(T)
    I = np.eye(nx)
    lm = Lmi("LMI (D6)", [nx, nx, s, p], "<<", margin, "brl")
    lm.mat(0, 0, "P", Ad, I, he=True).mat(0, 0, "Y", Bd, I, he=True)  # He(X), X = Ad P + Bd Y
    lm.mat(0, 1, "P", rt * Ad, I).mat(0, 1, "Y", rt * Bd, I)  # sqrt(T) X
    lm.const(0, 2, Ed)  # Ed
    lm.mat(3, 0, "P", C, I)  # C P  (and P C^T)
    lm.mat(1, 1, "P", -0.5 * I, I, he=True)  # -P
    lm.mat(3, 1, "P", rt * C, I)  # sqrt(T) C P
    lm.scalar(2, 2, "gamma", -np.eye(s))  # -gamma I
    lm.scalar(3, 3, "gamma", -np.eye(p))
    return lm


def lmi_delta_robust_spec(Ad, Bd, Ed, C, T: float, channels: Sequence[DeltaChannel], *,
                          margin: float = 0.0) -> Lmi:
    """Theorem 1's Young relaxation of (D6): LMI (D7) in ``P, Y, gamma, eps1..epsk``.

    Blocks ``[nx, nx, s, p, k_1, ..., k_k]``; see :func:`lmi_delta_robust`.
    """
    nx = Ed.shape[0]
    rt = math.sqrt(T)
    I = np.eye(nx)
    base = lmi_delta_spec(Ad, Bd, Ed, C, T, margin=margin)
    ks = [ch.Hx.shape[0] for ch in channels]
    lm = Lmi("LMI (D7)", list(base.sizes) + ks, "<<", margin, "brl", list(base.terms))
    for i, ch in enumerate(channels):
        e, r = f"eps{i + 1}", 4 + i
        lm.scalar(0, 0, e, ch.Em @ ch.Em.T)  # + eps_i e_i e_i^T
        if np.any(ch.Hx):  # g_i = [Hx_i P, sqrt(T) Hx_i P, Hw_i, 0]
            lm.mat(r, 0, "P", ch.Hx, I).mat(r, 1, "P", rt * ch.Hx, I)
        if np.any(ch.Hw):
            lm.const(r, 2, ch.Hw)
        lm.scalar(r, r, e, -np.eye(ks[i]))  # -eps_i I
    return lm


def lmi_decay_spec(Ad, Bd, T: float, sigma: float) -> Lmi:
    """The decay-rate LMI (D8) in ``P``, ``Y`` (``<= 0``); see :func:`lmi_decay`."""
    nx = Ad.shape[0]
    rt = math.sqrt(T)
    I = np.eye(nx)
    w = 2.0 * sigma - sigma**2 * T
    return (Lmi("LMI (D8)", [nx, nx], "<<", 0.0, "min_decay")
            .mat(0, 0, "P", Ad, I, he=True).mat(0, 0, "Y", Bd, I, he=True)  # He(M)
            .mat(0, 0, "P", 0.5 * w * I, I, he=True)  # + (2 sigma - sigma^2 T) P
            .mat(0, 1, "P", rt * Ad, I).mat(0, 1, "Y", rt * Bd, I)  # sqrt(T) M
            .mat(1, 1, "P", -0.5 * I, I, he=True))  # -P


def gain_bound_delta_specs(Ly, k_max: float, Er) -> list[Lmi]:
    """The two LMIs of the gain bound (B1') in ``Y``, ``P``, ``e`` (variable ``gain_ball``).

    ``P - e Er Er^T >= 0`` and ``[[e I, Ly Y / k_max], [., P]] >= 0`` (``Ly`` the constant
    left factor of ``Y``: identity in original coordinates); see :func:`gain_bound_lmis_delta`.
    """
    m, nx = Ly.shape[0], Er.shape[0]
    I = np.eye(nx)
    return [
        Lmi("gain bound: P >= e Er Er^T", [nx], ">>", 0.0, "max_gain")
        .mat(0, 0, "P", 0.5 * I, I, he=True).scalar(0, 0, "gain_ball", -(Er @ Er.T)),
        Lmi("gain bound: ||Y|| <= k_max sqrt(e)", [m, nx], ">>", 0.0, "max_gain")
        .scalar(0, 0, "gain_ball", np.eye(m)).mat(0, 1, "Y", Ly / float(k_max), I)
        .mat(1, 1, "P", 0.5 * I, I, he=True),
    ]


def _vals(P, Y, gamma=None, eps=(), **more) -> dict[str, Any]:
    out: dict[str, Any] = {"P": P, "Y": Y, **more}
    if gamma is not None:
        out["gamma"] = gamma
    out.update({f"eps{i + 1}": e for i, e in enumerate(eps)})
    return out


def lmi_delta(Ad, Bd, Ed, C, T: float, P, Y, gamma) -> Any:
    """Left-hand side of the delta-form Bounded-Real LMI (D6) (must be ``< 0``).

    With ``X = Ad P + Bd Y`` (``Ad, Bd, Ed`` the delta-form data (D5), ``K = Y P^-1``)::

        [[He(X),      sqrt(T) X,    Ed,        P C^T       ],
         [sqrt(T) X^T, -P,          0,         sqrt(T) P C^T],
         [Ed^T,       0,           -gamma I,  0           ],
         [C P,        sqrt(T) C P, 0,         -gamma I    ]]  < 0            (D6)

    is congruent to the shift-form BRL of ``||C (zI - A - B K)^-1 E||_inf < gamma``
    (docs/sampled.md) and reduces to (13) (plus ``-P``) at ``T = 0``:
    :func:`lmi_delta_spec` evaluated at ``(P, Y, gamma)`` (numbers or CVXPY expressions).
    """
    return lmi_delta_spec(Ad, Bd, Ed, C, T).value(_vals(P, Y, gamma))


def gain_bound_lmis_delta(Y, P, e, k_max: float, Er) -> list[Any]:
    """The gain bound ``||K||_2 <= k_max`` on the columns of ``r`` of ``Kxi = Y P^-1`` (B1').

    ``P >= e Er Er^T`` puts the ball ``{[r; 0; 0]: ||r||^2 <= e}`` inside the ellipsoid
    ``xi^T P^-1 xi <= 1``; ``[[e I, Y / k_max], [Y^T / k_max, P]] >= 0`` gives
    ``Y P^-1 Y^T <= k_max^2 e I``, i.e. ``||Kxi xi|| <= k_max sqrt(e)`` on the ellipsoid.
    Together ``||K r|| <= k_max ||r||``: both are linear in ``(Y, P, e)``::

        P - e Er Er^T >= 0,   [[e I, Y / k_max], [Y^T / k_max, P]] >= 0          (B1')

    :func:`gain_bound_delta_specs` evaluated at ``(Y, P, e)``.
    """
    specs = gain_bound_delta_specs(np.eye(Y.shape[0]), k_max, Er)
    return [lm.value(_vals(P, Y, gain_ball=e)) for lm in specs]


def lmi_decay(Ad, Bd, T: float, P, Y, sigma: float) -> Any:
    """Left-hand side of the decay-rate LMI (D8) (must be ``<= 0``).

    Every eigenvalue of the shift loop has ``|z| <= 1 - sigma T`` (continuous
    equivalent: real part ``<= -sigma``, approximately) if ``(I + T M P^-1) P (.)^T <=
    (1 - sigma T)^2 P`` with ``M = Ad P + Bd Y``; divided by ``T`` and by a Schur
    complement::

        [[He(M) + (2 sigma - sigma^2 T) P,  sqrt(T) M],
         [sqrt(T) M^T,                      -P       ]]  <= 0                    (D8)

    :func:`lmi_decay_spec` evaluated at ``(P, Y)``.
    """
    return lmi_decay_spec(Ad, Bd, T, sigma).value(_vals(P, Y))


def lmi_delta_robust(Ad, Bd, Ed, C, T: float, channels: Sequence[DeltaChannel], P, Y, gamma,
                     eps: Sequence[Any]) -> Any:
    """Left-hand side of the robust delta-form LMI (D7) (must be ``< 0``).

    The uncertain (D6) is ``L0 + sum_i He(e_i F_i g_i)`` with ``e_i = [Em_i; 0; 0; 0]``,
    ``g_i = [Hx_i P, sqrt(T) Hx_i P, Hw_i, 0]``. Young's relation
    ``He(e F g) <= eps e e^T + g^T g / eps`` and a Schur complement give, as (15) does::

        [[L0 + sum_i eps_i e_i e_i^T, g_1^T, ..., g_k^T],
         [g_1, -eps_1 I, ...], ..., [g_k, ..., -eps_k I]]  < 0                  (D7)

    :func:`lmi_delta_robust_spec` evaluated at the variables.
    """
    return lmi_delta_robust_spec(Ad, Bd, Ed, C, T, channels).value(_vals(P, Y, gamma, eps))




def reference_balance(plant: AugmentedPlant, A_r, B, A_rho, C, unc, robust: bool,
                      *, eps: float = REFERENCE_EPS) -> np.ndarray:
    """Powers of two ``b`` (one per coordinate of ``xi``) that make every block of ``P~``
    O(1), in closed form from a Riccati solution of the nominal sampled loop.

    The matrix ``P`` of (D6)/(D7) behaves like the inverse of a cost-to-go matrix of the
    loop (D4): in the state-feedback H-infinity problem ``P = gamma X^-1``. ``X`` here is
    the stabilizing solution of the discrete Riccati equation of (D4) in the coordinates
    of :class:`~hinfwalk.design.scaling.Scaling` (``xi = D0 xi~``), with the weight
    ``Q = C^T C (+ sum_i H_i^T H_i / ||H_i||^2`` for the robust design, ``H_i`` the
    uncertainty channels' outputs :attr:`DeltaChannel.Hx`) ``+ eps ||Q|| I`` and
    ``R = I``. ``b = sqrt(diag(X^-1))``, normalized to 1 on the smallest coordinate of
    ``r`` and rounded to powers of two (an exact change of coordinates). The held torque
    costs little in ``X`` (it acts for one sample, and ``r`` can compensate it), so its
    entries of ``X^-1`` are, in original units, ~1e9 times those of the velocities of ``r``
    on the flat quadruped, as in the optimal ``P`` (docs/sampled.md, "Coordinates and
    solvers").

    Returns ones when the Riccati equation has no stabilizing solution here.
    """
    sc = Scaling.for_model(A_r, B, A_rho, C, unc if robust else None)
    n = plant.n
    D0 = np.concatenate([sc.T, sc.S, sc.tau * sc.T[list(plant.rows)]])
    A = plant.A / D0[:, None] * D0[None, :]
    Bs = plant.B / D0[:, None] * sc.S[None, :]
    Cs = plant.C * D0[None, :]
    Q = Cs.T @ Cs
    Q = Q / max(np.linalg.norm(Q, 2), 1e-300)
    if robust and unc is not None:
        for ch in delta_uncertainty(plant, A_r, B, A_rho, unc):
            H = ch.Hx * D0[None, :]
            nh = np.linalg.norm(H, 2)
            if nh > 0:
                Q = Q + H.T @ H / nh**2
    Q = (Q + Q.T) / 2 + eps * np.linalg.norm(Q, 2) * np.eye(plant.nx)
    try:
        X = scipy.linalg.solve_discrete_are(A, Bs, Q, np.eye(plant.m))
        d = np.diag(np.linalg.inv((X + X.T) / 2))
    except (np.linalg.LinAlgError, ValueError):
        return np.ones(plant.nx)
    if not (np.all(np.isfinite(d)) and np.all(d > 0)):
        return np.ones(plant.nx)
    b = np.sqrt(d)
    b = b / b[:n].min()
    return 2.0 ** np.round(np.log2(b))


def scaled_data(plant: AugmentedPlant, A_r, B, A_rho, C, unc, robust: bool, u_scale: float = 1.0,
            tau_factor: float = 1.0, balance: np.ndarray | None = None):
    """Scaled delta data (exact change of coordinates, see docs/sampled.md).

    ``xi = D xi~`` with ``D = [T, u_scale S, tau T_rows]`` (``T, S, tau`` of
    :class:`~hinfwalk.design.lmi.Scaling`), ``v = S v~``, ``rho = a rho~``, ``z = c z~``, time
    ``t = tau t~``. ``u_scale`` balances the held torque's block of ``P`` against r's;
    ``tau_factor`` (a power of two) multiplies the time scale of :class:`Scaling`;
    ``balance`` (powers of two, one per coordinate of ``xi``) multiplies ``D``
    (:func:`reference_balance` gives the design's).
    """
    sc = Scaling.for_model(A_r, B, A_rho, C, unc if robust else None)
    sc = dataclasses.replace(sc, tau=sc.tau * float(tau_factor))
    D = np.concatenate([sc.T, u_scale * sc.S, sc.tau * sc.T[list(plant.rows)]])
    if balance is not None:
        D = D * np.asarray(balance, dtype=float)
    Di = 1.0 / D
    tau, a, c = sc.tau, sc.a, sc.c
    Ads = tau * Di[:, None] * plant.Ad_aug * D[None, :]
    Sv = D[plant.n:plant.n + plant.m].copy()  # v = u[k+1]: scaled like the held torque
    Bds = tau * Di[:, None] * plant.Bd_aug * Sv[None, :]
    Eds = tau * a * Di[:, None] * plant.Ed_aug
    Cs = plant.C * D[None, :] / c
    Ts = plant.T / tau
    chans = []
    if robust:
        for ch in delta_uncertainty(plant, A_r, B, A_rho, unc):
            Em = tau * Di[:, None] * ch.Em
            Hx = ch.Hx * D[None, :]
            Hw = a * ch.Hw
            nE, nH = np.linalg.norm(Em, 2), np.linalg.norm(np.hstack([Hx, Hw]), 2)
            mi = math.sqrt(nH / nE) if nE > 0 and nH > 0 else 1.0
            mi = float(2.0 ** np.round(np.log2(mi)))
            chans.append(DeltaChannel(Em * mi, Hx / mi, Hw / mi))
    return sc, D, Sv, Ads, Bds, Eds, Cs, Ts, chans


def sampled_problem(plant: AugmentedPlant, sc: Scaling, D, Sv, Ads, Bds, Eds, Cs, Ts: float,
                    chans: Sequence[DeltaChannel], *, spec: DesignSpec | None = None,
                    **options: Any) -> tuple[Problem, dict[str, Any]]:
    """The sampled-loop SDP as a :class:`~hinfwalk.design.problem.Problem` (any backend).

    The data are those of :func:`scaled_data`; the variables are the scaled ``P~`` (``P``),
    ``Y~`` (``Y``), ``gamma~``, ``eta~``, ``eps~_i`` and the gain ball ``e~``, with
    ``P = kappa D P~ D``, ``Y = kappa S_v Y~ D``, ``gamma = (c / a) gamma~``,
    ``eta = kappa eta~``. The first LMI is (D6) or (D7). Returns the problem and the
    bounds it states (for the controller's options). The options are ``spec``
    (:class:`~hinfwalk.design.spec.DesignSpec`) or keywords by field name (``robust``,
    ``alpha``, ``beta``, ``objective``, ``max_gain``, ``max_torque``, ``max_cond``,
    ``min_decay``, ``margin``).
    """
    spec = DesignSpec.of(spec, options, sampled=True)
    robust, bd, margin = spec.robust, spec.bounds, spec.solve.margin
    alpha, beta, objective = spec.weights.alpha, spec.weights.beta, spec.weights.objective
    max_gain, max_torque = bd.max_gain, bd.max_torque
    max_cond, min_decay = bd.max_cond, bd.min_decay
    nx, m, n = plant.nx, plant.m, plant.n
    kap = sc.kappa
    D = np.asarray(D, dtype=float)
    Sm, Dm = np.diag(Sv), np.diag(D)
    pb = Problem("the robust sampled-loop design (LMI (D7))" if robust
                 else "the sampled-loop H-infinity design (LMI (D6))",
                 correctors=SAMPLED_CORRECTORS, centering=SAMPLED_CENTERING)
    pb.var("P", (nx, nx), "symmetric")
    pb.var("Y", (m, nx), "full")
    pb.var("gamma")
    pb.var("eta")
    if robust:
        for i in range(len(chans)):
            pb.var(f"eps{i + 1}")
        pb.add(lmi_delta_robust_spec(Ads, Bds, Eds, Cs, Ts, chans, margin=margin))  # (D7) < 0
    else:
        pb.add(lmi_delta_spec(Ads, Bds, Eds, Cs, Ts, margin=margin))  # (D6) < 0
    # P_r > eta I on the block of r (P = kappa D P~ D, eta = kappa eta~): the paper's eta,
    # in the units of r (the held torque's block has other units)
    Er = np.zeros((nx, n))
    Er[:n] = np.eye(n)
    pb.add(Lmi("P_r > eta I", [n], ">>", 0.0, "brl")
           .mat(0, 0, "P", 0.5 * Er.T, Er, he=True)
           .scalar(0, 0, "eta", -np.diag(1.0 / D[:n] ** 2)))
    pb.scalar_ge({"eta": 1.0}, margin, name="eta > 0")
    # the cap on the -eta reward: the objective is bounded below (docs/sampled.md)
    # (as 1 - eta~ / eta_max >= 0: a row of O(1) entries)
    pb.scalar_ge({"eta": -1.0 / ETA_MAX_SCALED}, -1.0, name="eta <= eta_max", group="eta_max")
    pb.scalar_ge({"gamma": 1.0}, margin, name="gamma > 0")
    if robust:
        for i in range(len(chans)):
            pb.scalar_ge({f"eps{i + 1}": 1.0}, margin, name=f"eps{i + 1} > 0")
    bounds: dict[str, Any] = {}
    if max_gain is not None:
        bounds["max_gain"] = float(max_gain)
        # (B1') in scaled coordinates: P = kappa D P~ D, Y = kappa S_v Y~ D, e = kappa e~
        pb.var("gain_ball")
        for lm in gain_bound_delta_specs(Sm, float(max_gain) * (1 - BOUND_SAFETY),
                                         np.diag(1.0 / D) @ Er):  # D^-1 Er
            pb.add(lm)
        pb.scalar_ge({"gain_ball": 1.0}, margin, name="gain ball > 0", group="max_gain")
    if max_torque is not None:
        ut = np.broadcast_to(np.asarray(max_torque, dtype=float), (m,))
        bounds["max_torque"] = ut.tolist()
        for lm in torque_bound_specs(Sm, ut * (1 - BOUND_SAFETY) / math.sqrt(kap), nx,
                                     var="Y"):  # (B2) on Y = kappa S_v Y~ D
            pb.add(lm)
    if max_cond is not None:
        bounds["max_cond"] = float(max_cond)
        # D_r P~_r D_r <= max_cond eta~ I  (cond(P_r) <= max_cond with P_r >= eta I)
        TE = Er @ np.diag(D[:n])
        pb.add(Lmi("P_r <= max_cond eta I", [n], ">>", 0.0, "max_cond")
               .scalar(0, 0, "eta", float(max_cond) * (1 - BOUND_SAFETY) * np.eye(n))
               .mat(0, 0, "P", -0.5 * TE.T, TE, he=True))
    if min_decay is not None:
        bounds["min_decay"] = float(min_decay)
        pb.add(lmi_decay_spec(Ads, Bds, Ts, float(min_decay) * sc.tau))  # (D8), sigma~ = tau sigma
    if objective == "paper":
        # the paper's alpha gamma + beta tr(U^T U) - eta with U = Y_r (the columns of r):
        # U / kappa = S_v Y~ D Er in original coordinates
        pb.linear = {"gamma": alpha * sc.c / sc.a, "eta": -kap}
        if beta:
            pb.quadratic = [("Y", float(beta) * kap**2, Sm, Dm @ Er)]
    elif objective == "gamma":
        pb.linear = {"gamma": 1.0}
    else:  # pragma: no cover - Weights admits no other objective
        raise InputError(f"objective must be 'paper' or 'gamma', got {objective!r}")
    return pb, bounds
