"""``hinfwalk reproduce --out DIR [--seed S] [--quick] [--solver NAME] [--skip SECTION ...]``.

Runs every experiment of Section 5 (:func:`hinfwalk.experiments.paper.run_all`) and
writes into ``DIR``: ``report.json``, ``report.md`` and the PNG figures. The files
are written into a temporary folder beside ``DIR`` that is moved into place only
when everything is written, so an interrupted run never leaves a half-written
report (an existing ``DIR`` is replaced as a whole). Progress (stage names and
timings) goes to stderr.

Exit status: 0 when every stage ran; 1 when a stage failed unexpectedly (the
report is still written and lists the failure under ``errors``).
"""

from __future__ import annotations

import argparse
import math
import os
import shutil
import signal
import sys
import threading
import time
from pathlib import Path

from hinfwalk.errors import InputError

__all__ = ["run", "reproduce"]


def _progress(t0: float):
    def say(msg: str) -> None:
        print(f"[{time.perf_counter() - t0:7.1f} s] {msg}", file=sys.stderr, flush=True)

    return say


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def _terminate_as_exit():
    """Turn SIGTERM into SystemExit so that the temporary folder is cleaned up."""
    if threading.current_thread() is not threading.main_thread():
        return None

    def handler(signum, frame):  # noqa: ARG001
        raise SystemExit(128 + signum)

    return signal.signal(signal.SIGTERM, handler)


def reproduce(out: str | Path, *, seed: int = 0, quick: bool = False, solver: str | None = None,
              skip: tuple[str, ...] = (), progress=None,
              torque_limit: float | None = None) -> dict:
    """Run the experiments and write the report into ``out`` (atomically).

    Returns
    -------
    dict
        The JSON report that was written.
    """
    from hinfwalk.experiments import figures as figs
    from hinfwalk.experiments import paper, report

    out = Path(out).resolve()
    if out.exists() and not out.is_dir():
        raise InputError(f"--out {out} exists and is not a folder")
    out.parent.mkdir(parents=True, exist_ok=True)
    say = progress or (lambda m: None)
    sections = tuple(s for s in ("robot", "spatial") if s not in skip)
    kw = {}
    if torque_limit is not None:  # one motor limit for every design of the robot section
        if not (math.isfinite(torque_limit) and torque_limit >= 0):
            raise InputError(f"--torque-limit must be >= 0 N m (0: none), got {torque_limit}")
        kw["robot_torque_limit"] = torque_limit or None
    settings = paper.Settings.make(seed=seed, quick=quick, solver=solver, sections=sections,
                                   **kw)
    tmp = out.parent / f".{out.name}.tmp-{os.getpid()}"
    if tmp.exists():
        shutil.rmtree(tmp)
    # leftovers of killed runs (their process is gone) are removed too
    for stale in out.parent.glob(f".{out.name}.tmp-*"):
        pid = stale.name.rsplit("-", 1)[-1]
        if pid.isdigit() and not _alive(int(pid)):
            shutil.rmtree(stale, ignore_errors=True)
    tmp.mkdir()
    previous = _terminate_as_exit()
    try:
        results = paper.run_all(settings, say)
        say("[figures] ...")
        t0 = time.perf_counter()
        written, skipped = figs.make_figures(results, tmp, say)
        for k, why in skipped.items():
            say(f"figure {k} not drawn: {why[:200]}")
        say(f"[figures] done in {time.perf_counter() - t0:.1f} s")
        data = report.to_json(results, written, skipped)
        report.write_json(data, tmp / "report.json")
        report.write_markdown(data, tmp / "report.md")
        # move into place: the old report (if any) is replaced as a whole
        old = None
        if out.exists():
            old = out.parent / f".{out.name}.old-{os.getpid()}"
            out.rename(old)
        tmp.rename(out)
        if old is not None:
            shutil.rmtree(old, ignore_errors=True)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    finally:
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)
    say(f"report written to {out} ({len(written)} figures)")
    return data


def run(args: argparse.Namespace) -> int:
    t0 = time.perf_counter()
    say = _progress(t0)
    skip = tuple(getattr(args, "skip", None) or ())
    data = reproduce(args.out, seed=args.seed, quick=args.quick, solver=args.solver, skip=skip,
                     progress=say, torque_limit=getattr(args, "torque_limit", None))
    claims = data.get("claims") or []
    ok = sum(1 for c in claims if c.get("reproduced") is True)
    no = sum(1 for c in claims if c.get("reproduced") is False)
    say(f"claims: {ok} reproduced, {no} not reproduced, {len(claims) - ok - no} not tested; "
        f"total {time.perf_counter() - t0:.1f} s")
    errors = data.get("errors") or {}
    if errors:
        say(f"{len(errors)} stage(s) failed: {', '.join(errors)} (see report.md)")
        return 1
    return 0
