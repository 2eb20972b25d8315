"""The documentation site: its nav, its build-time pages, the code it shows, and the
commands it shares with README.md and CI. (`mkdocs build --strict` itself runs in
.ci/run.)"""

from __future__ import annotations

import importlib.util
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"


def _hooks():
    spec = importlib.util.spec_from_file_location("docs_hooks", ROOT / "tools" / "docs_hooks.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _nav() -> list:
    yaml = pytest.importorskip("yaml")  # PyYAML comes with the docs extra (MkDocs)
    return yaml.safe_load((ROOT / "mkdocs.yml").read_text())["nav"]


def test_nav_lists_every_page_and_only_pages_that_exist():
    hooks = _hooks()
    listed = hooks._nav_paths(_nav())
    assert "index.md" in listed and "reference/interop.md" in listed
    missing = [p for p in listed if not (DOCS / p).is_file()]
    assert not missing, f"mkdocs.yml names pages that do not exist: {missing}"
    # a top-level page missing from the nav is added under Derivations at build time;
    # pages in sub-folders (tutorials, reference) must be listed
    full = hooks._nav_paths(hooks.complete_nav(_nav(), DOCS))
    pages = sorted(str(p.relative_to(DOCS)) for p in DOCS.rglob("*.md"))
    orphans = [p for p in pages if p not in full]
    assert not orphans, f"pages not in mkdocs.yml's nav: {orphans}"


def test_a_new_derivation_page_joins_the_nav(tmp_path):
    hooks = _hooks()
    (tmp_path / "model.md").write_text("# Model\n")
    (tmp_path / "solver.md").write_text("Intro\n\n# The native SDP solver\n")
    nav = [{"Home": "index.md"}, {"Derivations": [{"The model": "model.md"}]}]
    out = hooks.complete_nav(nav, tmp_path)
    assert out[1] == {"Derivations": [{"The model": "model.md"},
                                      {"The native SDP solver": "solver.md"}]}
    assert hooks.complete_nav(out, tmp_path) == out  # nothing more to add
    assert nav[1] == {"Derivations": [{"The model": "model.md"}]}  # the input is not changed


def test_readme_ci_and_getting_started_share_the_commands():
    readme = (ROOT / "README.md").read_text()
    cmds = re.findall(r"```bash\n(python3 -m venv .venv[^\n]*)\n```", readme)
    assert len(cmds) == 2, cmds
    test_cmd = next(c for c in cmds if "pytest" in c)
    assert "[test,robots,docs]" in test_cmd  # CI builds the site with the docs extra
    ci = (ROOT / ".ci" / "run").read_text().splitlines()
    assert test_cmd in ci  # CI runs README's test command exactly
    build = [line for line in ci if "mkdocs build --strict" in line]
    # --quiet would hide the warnings that --strict turns into a failure
    assert build and not any(re.search(r"\s(-q|--quiet)\b", line) for line in build)
    started = (DOCS / "getting-started.md").read_text()
    for c in cmds:
        assert c in started


def test_api_reference_names_modules_that_exist():
    names = re.findall(r"^::: ([\w.]+)$", "\n".join(
        p.read_text() for p in (DOCS / "reference").glob("*.md")), flags=re.MULTILINE)
    assert "hinfwalk.interop" in names and len(names) > 20
    for name in names:
        assert importlib.util.find_spec(name) is not None, name


REPORT = {
    "settings": {"seed": 3, "quick": True, "solver": None},
    "meta": {"versions": {"hinfwalk": "9.9"}, "total_time_s": 12.0},
    "claims": [
        {"claim": "variables", "paper": "62", "ours": "62", "reproduced": True, "why": "same"},
        {"claim": "time | ratio", "paper": "5x", "ours": "2.8x", "reproduced": False,
         "why": "CLQR is a Riccati solve"},
        {"claim": "robot", "paper": "-", "ours": "-", "reproduced": None, "why": "skipped"},
    ],
    "robot": {"available": False},
    "spatial": {"available": True},
}


def test_claims_page_is_made_from_the_report(tmp_path, monkeypatch):
    import json

    hooks = _hooks()
    (tmp_path / "rep").mkdir()
    (tmp_path / "rep" / "report.json").write_text(json.dumps(REPORT))
    monkeypatch.setenv("HINFWALK_REPORT", str(tmp_path / "rep"))
    md = hooks.render("# Claims\n\n<!-- hinfwalk:claims -->\n", tmp_path)
    assert "<!--" not in md
    assert "seed 3, quick run" in md and "hinfwalk 9.9" in md
    assert "1 reproduced, 1 not reproduced, 1 not tested" in md
    assert "| variables | 62 | 62 | **reproduced** | same |" in md
    assert "| time \\| ratio | 5x | 2.8x | **not reproduced** |" in md  # a pipe escaped
    assert "Sections not in this report: robot " in md
    # the numbers come from the file: change it, the page changes
    REPORT2 = {**REPORT, "claims": REPORT["claims"][:1]}
    (tmp_path / "rep" / "report.json").write_text(json.dumps(REPORT2))
    md2 = hooks.render("<!-- hinfwalk:claims -->", tmp_path)
    assert "1 reproduced, 0 not reproduced, 0 not tested" in md2
    # no report: the page says so instead of showing numbers
    monkeypatch.setenv("HINFWALK_REPORT", str(tmp_path / "none"))
    md3 = hooks.render("<!-- hinfwalk:claims -->", tmp_path)
    assert "No report was found" in md3 and "reproduced" not in md3


def test_feature_notes_follow_the_installed_cli(monkeypatch):
    import hinfwalk.cli as cli

    hooks = _hooks()
    real = cli.build_parser
    has = hooks.feature_available("sampled-design")
    assert has == ("--discrete" in _design_help(real))
    note = hooks.feature_markdown("sampled-design")
    assert ("Not available" in note) != has

    def with_discrete():
        p = real()
        sub = next(a for a in p._actions if a.__class__.__name__ == "_SubParsersAction")
        if "--discrete" not in sub.choices["design"]._option_string_actions:
            sub.choices["design"].add_argument("--discrete", action="store_true")
        return p

    monkeypatch.setattr(cli, "build_parser", with_discrete)
    assert hooks.feature_available("sampled-design")
    assert "Available in this version" in hooks.feature_markdown("sampled-design")
    with pytest.raises(ValueError, match="unknown feature"):
        hooks.feature_markdown("teleportation")


def _design_help(build) -> str:
    p = build()
    sub = next(a for a in p._actions if a.__class__.__name__ == "_SubParsersAction")
    return sub.choices["design"].format_help()


@pytest.mark.parametrize("page", ["getting-started.md", "tutorials/flat-quadruped.md",
                                  "tutorials/bounds.md", "tutorials/python-control.md",
                                  "../README.md"])
def test_the_python_on_a_page_runs(page, monkeypatch):
    """Each page's Python blocks run in order, as a reader would paste them."""
    import warnings

    blocks = re.findall(r"```python\n(.*?)```", (DOCS / page).read_text(), flags=re.DOTALL)
    assert blocks
    monkeypatch.setenv("MPLBACKEND", "Agg")
    scope: dict = {}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the designs' sampled-data warnings
        for code in blocks:
            exec(compile(code, f"{page}", "exec"), scope)  # noqa: S102
