"""One way from a linear model to its robot: the :class:`ContactRobot` behind a model.

The robot engines (nonlinear, MuJoCo), the scenarios and the report rebuild the
multibody robot a :class:`~hinfwalk.model.linear.ConstrainedLinearModel` was linearized
from with :func:`robot_from_model`:

* the built-in flat quadruped from its recorded parameters and pose
  (:func:`~hinfwalk.model.flat_quadruped.flat_quadruped_robot`), checked against the
  model's ``x0``;
* a URDF robot from ``model.parameters``: the file (``urdf``), the
  :func:`~hinfwalk.model.urdf.load_urdf` arguments (``load``; a model written before
  they were recorded: its built-in robot's, or a free-flyer base) and the contacts
  (frames, rows, targets), checked against the rebuilt robot's pose.

:func:`true_robot` is the robot a scenario runs: its true physical parameters and its
contacts displaced from the modelled ones.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pinocchio as pin

from hinfwalk.errors import InputError
from hinfwalk.model import robots
from hinfwalk.model.contact_robot import Contact, ContactRobot
from hinfwalk.model.flat_quadruped import (
    FlatQuadrupedParams,
    Pose,
    build_flat_quadruped,
    flat_quadruped_robot,
)
from hinfwalk.model.linear import ConstrainedLinearModel
from hinfwalk.model.urdf import DEFAULT_SOLE, load_urdf

__all__ = [
    "BASE_MASS_FACTOR",
    "is_flat_quadruped",
    "flat_params",
    "flat_pose",
    "scaled_base",
    "robot_from_model",
    "true_robot",
    "robot_soles",
    "default_torque_limit",
]


#: Scenario parameter of a URDF robot's mismatch: true / modelled base mass (and inertia).
BASE_MASS_FACTOR = "base_mass_factor"


def is_flat_quadruped(model) -> bool:
    """Whether ``model`` is the built-in flat quadruped's (its parameters and pose)."""
    p = model.parameters or {}
    return model.name == "flat-quadruped" and all(k in p for k in ("l1", "m1", "l2", "m2",
                                                                    "pose"))


def flat_params(model, params: dict | None = None) -> FlatQuadrupedParams:
    """The flat quadruped's physical parameters recorded in a model, ``params`` replacing some.

    Raises
    ------
    InputError
        If the model is not the built-in flat quadruped's, naming what is missing.
    """
    p = model.parameters or {}
    need = ("l1", "m1", "l2", "m2")
    if model.name != "flat-quadruped" or any(k not in p for k in need) or "pose" not in p:
        raise InputError(
            f"the nonlinear and MuJoCo engines simulate the built-in flat quadruped; model "
            f"{model.name!r} has no flat-quadruped parameters/pose (use --engine linear, or a "
            "model.json written by 'hinfwalk model flat-quadruped')"
        )
    vals = {k: float(p[k]) for k in need}
    vals["gravity"] = float(p.get("gravity", 9.81))
    if params:
        vals.update({k: float(v) for k, v in params.items()})
    return FlatQuadrupedParams(**vals)


def flat_pose(model) -> Pose:
    """The standing pose of the flat quadruped recorded in ``model.parameters['pose']``."""
    pd = dict(model.parameters["pose"])
    feet = pd.get("feet_x")
    return Pose(
        height=float(pd.get("height", 0.45)),
        pitch=float(pd.get("pitch", 0.0)),
        feet_x=None if feet is None else (float(feet[0]), float(feet[1])),
        knees=tuple(pd.get("knees", ("forward", "backward"))),
        body_x=float(pd.get("body_x", 0.0)),
    )


def scaled_base(robot: ContactRobot, factor: float) -> ContactRobot:
    """The robot with its base body's mass and rotational inertia times ``factor``."""
    if not (factor > 0 and math.isfinite(factor)):
        raise InputError(f"{BASE_MASS_FACTOR} must be positive; got {factor}")
    m2 = robot.model.copy()
    # the base body: the first joint with unactuated velocities (free flyer or URDF base)
    jb = next(j for j in range(1, m2.njoints)
              if m2.joints[j].nv and not robot.actuated[m2.joints[j].idx_v])
    while any(m2.parents[k] == jb and not robot.actuated[m2.joints[k].idx_v]
              for k in range(1, m2.njoints) if m2.joints[k].nv):
        jb = next(k for k in range(1, m2.njoints)
                  if m2.parents[k] == jb and m2.joints[k].nv and
                  not robot.actuated[m2.joints[k].idx_v])
    In = m2.inertias[jb]
    m2.inertias[jb] = pin.Inertia(In.mass * factor, In.lever.copy(), In.inertia * factor)
    return ContactRobot(m2, robot.contacts, robot.actuated, robot.name, robot.parameters)


def robot_from_model(model, params: dict | None = None) -> tuple[ContactRobot, np.ndarray]:
    """The modelled robot (contacts at the modelled targets) of a model.

    The built-in flat quadruped is rebuilt from its parameters and pose, a URDF robot
    from the URDF and the contacts recorded in ``model.parameters`` (see the module
    docstring). Returns ``(robot, q0)`` with ``q0`` the model's equilibrium
    configuration. ``params``: the true physical parameters
    (flat quadruped: ``l1, m1, l2, m2, gravity``; URDF robot: ``base_mass_factor``).

    Raises
    ------
    InputError
        If the model has no robot behind it (a bare matrices model), naming what is missing.
    """
    if not is_flat_quadruped(model):
        if model.name == "flat-quadruped" and "urdf" not in (model.parameters or {}):
            flat_params(model)  # its own message: which flat-quadruped fields are missing
        robot, q0 = _urdf_robot(model)
        if params:
            bad = set(params) - {BASE_MASS_FACTOR}
            if bad:
                raise InputError(
                    f"a URDF robot's true parameters are {BASE_MASS_FACTOR!r}; got "
                    f"{', '.join(sorted(bad))}"
                )
            robot = scaled_base(robot, float(params[BASE_MASS_FACTOR]))
        return robot, q0
    p = flat_params(model, None)
    robot, q0 = flat_quadruped_robot(flat_pose(model), p)
    if model.x0 is not None:
        qm = np.asarray(model.x0, dtype=float)[robot.nv :]
        if qm.shape == q0.shape and np.max(np.abs(qm - q0)) > 1e-9:
            raise InputError(
                "the model's x0 does not match its pose (the robot rebuilt from the pose stands "
                f"at q = {np.round(q0, 6).tolist()}, model.x0 has {np.round(qm, 6).tolist()})"
            )
    if params:
        true_model = build_flat_quadruped(flat_params(model, params))
        robot = ContactRobot(true_model, robot.contacts, robot.actuated, robot.name,
                             robot.parameters)
    return robot, q0


def _urdf_robot(model: ConstrainedLinearModel) -> tuple[ContactRobot, np.ndarray]:
    """The :class:`ContactRobot` a URDF model was linearized from, and its ``q0``.

    Read from ``model.parameters``: ``urdf`` (the file), ``load`` (the :func:`load_urdf`
    arguments: base, SRDF, locked joints, reference overrides, added frames) and
    ``contacts`` (frames, constrained rows, targets); ``q0`` is ``model.x0``'s
    configuration block. A model written before ``load`` was recorded is rebuilt from
    its built-in robot name, or from the URDF with a free-flyer base.

    Raises
    ------
    InputError
        If the model has no URDF behind it (a bare matrices model), the URDF is gone, or
        the rebuilt robot does not match the model (sizes, contact targets).
    """
    p = dict(model.parameters or {})
    missing = [k for k in ("urdf", "contacts") if k not in p]
    if missing or model.x0 is None or model.N is None or model.u0 is None:
        what = ", ".join(
            [f"parameters.{k}" for k in missing]
            + [k for k in ("x0", "N", "u0") if getattr(model, k) is None]
        )
        raise InputError(
            f"model {model.name!r} has no robot behind it (missing {what}): the nonlinear and "
            "MuJoCo engines rebuild the robot (the built-in flat quadruped, or the URDF a model "
            "was made from); write the model with 'hinfwalk model <robot>' or 'hinfwalk model "
            "urdf PATH --contacts ...', or use --engine linear"
        )
    load_kw = p.get("load")
    if load_kw is None:
        if model.name in robots.ROBOTS:
            _, load_kw = robots.load_arguments(model.name)
            load_kw.pop("sole")
        else:
            load_kw = {"base": p.get("base", "auto")}
    else:
        load_kw = dict(load_kw)
        load_kw["extra_frames"] = {
            k: (par, tuple(xyz)) for k, (par, xyz) in (load_kw.get("extra_frames") or {}).items()
        }
        load_kw = {k: v for k, v in load_kw.items() if v is not None}
    urdf = p["urdf"]
    if not Path(urdf).is_file():
        raise InputError(
            f"model {model.name!r} was made from {urdf}, which is not there any more: "
            "rebuild the model on this machine ('hinfwalk model ...')"
        )
    lu = load_urdf(urdf, **load_kw)
    nv = lu.model.nv
    x0 = np.asarray(model.x0, dtype=float)
    if x0.size != nv + lu.model.nq:
        raise InputError(
            f"model {model.name!r}: x0 has {x0.size} entries but the robot rebuilt from {urdf} "
            f"has nv + nq = {nv} + {lu.model.nq}"
        )
    q0 = x0[nv:].copy()
    contacts = []
    robot = ContactRobot(
        lu.model,
        [Contact(c["frame"], tuple(c["rows"]), np.asarray(c["target"], float))
         for c in p["contacts"]],
        lu.actuated,
        model.name,
        {k: v for k, v in p.items() if k in ("urdf", "base", "reference", "contact_type",
                                             "mass", "load", "soles", "builtin")},
    )
    for c, M in zip(robot.contacts, robot.frame_placements(q0), strict=True):
        if np.max(np.abs(M.translation - c.target)) > 1e-6:
            raise InputError(
                f"model {model.name!r}: contact '{c.frame}' is at {M.translation.round(6)} in the "
                f"rebuilt robot's pose but the model has its target at {c.target.round(6)}: the "
                "URDF changed since the model was made"
            )
        contacts.append(Contact(c.frame, c.rows, M.translation.copy(), M.rotation.copy()))
    if robot.nu != model.n_input:
        raise InputError(
            f"model {model.name!r} has {model.n_input} inputs, the rebuilt robot {robot.nu} motors"
        )
    return robot.with_contacts(contacts), q0



def true_robot(model, offset: np.ndarray, params: dict | None = None) -> tuple[ContactRobot,
                                                                                np.ndarray]:
    """The true robot: true parameters, contact targets = modelled + ``offset``.

    ``offset`` stacks the constrained rows of each contact (``[dx, dz]`` per foot of the
    flat quadruped; a flat foot's angular rows are a world rotation vector).
    Returns ``(robot, q0)`` with ``q0`` the *modelled* equilibrium (the controller's
    reference; it need not satisfy the true constraints).
    """
    robot, q0 = robot_from_model(model, params)
    offset = np.asarray(offset, dtype=float).ravel()
    if offset.shape != (robot.n_constraints,):
        raise InputError(
            f"contact offset must have {robot.n_constraints} entries; got {offset.size}"
        )
    contacts, i = [], 0
    for c in robot.contacts:
        tgt = np.array(c.target, dtype=float)
        rot = np.zeros(3)
        for row in c.rows:
            if row < 3:
                tgt[row] += offset[i]
            else:  # a flat foot's orientation rows: a world rotation vector
                rot[row - 3] += offset[i]
            i += 1
        R = pin.exp3(rot) @ np.asarray(c.target_rotation, dtype=float)
        contacts.append(Contact(c.frame, c.rows, tgt, R))
    return robot.with_contacts(contacts), q0


def robot_soles(robot: ContactRobot) -> list:
    """Per contact ``(R, center, half)`` of a flat foot's sole (``None`` for a point)."""
    so = robot.parameters.get("soles") or {}
    c = np.asarray(so.get("center", DEFAULT_SOLE[0]), dtype=float)
    h = np.asarray(so.get("half_size", DEFAULT_SOLE[1]), dtype=float)
    return [(np.asarray(k.target_rotation), c, h) if k.kind == "flat" else None
            for k in robot.contacts]


def default_torque_limit(robot: ContactRobot, model) -> np.ndarray | None:
    """The motors' effort limits of a URDF robot (``None``: the flat quadruped, unlimited).

    Joints whose URDF gives no (or a non-finite) effort limit are unlimited (``inf``).
    """
    if is_flat_quadruped(model):
        return None
    eff = np.asarray(robot.model.effortLimit, dtype=float)[robot.actuated]
    eff = np.where(np.isfinite(eff) & (eff > 0) & (eff < 1e300), eff, np.inf)
    return None if np.all(np.isinf(eff)) else eff
