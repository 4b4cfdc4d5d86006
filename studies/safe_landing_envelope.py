"""Can active impedance protect robots from landing impact?  The safe-landing envelope.

Runs (or, with --plot-only, loads) the envelope sweep of `drake_hopleg.envelope`: the largest
drop height [m] that keeps the gearbox (peak link torque < 123 N m) and the motor within their
limits, for each transmission stiffness Kh, active impedance (Kp, Kd) and reflex strategy.
Saves the raw tables first (OUT/envelope.csv, with the monotonicity flags; OUT/layers.csv: what
each protection layer adds, passive only -> + active impedance -> + reflex, in cm), then the
report's material from them:

- OUT/settling_boundary.json: for each impedance, the lowest Kh at which the leg settles,
  bisected between the two grid stiffnesses where it stops settling
  (`drake_hopleg.envelope.boundary`; needs the stability check, so not in --quick);
- OUT/envelope_map.{csv,md}: max safe height [cm] over Kh x gains per strategy;
- OUT/summary.md: a short narrative from the data (what each layer adds, the best stiffness,
  the learned layer's sources, the flagged points);
- OUT/envelope_heatmaps.{png,svg}: safe height over (Kh x impedance), one panel per strategy
  ("!" marks a flagged point; a point whose leg does not settle is hatched, uncoloured and
  left out of the colour scale);
- OUT/envelope_vs_kh.{png,svg}: safe height vs Kh, one curve per strategy and impedance
  through the points that settle only, the settling boundaries marked.

    python studies/safe_landing_envelope.py [--quick] [--out DIR] [--workers N | --scheduler A]
                                            [--plot-only] [sweep options of `hopleg sweep`]
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import sys
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from drake_hopleg.cli import study
from drake_hopleg.cli.sweep import add_sweep_arguments, run_from_args
from drake_hopleg.envelope import (
    IMPEDANCE_NAMES,
    LAYER_COLUMNS,
    STRATEGIES,
    TABLE_COLUMNS,
    envelope_summary,
    envelope_table,
    layer_table,
    write_envelope_map,
)
from drake_hopleg.envelope.boundary import NOT_SETTLING, settling_boundaries
from drake_hopleg.envelope.point import SweepSettings, sweep_base_config
from drake_hopleg.results import (
    atomic_savefig,
    atomic_write_json,
    atomic_write_text,
    format_table,
    write_table_csv,
)
from drake_hopleg.trial.safety import drive_record

TITLE = "Can active impedance protect robots from landing impact?"
SAFE_TEXT = "safe: link torque, motor torque and current inside their limits"


def sweep_drive(records: Sequence[Mapping[str, Any]]) -> dict[str, Any]:
    """The drive the sweep ran with (`drive_record` of its base scenario), from its point
    records' settings (`SweepSettings.current_clamp`)."""
    clamp = records[0]["settings"]["sweep"]["current_clamp"] if records else True
    return drive_record(sweep_base_config(SweepSettings(current_clamp=bool(clamp))))


def read_table(path: Path) -> list[dict[str, Any]]:
    """Reads OUT/envelope.csv back into rows (numbers as float, empty cells as None)."""
    rows = []
    with path.open(encoding="utf-8", newline="") as handle:
        for raw in csv.DictReader(handle):
            row: dict[str, Any] = {}
            for key, text in raw.items():
                if text == "":
                    row[key] = None
                elif text in ("true", "false"):
                    row[key] = text == "true"
                else:
                    try:
                        row[key] = float(text)
                    except ValueError:
                        row[key] = text
            rows.append(row)
    return rows


def _settles(row: Mapping[str, Any]) -> bool:
    """Whether the point's leg settles (no verdict counts as settling)."""
    return row.get("stable") is not False


def _height_cm(row: Mapping[str, Any]) -> float:
    value = row.get("safe_height_m")
    return 0.0 if value is None else 100.0 * float(value)


def _impedance_label(kp: float, kd: float) -> str:
    name = IMPEDANCE_NAMES.get((kp, kd))
    return f"Kp={kp:g}, Kd={kd:g}" + (f"\n{name}" if name else "")


def plot_heatmaps(rows: Sequence[Mapping[str, Any]], out: Path, *, drive: str = "") -> None:
    """Safe height [cm] over (Kh x impedance), one panel per strategy; a point whose leg does
    not settle is hatched, uncoloured and left out of the colour scale."""
    kh = sorted({r["kh"] for r in rows})
    impedances = sorted({(r["kp"], r["kd"]) for r in rows})
    strategies = [s for s in STRATEGIES if any(r["strategy"] == s for r in rows)]
    vmax = max((_height_cm(r) for r in rows if _settles(r)), default=1.0) or 1.0
    fig, axes = plt.subplots(1, len(strategies), figsize=(4.2 * len(strategies) + 1.2, 3.8),
                             squeeze=False, sharey=True)
    image = None
    for ax, strategy in zip(axes[0], strategies, strict=True):
        grid = np.full((len(impedances), len(kh)), np.nan)
        for r in rows:
            if r["strategy"] == strategy and _settles(r):
                grid[impedances.index((r["kp"], r["kd"])), kh.index(r["kh"])] = _height_cm(r)
        image = ax.imshow(grid, origin="lower", aspect="auto", cmap="viridis", vmin=0.0,
                          vmax=vmax)
        for r in rows:
            if r["strategy"] != strategy:
                continue
            i, j = impedances.index((r["kp"], r["kd"])), kh.index(r["kh"])
            text = "0" if r["safe_height_m"] is None else f"{_height_cm(r):.1f}"
            if r.get("flags"):
                text += " !"
            dark = _height_cm(r) < 0.6 * vmax
            if not _settles(r):
                text = NOT_SETTLING.replace(" ", "\n", 1)
                dark = False
                ax.add_patch(plt.Rectangle((j - 0.5, i - 0.5), 1, 1, facecolor="0.85",
                                           hatch="//", edgecolor="0.6", linewidth=0))
            ax.text(j, i, text, ha="center", va="center", fontsize=7,
                    color="white" if dark else "black")
        ax.set_xticks(range(len(kh)), [f"{k:g}" for k in kh], rotation=45)
        ax.set_yticks(range(len(impedances)), [_impedance_label(*imp) for imp in impedances],
                      fontsize=7)
        ax.set_xlabel("transmission stiffness Kh [N m/rad]")
        ax.set_title(f"reflex: {strategy}")
    fig.colorbar(image, ax=axes[0].tolist(), label="safe drop height [cm]")
    fig.suptitle(f"{TITLE}\nsafe-landing envelope ({SAFE_TEXT}; {drive}; hatched: "
                 f"{NOT_SETTLING}, left out of the colour scale; !: flagged, see envelope.csv)",
                 fontsize=10, y=1.06)
    for suffix in ("png", "svg"):
        atomic_savefig(fig, out / f"envelope_heatmaps.{suffix}", dpi=150, bbox_inches="tight")
    plt.close(fig)


def plot_vs_kh(rows: Sequence[Mapping[str, Any]], out: Path, *, drive: str = "",
               boundaries: Sequence[Mapping[str, Any]] = ()) -> None:
    """Safe height [cm] vs Kh: colour = strategy, line style = impedance, the lines through the
    points that settle only (a point that does not settle: an open marker, no line); the
    settling boundaries (`settling_boundary.json` records) as vertical lines."""
    impedances = sorted({(r["kp"], r["kd"]) for r in rows})
    styles = ["-", "--", ":", "-."]
    colours = {"none": "tab:grey", "learned": "tab:blue", "detected": "tab:orange"}
    fig, ax = plt.subplots(figsize=(7.5, 4.8))
    for s_index, strategy in enumerate(STRATEGIES):
        for i_index, (kp, kd) in enumerate(impedances):
            sel = sorted((r for r in rows if r["strategy"] == strategy
                          and (r["kp"], r["kd"]) == (kp, kd)), key=lambda r: r["kh"])
            if not sel:
                continue
            x = np.array([r["kh"] for r in sel])
            y = np.array([_height_cm(r) for r in sel])
            stable = np.array([_settles(r) for r in sel])
            name = IMPEDANCE_NAMES.get((kp, kd), f"{kp:g}:{kd:g}")
            line, = ax.plot(x[stable], y[stable], styles[i_index % len(styles)],
                            color=colours[strategy], label=f"{strategy}, {name} ({kp:g}:{kd:g})",
                            marker="o", markersize=4, zorder=2 + s_index)
            if (~stable).any():
                ax.plot(x[~stable], y[~stable], "o", markerfacecolor="none",
                        color=line.get_color(), markersize=6)
    for k in (930.0, 6000.0):
        ax.axvline(k, color="k", linewidth=0.5, alpha=0.4)
    for b in boundaries:
        i_index = impedances.index((b["kp"], b["kd"])) if (b["kp"], b["kd"]) in impedances else 0
        ax.axvspan(b["unsettled_kh"], b["settled_kh"], color="tab:red", alpha=0.15)
        ax.axvline(b["kh"], color="tab:red", linestyle=styles[i_index % len(styles)],
                   linewidth=1, label=f"settling boundary {b['kp']:g}:{b['kd']:g}: Kh "
                                      f"{b['unsettled_kh']:.0f}-{b['settled_kh']:.0f}")
    ax.set_xscale("log")
    ax.set_xlabel("transmission stiffness Kh [N m/rad] (lines: the paper's 930 and 6000)")
    ax.set_ylabel("safe drop height [cm]")
    ax.set_title(f"{TITLE}\nsafe height vs transmission stiffness ({drive}; open marker: "
                 f"{NOT_SETTLING}, not on the lines)", fontsize=10)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=7, ncol=1, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    for suffix in ("png", "svg"):
        atomic_savefig(fig, out / f"envelope_vs_kh.{suffix}", dpi=150, bbox_inches="tight")
    plt.close(fig)


BOUNDARY_FILE = "settling_boundary.json"


def write_boundaries(rows: Sequence[Mapping[str, Any]], records: Sequence[Mapping[str, Any]],
                     out: Path) -> list[dict[str, Any]]:
    """Bisects every settling boundary of the grid (`settling_boundaries`, on the sweep's base
    scenario) and writes OUT/settling_boundary.json; returns its records."""
    clamp = records[0]["settings"]["sweep"]["current_clamp"] if records else True
    base = sweep_base_config(SweepSettings(current_clamp=bool(clamp)))
    found = [b.as_dict() for b in settling_boundaries(rows, base)]
    atomic_write_json(out / BOUNDARY_FILE, dict(
        boundaries=found, word=NOT_SETTLING,
        note="the lowest transmission stiffness at which the leg settles, per impedance: "
             "bisected between the grid's neighbouring stiffnesses where it stops settling"))
    for b in found:
        print(f"settling boundary {b['kp']:g}:{b['kd']:g}: Kh {b['unsettled_kh']:.0f} "
              f"({NOT_SETTLING}) - {b['settled_kh']:.0f} (settles), {b['evaluations']} drops")
    return found


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    add_sweep_arguments(parser)
    study.add_plot_only_argument(
        parser, help="replot from OUT/envelope.csv without running the sweep")
    args = parser.parse_args(argv)
    out: Path = args.out
    table_path = out / "envelope.csv"
    if args.plot_only:
        if not table_path.exists():
            print(f"{table_path} does not exist; run without --plot-only first", file=sys.stderr)
            return 2
        rows = read_table(table_path)
        drive_path = out / "drive.json"
        drive = json.loads(drive_path.read_text(encoding="utf-8")) if drive_path.exists() else {}
        boundary_path = out / BOUNDARY_FILE
        boundaries = (json.loads(boundary_path.read_text(encoding="utf-8"))["boundaries"]
                      if boundary_path.exists() else [])
    else:
        result = run_from_args(args)
        rows = envelope_table(result.records)
        write_table_csv(table_path, rows, TABLE_COLUMNS)
        drive = sweep_drive(result.records)
        atomic_write_json(out / "drive.json", drive)
        print(f"sweep: {len(result.computed)} points computed, {len(result.loaded)} loaded, "
              f"{result.elapsed_s:.1f} s")
        boundaries = write_boundaries(rows, result.records, out)
    layers = layer_table(rows)
    write_table_csv(out / "layers.csv", layers, LAYER_COLUMNS)
    print(format_table(rows, ("kh", "kp", "kd", "strategy", "safe_height_m", "stable",
                              "source", "binding", "flags")))
    print("\nwhat each layer adds (heights in m, gains in cm):")
    print(format_table(layers, LAYER_COLUMNS))
    write_envelope_map(rows, out)
    label = drive.get("drive_label", "")
    summary = envelope_summary(rows, layers, boundaries)
    if label:
        summary += f"\nEvery point: {SAFE_TEXT}; {label}. {drive.get('drive_rule', '')}\n"
    atomic_write_text(out / "summary.md", summary)
    plot_heatmaps(rows, out, drive=label)
    plot_vs_kh(rows, out, drive=label, boundaries=boundaries)
    print("\n" + (out / "summary.md").read_text(encoding="utf-8"))
    finite = [r for r in rows if r["safe_height_m"] is not None and math.isfinite(
        r["safe_height_m"])]
    print(f"\nfigures in {out} ({len(finite)} of {len(rows)} points with a safe height)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
