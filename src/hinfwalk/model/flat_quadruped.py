"""The flat (planar) quadruped of Table 1 of the paper, built with Pinocchio.

Geometry and conventions
------------------------
The robot moves in the world x-z plane (x forward, z up; "height" is z). Its
generalized coordinates are ``q = [x, z, pitch, hip_f, knee_f, hip_r, knee_r]``
(nq = nv = 7):

* a planar floating base made of a prismatic-x, a prismatic-z and a revolute-y
  joint (the first two carry no mass); ``pitch`` is a rotation about +y, so a
  positive pitch lowers the front of the body;
* the body: a uniform rod of length ``l2`` (hip to hip) and mass ``m2``;
* two legs, front (hip at ``+l2/2`` along the body) first, each a thigh and a
  shank, uniform rods of length ``l1`` and mass ``m1``; at zero joint angles a
  leg hangs straight down, a positive angle swings it backwards (about +y);
* point feet at the shank ends, constrained in x and z (4 constraints).

Default standing pose
---------------------
Body level (pitch 0) at height 0.45 m, centre at x = 0; each foot on the ground
right under its hip (x = +-0.15 m); knees bent outwards: the front knee ahead of
its hip-foot line, the rear knee behind it (a symmetric stance). All of it can be
changed with :class:`Pose`.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin

from hinfwalk.errors import RobotError
from hinfwalk.model.contact_robot import Contact, ContactRobot
from hinfwalk.model.linear import Uncertainty
from hinfwalk.model.linearize import (
    constraint_bases,
    default_linearization,
    linear_model_from_robot,
    linearize,
    solve_statics,
)
from hinfwalk.model.uncertainty import fit_uncertainty, pin_scaled, project_changes

__all__ = [
    "FlatQuadrupedParams",
    "Pose",
    "build_flat_quadruped",
    "flat_quadruped_robot",
    "solve_pose",
    "flat_quadruped_model",
    "default_flat_quadruped_uncertainty",
    "pose_description",
]


@dataclass(frozen=True)
class FlatQuadrupedParams:
    """Physical parameters (Table 1 of the paper)."""

    l1: float = 0.3  # leg link length [m]
    m1: float = 3.0  # leg link mass [kg]
    l2: float = 0.3  # body length, hip to hip [m]
    m2: float = 10.0  # body mass [kg]
    gravity: float = 9.81  # [m/s^2]

    def to_dict(self) -> dict[str, float]:
        return {"l1": self.l1, "m1": self.m1, "l2": self.l2, "m2": self.m2, "gravity": self.gravity}


@dataclass(frozen=True)
class Pose:
    """Standing pose of the flat quadruped (world frame, metres and radians).

    Attributes
    ----------
    height : float
        Height of the body centre above the ground.
    pitch : float
        Body pitch (positive lowers the front).
    feet_x : tuple of float or None
        x of the front and rear foot on the ground; ``None`` puts each under its hip.
    knees : tuple of str
        Knee direction of front and rear leg, ``"forward"`` or ``"backward"``.
    body_x : float
        x of the body centre.
    """

    height: float = 0.45
    pitch: float = 0.0
    feet_x: tuple[float, float] | None = None
    knees: tuple[str, str] = ("forward", "backward")
    body_x: float = 0.0


def _rod_inertia(mass: float, length: float, axis: str) -> pin.Inertia:
    """Uniform thin rod along ``axis`` ('x' or 'z'), centre of mass at its middle."""
    Iyy = mass * length**2 / 12.0
    if axis == "x":  # the body: centred on its joint
        return pin.Inertia(mass, np.zeros(3), np.diag([1e-9, Iyy, Iyy]))
    # a leg link hanging from its joint
    return pin.Inertia(mass, np.array([0, 0, -length / 2]), np.diag([Iyy, Iyy, 1e-9]))


def build_flat_quadruped(params: FlatQuadrupedParams | None = None) -> pin.Model:
    """The Pinocchio model of the flat quadruped (no contacts)."""
    p = params or FlatQuadrupedParams()
    if min(p.l1, p.m1, p.l2, p.m2) <= 0:
        raise RobotError(f"link lengths and masses must be positive; got {p}")
    model = pin.Model()
    model.name = "flat-quadruped"
    model.gravity = pin.Motion(np.array([0, 0, -p.gravity]), np.zeros(3))
    eye = pin.SE3.Identity()
    jx = model.addJoint(0, pin.JointModelPX(), eye, "base_x")
    model.appendBodyToJoint(jx, pin.Inertia.Zero(), eye)
    jz = model.addJoint(jx, pin.JointModelPZ(), eye, "base_z")
    model.appendBodyToJoint(jz, pin.Inertia.Zero(), eye)
    jb = model.addJoint(jz, pin.JointModelRY(), eye, "base_pitch")
    model.appendBodyToJoint(jb, _rod_inertia(p.m2, p.l2, "x"), eye)
    model.addFrame(pin.Frame("body", jb, 0, eye, pin.FrameType.OP_FRAME))
    for leg, sx in (("front", 1.0), ("rear", -1.0)):
        hip_place = pin.SE3(np.eye(3), np.array([sx * p.l2 / 2, 0, 0]))
        jh = model.addJoint(jb, pin.JointModelRY(), hip_place, f"{leg}_hip")
        model.appendBodyToJoint(jh, _rod_inertia(p.m1, p.l1, "z"), eye)
        model.addFrame(pin.Frame(f"{leg}_hip_frame", jh, 0, eye, pin.FrameType.OP_FRAME))
        knee_place = pin.SE3(np.eye(3), np.array([0, 0, -p.l1]))
        jk = model.addJoint(jh, pin.JointModelRY(), knee_place, f"{leg}_knee")
        model.appendBodyToJoint(jk, _rod_inertia(p.m1, p.l1, "z"), eye)
        model.addFrame(pin.Frame(f"{leg}_knee_frame", jk, 0, eye, pin.FrameType.OP_FRAME))
        foot_place = pin.SE3(np.eye(3), np.array([0, 0, -p.l1]))
        model.addFrame(pin.Frame(f"{leg}_foot", jk, 0, foot_place, pin.FrameType.OP_FRAME))
    return model


def _leg_ik(hip: np.ndarray, foot: np.ndarray, l1: float, pitch: float, knee: str, leg: str):
    """Hip and knee angles that put the foot at ``foot`` (x, z) from a hip at ``hip``."""
    d = foot - hip
    dist = float(np.hypot(*d))
    if dist > 2 * l1 * (1 - 1e-9) or dist < 1e-6:
        raise RobotError(
            f"{leg} foot at {foot.tolist()} is {dist:.3f} m from its hip at {hip.tolist()}; "
            f"the leg reaches 0 < d < {2 * l1:.3f} m: change the body height, pitch or foot x"
        )
    mid = hip + d / 2
    perp = np.array([-d[1], d[0]]) / dist  # d rotated +90 deg in the (x, z) plane
    if perp[0] < 0:
        perp = -perp  # now points forward (+x) for a downward leg
    if knee not in ("forward", "backward"):
        raise RobotError(f"knee direction must be 'forward' or 'backward'; got {knee!r}")
    sign = 1.0 if knee == "forward" else -1.0
    knee_pt = mid + sign * perp * np.sqrt(max(l1**2 - (dist / 2) ** 2, 0.0))
    t = (knee_pt - hip) / l1
    s = (foot - knee_pt) / l1
    # a link at world angle th points along (-sin th, -cos th) in (x, z)
    th_thigh = np.arctan2(-t[0], -t[1])
    th_shank = np.arctan2(-s[0], -s[1])
    q_hip = th_thigh - pitch
    q_knee = th_shank - th_thigh
    wrap = lambda a: (a + np.pi) % (2 * np.pi) - np.pi  # noqa: E731
    return float(wrap(q_hip)), float(wrap(q_knee))


def solve_pose(pose: Pose, params: FlatQuadrupedParams | None = None) -> np.ndarray:
    """Configuration ``q`` of a :class:`Pose` (closed-form leg inverse kinematics)."""
    p = params or FlatQuadrupedParams()
    if pose.height <= 0:
        raise RobotError(f"body height must be positive; got {pose.height}")
    body = np.array([pose.body_x, pose.height])
    c, s = np.cos(pose.pitch), np.sin(pose.pitch)
    q = np.zeros(7)
    q[:3] = [pose.body_x, pose.height, pose.pitch]
    hips = []
    for sx in (1.0, -1.0):
        # body axis rotated by pitch about +y: (cos, -sin) in (x, z)
        hips.append(body + sx * p.l2 / 2 * np.array([c, -s]))
    feet_x = pose.feet_x if pose.feet_x is not None else (hips[0][0], hips[1][0])
    for i, (leg, hip, fx) in enumerate(zip(("front", "rear"), hips, feet_x, strict=True)):
        qh, qk = _leg_ik(hip, np.array([fx, 0.0]), p.l1, pose.pitch, pose.knees[i], leg)
        q[3 + 2 * i : 5 + 2 * i] = [qh, qk]
    return q


def flat_quadruped_robot(
    pose: Pose | None = None, params: FlatQuadrupedParams | None = None
) -> tuple[ContactRobot, np.ndarray]:
    """The flat quadruped as a :class:`ContactRobot` standing in ``pose``; returns (robot, q0)."""
    p = params or FlatQuadrupedParams()
    pose = pose or Pose()
    model = build_flat_quadruped(p)
    q0 = solve_pose(pose, p)
    # the feet are on the ground (z = 0) by construction of q0: the contact targets
    data = model.createData()
    pin.framesForwardKinematics(model, data, q0)
    contacts = [
        Contact(f"{leg}_foot", (0, 2), data.oMf[model.getFrameId(f"{leg}_foot")].translation.copy())
        for leg in ("front", "rear")
    ]
    robot = ContactRobot(
        model,
        contacts,
        np.array([0, 0, 0, 1, 1, 1, 1], bool),
        "flat-quadruped",
        {
            **p.to_dict(),
            "pose": {
                "height": pose.height,
                "pitch": pose.pitch,
                "feet_x": pose.feet_x,
                "knees": list(pose.knees),
                "body_x": pose.body_x,
            },
        },
    )
    return robot, q0


def pose_description(robot: ContactRobot, q: np.ndarray) -> dict:
    """World-frame pose for ``model.json``: body, pitch, hips, knees, feet ([x, z]), front first."""
    model, data = robot.model, robot.data
    pin.framesForwardKinematics(model, data, q)

    def xz(name: str) -> list[float]:
        t = data.oMf[model.getFrameId(name)].translation
        return [float(t[0]), float(t[2])]

    return {
        "body": xz("body"),
        "pitch": float(q[2]),
        "hips": [xz("front_hip_frame"), xz("rear_hip_frame")],
        "knees": [xz("front_knee_frame"), xz("rear_knee_frame")],
        "feet": [xz("front_foot"), xz("rear_foot")],
        "q": [float(v) for v in q],
        "coordinates": ["x", "z", "pitch", "front_hip", "front_knee", "rear_hip", "rear_knee"],
    }


def default_flat_quadruped_uncertainty(
    pose: Pose | None = None,
    params: FlatQuadrupedParams | None = None,
    *,
    count: int = 64,
    mass_rel: float = 0.03,
    length_rel: float = 0.005,
    foot_dx: float = 0.003,
    ranks: tuple[int | None, int | None, int | None] = (None, None, None),
    seed: int = 0,
    linearization: str | None = None,
) -> tuple[Uncertainty, dict]:
    """The documented default uncertainty of the flat quadruped.

    ``count`` parameter sets uniform in a box: the five bodies' masses (and rotational
    inertias) ``+-mass_rel``, the leg and body lengths ``+-length_rel``, each foot's x
    ``+-foot_dx`` [m]; each robot re-posed, its statics re-solved and relinearized
    (``linearization``: the method of :func:`~hinfwalk.model.linearize.linearize`), the
    changes projected on the nominal bases and fitted (see
    :mod:`hinfwalk.model.uncertainty`).
    """
    from dataclasses import replace

    pose = pose or Pose()
    params = params or FlatQuadrupedParams()
    robot, q0 = flat_quadruped_robot(pose, params)
    st = solve_statics(robot, q0)
    A, Bx, _ = linearize(robot, q0, st.u0, method=linearization)
    _, N, Np = constraint_bases(robot, q0)
    feet_x = robot.contact_positions(q0)[:, 0]

    rng = np.random.default_rng(seed)
    # per sample: mass factors of body, front thigh, front shank, rear thigh, rear shank;
    # leg and body length factors; the two feet's x shifts (one draw, in that order)
    draws = rng.uniform(-1, 1, (count, 9))
    perturbed = []
    for row in draws:
        mf = 1 + mass_rel * row[:5]
        lf = 1 + length_rel * row[5:7]
        p2 = replace(params, l1=params.l1 * lf[0], l2=params.l2 * lf[1])
        pose2 = replace(pose, feet_x=tuple(feet_x + foot_dx * row[7:9]))
        rob2, q2 = flat_quadruped_robot(pose2, p2)
        # joints: 1 x, 2 z, 3 pitch (body), 4/5 front hip/knee, 6/7 rear hip/knee
        for body, f in zip((3, 4, 5, 6, 7), mf, strict=True):
            rob2.model.inertias[body] = pin_scaled(rob2.model.inertias[body], f)
        rob2.data = rob2.model.createData()
        st2 = solve_statics(rob2, q2)
        A2, Bx2, _ = linearize(rob2, q2, st2.u0, method=linearization)
        perturbed.append((A2, Bx2))
    unc, info = fit_uncertainty(*project_changes((A, Bx), perturbed, N, Np), ranks)
    info = {
        "source": "fitted to sampled physical uncertainty",
        "samples": count,
        "seed": seed,
        "box": {"mass_rel": mass_rel, "length_rel": length_rel, "foot_dx_m": foot_dx},
        "ranks": list(ranks),
        "blocks": info,
    }
    return unc, info


@dataclass(frozen=True)
class _Cache:
    store: dict = field(default_factory=dict)


_CACHE = _Cache()


def flat_quadruped_model(
    pose: Pose | None = None,
    params: FlatQuadrupedParams | None = None,
    *,
    uncertainty: str | object = "default",
    seed: int = 0,
    linearization: str | None = None,
):
    """The flat quadruped's :class:`~hinfwalk.model.linear.ConstrainedLinearModel`.

    Parameters
    ----------
    pose, params
        Standing pose and physical parameters (defaults: :class:`Pose`, Table 1).
    uncertainty : "default", None or Uncertainty
        ``"default"`` fits the blocks M_i, N_i to sampled physical uncertainty
        (see :func:`hinfwalk.model.uncertainty.fit_uncertainty`); ``None`` for none.
    seed : int
        Seed of the uncertainty sampling.
    linearization : {"analytical", "fd"}, optional
        How the model and the uncertainty samples are linearized (see
        :func:`hinfwalk.model.linearize.linearize`; default
        :func:`~hinfwalk.model.linearize.default_linearization`).
    """
    pose = pose or Pose()
    params = params or FlatQuadrupedParams()
    method = linearization or default_linearization()
    # only models built from hashable inputs are cached (the default uncertainty's
    # sampling is the costly part); a user's Uncertainty object is not a safe key
    key = (
        (pose, params, uncertainty, seed, method)
        if isinstance(uncertainty, str | None)
        else None
    )
    if key is not None and key in _CACHE.store:
        return _CACHE.store[key]
    robot, q0 = flat_quadruped_robot(pose, params)
    unc = None
    if isinstance(uncertainty, str):
        if uncertainty != "default":
            raise RobotError(
                f"uncertainty must be 'default', None or an Uncertainty; got {uncertainty!r}"
            )
        unc, unc_info = default_flat_quadruped_uncertainty(
            pose, params, seed=seed, linearization=method
        )
    else:
        unc, unc_info = uncertainty, {"source": "user" if uncertainty is not None else "none"}
    model = linear_model_from_robot(
        robot,
        q0,
        uncertainty=unc,
        pose=pose_description(robot, q0),
        extra_parameters={"uncertainty": unc_info},
        linearization=method,
    )
    if key is not None:
        _CACHE.store[key] = model
    return model
