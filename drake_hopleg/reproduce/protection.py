"""What protects the leg, and the drive it takes: the ablation's part of the answer.

Read from the stages' files by `drake_hopleg.reproduce.summary.collect_headline`
(`protection_headline`) and written into its answer (`ablation_sentence`, the first sentence)
and its headline lines (`ablation_lines`, `plateau_text`):

- ablation/ablation.json: tau*, N Kt i, i, safe and the highest safe drop of each means of
  protection (passive shorted/open, position, impedance, + reflexes) per leg and drive;
- drive_size/drive_size.json: the highest safe drop vs the current limit and the gearbox rating;
- reflex_map/reflex_map.json: the plateau of the clamped reflex (theta_r and onset ranges).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from drake_hopleg.reproduce.sentences import number, read_json_or_none
from drake_hopleg.trial.safety import ANSWER_DRIVE, PAPER_DRIVE

CASES = ("compliant", "rigid")
PASSIVE_DRIVE = "passive (no drive)"  # the ablation's drive of the passive rows


# The ablation's rows the answer names, in the order of the means added (passive first).
ABLATION_MEANS = (("shorted", "series compliance alone (motor shorted)"),
                  ("impedance", "impedance alone (the paper's gains, no reflex)"),
                  ("learned", "a learned timed retraction reflex"),
                  ("detected", "a contact-triggered retraction reflex"))


def _ablation_file(out: Path) -> dict[str, Any]:
    data = read_json_or_none(out / "ablation" / "ablation.json")
    if not data or not data.get("rows"):
        return {}
    keep = ("tau_star", "motor_torque_at_link", "current", "safe", "holds", "safe_height",
            "safe_at_hi")
    rows = [{"case": r["case"], "variant": r["variant"], "drive": r["drive"],
             **{k: r.get(k) for k in keep}} for r in data["rows"]]
    return dict(ablation=dict(rows=rows, quick=bool(data.get("quick")),
                              drop_height=data.get("drop_height"),
                              paper_drive=data.get("paper_drive", PAPER_DRIVE.name),
                              answer_drive=data.get("answer_drive", ANSWER_DRIVE.name)))


def _drive_size_file(out: Path) -> dict[str, Any]:
    data = read_json_or_none(out / "drive_size" / "drive_size.json")
    if not data:
        return {}
    return dict(drive_size={k: data.get(k) for k in ("current_curve", "torque_curve",
                                                     "current_limit", "link_torque_limit",
                                                     "momentary_rating", "current_enough",
                                                     "quick")})


def _reflex_map_file(out: Path) -> dict[str, Any]:
    data = read_json_or_none(out / "reflex_map" / "reflex_map.json")
    if not data or not data.get("plateaus"):
        return {}
    return dict(reflex_plateaus=data["plateaus"])


def protection_headline(out: Path) -> dict[str, Any]:
    """The ablation's, the drive size's and the reflex map's headline entries ({} for a
    stage without results)."""
    out = Path(out)
    return {**_ablation_file(out), **_drive_size_file(out), **_reflex_map_file(out)}


def _ablation_row(h: Mapping[str, Any], case: str, variant: str,
                  drive: str | None = None) -> Mapping[str, Any] | None:
    """The ablation's row of a leg and means (on `drive`; the passive rows have none)."""
    for row in (h.get("ablation") or {}).get("rows", []):
        if row["case"] == case and row["variant"] == variant and (
                drive is None or row["drive"] == drive or row["drive"] == PASSIVE_DRIVE):
            return row
    return None


def _cm(height: Any, at_hi: Any = False) -> str:
    if height is None or not math.isfinite(number(height)):
        return "none"
    return f"{100 * float(height):.1f} cm" + (" or more" if at_hi else "")


def _verdict(row: Mapping[str, Any]) -> str:
    return (f"{row['tau_star']:.0f} N m, {'safe' if row['safe'] else 'unsafe'} at "
            f"20 cm, safe up to {_cm(row['safe_height'], row.get('safe_at_hi'))}")


def protecting_means(h: Mapping[str, Any], case: str = "compliant") -> str | None:
    """The first means of `ABLATION_MEANS` (passive first) whose 20 cm drop of `case` is safe
    on the answer's drive (None: none is)."""
    for variant, _ in ABLATION_MEANS:
        row = _ablation_row(h, case, variant, ANSWER_DRIVE.name)
        if row is not None and row["safe"]:
            return variant
    return None


def ablation_sentence(h: Mapping[str, Any]) -> str:
    """The answer's first sentence: what protects the leg, by how much (the ablation's rows of
    the compliant leg on the answer's drive; the rule: the first means, passive first, whose
    20 cm drop is safe, and whether the paper's drive would do)."""
    named = protecting_means(h)
    names = dict(ABLATION_MEANS)
    paper = None if named is None else _ablation_row(h, "compliant", named, PAPER_DRIVE.name)
    if named is None:
        lead = "**No means tested protects the leg at 20 cm.**"
    elif named == "shorted":
        lead = "**Series compliance alone protects the compliant leg.**"
    else:
        drive = ("through a current-limited drive" if paper is not None and not paper["safe"]
                 else "on either drive")
        lead = (f"**What protects the compliant leg is {names[named]} "
                f"{drive}.**")
    parts = []
    for variant, name in ABLATION_MEANS:
        row = _ablation_row(h, "compliant", variant, ANSWER_DRIVE.name)
        if row is not None:
            parts.append(f"{name}: {_verdict(row)}")
    text = (f"{lead} Peak link torque tau* at the 20 cm drop against the gearbox's limit, "
            f"and the highest safe drop (the paper's springs and gains; {ANSWER_DRIVE.name} "
            f"drive for the active rows): "
            + "; ".join(parts) + ".")
    if paper is not None and not paper["safe"]:
        text += (f" The same reflex on the paper's voltage-limited drive: tau* "
                 f"{paper['tau_star']:.0f} N m but {paper['current']:.0f} A (N Kt i "
                 f"{paper['motor_torque_at_link']:.0f} N m at the link): the motor is not "
                 f"protected.")
    rigid = [r for r in (h.get("ablation") or {}).get("rows", []) if r["case"] == "rigid"]
    if rigid:
        best = min(rigid, key=lambda r: r["tau_star"])
        text += (f" The rigid leg is protected by none ({sum(r['safe'] for r in rigid)} of "
                 f"{len(rigid)} rows safe; its least tau* {best['tau_star']:.0f} N m).")
    return text


def plateau_text(h: Mapping[str, Any], case: str, trigger: str = "time") -> str:
    """"; the plateau spans ..." from the reflex map (format 2), "" without it."""
    for p in h.get("reflex_plateaus") or []:
        if p.get("case") == case and p.get("trigger", "time") == trigger:
            lo, hi = f"{1e3 * p['onset_lo']:+.0f}", f"{1e3 * p['onset_hi']:+.0f}"
            onsets = f"onset {lo} ms" if lo == hi else f"onsets {lo} to {hi} ms"
            return (f"; the plateau (tau* within {100 * p['tolerance']:g} % of the optimum) "
                    f"spans theta_r {p['theta_lo']:.2f}-{p['theta_hi']:.2f} rad at {onsets} "
                    + ("from the predicted impact" if trigger == "time"
                       else "after the detected contact"))
    return ""


def ablation_lines(h: Mapping[str, Any]) -> list[str]:
    """The ablation's and the drive size's headline lines (format 2; [] without them)."""
    lines = []
    ablation = h.get("ablation") or {}
    names = {"shorted": "motor shorted", "open": "motor open", "position": "stiff position",
             "impedance": "impedance", "learned": "+ learned reflex",
             "detected": "+ contact-triggered reflex"}
    for case in CASES:
        rows = [r for r in ablation.get("rows", []) if r["case"] == case
                and r["drive"] in (ANSWER_DRIVE.name, PASSIVE_DRIVE)]
        if rows:
            lines.append(
                f"- **ablation, {case} leg** (the paper's spring and gains; 20 cm: tau\\*, "
                f"safe; highest safe drop; {ANSWER_DRIVE.name} drive for the active rows): "
                + "; ".join(f"{names.get(r['variant'], r['variant'])} {r['tau_star']:.0f} N m"
                            f" {'safe' if r['safe'] else 'unsafe'}"
                            f"{'' if r.get('holds', True) else ' (collapses)'}, "
                            f"{_cm(r['safe_height'], r.get('safe_at_hi'))}" for r in rows) + ".")
    size = h.get("drive_size") or {}
    for key, what, unit in (("current_curve", "the drive's current limit", "A"),
                            ("torque_curve", "the link-torque limit", "N m")):
        curve = size.get(key) or []
        for case in CASES:
            points = [p for p in curve if p["case"] == case]
            if points:
                enough = (size.get("current_enough") or {}).get(case)
                note = "" if key != "current_curve" or enough is None else \
                    f" (no higher above {enough:g} A: the link torque binds)"
                safe = [p["limit"] for p in points if p.get("safe_at_20cm")]
                if key == "torque_curve" and safe:
                    note = f" (safe at 20 cm from {min(safe):g} N m)"
                lines.append(
                    f"- **highest safe drop vs {what}, {case}** (learned reflex): "
                    + ", ".join(f"{p['limit']:g} {unit}: "
                                f"{_cm(p['safe_height'], p.get('safe_at_hi'))}"
                                for p in points) + note + ".")
    rating = size.get("momentary_rating")
    if rating:
        lines.append(f"- **gearbox rating**: the model uses the repeated-peak rating "
                     f"{size.get('link_torque_limit', 123):g} N m; {rating}")
    return lines
