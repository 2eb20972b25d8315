"""Nothing half-written: ``_io.write_atomic`` and the report swap of ``hinfwalk reproduce``,
each failed on purpose at every step (the old file / report must survive whole, or the new
one be complete)."""

from __future__ import annotations

import json
import os

import pytest

import hinfwalk._io as hio
import hinfwalk.commands.reproduce as rep
from hinfwalk.experiments import figures as figs
from hinfwalk.experiments import lanes, paper, report


class Boom(Exception):
    pass


def _raise(*args, **kwargs):
    raise Boom


# ------------------------------------------------------------------------ write_atomic


def test_write_atomic_writes_and_replaces(tmp_path):
    p = tmp_path / "sub" / "a.json"
    hio.write_atomic(p, "one")
    assert p.read_text() == "one"
    hio.write_atomic(p, "two")
    assert p.read_text() == "two"
    assert sorted(x.name for x in p.parent.iterdir()) == ["a.json"]  # no temporary left
    # the mode is the one open() gives (0o666 less the umask), not mkstemp's 0o600
    umask = os.umask(0)
    os.umask(umask)
    assert p.stat().st_mode & 0o777 == 0o666 & ~umask


@pytest.mark.parametrize("stage", ["write", "fsync", "replace", "interrupt"])
def test_write_atomic_failure_leaves_the_old_file(tmp_path, monkeypatch, stage):
    p = tmp_path / "c.json"
    p.write_text("old")
    text = "new " * 10_000
    if stage == "write":
        # an unencodable character half-way: the encoder fails mid-write
        text = text + "\udc80" + text
        exc = UnicodeEncodeError
    elif stage == "fsync":
        monkeypatch.setattr(hio.os, "fsync", _raise)
        exc = Boom
    elif stage == "replace":
        monkeypatch.setattr(hio.os, "replace", _raise)
        exc = Boom
    else:
        def interrupt(*a, **k):
            raise KeyboardInterrupt

        monkeypatch.setattr(hio.os, "fsync", interrupt)
        exc = KeyboardInterrupt
    with pytest.raises(exc):
        hio.write_atomic(p, text)
    assert p.read_text() == "old"
    assert sorted(x.name for x in tmp_path.iterdir()) == ["c.json"]


# ------------------------------------------------------------------------ report swap


@pytest.fixture
def fake_pipeline(monkeypatch):
    """reproduce() with the experiments replaced by a tiny report (the swap is under test)."""

    def run_all(settings, progress=None, model=None):
        return {"seed": settings.seed}

    def make_figures(results, out, say=None, *, fork=False, then=None):
        (out / "fig.png").write_bytes(b"png")
        if then is not None:
            then()
        return {"fig": "fig.png"}, {}

    monkeypatch.setattr(paper, "run_all", run_all)
    monkeypatch.setattr(lanes, "default_jobs", lambda: 1)  # no worker processes: no stage
    # the URDF robots' section runs beside run_all: replaced too (nothing drawn)
    monkeypatch.setattr(rep, "_robot_urdf", lambda results, quick, skip, say: None)
    monkeypatch.setattr(rep, "_walking", lambda results, quick, skip, say: None)
    monkeypatch.setattr(rep, "_fronts", lambda results, task, skip, say: None)
    monkeypatch.setattr(figs, "make_figures", make_figures)
    monkeypatch.setattr(report, "to_json", lambda results, w, s: {"new": True, **results})
    monkeypatch.setattr(report, "write_markdown",
                        lambda data, path: path.write_text("# new report\n"))


def _old_report(tmp_path):
    out = tmp_path / "rep"
    out.mkdir()
    (out / "report.json").write_text('{"old": true}')
    (out / "report.md").write_text("# old report\n")
    return out


def _is_old(out):
    return (sorted(p.name for p in out.iterdir()) == ["report.json", "report.md"]
            and json.loads((out / "report.json").read_text()) == {"old": True})


def _is_new(out):
    return (sorted(p.name for p in out.iterdir()) == ["fig.png", "report.json", "report.md"]
            and json.loads((out / "report.json").read_text())["new"] is True
            and (out / "report.md").read_text() == "# new report\n")


def test_swap_replaces_the_old_report_whole(tmp_path, fake_pipeline):
    out = _old_report(tmp_path)
    rep.reproduce(out, quick=True)
    assert _is_new(out)
    assert [p.name for p in tmp_path.iterdir()] == ["rep"]
    # and into a folder that does not exist yet (one rename)
    rep.reproduce(tmp_path / "fresh", quick=True)
    assert _is_new(tmp_path / "fresh")


def test_the_swap_is_one_exchange(tmp_path, monkeypatch, fake_pipeline):
    """With an existing report, the only call that touches ``out`` is one atomic exchange."""
    out = _old_report(tmp_path)
    calls = []
    real = rep._exchange

    def spy(a, b):
        calls.append(("exchange", a.name, b.name))
        return real(a, b)

    def no_rename(*a, **k):
        raise AssertionError(f"rename {a} in the atomic path")

    monkeypatch.setattr(rep, "_exchange", spy)
    monkeypatch.setattr(rep.os, "rename", no_rename)
    rep.reproduce(out, quick=True)
    assert calls == [("exchange", f".rep.tmp-{os.getpid()}", "rep")]
    assert _is_new(out)


@pytest.mark.parametrize("stage", ["run_all", "figures", "report.json", "report.md",
                                   "exchange", "interrupt_at_exchange"])
def test_failure_before_or_at_the_swap_leaves_the_old_report(tmp_path, monkeypatch,
                                                             fake_pipeline, stage):
    out = _old_report(tmp_path)
    exc = Boom
    if stage == "run_all":
        monkeypatch.setattr(paper, "run_all", _raise)
    elif stage == "figures":
        real = figs.make_figures

        def half(results, folder, say=None, **kw):
            real(results, folder, say, **kw)  # one figure written, then the failure
            raise Boom

        monkeypatch.setattr(figs, "make_figures", half)
    elif stage == "report.json":
        monkeypatch.setattr(report, "write_json", _raise)
    elif stage == "report.md":
        monkeypatch.setattr(report, "write_markdown", _raise)  # report.json already written
    elif stage == "exchange":
        def fail(a, b):
            raise OSError(5, "I/O error")

        monkeypatch.setattr(rep, "_exchange", fail)
        exc = OSError
    else:
        def interrupt(a, b):
            raise KeyboardInterrupt

        monkeypatch.setattr(rep, "_exchange", interrupt)
        exc = KeyboardInterrupt
    with pytest.raises(exc):
        rep.reproduce(out, quick=True)
    assert _is_old(out)
    assert [p.name for p in tmp_path.iterdir()] == ["rep"]  # the temporary folder is gone


def test_failure_after_the_swap_leaves_the_new_report(tmp_path, monkeypatch, fake_pipeline):
    """Removing the old report (after the swap) fails: the new report is in place, complete;
    the leftover is removed by the next run."""
    out = _old_report(tmp_path)
    real_rmtree = rep.shutil.rmtree
    state = {"calls": 0}

    def flaky(path, *a, **k):
        state["calls"] += 1
        if os.fspath(path).endswith(f".rep.tmp-{os.getpid()}"):
            raise Boom
        return real_rmtree(path, *a, **k)

    monkeypatch.setattr(rep.shutil, "rmtree", flaky)
    with pytest.raises(Boom):
        rep.reproduce(out, quick=True)
    assert _is_new(out)
    leftover = tmp_path / f".rep.tmp-{os.getpid()}"
    assert _is_old(leftover)  # the exchange put the old report there
    # a leftover of a finished (dead) run is removed by the next run
    dead = tmp_path / ".rep.tmp-999999999"
    leftover.rename(dead)
    monkeypatch.setattr(rep.shutil, "rmtree", real_rmtree)
    rep.reproduce(out, quick=True)
    assert _is_new(out) and [p.name for p in tmp_path.iterdir()] == ["rep"]


@pytest.mark.parametrize("fail_second", [False, True])
def test_fallback_without_exchange(tmp_path, monkeypatch, fake_pipeline, fail_second):
    """Where no atomic exchange exists: two renames; a failure of the second undoes the
    first; a run killed between them leaves the old report beside, restored next time."""
    out = _old_report(tmp_path)
    monkeypatch.setattr(rep, "_exchange", lambda a, b: False)
    if not fail_second:
        rep.reproduce(out, quick=True)
        assert _is_new(out) and [p.name for p in tmp_path.iterdir()] == ["rep"]
        return
    real_rename = os.rename

    def second_fails(src, dst):
        if os.fspath(src).endswith(f".rep.tmp-{os.getpid()}"):
            raise Boom
        return real_rename(src, dst)

    monkeypatch.setattr(rep.os, "rename", second_fails)
    with pytest.raises(Boom):
        rep.reproduce(out, quick=True)
    assert _is_old(out) and [p.name for p in tmp_path.iterdir()] == ["rep"]
    # killed between the two renames: the old report sits at .rep.old-PID, no rep
    monkeypatch.setattr(rep.os, "rename", real_rename)
    real_rename(out, tmp_path / ".rep.old-999999999")
    monkeypatch.setattr(paper, "run_all", _raise)
    with pytest.raises(Boom):
        rep.reproduce(out, quick=True)
    assert _is_old(out)  # restored by the next run's clean-up, which then failed itself


def test_exchange_swaps_two_folders(tmp_path):
    a, b = tmp_path / "a", tmp_path / "b"
    a.mkdir()
    b.mkdir()
    (a / "x").write_text("a")
    (b / "x").write_text("b")
    if not rep._exchange(a, b):
        pytest.skip("no atomic exchange on this platform / file system")
    assert (a / "x").read_text() == "b" and (b / "x").read_text() == "a"
    with pytest.raises(OSError):
        rep._exchange(a, tmp_path / "missing")
