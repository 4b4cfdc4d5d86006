"""Command-line pieces shared by the studies (``studies/*.py``, shipped as drake_hopleg.studies).

Every study parses its own flags on top of `study_parser` (``--out``, ``--quick`` and, where the
figures can be remade from the saved data, ``--plot-only``), saves its raw data first and draws
its figures from them.  The helpers here are the parts they share: the parser, the ``--cases``
flag, the quick-mode horizon, the learning pool and the reflexes of `add_learning_arguments`,
the CSV rows, the headless figure finishing and the "wrote ..." lines.
"""

from __future__ import annotations

import argparse
import contextlib
import csv
import io
import math
import os
from collections.abc import Iterator, Mapping, Sequence
from concurrent.futures import Executor
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from drake_hopleg.results import atomic_write_text, save_figure
from drake_hopleg.results import read_json as read_json  # the studies' reader (--plot-only)

if TYPE_CHECKING:
    from drake_hopleg.landing.reflex import LearnedReflex
    from drake_hopleg.scenario import Scenario

QUICK_HORIZON_S = 0.35
"""Simulated time of a drop in the studies' --quick mode, s (touchdown of 0.2 m at 0.20 s)."""

PLOT_ONLY_HELP = "remake the figures from the data saved in --out (no simulation)"


def study_parser(description: str | None, *, default_out: str | os.PathLike, quick_help: str,
                 plot_only: bool | str = False, cases: bool | Sequence[str] = False,
                 learning: bool = False, workers: bool = False,
                 raw_description: bool = False) -> argparse.ArgumentParser:
    """An ArgumentParser with the flags every study has.

    Args:
        description: the study's docstring (``__doc__``).
        default_out: the default of ``--out``, the output folder.
        quick_help: what ``--quick`` (the short smoke-test mode) shortens.
        plot_only: True (or a help text) adds ``--plot-only``: remake the figures from the data
            in ``--out``.
        cases: True (the named scenarios) or the choices adds ``--cases`` (`add_cases_argument`).
        learning: adds the reflex options --reflex-dir, --trials, --seed, --workers, --weighting
            (`drake_hopleg.cli.options.add_learning_arguments`; read back with `study_reflex`).
        workers: adds ``--workers N`` (worker processes; default None: the study's own choice).
        raw_description: keep the docstring's line breaks in ``--help``.
    """
    parser = argparse.ArgumentParser(
        description=description,
        formatter_class=(argparse.RawDescriptionHelpFormatter if raw_description
                         else argparse.HelpFormatter))
    parser.add_argument("--out", type=Path, default=Path(default_out), help="output folder")
    parser.add_argument("--quick", action="store_true", help=quick_help)
    if plot_only:
        add_plot_only_argument(parser, help=plot_only if isinstance(plot_only, str) else None)
    if cases:
        add_cases_argument(parser, choices=None if cases is True else cases)
    if workers:
        parser.add_argument("--workers", type=int, default=None, help="worker processes")
    if learning:
        from drake_hopleg.cli.options import add_learning_arguments

        add_learning_arguments(parser)
    return parser


def add_plot_only_argument(parser: argparse.ArgumentParser, *, help: str | None = None) -> None:
    """Adds ``--plot-only`` (remake the figures from the saved data, do not simulate)."""
    parser.add_argument("--plot-only", action="store_true", help=help or PLOT_ONLY_HELP)


def add_cases_argument(parser: argparse.ArgumentParser, *,
                       choices: Sequence[str] | None = None) -> None:
    """Adds ``--cases``: one or more of `choices` (default: the named scenarios, CASES), all of
    them by default, in that order."""
    if choices is None:
        from drake_hopleg.scenario import CASES

        choices = CASES
    parser.add_argument("--cases", nargs="+", choices=choices, default=list(choices),
                        help="the cases to run (default: all of %(choices)s)")


def quick_overrides(quick: bool) -> list[str]:
    """The scenario overrides of --quick: the drop horizon shortened to `QUICK_HORIZON_S`."""
    return [f"drop.horizon={QUICK_HORIZON_S}"] if quick else []


@contextlib.contextmanager
def learning_pool(workers: int | None) -> Iterator[Executor | None]:
    """The process pool of --workers (`maybe_executor`: None for one worker), shut down on exit."""
    from drake_hopleg.cli.options import maybe_executor

    executor = maybe_executor(workers)
    try:
        yield executor
    finally:
        if executor is not None:
            executor.shutdown()


def study_reflex(args: argparse.Namespace, case: str, config: Scenario, *, trials: int,
                 executor: Executor | None, restrict: str | None = None) -> LearnedReflex:
    """The case's best reflex for the options of `add_learning_arguments`: read from
    ``--reflex-dir`` or learned with RLPF (`trials`, ``--seed``, ``--weighting``) and saved into
    ``--out`` (`drake_hopleg.landing.learn.obtain_reflex`)."""
    from drake_hopleg.landing.learn import obtain_reflex

    return obtain_reflex(case, config, reflex_dir=args.reflex_dir, trials=trials, seed=args.seed,
                         restrict=restrict, out_dir=args.out, executor=executor,
                         weighting=args.weighting)


def rows_csv_text(rows: Sequence[Mapping[str, Any]],
                  columns: Sequence[str] | None = None) -> str:
    """Rows as CSV in Python's own format (floats at full precision, booleans True/False, None
    and missing cells empty); `columns` defaults to the keys of the first row."""
    buffer = io.StringIO()
    writer = csv.DictWriter(buffer, fieldnames=list(columns if columns is not None else rows[0]),
                            lineterminator="\n")
    writer.writeheader()
    writer.writerows(rows)
    return buffer.getvalue()


def write_rows_csv(path: str | os.PathLike, rows: Sequence[Mapping[str, Any]],
                   columns: Sequence[str] | None = None) -> None:
    """Writes `rows_csv_text` to `path` atomically."""
    atomic_write_text(path, rows_csv_text(rows, columns))


def finite_or_text(value: Any) -> Any:
    """A JSON-ready value: numpy scalars as Python ones, NaN and inf as their text "nan", "inf"."""
    if isinstance(value, np.bool_):
        return bool(value)
    if isinstance(value, float | np.floating):
        value = float(value)
        return value if math.isfinite(value) else repr(value)
    return value


def pyplot() -> Any:
    """`matplotlib.pyplot` on the headless Agg backend."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def finish_figure(fig: Any, out: str | os.PathLike, stem: str, *, dpi: int,
                  tight: bool = True) -> list[Path]:
    """Lays out a pyplot figure (``tight_layout``, unless `tight` is False: a figure made with
    its own layout engine), saves it as out/stem.png and .svg and closes it; returns the two
    paths."""
    if tight:
        fig.tight_layout()
    paths = save_figure(fig, out, stem, dpi=dpi)
    pyplot().close(fig)
    return paths




def by_name(paths: Sequence[Path]) -> dict[str, Path]:
    """{file name: path} of the files written (e.g. the figures of a --plot-only run)."""
    return {path.name: path for path in paths}


def print_written(paths: Mapping[str, Path]) -> None:
    """Prints one "wrote NAME: PATH" line per file a study wrote."""
    for name, path in paths.items():
        print(f"wrote {name}: {path}")


def write_summary(out: str | os.PathLike, lines: Sequence[str]) -> Path:
    """Writes a study's summary.md (the lines joined by newlines) atomically; returns its path."""
    path = Path(out) / "summary.md"
    atomic_write_text(path, "\n".join(lines))
    return path


def main_printing(run: Any, argv: Sequence[str] | None) -> int:
    """A study's `main`: runs `run(argv)` (a {name: path} of the files written), prints them and
    returns 0."""
    print_written(run(argv))
    return 0
