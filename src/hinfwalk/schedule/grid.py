"""The grid of a gain schedule: its axes (numeric pose options) and the model at a pose.

Axes by robot:

* ``flat-quadruped``: ``height`` (body centre above the ground, m), ``pitch`` (rad),
  ``front_foot_x`` and ``rear_foot_x`` (foot x on the ground, m; a foot whose axis is
  not on the grid stands under its hip), the options of ``hinfwalk model
  flat-quadruped --height --pitch --feet``;
* the built-in URDF robots (``go2``, ``solo12``, ``anymal``, ...): ``height`` (base
  height, m) and ``pitch`` (rad), the options of ``hinfwalk model ROBOT --height --pitch``.

An axis is written ``NAME=START:STOP:COUNT`` (``COUNT`` points from ``START`` to ``STOP``
inclusive, as :func:`numpy.linspace`), ``NAME=V1,V2,...`` (increasing values) or
``NAME=V`` (one value).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from hinfwalk.errors import InputError
from hinfwalk.model.linear import ConstrainedLinearModel

__all__ = ["FLAT_AXES", "URDF_AXES", "parse_axis", "parse_grid", "check_axes", "point_model",
           "robot_names"]

FLAT_AXES = ("height", "pitch", "front_foot_x", "rear_foot_x")
URDF_AXES = ("height", "pitch")


def robot_names() -> list[str]:
    """The built-in robots a schedule can be made for."""
    from hinfwalk.model.robots import ROBOTS

    return ["flat-quadruped", *ROBOTS]


def parse_axis(text: str) -> tuple[str, tuple[float, ...]]:
    """``"height=0.38:0.48:6"`` -> ``("height", (0.38, 0.40, ..., 0.48))``.

    Raises
    ------
    InputError
        Naming the expected form.
    """
    form = "NAME=START:STOP:COUNT, NAME=V1,V2,... or NAME=V"
    if "=" not in text:
        raise InputError(f"--grid {text!r}: expected {form}")
    name, spec = (s.strip() for s in text.split("=", 1))
    name = name.replace("-", "_")
    try:
        if ":" in spec:
            parts = spec.split(":")
            if len(parts) != 3:
                raise ValueError
            a, b = float(parts[0]), float(parts[1])
            n = int(parts[2])
            if n < 1 or (n == 1 and a != b) or str(n) != parts[2].strip():
                raise ValueError
            values = tuple(float(v) for v in np.linspace(a, b, n))
        else:
            values = tuple(float(v) for v in spec.split(","))
    except ValueError:
        raise InputError(f"--grid {text!r}: expected {form} (COUNT a positive integer; "
                         "COUNT 1 needs START = STOP)") from None
    if not all(math.isfinite(v) for v in values):
        raise InputError(f"--grid {text!r}: values must be finite numbers")
    if any(b <= a for a, b in zip(values, values[1:], strict=False)):
        raise InputError(f"--grid {text!r}: values must be strictly increasing")
    return name, values


def parse_grid(texts: list[str]) -> dict[str, tuple[float, ...]]:
    """Axes in the order given; each name once."""
    if not texts:
        raise InputError("--grid needs at least one axis, e.g. height=0.38:0.48:6")
    axes: dict[str, tuple[float, ...]] = {}
    for t in texts:
        name, values = parse_axis(t)
        if name in axes:
            raise InputError(f"--grid: axis {name!r} given twice")
        axes[name] = values
    return axes


def check_axes(robot: str, axes: dict[str, Any]) -> None:
    """Every axis must be a numeric pose option of ``robot``."""
    names = robot_names()
    if robot not in names:
        raise InputError(f"--model {robot!r}: a schedule needs a built-in robot: "
                         f"{', '.join(names)}")
    allowed = FLAT_AXES if robot == "flat-quadruped" else URDF_AXES
    bad = [a for a in axes if a not in allowed]
    if bad:
        raise InputError(f"--grid axis {', '.join(bad)} is not a pose option of {robot}; "
                         f"its axes are {', '.join(allowed)}")


def point_model(robot: str, pose: dict[str, float], model_options: dict[str, Any] | None = None
                ) -> ConstrainedLinearModel:
    """The model of ``robot`` standing at ``pose`` (axis name -> value).

    Parameters
    ----------
    robot : str
        ``"flat-quadruped"`` or a built-in URDF robot.
    pose : dict
        Values of the grid axes; the other pose options keep their defaults.
    model_options : dict, optional
        ``seed`` (uncertainty sampling), ``samples`` (URDF robots), ``uncertainty``
        (``"default"`` or ``None``: no blocks; the nominal designs do not need them).

    Raises
    ------
    RobotError
        The pose cannot be reached (legs too short) or cannot stand.
    """
    opts = dict(model_options or {})
    unc = opts.get("uncertainty", "default")
    seed = int(opts.get("seed", 0))
    check_axes(robot, pose)
    if robot == "flat-quadruped":
        from hinfwalk.model.flat_quadruped import FlatQuadrupedParams, Pose, flat_quadruped_model

        kw: dict[str, Any] = {}
        for k in ("height", "pitch"):
            if k in pose:
                kw[k] = float(pose[k])
        if "front_foot_x" in pose or "rear_foot_x" in pose:
            half = FlatQuadrupedParams().l2 / 2 * math.cos(kw.get("pitch", 0.0))
            kw["feet_x"] = (float(pose.get("front_foot_x", half)),
                            float(pose.get("rear_foot_x", -half)))
        return flat_quadruped_model(Pose(**kw), uncertainty=unc, seed=seed)
    from hinfwalk.model.robots import builtin_model

    kw = {"height": pose.get("height"), "pitch": float(pose.get("pitch", 0.0)), "seed": seed,
          "uncertainty": unc}
    if opts.get("samples") is not None:
        kw["samples"] = int(opts["samples"])
    return builtin_model(robot, **kw)
