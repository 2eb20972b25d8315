"""``hinfwalk reproduce --out DIR [--seed S] [--quick] [--solver NAME] [--skip SECTION ...]``.

Runs every experiment of Section 5 (:func:`hinfwalk.experiments.paper.run_all`) and
writes into ``DIR``: ``report.json``, ``report.md`` and the PNG figures. The files
are written into a temporary folder beside ``DIR`` that is moved into place only
when everything is written, in one atomic step (:func:`swap_into_place`), so at
every instant ``DIR`` holds either the complete old report or the complete new one
(an existing ``DIR`` is replaced as a whole). Progress (stage names and timings)
goes to stderr.

Exit status: 0 when every stage ran; 1 when a stage failed unexpectedly (the
report is still written and lists the failure under ``errors``).
"""

from __future__ import annotations

import argparse
import contextlib
import ctypes
import ctypes.util
import errno
import math
import os
import shutil
import signal
import sys
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from hinfwalk.errors import InputError

__all__ = ["QUICK_DPI", "run", "reproduce", "swap_into_place", "walking_stage"]

#: Resolution of the figures of ``--quick`` [dpi] (a full run: 110).
QUICK_DPI = 60


def _progress(t0: float):
    from hinfwalk._progress import say as _say

    def say(msg: str) -> None:
        _say(f"[{time.perf_counter() - t0:7.1f} s] {msg}")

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
    """Turn SIGTERM into SystemExit so that the temporary folder is cleaned up.

    Once: the first signal raises, later ones are ignored until the caller restores the
    previous handler, so that a second SIGTERM (a repeated ``kill``, or the one a worker
    ended by the same signal passes on, :func:`hinfwalk.experiments.lanes.pass_on_stop`)
    does not interrupt the clean-up it started. Returns the previous handler (``None``
    off the main thread, where nothing is installed)."""
    if threading.current_thread() is not threading.main_thread():
        return None

    def handler(signum, frame):  # noqa: ARG001
        signal.signal(signum, signal.SIG_IGN)
        raise SystemExit(128 + signum)

    return signal.signal(signal.SIGTERM, handler)


_RENAME_EXCHANGE = 2  # linux/fs.h


def _exchange(a: Path, b: Path) -> bool:
    """Exchange the two existing paths ``a`` and ``b`` in one atomic step.

    Linux's ``renameat2(..., RENAME_EXCHANGE)``. Returns ``False`` (nothing done)
    where the platform or the file system does not offer it; raises ``OSError`` on
    any other failure.
    """
    if not sys.platform.startswith("linux"):
        return False
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or None, use_errno=True)
        renameat2 = libc.renameat2
    except (OSError, AttributeError):
        return False
    renameat2.argtypes = [ctypes.c_int, ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p,
                          ctypes.c_uint]
    renameat2.restype = ctypes.c_int
    at_fdcwd = -100
    if renameat2(at_fdcwd, os.fsencode(a), at_fdcwd, os.fsencode(b), _RENAME_EXCHANGE) == 0:
        return True
    err = ctypes.get_errno()
    if err in (errno.ENOSYS, errno.EINVAL, errno.ENOTSUP, errno.EOPNOTSUPP):
        return False
    raise OSError(err, os.strerror(err), str(a), None, str(b))


def swap_into_place(new: Path, out: Path) -> Path | None:
    """Put the complete folder ``new`` at ``out`` in one atomic step.

    * ``out`` absent: one ``rename(new, out)``.
    * ``out`` present: the two folders are exchanged atomically (:func:`_exchange`);
      ``new``'s path then holds the old report, returned for the caller to delete.
      At no instant is ``out`` missing or partly written.
    * Where no atomic exchange exists (not Linux, or a file system without it), the
      old folder is renamed aside (to ``.DIR.old-PID``) and ``new`` renamed to
      ``out``: between the two renames ``out`` is absent, the old report intact
      beside it; if the second rename fails the first is undone.

    Returns
    -------
    Path or None
        Where the old report now is (to be removed), ``None`` if there was none.
    """
    if not out.exists() and not out.is_symlink():
        os.rename(new, out)
        return None
    if _exchange(new, out):
        return new
    old = out.parent / f".{out.name}.old-{os.getpid()}"
    os.rename(out, old)
    try:
        os.rename(new, out)
    except BaseException:
        os.rename(old, out)
        raise
    return old


def _lane_section(results: dict, key: str, label: str, task, skip: tuple[str, ...], say, *,
                  skip_reason: str, keep: Callable[[Any], Any],
                  draw: Callable[[Any, Path], None],
                  after: Callable[[bool], None] | None = None):
    """Collect one lane stage's result into ``results[key]``; return its figure writer.

    Shared by the sections that run on a worker lane
    (:meth:`hinfwalk.experiments.lanes.Lanes.submit`): a skipped section and a failed stage
    are recorded (the failure under ``errors``, not fatal), the stage time goes to
    ``meta.stage_times_s``, and ``after(ok)`` runs once the entry is set (``ok`` False when
    skipped or failed). ``keep`` maps the stage's result to the report entry;
    ``draw(result, folder)`` writes the section's figures, and the returned writer gives its
    error text instead of raising."""
    from hinfwalk.experiments.lanes import collect

    if label in skip or task is None:
        results[key] = {"available": False, "reason": skip_reason}
        if after is not None:
            after(False)
        return None
    say(f"[{label}] ...")
    try:
        res, seconds = collect(task, say)
    except Exception as exc:  # noqa: BLE001 - one section's failure is reported, not fatal
        results[key] = {"available": False, "reason": f"stage failed: {exc}"}
        results.setdefault("errors", {})[key] = str(exc)
        if after is not None:
            after(False)
        return None
    results[key] = keep(res)
    results.setdefault("meta", {}).setdefault("stage_times_s", {})[key] = seconds
    if after is not None:
        after(True)
    say(f"[{label}] done in {seconds:.1f} s")

    def writer(folder: Path):
        try:
            draw(res, folder)
            return None
        except Exception as exc:  # noqa: BLE001
            return str(exc)[:200]

    return writer


def _robot_urdf(results: dict, task, skip: tuple[str, ...], say):
    """The URDF robots' section (go2, g1 on both robot engines) into ``results``, from
    its ``task`` (:meth:`hinfwalk.experiments.lanes.Lanes.submit`)."""
    from hinfwalk.experiments import robot_urdf

    return _lane_section(
        results, "robot_urdf", "robot-urdf", task, skip, say, skip_reason="section skipped",
        keep=lambda sec: {k: v for k, v in sec.items() if not k.startswith("_")},
        draw=lambda sec, folder: robot_urdf.plot_robot_urdf(sec, folder / robot_urdf.FIGURE))


def _fronts(results: dict, task, skip: tuple[str, ...], say):
    """The trade-off fronts (:mod:`hinfwalk.experiments.fronts`) into ``results`` from their
    ``task``; the claim rows are recomputed with them (the steady-state rows compare the
    families at matched effort). Returns the function that draws their figure."""
    from hinfwalk.experiments import fronts, paper

    def claims(ok: bool):
        if ok or isinstance(results.get("claims"), list):
            results["claims"] = paper.claims(results)  # a missing section's row says why

    return _lane_section(
        results, "fronts", "fronts", task, skip, say,
        skip_reason="section skipped (--skip fronts)", keep=lambda sec: sec,
        draw=lambda sec, folder: fronts.plot_fronts(sec, folder / fronts.FIGURE), after=claims)


def walking_stage(quick: bool, progress=None) -> dict:
    """The walking comparison (go2's trot and crawl on their periodic gains in both robot
    engines) and its Floquet analysis, in a folder of its own that is removed afterwards
    (a stage of :class:`~hinfwalk.experiments.lanes.Lanes`: plain arguments, its result
    returned)."""
    import tempfile

    from hinfwalk.experiments import walking

    work = Path(tempfile.mkdtemp(prefix="hinfwalk-walking-"))
    try:
        kw = walking.QUICK if quick else walking.FULL
        res = walking.walking_comparison(work, progress=progress, **kw)
        walking.floquet(res)
        return res
    finally:
        shutil.rmtree(work, ignore_errors=True)


def _walking(results: dict, task, skip: tuple[str, ...], say):
    """The walking section into ``results``, from its ``task``
    (:meth:`hinfwalk.experiments.lanes.Lanes.submit` of :func:`walking_stage`); returns the
    function that writes its figures and ``walking.md``."""
    from hinfwalk.experiments import walking

    def draw(res, folder: Path):
        results["walking"]["figures"] = walking.plot_walking(res, folder)
        walking.write_markdown(results["walking"], folder / "walking.md")

    return _lane_section(results, "walking", "walking", task, skip, say,
                         skip_reason="section skipped", keep=walking.summary, draw=draw)


def reproduce(out: str | Path, *, seed: int = 0, quick: bool = False, solver: str | None = None,
              skip: tuple[str, ...] = (), progress=None, workers: int | None = None,
              scheduler: str | None = None, torque_limit: float | None = None,
              jobs: int | None = None) -> dict:
    """Run the experiments and write the report into ``out`` (atomically).

    ``jobs``: local worker processes for the independent stages (the URDF robots, the
    walking section, the trade-off fronts, the spatial quadruped, the robot section, the
    realization studies;
    :class:`hinfwalk.experiments.lanes.Lanes`); default one per core (at most 4), 1: every
    stage in this process, one after the other. The numbers do not depend on it.

    Returns
    -------
    dict
        The JSON report that was written.
    """
    from hinfwalk.experiments import figures as figs
    from hinfwalk.experiments import fronts, paper, plotting, report, robot_urdf
    from hinfwalk.experiments.lanes import Lanes

    out = Path(out).resolve()
    if out.exists() and not out.is_dir():
        raise InputError(f"--out {out} exists and is not a folder")
    if jobs is not None and (int(jobs) != jobs or jobs < 1):
        raise InputError(f"--jobs must be a positive integer, got {jobs!r}")
    out.parent.mkdir(parents=True, exist_ok=True)
    say = progress or (lambda m: None)
    sections = tuple(s for s in ("robot", "spatial") if s not in skip)
    kw = {}
    if torque_limit is not None:  # one motor limit for every design of the robot section
        if not (math.isfinite(torque_limit) and torque_limit >= 0):
            raise InputError(f"--torque-limit must be >= 0 N m (0: none), got {torque_limit}")
        kw["robot_torque_limit"] = torque_limit or None
    settings = paper.Settings.make(seed=seed, quick=quick, solver=solver, sections=sections,
                                   workers=workers, scheduler=scheduler, **kw)
    tmp = out.parent / f".{out.name}.tmp-{os.getpid()}"
    if tmp.exists():
        shutil.rmtree(tmp)
    # leftovers of killed runs (their process is gone) are removed too; an old report
    # set aside by a run killed between the two renames of the non-atomic fallback of
    # swap_into_place is put back first
    for kind in ("old", "tmp"):
        for stale in sorted(out.parent.glob(f".{out.name}.{kind}-*")):
            pid = stale.name.rsplit("-", 1)[-1]
            if not pid.isdigit() or _alive(int(pid)):
                continue
            if kind == "old" and not out.exists():
                with contextlib.suppress(OSError):
                    os.rename(stale, out)
                continue  # restored, or kept where it is if it could not be
            shutil.rmtree(stale, ignore_errors=True)
    tmp.mkdir()
    previous = _terminate_as_exit()
    stack = contextlib.ExitStack()
    try:
        with Lanes(jobs) as lanes:
            if lanes.parallel:
                say(f"independent stages on {lanes.jobs} worker processes")
            urdf_task = (None if "robot-urdf" in skip else lanes.submit(
                "robot_urdf", robot_urdf.robot_urdf_section, quick=quick, progress=True))
            # the walking section depends on nothing the other stages compute: handed out
            # at once (without lanes it runs where it is collected)
            walking_task = (None if "walking" in skip else lanes.submit(
                "walking", walking_stage, quick, progress=True))
            fronts_task = (None if "fronts" in skip else lanes.submit(
                "fronts", fronts.fronts_section, quick=quick, progress=True, solver=solver,
                torque_limit=settings.robot_torque_limit, seed=seed))
            results = paper.run_all(settings, say, **({"lanes": lanes} if lanes.parallel
                                                       else {}))
            urdf_fig = _robot_urdf(results, urdf_task, skip, say)
            fronts_fig = _fronts(results, fronts_task, skip, say)
            walking_fig = _walking(results, walking_task, skip, say)
            meta = results.setdefault("meta", {})
            meta["jobs"] = lanes.jobs
            meta["stages_in_workers"] = list(lanes.submitted) if lanes.parallel else []
            say("[figures] ...")
            t0 = time.perf_counter()
            # --quick draws the same figures at a lower resolution (rendering is a tenth
            # of a quick run; the report's numbers do not depend on it)
            low = plotting.resolution(QUICK_DPI) if quick else contextlib.nullcontext()
            stack.enter_context(low)
            lane_written: dict[str, str] = {}
            lane_skipped: dict[str, str] = {}

            def lane_figures() -> None:
                """The figures of the sections that ran on worker lanes (their writers
                keep state in this process: the walking section's file list)."""
                for key, writer, names in (
                        ("robot_urdf", urdf_fig, lambda: {"robot_urdf": "fig_robot_urdf.png"}),
                        ("fronts", fronts_fig, lambda: {"fronts": fronts.FIGURE}),
                        ("walking", walking_fig, lambda: results["walking"]["figures"])):
                    if writer is None:
                        continue
                    why = writer(tmp)
                    if why is None:
                        lane_written.update(names())
                    else:
                        lane_skipped[key] = why

            # with worker processes, a forked process draws most of the report's figures
            # while this one draws the rest and the lane sections' (the same files)
            written, skipped = figs.make_figures(results, tmp, say, fork=lanes.parallel,
                                                 then=lane_figures)
            written.update(lane_written)
            skipped.update(lane_skipped)
        stack.close()
        for k, why in skipped.items():
            say(f"figure {k} not drawn: {why[:200]}")
        say(f"[figures] done in {time.perf_counter() - t0:.1f} s")
        data = report.to_json(results, written, skipped)
        report.write_json(data, tmp / "report.json")
        report.write_markdown(data, tmp / "report.md")
        # move into place in one atomic step: the old report (if any) is replaced as a
        # whole, and after the swap `tmp` holds the old report or nothing
        old = swap_into_place(tmp, out)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    finally:
        stack.close()
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)
    if old is not None:
        # the new report is complete in place; a leftover here is removed by the next run
        shutil.rmtree(old, ignore_errors=True)
    say(f"report written to {out} ({len(written)} figures)")
    return data


def run(args: argparse.Namespace) -> int:
    t0 = time.perf_counter()
    say = _progress(t0)
    skip = tuple(getattr(args, "skip", None) or ())
    data = reproduce(args.out, seed=args.seed, quick=args.quick, solver=args.solver, skip=skip,
                     progress=say, workers=getattr(args, "workers", None),
                     scheduler=getattr(args, "scheduler", None),
                     torque_limit=getattr(args, "torque_limit", None),
                     jobs=getattr(args, "jobs", None))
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
