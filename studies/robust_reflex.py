"""Does the landing protection survive what we do not know about the robot?  (issue 14)

The robust reflex (CVaR 10 % of the reward over sampled models, common random numbers per
round) against the nominal reflex (RLPF on the one nominal model), for the compliant and rigid
legs, timed and contact-triggered, on held-out sampled models; and the max safe drop height of
every strategy as a distribution over the models (the height safe with 95 % probability);
first the sensitivity analysis (Morris, then Sobol', into OUT/sensitivity) unless
--skip-sensitivity.  `drake_hopleg.robust.stage.run_robust_study` does the work (resumable, on
--workers or a Dask --scheduler); this script runs it, or with --plot-only redraws the figure
and summary.md from OUT/robust.json.

    python studies/robust_reflex.py [--quick] [--out DIR] [--workers N | --scheduler A]
                                    [--seed S] [--skip-sensitivity] [--plot-only]
"""

from __future__ import annotations

import sys
from collections.abc import Sequence

from drake_hopleg.cli.study import study_parser


def main(argv: Sequence[str] | None = None) -> int:
    """Runs the study (options: ``--help``); the exit code, 0 on success."""
    parser = study_parser(__doc__, default_out="out/robust_reflex", raw_description=True,
                          quick_help="smoke-test sizes (about a minute on 2 cores)",
                          plot_only=True)
    parser.add_argument("--workers", type=int, default=None, help="local worker processes")
    parser.add_argument("--scheduler", default=None, help="'local' or tcp://host:port (Dask)")
    parser.add_argument("--seed", type=int, default=0, help="run seed (>= 0)")
    parser.add_argument("--skip-sensitivity", action="store_true",
                        help="skip the sensitivity analysis (OUT/sensitivity)")
    args = parser.parse_args(argv)
    from drake_hopleg.robust.stage import (
        load_results,
        plot_results,
        run_robust_study,
        write_summary,
    )

    if args.plot_only:
        results = load_results(args.out)
        plot_results(args.out, results)
        write_summary(args.out / "summary.md", results)
    else:
        run_robust_study(args.out, quick=args.quick, seed=args.seed, workers=args.workers,
                         scheduler=args.scheduler, sensitivity=not args.skip_sensitivity)
    print(f"wrote {args.out / 'summary.md'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
