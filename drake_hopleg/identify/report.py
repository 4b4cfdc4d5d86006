"""The files of an identification: ``identified.yaml`` (a scenario overlay for ``--config``),
``identification.json`` (strict JSON, keyed by dotted field names), ``channels.npz`` (the
recorded and simulated channels, for redrawing), the overlay and residual figures and
``report.md``.  Every file is written atomically (`drake_hopleg.results`); the caller holds
the output folder's lock.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from drake_hopleg.identify.pipeline import Identification
from drake_hopleg.identify.predict import height_text
from drake_hopleg.identify.recordings import CHANNELS
from drake_hopleg.results import (
    atomic_save_npz,
    atomic_write_json,
    atomic_write_text,
    json_clean,
    save_figure,
    yaml_float,
)
from drake_hopleg.scenario import parameter_table

__all__ = ["OUTPUT_FILES", "overlay_text", "plot_overlays", "plot_residuals", "write_outputs"]

OUTPUT_FILES = ("identified.yaml", "identification.json", "channels.npz", "report.md")
UNITS = {"z": "m", "q_hip": "rad", "q_knee": "rad", "theta_m": "rad", "current": "A",
         "voltage": "V", "torque_sensor": "N m", "grf_n": "N", "grf_t": "N"}


def _unit(name: str) -> str:
    for row in parameter_table():
        if row["name"] == name:
            return row["unit"]
    return ""


def overlay_text(record: Mapping[str, Any]) -> str:
    """``identified.yaml``: the fitted fields as a scenario overlay (``--config``), each with
    its unit, nominal value and 95 % interval in a comment."""
    lines = [f"# Identified by `hopleg identify` from {record['data_dir']} "
             f"({len(record['residuals']['identified'])} recorded drops, case "
             f"{record['case']}, {record['drive']} drive).",
             f"# Use: hopleg drop --case {record['case']} --config identified.yaml ...",
             "# Each value: estimate  # unit, nominal, 95 % interval (Gauss-Newton)."]
    groups: dict[str, list[str]] = {}
    for name in record["fields"]:
        p = record["parameters"][name]
        group, attribute = name.split(".")
        low, high = p["interval_95"]
        groups.setdefault(group, []).append(
            f"  {attribute}: {yaml_float(p['estimate'])}  # {_unit(name)}, nominal "
            f"{p['nominal']:.4g}, 95 % [{low:.4g}, {high:.4g}]")
    for group, entries in groups.items():
        lines.append(f"{group}:")
        lines += entries
    return "\n".join(lines) + "\n"


def _channels_arrays(ident: Identification) -> dict[str, np.ndarray]:
    arrays = {}
    for k, recording in enumerate(ident.recordings.recordings):
        arrays[f"{recording.name}/t"] = recording.time
        for column in CHANNELS:
            arrays[f"{recording.name}/recorded/{column}"] = recording.columns[column]
            for label, sims in (("nominal", ident.nominal_sims),
                                ("identified", ident.identified_sims)):
                if sims[k] is not None:
                    arrays[f"{recording.name}/{label}/{column}"] = sims[k][column]
    return arrays


def plot_overlays(arrays: Mapping[str, np.ndarray], names: list[str], out: Path,
                  *, stem: str = "overlay", channels: tuple[str, ...] = tuple(CHANNELS),
                  dpi: int = 110) -> list[Path]:
    """One figure per recording: every channel recorded (black), simulated with the nominal
    (grey, dashed) and the identified parameters (red)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    written = []
    for name in names:
        t = arrays[f"{name}/t"]
        fig, axes = plt.subplots(len(channels), 1, figsize=(7.5, 1.45 * len(channels)),
                                 sharex=True)
        axes = np.atleast_1d(axes)
        for ax, column in zip(axes, channels, strict=True):
            ax.plot(t, arrays[f"{name}/recorded/{column}"], color="black", lw=0.9,
                    label="recorded")
            for label, style in (("nominal", dict(color="0.55", ls="--", lw=0.9)),
                                 ("identified", dict(color="tab:red", lw=0.9))):
                key = f"{name}/{label}/{column}"
                if key in arrays:
                    ax.plot(t, arrays[key], label=label, **style)
            ax.set_ylabel(f"{column}\n[{UNITS[column]}]", fontsize=8)
            ax.tick_params(labelsize=7)
        axes[0].legend(fontsize=7, ncol=3, loc="upper right")
        axes[0].set_title(f"{name}: recorded vs simulated (nominal, identified)", fontsize=9)
        axes[-1].set_xlabel("time since release [s]")
        fig.tight_layout()
        written += save_figure(fig, out, f"{stem}_{name}", dpi=dpi, formats=("png",))
        plt.close(fig)
    return written


def plot_residuals(arrays: Mapping[str, np.ndarray], names: list[str], out: Path,
                   sigma: Mapping[str, float], channels: tuple[str, ...]) -> list[Path]:
    """Identified residuals in units of each channel's noise, per recording and channel."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(len(channels), 1, figsize=(7.5, 1.3 * len(channels)), sharex=True)
    axes = np.atleast_1d(axes)
    for ax, column in zip(axes, channels, strict=True):
        for name in names:
            key = f"{name}/identified/{column}"
            if key in arrays:
                ax.plot(arrays[f"{name}/t"], (arrays[key] - arrays[f"{name}/recorded/{column}"])
                        / sigma[column], lw=0.7, label=name)
        ax.axhspan(-2, 2, color="0.85", zorder=0)
        ax.set_ylabel(f"{column}\n[sigma]", fontsize=8)
        ax.tick_params(labelsize=7)
    axes[0].legend(fontsize=7, ncol=len(names), loc="upper right")
    axes[0].set_title("identified - recorded, in units of the stated noise (band: +-2)",
                      fontsize=9)
    axes[-1].set_xlabel("time since release [s]")
    fig.tight_layout()
    paths = save_figure(fig, out, "residuals", dpi=110, formats=("png",))
    plt.close(fig)
    return paths


def _fmt(value: Any, digits: int = 3) -> str:
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return "-"
    return f"{value:.{digits}g}"


def _parameter_table(record: Mapping[str, Any]) -> list[str]:
    lines = ["| parameter | unit | nominal | identified | 95 % interval | change |",
             "|---|---|---|---|---|---|"]
    for name in record["fields"]:
        p = record["parameters"][name]
        low, high = p["interval_95"]
        lines.append(f"| `{name}` | {_unit(name)} | {p['nominal']:.4g} | {p['estimate']:.4g} "
                     f"| [{low:.4g}, {high:.4g}] | {100 * p['change']:+.1f} % |")
    return lines


def _residual_table(record: Mapping[str, Any]) -> list[str]:
    channels = list(record["channels"]) + ["voltage"]
    lines = ["| recording | " + " | ".join(channels) + " | tau* rec. | tau* sim. | error |",
             "|---|" + "---|" * (len(channels) + 3)]
    for name, row in record["residuals"]["identified"].items():
        nominal = record["residuals"]["nominal"][name]
        cells = []
        for column in channels:
            ident, nom = row.get(column), nominal.get(column)
            if column == "voltage":
                cells.append(f"{_fmt(nom and nom['rms'])} → {_fmt(ident and ident['rms'])} V")
            else:
                cells.append(f"{_fmt(nom and nom['rms_over_sigma'])} → "
                             f"{_fmt(ident and ident['rms_over_sigma'])}")
        tau = row["tau_star"]
        error = tau["relative_error"]
        cells += [f"{tau['recorded']:.1f}", _fmt(tau["simulated"], 4),
                  "-" if error is None else f"{100 * error:+.2f} %"]
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    return lines


def _correlation_table(record: Mapping[str, Any]) -> list[str]:
    fields = list(record["fields"])
    short = [f.split(".")[0][0] + "." + f.split(".")[1] for f in fields]
    lines = ["| | " + " | ".join(short) + " |", "|---|" + "---|" * len(fields)]
    for a, label in zip(fields, short, strict=True):
        lines.append(f"| {label} | " + " | ".join(
            f"{record['correlation'][a][b]:+.2f}" for b in fields) + " |")
    return lines


def structure_sentences(record: Mapping[str, Any]) -> list[str]:
    """What the residuals above the noise say (one sentence per channel)."""
    where = {"flight": "in flight before the impact", "contact": "while the foot is on the plate",
             "after": "in the air after the first contact (the bounce)"}
    lines = []
    for item in record["model_structure"]:
        phases = ", ".join(f"{p} {_fmt(v)}" for p, v in item["rms_over_sigma_by_phase"].items())
        lines.append(f"`{item['channel']}` stays at {item['rms_over_sigma']:.1f} x its noise "
                     f"({item['worst_recording']}); largest {where[item['phase']]} "
                     f"(RMS/sigma by phase: {phases}).")
    return lines


def _sides(row: Mapping[str, Any], names: list[str]) -> str:
    per = row["recordings"]
    return ", ".join(f"{n} (x{math.exp(max(-5.0, min(5.0, per[n]['step_log']))):.2g}, "
                     f"{100 * per[n]['cost_share']:.0f} % of its cost)" for n in names)


def disagreement_sentences(record: Mapping[str, Any]) -> list[str]:
    """One sentence per parameter the recordings pull in opposite directions."""
    return [f"`{row['field']}`: {_sides(row, row['up'])} ask for it higher, "
            f"{_sides(row, row['down'])} lower: no constant value serves every recording "
            "(the Gauss-Newton step of each recording alone, from the estimate)."
            for row in record.get("disagreements", []) if row["conflict"]]


def prediction_lines(record: Mapping[str, Any]) -> list[str]:
    p = record.get("prediction")
    if not p:
        return ["(no prediction: run without --no-predict)"]
    lines = ["| model | no reflex | learned reflex |", "|---|---|---|"]
    for name in ("nominal", "identified"):
        lines.append(f"| {name} | {height_text(p[name]['none'].get('safe_height'))} | "
                     f"{height_text(p[name]['learned'].get('safe_height'))} |")
    samples = p.get("samples", {})
    if samples.get("n"):
        cells = [f"{height_text(samples[s]['median'])} ({height_text(samples[s]['safe_95'])}; "
                 f"{height_text(samples[s]['min'])} to {height_text(samples[s]['max'])})"
                 for s in ("none", "learned")]
        lines.append(f"| identified, {samples['n']} draws of the covariance: median "
                     f"(95 %-safe; range) | {cells[0]} | {cells[1]} |")
    lines += ["", f"Drive: {p['drive']}; bracket [{p['settings']['lo']}, "
                  f"{p['settings']['hi']}] m, tolerance {p['settings']['tol']} m."]
    if samples.get("n") and all(samples[s]["max"] - samples[s]["min"] <= p["settings"]["tol"]
                                for s in ("none", "learned")):
        lines.append("The parameters' intervals move the safe heights by less than the "
                     "search's tolerance.")
    return lines


def summary_lines(record: Mapping[str, Any]) -> list[str]:
    """A few sentences for the reproduce report: what changed, how well it fits, what it
    changes in the answer."""
    changed = [f"{name} {p['nominal']:.3g} -> {p['estimate']:.3g} ({100 * p['change']:+.0f} %)"
               for name, p in record["parameters"].items()
               if not p["interval_95"][0] <= p["nominal"] <= p["interval_95"][1]]
    lines = [f"Identified from {len(record['residuals']['identified'])} recorded drops: "
             + (", ".join(changed) if changed else "no parameter differs from its nominal "
                                                   "value beyond its 95 % interval") + "."]
    errors = [row["tau_star"]["relative_error"] for row in record["residuals"]["identified"]
              .values() if row["tau_star"]["relative_error"] is not None]
    if errors:
        worst = max(errors, key=abs)
        nominal = max(abs(r["tau_star"]["relative_error"] or 0.0)
                      for r in record["residuals"]["nominal"].values())
        lines.append(f"The identified model's tau* is within {100 * abs(worst):.2f} % of every "
                     f"recording's (nominal model: within {100 * nominal:.1f} %).")
    fit = record["fit"]
    lines.append(f"Weighted cost {fit['cost_nominal']:.3g} -> {fit['cost']:.3g} "
                 f"(chi^2/dof {fit['chi2_per_dof']:.3g} against the stated noise); "
                 + (" ".join(structure_sentences(record)[:2]) or "every channel at its noise."))
    p = record.get("prediction")
    if p:
        lines.append(
            "Highest safe drop (current-limited drive): nominal model "
            f"{height_text(p['nominal']['none'].get('safe_height'))} without a reflex, "
            f"{height_text(p['nominal']['learned'].get('safe_height'))} with its learned "
            "reflex; identified leg "
            f"{height_text(p['identified']['none'].get('safe_height'))} and "
            f"{height_text(p['identified']['learned'].get('safe_height'))}"
            + (f" (95 %-safe over {p['samples']['n']} draws of the covariance: "
               f"{height_text(p['samples']['none']['safe_95'])} and "
               f"{height_text(p['samples']['learned']['safe_95'])})"
               if p.get("samples", {}).get("n") else "") + ".")
    return lines


def report_text(record: Mapping[str, Any], figures: Mapping[str, list[str]]) -> str:
    fit = record["fit"]
    lines = [
        "# Identification from recorded drop tests", "",
        f"Data: `{record['data_dir']}`, case `{record['case']}`, {record['drive']} drive; "
        f"fitted channels {', '.join(record['channels'])} (weights 1/sigma^2 with sigma^2 = "
        "noise^2 + q^2/12).", "",
        *record.get("summary", []), "",
        "## Parameters: nominal → identified ± interval", "",
        *_parameter_table(record), "",
        f"Fit: weighted cost {fit['cost_nominal']:.4g} → {fit['cost']:.4g} over "
        f"{fit['samples']} samples (chi^2/dof {fit['chi2_per_dof']:.3g}; the intervals are "
        f"scaled by {fit['covariance_scale']:.3g}), {fit['nfev']} residual and "
        f"{fit['njev']} Jacobian evaluations, {fit['simulations']} simulated drops, "
        f"{fit['identification_seconds']:.0f} s (fit {fit['fit_seconds']:.0f} s); "
        f"{fit['message']}", "",
        "## Identifiability", "",
        *_correlation_table(record), "",
        *([f"- {line}" for line in record["poorly_informed"]] or [
            "- Every direction of the parameters is pinned by the data (no singular value "
            "below 1e-3 of the largest, no combination worse than 30 %)."]), ""]
    if record["profile_check"]:
        lines += ["Profile check of the intervals (simulated cost rise at the interval's ends "
                  "along the profile path / the quadratic model's; 1 = the Gauss-Newton "
                  "interval holds, < 1 = too narrow):", "",
                  "| parameter | low end | high end |", "|---|---|---|"]
        lines += [f"| `{r['field']}` | {r['ratio_low']:.2f} | {r['ratio_high']:.2f} |"
                  for r in record["profile_check"]]
        lines.append("")
        ratios = [v for r in record["profile_check"] for v in (r["ratio_low"], r["ratio_high"])]
        if min(ratios) < 0.0:
            lines += ["The cost falls along some of these paths: at the scale of the intervals "
                      "it is not the quadratic bowl the Gauss-Newton covariance assumes (a "
                      "rough or many-valleyed cost, or a fit short of its minimum), so the "
                      "intervals are not the data's; with a structural misfit (chi^2/dof far "
                      "above 1) they understate the uncertainty.", ""]
        elif max(abs(v - 1.0) for v in ratios) > 0.5:
            lines += ["The simulated cost departs from the quadratic model by more than half at "
                      "some ends: the intervals there are a linearization, not the profile.", ""]
    lines += ["## Residuals (RMS / sigma, nominal → identified; voltage in V)", "",
              *_residual_table(record), "",
              *[f"- {s}" for s in structure_sentences(record)], "",
              *[f"- {s}" for s in disagreement_sentences(record)], "",
              *[f"- {note}" for note in record.get("notes", [])], "",
              "![residuals](residuals.png)", "",
              "## Prediction: the highest safe drop", "", *prediction_lines(record), "",
              "## Overlays", ""]
    lines += [f"![{Path(f).stem}]({Path(f).name})" for f in figures.get("overlays", [])]
    return "\n".join(lines) + "\n"


def write_outputs(ident: Identification, out: str | Path, *, notes: list[str] = ()) -> dict:
    """Writes every file of the identification into `out`: the raw data first (the overlay
    YAML, the JSON record, the channels), then the figures and the report (`redraw`); returns
    the JSON record written."""
    out = Path(out)
    record = json_clean(dict(ident.record, notes=list(notes)))
    record["summary"] = summary_lines(record)
    atomic_write_text(out / "identified.yaml", overlay_text(record))
    atomic_write_json(out / "identification.json", record)
    sigma = {c: ident.recordings.sigma(c) for c in record["channels"]}
    atomic_save_npz(out / "channels.npz", **_channels_arrays(ident),
                    **{f"sigma/{c}": np.array(v) for c, v in sigma.items()})
    redraw(out)
    return record


def redraw(out: str | Path) -> None:
    """The figures and report.md of `out` from its identification.json and channels.npz."""
    import json

    out = Path(out)
    record = json.loads((out / "identification.json").read_text(encoding="utf-8"))
    with np.load(out / "channels.npz") as data:
        arrays = {k: data[k] for k in data.files}
    names = list(record["residuals"]["identified"])
    overlays = plot_overlays(arrays, names, out)
    sigma = {c: float(arrays[f"sigma/{c}"]) for c in record["channels"]}
    plot_residuals(arrays, names, out, sigma, tuple(record["channels"]))
    atomic_write_text(out / "report.md", report_text(record, {
        "overlays": [str(p) for p in overlays]}))
