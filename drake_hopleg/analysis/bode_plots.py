"""Bode plots and summary tables for sweeps of the transmissibility T(s) (Figs. 3 and 4).

The studies in `studies/` only choose the parameters; this module evaluates the curves, writes the
raw data (curves CSV, table CSV/JSON/Markdown) *before* plotting, and draws the figure from the
saved curves CSV, so a figure can be redrawn from the data alone (`plot_bode_from_csv`).

Every file is written with the atomic writers of `drake_hopleg.results`.  Figures are built on a
bare `matplotlib.figure.Figure` (no pyplot state), so this module is headless and parallel-safe.

Units: frequencies in Hz, magnitudes in dB (and linear), phases in degrees (negative = lag),
reaction times in milliseconds in the tables (seconds in `transmissibility`).
"""

from __future__ import annotations

import argparse
import csv
import io
import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from drake_hopleg.analysis.transmissibility import (
    MassSpringDamper,
    frequency_grid_hz,
    reaction_time_at,
)
from drake_hopleg.results import atomic_savefig, atomic_write_json, atomic_write_text
from drake_hopleg.results import write_table_csv as write_rows_csv

__all__ = [
    "CURVE_COLUMNS",
    "SWEEP_QUICK_HELP",
    "SweepCase",
    "add_sweep_arguments",
    "phase_column",
    "plot_bode",
    "plot_bode_from_csv",
    "read_curves_csv",
    "read_table_csv",
    "reaction_time_column",
    "run_sweep_study",
    "summary_table",
    "table_markdown",
    "write_curves_csv",
    "write_sweep_study",
    "write_table_csv",
]

CURVE_COLUMNS = ("label", "f_hz", "magnitude", "magnitude_db", "phase_deg")
"""Columns of the long-format curves CSV: one row per (curve, frequency)."""


@dataclass(frozen=True)
class SweepCase:
    """One curve of a sweep.

    Attributes:
        label: legend text, e.g. "k = 1000 N/m"; must be unique within a sweep.
        system: the mass-spring-damper drawn.
    """

    label: str
    system: MassSpringDamper


def phase_column(f_hz: float) -> str:
    """Table column of the phase at `f_hz` (degrees), e.g. "phase_deg_at_10hz"."""
    return f"phase_deg_at_{f_hz:g}hz"


def reaction_time_column(f_hz: float) -> str:
    """Table column of the reaction time at `f_hz` (ms), e.g. "reaction_time_ms_at_10hz"."""
    return f"reaction_time_ms_at_{f_hz:g}hz"


def _check_cases(cases: Sequence[SweepCase]) -> None:
    if len(cases) == 0:
        raise ValueError("cases must hold at least one SweepCase, got none")
    labels = [case.label for case in cases]
    if len(set(labels)) != len(labels):
        raise ValueError(f"cases must have unique labels, got {labels}")


# --- curves ---------------------------------------------------------------------------------------


def write_curves_csv(path: str | Path, cases: Sequence[SweepCase], f_hz: npt.ArrayLike) -> None:
    """Writes |T| (linear and dB) and the phase (deg) of every case on `f_hz` (Hz), long format."""
    _check_cases(cases)
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    writer.writerow(CURVE_COLUMNS)
    for case in cases:
        response = case.system.frequency_response(f_hz)
        for row in zip(
            response.f_hz,
            response.magnitude,
            response.magnitude_db,
            response.phase_deg,
            strict=True,
        ):
            writer.writerow([case.label, *(repr(float(value)) for value in row)])
    atomic_write_text(path, buffer.getvalue())


def read_curves_csv(path: str | Path) -> dict[str, dict[str, np.ndarray]]:
    """Reads a curves CSV back: {label: {"f_hz", "magnitude", "magnitude_db", "phase_deg"}}.

    Curves keep the order in which they were written.
    """
    curves: dict[str, dict[str, list[float]]] = {}
    with open(path, newline="", encoding="utf-8") as handle:
        reader = csv.DictReader(handle)
        if tuple(reader.fieldnames or ()) != CURVE_COLUMNS:
            raise ValueError(f"{path}: expected columns {CURVE_COLUMNS}, got {reader.fieldnames}")
        for row in reader:
            curve = curves.setdefault(row["label"], {name: [] for name in CURVE_COLUMNS[1:]})
            for name in CURVE_COLUMNS[1:]:
                curve[name].append(float(row[name]))
    return {
        label: {name: np.asarray(values) for name, values in curve.items()}
        for label, curve in curves.items()
    }


# --- table ----------------------------------------------------------------------------------------


def summary_table(
    cases: Sequence[SweepCase], *, probe_frequencies_hz: Sequence[float] = (10.0, 30.0)
) -> list[dict[str, Any]]:
    """One row per case: parameters, wn, the resonance peak, the crossover, and at every probe
    frequency the phase (deg, negative = lag) and the reaction time it buys (ms).

    Columns: label, m_kg, k_N_per_m, b_N_s_per_m, zeta, wn_rad_s, fn_hz, peak_f_hz,
    peak_magnitude, peak_magnitude_db, crossover_f_hz, then `phase_column(f)` and
    `reaction_time_column(f)` for each probe frequency f.
    """
    _check_cases(cases)
    rows = []
    for case in cases:
        system = case.system
        peak = system.resonance_peak()
        row: dict[str, Any] = {
            "label": case.label,
            "m_kg": system.m,
            "k_N_per_m": system.k,
            "b_N_s_per_m": system.b,
            "zeta": system.damping_ratio,
            "wn_rad_s": system.natural_frequency_rad_s,
            "fn_hz": system.natural_frequency_hz,
            "peak_f_hz": peak.frequency_hz,
            "peak_magnitude": peak.magnitude,
            "peak_magnitude_db": peak.magnitude_db,
            "crossover_f_hz": system.crossover_frequency_hz,
        }
        for f in probe_frequencies_hz:
            row[phase_column(f)] = float(system.phase_deg([f])[0])
            row[reaction_time_column(f)] = 1e3 * reaction_time_at(system, f)
        rows.append(row)
    return rows


def write_table_csv(path: str | Path, rows: Sequence[dict[str, Any]]) -> None:
    """Writes `summary_table` rows as CSV, floats at full precision."""
    if len(rows) == 0:
        raise ValueError("rows must hold at least one row, got none")
    write_rows_csv(path, rows)


def read_table_csv(path: str | Path) -> list[dict[str, Any]]:
    """Reads a table CSV back; every column but "label" is parsed as float."""
    with open(path, newline="", encoding="utf-8") as handle:
        return [
            {key: value if key == "label" else float(value) for key, value in row.items()}
            for row in csv.DictReader(handle)
        ]


def table_markdown(
    rows: Sequence[dict[str, Any]], *, probe_frequencies_hz: Sequence[float] = (10.0, 30.0)
) -> str:
    """A readable Markdown table of `summary_table` rows (rounded for display)."""
    header = [
        "case",
        "zeta",
        "b (N s/m)",
        "wn (rad/s)",
        "fn (Hz)",
        "peak f (Hz)",
        "peak abs(T)",
        "peak (dB)",
        "abs(T) = 1 at (Hz)",
    ]
    for f in probe_frequencies_hz:
        header += [f"phase @ {f:g} Hz (deg)", f"reaction time @ {f:g} Hz (ms)"]
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    for row in rows:
        cells = [
            str(row["label"]),
            f"{row['zeta']:.3g}",
            f"{row['b_N_s_per_m']:.4g}",
            f"{row['wn_rad_s']:.2f}",
            f"{row['fn_hz']:.2f}",
            f"{row['peak_f_hz']:.2f}",
            f"{row['peak_magnitude']:.3f}",
            f"{row['peak_magnitude_db']:.2f}",
            f"{row['crossover_f_hz']:.2f}",
        ]
        for f in probe_frequencies_hz:
            cells += [f"{row[phase_column(f)]:.1f}", f"{row[reaction_time_column(f)]:.1f}"]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


# --- figure ---------------------------------------------------------------------------------------


def plot_bode(
    curves: dict[str, dict[str, np.ndarray]],
    *,
    title: str,
    probe_frequencies_hz: Sequence[float] = (),
) -> Any:
    """Draws a Bode diagram (|T| in dB and phase in deg against frequency in Hz, log x).

    Args:
        curves: {label: {"f_hz", "magnitude_db", "phase_deg"}}, as from `read_curves_csv`.
        title: the figure title (name the paper's figure, e.g. "Fig. 3: ...").
        probe_frequencies_hz: frequencies marked with dotted vertical lines, each labelled
            ("10 Hz") on the phase panel, where the table reads phase and reaction time, Hz.

    Returns:
        a `matplotlib.figure.Figure` (not registered with pyplot).
    """
    from matplotlib import colormaps
    from matplotlib.figure import Figure

    if len(curves) == 0:
        raise ValueError("curves must hold at least one curve, got none")
    figure = Figure(figsize=(7.5, 6.5), layout="constrained")
    axis_magnitude, axis_phase = figure.subplots(2, 1, sharex=True)
    colours = colormaps["viridis"](np.linspace(0.0, 0.9, len(curves)))
    for colour, (label, curve) in zip(colours, curves.items(), strict=True):
        axis_magnitude.semilogx(curve["f_hz"], curve["magnitude_db"], color=colour, label=label)
        axis_phase.semilogx(curve["f_hz"], curve["phase_deg"], color=colour, label=label)
    axis_magnitude.axhline(0.0, color="0.4", linewidth=0.8, linestyle="--")
    for f in probe_frequencies_hz:
        for axis in (axis_magnitude, axis_phase):
            axis.axvline(f, color="0.6", linewidth=0.8, linestyle=":")
        # Named where they are read: the table's phase and reaction-time columns.
        axis_phase.annotate(f"{f:g} Hz", xy=(f, 1.0), xycoords=("data", "axes fraction"),
                            xytext=(3, -3), textcoords="offset points", ha="left", va="top",
                            fontsize="small", color="0.3",
                            bbox=dict(boxstyle="round,pad=0.15", fc="white", ec="none",
                                      alpha=0.85))
    axis_magnitude.set_ylabel("magnitude |T| (dB)")
    axis_phase.set_ylabel("phase of T (deg, negative = lag)")
    axis_phase.set_xlabel("frequency (Hz)")
    axis_phase.set_ylim(-180.0, 0.0)
    axis_phase.set_yticks(np.arange(-180.0, 1.0, 30.0))
    for axis in (axis_magnitude, axis_phase):
        axis.grid(True, which="both", linewidth=0.3)
    axis_magnitude.legend(fontsize="small")
    figure.suptitle(title)
    return figure


def plot_bode_from_csv(
    curves_csv: str | Path,
    figure_paths: Sequence[str | Path],
    *,
    title: str,
    probe_frequencies_hz: Sequence[float] = (),
) -> list[Path]:
    """Redraws a Bode diagram from a saved curves CSV and writes it to every path (PNG, SVG...)."""
    figure = plot_bode(
        read_curves_csv(curves_csv), title=title, probe_frequencies_hz=probe_frequencies_hz
    )
    written = []
    for path in figure_paths:
        atomic_savefig(figure, path, dpi=150)
        written.append(Path(path))
    return written


# --- one whole study ------------------------------------------------------------------------------


def write_sweep_study(
    cases: Sequence[SweepCase],
    *,
    out_dir: str | Path,
    stem: str,
    title: str,
    f_hz: npt.ArrayLike,
    probe_frequencies_hz: Sequence[float] = (10.0, 30.0),
    parameters: dict[str, Any] | None = None,
    notes: Sequence[str] = (),
) -> dict[str, Path]:
    """Writes the data of a sweep, then its figure from the data.

    In order: `<stem>_curves.csv`, `<stem>_table.csv`, `<stem>_table.json` (parameters, table,
    notes), `<stem>_table.md` (table and notes), then `<stem>.png` and `<stem>.svg` drawn from the
    curves CSV.

    Returns:
        {"curves_csv", "table_csv", "table_json", "table_md", "png", "svg"} -> path written.
    """
    _check_cases(cases)
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    paths = {
        "curves_csv": out_dir / f"{stem}_curves.csv",
        "table_csv": out_dir / f"{stem}_table.csv",
        "table_json": out_dir / f"{stem}_table.json",
        "table_md": out_dir / f"{stem}_table.md",
        "png": out_dir / f"{stem}.png",
        "svg": out_dir / f"{stem}.svg",
    }
    write_curves_csv(paths["curves_csv"], cases, f_hz)
    rows = summary_table(cases, probe_frequencies_hz=probe_frequencies_hz)
    write_table_csv(paths["table_csv"], rows)
    atomic_write_json(
        paths["table_json"],
        {
            "title": title,
            "parameters": dict(parameters or {}),
            "probe_frequencies_hz": [float(f) for f in probe_frequencies_hz],
            "units": {
                "frequency": "Hz (wn in rad/s)",
                "phase": "deg, negative = lag",
                "reaction_time": "ms = phase lag / (360 deg * f)",
                "m": "kg",
                "k": "N/m (translational)",
                "b": "N s/m",
            },
            "table": [
                {
                    k: (v if not isinstance(v, float) or math.isfinite(v) else repr(v))
                    for k, v in row.items()
                }
                for row in rows
            ],
            "notes": list(notes),
        },
    )
    markdown = f"# {title}\n\n" + table_markdown(rows, probe_frequencies_hz=probe_frequencies_hz)
    if notes:
        markdown += "\n" + "".join(f"- {note}\n" for note in notes)
    atomic_write_text(paths["table_md"], markdown)
    plot_bode_from_csv(
        paths["curves_csv"],
        [paths["png"], paths["svg"]],
        title=title,
        probe_frequencies_hz=probe_frequencies_hz,
    )
    return paths


# --- the command line of the sweep studies (Figs. 3 and 4) ---------------------------------------


SWEEP_QUICK_HELP = "coarse frequency grid (smoke test)"
"""What --quick does in a sweep study (`run_sweep_study`: 20 instead of 400 points a decade)."""


def add_sweep_arguments(
    parser: argparse.ArgumentParser,
    sweep: str,
    *,
    default: Sequence[float],
    metavar: str,
    help: str,
) -> None:
    """Adds the swept values (option `sweep`, e.g. "--stiffnesses", one or more floats,
    `default`) and the options every sweep study shares: --mass (kg), --f-min and --f-max (Hz)
    of the frequency grid, --probe-hz (the frequencies of the phase / reaction-time columns, Hz).

    The study adds its fixed parameter and ``--out`` / ``--quick``
    (`drake_hopleg.cli.study.study_parser`); `run_sweep_study` reads them back.
    """
    parser.add_argument(sweep, type=float, nargs="+", default=list(default), metavar=metavar,
                        help=f"{help} (default: %(default)s)")
    parser.add_argument("--mass", type=float, default=1.0, help="mass, kg (default 1)")
    parser.add_argument("--f-min", type=float, default=0.1, help="lowest frequency, Hz")
    parser.add_argument("--f-max", type=float, default=1000.0, help="highest frequency, Hz")
    parser.add_argument("--probe-hz", type=float, nargs="+", default=[10.0, 30.0],
                        help="frequencies of the phase / reaction-time columns, Hz "
                             "(default: %(default)s)")


def run_sweep_study(
    args: argparse.Namespace,
    cases: Sequence[SweepCase],
    *,
    stem: str,
    title: str,
    parameters: dict[str, Any],
    notes: Sequence[str] = (),
) -> dict[str, Path]:
    """Writes a sweep study (`write_sweep_study`) from its parsed options; prints its title and
    table.

    Args:
        args: the options of `add_sweep_arguments` plus ``out`` (folder) and ``quick`` (a coarse
            grid of 20 instead of 400 points per decade).
        cases: the curves.
        stem: the file names' stem, e.g. "fig3_stiffness_transmissibility".
        title: the figure and table title.
        parameters: the study's own parameters for the JSON; the grid (f_min_hz, f_max_hz,
            grid_points) and quick are appended.
        notes: remarks for the JSON and the Markdown table.

    Returns:
        {name: file written}, as `write_sweep_study`.
    """
    f_hz = frequency_grid_hz(args.f_min, args.f_max, points_per_decade=20 if args.quick else 400)
    paths = write_sweep_study(
        cases,
        out_dir=args.out,
        stem=stem,
        title=title,
        f_hz=f_hz,
        probe_frequencies_hz=args.probe_hz,
        parameters={
            **parameters,
            "f_min_hz": args.f_min,
            "f_max_hz": args.f_max,
            "grid_points": int(f_hz.size),
            "quick": bool(args.quick),
        },
        notes=notes,
    )
    print(title)
    print(paths["table_md"].read_text(encoding="utf-8").split("\n", 2)[2], end="")
    return paths
