"""Statics and linearizations of many robots at rest, the linear algebra batched.

The default uncertainty of a model (:mod:`hinfwalk.model.uncertainty`) re-solves the
statics and relinearizes dozens of perturbed robots. One at a time
(:func:`~hinfwalk.model.linearize.solve_statics`, then
:func:`~hinfwalk.model.linearize.linearize`) most of a sample's time is Python and
numpy call overhead around a few microseconds of Pinocchio: small least-squares
problems, null spaces and KKT solves, one call each per sample. Here Pinocchio is
called per robot (it has no batched routines), and every numpy step runs once on the
stacked samples:

1. per robot: gravity ``g(q)``, mass matrix ``H(q)``, contact Jacobian ``J(q)``;
2. stacked: the least-norm-torque statics of :func:`~hinfwalk.model.linearize.solve_statics`
   (SVD-based least squares with ``numpy.linalg.lstsq``'s cut-off, the null space with
   its tolerance), then the KKT solve at ``u0`` (``q̈`` and ``λ``, as
   :meth:`~hinfwalk.model.contact_robot.ContactRobot.constrained_dynamics` gives them);
3. per robot: the right-hand side of the implicit differentiation
   (:func:`~hinfwalk.model.derivatives.constrained_dynamics_derivatives`: RNEA
   derivatives with the contact wrenches, the contacts' acceleration derivatives);
4. stacked: the KKT solve of the derivatives and the assembly of ``A``, ``B_x``.

The result equals the per-robot route to rounding (``tests/test_batched.py`` checks
1e-12). ``method="fd"`` (central differences) runs the per-robot route unchanged.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from hinfwalk.errors import InputError, RobotError
from hinfwalk.model.contact_robot import ContactRobot
from hinfwalk.model.derivatives import (
    contact_layout,
    contact_rate_derivatives,
    contact_wrench_terms,
)

__all__ = ["RestLinearizations", "rest_linearizations"]

_LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED


@dataclass(frozen=True)
class RestLinearizations:
    """Statics and linearizations of ``n`` robots at rest, stacked along the first axis.

    Attributes
    ----------
    u0 : ndarray, shape (n, nu)
        Least-norm holding torques.
    lam : ndarray, shape (n, n_constraints)
        Contact multipliers of the statics.
    A : ndarray, shape (n, 2 nv, 2 nv)
        ``df/dx`` at ``x = [0; 0]``, ``u0`` (as :func:`~hinfwalk.model.linearize.linearize`).
    Bx : ndarray, shape (n, 2 nv, nu)
        ``df/du``.
    """

    u0: np.ndarray
    lam: np.ndarray
    A: np.ndarray
    Bx: np.ndarray


def _lstsq(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Minimum-norm least squares of stacked systems ``a[i] x = b[i]``.

    ``numpy.linalg.lstsq(rcond=None)``'s rule: singular values below
    ``eps * max(m, n) * s_max`` count as zero.
    """
    u, s, vh = np.linalg.svd(a, full_matrices=False)
    cut = np.finfo(float).eps * max(a.shape[-2:]) * s[:, :1]
    inv = np.where(s > cut, 1.0 / np.where(s > cut, s, 1.0), 0.0)
    ub = np.einsum("nmk,nm->nk", u, b)
    return np.einsum("nkj,nk->nj", vh, inv * ub)


def _null_spaces(a: np.ndarray) -> np.ndarray | None:
    """Orthonormal bases of ``null(a[i])``, shape (n, cols, dim), with
    :func:`~hinfwalk.model.linearize._null_space`'s tolerance; ``None`` when the
    dimensions differ between the samples."""
    _, s, vh = np.linalg.svd(a, full_matrices=True)
    smax = s[:, 0] if s.shape[1] else np.zeros(a.shape[0])
    tol = np.finfo(float).eps * max(a.shape[-2:]) * smax
    ranks = (s > tol[:, None]).sum(axis=1)
    if np.any(ranks != ranks[0]):
        return None
    return np.swapaxes(vh[:, int(ranks[0]) :, :], 1, 2)


def _statics(J: np.ndarray, g: np.ndarray, act: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``u0``, ``lam`` of :func:`~hinfwalk.model.linearize.solve_statics`, stacked."""
    Jb, Ja = J[:, :, ~act], J[:, :, act]
    gb, ga = g[:, ~act], g[:, act]
    JbT, JaT = np.swapaxes(Jb, 1, 2), np.swapaxes(Ja, 1, 2)
    lam_p = _lstsq(JbT, gb)
    base_res = np.linalg.norm(np.einsum("nbk,nk->nb", JbT, lam_p) - gb, axis=1)
    bad = base_res > 1e-8 * np.maximum(1.0, np.linalg.norm(g, axis=1))
    if bad.any():
        i = int(np.argmax(bad))
        raise RobotError(
            f"the contacts cannot hold the base of robot {i} of the batch in its pose "
            f"(residual {base_res[i]:.3g} N): add contacts or change the pose"
        )
    Z = _null_spaces(JbT)
    if Z is None:
        raise _RankMismatch
    lam = lam_p
    if Z.shape[2]:
        rest = ga - np.einsum("nak,nk->na", JaT, lam_p)
        c = _lstsq(JaT @ Z, rest)
        lam = lam_p + np.einsum("nkz,nz->nk", Z, c)
    u0 = ga - np.einsum("nak,nk->na", JaT, lam)
    return u0, lam


class _RankMismatch(Exception):
    """The samples' base Jacobians have null spaces of different dimensions."""


def _kkt(H: np.ndarray, J: np.ndarray) -> np.ndarray:
    n, nv = H.shape[:2]
    k = J.shape[1]
    K = np.zeros((n, nv + k, nv + k))
    K[:, :nv, :nv] = H
    K[:, :nv, nv:] = -np.swapaxes(J, 1, 2)
    K[:, nv:, :nv] = J
    return K


def _check_alike(robots: Sequence[ContactRobot], qs: Sequence[np.ndarray]) -> None:
    if len(robots) != len(qs):
        raise InputError(f"rest_linearizations: {len(robots)} robots but {len(qs)} poses")
    def signature(r):
        return (r.model.nq, r.model.nv, r.actuated.tobytes(), tuple(r.frame_ids),
                tuple(c.rows for c in r.contacts))

    sig0 = signature(robots[0])
    for i, r in enumerate(robots):
        if signature(r) != sig0:
            raise InputError(
                f"rest_linearizations: robot {i} differs in its sizes, actuated joints or "
                "contacts from robot 0; batch robots of one structure"
            )


def _per_robot(robots, qs, method):
    from hinfwalk.model.linearize import linearize, solve_statics

    sts = [solve_statics(r, q) for r, q in zip(robots, qs, strict=True)]
    lins = [linearize(r, q, st.u0, method=method)
            for r, q, st in zip(robots, qs, sts, strict=True)]
    return RestLinearizations(
        u0=np.array([st.u0 for st in sts]),
        lam=np.array([st.lam for st in sts]),
        A=np.array([a for a, _, _ in lins]),
        Bx=np.array([b for _, b, _ in lins]),
    )


def rest_linearizations(
    robots: Sequence[ContactRobot],
    qs: Sequence[np.ndarray],
    *,
    method: str | None = None,
) -> RestLinearizations:
    """Statics and linearization at rest of every ``robots[i]`` standing at ``qs[i]``.

    Equal, to rounding, to ``solve_statics(robot, q)`` followed by
    ``linearize(robot, q, st.u0, method=method)`` per robot.

    Parameters
    ----------
    robots : sequence of ContactRobot
        Robots of one structure (same sizes, contacts and actuated joints), e.g. the
        perturbed copies of one robot.
    qs : sequence of ndarray
        Their configurations.
    method : {"analytical", "fd"}, optional
        As :func:`~hinfwalk.model.linearize.linearize`; ``"fd"`` takes the per-robot route.

    Returns
    -------
    RestLinearizations

    Raises
    ------
    RobotError
        If a robot's contacts cannot hold its base.
    InputError
        Robots of different structure, or a bad ``method``.
    """
    from hinfwalk.model.linearize import _check_method

    method = _check_method(method)
    robots = list(robots)
    qs = [np.asarray(q, dtype=float) for q in qs]
    if not robots:
        raise InputError("rest_linearizations: no robots")
    _check_alike(robots, qs)
    if method == "fd":
        return _per_robot(robots, qs, method)
    r0 = robots[0]
    n, nv, nu = len(robots), r0.nv, r0.nu
    H = np.empty((n, nv, nv))
    J = np.empty((n, r0.n_constraints, nv))
    g = np.empty((n, nv))
    # 1. per robot: Pinocchio's gravity, mass matrix and contact Jacobian
    for i, (r, q) in enumerate(zip(robots, qs, strict=True)):
        g[i] = r.gravity(q)
        H[i] = pin.crba(r.model, r.data, q)
        J[i] = r.constraint_jacobian(q)
    iu = np.triu_indices(nv, 1)
    # as ContactRobot.mass_matrix: the upper triangle mirrored (Pinocchio's C++ crba
    # fills only that one; its Python binding returns it mirrored already)
    H[:, iu[1], iu[0]] = H[:, iu[0], iu[1]]
    # 2. stacked: the statics, then the KKT solve at u0 (v = 0: the bias is g, no drift)
    try:
        u0, lam = _statics(J, g, r0.actuated)
    except _RankMismatch:
        return _per_robot(robots, qs, method)
    K = _kkt(H, J)
    tau = np.einsum("vu,nu->nv", r0.S, u0)
    rhs0 = np.concatenate([tau - g, np.zeros((n, r0.n_constraints))], axis=1)
    sol0 = np.linalg.solve(K, rhs0[:, :, None])[:, :, 0]
    qdd, lam_kkt = sol0[:, :nv], sol0[:, nv:]
    # 3. per robot: the right-hand side of the implicit differentiation
    zero = np.zeros(nv)
    rhs = np.zeros((n, nv + r0.n_constraints, 2 * nv + nu))
    rhs[:, :nv, 2 * nv :] = -r0.S
    repeated = len({id(r) for r in robots}) < n
    layout = contact_layout(r0)  # the same for every robot (checked above)
    for i, (r, q) in enumerate(zip(robots, qs, strict=True)):
        if repeated:  # step 1 left another pose's Jacobians in this robot's data
            r.constraint_jacobian(q)
        # robot.data holds the Jacobians and frame placements of step 1; the
        # derivative routines below overwrite it (every method of the robot recomputes
        # what it reads, so the robot's data is free to use as the work space)
        fext, corr = contact_wrench_terms(r, r.data, lam_kkt[i], layout=layout)
        dtau_dq, dtau_dv, _ = pin.computeRNEADerivatives(r.model, r.data, q, zero, qdd[i], fext)
        rhs[i, :nv, :nv] = dtau_dq - corr
        rhs[i, :nv, nv : 2 * nv] = dtau_dv
        _, dac_dq, dac_dv = contact_rate_derivatives(r, q, zero, qdd[i], r.data,
                                                    layout=layout)
        rhs[i, nv:, :nv] = dac_dq
        rhs[i, nv:, nv : 2 * nv] = dac_dv
    # 4. stacked: the derivatives' KKT solve and A, B_x
    sol = -np.linalg.solve(K, rhs)
    A = np.zeros((n, 2 * nv, 2 * nv))
    A[:, :nv, :nv] = sol[:, :nv, nv : 2 * nv]
    A[:, :nv, nv:] = sol[:, :nv, :nv]
    A[:, nv:, :nv] = np.eye(nv)
    Bx = np.zeros((n, 2 * nv, nu))
    Bx[:, :nv] = sol[:, :nv, 2 * nv :]
    return RestLinearizations(u0=u0, lam=lam, A=A, Bx=Bx)
