"""The default uncertainty of a URDF robot: masses and contact positions sampled, the
linearizations fitted to the blocks of (10) (see :mod:`hinfwalk.model.urdf`)."""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from hinfwalk.errors import InputError
from hinfwalk.model.contact_robot import Contact, ContactRobot
from hinfwalk.model.linear import Uncertainty
from hinfwalk.model.urdf_load import LWA, LoadedURDF, is_planar
from hinfwalk.model.urdf_stand import gauss_newton


def _scale_inertias(model: pin.Model, factors: np.ndarray) -> pin.Model:
    m2 = model.copy()
    for k, f in enumerate(factors, start=1):
        I = m2.inertias[k]
        m2.inertias[k] = pin.Inertia(I.mass * f, I.lever.copy(), I.inertia * f)
    return m2


def default_urdf_uncertainty(
    robot: ContactRobot,
    q0: np.ndarray,
    lu: LoadedURDF | None = None,
    *,
    count: int = 32,
    mass_rel: float = 0.02,
    contact_dxy: float = 0.004,
    seed: int = 0,
    ranks: tuple[int | None, int | None, int | None] = (None, None, None),
) -> tuple[Uncertainty, dict]:
    """Fitted default uncertainty of a URDF robot (see the module docstring).

    Parameters
    ----------
    count : int
        Number of samples (each costs one re-posing, statics and relinearization).
    mass_rel : float
        Relative box on every body's mass and rotational inertia.
    contact_dxy : float
        Box on each contact's ground position in x and y [m] (x only if planar).
    """
    from hinfwalk.model.linearize import constraint_bases, linearize, solve_statics
    from hinfwalk.model.uncertainty import fit_uncertainty

    if count < 2:
        raise InputError(f"the uncertainty needs at least 2 samples; got {count}")
    st = solve_statics(robot, q0)
    A, Bx, _ = linearize(robot, q0, st.u0)
    _, N, Np = constraint_bases(robot, q0)
    A_r, B, A_rho = N.T @ A @ N, N.T @ Bx, N.T @ A @ Np
    planar = lu.planar if lu is not None else is_planar(robot.model, q0)
    jb = lu.base_joint if lu is not None else 1
    pin.forwardKinematics(robot.model, robot.data, q0)
    base_M = robot.data.oMi[jb].copy()
    nb = robot.model.njoints - 1
    rng = np.random.default_rng(seed)
    dAr, dB, dArho = [], [], []
    for _ in range(count):
        mf = 1 + mass_rel * rng.uniform(-1, 1, nb)
        shift = np.zeros((len(robot.contacts), 3))
        shift[:, 0] = contact_dxy * rng.uniform(-1, 1, len(robot.contacts))
        if not planar:
            shift[:, 1] = contact_dxy * rng.uniform(-1, 1, len(robot.contacts))
        moved = [
            Contact(c.frame, c.rows, c.target + d, c.target_rotation)
            for c, d in zip(robot.contacts, shift, strict=True)
        ]
        rob2 = ContactRobot(
            _scale_inertias(robot.model, mf), moved, robot.actuated, robot.name, robot.parameters
        )
        q2 = _resolve_legs(rob2, q0, jb, base_M, planar)
        st2 = solve_statics(rob2, q2)
        A2, Bx2, _ = linearize(rob2, q2, st2.u0)
        dAr.append(N.T @ A2 @ N - A_r)
        dB.append(N.T @ Bx2 - B)
        dArho.append(N.T @ A2 @ Np - A_rho)
    unc, info = fit_uncertainty(dAr, dB, dArho, ranks)
    return unc, {
        "source": "fitted to sampled physical uncertainty",
        "samples": count,
        "seed": seed,
        "box": {"mass_rel": mass_rel, "contact_dxy_m": contact_dxy},
        "ranks": list(ranks),
        "blocks": info,
    }


def _resolve_legs(robot: ContactRobot, q0, jb: int, base_M: pin.SE3, planar: bool) -> np.ndarray:
    """Base fixed at ``base_M``, contacts at their (moved) targets: the legs by IK."""

    def base(model, data):
        M = data.oMi[jb]
        J = pin.getJointJacobian(model, data, jb, LWA)
        e = np.concatenate(
            [M.translation - base_M.translation, pin.log3(M.rotation @ base_M.rotation.T)]
        )
        return e, J

    tasks = [base]
    for c, fid in zip(robot.contacts, robot.frame_ids, strict=True):

        def foot(model, data, c=c, fid=fid):
            M = data.oMf[fid]
            J = pin.getFrameJacobian(model, data, fid, LWA)
            e = np.concatenate(
                [M.translation - c.target, pin.log3(M.rotation @ c.target_rotation.T)]
            )
            sel = list(c.rows)
            return e[sel], J[sel]

        tasks.append(foot)
    return gauss_newton(robot, q0.copy(), q0, tasks, "uncertainty sample")

