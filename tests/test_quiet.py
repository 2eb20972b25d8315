"""``--quiet`` and a stderr that is not a terminal silence the progress bars of every verb.

Each verb runs in this process (small runs) three times, its stderr on

* a pseudo-terminal (:func:`pty.openpty`) with ``-q``: no bar, no progress line;
* a file (not a terminal) without ``-q``: no bar (progress lines may stay);
* a pseudo-terminal without ``-q`` (the negative control): the verbs that report progress
  draw their bar there, so the check above would see one if it were drawn (and the
  progress lines that ``-q`` silences are in the file run).
"""

from __future__ import annotations

import functools
import os
import pty
import re
import sys
import tempfile
import threading

import pytest

from hinfwalk import _progress
from hinfwalk.cli import main

#: A tqdm bar: "desc:  50%|#####     | 1/2 [00:00<00:00, 3.1it/s]" (or its start "0/2 [").
BAR = re.compile(r"\d+/\d+ \[|\d+%\|")
#: A progress line of a verb: "[   0.1 s] [stage] ...", "hinfwalk analyze: sampling ...",
#: "gait trot: balance iteration 0, ...", "hinfwalk: compiling the native solver's ...".
LINE = re.compile(r"^\[\s*\d+\.\d s\]|^hinfwalk (analyze|schedule): (?!warning|error)|compiling"
                  r"|^gait \w+: balance iteration", re.M)


def _on_pty(argv: list[str]) -> tuple[int, str]:
    """``main(argv)`` with ``sys.stderr`` a pseudo-terminal; returns (status, what it got)."""
    master, slave = pty.openpty()
    chunks: list[bytes] = []

    def read() -> None:
        while True:
            try:
                data = os.read(master, 4096)
            except OSError:  # EIO once the slave side is closed
                return
            if not data:
                return
            chunks.append(data)

    reader = threading.Thread(target=read, daemon=True)
    reader.start()
    stream = open(slave, "w", buffering=1, closefd=True)  # noqa: SIM115 - closed below
    assert stream.isatty()
    old = sys.stderr
    sys.stderr = stream
    try:
        rc = main(argv)
    finally:
        sys.stderr = old
        stream.close()
        reader.join(5)
        os.close(master)
    # (the terminal turns each "\n" into "\r\n": undone, so that a bar's "\r" shows)
    return rc, b"".join(chunks).decode(errors="replace").replace("\r\n", "\n")


def _on_file(argv: list[str]) -> tuple[int, str]:
    """``main(argv)`` with ``sys.stderr`` a file (not a terminal)."""
    with tempfile.TemporaryFile("w+") as stream:
        assert not stream.isatty()
        old = sys.stderr
        sys.stderr = stream
        try:
            rc = main(argv)
        finally:
            sys.stderr = old
        stream.seek(0)
        return rc, stream.read()


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    root = tmp_path_factory.mktemp("quiet")
    assert main(["model", "flat-quadruped", "--out", str(root / "m"), "-q"]) == 0
    assert main(["design", "--model", str(root / "m"), "--method", "hinf",
                 "--out", str(root / "c"), "-q"]) == 0
    return root


def _small_analysis(monkeypatch):
    """The analysis with its progress lines, its searches and frequency grid kept short."""
    from hinfwalk.analysis import worstcase

    monkeypatch.setattr(worstcase, "worst_case",
                        functools.partial(worstcase.worst_case, restarts=0, margin=False))
    monkeypatch.setattr(worstcase, "mu_upper_bound",
                        functools.partial(worstcase.mu_upper_bound, points=2, refine=0))
    monkeypatch.setattr(worstcase, "fixed_k_lmi_bound",
                        functools.partial(worstcase.fixed_k_lmi_bound, bisection_rtol=0.5))


def _compile_announced(monkeypatch):
    """``hinfwalk warmup`` as after an install: the kernel not cached, so the verb
    announces its compile on stderr. The compile itself (about 30 s) is left out: the
    warm-up makes the announcement the real one makes before compiling, and returns."""
    from hinfwalk.design.backends import native, native_jit

    if not native_jit.AVAILABLE:
        pytest.skip("numba is not installed: warmup has nothing to compile or announce")

    def announce_only() -> float:
        native_jit._ANNOUNCED = False  # once per process: again for every run here
        native_jit._announce_compile()
        return 0.0

    monkeypatch.setattr(native_jit, "cached_on_disk", lambda: False)
    monkeypatch.setattr(native, "warm_up", announce_only)


def _failing_model_stage(monkeypatch):
    """A reproduce whose first stage fails at once: its stage bar and lines, its report."""
    from hinfwalk.experiments import paper

    def fail(settings, model=None):
        raise RuntimeError("stage left out by the test")

    monkeypatch.setattr(paper, "setup", fail)


#: verb -> (arguments after the verb, with {root} and {out}; draws a bar on a terminal;
#: preparation)
VERBS: dict[str, tuple] = {
    "model": (["flat-quadruped"], False, None),
    "design": (["--model", "{root}/m", "--method", "hinf"], False, None),
    "simulate": (["--controller", "{root}/c/controller.json", "--duration", "0.05"],
                 False, None),
    "analyze": (["--model", "{root}/m", "--controller", "{root}/c", "--samples", "3"],
                False, _small_analysis),  # (a bar only with --workers)
    "schedule": (["--model", "flat-quadruped", "--grid", "height=0.40:0.42:2", "--method",
                  "hinf", "--no-uncertainty"], True, None),
    "reproduce": (["--quick", "--skip", "robot", "spatial", "robot-urdf", "walking",
                   "fronts"], True,
                  _failing_model_stage),
    "warmup": ([], False, _compile_announced),
    "gait": (["go2", "--rate", "100"], False, None),  # 50 knots
}
#: verbs without --out
NO_OUT = {"warmup"}
#: verbs that write progress lines (not bars) without -q: run on a terminal too, where
#: the lines must show (the negative control of the quiet run's check)
LINES_ON_PTY = {"warmup", "gait"}
#: verbs that need example-robot-data
NEEDS_ERD = {"gait"}


def _params():
    from test_urdf import needs_erd

    return [pytest.param(v, marks=needs_erd) if v in NEEDS_ERD else v for v in VERBS]


@pytest.mark.parametrize("verb", _params())
def test_quiet_and_redirected_stderr_draw_no_bar(verb, files, monkeypatch, capsys):
    args, draws_bar, prepare = VERBS[verb]
    if prepare is not None:
        prepare(monkeypatch)
    runs, outs = {}, {}
    modes = [("quiet-pty", _on_pty, True), ("file", _on_file, False)]
    if draws_bar or verb in LINES_ON_PTY:
        modes.append(("pty", _on_pty, False))
    for mode, runner, quiet in modes:
        out = [] if verb in NO_OUT else ["--out", str(files / f"{verb}-{mode}")]
        argv = [verb] + [a.format(root=files) for a in args] + out + (["-q"] if quiet else [])
        capsys.readouterr()
        rc, err = runner(argv)
        assert rc in (0, 1), (mode, err)  # 1: schedule's unstable midpoint, the failed stage
        runs[mode], outs[mode] = err, capsys.readouterr().out
        assert not _progress.is_quiet()
    # -q: no summary on stdout either; without it the summary is there (the control)
    assert outs["quiet-pty"] == "", outs["quiet-pty"]
    if verb != "reproduce":  # (its first stage fails on purpose here: no summary)
        assert outs["file"].strip(), f"{verb} printed no summary without -q"
    assert not BAR.search(runs["quiet-pty"]), runs["quiet-pty"]
    assert not LINE.search(runs["quiet-pty"]), runs["quiet-pty"]
    assert "\r" not in runs["quiet-pty"]
    assert not BAR.search(runs["file"]), runs["file"]
    assert "\r" not in runs["file"]
    if draws_bar:  # the negative control: the same run on a terminal shows its bar
        assert BAR.search(runs["pty"]), runs["pty"]
    if verb in LINES_ON_PTY:  # a verb of lines only: on a terminal, without -q, they show
        assert LINE.search(runs["pty"]), runs["pty"]
    if verb in ("analyze", "reproduce", *LINES_ON_PTY):  # without -q the lines are written
        assert LINE.search(runs["file"]), runs["file"]
