"""``hinfwalk schedule --model ROBOT --grid AXIS=A:B:N ... --method M [design options]
[--workers N | --scheduler ADDR] [--resume] --out DIR``.

Every option of ``hinfwalk design`` is accepted and passed on to each point's design
(also options added to ``hinfwalk design`` later: they are read from its parser);
``--design-option KEY=VALUE`` passes any other keyword of :func:`hinfwalk.design.design`.
Writes ``DIR/schedule.json`` and ``DIR/points/<i>_<j>/{model,controller,point}.json``
(see :mod:`hinfwalk.schedule.build`); progress on stderr, a summary on stdout.

Exit status: 0 when every point was designed and every checked cell centre is
stable; 1 when some point failed or some cell centre is unstable (the schedule is
written and says which); 2 for bad input or an unreachable scheduler.
"""

from __future__ import annotations

import json

from hinfwalk.errors import InputError

__all__ = ["run", "design_options"]

# design options the CLI spells differently from the library
_SPECIAL = ("max_torque", "no_max_cond", "method")


def design_options(args) -> dict:
    """The keyword arguments of :func:`hinfwalk.design.design` given on the command line."""
    kw: dict = {}
    for dest in getattr(args, "design_options", []):
        if dest in _SPECIAL:
            continue
        val = getattr(args, dest, None)
        if val is None or val is False:
            continue
        kw[dest] = val
    torque = getattr(args, "max_torque", None)
    if torque is not None:
        kw["max_torque"] = torque[0] if len(torque) == 1 else list(torque)
    if getattr(args, "no_max_cond", False):
        kw["max_cond"] = None
    for item in getattr(args, "design_option", []) or []:
        if "=" not in item:
            raise InputError(f"--design-option {item!r}: expected KEY=VALUE")
        key, text = (s.strip() for s in item.split("=", 1))
        try:
            value = json.loads(text)
        except json.JSONDecodeError:
            value = text
        kw[key.replace("-", "_")] = value
    return kw


def run(args) -> int:
    from hinfwalk._progress import say
    from hinfwalk.schedule.build import build_schedule
    from hinfwalk.schedule.grid import parse_grid

    axes = parse_grid(args.grid)
    model_options: dict = {"seed": int(args.seed)}
    if args.no_uncertainty:
        model_options["uncertainty"] = None
    if args.samples is not None:
        model_options["samples"] = int(args.samples)
    data = build_schedule(
        args.out, args.model, axes, args.method, design_options(args),
        model_options=model_options, workers=args.workers, scheduler=args.scheduler,
        resume=args.resume, say=lambda m: say(f"hinfwalk schedule: {m}"),
    )
    pts = data["points"]
    ok = [p for p in pts if p["status"] == "ok"]
    valid = [p for p in ok if p["certificate_valid"]]
    cov = data["coverage"] or {}
    ex = data["execution"]
    lines = [
        f"{data['model']} schedule, {data['method']}, grid "
        + " x ".join(f"{k} {len(v)}" for k, v in data["axes"].items())
        + f": {len(ok)} of {len(pts)} points designed ({len(valid)} certified), "
        f"{len(pts) - len(ok)} failed",
        f"  midpoints: {cov.get('stable', 0)} of {cov.get('cells', 0)} cell centres stable "
        f"({cov.get('unstable', 0)} unstable, {cov.get('not_checked', 0)} not checked)",
        f"  {ex['mode']} on {len(ex.get('workers', {}))} worker(s): points "
        f"{ex['points_time_s']:.1f} s, midpoints {ex['midpoints_time_s']:.1f} s -> "
        f"{args.out}/schedule.json",
    ]
    for p in pts:
        if p["status"] != "ok":
            lines.append(f"  point {p['dir'][7:]} {p['pose']}: {p['error'][:200]}")
    print("\n".join(lines))
    return 0 if len(ok) == len(pts) and not cov.get("unstable") else 1
