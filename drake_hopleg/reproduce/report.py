"""The report of `hopleg reproduce`: ``report.md`` (Markdown) and ``report.html`` (rendered by
markdown-it-py: CommonMark with GitHub-style tables), both with links relative to the output
folder, so that the folder can be moved or zipped as a whole."""

from __future__ import annotations

import datetime
import html
import os
import platform
import re
import subprocess
from collections.abc import Mapping, Sequence
from pathlib import Path

from markdown_it import MarkdownIt

from drake_hopleg import __version__
from drake_hopleg.reproduce.runner import LOG_DIR, StageOutcome
from drake_hopleg.reproduce.stages import REPO_DIR, STAGE_FILE, STAGES, Stage
from drake_hopleg.reproduce.summary import (
    collect_headline,
    drive_caption,
    section_notes,
    summary_markdown,
)

PARAMETER_DOCUMENT = "docs/parameters.md"  # in the repository, generated from the config metadata


def _md_escape(text: str, *, code: bool = False) -> str:
    """`text` on one line of a Markdown table cell (``code``: inside a code span, where ``<``
    needs no escape); ``<`` is escaped so that a log line never becomes raw HTML."""
    text = str(text).replace("|", "\\|").replace("\n", " ")
    return text if code else text.replace("<", "\\<")


def parameter_markdown() -> str:
    """The parameter tables of the named scenarios with their source tags (as in the
    repository's parameter document)."""
    from drake_hopleg.parameters import TAGS, parameter_table_markdown

    return "\n".join([parameter_table_markdown(title_level=3), "",
                      f"Tags: {TAGS} Every number with its unit, range and reason: "
                      f"`{PARAMETER_DOCUMENT}` of the repository."])


def _demote_headings(text: str, levels: int = 2) -> str:
    return re.sub(r"^(#{1,6})(\s)", lambda m: "#" * min(6, len(m.group(1)) + levels) + m.group(2),
                  text, flags=re.MULTILINE)


def _git_commit() -> str:
    if not (REPO_DIR / ".git").exists():
        return "-"
    try:
        result = subprocess.run(["git", "-C", str(REPO_DIR), "rev-parse", "--short", "HEAD"],
                                capture_output=True, text=True, timeout=10)
        dirty = subprocess.run(["git", "-C", str(REPO_DIR), "status", "--porcelain"],
                               capture_output=True, text=True, timeout=10).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return "-"
    commit = result.stdout.strip() or "-"
    return commit + (" (with uncommitted changes)" if dirty else "")


def _drake_version() -> str:
    try:
        from importlib.metadata import version

        return version("drake")
    except Exception:  # noqa: BLE001 (a report line, never an error)
        return "-"


def build_report(outcomes: dict[str, StageOutcome], *, out: Path, quick: bool,
                 workers: int, total_seconds: float, command: str) -> str:
    """The Markdown text of the report."""
    mode = "QUICK MODE: short smoke-test settings, not the paper's numbers" if quick else \
        "full run"
    now = datetime.datetime.now().astimezone().isoformat(timespec="seconds")
    lines = [f"# Reproduction report: Dallali et al., Humanoids 2014 ({mode})", ""]
    if quick:
        lines += ["> **Quick mode**: every study ran in its short mode (coarse grids, few "
                  "trials). Use `hopleg reproduce` without `--quick` for the report's real "
                  "numbers.", ""]
    lines += ["\"Can Active Impedance Protect Robots from Landing Impact?\" reproduced on Drake "
              "by the `drake_hopleg` package.", "",
              summary_markdown(collect_headline(out), quick=quick), "## Run", "",
              "| setting | value |", "|---|---|",
              f"| mode | {'quick' if quick else 'full'} |",
              f"| command | `{_md_escape(command, code=True)}` |",
              f"| finished | {now} |",
              f"| wall time of this call | {total_seconds:.1f} s |",
              f"| workers (stages at once) | {workers} |",
              f"| drake_hopleg | {__version__}, commit {_git_commit()} |",
              f"| drake | {_drake_version()} |",
              f"| python | {platform.python_version()} on {platform.platform()} "
              f"({os.cpu_count()} cores) |", "",
              "## Stages", "",
              "| stage | what | status | wall s | cpu s | note |", "|---|---|---|---|---|---|"]
    for stage in STAGES:
        outcome = outcomes[stage.name]
        seconds, cpu = outcome.seconds, outcome.cpu_seconds
        if outcome.status in ("cached", "earlier"):
            seconds = float(outcome.record.get("seconds", 0.0))
            cpu = float(outcome.record.get("cpu_seconds", 0.0))
        link = f"[{stage.name}](#stage-{stage.name})"
        lines.append(f"| {link} | {_md_escape(stage.title)} | {outcome.status} | "
                     f"{seconds:.1f} | {cpu:.1f} | {_md_escape(outcome.note)} |")
    lines += ["", "Status: ok = computed now; cached = reused (same settings hash); earlier = "
              "not selected in this call, results of an earlier call; failed = see the log; "
              "missing = the study module does not exist; not run = never computed here.",
              "Seconds of cached and earlier stages are those of the run that computed them; "
              "cpu s is the user + system time of the stage's processes (on a busy machine the "
              "wall time is larger, not the cpu time).",
              ""]

    claims = out / "claims"
    claims_md = sorted(claims.glob("**/claims.md")) if outcomes["claims"].record else []
    lines += ["## Claims", ""]
    if claims_md:
        lines += [_demote_headings(claims_md[0].read_text(encoding="utf-8").strip()), ""]
    else:
        lines += [f"No claims table ({outcomes['claims'].status}).", ""]

    for stage in STAGES:
        outcome = outcomes[stage.name]
        lines += [f'<a id="stage-{stage.name}"></a>', "", f"## {stage.title}", "",
                  f"Stage `{stage.name}`: {outcome.status}"
                  + (f" ({_md_escape(outcome.note)})" if outcome.note else "") + ".", ""]
        if not outcome.record:
            continue
        notes = section_notes(stage.name, out)
        caption = drive_caption(stage.name)
        short = caption.split(" (", 1)[0].lower().rstrip(".")
        if notes or caption:
            lines += [" ".join([*notes, caption]).strip(), ""]
        folder = out / stage.name
        files = [folder / f for f in outcome.record.get("outputs", [])]
        files = sorted(set(files) | {p for p in folder.glob("**/*") if p.is_file()})
        rel = [p.relative_to(out).as_posix() for p in files]
        for path, link in zip(files, rel, strict=True):
            if path.suffix == ".png":
                svg = path.with_suffix(".svg")
                extra = f" ([SVG]({svg.relative_to(out).as_posix()}))" if svg.is_file() else ""
                lines += [f"![{path.stem}]({link})", "",
                          f"`{link}`{extra}" + (f" ({short})" if short else ""), ""]
        if stage.builtin == "diagram":
            lines += diagram_section(dict(zip(files, rel, strict=True)))
        htmls = [(p, r) for p, r in zip(files, rel, strict=True) if p.suffix == ".html"]
        if htmls:
            lines += ["Playbacks (self-contained HTML, open in a browser; they play at 0.1x):",
                      ""]
            lines += [f"- [{p.stem}]({r})" for p, r in htmls]
            lines.append("")
        for path, _link in zip(files, rel, strict=True):
            if path.suffix == ".md" and path.name != "claims.md" and path.stat().st_size < 50_000:
                lines += [_demote_headings(path.read_text(encoding="utf-8").strip()), ""]
        data = [r for p, r in zip(files, rel, strict=True)
                if p.suffix in (".csv", ".json", ".npz", ".yaml") and p.name != STAGE_FILE]
        if data:
            lines += ["Data: " + ", ".join(f"[{Path(r).name}]({r})" for r in data), ""]
        lines += [f"Log: [{LOG_DIR}/{stage.name}.log]({LOG_DIR}/{stage.name}.log)", ""]

    lines += ["## Parameters", "", parameter_markdown(), ""]
    return "\n".join(lines)


def _svg_size(path: Path) -> str:
    """ "4071 x 694 pt" from an SVG's width and height attributes ("" when absent)."""
    match = re.search(r'<svg[^>]*?width="([\d.]+)pt"[^>]*?height="([\d.]+)pt"',
                      path.read_text(encoding="utf-8", errors="replace")[:4000], re.DOTALL)
    return f"{float(match[1]):.0f} x {float(match[2]):.0f} pt" if match else ""


def diagram_section(links: Mapping[Path, str]) -> list[str]:
    """The diagram stage's lines: the overview drawn (the paper's four blocks and the plant with
    their named ports), the full graph linked (it is several thousand points wide)."""
    by_name = {path.name: (path, link) for path, link in links.items()}
    lines = []
    if "drop_overview.svg" in by_name:
        lines += ["Overview: the paper's blocks (bold: reflex, impedance controller, DC motor, "
                  "series-elastic transmission) and the plant, with the small algebraic blocks "
                  "between them; every named port that connects them; solid = the signal path, "
                  "dashed = feedback; the selectors are drawn as the edges they route, SceneGraph "
                  "and the logger are left out.", "",
                  f"![drop diagram overview]({by_name['drop_overview.svg'][1]})", ""]
    if "drop_diagram.svg" in by_name:
        path, link = by_name["drop_diagram.svg"]
        size = _svg_size(path)
        lines += ["The full diagram, every system and port (`GetGraphvizString`"
                  + (f", {size}" if size else "") + f"): [drop_diagram.svg]({link}).", ""]
    return lines


_STYLE = ("body{font-family:sans-serif;max-width:1100px;margin:2em auto;padding:0 1em;"
          "line-height:1.4}table{border-collapse:collapse;margin:1em 0;font-size:90%}"
          "td,th{border:1px solid #ccc;padding:3px 6px;text-align:left}"
          "th{background:#f3f3f3}code{background:#f6f6f6;padding:0 2px}img{max-width:100%}"
          "blockquote{background:#fff4c2;margin:1em 0;padding:.5em 1em}")


def markdown_to_html(text: str, *, title: str = "report") -> str:
    """A standalone HTML page of Markdown `text` (CommonMark and tables, raw HTML such as the
    ``<a id=...>`` anchors passes through)."""
    body = MarkdownIt("commonmark").enable("table").render(text)
    return (f"<!DOCTYPE html>\n<html><head><meta charset=\"utf-8\"><title>{html.escape(title)}"
            f"</title><style>{_STYLE}</style></head><body>\n{body}</body></html>\n")


def summary_table(outcomes: Mapping[str, StageOutcome], selected: Sequence[Stage]) -> str:
    """The plain-text table of the selected stages printed at the end of a run."""
    rows = [f"{'stage':<22} {'status':<8} {'wall s':>8} {'cpu s':>8}  note"]
    for stage in selected:
        outcome = outcomes[stage.name]
        rows.append(f"{stage.name:<22} {outcome.status:<8} {outcome.seconds:8.1f} "
                    f"{outcome.cpu_seconds:8.1f}  {outcome.note}")
    return "\n".join(rows)
