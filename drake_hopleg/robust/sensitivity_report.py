"""The sensitivity stage's files: index tables (CSV + Markdown), the bar figure, the summary.

Written by `drake_hopleg.robust.sensitivity.run_sensitivity` from its summary dict, so they can
be remade from ``summary.json`` without simulating (`write_outputs`).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from drake_hopleg.results import atomic_write_json, atomic_write_text, json_clean, write_table_csv

__all__ = ["OUTPUTS", "summary_text", "write_outputs"]

# Output name -> (label, unit).
OUTPUTS = {"tau_max": ("tau*", "N m"),
           "peak_motor_torque": ("peak motor torque N Kt i", "N m"),
           "max_safe_height": ("max safe drop height", "m")}


def _format_index(value: float, conf: float, digits: int = 2) -> str:
    return f"{value:.{digits}f} ± {conf:.{digits}f}"


def _markdown(rows: Sequence[Mapping[str, Any]], columns: Sequence[tuple[str, str]]) -> str:
    lines = ["| " + " | ".join(h for h, _ in columns) + " |", "|" + "---|" * len(columns)]
    for row in rows:
        lines.append("| " + " | ".join(str(row[key]) for _, key in columns) + " |")
    return "\n".join(lines) + "\n"


def _nominal_text(value: float, unit: str) -> str:
    return f"{100.0 * value:.3g} cm" if unit == "m" else f"{value:.3g} {unit}"


def _table_rows(summary: Mapping[str, Any], method: str) -> list[dict[str, Any]]:
    rows = []
    for section in summary["sections"]:
        for name, entries in section[method].items():
            for entry in entries:
                rows.append({"case": section["case"], "strategy": section["strategy"],
                             "output": name, **entry})
    return rows


def write_outputs(out_dir: Path, summary: Mapping[str, Any]) -> None:
    """Writes the tables, the figure, ``summary.json`` and ``summary.md`` of a summary dict."""
    morris = _table_rows(summary, "morris")
    sobol = _table_rows(summary, "sobol")
    write_table_csv(out_dir / "morris.csv", morris,
                    ["case", "strategy", "output", "rank", "parameter", "mu_star",
                     "mu_star_conf", "mu", "sigma"])
    write_table_csv(out_dir / "sobol.csv", sobol,
                    ["case", "strategy", "output", "rank", "parameter", "S1", "S1_conf", "ST",
                     "ST_conf"])
    for row in morris:
        scale = 100.0 if OUTPUTS[row["output"]][1] == "m" else 1.0
        row["mu_star_text"] = _format_index(scale * row["mu_star"], scale * row["mu_star_conf"],
                                            2 if scale == 100.0 else 1)
        row["unit"] = "cm" if scale == 100.0 else OUTPUTS[row["output"]][1]
    for row in sobol:
        row["S1_text"] = _format_index(row["S1"], row["S1_conf"])
        row["ST_text"] = _format_index(row["ST"], row["ST_conf"])
    atomic_write_text(out_dir / "morris.md", "# Morris screening (mu* per whole range, ± 95 % "
                      "bootstrap half-width)\n\n" + _markdown(morris, [
                          ("leg", "case"), ("strategy", "strategy"), ("output", "output"),
                          ("rank", "rank"), ("parameter", "parameter"),
                          ("mu*", "mu_star_text"), ("unit", "unit")]))
    atomic_write_text(out_dir / "sobol.md", "# Sobol' indices (± 95 % bootstrap half-width)\n\n"
                      + _markdown(sobol, [
                          ("leg", "case"), ("strategy", "strategy"), ("output", "output"),
                          ("rank", "rank"), ("parameter", "parameter"), ("S1", "S1_text"),
                          ("ST", "ST_text")]))
    _write_figure(out_dir, summary)
    atomic_write_json(out_dir / "summary.json", json_clean(summary))
    atomic_write_text(out_dir / "summary.md", summary_text(summary))


def _write_figure(out_dir: Path, summary: Mapping[str, Any]) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from drake_hopleg.results import save_figure

    sections = summary["sections"]
    fig, axes = plt.subplots(len(OUTPUTS), len(sections), squeeze=False,
                             figsize=(3.6 * len(sections), 2.6 * len(OUTPUTS)))
    for col, section in enumerate(sections):
        for row, (name, (label, _)) in enumerate(OUTPUTS.items()):
            ax = axes[row][col]
            entries = section["sobol"][name][::-1]  # largest total index on top
            y = np.arange(len(entries))
            ax.barh(y + 0.2, [e["ST"] for e in entries], height=0.4,
                    xerr=[e["ST_conf"] for e in entries], label="total ST", color="tab:red")
            ax.barh(y - 0.2, [e["S1"] for e in entries], height=0.4,
                    xerr=[e["S1_conf"] for e in entries], label="first-order S1",
                    color="tab:blue")
            ax.set_yticks(y, [e["parameter"] for e in entries], fontsize=7)
            ax.set_xlim(0.0, 1.1)
            ax.axvline(0.0, color="k", linewidth=0.5)
            if row == 0:
                ax.set_title(section["label"], fontsize=9)
            if col == 0:
                ax.set_ylabel(label, fontsize=8)
            if row == len(OUTPUTS) - 1:
                ax.set_xlabel("Sobol' index [-] (95 % CI)", fontsize=8)
    axes[0][0].legend(fontsize=7, loc="lower right")
    fig.suptitle("Sensitivity of the landing to the unknowns of the robot (Sobol' indices)",
                 fontsize=10)
    fig.tight_layout()
    save_figure(fig, out_dir, "sensitivity")
    plt.close(fig)


def _negligible(rows: Sequence[Mapping[str, Any]], share: float = 0.05) -> list[str]:
    top = max((r["mu_star"] for r in rows), default=0.0)
    return [r["parameter"] for r in rows if top > 0 and r["mu_star"] < share * top]


def summary_text(summary: Mapping[str, Any]) -> str:
    """The summary's Markdown: which unknowns matter most, and how much (computed sentences)."""
    lines = ["# Sensitivity of the landing to what we do not know about the robot", ""]
    rows = summary["uncertainty"]
    lines.append(f"{len(rows)} uncertain parameters ({summary['settings']['uncertainty']} "
                 "model of `robust/uncertainty.yaml`); the indices are those of the unit-cube "
                 "designs mapped through each parameter's inverse CDF.")
    lines += ["", "| parameter | distribution | range | unit | source |", "|---|---|---|---|---|"]
    for r in rows:
        span = f"{'nominal ' if r['relative'] else ''}{r['lo']:+g} .. {r['hi']:+g}" \
            if r["relative"] else f"{r['lo']:g} .. {r['hi']:g}"
        lines.append(f"| `{r['field']}` | {r['distribution']} | {span} | {r['unit']} | "
                     f"{r['source']} |")
    for section in summary["sections"]:
        lines += ["", f"## {section['label']}", ""]
        if section["reflex"] is not None:
            t1, t2, theta = section["reflex"]
            lines.append(f"Learned reflex on the nominal model: t1 = {t1 * 1e3:.0f} ms, "
                         f"t2 = {t2 * 1e3:.0f} ms, theta_r = {theta:.2f} rad, used above the "
                         f"nominal passive safe height {100 * section['switch_height']:.1f} cm.")
            lines.append("")
        for name, (label, unit) in OUTPUTS.items():
            sobol = section["sobol"][name]
            first, second = sobol[0], sobol[1] if len(sobol) > 1 else None
            total_s1 = sum(max(0.0, r["S1"]) for r in sobol)
            text = (f"- **{label}** (nominal {_nominal_text(section['nominal'][name], unit)}; "
                    f"over the sampled robots {section['spread'][name]}): ")
            if all(r["ST"] == 0.0 for r in sobol):
                text += "does not vary with any of the screened unknowns."
            else:
                text += (f"`{first['parameter']}` matters most (total index ST = "
                         f"{_format_index(first['ST'], first['ST_conf'])}, first-order S1 = "
                         f"{_format_index(first['S1'], first['S1_conf'])})")
                if second is not None:
                    text += (f", then `{second['parameter']}` (ST = "
                             f"{_format_index(second['ST'], second['ST_conf'])})")
                text += (f"; the first-order effects of the {len(sobol)} parameters kept "
                         f"explain {100 * min(total_s1, 1.0):.0f} % of its variance.")
            negligible = _negligible(section["morris"][name])
            if negligible:
                text += (f" Morris: {len(negligible)} of {len(section['morris'][name])} "
                         f"unknowns move it by less than 5 % of the largest effect "
                         f"({', '.join(f'`{p}`' for p in negligible)}).")
            lines.append(text)
        if section["safe_at_hi"]:
            lines.append(f"- {section['safe_at_hi']} safe-height searches were safe up to the "
                         f"top of the bracket, {100 * summary['settings']['height_hi']:.0f} cm "
                         "(counted as that height: a lower bound).")
        bad = sum(section["non_finite"].values())
        if bad or section["failed_drops"]:
            lines.append(f"- {section['failed_drops']} of the {section['trials']} drops from "
                         f"the nominal height failed; {bad} non-finite outputs were set to the "
                         "worst finite one.")
        lines.append(f"- {section['trials']} trials (Morris and Sobol'), "
                     + _computed_text(section['trials'], section['trials_computed'],
                                      section.get('trials_per_s'))
                     + f" ({section['drops']:.0f} drops).")
    total = sum(section["trials"] for section in summary["sections"])
    lines += ["", "Total: " + _computed_text(total, summary["trials_computed"],
                                             summary.get("trials_per_s"))
              + f" over the designs, {summary['elapsed_s']:.0f} s wall time (workers: "
              f"{summary['workers']}, scheduler: {summary['scheduler']})."]
    return "\n".join(lines) + "\n"


def _computed_text(trials: int, computed: int, rate: float | None) -> str:
    """What a (resumed) run computed now and what it loaded from before: "12 computed in this
    run (3.10 trials/s), 36 loaded from an earlier run", never "at nan trials/s"."""
    loaded = trials - computed
    if not computed:
        return f"all {trials} loaded from an earlier run (none computed in this run)"
    now = f"{computed} computed in this run"
    if rate is not None and math.isfinite(rate):
        now += f" ({rate:.2f} trials/s)"
    return now + (f", {loaded} loaded from an earlier run" if loaded else "")
