"""Identification of the recorded leg (issue 23): fit the model to the shipped drop tests.

Runs `drake_hopleg.identify.pipeline.identify` on the recordings shipped with the project
(``data/measured-drops``: 0.10, 0.20 and 0.30 m without a reflex and 0.20 m with one, logged at
1 kHz; or --data DIR): the weighted least-squares fit of the default parameters, its intervals,
correlations and near-singular directions, the residuals per channel against the stated noise,
and the highest safe drop of the identified and the nominal leg with and without the learned
reflex.  Saves identification.json, identified.yaml and channels.npz first, then the overlay and
residual figures and report.md (--plot-only redraws those from the saved data).

    python studies/identify_leg.py [--quick] [--out DIR] [--data DIR] [--workers N]
"""

from __future__ import annotations

import sys
from collections.abc import Sequence
from pathlib import Path

from drake_hopleg.cli.study import study_parser


def main(argv: Sequence[str] | None = None) -> int:
    """Runs the study (options: ``--help``); the exit code, 0 on success."""
    parser = study_parser(__doc__, default_out="out/identify_leg", raw_description=True,
                          quick_help="smoke-test sizes (a few fit evaluations, 2 draws)",
                          plot_only=True)
    parser.add_argument("--data", type=Path, default=None,
                        help="recordings folder (default: the shipped data/measured-drops)")
    parser.add_argument("--workers", type=int, default=2, help="local worker processes")
    args = parser.parse_args(argv)
    from drake_hopleg.identify.pipeline import IdentifySettings, identify
    from drake_hopleg.identify.recordings import shipped_data_dir
    from drake_hopleg.identify.report import redraw, write_outputs
    from drake_hopleg.learning.parallel import make_executor
    from drake_hopleg.results import locked_folder, prepare_output_folder

    if args.plot_only:
        redraw(args.out)
        print(f"wrote {args.out / 'report.md'}")
        return 0
    data = args.data if args.data is not None else shipped_data_dir()
    settings = IdentifySettings.quick() if args.quick else IdentifySettings()
    prepare_output_folder(args.out)
    with locked_folder(args.out):
        executor = make_executor(args.workers if args.workers > 1 else None)
        try:
            ident = identify(data, settings=settings, executor=executor)
        finally:
            if executor is not None:
                executor.shutdown()
        write_outputs(ident, args.out)
    print(f"wrote {args.out / 'report.md'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
