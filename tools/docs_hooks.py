"""MkDocs hooks of hinfwalk's documentation site (``hooks:`` in mkdocs.yml).

Two kinds of text are made when the site is built, never copied by hand:

* ``<!-- hinfwalk:claims -->`` is replaced by the claims table of the latest
  ``hinfwalk reproduce`` report: the folder or ``report.json`` named by the
  environment variable ``HINFWALK_REPORT``, else ``report/report.json`` beside
  mkdocs.yml. Without a report the page says so (and how to make one).
* ``<!-- hinfwalk:feature NAME -->`` is replaced by a note saying whether the
  feature is in the installed version, read from its command-line interface
  (an option or a verb), so that a page never calls a missing feature available.

And a derivation page added to ``docs/`` without a line in mkdocs.yml's nav is put
under "Derivations" with its first heading as title (:func:`complete_nav`), so that
the nav names only pages that exist and misses none.
"""

from __future__ import annotations

import json
import os
import re
from pathlib import Path
from typing import Any

CLAIMS_MARK = "<!-- hinfwalk:claims -->"
FEATURE_MARK = re.compile(r"<!-- hinfwalk:feature ([a-z][a-z0-9-]*) -->")

#: feature name -> (verb, option or None, what the user gets)
FEATURES: dict[str, tuple[str, str | None, str]] = {
    "sampled-design": ("design", "--discrete", "`hinfwalk design --discrete --rate F`"),
    "integral-action": ("design", "--integral", "`hinfwalk design --discrete --integral`"),
    "torque-limit": ("simulate", "--torque-limit", "`hinfwalk simulate --torque-limit`"),
    "schedule": ("schedule", None, "`hinfwalk schedule`"),
    "dask": ("schedule", "--scheduler", "`hinfwalk schedule --workers N | --scheduler ADDR`"),
    "analyze": ("analyze", None, "`hinfwalk analyze`"),
}


def find_report(base: Path) -> Path | None:
    """The report.json the claims page is built from, or ``None``."""
    env = os.environ.get("HINFWALK_REPORT")
    path = Path(env) if env else base / "report" / "report.json"
    if path.is_dir():
        path = path / "report.json"
    return path if path.is_file() else None


def _cell(v: Any) -> str:
    return str(v).replace("|", "\\|").replace("\n", " ")


def claims_markdown(data: dict[str, Any], source: str) -> str:
    """The claims table of a report (the same verdicts as its report.md)."""
    s = data.get("settings") or {}
    meta = data.get("meta") or {}
    claims = data.get("claims") or []
    mark = {True: "**reproduced**", False: "**not reproduced**"}
    rows = ["| claim | paper | ours | verdict | why / how they differ |", "|---|---|---|---|---|"]
    rows += [
        "| " + " | ".join(_cell(c.get(k, "")) for k in ("claim", "paper", "ours"))
        + f" | {mark.get(c.get('reproduced'), 'not tested')} | {_cell(c.get('why', ''))} |"
        for c in claims
    ]
    n_ok = sum(1 for c in claims if c.get("reproduced") is True)
    n_no = sum(1 for c in claims if c.get("reproduced") is False)
    versions = meta.get("versions") or {}
    total = meta.get("total_time_s")
    when = f", {float(total):.0f} s" if isinstance(total, int | float) else ""
    head = (
        f"From `{source}`: seed {s.get('seed')}, {'quick' if s.get('quick') else 'full'} run, "
        f"solver {s.get('solver') or 'default (Clarabel)'}, hinfwalk "
        f"{versions.get('hinfwalk', '?')}{when}. "
        f"{n_ok} reproduced, {n_no} not reproduced, {len(claims) - n_ok - n_no} not tested."
    )
    note = ""
    if s.get("quick"):
        note = ('\n\n!!! note "A quick run"\n    Reduced grids and counts; '
                "`hinfwalk reproduce --out report` gives the full run.\n")
    skipped = [k for k in ("robot", "spatial") if not (data.get(k) or {}).get("available")]
    if skipped:
        note += (f"\n\nSections not in this report: {', '.join(skipped)} "
                 "(their claims read *not tested*).\n")
    return head + note + "\n\n" + "\n".join(rows) + "\n"


def no_report_markdown() -> str:
    return (
        '!!! warning "No report was found when this site was built"\n'
        "    The table is made from a `hinfwalk reproduce` report at build time. Run\n"
        "    `hinfwalk reproduce --out report` (or `--quick`), then rebuild the site, or\n"
        "    point `HINFWALK_REPORT` at a report folder.\n"
    )


def feature_available(name: str) -> bool:
    """Whether the installed CLI has the feature's verb (and option)."""
    from hinfwalk.cli import build_parser

    verb, option, _ = FEATURES[name]
    parser = build_parser()
    sub = next(a for a in parser._actions if a.__class__.__name__ == "_SubParsersAction")
    if verb not in sub.choices:
        return False
    return option is None or option in sub.choices[verb]._option_string_actions


def feature_markdown(name: str) -> str:
    import hinfwalk

    if name not in FEATURES:
        raise ValueError(f"unknown feature {name!r} in a docs page; known: {', '.join(FEATURES)}")
    what = FEATURES[name][2]
    version = hinfwalk.__version__
    if feature_available(name):
        return f'!!! success "Available in this version (hinfwalk {version})"\n    {what}.\n'
    return (
        f'!!! warning "Not available in this version (hinfwalk {version})"\n'
        f"    {what} is being built. This page describes its interface as specified; the\n"
        "    commands it shows fail in this version until the feature is in.\n"
    )


def render(markdown: str, base: Path) -> str:
    """Replace the marks of one page's Markdown."""
    if CLAIMS_MARK in markdown:
        report = find_report(base)
        if report is None:
            table = no_report_markdown()
        else:
            data = json.loads(report.read_text())
            try:
                source = str(report.relative_to(base))
            except ValueError:
                source = str(report)
            table = claims_markdown(data, source)
        markdown = markdown.replace(CLAIMS_MARK, table)
    return FEATURE_MARK.sub(lambda m: feature_markdown(m.group(1)), markdown)


def _nav_paths(nav: Any) -> set[str]:
    if isinstance(nav, str):
        return {nav}
    if isinstance(nav, list):
        return set().union(*(_nav_paths(x) for x in nav)) if nav else set()
    if isinstance(nav, dict):
        return set().union(*(_nav_paths(v) for v in nav.values())) if nav else set()
    return set()


def _title(page: Path) -> str:
    for line in page.read_text().splitlines():
        if line.startswith("# "):
            return line[2:].strip()
    return page.stem.replace("-", " ").capitalize()


def complete_nav(nav: list, docs_dir: Path, section: str = "Derivations") -> list:
    """``nav`` with every top-level page of ``docs_dir`` it lacks appended to ``section``."""
    listed = _nav_paths(nav)
    extra = [p for p in sorted(docs_dir.glob("*.md")) if p.name not in listed]
    if not extra:
        return nav
    out = []
    for entry in nav:
        if isinstance(entry, dict) and section in entry:
            entry = {section: [*entry[section], *({_title(p): p.name} for p in extra)]}
        out.append(entry)
    if not any(isinstance(e, dict) and section in e for e in nav):
        out.append({section: [{_title(p): p.name} for p in extra]})
    return out


def on_config(config, **kwargs):  # noqa: ARG001
    if config.get("nav"):
        config["nav"] = complete_nav(config["nav"], Path(config["docs_dir"]))
    return config


def on_page_markdown(markdown: str, page, config, files, **kwargs) -> str:  # noqa: ARG001
    return render(markdown, Path(config["config_file_path"]).parent)
