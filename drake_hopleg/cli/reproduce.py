"""hopleg reproduce: run every study of the paper and write one report (report.md, report.html).

    hopleg reproduce [--quick] [--out DIR] [--fresh] [--stages a,b,...] [--workers N]
                     [--allow-missing] [--list]

Each stage is a study, run by its module name in its own process (``python -m
drake_hopleg.studies.NAME --out <stage folder> [--quick]``, so an installed wheel reproduces the
paper as well as a checkout), or a built-in (``playback``: HTML playbacks of the drops;
``diagram``: the drop diagram).  Results go to ``DIR/<stage>/``; the report to ``DIR/report.md``
and ``DIR/report.html`` with relative links, so the folder can be moved or zipped as a whole.

Caching: every stage folder holds ``stage.json`` with a hash of its settings (stage name,
arguments, package version, the library's source, the study's source and the stage's input
files).  A stage whose hash matches and whose outputs are present is reused ("cached") unless
``--fresh``.  A stage runs into a temporary folder that replaces the old one only when it
succeeded, so a failure (or Ctrl+C) leaves the earlier results intact; its log goes to
``DIR/logs/<stage>.log`` and its partial outputs to ``DIR/.failed/<stage>/``.  A change of the
library (``drake_hopleg/``) recomputes every stage.

A stage whose study module does not exist is "missing": it is listed in the summary and in the
report and makes the command exit 1, unless ``--allow-missing``.  A failed stage also exits 1.
Bad options (an unknown stage, an unwritable ``--out``) exit 2 before anything is touched.

``--quick`` runs every study in its short mode (the report's title says so): a smoke test of the
whole chain in under two minutes, not the paper's numbers.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from collections.abc import Sequence
from pathlib import Path

from drake_hopleg.reproduce.report import build_report, markdown_to_html, summary_table
from drake_hopleg.reproduce.runner import (
    UsageError,
    check_out,
    complete_outcomes,
    locked,
    recover,
    run_stages,
)
from drake_hopleg.reproduce.stages import (
    DEFAULT_STAGES,
    REPO_DIR,
    STAGE_BY_NAME,
    STAGE_NAMES,
    STAGES,
    Stage,
)
from drake_hopleg.reproduce.summary import publish, write_headline
from drake_hopleg.results import atomic_write_text


def parse_stages(text: str | None) -> list[Stage]:
    """The stages named in a ``--stages`` value, in registry order (every default stage when
    None; ``all`` adds the opt-in ones)."""
    if text is None:
        return list(DEFAULT_STAGES)
    if text.strip() == "all":
        return list(STAGES)
    names = [name.strip() for name in text.split(",") if name.strip()]
    if not names:
        raise UsageError("--stages: give at least one stage name")
    unknown = [name for name in names if name not in STAGE_BY_NAME]
    if unknown:
        raise UsageError(f"--stages: unknown stage(s) {', '.join(map(repr, unknown))}; known: "
                         f"{', '.join(STAGE_NAMES)}")
    return [stage for stage in STAGES if stage.name in names]


def _check_publish(selected: Sequence[Stage]) -> None:
    """--publish writes the whole answer (the README block is the headline of every default
    stage, and its figure the envelope's): refused before any work unless the run has every
    default stage (cached ones are reused, so a full run after a few stages is cheap)."""
    names = {stage.name for stage in selected}
    lacking = [stage.name for stage in DEFAULT_STAGES if stage.name not in names]
    if lacking:
        raise UsageError(f"--publish: the README's results need every default stage, and "
                         f"--stages leaves out {', '.join(lacking)}; run without --stages "
                         "(cached stages are reused) or drop --publish")


def build_parser() -> argparse.ArgumentParser:
    """The options of ``hopleg reproduce``."""
    parser = argparse.ArgumentParser(prog="hopleg reproduce", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--quick", action="store_true",
                        help="every study in its short mode (smoke test, < 2 min)")
    parser.add_argument("--out", type=Path, default=Path("results/reproduce"),
                        help="output folder (default results/reproduce)")
    parser.add_argument("--fresh", action="store_true",
                        help="recompute the selected stages even if cached")
    parser.add_argument("--stages", help=f"comma-separated subset of: {', '.join(STAGE_NAMES)} "
                                         "(default: all but the opt-in "
                                         f"{', '.join(s.name for s in STAGES if not s.default)};"
                                         " 'all': every stage); the report still lists every "
                                         "stage")
    parser.add_argument("--workers", type=int, default=min(2, os.cpu_count() or 1),
                        help="stages run at once, each in its own process; a study with its "
                             "own --workers gets max(1, cores // N) (default: min(2, cores))")
    parser.add_argument("--publish", action="store_true",
                        help="after a full run, copy its headline numbers and envelope figure "
                             "into docs/results/ and rewrite the README's results block")
    parser.add_argument("--allow-missing", action="store_true",
                        help="a stage whose study module does not exist does not fail the run")
    parser.add_argument("--studies", type=Path, default=None, metavar="DIR",
                        help="run the study files DIR/NAME.py instead of the installed modules "
                             "drake_hopleg.studies.NAME (e.g. a modified copy)")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    parser.add_argument("--list", action="store_true", help="list the stages and exit")
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.publish and args.quick:
        parser.error("--publish: only a full run's numbers go into the README (drop --quick)")
    if args.publish and not (REPO_DIR / "README.md").is_file():
        parser.error(f"--publish: {REPO_DIR} is not a source checkout (no README.md)")
    if args.list:
        for stage in STAGES:
            print(f"{stage.name:<22} {stage.where:<52} {stage.title}"
                  + ("" if stage.default else f" [{stage.opt_in_note}]"))
        return 0
    try:
        selected = parse_stages(args.stages)
        if args.workers < 1:
            raise UsageError(f"--workers: must be >= 1, got {args.workers}")
        studies = None if args.studies is None else args.studies.resolve()
        if studies is not None and not studies.is_dir():
            raise UsageError(f"--studies {args.studies}: not a folder")
        if args.publish:
            _check_publish(selected)
        out = check_out(args.out)
    except UsageError as err:
        parser.error(str(err))

    command = "hopleg reproduce " + " ".join(
        sys.argv[1:] if argv is None else [str(a) for a in argv])
    start = time.perf_counter()
    try:
        with locked(out):
            recover(out)
            outcomes = run_stages(selected, out=out, studies=studies, quick=args.quick,
                                  fresh=args.fresh, workers=args.workers,
                                  progress=not args.no_progress)
            complete_outcomes(outcomes, out)
            text = build_report(outcomes, out=out, quick=args.quick, workers=args.workers,
                                total_seconds=time.perf_counter() - start, command=command)
            write_headline(out)
            atomic_write_text(out / "report.md", text)
            atomic_write_text(out / "report.html", markdown_to_html(
                text, title="drake_hopleg reproduction" + (" (quick)" if args.quick else "")))
            unfinished = [name for name, outcome in outcomes.items()
                          if outcome.status in ("failed", "missing")]
            if args.publish and unfinished:
                print(f"hopleg reproduce: --publish: nothing published, the stages "
                      f"{', '.join(unfinished)} did not finish (the README keeps its block)",
                      file=sys.stderr)
            elif args.publish:
                for path in publish(out, REPO_DIR):
                    print(f"published {path}")
    except UsageError as err:
        parser.error(str(err))
    except KeyboardInterrupt:
        print("\nhopleg reproduce: interrupted; the running stages were stopped, earlier "
              "results and the earlier report are kept", file=sys.stderr)
        return 130
    print(summary_table(outcomes, selected))
    print(f"total {time.perf_counter() - start:.1f} s; report: {out / 'report.md'} "
          f"and {out / 'report.html'}")
    failed = [n for n, o in outcomes.items() if o.status == "failed"]
    missing = [n for n, o in outcomes.items() if o.status == "missing"]
    if failed:
        print(f"failed: {', '.join(failed)}", file=sys.stderr)
    if missing and not args.allow_missing:
        print(f"missing: {', '.join(missing)} (their study modules do not exist; "
              "--allow-missing accepts that)", file=sys.stderr)
    return 1 if failed or (missing and not args.allow_missing) else 0


if __name__ == "__main__":
    sys.exit(main())
