"""Command-line interface: ``hinfwalk model|design|simulate|reproduce``.

Thin: parses arguments, calls the library (``hinfwalk.commands.<verb>.run``),
turns a :class:`~hinfwalk.errors.HinfwalkError` into a one-line message and exit
status 2.
"""

from __future__ import annotations

import argparse
import importlib
import sys

from hinfwalk.errors import HinfwalkError


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="hinfwalk", description="Robust H-infinity control design for walking robots."
    )
    sub = p.add_subparsers(dest="verb", required=True)

    m = sub.add_parser("model", help="build a constrained linear model (model.json)")
    m.add_argument(
        "robot",
        help="built-in robot name (flat-quadruped, go2, solo12, anymal, talos, ...) or 'urdf'",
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
    m.add_argument("--out", required=True, help="output folder")

    d = sub.add_parser("design", help="synthesize a controller (controller.json)")
    d.add_argument("--model", required=True, help="model.json (or built-in robot name)")
    d.add_argument("--method", default="robust", choices=["hinf", "robust", "clqr", "observer"])
    d.add_argument("--alpha", type=float)
    d.add_argument("--beta", type=float)
    d.add_argument("--solver", default=None,
                   help="native (default; the observer baseline uses CLARABEL), CLARABEL, SCS, "
                   "CVXOPT, MOSEK, or a comma-separated fallback list")
    d.add_argument("--max-gain", type=float, help="bound on ||K||_2")
    d.add_argument(
        "--max-torque", type=float, nargs="+", help="torque bound, one value or one per joint"
    )
    d.add_argument("--rate", type=float, default=1000.0, help="control rate [Hz] (default 1000)")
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
    d.add_argument("--out", required=True, help="output folder")

    s = sub.add_parser("simulate", help="simulate a closed loop")
    s.add_argument("--controller", required=True, help="controller.json")
    s.add_argument("--model", help="model.json (default: the one named in controller.json)")
    s.add_argument("--engine", default="linear", choices=["linear", "nonlinear", "mujoco"])
    s.add_argument("--scenario", default="offset")
    s.add_argument("--duration", type=float, help="simulated time [s] (default per scenario)")
    s.add_argument("--rate", type=float, default=1000.0,
                   help="control rate [Hz] of the robot engines (default 1000)")
    s.add_argument("--delay", type=int, choices=[0, 1], default=1,
                   help="computation delay in samples of the robot engines (default 1)")
    s.add_argument("--out", required=True)

    r = sub.add_parser("reproduce", help="run every experiment of the paper and write a report")
    r.add_argument("--out", required=True)
    r.add_argument("--seed", type=int, default=0)
    r.add_argument("--quick", action="store_true", help="reduced run (under a minute)")
    r.add_argument("--solver", default=None, help="SDP solver of every design (default Clarabel)")
    r.add_argument(
        "--skip",
        nargs="+",
        choices=["robot", "spatial"],
        default=[],
        help="leave out the nonlinear/MuJoCo (robot) or spatial-quadruped section",
    )
    return p


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        module = importlib.import_module(f"hinfwalk.commands.{args.verb}")
        return int(module.run(args) or 0)
    except HinfwalkError as exc:
        print(f"hinfwalk {args.verb}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"hinfwalk {args.verb}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    raise SystemExit(main())
