"""hopleg reproduce: stages run into the report, are cached, recomputed with --fresh, and bad
options or failures never destroy earlier results."""

from __future__ import annotations

import json
import re
import subprocess
import sys
from pathlib import Path

import pytest
from hopleg_test_support import strict_files

from drake_hopleg.cli.reproduce import main
from drake_hopleg.reproduce.report import markdown_to_html
from drake_hopleg.reproduce.stages import STAGE_FILE, STAGES

SUBSET = "fig3,fig4,playback,diagram"  # stages that exist and are quick


def _statuses(report: Path) -> dict[str, str]:
    """{stage: status} from the stage table of report.md."""
    rows = re.findall(r"^\| \[(\w+)\]\(#stage-\w+\) \| [^|]* \| ([\w ]+) \|", report.read_text(
        encoding="utf-8"), flags=re.MULTILINE)
    return dict(rows)


def _run(*args: str) -> int:
    return main(["--quick", "--allow-missing", "--no-progress", *args])


def _identity(folder: Path) -> tuple[int, bytes]:
    """(inode of the stage folder, its stage.json): a recomputed stage is a new folder."""
    return folder.stat().st_ino, (folder / STAGE_FILE).read_bytes()


def test_run_cache_fresh_and_failures(tmp_path: Path, capsys):
    out = tmp_path / "report"
    code = _run("--out", str(out), "--stages", SUBSET, "--workers", "2")
    assert code == 0, capsys.readouterr().err
    report = out / "report.md"
    text = report.read_text(encoding="utf-8")
    assert text.startswith("# ") and "QUICK MODE" in text.splitlines()[0]
    statuses = _statuses(report)
    assert {name: statuses[name] for name in SUBSET.split(",")} == dict.fromkeys(
        SUBSET.split(","), "ok")
    assert statuses["fig7"] == "not run"
    assert statuses["robust"] == "not run"
    assert "Stage `robust`: not run (opt-in: `hopleg reproduce --stages robust`" in text

    # Every linked file exists; figures, playbacks and the diagram are non-trivial.
    links = re.findall(r"\]\(([^)#]+)\)", text)
    assert links
    for link in links:
        assert (out / link).is_file(), link
    assert (out / "fig3" / "fig3_stiffness_transmissibility.png").stat().st_size > 10_000
    assert (out / "fig4" / "fig4_damping_transmissibility.png").stat().st_size > 10_000
    for case in ("compliant", "rigid"):
        assert (out / "playback" / f"{case}.html").stat().st_size > 500_000
        assert f"playback/{case}.html" in text
    assert (out / "diagram" / "drop_diagram.svg").stat().st_size > 1_000
    assert "diagram/drop_diagram.svg" in text
    assert "`transmission.stiffness`" in text and "[P]" in text  # the parameter table
    html = (out / "report.html").read_text(encoding="utf-8")
    assert ('<img src="fig3/fig3_stiffness_transmissibility.png" '
            'alt="fig3_stiffness_transmissibility"') in html and "<table>" in html
    record = json.loads((out / "fig3" / STAGE_FILE).read_text(encoding="utf-8"))
    assert record["status"] == "ok" and len(record["hash"]) == 64
    # Strict JSON: every JSON the run wrote (stage records, headline, study data) has no bare
    # NaN or Infinity (tests/test_strict_json.py covers metrics.json and checkpoint.json).
    assert len(strict_files(out)) >= len(SUBSET.split(",")) + 1
    assert record["settings"]["args"] == ["--quick"]

    # Second run: everything cached, nothing recomputed (same folders, same stage.json).
    computed = {name: _identity(out / name) for name in SUBSET.split(",")}
    code = _run("--out", str(out), "--stages", SUBSET)
    assert code == 0
    assert {name: _statuses(report)[name] for name in SUBSET.split(",")} == dict.fromkeys(
        SUBSET.split(","), "cached")
    assert {name: _identity(out / name) for name in SUBSET.split(",")} == computed

    # --fresh recomputes (fig3 only); the others are reported from the earlier run.
    code = _run("--out", str(out), "--stages", "fig3", "--fresh")
    assert code == 0
    assert _identity(out / "fig3") != computed["fig3"]
    assert _identity(out / "fig4") == computed["fig4"]
    statuses = _statuses(report)
    assert statuses["fig3"] == "ok" and statuses["fig4"] == "earlier"
    fresh = json.loads((out / "fig3" / STAGE_FILE).read_text(encoding="utf-8"))
    assert fresh["finished"] >= record["finished"] and fresh["hash"] == record["hash"]

    # A failing study (here: a fig3 script that raises) leaves the earlier fig3 intact.
    broken = tmp_path / "studies"
    broken.mkdir()
    (broken / "fig3_stiffness_transmissibility.py").write_text(
        "def main(argv=None):\n    raise RuntimeError('broken on purpose')\n\n\n"
        "if __name__ == '__main__':\n    main()\n")
    before = (out / "fig3" / STAGE_FILE).read_bytes()
    code = _run("--out", str(out), "--stages", "fig3", "--studies", str(broken))
    assert code == 1
    assert (out / "fig3" / STAGE_FILE).read_bytes() == before
    assert (out / "fig3" / "fig3_stiffness_transmissibility.png").is_file()
    assert "broken on purpose" in (out / "logs" / "fig3.log").read_text(encoding="utf-8")
    assert _statuses(report)["fig3"] == "failed"
    assert not list(out.glob(".tmp-*")) and not list(out.glob(".old-*"))

    # An unknown stage is a usage error (exit 2) that leaves the report untouched.
    saved = report.read_bytes()
    capsys.readouterr()
    with pytest.raises(SystemExit) as exit_info:
        main(["--quick", "--out", str(out), "--stages", "fig3,nope"])
    assert exit_info.value.code == 2
    assert "--stages" in capsys.readouterr().err
    assert report.read_bytes() == saved


def test_missing_stage_fails_unless_allowed(tmp_path: Path, capsys):
    empty = tmp_path / "studies"
    empty.mkdir()
    out = tmp_path / "out"
    args = ["--quick", "--no-progress", "--out", str(out), "--stages", "fig3",
            "--studies", str(empty)]
    assert main(args) == 1
    assert _statuses(out / "report.md")["fig3"] == "missing"
    assert "missing: fig3" in capsys.readouterr().err
    assert main([*args, "--allow-missing"]) == 0


@pytest.mark.parametrize("kind", ["file", "under_file"])
def test_unwritable_out_is_a_usage_error(tmp_path: Path, capsys, kind: str):
    a_file = tmp_path / "a_file"
    a_file.write_text("keep me")
    out = a_file if kind == "file" else a_file / "sub"
    with pytest.raises(SystemExit) as exit_info:
        main(["--quick", "--out", str(out), "--stages", "fig3"])
    assert exit_info.value.code == 2
    assert "--out" in capsys.readouterr().err
    assert a_file.read_text() == "keep me"


def test_bad_workers_and_list(capsys):
    with pytest.raises(SystemExit) as exit_info:
        main(["--workers", "0"])
    assert exit_info.value.code == 2 and "--workers" in capsys.readouterr().err
    assert main(["--list"]) == 0
    listed = capsys.readouterr().out
    for stage in STAGES:
        assert stage.name in listed


def test_the_robust_stage_is_opt_in():
    from drake_hopleg.cli.reproduce import parse_stages

    default = [stage.name for stage in parse_stages(None)]
    assert "robust" not in default and {"fig7", "claims", "envelope", "drive"} <= set(default)
    assert [stage.name for stage in parse_stages("all")] == [stage.name for stage in STAGES]
    assert [stage.name for stage in parse_stages("robust")] == ["robust"]


def test_markdown_to_html():
    page = markdown_to_html("# Title\n\n## Sub\n\n| a | b |\n|---|---|\n| `x\\|y` | [l](f.png) |\n"
                            "| p\\<q | 2 |\n\n- one\n- two\n\n![fig](d/f.png)\n\n"
                            '<a id="stage-x"></a>\n\ntext **bold** & more\n', title="a & b")
    assert "<title>a &amp; b</title>" in page
    assert "<h1>Title</h1>" in page and "<h2>Sub</h2>" in page
    assert "<th>a</th>" in page and "<td><code>x|y</code></td>" in page
    assert "<td>p&lt;q</td>" in page and "<td>2</td>" in page
    assert page.count("<tr>") == 3
    assert '<a href="f.png">l</a>' in page and "<li>two</li>" in page
    assert '<img src="d/f.png" alt="fig"' in page
    assert '<a id="stage-x"></a>' in page  # the report's anchors pass through
    assert "<strong>bold</strong> &amp; more" in page


def test_runner_imports_neither_report_cli_nor_studies():
    """The runner stands alone; the library imports no study (studies run as `python -m`)."""
    code = ("import sys, drake_hopleg.reproduce.runner, drake_hopleg.reproduce.stages;"
            "print(sorted(m for m in sys.modules if m.startswith(('drake_hopleg.reproduce.report',"
            "'drake_hopleg.cli', 'drake_hopleg.studies', 'markdown_it'))))")
    loaded = subprocess.run([sys.executable, "-c", code], check=True, capture_output=True,
                            text=True).stdout.strip()
    assert loaded == "[]"


def test_settings_hash_covers_the_study_source(tmp_path: Path):
    from drake_hopleg.reproduce.stages import (
        STAGE_BY_NAME,
        settings_hash,
        stage_settings,
        study_file,
    )

    stage = STAGE_BY_NAME["fig3"]
    installed = study_file(stage)
    assert installed is not None and installed.name == "fig3_stiffness_transmissibility.py"
    copy = tmp_path / "studies"
    copy.mkdir()
    (copy / installed.name).write_bytes(installed.read_bytes())

    def key(studies: Path | None) -> str:
        return settings_hash(stage_settings(stage, quick=True, out=tmp_path, studies=studies))

    assert key(None) == key(copy)  # the same source, wherever it is
    (copy / installed.name).write_text(installed.read_text(encoding="utf-8") + "# edited\n",
                                       encoding="utf-8")
    assert key(copy) != key(None)
    assert study_file(stage, tmp_path) is None  # no such file: the stage is missing
