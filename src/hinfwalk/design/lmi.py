"""The LMI blocks of the paper, for numbers and for CVXPY expressions alike.

Every builder accepts either numpy arrays (then it returns a numpy array, used by the
certificate and the tests) or CVXPY expressions for the decision variables (then it
returns a CVXPY block matrix, used by the synthesis).

* :func:`lmi13`: the Bounded-Real-Lemma LMI (13) of the nominal design.
* :func:`lmi15`: Theorem 1's LMI (15) of the robust design.
* :func:`young_relaxed15`: the condition the proof of Theorem 1 reaches after
  Young's relation, whose Schur complement form is (15) (tested).
* :func:`gain_bound_lmi`, :func:`torque_bound_lmis`: the gain and torque bounds.
* :class:`Scaling` (from :mod:`hinfwalk.design.scaling`): the exact change of
  coordinates used to make the SDP data O(1).

The blocks themselves are stated once, in :mod:`hinfwalk.design.problem`; the
functions here evaluate that description with numbers or CVXPY expressions.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from hinfwalk.design.continuous.problem import lmi13_spec, lmi15_spec
from hinfwalk.design.problem import Lmi, bmat, he, torque_bound_specs
from hinfwalk.design.scaling import Scaling

__all__ = [
    "Scaling",
    "bmat",
    "gain_bound_lmi",
    "he",
    "lmi13",
    "lmi15",
    "schur_complement",
    "torque_bound_lmis",
    "young_relaxed15",
]


def _eye(k: int) -> np.ndarray:
    return np.eye(k)


def _z(r: int, c: int) -> np.ndarray:
    return np.zeros((r, c))


def lmi13(A_r, B, A_rho, C, P, U, gamma) -> Any:
    """Left-hand side of the Bounded-Real-Lemma LMI (13) (must be ``< 0``).

    ``[[He(A_r P + B U), A_rho, (C P)^T], [A_rho^T, -gamma I, 0], [C P, 0, -gamma I]]``,
    of size ``n + s + p``: :func:`hinfwalk.design.problem.lmi13_spec` evaluated at
    ``(P, U, gamma)`` (numbers or CVXPY expressions).
    """
    return lmi13_spec(A_r, B, A_rho, C).value({"P": P, "U": U, "gamma": gamma})


def lmi15(A_r, B, A_rho, C, unc, P, U, gamma, eps1, eps2, eps3) -> Any:
    """Left-hand side of Theorem 1's LMI (15) (must be ``< 0``).

    :func:`hinfwalk.design.problem.lmi15_spec` evaluated at the variables.

    Parameters
    ----------
    unc
        Object with attributes ``M1, N1, M2, N2, M3, N3`` (an
        :class:`~hinfwalk.model.linear.Uncertainty`).

    Returns
    -------
    ndarray or cvxpy expression of size ``n + s + p + k1 + k2 + k3``.
    """
    return lmi15_spec(A_r, B, A_rho, C, unc).value(
        {"P": P, "U": U, "gamma": gamma, "eps1": eps1, "eps2": eps2, "eps3": eps3})


def young_relaxed15(A_r, B, A_rho, C, unc, P, U, gamma, eps1, eps2, eps3) -> np.ndarray:
    """The proof's Young-relaxed condition (numbers only), of size ``n + s + p``.

    The uncertain BRL matrix is ``Psi0 + sum_i He(E_i F_i G_i)`` with
    ``E_i = [M_i; 0; 0]``, ``G_1 = [N1 P, 0, 0]``, ``G_2 = [N2 U, 0, 0]``,
    ``G_3 = [0, N3, 0]``. Young's relation
    ``He(E F G) <= eps E E^T + eps^-1 G^T G`` (for ``F^T F <= I``) gives

        Psi0 + sum_i (eps_i E_i E_i^T + eps_i^-1 G_i^T G_i) < 0,

    whose Schur complement form is (15).
    """
    n, s, p = A_r.shape[0], A_rho.shape[1], C.shape[0]
    psi0 = lmi13(A_r, B, A_rho, C, P, U, gamma)
    E = [
        np.vstack([unc.M1, _z(s + p, unc.M1.shape[1])]),
        np.vstack([unc.M2, _z(s + p, unc.M2.shape[1])]),
        np.vstack([unc.M3, _z(s + p, unc.M3.shape[1])]),
    ]
    G = [
        np.hstack([unc.N1 @ P, _z(unc.N1.shape[0], s + p)]),
        np.hstack([unc.N2 @ U, _z(unc.N2.shape[0], s + p)]),
        np.hstack([_z(unc.N3.shape[0], n), unc.N3, _z(unc.N3.shape[0], p)]),
    ]
    out = np.array(psi0, dtype=float)
    for e, Ei, Gi in zip((eps1, eps2, eps3), E, G, strict=True):
        out = out + e * Ei @ Ei.T + Gi.T @ Gi / e
    return out


def schur_complement(Mat: np.ndarray, k: int) -> np.ndarray:
    """Schur complement of the lower-right block: ``M11 - M12 M22^-1 M21`` with ``M11`` k x k."""
    M11, M12, M21, M22 = Mat[:k, :k], Mat[:k, k:], Mat[k:, :k], Mat[k:, k:]
    return M11 - M12 @ np.linalg.solve(M22, M21)


def gain_bound_lmi(U, eta, k_max: float) -> Any:
    """``[[eta I_m, U / k_max], [U^T / k_max, eta I_n]] >= 0``, i.e. ``||U||_2 <= k_max eta``.

    With ``P >= eta I`` this gives ``||K||_2 = ||U P^-1||_2 <= ||U||_2 / eta <= k_max``.
    The numeric form of the gain bound (B1) of :func:`hinfwalk.design.problem.brl_problem`.
    """
    m, n = U.shape
    lm = (Lmi("gain bound", [m, n], ">>").scalar(0, 0, "g", np.eye(m))
          .scalar(1, 1, "g", np.eye(n)).mat(0, 1, "U", np.eye(m), np.eye(n)))
    return lm.value({"U": U / float(k_max), "g": eta})


def torque_bound_lmis(U, P, u_max) -> list[Any]:
    """``[[1, U_i / u_i], [U_i^T / u_i, P]] >= 0`` for each joint i (row ``U_i`` of ``U``).

    Equivalent (congruence) to ``[[u_i^2, U_i], [U_i^T, P]] >= 0``; by a Schur
    complement this is ``U_i P^-1 U_i^T = K_i P K_i^T <= u_i^2``, i.e.
    ``max_{r^T P^-1 r <= 1} |K_i r| = sqrt(K_i P K_i^T) <= u_i``. The numeric form of
    the torque bound (B2) of :func:`hinfwalk.design.problem.brl_problem`.
    """
    m, n = U.shape
    return [lm.value({"U": U, "P": P}) for lm in torque_bound_specs(np.eye(m), u_max, n)]


