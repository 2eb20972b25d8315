"""MJCF for any :class:`~hinfwalk.model.contact_robot.ContactRobot`, generated from its
Pinocchio model.

:func:`robot_mjcf` writes the MuJoCo model of exactly the multibody system the linear
model was linearized from and the nonlinear engine integrates:

* **kinematic tree**: one MuJoCo body per Pinocchio joint, in Pinocchio's joint order
  (so MuJoCo's ``qpos`` / ``qvel`` blocks come in the same order), placed by
  ``model.jointPlacements``; a chain of joints whose bodies carry no mass, no contact and
  sit at the identity placement (the flat quadruped's planar base ``x, z, pitch``)
  becomes one body with several joints, as MuJoCo writes a planar base;
* **joints**: a free flyer is a ``freejoint``; revolute joints (about x, y, z or an
  unaligned axis) ``hinge``, prismatic ones ``slide`` with the same axis; position
  limits where the URDF gives finite ones (``range``); no damping, friction or armature
  (Pinocchio's model has none either);
* **masses and inertias**: ``model.inertias`` (mass, centre of mass, full rotational
  inertia in the joint frame, ``fullinertia``) -- locked joints of a reduced model
  (a humanoid's arms) are already merged into their parents;
* **motors**: a ``motor`` (gear 1) on every actuated velocity coordinate, in the order of
  the model's inputs, ``ctrlrange`` the URDF's effort limit (or the ``torque_limit``
  given); the unactuated base has none;
* **ground**: a plane, friction ``mu`` (``condim = 3``, elliptic cone), the contact
  parameters of this module (:data:`SOLREF`, :data:`SOLIMP`, :data:`MARGIN`,
  :data:`IMPRATIO`, :data:`NOSLIP_ITERATIONS`; the reasons for each are in
  :mod:`hinfwalk.simulate.mujoco_sim`), shared with the flat quadruped's own MJCF;
* **collision model = the contacts only**: a sphere of radius :data:`FOOT_RADIUS`
  centred on each point contact's frame, a thin box the size of the sole under each
  flat foot (its bottom face :data:`FOOT_RADIUS` below the sole frame, so that every
  contact geometry touches a ground plane at ``z_low - FOOT_RADIUS``, as in the shipped
  flat-quadruped file); a contact standing higher than the lowest gets a step under
  it. Nothing else collides (no self-collision, no knee on the ground);
* **visuals**: the URDF's ``<visual>`` meshes that MuJoCo reads (STL, OBJ), attached by
  their link frames; others (COLLADA ``.dae``) are left out and a thin capsule from
  each body to its children is drawn instead. Visual geometry has no mass and no
  contact (``group 2``, ``contype = conaffinity = 0``).

:class:`MJCFMap` maps states and forces between Pinocchio (``q``: free flyer
``[p, quat xyzw]``, ``v``: base linear velocity in the base frame) and MuJoCo
(``qpos``: ``[p, quat wxyz]``, ``qvel``: linear velocity in the world frame), joint by
joint through their names.
"""

from __future__ import annotations

import re
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pinocchio as pin

from hinfwalk.errors import InputError
from hinfwalk.model.contact_robot import ContactRobot
from hinfwalk.model.rebuild import robot_soles

__all__ = [
    "FOOT_RADIUS",
    "SOLE_HALF_HEIGHT",
    "TIMESTEP",
    "SOLREF",
    "SOLIMP",
    "IMPRATIO",
    "NOSLIP_ITERATIONS",
    "MARGIN",
    "mjcf_name",
    "robot_mjcf",
    "MJCFMap",
    "mjcf_map",
]

#: Radius of a point contact's sphere [m] (the shipped flat quadruped's).
FOOT_RADIUS = 0.0002
#: MuJoCo's physics step [s] (``implicitfast``).
TIMESTEP = 0.0005
#: Contact ``solref``: a critically damped contact with a 4 ms time constant.
SOLREF = (0.004, 1.0)
#: Contact ``solimp``: impedance 0.99 beyond 1 mm of penetration.
SOLIMP = (0.95, 0.99, 0.001)
#: ``impratio`` of the elliptic friction cone.
IMPRATIO = 10.0
#: No-slip post-processing iterations (no creep of a foot inside the cone).
NOSLIP_ITERATIONS = 20
#: Contact margin [m]: a foot resting exactly on the surface (distance 0 up to round-off)
#: is detected; the contact surface is raised by this much (10 micrometres).
MARGIN = 1e-5
#: Half height of a flat foot's contact box [m].
SOLE_HALF_HEIGHT = 0.005
_MESH_EXT = (".stl", ".obj")


def _f(x: float) -> str:
    return f"{float(x):.12g}"


def _v(a) -> str:
    return " ".join(_f(x) for x in np.asarray(a, dtype=float).ravel())


def _quat(R: np.ndarray) -> str:
    """MuJoCo ``quat`` (w x y z) of a rotation matrix."""
    q = pin.Quaternion(np.asarray(R, dtype=float))
    q.normalize()
    return _v([q.w, q.x, q.y, q.z])


def _joint_axis(jm) -> tuple[str, np.ndarray] | None:
    """``(mjcf type, axis)`` of a 1-DoF Pinocchio joint, ``None`` if not supported."""
    name = jm.shortname()
    for kind, prefix in (("hinge", "JointModelR"), ("slide", "JointModelP")):
        for k, ax in enumerate("XYZ"):
            if name == f"{prefix}{ax}":
                e = np.zeros(3)
                e[k] = 1.0
                return kind, e
    if name in ("JointModelRevoluteUnaligned", "JointModelPrismaticUnaligned"):
        ax = np.asarray(jm.extract().axis, dtype=float)
        return ("hinge" if "Revolute" in name else "slide"), ax
    return None


def _resolve_mesh(filename: str, urdf: Path) -> Path | None:
    if filename.startswith("package://"):
        rest = filename[len("package://"):]
        for anc in urdf.parents:
            cand = anc / rest
            if cand.is_file():
                return cand
            # package://<pkg>/... with <pkg> a folder somewhere above the URDF
            pkg, _, tail = rest.partition("/")
            if anc.name == pkg and (anc / tail).is_file():
                return anc / tail
        return None
    if filename.startswith("file://"):
        filename = filename[len("file://"):]
    p = Path(filename)
    p = p if p.is_absolute() else urdf.parent / p
    return p if p.is_file() else None


def _urdf_visuals(urdf: str | None) -> list[tuple[str, str, np.ndarray, np.ndarray]]:
    """``(link, mesh path, origin SE3 homogeneous, scale)`` of every STL/OBJ visual."""
    if not urdf or not Path(urdf).is_file():
        return []
    try:
        root = ET.parse(urdf).getroot()
    except ET.ParseError:
        return []
    out = []
    for link in root.iter("link"):
        for vis in link.findall("visual"):
            mesh = vis.find("geometry/mesh")
            if mesh is None:
                continue
            fn = mesh.get("filename", "")
            if not fn.lower().endswith(_MESH_EXT):
                continue
            path = _resolve_mesh(fn, Path(urdf))
            if path is None:
                continue
            org = vis.find("origin")
            xyz = np.zeros(3)
            rpy = np.zeros(3)
            if org is not None:
                xyz = np.array([float(t) for t in org.get("xyz", "0 0 0").split()])
                rpy = np.array([float(t) for t in org.get("rpy", "0 0 0").split()])
            M = pin.SE3(pin.rpy.rpyToMatrix(*rpy), xyz)
            scale = np.array([float(t) for t in mesh.get("scale", "1 1 1").split()])
            out.append((link.get("name"), str(path), M.homogeneous, scale))
    return out


def mjcf_name(s: str) -> str:
    """A Pinocchio name as an MJCF name (characters outside ``[A-Za-z0-9_.-]`` become ``_``)."""
    return re.sub(r"[^A-Za-z0-9_.\-]", "_", s)


def robot_mjcf(
    robot: ContactRobot,
    *,
    targets: list[np.ndarray] | None = None,
    friction: float = 0.7,
    timestep: float | None = None,
    torque_limit: float | np.ndarray | None = None,
    foot_radius: float = FOOT_RADIUS,
    visuals: bool = True,
) -> str:
    """The MJCF text of a :class:`ContactRobot` (see the module docstring).

    Parameters
    ----------
    robot : ContactRobot
        Its contacts say where the contact geometry goes; ``robot.parameters['urdf']``
        (if any) gives the visual meshes and ``robot.parameters['soles']`` the sole size.
    targets : list of ndarray (3,), optional
        Ground position of each contact (default: the contacts' targets): a contact
        higher than the lowest gets a step under it.
    friction : float
        Ground friction coefficient ``mu``.
    timestep : float, optional
        MuJoCo's physics step [s] (default :data:`TIMESTEP`).
    torque_limit : float or ndarray, optional
        Motor ``ctrlrange`` (one per input or one for all); default the URDF's effort
        limits (none where it gives none).
    foot_radius : float
        Point contacts' sphere radius [m].
    visuals : bool
        Include the visual meshes / capsules.

    Raises
    ------
    InputError
        For a joint type MJCF cannot express here (e.g. an unbounded revolute) or bad
        numbers.
    """
    model = robot.model
    timestep = TIMESTEP if timestep is None else float(timestep)
    if not (friction > 0 and timestep > 0 and foot_radius > 0):
        raise InputError(f"MJCF parameters must be positive: friction {friction}, timestep "
                         f"{timestep}, foot radius {foot_radius}")
    r = float(foot_radius)
    nj = model.njoints
    children: dict[int, list[int]] = {j: [] for j in range(nj)}
    for j in range(1, nj):
        children[model.parents[j]].append(j)
    contact_joints = {model.frames[f].parentJoint for f in robot.frame_ids}
    # merge a chain of massless joints at the identity placement into its child's body
    merged_into: dict[int, int] = {}
    for j in range(1, nj):
        kids = children[j]
        if (model.inertias[j].mass == 0.0 and len(kids) == 1 and j not in contact_joints
                and model.jointPlacements[kids[0]].isIdentity(1e-12)
                and model.joints[j].nv == 1 and model.joints[kids[0]].nv == 1):
            merged_into[j] = kids[0]

    def body_of(j: int) -> int:
        while j in merged_into:
            j = merged_into[j]
        return j

    # actuators: in the order of the actuated velocity coordinates
    act_idx = np.flatnonzero(robot.actuated)
    eff = np.asarray(model.effortLimit, dtype=float)
    if torque_limit is not None:
        lim = np.broadcast_to(np.asarray(torque_limit, dtype=float), (act_idx.size,))
    else:
        lim = eff[act_idx]
    lim = np.where(np.isfinite(lim) & (lim > 0) & (lim < 1e300), lim, np.inf)
    v_to_joint = {}
    for j in range(1, nj):
        jm = model.joints[j]
        for k in range(jm.nv):
            v_to_joint[jm.idx_v + k] = j

    contact_attr = (
        f'condim="3" friction="{_f(friction)} 0 0" solref="{_f(SOLREF[0])} '
        f'{_f(SOLREF[1])}" solimp="{_v(SOLIMP)}" margin="{_f(MARGIN)}"'
    )
    soles = robot_soles(robot)
    # geometry per body joint
    geoms: dict[int, list[str]] = {j: [] for j in range(nj)}
    for c, fid, sole in zip(robot.contacts, robot.frame_ids, soles, strict=True):
        fr = model.frames[fid]
        P = fr.placement
        nm = mjcf_name(c.frame)
        geoms[fr.parentJoint].append(
            f'<site name="{nm}_site" pos="{_v(P.translation)}" quat="{_quat(P.rotation)}" '
            f'size="0.003"/>'
        )
        if sole is None:
            geoms[fr.parentJoint].append(
                f'<geom name="{nm}_contact" type="sphere" pos="{_v(P.translation)}" '
                f'size="{_f(r)}" rgba="0.9 0.3 0.2 1" contype="1" conaffinity="1" '
                f'{contact_attr}/>'
            )
        else:
            _, cen, half = sole
            hz = SOLE_HALF_HEIGHT
            local = np.array([cen[0], cen[1], hz - r])  # bottom face r below the sole frame
            M = P * pin.SE3(np.eye(3), local)
            geoms[fr.parentJoint].append(
                f'<geom name="{nm}_contact" type="box" pos="{_v(M.translation)}" '
                f'quat="{_quat(M.rotation)}" size="{_f(half[0])} {_f(half[1])} {_f(hz)}" '
                f'rgba="0.9 0.3 0.2 1" contype="1" conaffinity="1" {contact_attr}/>'
            )
    assets: list[str] = []
    has_mesh: set[int] = set()
    if visuals:
        for k, (link, path, H, scale) in enumerate(_urdf_visuals(robot.parameters.get("urdf"))):
            if not model.existFrame(link):
                continue
            fr = model.frames[model.getFrameId(link)]
            M = fr.placement * pin.SE3(H)
            mname = f"mesh{k}_{mjcf_name(link)}"
            assets.append(f'<mesh name="{mname}" file="{path}" scale="{_v(scale)}"/>')
            geoms[fr.parentJoint].append(
                f'<geom type="mesh" mesh="{mname}" pos="{_v(M.translation)}" '
                f'quat="{_quat(M.rotation)}" group="2" rgba="0.7 0.7 0.75 1" '
                'contype="0" conaffinity="0" mass="0"/>'
            )
            has_mesh.add(fr.parentJoint)

    def body_name(j: int) -> str:
        for fr in model.frames:
            if fr.parentJoint == j and fr.type == pin.FrameType.BODY:
                return mjcf_name(fr.name)
        return mjcf_name(model.names[j]) + "_body"

    out: list[str] = []

    def emit(j: int, indent: str, chain: list[int]) -> None:
        P = model.jointPlacements[chain[0]]
        out.append(f'{indent}<body name="{body_name(j)}" pos="{_v(P.translation)}" '
                   f'quat="{_quat(P.rotation)}">')
        ind = indent + "  "
        for jj in chain:
            jm = model.joints[jj]
            nm = mjcf_name(model.names[jj])
            if jm.shortname() == "JointModelFreeFlyer":
                out.append(f'{ind}<freejoint name="{nm}"/>')
                continue
            ax = _joint_axis(jm)
            if ax is None:
                raise InputError(
                    f"joint '{model.names[jj]}' is a {jm.shortname()}: the MJCF export writes "
                    "free-flyer, revolute and prismatic joints only"
                )
            kind, axis = ax
            lo, hi = model.lowerPositionLimit[jm.idx_q], model.upperPositionLimit[jm.idx_q]
            rng = ""
            if np.isfinite(lo) and np.isfinite(hi) and lo < hi and max(abs(lo), abs(hi)) < 1e10:
                rng = f' limited="true" range="{_f(lo)} {_f(hi)}"'
            out.append(f'{ind}<joint name="{nm}" type="{kind}" axis="{_v(axis)}"{rng}/>')
        In = model.inertias[j]
        for jj in chain[:-1]:  # merged joints carry no mass (checked above)
            assert model.inertias[jj].mass == 0.0
        if In.mass > 0:
            I = In.inertia
            out.append(
                f'{ind}<inertial pos="{_v(In.lever)}" mass="{_f(In.mass)}" fullinertia="'
                f'{_f(I[0, 0])} {_f(I[1, 1])} {_f(I[2, 2])} {_f(I[0, 1])} {_f(I[0, 2])} '
                f'{_f(I[1, 2])}"/>'
            )
        for g in geoms[j]:
            out.append(ind + g)
        kids = children[j]
        if visuals and j not in has_mesh:
            for k in kids:
                t = model.jointPlacements[k].translation
                if np.linalg.norm(t) > 1e-6:
                    out.append(f'{ind}<geom type="capsule" fromto="0 0 0 {_v(t)}" size="0.012" '
                               'group="2" rgba="0.3 0.45 0.7 1" contype="0" conaffinity="0" '
                               'mass="0"/>')
        for k in kids:
            ch = [k]
            while ch[-1] in merged_into:
                ch.append(merged_into[ch[-1]])
            emit(ch[-1], ind, ch)
        out.append(f"{indent}</body>")

    for k in children[0]:
        ch = [k]
        while ch[-1] in merged_into:
            ch.append(merged_into[ch[-1]])
        emit(ch[-1], "    ", ch)

    # ground and steps
    tg = [np.asarray(t, dtype=float) for t in (targets or [c.target for c in robot.contacts])]
    z_low = min(float(t[2]) for t in tg) if tg else 0.0
    steps = []
    for c, t, sole in zip(robot.contacts, tg, soles, strict=True):
        hgt = float(t[2]) - z_low
        if hgt > 1e-12:
            hx, hy = (0.06, 0.1) if sole is None else (sole[2][0] + 0.05, sole[2][1] + 0.05)
            steps.append(
                f'    <geom name="{mjcf_name(c.frame)}_step" type="box" '
                f'pos="{_f(t[0])} {_f(t[1])} {_f(z_low - r + hgt / 2)}" '
                f'size="{_f(hx)} {_f(hy)} {_f(hgt / 2)}" rgba="0.55 0.5 0.45 1" contype="1" '
                f'conaffinity="1" {contact_attr}/>'
            )
    motors = []
    for a, (iv, L) in enumerate(zip(act_idx, lim, strict=True)):
        j = v_to_joint[int(iv)]
        if model.joints[j].nv != 1:
            raise InputError(f"actuated joint '{model.names[j]}' has {model.joints[j].nv} DoF: "
                             "the MJCF export puts motors on 1-DoF joints only")
        cr = (f' ctrllimited="true" ctrlrange="{_f(-L)} {_f(L)}"' if np.isfinite(L)
              else ' ctrllimited="false"')
        motors.append(f'    <motor name="motor{a}_{mjcf_name(model.names[j])}" '
                      f'joint="{mjcf_name(model.names[j])}" gear="1"{cr}/>')
    g = np.asarray(model.gravity.linear, dtype=float)
    asset = ("  <asset>\n" + "\n".join("    " + a for a in assets) + "\n  </asset>\n"
             if assets else "")
    return f"""<!-- {robot.name}: generated by hinfwalk.simulate.mjcf.robot_mjcf from the Pinocchio
     model the linear model was linearized from (see that module's docstring: what is and
     is not modelled). Joint order = Pinocchio's. Collision model: the contacts only. -->
<mujoco model="{mjcf_name(robot.name)}">
  <compiler angle="radian" inertiafromgeom="false" balanceinertia="false"/>
  <option timestep="{_f(timestep)}" gravity="{_v(g)}" integrator="implicitfast"
          cone="elliptic" impratio="{_f(IMPRATIO)}" noslip_iterations="{NOSLIP_ITERATIONS}"/>
  <default>
    <geom contype="0" conaffinity="0"/>
  </default>
{asset}  <worldbody>
    <light pos="0 -2 3" dir="0 1 -1.5"/>
    <geom name="ground" type="plane" pos="0 0 {_f(z_low - r)}" size="5 5 0.1"
          rgba="0.8 0.8 0.75 1" contype="1" conaffinity="1" {contact_attr}/>
{chr(10).join(steps) + (chr(10) if steps else "")}{chr(10).join(out)}
  </worldbody>
  <actuator>
{chr(10).join(motors)}
  </actuator>
</mujoco>
"""


@dataclass(frozen=True)
class MJCFMap:
    """Index maps between a Pinocchio model and the MuJoCo model generated from it.

    Attributes
    ----------
    qpos, qvel : ndarray of int
        ``qpos[qpos_idx[i]]`` is Pinocchio's ``q[i]`` (a free flyer's quaternion is
        reordered: see :meth:`to_mujoco`), ``qvel[qvel_idx[i]]`` its ``v[i]`` (up to the
        base frame rotation).
    free : int or None
        Pinocchio ``idx_q`` of a free-flyer root (``None``: no free flyer).
    """

    qpos_idx: np.ndarray
    qvel_idx: np.ndarray
    free_q: int | None
    free_v: int | None

    def _R(self, q: np.ndarray) -> np.ndarray:
        x, y, z, w = q[self.free_q + 3 : self.free_q + 7]
        return pin.Quaternion(w, x, y, z).normalized().toRotationMatrix()

    def to_mujoco(self, q: np.ndarray, v: np.ndarray, nq: int, nv: int):
        """``(qpos, qvel)`` of a Pinocchio state."""
        qpos, qvel = np.zeros(nq), np.zeros(nv)
        qpos[self.qpos_idx] = q
        qvel[self.qvel_idx] = v
        if self.free_q is not None:
            a, b = self.qpos_idx[self.free_q], self.qvel_idx[self.free_v]
            x, y, z, w = q[self.free_q + 3 : self.free_q + 7]
            qpos[a + 3 : a + 7] = [w, x, y, z]
            qvel[b : b + 3] = self._R(q) @ v[self.free_v : self.free_v + 3]
        return qpos, qvel

    def to_pinocchio(self, qpos: np.ndarray, qvel: np.ndarray):
        """``(q, v)`` of a MuJoCo state."""
        q = np.asarray(qpos)[self.qpos_idx].copy()
        v = np.asarray(qvel)[self.qvel_idx].copy()
        if self.free_q is not None:
            a, b = self.qpos_idx[self.free_q], self.qvel_idx[self.free_v]
            w, x, y, z = qpos[a + 3 : a + 7]
            q[self.free_q + 3 : self.free_q + 7] = [x, y, z, w]
            v[self.free_v : self.free_v + 3] = self._R(q).T @ qvel[b : b + 3]
        return q, v

    def force_to_mujoco(self, f: np.ndarray, q: np.ndarray, nv: int) -> np.ndarray:
        """MuJoCo ``qfrc`` of a Pinocchio generalized force at configuration ``q``."""
        out = np.zeros(nv)
        out[self.qvel_idx] = f
        if self.free_v is not None:
            b = self.qvel_idx[self.free_v]
            out[b : b + 3] = self._R(q) @ f[self.free_v : self.free_v + 3]
        return out

    def bias_to_pinocchio(self, bias_mj: np.ndarray, M_mj: np.ndarray, q: np.ndarray,
                          v: np.ndarray) -> np.ndarray:
        """Pinocchio's ``V(q, v) v + g(q)`` from MuJoCo's ``qfrc_bias`` and mass matrix.

        With ``qvel = T(q) v`` MuJoCo's acceleration is ``T a + Tdot v``, and
        ``Tdot v`` is ``R (w x v_lin)`` in the free flyer's linear rows, so
        ``b_pin = T^T (b_mj + M_mj Tdot v)``.
        """
        T = self.velocity_matrix(q, M_mj.shape[0])
        tdv = np.zeros(M_mj.shape[0])
        if self.free_v is not None:
            b = self.qvel_idx[self.free_v]
            vl, w = v[self.free_v : self.free_v + 3], v[self.free_v + 3 : self.free_v + 6]
            tdv[b : b + 3] = self._R(q) @ np.cross(w, vl)
        return T.T @ (bias_mj + M_mj @ tdv)

    def velocity_matrix(self, q: np.ndarray, nv: int) -> np.ndarray:
        """``T`` with ``qvel = T v`` (so that ``H_pin = T^T H_mj T``)."""
        T = np.zeros((nv, len(self.qvel_idx)))
        T[self.qvel_idx, np.arange(len(self.qvel_idx))] = 1.0
        if self.free_v is not None:
            b = self.qvel_idx[self.free_v]
            T[b : b + 3, self.free_v : self.free_v + 3] = self._R(q)
        return T


def mjcf_map(robot: ContactRobot, mj_model) -> MJCFMap:
    """The :class:`MJCFMap` of a robot and its compiled MuJoCo model (joints by name).

    Raises
    ------
    InputError
        If a Pinocchio joint has no MuJoCo joint of the same name and size.
    """
    import mujoco as mj

    model = robot.model
    qi, vi = np.zeros(model.nq, dtype=int), np.zeros(model.nv, dtype=int)
    free_q = free_v = None
    for j in range(1, model.njoints):
        jm = model.joints[j]
        if jm.nq == 0:
            continue
        jid = mj.mj_name2id(mj_model, mj.mjtObj.mjOBJ_JOINT, mjcf_name(model.names[j]))
        if jid < 0:
            raise InputError(f"the MuJoCo model has no joint '{model.names[j]}'")
        a, b = int(mj_model.jnt_qposadr[jid]), int(mj_model.jnt_dofadr[jid])
        qi[jm.idx_q : jm.idx_q + jm.nq] = np.arange(a, a + jm.nq)
        vi[jm.idx_v : jm.idx_v + jm.nv] = np.arange(b, b + jm.nv)
        if jm.shortname() == "JointModelFreeFlyer":
            free_q, free_v = jm.idx_q, jm.idx_v
    if mj_model.nq != model.nq or mj_model.nv != model.nv:
        raise InputError(f"the MuJoCo model has nq={mj_model.nq}, nv={mj_model.nv}; the robot "
                         f"{model.nq}, {model.nv}")
    return MJCFMap(qi, vi, free_q, free_v)
