"""The report's figures drawn in a forked process beside this one (``make_figures(fork=True)``):
every figure written once, in the report's order, a failure in either process reported,
and the drawing really split (negative control: without ``fork`` every figure is drawn
here)."""

from __future__ import annotations

import multiprocessing
import os

import pytest

from hinfwalk.experiments import figures as figs

pytestmark = pytest.mark.skipif("fork" not in multiprocessing.get_all_start_methods(),
                                reason="the platform cannot fork")

KEYS = ["fig2", "fig3", "fig4", "fig5", "fig9", "fig10", "pareto"]


def _fake_tasks(results, out):
    def writer(key):
        def draw():
            if key == results.get("fail"):
                raise ValueError(f"cannot draw {key}")
            (out / figs.FIGURES[key]).write_text(str(os.getpid()))
        return draw

    return [(k, writer(k)) for k in KEYS], {"fig11": "no sweep"}


@pytest.mark.parametrize("fail", [None, "fig3", "fig10"])  # fig3: the child's, fig10: ours
def test_forked_figures_are_the_serial_ones(tmp_path, monkeypatch, fail):
    monkeypatch.setattr(figs, "figure_tasks", _fake_tasks)
    said, ran = [], []
    written, skipped = figs.make_figures({"fail": fail}, tmp_path, said.append, fork=True,
                                         then=lambda: ran.append(os.getpid()))
    expect = [k for k in KEYS if k != fail]
    assert list(written) == expect and said == [f"figure {figs.FIGURES[k]}" for k in expect]
    assert skipped["fig11"] == "no sweep"
    assert (fail is None) == (set(skipped) == {"fig11"})
    if fail:
        assert skipped[fail] == f"ValueError: cannot draw {fail}"
    pids = {k: int((tmp_path / figs.FIGURES[k]).read_text()) for k in expect}
    assert ran == [os.getpid()]  # `then` runs here
    assert os.getpid() in pids.values() and len(set(pids.values())) == 2  # split in two
    # negative control: without fork every figure is drawn by this process
    for k in expect:
        (tmp_path / figs.FIGURES[k]).unlink()
    written2, _ = figs.make_figures({"fail": fail}, tmp_path, fork=False)
    assert list(written2) == expect
    assert {int((tmp_path / figs.FIGURES[k]).read_text()) for k in expect} == {os.getpid()}
