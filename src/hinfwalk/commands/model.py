"""``hinfwalk model ROBOT --out DIR``: write DIR/model.json."""

from __future__ import annotations

import json
from pathlib import Path

from hinfwalk.errors import InputError, ModelFormatError
from hinfwalk.model.linear import Uncertainty, model_from_dict, save_model


def _user_uncertainty(path: str) -> Uncertainty:
    try:
        data = json.loads(Path(path).read_text())
    except OSError as exc:
        raise ModelFormatError(f"cannot read uncertainty file {path}: {exc.strerror}") from None
    except json.JSONDecodeError as exc:
        raise ModelFormatError(f"{path} is not valid JSON: {exc.msg} (line {exc.lineno})") from None
    if isinstance(data, dict) and "uncertainty" in data:
        data = data["uncertainty"]
    keys = ("M1", "N1", "M2", "N2", "M3", "N3")
    if not isinstance(data, dict) or any(k not in data for k in keys):
        raise ModelFormatError(f"{path}: needs an object with the fields {', '.join(keys)}")
    return Uncertainty(*(data[k] for k in keys))


def build(args):
    """The model named by the parsed arguments."""
    robot = args.robot
    if robot == "flat-quadruped-paper":
        from hinfwalk.model.paper import paper_model

        for opt in ("height", "pitch", "feet"):
            if getattr(args, opt, None) is not None:
                raise InputError(
                    f"--{opt} does not apply to flat-quadruped-paper: its matrices are the "
                    "authors' (one fixed pose); use flat-quadruped for other poses"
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
        try:
            from hinfwalk.model import urdf
        except ImportError:
            raise InputError(
                f"unknown robot {robot!r}: built-in are 'flat-quadruped' and "
                "'flat-quadruped-paper'; URDF robots need the URDF support (hinfwalk.model.urdf)"
            ) from None
        model = urdf.model_from_args(args)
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
