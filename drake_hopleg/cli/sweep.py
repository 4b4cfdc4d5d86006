"""hopleg sweep: the safe-landing envelope (how high can the leg drop without breaking its
gearbox?) over transmission stiffness x active impedance x reflex strategy.

Writes one JSON file per grid point to OUT/points/ (resumed on a rerun), then OUT/envelope.csv
and OUT/layers.csv (what each protection layer adds), and prints both tables.  See
`drake_hopleg.envelope` for what is measured.  The bisection runs at --search-fidelity (fast);
its final bracket is verified, and if need be searched on, at the accurate fidelity, so every
reported height is the accurate one.

    hopleg sweep [--quick] [--kh 200,930,6000] [--kp-kd 1000:10,2000:10] \\
                 [--strategies none,learned,detected] [--workers N] [--scheduler ADDR] \\
                 [--out DIR] [--fresh] [--seed S]

--out is checked and locked before any work (a second sweep into it stops at once).  Ctrl+C
(exit 130), a Dask cluster without workers for --no-worker-timeout (exit 1) or no point
finishing for --point-timeout keep every finished point: rerun the same command to continue.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import sys
from concurrent.futures import Executor
from pathlib import Path
from typing import Any

from drake_hopleg.cli.options import check_parallel_flags, run_reporting_errors
from drake_hopleg.envelope import (
    DEFAULT_IMPEDANCES,
    DEFAULT_KH,
    LAYER_COLUMNS,
    QUICK_IMPEDANCES,
    QUICK_KH,
    QUICK_STRATEGIES,
    STRATEGIES,
    TABLE_COLUMNS,
    GridPoint,
    SweepCacheError,
    SweepError,
    SweepResult,
    SweepSettings,
    envelope_table,
    layer_table,
    make_grid,
    run_sweep,
)
from drake_hopleg.envelope.sweep import POINT_TIMEOUT_S
from drake_hopleg.learning import make_executor
from drake_hopleg.learning.parallel import NO_WORKER_TIMEOUT_S, shutdown_now
from drake_hopleg.results import (
    OutputFolderError,
    format_table,
    locked_folder,
    prepare_output_folder,
    write_table_csv,
)
from drake_hopleg.scenario import FIDELITIES

__all__ = ["add_sweep_arguments", "main", "run_from_args", "sweep_executor", "sweep_from_args"]


def _float_list(text: str) -> list[float]:
    try:
        values = [float(x) for x in text.split(",") if x.strip()]
    except ValueError as error:
        raise argparse.ArgumentTypeError(f"expected numbers separated by commas: {text!r}") \
            from error
    return values


def _impedance_list(text: str) -> list[tuple[float, float]]:
    out = []
    for item in (x.strip() for x in text.split(",")):
        if not item:
            continue
        try:
            kp, kd = item.split(":")
            out.append((float(kp), float(kd)))
        except ValueError as error:
            raise argparse.ArgumentTypeError(
                f"expected Kp:Kd pairs like 1000:10,2000:10, got {item!r}") from error
    return out


def _strategy_list(text: str) -> list[str]:
    values = [x.strip() for x in text.split(",") if x.strip()]
    unknown = [v for v in values if v not in STRATEGIES]
    if unknown:
        raise argparse.ArgumentTypeError(
            f"unknown strategies {unknown}; allowed: {', '.join(STRATEGIES)}")
    return values


def add_sweep_arguments(parser: argparse.ArgumentParser) -> None:
    """The sweep's options (shared by `hopleg sweep` and studies/safe_landing_envelope.py)."""
    parser.add_argument("--quick", action="store_true",
                        help="smoke-test grid: Kh 930,6000 x 1000:10 x none,learned, 2 cm "
                             "tolerance, 10 learning trials")
    parser.add_argument("--kh", type=_float_list, default=None,
                        help="transmission stiffnesses Kh [N m/rad], comma-separated "
                             f"(default {','.join(f'{k:g}' for k in DEFAULT_KH)})")
    parser.add_argument("--kp-kd", type=_impedance_list, default=None,
                        help="active impedances Kp:Kd [N m/rad : N m s/rad], comma-separated "
                             "(default " + ",".join(f"{kp:g}:{kd:g}" for kp, kd in
                                                    DEFAULT_IMPEDANCES) + ")")
    parser.add_argument("--strategies", type=_strategy_list, default=None,
                        help=f"reflex strategies (default {','.join(STRATEGIES)})")
    parser.add_argument("--workers", type=int, default=None,
                        help="worker processes (default: all cores; with --scheduler local, "
                             "the Dask LocalCluster's workers)")
    parser.add_argument("--scheduler", default=None,
                        help="Dask scheduler: 'local' (a LocalCluster) or tcp://host:port")
    parser.add_argument("--out", type=Path, default=Path("results/safe_landing_envelope"),
                        help="output folder (point files, envelope.csv)")
    parser.add_argument("--fresh", action="store_true",
                        help="recompute every point, replacing stored point files")
    parser.add_argument("--seed", type=int, default=0, help="RLPF seed")
    parser.add_argument("--trials", type=int, default=None,
                        help="RLPF trials per learning run of a learned point (default 50; "
                             "10 with --quick); a second run, from the best seed, where a "
                             "seed beats the learned reflex")
    parser.add_argument("--tol", type=float, default=None,
                        help="bisection tolerance [m] (default 0.005; 0.02 with --quick)")
    parser.add_argument("--search-fidelity", choices=FIDELITIES, default=None,
                        help="fidelity of the bisection and the reflex learning (default "
                             f"{SweepSettings.search_fidelity}); every final bracket is "
                             "verified at the scenario's fidelity (accurate)")
    parser.add_argument("--no-learned-seeds", action="store_true",
                        help="the learned strategy without the detected reflex's timed "
                             "equivalents as candidates (the learned reflex alone)")
    parser.add_argument("--no-current-clamp", action="store_true",
                        help="run without the drive's current clamp (motor limits then bind)")
    parser.add_argument("--point-timeout", type=float, default=POINT_TIMEOUT_S,
                        help="with workers: stop when no point has finished for this long [s] "
                             "(default %(default)g)")
    parser.add_argument("--no-worker-timeout", type=float, default=NO_WORKER_TIMEOUT_S,
                        help="how long a Dask cluster may have no worker before the sweep "
                             "stops [s] (default %(default)g)")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")


def sweep_from_args(args: argparse.Namespace) -> tuple[list[GridPoint], SweepSettings]:
    """The grid and settings of parsed `add_sweep_arguments` options (validated once, here).

    Raises:
        ValueError: a bad grid value or setting, naming the flag and the field.
    """
    kh = args.kh if args.kh is not None else (QUICK_KH if args.quick else DEFAULT_KH)
    imp = args.kp_kd if args.kp_kd is not None else (
        QUICK_IMPEDANCES if args.quick else DEFAULT_IMPEDANCES)
    strategies = args.strategies if args.strategies is not None else (
        QUICK_STRATEGIES if args.quick else STRATEGIES)
    try:
        points = make_grid(kh, imp, strategies)
    except ValueError as error:
        raise _flagged(error, _GRID_FLAGS) from error
    defaults = SweepSettings.quick() if args.quick else SweepSettings()
    changes: dict[str, Any] = {"seed": args.seed}
    if args.trials is not None:
        changes["learning_trials"] = args.trials
    if args.tol is not None:
        changes["tol"] = args.tol
    if args.no_current_clamp:
        changes["current_clamp"] = False
    if getattr(args, "no_learned_seeds", False):
        changes["learned_seeds"] = False
    if getattr(args, "search_fidelity", None) is not None:
        changes["search_fidelity"] = args.search_fidelity
    try:
        settings = dataclasses.replace(defaults, **changes)
    except ValueError as error:
        raise _flagged(error, _SETTING_FLAGS) from error
    return points, settings


# The flag that sets each validated field (for the one-line errors).
_GRID_FLAGS = {"GridPoint.transmission_stiffness": "--kh", "kh is empty": "--kh",
               "GridPoint.position_": "--kp-kd", "impedances": "--kp-kd",
               "strategies is empty": "--strategies"}
_SETTING_FLAGS = {"SweepSettings.seed ": "--seed", "SweepSettings.learning_trials ": "--trials",
                  "SweepSettings.tol ": "--tol"}


def _flagged(error: ValueError, flags: dict[str, str]) -> ValueError:
    """`error` with the flag of the field it names in front (unchanged if it names none)."""
    text = str(error)
    flag = next((flag for needle, flag in flags.items() if needle in text), None)
    return ValueError(f"{flag}: {text}" if flag else text)


def _check_parallel_flags(args: argparse.Namespace) -> None:
    check_parallel_flags(args.workers, args.scheduler, {
        "--point-timeout": getattr(args, "point_timeout", POINT_TIMEOUT_S),
        "--no-worker-timeout": getattr(args, "no_worker_timeout", NO_WORKER_TIMEOUT_S)})


def sweep_executor(args: argparse.Namespace, *, points: int | None = None) -> Executor | None:
    """The executor of --workers / --scheduler (`drake_hopleg.learning.make_executor`): local
    processes on all cores by default, at most one per grid point (`points`), None
    (in-process) for a single worker."""
    _check_parallel_flags(args)
    workers = args.workers
    if workers is not None and points is not None:
        workers = min(workers, points)
    no_workers = float(getattr(args, "no_worker_timeout", NO_WORKER_TIMEOUT_S))
    if args.scheduler is not None:
        return make_executor(workers, args.scheduler, no_worker_timeout_s=no_workers)
    if workers is None:
        workers = min(os.cpu_count() or 1, points if points is not None else os.cpu_count() or 1)
    return None if workers == 1 else make_executor(workers)


def run_from_args(args: argparse.Namespace) -> SweepResult:
    """Builds the grid, settings and executor of `args`, checks and locks --out, and runs the
    sweep.

    Raises:
        ValueError: a bad flag or output folder (naming the flag), before any work.
    """
    points, settings = sweep_from_args(args)
    _check_parallel_flags(args)
    if (args.out / "points").exists() and not (args.out / "points").is_dir():
        raise OutputFolderError(f"--out {args.out}: points is a file where the sweep keeps its "
                                "point files; move it away or choose another folder")
    prepare_output_folder(args.out, files=("envelope.csv", "layers.csv"))
    executor = sweep_executor(args, points=len(points))
    finished = False
    try:
        with locked_folder(args.out):
            result = run_sweep(points, out_dir=args.out, settings=settings, executor=executor,
                               fresh=args.fresh, progress=not args.no_progress,
                               point_timeout_s=float(getattr(args, "point_timeout",
                                                             POINT_TIMEOUT_S)))
            finished = True
            return result
    finally:
        if executor is not None:
            if finished:
                executor.shutdown(wait=True)
            else:
                shutdown_now(executor)


def main(argv: list[str] | None = None) -> int:
    """`hopleg sweep`: measures the safe-landing envelope, writes OUT/envelope.csv and
    OUT/layers.csv, prints both tables.  Bad input: a one-line error, exit code 2."""
    parser = argparse.ArgumentParser(prog="hopleg sweep", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    add_sweep_arguments(parser)
    args = parser.parse_args(argv)
    return run_reporting_errors(
        "hopleg sweep", lambda: _sweep(args), usage=(SweepCacheError, SweepError),
        saved=lambda: f"the finished points are stored in {args.out}/points: rerun the same "
                      "command to continue")


def _sweep(args: argparse.Namespace) -> int:
    result = run_from_args(args)
    rows = envelope_table(result.records)
    write_table_csv(args.out / "envelope.csv", rows, TABLE_COLUMNS)
    layers = layer_table(rows)
    write_table_csv(args.out / "layers.csv", layers, LAYER_COLUMNS)
    print(format_table(rows, ("kh", "kp", "kd", "strategy", "safe_height_m", "stable",
                              "source", "binding", "flags")))
    print()
    print(format_table(layers, LAYER_COLUMNS))
    print(f"\n{len(result.computed)} points computed, {len(result.loaded)} loaded, "
          f"{result.elapsed_s:.1f} s; tables in {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
