"""The exact change of coordinates that makes the SDP data of (13) / (15) O(1).

See :class:`Scaling` and ``docs/solver.md`` ("Normalization").
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.linalg

__all__ = ["Scaling"]


@dataclass(frozen=True)
class Scaling:
    r"""An exact change of coordinates that makes the SDP data O(1).

    With ``r = T r~`` (``T`` diagonal; identity unless balancing is asked for),
    ``u = S u~`` (``S`` diagonal), ``rho = a rho~``, ``z = c z~`` (scalars) and time
    ``t = tau t~``, the model becomes

        A~ = tau T^-1 A_r T,  B~ = tau T^-1 B S,  A_rho~ = tau a T^-1 A_rho,  C~ = C T / c,
        M~_i = tau T^-1 M_i m_i,  N~_1 = N1 T / m_1,  N~_2 = N2 S / m_2,  N~_3 = a N3 / m_3.

    A congruence with ``diag(T x, y I, y I)``, ``x^2 = 1/(tau^2 a c)``, ``y = x tau c``
    maps a solution ``(P~, U~, gamma~)`` of (13) / (15) in scaled data onto one of the
    original data and back (a bijection of the feasible sets):

        P = kappa T P~ T,   U = kappa S U~ T,   gamma = (c / a) gamma~,   kappa = 1/(tau a c),

    and ``K = U P^-1 = S K~ T^-1``. The ``m_i`` balance ``||M~_i|| = ||N~_i||`` and are
    absorbed by the ``eps_i``.
    """

    T: np.ndarray  # diagonal entries
    S: np.ndarray  # diagonal entries
    tau: float
    a: float
    c: float
    m: tuple[float, float, float]

    @property
    def kappa(self) -> float:
        return 1.0 / (self.tau * self.a * self.c)

    @classmethod
    def identity(cls, n: int, m: int) -> Scaling:
        return cls(np.ones(n), np.ones(m), 1.0, 1.0, 1.0, (1.0, 1.0, 1.0))

    @classmethod
    def for_model(cls, A_r, B, A_rho, C, unc=None, balance: bool = False) -> Scaling:
        """Choose the scaling from the data (unit norms; optional balancing).

        ``balance=True`` also balances ``A_r`` (diagonal ``T`` from
        :func:`scipy.linalg.matrix_balance`). It is off by default: on the flat quadruped
        it made the bounded SDPs fail more often (the bound on cond(P) is on the original
        P, and a non-uniform T moves the conditioning into P~).
        """
        n, m = B.shape
        if n > 1 and np.any(A_r) and balance:
            _, (T, _perm) = scipy.linalg.matrix_balance(A_r, permute=False, separate=True)
            T = np.asarray(T, dtype=float)
        else:
            T = np.ones(n)
        Ab = A_r * (1.0 / T)[:, None] * T[None, :]
        nA = np.linalg.norm(Ab, 2)
        Bt = B / T[:, None]
        nB = np.linalg.norm(Bt, 2)
        tau = 1.0 / nA if nA > 0 else (1.0 / nB if nB > 0 else 1.0)
        cols = np.linalg.norm(Bt, axis=0) * tau
        S = np.where(cols > 0, 1.0 / np.where(cols > 0, cols, 1.0), 1.0)
        # powers of two keep the transformation exact in floating point
        S = 2.0 ** np.round(np.log2(S))
        nrho = np.linalg.norm(A_rho / T[:, None], 2) * tau
        a = 1.0 / nrho if nrho > 0 else 1.0
        nC = np.linalg.norm(C * T[None, :], 2)
        c = nC if nC > 0 else 1.0
        a = float(2.0 ** np.round(np.log2(a)))
        c = float(2.0 ** np.round(np.log2(c)))
        tau = float(2.0 ** np.round(np.log2(tau)))
        ms = (1.0, 1.0, 1.0)
        if unc is not None:
            pre = [
                (unc.M1, unc.N1 * T[None, :]),
                (unc.M2, unc.N2 * S[None, :]),
                (unc.M3, a * unc.N3),
            ]
            vals = []
            for Mi, Ni in pre:
                nM = np.linalg.norm(tau * Mi / T[:, None], 2)
                nN = np.linalg.norm(Ni, 2)
                vals.append(float(np.sqrt(nN / nM)) if nM > 0 and nN > 0 else 1.0)
            ms = tuple(vals)
        return cls(T, S, tau, a, c, ms)  # type: ignore[arg-type]

    def scale_data(self, A_r, B, A_rho, C, unc=None):
        """Return ``(A~, B~, A_rho~, C~, unc~)``; ``unc~`` has attributes M1..N3."""
        T, S, tau, a, c = self.T, self.S, self.tau, self.a, self.c
        Ti = 1.0 / T
        As = tau * Ti[:, None] * A_r * T[None, :]
        Bs = tau * Ti[:, None] * B * S[None, :]
        Rs = tau * a * Ti[:, None] * A_rho
        Cs = C * T[None, :] / c
        us = None
        if unc is not None:
            m1, m2, m3 = self.m
            us = _Blocks(
                tau * Ti[:, None] * unc.M1 * m1,
                unc.N1 * T[None, :] / m1,
                tau * Ti[:, None] * unc.M2 * m2,
                unc.N2 * S[None, :] / m2,
                tau * Ti[:, None] * unc.M3 * m3,
                a * unc.N3 / m3,
            )
        return As, Bs, Rs, Cs, us

    def P_orig(self, Ps):
        """``P = kappa T P~ T`` (numbers or expressions)."""
        return self.kappa * (np.diag(self.T) @ Ps @ np.diag(self.T))

    def U_orig(self, Us):
        """``U = kappa S U~ T``."""
        return self.kappa * (np.diag(self.S) @ Us @ np.diag(self.T))

    def gamma_orig(self, gs):
        """``gamma = (c / a) gamma~``."""
        return (self.c / self.a) * gs

    def K_orig(self, Ks: np.ndarray) -> np.ndarray:
        """``K = S K~ T^-1``."""
        return self.S[:, None] * Ks / self.T[None, :]

    def eps_orig(self, eps_s):
        """Young scalars of the original data: ``eps_i = m_i^2 eps~_i / (a c)``.

        The congruence of :class:`Scaling`, extended by ``x tau m_i`` on the rows of
        ``-eps_i I``, maps ``eps~_i M~_i M~_i^T`` onto ``eps_i M_i M_i^T``. Used by the
        certificate to evaluate (15) on the original data.
        """
        x2 = 1.0 / (self.tau**2 * self.a * self.c)
        return tuple(
            float(e) * x2 * self.tau**2 * mi**2 for e, mi in zip(eps_s, self.m, strict=True)
        )

    def to_dict(self) -> dict[str, Any]:
        return {
            "T": self.T.tolist(),
            "S": self.S.tolist(),
            "tau": self.tau,
            "a": self.a,
            "c": self.c,
            "m": list(self.m),
        }


@dataclass(frozen=True)
class _Blocks:
    M1: Any
    N1: Any
    M2: Any
    N2: Any
    M3: Any
    N3: Any
