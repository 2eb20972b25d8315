"""Robots from URDF: a floating base, point or flat-foot contacts, a standing pose, a model.

Any URDF goes through the same :class:`~hinfwalk.model.contact_robot.ContactRobot` and the same
:func:`~hinfwalk.model.linearize.linear_model_from_robot` as the built-in flat quadruped;
this module only decides *which* robot, *which* contacts and *which* pose.

The base
--------
``base="auto"`` (default) reads the URDF twice if needed:

* if the URDF's own leading joints carry ``<limit effort="0">`` they are the
  unactuated base (a planar base written in the URDF, e.g. prismatic x, prismatic z,
  revolute y, as :mod:`hinfwalk.model.flat_quadruped_urdf` writes the flat quadruped);
* otherwise a free-flyer root joint is added
  (``pin.buildModelFromUrdf(path, pin.JointModelFreeFlyer())``) and its six velocity
  coordinates are the unactuated base.

``base="free-flyer"`` or ``base="urdf"`` (with ``base_joints``) force one of them.

Contacts
--------
A point contact fixes the 3 linear rows of the frame's velocity, a flat foot all 6
(LOCAL_WORLD_ALIGNED, see :class:`~hinfwalk.model.contact_robot.Contact`). A robot whose
motion stays in the x-z plane (detected from its Jacobians) gets the planar rows:
``(0, 2)`` for a point, ``(0, 2, 4)`` for a flat foot.

The standing pose (:func:`stand`)
---------------------------------
Start from the reference configuration (the SRDF's ``standing`` / ``half_sitting``
group state when there is one, else the neutral configuration with every joint named
like a knee -- knee, KFE, calf, shank -- bent by 0.5 rad, since a straight leg is a
singular start), then solve by
Gauss-Newton with a null-space pull back to the reference:

* base level (roll = pitch = yaw = 0, or the requested pitch), base x, y kept;
* base height kept free (the reference's legs decide it) unless ``height`` is given;
* every contact frame at z = 0 with the x, y the reference gives it (relative to the
  base), and each flat foot level (its sole normal along +z).

Then the contact targets are where the feet are, the least-norm-torque statics of
:func:`~hinfwalk.model.linearize.solve_statics` is solved and every normal force must be
positive (:func:`check_standing`), else :class:`~hinfwalk.errors.RobotError`.
A user pose (``q``) skips the search but not the check.

Default uncertainty (:func:`default_urdf_uncertainty`)
-----------------------------------------------------
The flat quadruped's sampling, generalized: every body mass (and its rotational
inertia) ``+-2 %`` independently, every contact's ground position ``+-4 mm`` in x and y
(x only for a planar robot) with the base kept where it is and the legs re-solved by
inverse kinematics; statics and linearization again, the changes expressed in the
nominal bases and fitted by :func:`~hinfwalk.model.uncertainty.fit_uncertainty`.

Why +-2 % / +-4 mm and not the flat quadruped's +-3 % / +-5 mm: with the larger box
Theorem 1's LMI (15) is infeasible for go2 (the design's diagnosis: solvable with the
M blocks scaled by 0.81); the smaller box leaves a margin for go2, solo12, anymal and
talos (checked). Both are arguments (``mass_rel``, ``contact_dxy``).

One sample costs an inverse kinematics, a statics and one linearization by
:func:`~hinfwalk.model.linearize.linearize` (analytical by default; under
``linearization("fd")``, ``4 (2 nv + nu)`` KKT solves); the count is an argument
(``--samples``, default 32; docs/urdf.md gives the measured cost).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pinocchio as pin

from hinfwalk.errors import InputError
from hinfwalk.model.contact_robot import Contact, ContactRobot
from hinfwalk.model.flat_quadruped_urdf import write_flat_quadruped_urdf  # its former path
from hinfwalk.model.linear import ConstrainedLinearModel, Uncertainty
from hinfwalk.model.urdf_load import (
    DEFAULT_SOLE,
    LoadedURDF,
    contacts_for,
    load_urdf,
    read_configuration,
    read_model,
)
from hinfwalk.model.urdf_stand import check_standing, stand
from hinfwalk.model.urdf_uncertainty import default_urdf_uncertainty

__all__ = [
    "LoadedURDF",
    "load_urdf",
    "contacts_for",
    "stand",
    "check_standing",
    "urdf_robot",
    "default_urdf_uncertainty",
    "urdf_model",
    "urdf_pose_description",
    "write_flat_quadruped_urdf",
    "read_configuration",
    "read_model",
]


def urdf_robot(
    path: str | Path,
    contacts: list[str],
    contact_type: str = "point",
    *,
    q: np.ndarray | None = None,
    height: float | None = None,
    pitch: float = 0.0,
    name: str | None = None,
    sole: tuple[tuple[float, float], tuple[float, float]] | None = None,
    **load_kw,
) -> tuple[ContactRobot, np.ndarray, LoadedURDF]:
    """A URDF robot standing on its contacts: ``(robot, q0, loaded)``.

    Parameters
    ----------
    path, load_kw
        See :func:`load_urdf`.
    contacts : list of str
        Contact frame names.
    contact_type : {"point", "flat"}
    q : ndarray, optional
        The standing configuration; default: found by :func:`stand`.
    height, pitch : float
        Base height (default: free, from the reference legs) and pitch of the found pose.
    sole : ((cx, cy), (hx, hy)), optional
        A flat foot's sole in its contact frame: centre and half sizes [m] (the MuJoCo
        contact box and the centre-of-pressure check); default :data:`DEFAULT_SOLE`.
    """
    lu = load_urdf(path, **load_kw)
    if sole is None:
        sole = DEFAULT_SOLE
    (cx, cy), (hx, hy) = sole
    if not (hx > 0 and hy > 0):
        raise InputError(f"the sole's half sizes must be positive; got {(hx, hy)}")
    robot = ContactRobot(
        lu.model,
        contacts_for(list(contacts), contact_type, lu.planar),
        lu.actuated,
        name or lu.model.name,
        {
            "urdf": str(path),
            "base": lu.base_kind,
            "reference": lu.reference,
            "contact_type": contact_type,
            "mass": float(sum(i.mass for i in lu.model.inertias)),
            # what rebuilds this robot from model.json (the robot engines need it)
            "load": _load_record(load_kw),
            "soles": {"center": [float(cx), float(cy)], "half_size": [float(hx), float(hy)]},
        },
    )
    if q is None:
        q0 = stand(lu, robot, height=height, pitch=pitch)
        found = "found: base level, contacts at z = 0 (flat feet level), nearest the reference"
    else:
        q0 = np.asarray(q, dtype=float).ravel()
        if q0.shape != (robot.nq,):
            raise InputError(f"the pose q needs {robot.nq} entries; got {q0.size}")
        found = "given by the user"
    feet = robot.contact_positions(q0)
    rots = [M.rotation.copy() for M in robot.frame_placements(q0)]
    robot = robot.with_contacts(
        [Contact(c.frame, c.rows, f, R) for c, f, R in zip(robot.contacts, feet, rots, strict=True)]
    )
    robot.parameters["pose_source"] = found
    return robot, q0, lu


def _load_record(load_kw: dict) -> dict:
    """The :func:`load_urdf` arguments as plain JSON data (``model.json``'s ``load``)."""
    srdf = load_kw.get("srdf")
    return {
        "base": load_kw.get("base", "auto"),
        "base_joints": list(load_kw.get("base_joints") or []) or None,
        "srdf": None if srdf is None else str(srdf),
        "reference": load_kw.get("reference"),
        "locked_joints": list(load_kw.get("locked_joints") or ()),
        "overrides": {k: float(v) for k, v in (load_kw.get("overrides") or {}).items()},
        "extra_frames": {
            k: [str(par), [float(x) for x in xyz]]
            for k, (par, xyz) in (load_kw.get("extra_frames") or {}).items()
        },
    }




def urdf_pose_description(robot: ContactRobot, q0: np.ndarray, lu: LoadedURDF) -> dict:
    """World-frame pose for ``model.json``: base placement, contact placements, q with names."""
    model, data = robot.model, robot.data
    pin.framesForwardKinematics(model, data, q0)
    Mb = data.oMi[lu.base_joint]
    coords = []
    for jid in range(1, model.njoints):
        j = model.joints[jid]
        nm = model.names[jid]
        coords += [nm] if j.nq == 1 else [f"{nm}[{k}]" for k in range(j.nq)]
    return {
        "base": Mb.translation.tolist(),
        "base_rotation": Mb.rotation.tolist(),
        "pitch": float(np.arctan2(-Mb.rotation[2, 0], Mb.rotation[2, 2])),
        "contacts": {
            c.frame: data.oMf[fid].translation.tolist()
            for c, fid in zip(robot.contacts, robot.frame_ids, strict=True)
        },
        "feet": [data.oMf[fid].translation.tolist() for fid in robot.frame_ids],
        "center_of_mass": pin.centerOfMass(model, data, q0).tolist(),
        "q": [float(v) for v in q0],
        "coordinates": coords,
    }


def urdf_model(
    path: str | Path,
    contacts: list[str],
    contact_type: str = "point",
    *,
    q: np.ndarray | None = None,
    height: float | None = None,
    pitch: float = 0.0,
    name: str | None = None,
    uncertainty: str | Uncertainty | None = "default",
    samples: int = 32,
    seed: int = 0,
    **load_kw,
) -> ConstrainedLinearModel:
    """The :class:`ConstrainedLinearModel` of a URDF robot standing on ``contacts``.

    The pose is :func:`urdf_robot`'s, the model
    :func:`~hinfwalk.model.linearize.linear_model_from_robot`'s (the same code as the
    flat quadruped); ``uncertainty="default"`` fits :func:`default_urdf_uncertainty`
    with ``samples`` samples, ``None`` gives none, an :class:`Uncertainty` is used as is.

    Raises
    ------
    RobotError
        If no standing pose is found or the pose cannot stand (a normal force <= 0).
    """
    from hinfwalk.model.linearize import linear_model_from_robot

    robot, q0, lu = urdf_robot(
        path, contacts, contact_type, q=q, height=height, pitch=pitch, name=name, **load_kw
    )
    st = check_standing(robot, q0)
    if isinstance(uncertainty, str):
        if uncertainty != "default":
            raise InputError(
                f"uncertainty must be 'default', None or an Uncertainty; got {uncertainty!r}"
            )
        unc, info = default_urdf_uncertainty(robot, q0, lu, count=samples, seed=seed)
    else:
        unc, info = uncertainty, {"source": "user" if uncertainty is not None else "none"}
    return linear_model_from_robot(
        robot,
        q0,
        uncertainty=unc,
        pose=urdf_pose_description(robot, q0, lu),
        extra_parameters={
            "uncertainty": info,
            "normal_forces": [float(f[2]) for f in st.forces],
        },
    )
