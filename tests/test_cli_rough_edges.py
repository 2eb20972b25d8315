"""What a user meets at the command line: --version, --out that cannot be used, --quiet,
progress bars only on a terminal, and no internal work-item names in help, docstrings
or docs."""

from __future__ import annotations

import importlib
import inspect
import io
import pkgutil
import re
import tomllib
from pathlib import Path

import pytest

import hinfwalk
from hinfwalk import _progress
from hinfwalk.cli import build_parser, main

ROOT = Path(__file__).resolve().parents[1]
WORK_ITEM = re.compile(r"issues? ?#?[0-9]+", re.IGNORECASE)


def test_version_matches_the_package_metadata(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["--version"])
    assert exc.value.code == 0
    meta = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["version"]
    assert capsys.readouterr().out.strip() == f"hinfwalk {meta}"
    assert hinfwalk.__version__ == meta


# every verb, with arguments that would otherwise run (or fail later, on another error)
VERBS = [
    ["model", "flat-quadruped"],
    ["design", "--model", "flat-quadruped"],
    ["simulate", "--controller", "no-such-controller.json"],
    ["reproduce", "--quick"],
]


@pytest.mark.parametrize("argv", VERBS, ids=[v[0] for v in VERBS])
def test_out_an_existing_file_is_one_line_and_writes_nothing(argv, tmp_path, capsys):
    target = tmp_path / "taken"
    target.write_text("mine")
    rc = main([*argv, "--out", str(target)])
    err = capsys.readouterr().err
    assert rc == 2
    assert err.count("\n") == 1 and "Traceback" not in err
    assert "is an existing file, not a folder" in err and err.startswith(f"hinfwalk {argv[0]}:")
    assert target.read_text() == "mine"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["taken"]


def test_out_below_a_file_or_unwritable(tmp_path, capsys):
    (tmp_path / "f").write_text("x")
    rc = main(["model", "flat-quadruped", "--out", str(tmp_path / "f" / "sub")])
    err = capsys.readouterr().err
    assert rc == 2 and "is a file, so no folder can be made below it" in err
    # /proc accepts no new files, not even from root (permission bits would not tell)
    rc = main(["model", "flat-quadruped", "--out", "/proc/hinfwalk-out"])
    err = capsys.readouterr().err
    assert rc == 2 and "cannot write in /proc" in err and err.count("\n") == 1
    assert not Path("/proc/hinfwalk-out").exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["f"]


def test_out_check_accepts_new_and_existing_folders(tmp_path, capsys):
    rc = main(["model", "flat-quadruped", "--out", str(tmp_path / "a" / "b")])
    assert rc == 0 and (tmp_path / "a" / "b" / "model.json").is_file()
    assert "model.json" in capsys.readouterr().out
    rc = main(["model", "flat-quadruped", "--out", str(tmp_path / "a" / "b")])  # again
    assert rc == 0
    # no probe file is left behind
    assert sorted(p.name for p in (tmp_path / "a" / "b").iterdir()) == ["model.json"]


def test_quiet(tmp_path, capsys):
    rc = main(["model", "flat-quadruped", "--out", str(tmp_path / "m"), "--quiet"])
    cap = capsys.readouterr()
    assert rc == 0 and cap.out == "" and cap.err == ""
    assert (tmp_path / "m" / "model.json").is_file()
    assert not _progress.is_quiet()  # reset after the command
    # errors still speak
    rc = main(["-q", "design", "--model", str(tmp_path / "none"), "--out", str(tmp_path / "c")])
    assert rc == 2 and "no such file" in capsys.readouterr().err


class _Tty(io.StringIO):
    def isatty(self) -> bool:
        return True


def test_progress_bar_only_on_a_terminal():
    tty = _Tty()
    assert list(_progress.track(range(5), desc="work", file=tty, leave=True)) == list(range(5))
    drawn = tty.getvalue()
    assert "work" in drawn and "5/5" in drawn
    pipe = io.StringIO()  # not a terminal: nothing drawn, items unchanged
    assert list(_progress.track(range(5), desc="work", file=pipe)) == list(range(5))
    assert pipe.getvalue() == ""
    _progress.set_quiet(True)
    try:
        quiet = _Tty()
        assert list(_progress.track(range(3), desc="work", file=quiet)) == [0, 1, 2]
        assert quiet.getvalue() == ""
        _progress.say("a line", file=quiet)
        assert quiet.getvalue() == ""
    finally:
        _progress.set_quiet(False)
    line = io.StringIO()
    _progress.say("a line", file=line)
    assert line.getvalue() == "a line\n"


def test_sweeps_draw_a_bar_on_a_terminal(monkeypatch):
    """The alpha sweep reports its progress through the bar (stderr a terminal)."""
    from types import SimpleNamespace

    import numpy as np

    from hinfwalk.analysis.sweeps import alpha_sweep
    from hinfwalk.design.api import random_model

    tty = _Tty()
    monkeypatch.setattr("sys.stderr", tty)
    model = random_model(0)

    def fake(model, method, *, alpha, beta, **kw):
        K = np.ones((model.n_input, model.n_active))
        return SimpleNamespace(K=K, gamma=1.0, certificate=SimpleNamespace(hinf_norm=1.0),
                               solver=SimpleNamespace(solve_time_s=0.0, status="optimal"))

    alpha_sweep(model, [1.0, 2.0, 3.0], 1e-3, designer=fake)
    assert "alpha sweep" in tty.getvalue()


def _cli_help_texts() -> list[tuple[str, str]]:
    p = build_parser()
    out = [("hinfwalk", p.format_help())]
    sub = next(a for a in p._actions if a.__class__.__name__ == "_SubParsersAction")
    out += [(f"hinfwalk {name}", sp.format_help()) for name, sp in sub.choices.items()]
    return out


def _docstrings() -> list[tuple[str, str]]:
    out = []
    for info in pkgutil.walk_packages(hinfwalk.__path__, "hinfwalk."):
        if info.name.endswith("__main__"):  # importing it would run the CLI
            continue
        try:
            mod = importlib.import_module(info.name)
        except ImportError:  # an optional extra (e.g. robot data) not installed
            continue
        out.append((info.name, mod.__doc__ or ""))
        for name, obj in vars(mod).items():
            if getattr(obj, "__module__", None) != mod.__name__:
                continue
            if inspect.isclass(obj) or inspect.isfunction(obj):
                out.append((f"{info.name}.{name}", obj.__doc__ or ""))
                for mname, meth in vars(obj).items() if inspect.isclass(obj) else ():
                    if inspect.isfunction(meth):
                        out.append((f"{info.name}.{name}.{mname}", meth.__doc__ or ""))
    return out


def _pages() -> list[tuple[str, str]]:
    files = [ROOT / "README.md", *sorted((ROOT / "docs").rglob("*.md"))]
    files += sorted((ROOT / "examples").glob("*.py"))
    return [(str(f.relative_to(ROOT)), f.read_text()) for f in files]


def test_no_internal_work_item_names_where_a_user_reads():
    texts = _cli_help_texts() + _docstrings() + _pages()
    assert len(texts) > 100  # the walk found the modules, the verbs and the pages
    assert any(name == "hinfwalk reproduce" for name, _ in texts)
    # negative control: the pattern finds the names it guards against
    assert WORK_ITEM.search("the bounds of issue 7") and WORK_ITEM.search("Issue 5's table")
    hits = [(name, WORK_ITEM.findall(text)) for name, text in texts if WORK_ITEM.search(text)]
    assert not hits, hits
