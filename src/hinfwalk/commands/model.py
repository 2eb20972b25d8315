"""``hinfwalk model ROBOT --out DIR``: write DIR/model.json."""

from __future__ import annotations

import json
from pathlib import Path

from hinfwalk._io import read_json
from hinfwalk.errors import InputError, ModelFormatError
from hinfwalk.model import robots
from hinfwalk.model.linear import (
    ConstrainedLinearModel,
    Uncertainty,
    model_from_dict,
    save_model,
)
from hinfwalk.model.linearize import linearization
from hinfwalk.model.urdf import load_urdf, read_configuration, urdf_model


def _user_uncertainty(path: str) -> Uncertainty:
    data = read_json(Path(path), "uncertainty file", ModelFormatError)
    if isinstance(data, dict) and "uncertainty" in data:
        data = data["uncertainty"]
    keys = ("M1", "N1", "M2", "N2", "M3", "N3")
    if not isinstance(data, dict) or any(k not in data for k in keys):
        raise ModelFormatError(f"{path}: needs an object with the fields {', '.join(keys)}")
    return Uncertainty(*(data[k] for k in keys))


def model_from_args(args) -> ConstrainedLinearModel:
    """``hinfwalk model urdf PATH --contacts ...`` or ``hinfwalk model go2`` (built-in names)."""
    if getattr(args, "feet", None) is not None:
        raise InputError("--feet is for the flat quadruped only; URDF robots take --q or --height")
    q = None
    samples = getattr(args, "samples", None)
    seed = getattr(args, "seed", None) or 0
    kw = {"height": args.height, "pitch": args.pitch or 0.0, "seed": seed}
    if samples is not None:
        kw["samples"] = samples
    # a user's blocks (--uncertainty) replace the default afterwards: do not sample then
    skip = getattr(args, "no_uncertainty", False) or getattr(args, "uncertainty", None)
    unc = None if skip else "default"
    if args.robot == "urdf":
        if not args.path:
            raise InputError("hinfwalk model urdf PATH --contacts FRAME ...: give the URDF file")
        if not args.contacts:
            raise InputError(
                "name the contact frames: hinfwalk model urdf PATH --contacts FRAME [FRAME ...]"
            )
        load_kw = {
            "base": getattr(args, "base", None) or "auto",
            "srdf": getattr(args, "srdf", None),
            "reference": getattr(args, "reference", None),
            "locked_joints": getattr(args, "lock", None) or (),
        }
        if getattr(args, "q", None):
            q = read_configuration(args.q, load_urdf(args.path, **load_kw).model)
        return urdf_model(
            args.path,
            args.contacts,
            args.contact_type,
            q=q,
            uncertainty=unc,
            **kw,
            **load_kw,
        )
    if args.robot not in robots.ROBOTS:
        raise InputError(
            f"unknown robot {args.robot!r}: built-in are flat-quadruped, flat-quadruped-paper, "
            f"{', '.join(robots.ROBOTS)}; or 'urdf PATH --contacts FRAME ...'"
        )
    if args.path:
        raise InputError(f"built-in robot {args.robot!r} takes no PATH (that is for 'urdf')")
    if args.contacts:
        kw["contacts"], kw["contact_type"] = list(args.contacts), args.contact_type
    elif args.contact_type != "point":  # the robot's own feet, another contact model
        kw["contact_type"] = args.contact_type
    if getattr(args, "q", None):
        q = read_configuration(args.q, robots.load_builtin(args.robot).model)
    return robots.builtin_model(args.robot, q=q, uncertainty=unc, **kw)


def build(args):
    """The model named by the parsed arguments (``--linearization``: the method of every
    linearization inside, see :func:`hinfwalk.model.linearize.linearization`)."""
    method = getattr(args, "linearization", None)
    if method is None or args.robot == "flat-quadruped-paper":
        return _build(args)
    with linearization(method):
        return _build(args)


def _build(args):
    robot = args.robot
    if robot == "flat-quadruped-paper":
        from hinfwalk.model.paper import paper_model

        for opt in ("height", "pitch", "feet", "linearization"):
            if getattr(args, opt, None) is not None:
                raise InputError(
                    f"--{opt} does not apply to flat-quadruped-paper: its matrices are the "
                    "authors' (one fixed pose, printed, not linearized here); use "
                    "flat-quadruped for other poses"
                )
        unc = _user_uncertainty(args.uncertainty) if args.uncertainty else "printed"
        return paper_model(unc)
    if robot == "flat-quadruped":
        from hinfwalk.model.flat_quadruped import Pose, flat_quadruped_model

        kw = {}
        if args.height is not None:
            kw["height"] = args.height
        if args.pitch is not None:
            kw["pitch"] = args.pitch
        if args.feet is not None:
            if len(args.feet) != 2:
                raise InputError("--feet takes two x positions [m], front foot first")
            kw["feet_x"] = tuple(args.feet)
        unc = _user_uncertainty(args.uncertainty) if args.uncertainty else "default"
        model = flat_quadruped_model(Pose(**kw), uncertainty=unc)
    else:
        model = model_from_args(args)
        if args.uncertainty:
            model = model.with_uncertainty(_user_uncertainty(args.uncertainty))
    return model


def run(args) -> int:
    model = build(args)
    # validate what we write by reading it back through the same loader users get
    out = save_model(model, Path(args.out) / "model.json")
    model_from_dict(json.loads(out.read_text()), source=str(out))
    d = model.dims
    print(
        f"{model.name}: {d['n_active']} active states, {d['n_static']} static states, "
        f"{d['n_input']} inputs -> {out}"
    )
    return 0
