"""``hinfwalk design --model M [--method METHOD] [...] --out DIR``: write DIR/controller.json.

Without ``--method`` (and without ``--discrete``) the design is the library's default,
``hinfwalk.design(model)``: the robust design for the sampled loop at ``--rate``
(1 kHz by default), a law that stands at its own rate. A named method gives the paper's
continuous design of that method unless ``--discrete`` is given.

``--model`` is a ``model.json`` (or a folder holding one) or a built-in name,
``flat-quadruped`` or ``flat-quadruped-paper``. Warnings of the design (e.g. not
stable at ``--rate``) go to stderr; a short summary goes to stdout.
"""

from __future__ import annotations

import math
import sys
import warnings
from pathlib import Path

from hinfwalk.design.types import save_controller
from hinfwalk.errors import InputError
from hinfwalk.model.linear import ConstrainedLinearModel, load_model

BUILTIN = ("flat-quadruped", "flat-quadruped-paper")


def load(model_arg: str) -> ConstrainedLinearModel:
    """A model from a path or a built-in name."""
    if model_arg == "flat-quadruped-paper":
        from hinfwalk.model.paper import paper_model

        return paper_model()
    if model_arg in BUILTIN:
        from hinfwalk.model.flat_quadruped import flat_quadruped_model

        return flat_quadruped_model()
    path = Path(model_arg)
    if not path.exists():
        raise InputError(
            f"--model {model_arg}: no such file or folder (give a model.json written by "
            f"'hinfwalk model', or a built-in name: {', '.join(BUILTIN)})"
        )
    return load_model(path)


def _fmt(x: float) -> str:
    return "nan" if x is None or (isinstance(x, float) and math.isnan(x)) else f"{x:.4g}"


def run(args) -> int:
    from hinfwalk.design.api import design

    if getattr(args, "gait", None):
        from hinfwalk.commands.design_periodic import run_periodic

        return run_periodic(args)
    if args.model is None:
        raise InputError("give --model (a model.json or a built-in name) or --gait (a gait folder)")
    model = load(args.model)
    scale = getattr(args, "uncertainty_scale", None)
    if scale is not None:
        if not (math.isfinite(scale) and scale >= 0):
            raise InputError(f"--uncertainty-scale must be >= 0, got {scale}")
        if model.uncertainty is None:
            raise InputError("--uncertainty-scale: the model has no uncertainty blocks")
        model = model.with_uncertainty(model.uncertainty.scaled(scale))
    kw = {}
    for opt in ("max_cond", "max_pole", "tol"):
        val = getattr(args, opt, None)
        if val is not None:
            kw[opt] = val
    if getattr(args, "no_max_cond", False):
        kw["max_cond"] = None
    torque = args.max_torque
    if torque is not None and len(torque) == 1:
        torque = torque[0]
    if args.max_gain is not None:
        kw["max_gain"] = args.max_gain
    elif getattr(args, "no_max_gain", False):
        kw["max_gain"] = None
    # no --method and no --discrete: the library's default (hinfwalk.design(model)), the
    # robust design for the sampled loop; a named method alone: its continuous design
    discrete = True if getattr(args, "discrete", False) else (None if args.method is None
                                                               else False)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        ctrl = design(
            model,
            args.method,
            alpha=args.alpha,
            beta=args.beta,
            solver=args.solver,
            max_torque=torque,
            rate=args.rate,
            discrete=discrete,
            integral=bool(getattr(args, "integral", False)),
            **kw,
        )
    for w in caught:
        print(f"hinfwalk design: warning: {w.message}", file=sys.stderr)
    out = save_controller(ctrl, Path(args.out) / "controller.json")
    c = ctrl.certificate
    s = ctrl.solver
    lines = [
        f"{ctrl.method} design for {model.name}: gamma = {_fmt(ctrl.gamma)}, exact H-inf norm "
        f"= {_fmt(c.hinf_norm)}, max Re(eig) = {_fmt(c.max_real_eig)}, "
        f"||K||_2 = {_fmt(c.extra.get('gain_norm_2', math.nan))}, cond(P) = {_fmt(c.cond_P)}",
        f"  certificate {'valid' if c.valid else 'INVALID'}; solver {s.name} ({s.status}), "
        f"{s.n_variables} variables, {s.iterations} iterations, solve {s.solve_time_s:.3f} s, "
        f"wall {s.wall_time_s:.3f} s",
    ]
    disc = c.extra.get("discrete")
    if ctrl.sampling and disc:
        integ = ctrl.sampling.get("integral")
        lines.append(
            f"  sampled law at {_fmt(ctrl.sampling['rate_hz'])} Hz, one sample late"
            f"{' with integral action on rows ' + str(integ['rows']) if integ else ''}: "
            f"spectral radius {disc['spectral_radius']:.6f}, exact discrete H-inf norm "
            f"{_fmt(disc['hinf_norm'])}, LMI margin {_fmt(disc['lmi_margin'])}"
        )
    sampled = c.extra.get("sampled")
    if sampled:
        lines.append(
            f"  at {_fmt(sampled.get('rate_hz'))} Hz: "
            f"{'stable' if sampled.get('stable') else 'NOT stable'}, delay margin "
            + (f"{_fmt(sampled['delay_margin_s'])} s" if sampled.get("delay_margin_s")
               is not None else "not computed (docs/analysis.md: delay margin)")
        )
    lines.append(f"  -> {out}")
    print("\n".join(lines))
    return 0
