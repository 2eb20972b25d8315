"""hinfwalk.distributed: serial and Dask execution, failures as data, a lost worker."""

from __future__ import annotations

import io
import os
import sys
from pathlib import Path

import cloudpickle
import pytest

from hinfwalk import _progress
from hinfwalk.distributed import Executor, check_address, run_tasks
from hinfwalk.errors import InputError

cloudpickle.register_pickle_by_value(sys.modules[__name__])  # the workers need not import us


def _square_or_fail(x: int) -> int:
    if x == 3:
        raise ValueError("three is not allowed")
    return x * x


def _die_once(marker: str, x: int) -> int:
    """The first worker that runs x = 0 dies mid-task (its process exits)."""
    p = Path(marker)
    if x == 0 and not p.exists():
        p.write_text(str(os.getpid()))
        os._exit(1)
    return x * x


class _Tty(io.StringIO):
    def isatty(self) -> bool:
        return True


def test_serial_failures_are_results_and_progress_is_shown(monkeypatch, capsys):
    tty = _Tty()
    monkeypatch.setattr(sys, "stderr", tty)
    res = run_tasks(_square_or_fail, [(i, (i,)) for i in range(5)], progress="points")
    assert [r.key for r in res] == list(range(5))
    assert [r.value for r in res if r.ok] == [0, 1, 4, 16]
    bad = res[3]
    assert not bad.ok and bad.error == "ValueError: three is not allowed"
    assert bad.kind == "task" and bad.worker == "local"
    err = tty.getvalue()
    assert "points" in err and "failed=1" in err and "5/5" in err and "task/s" in err
    # a stderr that is not a terminal, or --quiet on a terminal: no bar, same results
    monkeypatch.undo()
    again = run_tasks(_square_or_fail, [(i, (i,)) for i in range(5)], progress="points")
    assert [(r.value, r.error) for r in again] == [(r.value, r.error) for r in res]
    assert capsys.readouterr().err == ""
    monkeypatch.setattr(sys, "stderr", tty := _Tty())
    _progress.set_quiet(True)
    try:
        assert [r.value for r in run_tasks(_square_or_fail, [(1, (1,))], progress="p")] == [1]
    finally:
        _progress.set_quiet(False)
    assert tty.getvalue() == ""


def test_lost_worker_is_rescheduled_and_fails_when_no_failure_is_allowed(tmp_path):
    marker = tmp_path / "died"
    with Executor(workers=2) as ex:
        res = sorted(ex.map(_die_once, [(i, (str(marker), i)) for i in range(4)],
                            progress=None))
        workers = set(ex.describe()["workers"])
        assert marker.exists() and int(marker.read_text()) != os.getpid()  # a worker died
        assert all(r.ok for r in res) and [r.value for r in res] == [0, 1, 4, 9]
        assert res[0].worker.startswith("tcp://127.0.0.1:") and res[0].worker in workers
        # negative control: with no failure allowed the lost task comes back failed (kind
        # "execution"); tasks queued on the dying worker may fail with it
        ex.client.cluster.scheduler.allowed_failures = 0
        ex.client.wait_for_workers(2, timeout=30)  # the nanny restarted the dead one
        marker.unlink()
        res = sorted(ex.map(_die_once, [(i, (str(marker), i)) for i in range(3)],
                            progress=None))
    assert marker.exists()
    assert not res[0].ok and res[0].kind == "execution" and "KilledWorker" in res[0].error
    for r in res[1:]:
        assert (r.ok and r.value == r.key**2) or (r.kind == "execution" and not r.ok)


def test_bad_arguments():
    with pytest.raises(InputError, match="either --workers"):
        Executor(workers=2, scheduler="tcp://127.0.0.1:8786")
    with pytest.raises(InputError, match="positive integer"):
        Executor(workers=0)
    assert check_address("127.0.0.1:8786") == "tcp://127.0.0.1:8786"
    with pytest.raises(InputError, match="expected an address"):
        check_address("http://x/y")

