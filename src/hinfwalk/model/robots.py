"""Built-in robots from ``example-robot-data`` (the optional extra ``hinfwalk[robots]``).

=========  ==========================================  ===========  ======================
name       URDF (example-robot-data 6.0)               contacts     reference pose
=========  ==========================================  ===========  ======================
go2        go2_description/urdf/go2.urdf               4 points     SRDF ``standing``
solo12     solo_description/robots/solo12.urdf         4 points     SRDF ``standing``
anymal     anymal_b_simple_description/.../anymal.urdf 4 points     SRDF ``standing``
anymal-c   anymal_c_simple_description/urdf/anymal     4 points     SRDF ``standing``
talos      talos_data/robots/talos_reduced.urdf        2 flat feet  SRDF ``half_sitting``;
                                                                    torso, arms, head locked
g1         g1_description/urdf/g1_29dof_rev_1_0.urdf   2 flat feet  knees bent 0.6 rad; waist
                                                                    and arms locked
=========  ==========================================  ===========  ======================

Each spatial quadruped on point feet has ``nv = 18``, 12 constraints, 12 active and 24
static states (the paper's Section 5.1 sizing). The humanoids keep their 12 leg joints
(6 per leg) and lock the rest at the reference pose (its mass stays on the pelvis): on
two flat feet they also give 12 active and 24 static states; ``talos-full`` keeps every
joint of ``talos_reduced`` (nv = 38, 52 active states) for the scaling benchmark.
"""

from __future__ import annotations

import importlib.metadata as md
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from hinfwalk.errors import InputError
from hinfwalk.model.linear import ConstrainedLinearModel
from hinfwalk.model.urdf import load_urdf, read_model, urdf_model, urdf_robot

__all__ = [
    "RobotSpec",
    "ROBOTS",
    "robots_dir",
    "robot_files",
    "load_arguments",
    "load_builtin",
    "builtin_robot",
    "builtin_model",
]

_INSTALL = 'pip install "hinfwalk[robots]"'


@dataclass(frozen=True)
class RobotSpec:
    """What the project knows about a built-in robot."""

    name: str
    urdf: str
    srdf: str | None
    contacts: tuple[str, ...]
    contact_type: str
    reference: str | None = None
    keep_joints: tuple[str, ...] | None = None  # lock every other joint (None: keep all)
    overrides: dict = field(default_factory=dict)
    extra_frames: dict = field(default_factory=dict)
    description: str = ""
    #: flat feet: sole centre and half sizes in the contact frame [m] (None: the default)
    sole: tuple | None = None


_TALOS_LEGS = tuple(f"leg_{s}_{i}_joint" for s in ("left", "right") for i in range(1, 7))
_G1_LEGS = tuple(
    f"{s}_{j}_joint"
    for s in ("left", "right")
    for j in ("hip_pitch", "hip_roll", "hip_yaw", "knee", "ankle_pitch", "ankle_roll")
)

ROBOTS: dict[str, RobotSpec] = {
    "go2": RobotSpec(
        "go2",
        "go2_description/urdf/go2.urdf",
        "go2_description/srdf/go2.srdf",
        ("FL_foot", "FR_foot", "RL_foot", "RR_foot"),
        "point",
        "standing",
        description="Unitree Go2 quadruped (16 kg), point feet",
    ),
    "solo12": RobotSpec(
        "solo12",
        "solo_description/robots/solo12.urdf",
        "solo_description/srdf/solo.srdf",
        ("FL_FOOT", "FR_FOOT", "HL_FOOT", "HR_FOOT"),
        "point",
        "standing",
        description="ODRI Solo-12 quadruped (2.5 kg), point feet",
    ),
    "anymal": RobotSpec(
        "anymal",
        "anymal_b_simple_description/robots/anymal.urdf",
        "anymal_b_simple_description/srdf/anymal.srdf",
        ("LF_FOOT", "RF_FOOT", "LH_FOOT", "RH_FOOT"),
        "point",
        "standing",
        description="ANYbotics ANYmal B quadruped (30 kg), point feet",
    ),
    "anymal-c": RobotSpec(
        "anymal-c",
        "anymal_c_simple_description/urdf/anymal.urdf",
        "anymal_c_simple_description/srdf/anymal.srdf",
        ("LF_FOOT", "RF_FOOT", "LH_FOOT", "RH_FOOT"),
        "point",
        "standing",
        description="ANYbotics ANYmal C quadruped (52 kg), point feet",
    ),
    "talos": RobotSpec(
        "talos",
        "talos_data/robots/talos_reduced.urdf",
        "talos_data/srdf/talos.srdf",
        ("left_sole_link", "right_sole_link"),
        "flat",
        "half_sitting",
        keep_joints=_TALOS_LEGS,
        description="PAL TALOS humanoid (90 kg), legs only (upper body locked), flat feet",
        sole=((0.0, 0.0), (0.1, 0.065)),
    ),
    "talos-full": RobotSpec(
        "talos-full",
        "talos_data/robots/talos_reduced.urdf",
        "talos_data/srdf/talos.srdf",
        ("left_sole_link", "right_sole_link"),
        "flat",
        "half_sitting",
        description="PAL TALOS humanoid (90 kg), all 32 joints of talos_reduced, flat feet",
        sole=((0.0, 0.0), (0.1, 0.065)),
    ),
    "g1": RobotSpec(
        "g1",
        "g1_description/urdf/g1_29dof_rev_1_0.urdf",
        None,
        ("left_sole", "right_sole"),
        "flat",
        None,
        keep_joints=_G1_LEGS,
        overrides={
            f"{s}_{j}_joint": v
            for s in ("left", "right")
            for j, v in (("hip_pitch", -0.3), ("knee", 0.6), ("ankle_pitch", -0.3))
        },
        # the soles: 35 mm below the ankle-roll frame (the URDF's contact spheres)
        extra_frames={
            f"{s}_sole": (f"{s}_ankle_roll_link", (0.0, 0.0, -0.035)) for s in ("left", "right")
        },
        description="Unitree G1 humanoid (33 kg), legs only (waist and arms locked), flat feet",
        # the four contact spheres of the URDF's ankle-roll link: x in [-0.05, 0.12],
        # y in [-0.03, 0.03] (the sole frame is 35 mm below that link, x and y unchanged)
        sole=((0.035, 0.0), (0.085, 0.03)),
    ),
}


def robots_dir() -> Path:
    """The ``robots`` folder of the installed ``example-robot-data`` (a cmeel package).

    Raises
    ------
    InputError
        If example-robot-data is not installed, with the command that installs it.
    """
    try:
        files = md.files("example-robot-data") or []
    except md.PackageNotFoundError:
        files = []
    key = "share/example-robot-data/robots/"
    for f in files:
        s = str(f).replace("\\", "/")
        if key in s:
            full = str(Path(f.locate()))
            return Path(full[: full.replace("\\", "/").index(key) + len(key)])
    try:  # the non-cmeel layout (conda, robotpkg): the Python module knows its folder
        import example_robot_data as erd  # type: ignore[import-not-found]

        p = Path(erd.getModelPath("go2_description/urdf/go2.urdf")) / "example-robot-data/robots"
        if p.is_dir():
            return p
    except Exception:  # noqa: BLE001 - any failure means: not usable
        pass
    raise InputError(
        "the built-in robots need the package example-robot-data, which is not installed: "
        f"{_INSTALL}  (or give your own URDF: hinfwalk model urdf PATH --contacts FRAME ...)"
    )


def robot_files(name: str) -> tuple[RobotSpec, Path, Path | None]:
    """The spec, URDF path and SRDF path of a built-in robot."""
    if name not in ROBOTS:
        raise InputError(f"unknown robot {name!r}; built-in: {', '.join(ROBOTS)}")
    spec = ROBOTS[name]
    root = robots_dir()
    urdf = root / spec.urdf
    if not urdf.is_file():
        raise InputError(
            f"{urdf} is missing from the installed example-robot-data (version "
            f"{md.version('example-robot-data')}); {_INSTALL} installs a version that has it"
        )
    srdf = root / spec.srdf if spec.srdf else None
    return spec, urdf, srdf


def load_arguments(name: str) -> tuple[Path, dict]:
    """The URDF path and the :func:`~hinfwalk.model.urdf.urdf_robot` keywords of a built-in
    robot (``sole``, base, SRDF, reference, locked joints, overrides, added frames)."""
    spec, urdf, srdf = robot_files(name)
    locked: tuple[str, ...] = ()
    if spec.keep_joints is not None:
        full = read_model(str(urdf), free_flyer=True)
        locked = tuple(nm for nm in list(full.names)[2:] if nm not in spec.keep_joints)
    kw = {
        "sole": spec.sole,
        "base": "free-flyer",
        "srdf": srdf,
        "reference": spec.reference,
        "locked_joints": locked,
        "overrides": spec.overrides,
        "extra_frames": spec.extra_frames,
    }
    return urdf, kw


def load_builtin(name: str):
    """The :class:`~hinfwalk.model.urdf.LoadedURDF` of a built-in robot."""
    urdf, kw = load_arguments(name)
    kw.pop("sole")
    return load_urdf(urdf, **kw)


def builtin_robot(
    name: str,
    *,
    q: np.ndarray | None = None,
    height: float | None = None,
    pitch: float = 0.0,
    contacts=None,
    contact_type=None,
):
    """``(robot, q0, loaded)`` of a built-in robot standing on its feet."""
    spec = ROBOTS.get(name)
    urdf, kw = load_arguments(name)
    return urdf_robot(
        urdf,
        list(contacts or spec.contacts),
        contact_type or spec.contact_type,
        q=q,
        height=height,
        pitch=pitch,
        name=name,
        **kw,
    )


_CACHE: dict = {}


def builtin_model(
    name: str,
    *,
    q: np.ndarray | None = None,
    height: float | None = None,
    pitch: float = 0.0,
    contacts: list[str] | None = None,
    contact_type: str | None = None,
    uncertainty="default",
    samples: int = 32,
    seed: int = 0,
) -> ConstrainedLinearModel:
    """The :class:`ConstrainedLinearModel` of a built-in robot (see the module table).

    Same arguments as :func:`hinfwalk.model.urdf.urdf_model`; results of the default
    arguments are cached per process (and per linearization method, see
    :func:`hinfwalk.model.linearize.linearization`).
    """
    spec = ROBOTS.get(name)
    if spec is None:
        raise InputError(f"unknown robot {name!r}; built-in: flat-quadruped, {', '.join(ROBOTS)}")
    key = None
    if q is None and (uncertainty is None or isinstance(uncertainty, str)):
        from hinfwalk.model.linearize import default_linearization

        key = (name, height, pitch, tuple(contacts or ()), contact_type, uncertainty, samples, seed,
               default_linearization())
        if key in _CACHE:
            return _CACHE[key]
    urdf, kw = load_arguments(name)
    model = urdf_model(
        urdf,
        list(contacts or spec.contacts),
        contact_type or spec.contact_type,
        q=q,
        height=height,
        pitch=pitch,
        name=name,
        uncertainty=uncertainty,
        samples=samples,
        seed=seed,
        **kw,
    )
    if key is not None:
        _CACHE[key] = model
    return model
