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

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pinocchio as pin

from hinfwalk.errors import InputError, RobotError
from hinfwalk.model.contact_robot import Contact, ContactRobot
from hinfwalk.model.flat_quadruped_urdf import write_flat_quadruped_urdf  # its former path
from hinfwalk.model.linear import ConstrainedLinearModel, Uncertainty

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

_LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
#: A flat foot's sole when the robot does not give one: centre and half sizes in the
#: contact frame [m] (a 20 cm x 10 cm sole centred on the frame).
DEFAULT_SOLE = ((0.0, 0.0), (0.1, 0.05))
_REFERENCE_NAMES = ("standing", "half_sitting", "stand", "home", "default")


@dataclass
class LoadedURDF:
    """A Pinocchio model read from a URDF, with what the project needs to know about it.

    Attributes
    ----------
    model : pinocchio.Model
    q_ref : ndarray, shape (nq,)
        Reference configuration (SRDF group state or neutral).
    reference : str
        Where ``q_ref`` came from.
    actuated : ndarray of bool, shape (nv,)
    base_kind : str
        ``"free-flyer"`` or ``"urdf"`` (base joints written in the URDF).
    base_joint : int
        Pinocchio joint id whose placement is the base's.
    planar : bool
        Whether every motion stays in the world x-z plane.
    path : str
    q_feet : ndarray or None
        Configuration whose contact x, y the standing pose keeps (default ``q_ref``; the
        straight neutral configuration when the knees were bent by the heuristic).
    """

    model: pin.Model
    q_ref: np.ndarray
    reference: str
    actuated: np.ndarray
    base_kind: str
    base_joint: int
    planar: bool
    path: str
    q_feet: np.ndarray | None = None


def read_model(path: str, free_flyer: bool) -> pin.Model:
    """The Pinocchio model of a URDF file, with a free-flyer root joint or as written.

    Raises
    ------
    InputError
        If Pinocchio cannot read the file.
    """
    try:
        if free_flyer:
            return pin.buildModelFromUrdf(path, pin.JointModelFreeFlyer())
        return pin.buildModelFromUrdf(path)
    except (RuntimeError, ValueError) as exc:
        raise InputError(f"cannot read the URDF {path}: {exc}") from None


def _leading_zero_effort_joints(model: pin.Model) -> list[int]:
    """Ids of the chain of joints from the root whose effort limits are all 0."""
    out = []
    parent = 0
    for jid in range(1, model.njoints):
        if model.parents[jid] != parent:
            break
        j = model.joints[jid]
        lim = model.effortLimit[j.idx_v : j.idx_v + j.nv]
        if j.nv == 0 or np.any(lim != 0):
            break
        out.append(jid)
        parent = jid
    return out


def _is_planar(model: pin.Model, q: np.ndarray) -> bool:
    """Whether no velocity moves any frame out of the x-z plane (rows y, wx, wz all zero)."""
    data = model.createData()
    pin.computeJointJacobians(model, data, q)
    for jid in range(1, model.njoints):
        Jj = pin.getJointJacobian(model, data, jid, _LWA)
        if np.abs(Jj[[1, 3, 5], :]).max() > 1e-12:
            return False
    return True


def read_configuration(path: str, model: pin.Model) -> np.ndarray:
    """A configuration from a file: a JSON list (or ``{"q": [...]}``) or plain numbers.

    Raises
    ------
    InputError
        If the file cannot be read or does not hold ``nq`` finite numbers.
    """
    try:
        text = Path(path).read_text()
    except OSError as exc:
        raise InputError(f"cannot read the configuration file {path}: {exc.strerror}") from None
    try:
        data = json.loads(text)
        if isinstance(data, dict):
            data = data.get("q", data.get("pose", {}).get("q") if "pose" in data else None)
        q = np.asarray(data, dtype=float).ravel()
    except (json.JSONDecodeError, TypeError, ValueError):
        try:
            q = np.array([float(t) for t in text.replace(",", " ").split()])
        except ValueError:
            raise InputError(
                f"{path}: a configuration is a JSON list of {model.nq} numbers or {model.nq} "
                "whitespace-separated numbers"
            ) from None
    if q.shape != (model.nq,) or not np.all(np.isfinite(q)):
        raise InputError(
            f"{path}: the configuration needs {model.nq} finite numbers (nq of this model, "
            f"free-flyer base as x y z qx qy qz qw first); got {q.size}"
        )
    if model.joints[1].shortname() == "JointModelFreeFlyer":
        quat = q[3:7]
        nrm = np.linalg.norm(quat)
        if abs(nrm - 1) > 1e-6:
            raise InputError(f"{path}: the base quaternion (entries 4..7) must be unit; |q|={nrm}")
    return q


_KNEE_WORDS = ("knee", "kfe", "calf", "shank")


def _bend_knees(model: pin.Model, q: np.ndarray, angle: float = 0.5) -> np.ndarray:
    """Bend every 1-DoF joint named like a knee (knee, KFE, calf, shank) by ``angle``.

    The sign is the one the joint limits allow (+ unless the upper limit is <= 0): a
    straight leg is a kinematic singularity from which the standing search cannot lower
    the base.
    """
    q = q.copy()
    for jid in range(1, model.njoints):
        j = model.joints[jid]
        if j.nq != 1 or not any(w in model.names[jid].lower() for w in _KNEE_WORDS):
            continue
        lo, hi = model.lowerPositionLimit[j.idx_q], model.upperPositionLimit[j.idx_q]
        sign = -1.0 if hi <= 0 < angle else 1.0
        q[j.idx_q] = np.clip(sign * angle, lo, hi) if lo < hi else sign * angle
    return q


def load_urdf(
    path: str | Path,
    *,
    base: str = "auto",
    base_joints: list[str] | None = None,
    srdf: str | Path | None = None,
    reference: str | None = None,
    locked_joints: list[str] | tuple[str, ...] = (),
    overrides: dict[str, float] | None = None,
    extra_frames: dict[str, tuple[str, tuple[float, float, float]]] | None = None,
) -> LoadedURDF:
    """Read a URDF as a floating-base Pinocchio model (see the module docstring for ``base``).

    Parameters
    ----------
    path : str or Path
        The URDF. Meshes are not needed (only the kinematics and the inertias are read).
    base : {"auto", "free-flyer", "urdf"}
    base_joints : list of str, optional
        With ``base="urdf"``: names of the URDF joints that form the unactuated base
        (default: the leading joints with effort limit 0).
    srdf : str or Path, optional
        SRDF with group states; ``reference`` names the one to start from (default: the
        first of standing, half_sitting, stand, home, default that exists).
    locked_joints : list of str
        Joints frozen at the reference configuration (``pin.buildReducedModel``); their
        bodies' inertias stay with their parents (e.g. a humanoid's arms).
    overrides : dict, optional
        Joint values set in the reference configuration (for robots without an SRDF).
    extra_frames : dict, optional
        ``{name: (parent_frame, (x, y, z))}``: frames added at an offset from an existing
        one (e.g. a sole below an ankle).

    Raises
    ------
    InputError
        If the file is missing or unreadable, or a named joint / group state is unknown.
    """
    path = str(path)
    if not Path(path).is_file():
        raise InputError(f"URDF file not found: {path}")
    if base not in ("auto", "free-flyer", "urdf"):
        raise InputError(f"base must be 'auto', 'free-flyer' or 'urdf'; got {base!r}")
    plain = None
    if base in ("auto", "urdf"):
        plain = read_model(path, free_flyer=False)
        zero = _leading_zero_effort_joints(plain)
        if base_joints:
            ids = []
            for nm in base_joints:
                if not plain.existJointName(nm):
                    raise InputError(f"base joint '{nm}' is not in {path}")
                ids.append(plain.getJointId(nm))
            zero = ids
        if base == "urdf" and not zero:
            raise InputError(
                f"{path}: no base joints: give base_joints, or mark the base joints of the URDF "
                'with <limit effort="0" .../>'
            )
        if base == "auto":
            base = "urdf" if zero else "free-flyer"
    if base == "urdf":
        model = plain
        actuated = np.ones(model.nv, dtype=bool)
        for jid in zero:
            j = model.joints[jid]
            actuated[j.idx_v : j.idx_v + j.nv] = False
        base_joint = max(zero)
    else:
        model = read_model(path, free_flyer=True)
        actuated = np.ones(model.nv, dtype=bool)
        actuated[:6] = False
        base_joint = 1

    q_ref = pin.neutral(model)
    ref_name = "neutral configuration"
    if srdf is not None:
        if not Path(srdf).is_file():
            raise InputError(f"SRDF file not found: {srdf}")
        try:
            pin.loadReferenceConfigurations(model, str(srdf), False)
        except (RuntimeError, ValueError) as exc:
            raise InputError(f"cannot read the SRDF {srdf}: {exc}") from None
        states = {kv.key(): np.array(kv.data()) for kv in model.referenceConfigurations}
        if reference is not None:
            if reference not in states:
                raise InputError(
                    f"group state '{reference}' is not in {srdf}; it has: {', '.join(states)}"
                )
            pick = reference
        else:
            pick = next((nm for nm in _REFERENCE_NAMES if nm in states), None)
            pick = pick or (next(iter(states)) if states else None)
        if pick is not None:
            q_ref = states[pick].copy()
            ref_name = f"SRDF group state '{pick}'"
    elif reference is not None:
        raise InputError("a reference configuration name needs an SRDF (--srdf)")
    q_feet = None
    if ref_name == "neutral configuration":
        q_feet = q_ref.copy()
        q_ref = _bend_knees(model, q_ref)
        ref_name = "neutral configuration with knees bent 0.5 rad"
    for nm, val in (overrides or {}).items():
        if not model.existJointName(nm):
            raise InputError(f"joint '{nm}' (in the reference overrides) is not in {path}")
        q_ref[model.joints[model.getJointId(nm)].idx_q] = val
    if overrides:
        ref_name += " with joint overrides"

    if locked_joints:
        ids = []
        for nm in locked_joints:
            if not model.existJointName(nm):
                raise InputError(f"locked joint '{nm}' is not in {path}")
            ids.append(model.getJointId(nm))
        keep_names = [model.names[j] for j in range(1, model.njoints) if j not in ids]
        reduced = pin.buildReducedModel(model, ids, q_ref)
        q_red = pin.neutral(reduced)
        act_red = np.ones(reduced.nv, dtype=bool)
        for nm in keep_names:
            jf, jr = model.joints[model.getJointId(nm)], reduced.joints[reduced.getJointId(nm)]
            q_red[jr.idx_q : jr.idx_q + jr.nq] = q_ref[jf.idx_q : jf.idx_q + jf.nq]
            act_red[jr.idx_v : jr.idx_v + jr.nv] = actuated[jf.idx_v : jf.idx_v + jf.nv]
        base_joint = reduced.getJointId(model.names[base_joint])
        if q_feet is not None:
            q_feet = _reduce_q(model, reduced, q_feet, keep_names)
        model, q_ref, actuated = reduced, q_red, act_red
        ref_name += f", {len(ids)} joints locked"
    for nm, (parent, xyz) in (extra_frames or {}).items():
        if not model.existFrame(parent):
            raise InputError(f"frame '{parent}' (parent of the new frame '{nm}') is not in {path}")
        pf = model.frames[model.getFrameId(parent)]
        place = pf.placement * pin.SE3(np.eye(3), np.asarray(xyz, dtype=float))
        model.addFrame(
            pin.Frame(nm, pf.parentJoint, model.getFrameId(parent), place, pin.FrameType.OP_FRAME)
        )
    model.name = model.name or Path(path).stem
    return LoadedURDF(
        model, q_ref, ref_name, actuated, base, base_joint, _is_planar(model, q_ref), path, q_feet
    )


def _reduce_q(full: pin.Model, reduced: pin.Model, q: np.ndarray, names: list[str]):
    out = pin.neutral(reduced)
    for nm in names:
        jf, jr = full.joints[full.getJointId(nm)], reduced.joints[reduced.getJointId(nm)]
        out[jr.idx_q : jr.idx_q + jr.nq] = q[jf.idx_q : jf.idx_q + jf.nq]
    return out


def contacts_for(
    frames: list[str], contact_type: str, planar: bool, targets: np.ndarray | None = None
) -> list[Contact]:
    """Contacts at ``frames``: point (3 rows; 2 if planar) or flat (6 rows; 3 if planar)."""
    if contact_type not in ("point", "flat"):
        raise InputError(f"contact type must be 'point' or 'flat'; got {contact_type!r}")
    if not frames:
        raise InputError("name at least one contact frame (--contacts FRAME [FRAME ...])")
    if planar:
        rows = (0, 2) if contact_type == "point" else (0, 2, 4)
    else:
        rows = (0, 1, 2) if contact_type == "point" else (0, 1, 2, 3, 4, 5)
    tg = np.zeros((len(frames), 3)) if targets is None else np.asarray(targets, dtype=float)
    return [Contact(f, rows, tg[i].copy()) for i, f in enumerate(frames)]


def _rot_y(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])


def _gauss_newton(robot: ContactRobot, q: np.ndarray, q_ref: np.ndarray, tasks, what: str):
    """Solve ``e(q) = 0`` (stacked ``tasks``) nearest ``q_ref``: Gauss-Newton + null-space pull."""
    model, data = robot.model, robot.data
    err = np.inf
    for _ in range(200):
        pin.computeJointJacobians(model, data, q)
        pin.updateFramePlacements(model, data)
        es, Js = zip(*(t(model, data) for t in tasks), strict=True)
        e, J = np.concatenate(es), np.vstack(Js)
        Jp = np.linalg.pinv(J, rcond=1e-10)
        pull = robot.difference(q, q_ref)
        dq = -Jp @ e + (pull - Jp @ (J @ pull))
        err = float(np.abs(e).max())
        if err < 1e-11 and np.abs(dq).max() < 1e-10:
            return q
        step = dq
        big = np.abs(step).max()
        if big > 0.3:
            step = step * (0.3 / big)
        q = robot.integrate(q, step)
    if err < 1e-9:
        return q
    hint = ""
    if J.shape[0] > np.linalg.matrix_rank(J):
        hint = (
            f" ({J.shape[0]} conditions, only {np.linalg.matrix_rank(J)} independent: e.g. flat "
            "feet need legs that can level them -- use point contacts)"
        )
    raise RobotError(
        f"{what}: inverse kinematics did not converge (largest residual {err:.3g} after 200 "
        f"iterations){hint}; the pose is out of reach: change the height, the reference "
        "configuration or the contacts, or give the pose with --q"
    )


def _base_tasks(lu: LoadedURDF, R_target, p_target, pos_rows):
    jb = lu.base_joint

    def orient(model, data):
        R = data.oMi[jb].rotation
        e = pin.log3(R @ R_target.T)  # world-frame rotation from the target to R
        Jw = pin.getJointJacobian(model, data, jb, _LWA)[3:]
        return e, Jw

    def pos(model, data):
        p = data.oMi[jb].translation
        Jv = pin.getJointJacobian(model, data, jb, _LWA)[:3]
        return (p - p_target)[pos_rows], Jv[pos_rows]

    return [orient, pos] if pos_rows else [orient]


def _level_contact_tasks(robot: ContactRobot, feet_xy: np.ndarray, planar: bool):
    tasks = []
    rows = [0, 2] if planar else [0, 1, 2]
    for c, fid, xy in zip(robot.contacts, robot.frame_ids, feet_xy, strict=True):

        def height(model, data, fid=fid, xy=xy):
            p = data.oMf[fid].translation
            J = pin.getFrameJacobian(model, data, fid, _LWA)
            return (p - np.array([xy[0], xy[1], 0.0]))[rows], J[rows]

        tasks.append(height)
        if 4 in c.rows:  # a flat foot (spatial: rows 0..5, planar: 0, 2, 4)

            def level(model, data, fid=fid):
                zf = data.oMf[fid].rotation[:, 2]
                axis = np.cross(zf, [0.0, 0.0, 1.0])
                s = np.linalg.norm(axis)
                ang = np.arctan2(s, zf[2])
                w = axis / s * ang if s > 1e-15 else np.zeros(3)
                J = pin.getFrameJacobian(model, data, fid, _LWA)
                return -w[:2], J[3:5]  # rotate by w to level the sole

            tasks.append(level)
    return tasks


def stand(
    lu: LoadedURDF,
    robot: ContactRobot,
    *,
    height: float | None = None,
    pitch: float = 0.0,
) -> np.ndarray:
    """A standing configuration: base level (or pitched), contacts at z = 0, flat feet level.

    See the module docstring. Returns ``q0`` (the contacts' targets are not changed here).
    """
    q = lu.q_ref.copy()
    feet_xy = robot.contact_positions(lu.q_feet if lu.q_feet is not None else q)[:, :2]
    pin.forwardKinematics(robot.model, robot.data, q)
    p_ref = robot.data.oMi[lu.base_joint].translation.copy()
    rows = [0] if lu.planar else [0, 1]
    if height is not None:
        if height <= 0:
            raise RobotError(f"base height must be positive; got {height}")
        p_ref[2] = height
        rows = rows + [2]
    tasks = _base_tasks(lu, _rot_y(pitch), p_ref, rows) + _level_contact_tasks(
        robot, feet_xy, lu.planar
    )
    q_ref = q.copy()
    if height is not None:  # start the search at the asked height
        q = _gauss_newton(robot, q, q_ref, _base_tasks(lu, _rot_y(pitch), p_ref, rows), "base")
        q_ref = q.copy()
    return _gauss_newton(robot, q, q_ref, tasks, f"standing pose of {robot.name}")


def check_standing(robot: ContactRobot, q0: np.ndarray):
    """Least-norm-torque statics at ``q0``; every contact's normal force must push up.

    Returns
    -------
    Statics

    Raises
    ------
    RobotError
        If a normal force is not positive, naming the contact and the force.
    """
    from hinfwalk.model.linearize import solve_statics

    st = solve_statics(robot, q0)
    for c, f in zip(robot.contacts, st.forces, strict=True):
        if not f[2] > 1e-9:
            com = pin.centerOfMass(robot.model, robot.data, q0)
            feet = robot.contact_positions(q0)
            raise RobotError(
                f"{robot.name} cannot stand in this pose: contact '{c.frame}' would pull the "
                f"ground (normal force {f[2]:.3g} N); centre of mass at {np.round(com, 3).tolist()}"
                f", contacts at {np.round(feet, 3).tolist()}: move the feet around the centre of "
                "mass, change the reference configuration or give another pose"
            )
    return st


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
    planar = lu.planar if lu is not None else _is_planar(robot.model, q0)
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
        J = pin.getJointJacobian(model, data, jb, _LWA)
        e = np.concatenate(
            [M.translation - base_M.translation, pin.log3(M.rotation @ base_M.rotation.T)]
        )
        return e, J

    tasks = [base]
    for c, fid in zip(robot.contacts, robot.frame_ids, strict=True):

        def foot(model, data, c=c, fid=fid):
            M = data.oMf[fid]
            J = pin.getFrameJacobian(model, data, fid, _LWA)
            e = np.concatenate(
                [M.translation - c.target, pin.log3(M.rotation @ c.target_rotation.T)]
            )
            sel = list(c.rows)
            return e[sel], J[sel]

        tasks.append(foot)
    return _gauss_newton(robot, q0.copy(), q0, tasks, "uncertainty sample")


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
