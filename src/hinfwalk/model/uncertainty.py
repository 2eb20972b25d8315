"""Default norm-bounded uncertainty from sampled physical uncertainty.

This module holds the robot-independent part (the projection of sampled model changes
and the fit); the sampling of the flat quadruped is
:func:`hinfwalk.model.flat_quadruped.default_flat_quadruped_uncertainty`, that of the
URDF robots :func:`hinfwalk.model.urdf.default_urdf_uncertainty`.

Appendix A's blocks cannot be used (their signs were lost), so the default blocks
``M_i, N_i`` of (10) are fitted to the model changes caused by physical
uncertainty:

1. draw ``count`` parameter sets uniformly in a box (default: every link mass
   +-3 %, the leg and body lengths +-0.5 %, each foot's x position +-3 mm);
2. rebuild the robot, re-solve its pose and statics, relinearize, and express the
   result in the *nominal* coordinates ``r, rho`` (``dA_r = N^T A' N - A_r``,
   ``dB = N^T B' - B``, ``dA_rho = N^T A' N_perp - A_rho``): the controller only
   knows the nominal bases;
3. fit each block ``dX = M F N`` with ``||F||_2 <= 1``: ``U`` (left) and ``V``
   (right) span the stacked samples' column and row spaces, weighted by the
   square roots of their relative singular values, and scaled so that every
   sample is exactly ``M F_k N`` with ``max_k ||F_k|| = 1`` (see :func:`fit_block`).

The box is what Theorem 1 can carry on the flat quadruped: with lengths +-1 % and
feet +-5 mm, LMI (15) is infeasible (it is solvable with the M blocks scaled by
about 0.8), because the norm-bounded set {M F N} is much larger than the sampled
parameter box (it contains every F, also those that cancel the weak direction of
B, whose smallest non-zero singular value is 0.2).

The sizes follow from the data. For the default flat quadruped only the three
velocity rows of each matrix change (``M_i`` has three non-zero columns, as in
the paper) and the blocks come out as M1 6x3, N1 3x6 (the paper's shapes),
M2 6x4, N2 4x4, M3 6x4, N3 4x8: the paper's N2 (2x4) and N3 (3x8) are narrower
than the samples' row spaces. Passing ``ranks=(3, 2, 3)`` gives the paper's
shapes, and the part of each sample they leave out is reported as
``uncovered``.
"""

from __future__ import annotations

import numpy as np

from hinfwalk.model.linear import Uncertainty

__all__ = ["fit_block", "fit_uncertainty", "project_changes", "pin_scaled"]


def sign_fixed(V: np.ndarray) -> np.ndarray:
    """Rows of ``V`` with the sign that makes each row's largest-magnitude entry positive.

    A singular vector's sign is arbitrary; LAPACK's choice follows rounding-level
    details of the data (e.g. finite-difference noise in columns that are zero), and a
    sampled realization ``M F N`` depends on it. This fixes it from the data alone.
    """
    if V.size == 0:
        return V
    idx = np.argmax(np.abs(V), axis=1)
    sign = np.sign(V[np.arange(V.shape[0]), idx])
    sign[sign == 0] = 1.0
    return V * sign[:, None]


def fit_block(
    samples: list[np.ndarray],
    rank: int | None = None,
    *,
    rtol: float = 1e-9,
    shape: str = "data",
) -> tuple[np.ndarray, np.ndarray, dict]:
    """Fit ``M`` (rows x k), ``N`` (k x cols) so each sample projects to ``M F N``, ``||F|| <= 1``.

    Parameters
    ----------
    samples : list of ndarray
        Sampled changes ``dX_k`` of one matrix.
    rank : int, optional
        Size ``k`` of ``F``. ``None`` (default) covers every sample exactly: the left and
        right subspaces take the numerical ranks ``a``, ``b`` of the stacked samples,
        ``k = max(a, b)``, and the shorter side is padded with zeros (``M`` gets zero
        columns or ``N`` zero rows), so ``F`` stays square as in (10).

    Returns
    -------
    M, N : ndarray
    info : dict
        ``scale`` s, ``uncovered`` (max relative Frobenius residual outside the
        subspaces; 0 up to rounding when ``rank`` is None), ``max_F`` (largest
        ``||F_k||_2``, 1 by construction), ``rank_left``, ``rank_right``.
    """
    D = np.array(samples)
    count, rows, cols = D.shape
    # the samples side by side (rows x count*cols) and stacked (count*rows x cols)
    Ul, sl, _ = np.linalg.svd(D.transpose(1, 0, 2).reshape(rows, count * cols),
                              full_matrices=False)
    _, sr, Vr = np.linalg.svd(D.reshape(count * rows, cols), full_matrices=False)
    Ul, Vr = sign_fixed(Ul.T).T, sign_fixed(Vr)
    if rank is None:
        a = max(1, int(np.sum(sl > rtol * max(sl[0], 1e-300))))
        b = max(1, int(np.sum(sr > rtol * max(sr[0], 1e-300))))
    else:
        a = b = min(rank, rows, cols)
    U, V = Ul[:, :a], Vr[:b].T
    # shape the set like the data: directions the samples barely move get a thin
    # uncertainty (an isotropic M = s U would grant every direction the largest change)
    wl = np.sqrt(sl[:a] / sl[0]) if shape == "data" else np.ones(a)
    wr = np.sqrt(sr[:b] / sr[0]) if shape == "data" else np.ones(b)
    Phi = U.T @ D @ V  # per sample U^T dX_k V
    Fs = Phi / wl[None, :, None] / wr[None, None, :]
    norms = np.linalg.svd(Fs, compute_uv=False)[:, 0]  # ||F_k||_2, all samples at once
    s = float(norms.max()) if norms.size and norms.max() > 0 else 1e-12
    outside = D - U @ Phi @ V.T
    resid = np.sqrt((outside**2).sum(axis=(1, 2))) / np.maximum(
        np.sqrt((D**2).sum(axis=(1, 2))), 1e-300
    )
    U = U * (s * wl)[None, :]
    V = V * wr[None, :]
    k = max(a, b)
    M = np.zeros((rows, k))
    M[:, :a] = U
    N = np.zeros((k, cols))
    N[:b] = V.T
    info = {
        "scale": s,
        "uncovered": float(max(resid)),
        "max_F": float(norms.max() / s),
        "rank_left": a,
        "rank_right": b,
    }
    return M, N, info


def fit_uncertainty(
    dA_r: list[np.ndarray],
    dB: list[np.ndarray],
    dA_rho: list[np.ndarray],
    ranks: tuple[int | None, int | None, int | None] = (None, None, None),
) -> tuple[Uncertainty, dict]:
    """Fit the three blocks of (10) to sampled model changes (see :func:`fit_block`)."""
    M1, N1, i1 = fit_block(dA_r, ranks[0])
    M2, N2, i2 = fit_block(dB, ranks[1])
    M3, N3, i3 = fit_block(dA_rho, ranks[2])
    return Uncertainty(M1, N1, M2, N2, M3, N3), {"A_r": i1, "B": i2, "A_rho": i3}


def project_changes(
    nominal: tuple[np.ndarray, np.ndarray],
    perturbed: list[tuple[np.ndarray, np.ndarray]],
    N: np.ndarray,
    N_perp: np.ndarray,
) -> tuple[list[np.ndarray], list[np.ndarray], list[np.ndarray]]:
    """The sampled changes of ``A_r``, ``B``, ``A_rho`` in the *nominal* coordinates.

    Parameters
    ----------
    nominal : (A, B_x)
        The nominal robot's linearization (2nv x 2nv, 2nv x nu).
    perturbed : list of (A, B_x)
        The perturbed robots' linearizations, in the same tangent coordinates.
    N, N_perp : ndarray
        The nominal bases.

    Returns
    -------
    dA_r, dB, dA_rho : list of ndarray
        ``N^T A' N - A_r``, ``N^T B' - B``, ``N^T A' N_perp - A_rho`` per sample.
    """
    A, Bx = nominal
    A_r, B, A_rho = N.T @ A @ N, N.T @ Bx, N.T @ A @ N_perp
    if not perturbed:
        return [], [], []
    # all samples in one product each: the same per-sample products, stacked
    A2 = np.array([a for a, _ in perturbed])
    Bx2 = np.array([b for _, b in perturbed])
    NtA2 = N.T @ A2
    return list(NtA2 @ N - A_r), list(N.T @ Bx2 - B), list(NtA2 @ N_perp - A_rho)


def pin_scaled(inertia, factor: float):
    """A Pinocchio inertia with its mass and rotational inertia scaled by ``factor``."""
    import pinocchio as pin

    return pin.Inertia(inertia.mass * factor, inertia.lever.copy(), inertia.inertia * factor)
