"""hopleg identify: fit the model to a real leg's recorded drop tests.

Reads DATA_DIR (``recordings.yaml`` and one CSV per drop; the format is in
`drake_hopleg.identify.recordings`), simulates every recorded drop with the model under the
same height, reflex, gains and drive, fits the chosen parameters by weighted least squares over
the recorded channels (weights from the stated sensor noise and the encoders' quantization),
gives an interval for every estimate with the correlations and the directions the data cannot
pin down, and predicts the highest safe drop of the identified leg with and without its
learned reflex, against the nominal model's.  Writes into --out: identified.yaml (a scenario
overlay: ``hopleg drop --config OUT/identified.yaml``), identification.json, channels.npz, the
overlay and residual figures and report.md.

    hopleg identify DATA_DIR [--case compliant] [--params FIELD,...] [--out DIR]
                    [--workers N | --scheduler ADDR] [--quick] [--samples N] [--no-predict]
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import time
from pathlib import Path


def build_parser() -> argparse.ArgumentParser:
    from drake_hopleg.identify.model import DEFAULT_PARAMETERS

    parser = argparse.ArgumentParser(prog="hopleg identify", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("data_dir", type=Path, metavar="DATA_DIR",
                        help="folder of recorded drops (recordings.yaml + CSV files)")
    parser.add_argument("--case", default=None,
                        help="the scenario of the leg (default: the recordings' 'leg:')")
    parser.add_argument("--params", default=",".join(DEFAULT_PARAMETERS),
                        help="comma-separated dotted fields to fit (default: %(default)s)")
    parser.add_argument("--out", type=Path, default=Path("out/identify"), help="output folder")
    parser.add_argument("--workers", type=int, default=None,
                        help="local worker processes for the simulations (default: 2)")
    parser.add_argument("--scheduler", default=None,
                        help="'local' (a Dask LocalCluster of --workers) or tcp://host:port")
    parser.add_argument("--quick", action="store_true",
                        help="smoke-test sizes: 4 fit evaluations, no profile check, 2 draws, "
                             "the quick envelope")
    parser.add_argument("--samples", type=int, default=None,
                        help="parameter draws for the prediction's uncertainty (default 12; "
                             "quick 2)")
    parser.add_argument("--no-predict", action="store_true",
                        help="skip the safe-height prediction")
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    prog = "hopleg identify"
    from drake_hopleg.identify.model import field_range
    from drake_hopleg.identify.pipeline import IdentifySettings, identify
    from drake_hopleg.identify.recordings import RecordingError, read_recordings
    from drake_hopleg.identify.report import OUTPUT_FILES, write_outputs
    from drake_hopleg.learning.parallel import make_executor
    from drake_hopleg.results import OutputFolderError, locked_folder, prepare_output_folder
    from drake_hopleg.scenario import ConfigError, load_scenario

    if args.workers is not None and args.workers < 1:
        print(f"{prog}: --workers must be >= 1, got {args.workers}", file=sys.stderr)
        return 2
    if args.samples is not None and args.samples < 0:
        print(f"{prog}: --samples must be >= 0, got {args.samples}", file=sys.stderr)
        return 2
    fields = tuple(f.strip() for f in args.params.split(",") if f.strip())
    try:
        for name in fields:
            field_range(name)
        if args.case is not None:
            load_scenario(args.case)
        read_recordings(args.data_dir)  # every input error before any work
        settings = IdentifySettings.quick(fields) if args.quick else IdentifySettings(
            fields=fields)
        if args.samples is not None:
            settings = dataclasses.replace(settings, samples=args.samples)
        if args.no_predict:
            settings = dataclasses.replace(settings, predict=False)
        prepare_output_folder(args.out, files=OUTPUT_FILES)
    except (RecordingError, ConfigError, OutputFolderError) as error:
        print(f"{prog}: {error}", file=sys.stderr)
        return 2
    start = time.perf_counter()
    executor = None
    try:
        with locked_folder(args.out):
            workers = args.workers if args.workers is not None or args.scheduler else 2
            executor = make_executor(workers if workers and workers > 1 or args.scheduler
                                     else None, args.scheduler)
            ident = identify(args.data_dir, case=args.case, settings=settings,
                             executor=executor)
            record = write_outputs(ident, args.out)
    except (RecordingError, ConfigError, OutputFolderError, ValueError,
            ConnectionError) as error:
        print(f"{prog}: {error}", file=sys.stderr)
        return 2
    finally:
        if executor is not None:
            executor.shutdown()
    for name, p in record["parameters"].items():
        low, high = p["interval_95"]
        print(f"{name:28s} {p['nominal']:11.4g} -> {p['estimate']:11.4g}  "
              f"95 % [{low:.4g}, {high:.4g}]")
    print(f"wrote {args.out} ({time.perf_counter() - start:.0f} s; "
          f"{record['fit']['simulations']} drops)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
