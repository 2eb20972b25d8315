"""Command-line interface: ``hinfwalk model|design|simulate|analyze|schedule|gait|reproduce``
and ``hinfwalk warmup``.

Thin: parses arguments, calls the library (``hinfwalk.commands.<verb>.run``),
turns a :class:`~hinfwalk.errors.HinfwalkError` into a one-line message and exit
status 2.
"""

from __future__ import annotations

import argparse
import contextlib
import importlib
import io
import sys

from hinfwalk.errors import HinfwalkError


def build_parser() -> argparse.ArgumentParser:
    from hinfwalk import __version__

    p = argparse.ArgumentParser(
        prog="hinfwalk", description="Robust H-infinity control design for walking robots."
    )
    p.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    sub = p.add_subparsers(dest="verb", required=True)

    m = sub.add_parser("model", help="build a constrained linear model (model.json)")
    m.add_argument(
        "robot",
        help="built-in robot name (flat-quadruped, flat-quadruped-paper: the authors' matrices, "
        "go2, solo12, anymal, talos, ...) or 'urdf'",
    )
    m.add_argument("path", nargs="?", help="URDF file (with robot 'urdf')")
    m.add_argument("--contacts", nargs="+", metavar="FRAME", help="contact frames (URDF)")
    m.add_argument(
        "--contact-type", choices=["point", "flat"], default="point", help="contact model (URDF)"
    )
    m.add_argument("--height", type=float, help="body height [m]")
    m.add_argument("--pitch", type=float, help="body pitch [rad]")
    m.add_argument(
        "--feet", type=float, nargs="+", metavar="X", help="foot x positions [m], front first"
    )
    m.add_argument("--uncertainty", help="JSON file with the blocks M1..N3 to use instead")
    m.add_argument("--q", help="standing configuration (JSON list or numbers; URDF robots)")
    m.add_argument("--srdf", help="SRDF with the reference group state (URDF)")
    m.add_argument("--reference", help="SRDF group state to start from (default: standing)")
    m.add_argument(
        "--base",
        choices=["auto", "free-flyer", "urdf"],
        default="auto",
        help="floating base: added free flyer, or the URDF's own effort-0 joints (URDF)",
    )
    m.add_argument("--lock", nargs="+", metavar="JOINT", help="joints frozen at the reference")
    m.add_argument("--samples", type=int, help="uncertainty samples of a URDF robot (default 32)")
    m.add_argument("--seed", type=int, default=0, help="seed of the uncertainty sampling")
    m.add_argument(
        "--no-uncertainty", action="store_true", help="no uncertainty blocks (URDF robots)"
    )
    m.add_argument(
        "--linearization", choices=["analytical", "fd"], default=None,
        help="how the model and its uncertainty samples are linearized: Pinocchio's "
        "analytical derivatives (default) or central finite differences (the cross-check); "
        "recorded in model.json under parameters.linearization",
    )
    m.add_argument("--out", required=True, help="output folder")

    d = sub.add_parser("design", help="synthesize a controller (controller.json)")
    d.add_argument("--model", help="model.json (or built-in robot name); or --gait")
    d.add_argument("--gait", help="a gait folder written by 'hinfwalk gait': periodic gains "
                   "along it (--method robust, hinf or clqr), written with gains.npz")
    d.add_argument("--static-states", choices=["exogenous", "feedback"], default="exogenous",
                   help="with --gait: the stance feet's errors as a disturbance (the paper's "
                   "split), or measured, fed back, with terrain at touchdown as disturbance")
    d.add_argument("--method", default=None, choices=["hinf", "robust", "clqr", "observer"],
                   help="the design (default, as hinfwalk.design(model): robust for the "
                   "sampled loop at --rate; a named method gives its continuous design "
                   "unless --discrete)")
    d.add_argument("--alpha", type=float)
    d.add_argument("--beta", type=float)
    d.add_argument("--solver", default=None,
                   help="native (default, CLARABEL as fallback), CLARABEL, SCS, "
                   "CVXOPT, MOSEK, or a comma-separated fallback list")
    d.add_argument("--max-gain", type=float,
                   help="bound on ||K||_2 (default: none for a named method's continuous design; "
                   "500 for the sampled ones)")
    d.add_argument("--no-max-gain", action="store_true",
                   help="no bound on ||K||_2 (also for --discrete)")
    d.add_argument(
        "--max-torque", type=float, nargs="+", help="torque bound, one value or one per joint"
    )
    d.add_argument("--rate", type=float, default=1000.0, help="control rate [Hz] (default 1000)")
    d.add_argument(
        "--discrete", action="store_true",
        help="design for the sampled loop at --rate (zero-order hold, one sample of delay; "
             "law u[k+1] = K r[k] + K_u u[k]; clqr: DLQR on that loop)",
    )
    d.add_argument(
        "--integral", action="store_true",
        help="with --discrete: integral action on the position rows of r",
    )
    d.add_argument(
        "--max-cond", type=float, help="bound on cond(P) (default 1e3; see docs/design.md)"
    )
    d.add_argument(
        "--no-max-cond", action="store_true", help="no bound on cond(P): the paper's problem"
    )
    d.add_argument("--max-pole", type=float, help="closed-loop poles in |lambda| <= this [rad/s]")
    d.add_argument("--tol", type=float, help="solver tolerance")
    d.add_argument(
        "--uncertainty-scale", type=float, help="multiply the model's M blocks by this factor"
    )
    d.add_argument("--uncertainty-samples", type=int,
                   help="with --gait --method robust: perturbed robots the per-knot "
                   "uncertainty is fitted to (default 8)")
    d.add_argument("--realizations", type=int,
                   help="with --gait --method robust: realizations of the uncertainty the "
                   "gains are checked on (default 100)")
    d.add_argument("--length-rel", type=float,
                   help="with --gait --method robust: relative box on every link length in "
                   "the perturbed robots (default 0.005; 0 samples the masses alone)")
    d.add_argument("--young-scalars", choices=["period", "phase"],
                   help="with --gait --method robust: one Young's scalar over the period "
                   "(default), or one per phase of the gait, searched from the best single "
                   "one (a lower gamma, about twice the synthesis time)")
    d.add_argument("--gamma-margin", type=float,
                   help="with --gait --method hinf: the gains at (1 + margin) times the least "
                   "gamma (default 0.05; 0 takes the optimum, where the saddle-point gains "
                   "grow without bound at the knots before a touchdown)")
    d.add_argument("--out", required=True, help="output folder")

    s = sub.add_parser("simulate", help="simulate a closed loop")
    s.add_argument("--controller", help="controller.json (or --schedule)")
    s.add_argument("--schedule", help="a schedule folder written by 'hinfwalk schedule': runs "
                   "its interpolated law at the measured pose (robot engines)")
    s.add_argument("--model", help="model.json (default: the one named in controller.json)")
    s.add_argument("--engine", default="linear", choices=["linear", "nonlinear", "mujoco"],
                   help="linear model, nonlinear robot (Pinocchio) or MuJoCo; the robot engines "
                        "run every robot of 'hinfwalk model' (MuJoCo writes OUT/robot.xml)")
    s.add_argument("--scenario", default="offset")
    s.add_argument("--duration", type=float, help="simulated time [s] (default per scenario)")
    s.add_argument("--rate", type=float, default=None,
                   help="control rate [Hz] of the robot engines (default: the controller's "
                        "own rate for a sampled design, else 1000)")
    s.add_argument("--delay", type=int, choices=[0, 1], default=None,
                   help="computation delay in samples of the robot engines (default 1; a "
                        "sampled design runs its own law, one sample late)")
    s.add_argument("--torque-limit", type=float, nargs="+", default=None,
                   help="motor saturation [N m] of the robot engines: one value or one per "
                        "joint (the law clips its command)")
    s.add_argument("--seed", type=int, default=0,
                   help="seed of a walking scenario's push phases and terrain (periodic "
                        "controllers: scenarios walk, push, mismatch, terrain, slip)")
    s.add_argument("--feedforward", action="store_true",
                   help="periodic controllers: the reference torques alone, no feedback")
    s.add_argument("--no-replan", action="store_true",
                   help="periodic controllers without static-state feedback: keep the "
                        "reference's footholds (no shift by the measured feet's common error)")
    s.add_argument("--out", required=True)

    a = sub.add_parser("analyze", help="worst-case gain and stability margin (analysis.json)")
    a.add_argument("--model", required=True, help="model.json (or built-in robot name)")
    a.add_argument("--controller", required=True, help="controller.json (or its folder)")
    a.add_argument("--kappa", type=float, default=1.0, help="bound on ||F_i||_2 (default 1)")
    a.add_argument("--samples", type=int, default=200, help="random realizations (default 200)")
    a.add_argument("--seed", type=int, default=0)
    aw = a.add_mutually_exclusive_group()
    aw.add_argument("--workers", type=int,
                    help="evaluate the samples on a local Dask cluster of N processes")
    aw.add_argument("--scheduler", help="evaluate the samples on a running Dask scheduler "
                    "(tcp://HOST:PORT)")
    a.add_argument("--out", required=True, help="output folder")

    _schedule_parser(sub, d)
    _gait_parser(sub)

    r = sub.add_parser("reproduce", help="run every experiment of the paper and write a report")
    r.add_argument("--out", required=True)
    r.add_argument("--seed", type=int, default=0)
    r.add_argument("--quick", action="store_true", help="reduced run (under a minute)")
    r.add_argument("--solver", default=None,
                   help="SDP solver of every design (default: native, CLARABEL as fallback; "
                   "Table 2 solves the hinf and robust designs with both)")
    r.add_argument(
        "--skip",
        nargs="+",
        choices=["robot", "spatial", "robot-urdf", "walking", "fronts"],
        default=[],
        help="leave out the nonlinear/MuJoCo (robot), spatial-quadruped, URDF robots "
             "(robot-urdf: go2 and g1 on both robot engines), walking (go2 trotting and "
             "crawling on its periodic gains in both robot engines) or trade-off fronts "
             "(fronts: every design family swept along its knob on the robot's sampled "
             "loop) section",
    )
    r.add_argument("--jobs", type=int, default=None,
                   help="local worker processes for the independent stages (URDF robots, "
                   "walking, spatial, robot section, realization studies); default one per "
                   "core, at most 4; 1: one stage after the other (same numbers)")
    rw = r.add_mutually_exclusive_group()
    rw.add_argument("--workers", type=int, help="alpha / kappa sweeps on a local Dask cluster")
    rw.add_argument("--scheduler", help="alpha / kappa sweeps on a running Dask scheduler")
    r.add_argument("--torque-limit", type=float, default=None,
                   help="motor saturation [N m] of every design in the robot section "
                        "(default 50; 0 for none)")
    sub.add_parser("warmup", help="compile the native solver's iteration now (numba, "
                   "cached on disk; a design never waits for it: until it is cached the "
                   "numpy iteration answers and a background process compiles it)")
    for verb_parser in [p, *sub.choices.values()]:  # every verb, also ones added later
        verb_parser.add_argument(
            "-q", "--quiet", action="store_true",
            default=False if verb_parser is p else argparse.SUPPRESS,
            help="no progress bars or progress lines, no summary on stdout (errors and "
            "warnings still go to stderr)",
        )
    return p


def _schedule_parser(sub, design_parser: argparse.ArgumentParser) -> None:
    """``hinfwalk schedule``: its own options and every option of ``hinfwalk design``."""
    g = sub.add_parser("schedule", help="a gain schedule over poses (schedule.json)")
    g.add_argument("--model", required=True, help="built-in robot (flat-quadruped, go2, ...)")
    g.add_argument("--grid", required=True, nargs="+", metavar="AXIS=START:STOP:COUNT",
                   help="pose axes, e.g. height=0.38:0.48:6 pitch=-0.15:0.15:7")
    g.add_argument("--method", default="robust", choices=["hinf", "robust", "clqr", "observer"],
                   help="the design of every point (default robust, continuous unless "
                   "--discrete)")
    g.add_argument("--design-option", action="append", default=[], metavar="KEY=VALUE",
                   help="another keyword of hinfwalk.design (VALUE read as JSON)")
    g.add_argument("--no-uncertainty", action="store_true",
                   help="models without uncertainty blocks (enough for --method hinf)")
    g.add_argument("--seed", type=int, default=0, help="seed of the uncertainty sampling")
    g.add_argument("--samples", type=int, help="uncertainty samples of a URDF robot")
    w = g.add_mutually_exclusive_group()
    w.add_argument("--workers", type=int, help="run on a local Dask cluster of N processes")
    w.add_argument("--scheduler", help="run on a running Dask scheduler (tcp://HOST:PORT)")
    g.add_argument("--resume", action="store_true", help="keep the points already written")
    g.add_argument("--out", required=True, help="output folder")
    shared = []
    for action in design_parser._actions:  # every design option, also those added later
        own = any(o in g._option_string_actions for o in action.option_strings)
        if action.dest not in ("help", "model", "out", "gait", "static_states",
                               "uncertainty_samples", "realizations", "gamma_margin",
                               "young_scalars", "length_rel") and not own:
            g._add_action(action)
            shared.append(action.dest)
    g.set_defaults(design_options=shared)


def _gait_parser(sub) -> None:
    """``hinfwalk gait``: a periodic reference gait (gait.json, trajectory.npz)."""
    g = sub.add_parser("gait", help="a periodic reference gait (gait.json, trajectory.npz)")
    g.add_argument("robot", help="built-in quadruped on point feet (go2, solo12, anymal, ...)")
    g.add_argument("--gait", default="trot", choices=["trot", "crawl"])
    g.add_argument("--speed", type=float, help="forward speed [m/s] (trot 0.3, crawl 0.1)")
    g.add_argument("--period", type=float, help="gait period [s] (trot 0.5, crawl 1.6)")
    g.add_argument("--duty", type=float, help="duty factor (trot 0.6, crawl 0.85)")
    g.add_argument("--step-height", type=float, default=0.06, help="swing height [m]")
    g.add_argument("--rate", type=float, default=1000.0, help="knots per second (default 1000)")
    g.add_argument("--mu", type=float, default=0.8, help="friction coefficient (default 0.8)")
    g.add_argument("--out", required=True, help="output folder")


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    from hinfwalk import _progress
    from hinfwalk._io import check_out_dir

    _progress.set_quiet(args.quiet)
    try:
        if getattr(args, "out", None):
            check_out_dir(args.out)  # before any work: a clear error, nothing written
        module = importlib.import_module(f"hinfwalk.commands.{args.verb}")
        with contextlib.redirect_stdout(io.StringIO()) if args.quiet else contextlib.nullcontext():
            return int(module.run(args) or 0)
    except HinfwalkError as exc:
        print(f"hinfwalk {args.verb}: error: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:  # a file system refusal while writing: one line, no traceback
        where = f" ({exc.filename})" if exc.filename else ""
        print(f"hinfwalk {args.verb}: error: {exc.strerror or exc}{where}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"hinfwalk {args.verb}: interrupted", file=sys.stderr)
        return 130
    finally:
        _progress.set_quiet(False)


if __name__ == "__main__":
    raise SystemExit(main())
