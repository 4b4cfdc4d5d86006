"""hopleg robust: does the landing protection survive what we do not know about the robot?

Runs, into --out: the sensitivity analysis (`drake_hopleg.robust.sensitivity.run_sensitivity`,
OUT/sensitivity), then for the compliant and rigid legs and the timed and contact-triggered
reflex the nominal and the robust (CVaR 10 % over sampled models) reflex, their comparison on
held-out models, and the safe-height distribution of every strategy
(`drake_hopleg.robust.stage.run_robust_study`); writes OUT/summary.md.  Every sample is a
task of one executor (--workers local processes, or a Dask cluster with --scheduler); a killed
run resumes from what --out holds.

    hopleg robust [--quick] [--workers N] [--scheduler ADDR] [--out DIR] [--seed S]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from drake_hopleg.cli.options import check_parallel_flags, run_reporting_errors


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="hopleg robust", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--quick", action="store_true",
                        help="smoke-test sizes (about a minute on 2 cores)")
    parser.add_argument("--out", type=Path, default=Path("out/robust"), help="output folder")
    parser.add_argument("--seed", type=int, default=0, help="run seed (>= 0)")
    parser.add_argument("--workers", type=int, default=None,
                        help="local worker processes (default: all cores; 1: in-process)")
    parser.add_argument("--scheduler", default=None,
                        help="'local' (a Dask LocalCluster of --workers) or tcp://host:port")
    parser.add_argument("--skip-sensitivity", action="store_true",
                        help="run the robust learning, held-out and envelope stages only")
    parser.add_argument("--measure-scaling", action="store_true",
                        help="also measure drops/s and the parallel efficiency on 2 local "
                             "workers and a 2-worker Dask LocalCluster")
    parser.add_argument("--no-progress", action="store_true", help="no progress bars")
    return parser


OUTPUT_FILES = ("summary.md", "robust.json", "reflexes.csv", "heldout.csv", "envelope.csv",
                "robust_heldout.png", "robust_heldout.svg", "scaling.csv")


def main(argv: list[str] | None = None) -> int:
    """`hopleg robust`: every option, the scheduler and --out are checked (and --out locked)
    before any work; a bad one is one line and exit 2, Ctrl+C one line and exit 130."""
    args = build_parser().parse_args(argv)
    return run_reporting_errors(
        "hopleg robust", lambda: _run(args),
        saved=lambda: f"the finished work is stored in {args.out}: rerun the same command to "
                      "continue")


def _run(args: argparse.Namespace) -> int:
    from drake_hopleg.learning.parallel import check_scheduler
    from drake_hopleg.results import locked_folder, prepare_output_folder

    if args.seed < 0:
        raise ValueError(f"--seed must be >= 0, got {args.seed}")
    check_parallel_flags(args.workers, args.scheduler)
    check_scheduler(args.scheduler)  # a silent or non-Dask peer: refused before --out exists
    prepare_output_folder(args.out, files=OUTPUT_FILES)
    from drake_hopleg.robust.stage import run_robust_study

    start = time.perf_counter()
    with locked_folder(args.out):
        results = run_robust_study(args.out, quick=args.quick, seed=args.seed,
                                   workers=args.workers, scheduler=args.scheduler,
                                   progress=not args.no_progress,
                                   sensitivity=not args.skip_sensitivity,
                                   measure_throughput=args.measure_scaling)
    print((args.out / "summary.md").read_text(encoding="utf-8"))
    print(f"wrote {args.out} ({results['simulations']} drops; "
          f"{time.perf_counter() - start:.0f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
