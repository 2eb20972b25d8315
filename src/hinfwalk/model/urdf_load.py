"""Reading a URDF: the multibody model, its base (free flyer or the URDF's own
unactuated joints), its reference configuration, its contacts (see
:mod:`hinfwalk.model.urdf`)."""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pinocchio as pin

from hinfwalk.errors import InputError
from hinfwalk.model.contact_robot import Contact

#: Jacobians at the frame's origin in world-aligned axes (the contact rows are world x, y, z).
LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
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


def is_planar(model: pin.Model, q: np.ndarray) -> bool:
    """Whether no velocity moves any frame out of the x-z plane (rows y, wx, wz all zero)."""
    data = model.createData()
    pin.computeJointJacobians(model, data, q)
    for jid in range(1, model.njoints):
        Jj = pin.getJointJacobian(model, data, jid, LWA)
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
        model, q_ref, ref_name, actuated, base, base_joint, is_planar(model, q_ref), path, q_feet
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

