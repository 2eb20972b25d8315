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

import math
from dataclasses import dataclass, field, replace

import numpy as np
import pinocchio as pin

from hinfwalk.errors import RobotError
from hinfwalk.model.batched import rest_linearizations
from hinfwalk.model.contact_robot import Contact, ContactRobot
from hinfwalk.model.linear import Uncertainty
from hinfwalk.model.linearize import (
    constraint_bases,
    default_linearization,
    linear_model_from_robot,
    linearize,
    solve_statics,
)
from hinfwalk.model.uncertainty import fit_uncertainty, project_changes

__all__ = [
    "FlatQuadrupedParams",
    "Pose",
    "build_flat_quadruped",
    "flat_quadruped_robot",
    "solve_pose",
    "flat_quadruped_model",
    "default_flat_quadruped_uncertainty",
    "sampled_flat_quadrupeds",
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


def _rod_inertia(mass: float, length: float, axis: str, factor: float = 1.0) -> pin.Inertia:
    """Uniform thin rod along ``axis`` ('x' or 'z'), centre of mass at its middle.

    ``factor`` scales its mass and rotational inertia afterwards, as
    :func:`~hinfwalk.model.uncertainty.pin_scaled` does (the same products).
    """
    # (x * 1.0 is x exactly: the unscaled rod is unchanged)
    Iyy = mass * length**2 / 12.0 * factor
    thin = 1e-9 * factor
    if axis == "x":  # the body: centred on its joint
        return pin.Inertia(mass * factor, np.zeros(3), _diag3(thin, Iyy, Iyy))
    # a leg link hanging from its joint
    return pin.Inertia(mass * factor, np.array([0.0, 0.0, -length / 2]), _diag3(Iyy, Iyy, thin))


def _diag3(a: float, b: float, c: float) -> np.ndarray:
    # np.diag's general path costs more than the rest of a sample's inertia
    return np.array([[a, 0.0, 0.0], [0.0, b, 0.0], [0.0, 0.0, c]])


_I3 = np.eye(3)


#: Joint indices: 1 x, 2 z, 3 pitch (the body), 4/5 front hip/knee, 6/7 rear hip/knee.
_BODY, _LEGS = 3, (("front", 1.0, 4, 5), ("rear", -1.0, 6, 7))


def _set_geometry(
    model: pin.Model,
    p: FlatQuadrupedParams,
    mass_factors: tuple[float, float, float, float, float] | None = None,
) -> None:
    """Write the length- and mass-dependent parts of ``p`` into ``model`` (in place):
    the hip and knee placements, the feet's frames, the five bodies' inertias, gravity.

    ``mass_factors`` scale the mass and rotational inertia of the body, front thigh,
    front shank, rear thigh and rear shank (:func:`~hinfwalk.model.uncertainty.pin_scaled`).
    """
    if min(p.l1, p.m1, p.l2, p.m2) <= 0:
        raise RobotError(f"link lengths and masses must be positive; got {p}")
    model.gravity = pin.Motion(np.array([0, 0, -p.gravity]), np.zeros(3))
    f = (1.0,) * 5 if mass_factors is None else tuple(mass_factors)
    if len(f) != 5:
        raise RobotError(f"mass_factors needs 5 entries (body, thighs and shanks); got {len(f)}")
    placements, inertias = model.jointPlacements, model.inertias
    inertias[_BODY] = _rod_inertia(p.m2, p.l2, "x", f[0])
    for n, (leg, sx, jh, jk) in enumerate(_LEGS):
        placements[jh] = pin.SE3(_I3, np.array([sx * p.l2 / 2, 0.0, 0.0]))
        placements[jk] = pin.SE3(_I3, np.array([0.0, 0.0, -p.l1]))
        model.frames[model.getFrameId(f"{leg}_foot")].placement = pin.SE3(
            _I3, np.array([0.0, 0.0, -p.l1])
        )
        inertias[jh] = _rod_inertia(p.m1, p.l1, "z", f[1 + 2 * n])
        inertias[jk] = _rod_inertia(p.m1, p.l1, "z", f[2 + 2 * n])


def build_flat_quadruped(params: FlatQuadrupedParams | None = None) -> pin.Model:
    """The Pinocchio model of the flat quadruped (no contacts)."""
    p = params or FlatQuadrupedParams()
    if min(p.l1, p.m1, p.l2, p.m2) <= 0:
        raise RobotError(f"link lengths and masses must be positive; got {p}")
    model = pin.Model()
    model.name = "flat-quadruped"
    eye = pin.SE3.Identity()
    jx = model.addJoint(0, pin.JointModelPX(), eye, "base_x")
    model.appendBodyToJoint(jx, pin.Inertia.Zero(), eye)
    jz = model.addJoint(jx, pin.JointModelPZ(), eye, "base_z")
    model.appendBodyToJoint(jz, pin.Inertia.Zero(), eye)
    jb = model.addJoint(jz, pin.JointModelRY(), eye, "base_pitch")
    model.appendBodyToJoint(jb, pin.Inertia.Zero(), eye)
    model.addFrame(pin.Frame("body", jb, 0, eye, pin.FrameType.OP_FRAME))
    for leg, _, _, _ in _LEGS:
        # placements and inertias: _set_geometry (the one place that knows the lengths)
        jh = model.addJoint(jb, pin.JointModelRY(), eye, f"{leg}_hip")
        model.appendBodyToJoint(jh, pin.Inertia.Zero(), eye)
        model.addFrame(pin.Frame(f"{leg}_hip_frame", jh, 0, eye, pin.FrameType.OP_FRAME))
        jk = model.addJoint(jh, pin.JointModelRY(), eye, f"{leg}_knee")
        model.appendBodyToJoint(jk, pin.Inertia.Zero(), eye)
        model.addFrame(pin.Frame(f"{leg}_knee_frame", jk, 0, eye, pin.FrameType.OP_FRAME))
        model.addFrame(pin.Frame(f"{leg}_foot", jk, 0, eye, pin.FrameType.OP_FRAME))
    _set_geometry(model, p)
    return model


def _leg_ik(hip: tuple[float, float], foot: tuple[float, float], l1: float, pitch: float,
            knee: str, leg: str) -> tuple[float, float]:
    """Hip and knee angles that put the foot at ``foot`` (x, z) from a hip at ``hip``.

    Scalar arithmetic (``math``; ``numpy.hypot`` for the distance): a model's dozens of
    uncertainty samples each solve it twice, and numpy's per-call overhead on 2-vectors
    cost more than the rest of a sample's pose.
    """
    dx, dz = foot[0] - hip[0], foot[1] - hip[1]
    dist = float(np.hypot(dx, dz))
    if dist > 2 * l1 * (1 - 1e-9) or dist < 1e-6:
        raise RobotError(
            f"{leg} foot at {list(foot)} is {dist:.3f} m from its hip at {list(hip)}; "
            f"the leg reaches 0 < d < {2 * l1:.3f} m: change the body height, pitch or foot x"
        )
    mid_x, mid_z = hip[0] + dx / 2, hip[1] + dz / 2
    px, pz = -dz / dist, dx / dist  # d rotated +90 deg in the (x, z) plane
    if px < 0:
        px, pz = -px, -pz  # now points forward (+x) for a downward leg
    if knee not in ("forward", "backward"):
        raise RobotError(f"knee direction must be 'forward' or 'backward'; got {knee!r}")
    sign = 1.0 if knee == "forward" else -1.0
    r = math.sqrt(max(l1**2 - (dist / 2) ** 2, 0.0))
    knee_x, knee_z = mid_x + sign * px * r, mid_z + sign * pz * r
    t = ((knee_x - hip[0]) / l1, (knee_z - hip[1]) / l1)
    s = ((foot[0] - knee_x) / l1, (foot[1] - knee_z) / l1)
    # a link at world angle th points along (-sin th, -cos th) in (x, z)
    th_thigh = math.atan2(-t[0], -t[1])
    th_shank = math.atan2(-s[0], -s[1])
    q_hip = th_thigh - pitch
    q_knee = th_shank - th_thigh

    def wrap(a: float) -> float:
        return (a + math.pi) % (2 * math.pi) - math.pi

    return wrap(q_hip), wrap(q_knee)


def solve_pose(pose: Pose, params: FlatQuadrupedParams | None = None) -> np.ndarray:
    """Configuration ``q`` of a :class:`Pose` (closed-form leg inverse kinematics)."""
    p = params or FlatQuadrupedParams()
    if pose.height <= 0:
        raise RobotError(f"body height must be positive; got {pose.height}")
    c, s = math.cos(pose.pitch), math.sin(pose.pitch)
    q = [float(pose.body_x), float(pose.height), float(pose.pitch), 0.0, 0.0, 0.0, 0.0]
    hips = []
    for sx in (1.0, -1.0):
        # body axis rotated by pitch about +y: (cos, -sin) in (x, z)
        k = sx * p.l2 / 2
        hips.append((pose.body_x + k * c, pose.height + k * -s))
    feet_x = pose.feet_x if pose.feet_x is not None else (hips[0][0], hips[1][0])
    for i, (leg, hip, fx) in enumerate(zip(("front", "rear"), hips, feet_x, strict=True)):
        q[3 + 2 * i : 5 + 2 * i] = _leg_ik(hip, (float(fx), 0.0), p.l1, pose.pitch,
                                           pose.knees[i], leg)
    return np.array(q)


def flat_quadruped_robot(
    pose: Pose | None = None,
    params: FlatQuadrupedParams | None = None,
    *,
    mass_factors: tuple[float, float, float, float, float] | None = None,
) -> tuple[ContactRobot, np.ndarray]:
    """The flat quadruped as a :class:`ContactRobot` standing in ``pose``; returns (robot, q0).

    Parameters
    ----------
    pose, params
        Standing pose and physical parameters (defaults: :class:`Pose`, Table 1).
    mass_factors : tuple of 5 float, optional
        Factors on the mass and rotational inertia of the body, front thigh, front
        shank, rear thigh and rear shank (the uncertainty samples' perturbed robots).
    """
    p = params or FlatQuadrupedParams()
    model = build_flat_quadruped(p)
    if mass_factors is not None:
        _set_geometry(model, p, mass_factors)
    return _standing_robot(model, pose or Pose(), p)


def _standing_robot(
    model: pin.Model, pose: Pose, p: FlatQuadrupedParams
) -> tuple[ContactRobot, np.ndarray]:
    """The :class:`ContactRobot` of ``model`` (geometry ``p``) standing in ``pose``, and q0."""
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


def sampled_flat_quadrupeds(
    pose: Pose | None = None,
    params: FlatQuadrupedParams | None = None,
    *,
    count: int = 64,
    mass_rel: float = 0.03,
    length_rel: float = 0.005,
    foot_dx: float = 0.003,
    seed: int = 0,
) -> list[tuple[ContactRobot, np.ndarray]]:
    """The perturbed robots of :func:`default_flat_quadruped_uncertainty`, each re-posed.

    Parameters
    ----------
    pose, params
        The nominal robot's pose and parameters.
    count, mass_rel, length_rel, foot_dx, seed
        The box and the draw, as :func:`default_flat_quadruped_uncertainty`.

    Returns
    -------
    list of (ContactRobot, ndarray)
        Per sample the robot and its standing configuration (the pose's body height and
        pitch, the feet moved by their draws).
    """
    pose = pose or Pose()
    params = params or FlatQuadrupedParams()
    nominal, q0 = flat_quadruped_robot(pose, params)
    feet_x = nominal.contact_positions(q0)[:, 0]
    rng = np.random.default_rng(seed)
    # per sample: mass factors of body, front thigh, front shank, rear thigh, rear shank;
    # leg and body length factors; the two feet's x shifts (one draw, in that order)
    draws = rng.uniform(-1, 1, (count, 9))
    out = []
    for row in draws:
        mf = 1 + mass_rel * row[:5]
        lf = 1 + length_rel * row[5:7]
        p2 = FlatQuadrupedParams(l1=params.l1 * lf[0], m1=params.m1, l2=params.l2 * lf[1],
                                 m2=params.m2, gravity=params.gravity)
        pose2 = Pose(pose.height, pose.pitch, tuple(feet_x + foot_dx * row[7:9]), pose.knees,
                     pose.body_x)
        # a copy of the nominal Pinocchio model with the sample's geometry and masses:
        # what flat_quadruped_robot(pose2, p2, mass_factors=mf) builds, without
        # rebuilding the kinematic tree and looking the contact frames up again
        model = pin.Model(nominal.model)
        _set_geometry(model, p2, tuple(mf))
        q2 = solve_pose(pose2, p2)
        out.append((nominal.with_model(model, q2, {**p2.to_dict(), "mass_factors": mf.tolist()}),
                    q2))
    return out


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
    nominal: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray] | None = None,
) -> tuple[Uncertainty, dict]:
    """The documented default uncertainty of the flat quadruped.

    ``count`` parameter sets uniform in a box: the five bodies' masses (and rotational
    inertias) ``+-mass_rel``, the leg and body lengths ``+-length_rel``, each foot's x
    ``+-foot_dx`` [m]; each robot re-posed, its statics re-solved and relinearized
    (``linearization``: the method of :func:`~hinfwalk.model.linearize.linearize`), the
    changes projected on the nominal bases and fitted (see
    :mod:`hinfwalk.model.uncertainty`). ``nominal`` is ``(A, B_x, N, N_perp)`` of the
    nominal robot in ``pose`` where the caller has them (computed otherwise).
    """
    pose = pose or Pose()
    params = params or FlatQuadrupedParams()
    if nominal is None:
        robot, q0 = flat_quadruped_robot(pose, params)
        st = solve_statics(robot, q0)
        A, Bx, _ = linearize(robot, q0, st.u0, method=linearization)
        _, N, Np = constraint_bases(robot, q0)
    else:
        A, Bx, N, Np = nominal
    samples = sampled_flat_quadrupeds(pose, params, count=count, mass_rel=mass_rel,
                                      length_rel=length_rel, foot_dx=foot_dx, seed=seed)
    # the samples' statics and linearizations with the linear algebra stacked
    # (equal to solve_statics + linearize per sample, to rounding)
    lin = rest_linearizations([r for r, _ in samples], [q for _, q in samples],
                              method=linearization)
    perturbed = list(zip(lin.A, lin.Bx, strict=True))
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
    if isinstance(uncertainty, str) and uncertainty != "default":
        raise RobotError(
            f"uncertainty must be 'default', None or an Uncertainty; got {uncertainty!r}"
        )
    fitted = isinstance(uncertainty, str)
    robot, q0 = flat_quadruped_robot(pose, params)
    model = linear_model_from_robot(
        robot,
        q0,
        uncertainty=None if fitted else uncertainty,
        pose=pose_description(robot, q0),
        extra_parameters={"uncertainty": {"source": "user" if uncertainty is not None
                                          else "none"}},
        linearization=method,
    )
    if fitted:
        # the fit's nominal linearization and bases are the model's own
        nominal = (np.array(model.extra["A_full"]), np.array(model.extra["B_full"]), model.N,
                   model.N_perp)
        unc, unc_info = default_flat_quadruped_uncertainty(
            pose, params, seed=seed, linearization=method, nominal=nominal
        )
        model = replace(model, uncertainty=unc,
                        parameters={**model.parameters, "uncertainty": unc_info})
    if key is not None:
        _CACHE.store[key] = model
    return model
