"""The answer first: the report's opening summary, each section's interpretation, the README block.

Everything here is computed from the stages' result files (never typed in), with the thresholds
stated in the text:

    headline = collect_headline(out)          # {name: number or text}, JSON-able
    summary_markdown(headline)                # the report's "Answer" section
    section_notes(stage_name, out)            # 2-3 sentences under a stage's figure
    readme_block(headline)                    # the README's results block (a test keeps it)

`collect_headline` reads claims/evidence.json and claims.json (tau* over seeds, the verdict
counts), envelope/envelope.csv and layers.csv (the highest safe drops), drive/drive.json (the
drive margins and the drive-protecting search) and fig7/fig7_runs.json (RLPF vs the baselines).
A missing stage leaves its numbers out (None) and says so.
"""

from __future__ import annotations

import csv
import math
import statistics
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from drake_hopleg.claims.stats import PRACTICAL_REDUCTION, Spread
from drake_hopleg.envelope.summary import produced_by
from drake_hopleg.reproduce.protection import (
    ablation_lines,
    ablation_sentence,
    plateau_text,
    protection_headline,
)
from drake_hopleg.reproduce.sentences import (  # CANNOT_SAY: kept importable from here
    CANNOT_SAY,  # noqa: F401
    cannot_say,
    delay_notes,
    foot_sentence,
    from_to,
    prediction_sentence,
)
from drake_hopleg.reproduce.sentences import number as _float
from drake_hopleg.reproduce.sentences import read_json_or_none as _read_json
from drake_hopleg.trial.safety import (
    ANSWER_DRIVE,
    DRIVE_RULE_TEXT,
    MOTOR_LIMIT_ALLOWANCE,
    PAPER_DRIVE,
)

QUESTION = "Can active impedance protect robots from landing impact?"
HEADLINE_FILE = "summary.json"  # written by `hopleg reproduce` beside report.md
README_BEGIN = "<!-- results:begin (written by hopleg reproduce --publish; a test checks it) -->"
README_END = "<!-- results:end -->"
# RLPF counts as better than a baseline when its median best reward over seeds exceeds the
# baseline's by more than this [-] (0.005 in reward is about 5 N m of tau* near 150 N m).
OPTIMIZER_MARGIN = 0.005
CASES = ("compliant", "rigid")
# The headline's format: 2 = with the ablation's answer; a format-1 headline (written before
# the ablation existed, e.g. a committed docs/results/summary.json) renders as it did then.
HEADLINE_FORMAT = 2


def _read_csv(path: Path) -> list[dict[str, str]]:
    try:
        with open(path, newline="", encoding="utf-8") as handle:
            return list(csv.DictReader(handle))
    except OSError:
        return []


def _spread(values: list[float]) -> dict[str, float] | None:
    spread = Spread.of(values)
    return None if spread.n == 0 else spread.as_dict()


def _claims(out: Path) -> dict[str, Any]:
    evidence = _read_json(out / "claims" / "evidence.json")
    rows = _read_json(out / "claims" / "claims.json")
    if not evidence or not rows:
        return {}
    result: dict[str, Any] = dict(claims_drive=evidence.get("drive"),
                                  quick=bool(evidence.get("quick", False)),
                                  drop_height=None, seeds=len(evidence.get("seeds", [])))
    for case, entry in evidence["cases"].items():
        result["drop_height"] = entry.get("drop_height")
        result[f"{case}_no_reflex"] = entry["no_reflex"]["peak_link_torque"]
        for kind in ("best", "detected"):
            taus = [r["tau_star"] for r in entry["seeds"] if r["kind"] == kind
                    and not r["failed"]]
            result[f"{case}_{kind}"] = _spread(taus)
    counts: dict[str, dict[str, int]] = {}
    for row in rows:
        counts.setdefault(row["kind"], {}).setdefault(row["verdict"], 0)
        counts[row["kind"]][row["verdict"]] += 1
    result["verdicts"] = counts
    # The verdicts that flip within +/- 50 % of their threshold, with the verdict at it.
    result["marginal"] = {row["claim_id"]: row.get("qualifier", "") for row in rows
                          if row["verdict"] == "MARGINAL"}
    return result


def _envelope_row(row: Mapping[str, str]) -> dict[str, Any]:
    """An envelope.csv row with its numbers as floats (None when empty)."""
    return {k: (None if v == "" else _float(v) if k.endswith(("_m", "_s", "_rad")) else v)
            for k, v in row.items()}


def _envelope(out: Path) -> dict[str, Any]:
    rows = _read_csv(out / "envelope" / "envelope.csv")
    if not rows:
        return {}
    best: dict[str, dict[str, Any]] = {}
    for row in rows:
        if row.get("stable", "").lower() == "false":  # limit-cycling gains: left out
            continue
        height = _float(row.get("safe_height_m"))
        strategy = row.get("strategy", "")
        if math.isfinite(height) and height > best.get(strategy, {}).get("height", -1.0):
            best[strategy] = dict(height=height, kh=_float(row["kh"]),
                                  impedance=f"{_float(row['kp']):g}:{_float(row['kd']):g}")
            if strategy == "learned":  # which reflex produced it: the learner's or a seed
                best[strategy].update(
                    source=row.get("source", ""), source_candidate=row.get("source_candidate",
                                                                           ""),
                    learned_height=_float(row.get("learned_safe_height_m")),
                    produced_by=produced_by(_envelope_row(row)))
    passive = [_float(r.get("passive_only_m")) for r in _read_csv(out / "envelope" /
                                                                  "layers.csv")]
    passive = [p for p in passive if math.isfinite(p)]
    if passive:
        best["passive"] = dict(height=max(passive), kh=math.nan, impedance="passive")
    boundaries = (_read_json(out / "envelope" / "settling_boundary.json") or {}).get(
        "boundaries", [])
    return dict(envelope=best, settling_boundaries=[
        dict(impedance=f"{b['kp']:g}:{b['kd']:g}", unsettled_kh=b["unsettled_kh"],
             settled_kh=b["settled_kh"]) for b in boundaries])


def _drive(out: Path) -> dict[str, Any]:
    drive = _read_json(out / "drive" / "drive.json")
    if not drive:
        return {}
    result: dict[str, Any] = dict(drive_feasible=drive.get("feasible", {}))
    for row in drive.get("landings", []):
        if row["reflex"].startswith("claims reflex") and row["drive"] == ANSWER_DRIVE.name:
            result[f"{row['case']}_answer_margins"] = dict(
                link=row["margin_link"], motor=row["margin_motor"],
                current=row["margin_current"], safe=row["safe"])
        if row["reflex"].startswith("Fig. 7") and row["drive"] != ANSWER_DRIVE.name:
            result[f"{row['case']}_paper_drive_margins"] = dict(
                link=row["margin_link"], motor=row["margin_motor"],
                current=row["margin_current"], safe=row["safe"], phase=row["peak_phase"])
    seeds = drive.get("seed_rows", [])
    for case in CASES:
        mine = [r for r in seeds if r["case"] == case and r["drive"] == ANSWER_DRIVE.name]
        if mine:
            result[f"{case}_answer_safe_seeds"] = [sum(bool(r["safe"]) for r in mine),
                                                   len(mine)]
    return result


def _fig7(out: Path) -> dict[str, Any]:
    runs = _read_json(out / "fig7" / "fig7_runs.json")
    if not runs:
        return {}
    best: dict[str, list[float]] = {}
    for run in runs.get("runs", []):
        if run["part"] == "comparison":
            best.setdefault(run["optimizer"], []).append(run["best"]["reward"])
    medians = {name: statistics.median(values) for name, values in best.items()}
    return dict(optimizers=medians, optimizer_seeds=max((len(v) for v in best.values()),
                                                        default=0))


def collect_headline(out: Path) -> dict[str, Any]:
    """The headline numbers of the run in `out` (module doc); JSON-able."""
    headline: dict[str, Any] = dict(question=QUESTION, answer_drive=ANSWER_DRIVE.name,
                                    drive_rule=DRIVE_RULE_TEXT, headline_format=HEADLINE_FORMAT)
    for part in (_claims, _envelope, _drive, _fig7, protection_headline):
        headline.update(part(Path(out)))
    return headline


# An interval of tau* over seeds narrower than this [N m] is no interval: the seeds reached the
# same plateau of the clamped reflex (the reflex map's section).
PLATEAU_WIDTH = 0.5


def _tau(spread: Mapping[str, float] | None, *, plateau: str | None = None) -> str:
    """tau* over seeds: ``median [lo, hi] (n = N)``.  With `plateau` (format 2; the extent of
    the plateau, "" when unknown) an interval narrower than PLATEAU_WIDTH says what it means
    instead of printing [103, 103]."""
    if not spread:
        return "n/a"
    if spread["n"] == 1:
        return f"{spread['median']:.0f} N m"
    if plateau is not None and spread["hi"] - spread["lo"] < PLATEAU_WIDTH:
        return (f"{spread['median']:.0f} N m: all {spread['n']} seeds reach the same plateau "
                f"(interval {spread['hi'] - spread['lo']:.2f} N m wide){plateau}")
    return (f"{spread['median']:.0f} N m [{spread['lo']:.0f}, {spread['hi']:.0f}] "
            f"(n = {spread['n']})")


def _pct(x: float) -> str:
    text = f"{100 * x:+.1f} %"
    return "0.0 %" if text in ("+0.0 %", "-0.0 %") else text


def _height(entry: Mapping[str, Any] | None) -> str:
    if not entry:
        return "n/a"
    where = "" if not math.isfinite(_float(entry.get("kh"))) else \
        f" (Kh {entry['kh']:g}, Kp:Kd {entry['impedance']}" + (
            f"; {entry['produced_by']}" if entry.get("produced_by") else "") + ")"
    return f"{100 * entry['height']:.1f} cm{where}"


def headline_lines(h: Mapping[str, Any]) -> list[str]:
    """The 5-8 headline numbers as Markdown bullet lines."""
    lines = []
    current = h.get("headline_format", 1) >= HEADLINE_FORMAT

    def tau(case: str, kind: str) -> str:
        trigger = "time" if kind == "best" else "contact"
        plateau = plateau_text(h, case, trigger) if current else None
        return _tau(h.get(f"{case}_{kind}"), plateau=plateau)

    if current:
        lines += ablation_lines(h)
    if "compliant_no_reflex" in h:
        lines.append(
            f"- **tau\\* without reflex** ({100 * (h.get('drop_height') or 0):.0f} cm drop): "
            f"compliant {h['compliant_no_reflex']:.0f} N m, rigid {h['rigid_no_reflex']:.0f} "
            f"N m (paper: compliant < rigid).")
        lines.append(
            f"- **tau\\* with the learned reflex** (median [90 % bootstrap interval] over "
            f"seeds): compliant {tau('compliant', 'best')}, rigid {tau('rigid', 'best')}.")
        lines.append(
            f"- **tau\\* without prediction** (reflex started by the detected contact): "
            f"compliant {tau('compliant', 'detected')}, rigid {tau('rigid', 'detected')}.")
    env = h.get("envelope")
    if env:
        # The envelope's "passive" layer is stiff position control, not the ablation's passive
        # legs (no drive): format 2 says so.
        if current:
            lead = (f"- **highest safe drop** (the envelope over Kh x gains; all three limits, "
                    f"{ANSWER_DRIVE.name} drive, stable gains): ")
            passive = "stiff position control"
        else:
            lead = (f"- **highest safe drop** (all three limits, {ANSWER_DRIVE.name} drive, "
                    f"stable gains): ")
            passive = "passive (stiff position control)"
        lines.append(
            lead
            + (f"{passive} {_height(env.get('passive'))}; " if "passive" in env else "")
            + f"active impedance without reflex {_height(env.get('none'))}; with the learned "
            f"reflex {_height(env.get('learned'))}; with the contact-triggered reflex "
            f"{_height(env.get('detected'))}.")
    for case in CASES:
        m = h.get(f"{case}_answer_margins")
        if m:
            seeds = h.get(f"{case}_answer_safe_seeds")
            lines.append(
                f"- **drive margins, {case} with its reflex** ({ANSWER_DRIVE.name} drive, "
                f"1 - peak/limit): link {_pct(m['link'])}, motor {_pct(m['motor'])}, current "
                f"{_pct(m['current'])}"
                + (" (the clamp holds the current at its limit, inside within the "
                   f"{100 * MOTOR_LIMIT_ALLOWANCE:g} % allowance)"
                   if abs(m["current"]) <= MOTOR_LIMIT_ALLOWANCE else "")
                + (f"; {seeds[0]} of {seeds[1]} seeds inside all three limits" if seeds
                   else "") + ".")
    feasible = h.get("drive_feasible")
    if feasible:
        parts = [f"{case} {'feasible' if f['feasible'] else 'infeasible'} (least current "
                 f"{f['least_current']:.1f} A in {f['trials']} trials)"
                 for case, f in feasible.items() if f.get("seeds")]
        lines.append("- **the paper's unlimited drive under the drive-protecting objective**: "
                     + "; ".join(parts) + ".")
    verdicts = h.get("verdicts")
    if verdicts:
        def count(kind: str) -> str:
            return ", ".join(f"{v} {n}" for v, n in sorted(verdicts.get(kind, {}).items()))
        lines.append(f"- **verdicts**: the paper's claims {count('claim')}; free-fall checks "
                     f"{count('free-fall check')}.")
    return lines


def answer_sentences(h: Mapping[str, Any]) -> list[str]:
    """The answer to `QUESTION` in a few sentences, each from a stated rule: the word is "Yes"
    when most of the compliant leg's seeds land inside all three limits on the answer's drive,
    "No" when none does, "Partly" otherwise."""
    out = []
    current = h.get("headline_format", 1) >= HEADLINE_FORMAT
    if current and h.get("ablation"):
        out.append(ablation_sentence(h))
    seeds = h.get("compliant_answer_safe_seeds")
    if seeds:
        word = "Yes" if 2 * seeds[0] > seeds[1] else ("No" if seeds[0] == 0 else "Partly")
        rigid = h.get("rigid_answer_safe_seeds") or [0, 0]
        if out:  # after the ablation's answer: the seeds' count, without the old verdict word
            out.append(
                f"Over {seeds[1]} learning seeds on the {ANSWER_DRIVE.name} drive, the "
                f"compliant leg's learned reflexes land inside all three limits (link torque, "
                f"motor torque, current) in {seeds[0]}; the rigid leg's in {rigid[0]} of "
                f"{rigid[1]}.")
        else:
            out.append(
                f"**{word}, for the compliant leg.** On the {ANSWER_DRIVE.name} drive its "
                f"learned reflexes land inside all three limits (link torque, motor torque, "
                f"current) in {seeds[0]} of {seeds[1]} seeds; the rigid leg's in {rigid[0]} of "
                f"{rigid[1]}.")
    if "compliant_no_reflex" in h:
        c, r = h["compliant_no_reflex"], h["rigid_no_reflex"]
        lower = (r - c) / r if r > 0 else math.nan
        out.append(
            f"Without a reflex the compliant case sees {100 * lower:.0f} % less peak link "
            f"torque than the rigid one." if lower > 0 else
            "Without a reflex the compliant case does not see less peak link torque than the "
            "rigid one.")
        best = h.get("compliant_best")
        if best:
            median, upper = (c - best["median"]) / c, (c - best["hi"]) / c
            helps = upper > PRACTICAL_REDUCTION
            what = "The learned reflex" if current else "The learned reflex (active impedance)"
            out.append(
                f"{what} lowers the compliant leg's tau* from "
                f"{c:.0f} to {best['median']:.0f} N m (median over seeds, {100 * median:.0f} "
                f"%); at the interval's upper end ({best['hi']:.0f} N m) the reduction is "
                f"{100 * upper:.0f} %, {'above' if helps else 'not above'} the "
                f"{100 * PRACTICAL_REDUCTION:.0f} % this report calls practical.")
    feasible = h.get("drive_feasible") or {}
    if feasible and not any(f.get("feasible") for f in feasible.values()):
        out.append("With the paper's unlimited drive no reflex found keeps the motor inside its "
                   "limits: the protection holds for the motor only with a current-limited "
                   "drive.")
    return out


def summary_markdown(h: Mapping[str, Any], *, quick: bool = False) -> str:
    """The report's opening section: the answer, the headline numbers, the drive rule and what
    the model cannot say."""
    lines = [f"## Answer: {QUESTION}", ""]
    if quick:
        lines += ["*Quick mode: short runs, the numbers are not the paper's.*", ""]
    answer = answer_sentences(h)
    lines += [" ".join(answer) if answer else "No answer: the claims stage has no results.",
              "", *headline_lines(h), "", h.get("drive_rule", DRIVE_RULE_TEXT), "",
              cannot_say(), ""]
    return "\n".join(lines)


def readme_block(h: Mapping[str, Any], *, figure: str = "docs/results/envelope.png") -> str:
    """The README's results block, from the committed headline JSON."""
    figures = [f"![safe-landing envelope]({figure})"]
    if h.get("headline_format", 1) >= HEADLINE_FORMAT and h.get("ablation"):
        figures.insert(0, f"![what protects the leg]({README_ABLATION_FIGURE})")
    lines = [README_BEGIN, "", " ".join(answer_sentences(h)), "", *headline_lines(h), "",
             *[line for f in figures for line in (f, "")], README_END]
    return "\n".join(lines)


def drive_protecting_sentence(out: Path) -> str:
    """What the drive-protecting objective found on the paper's drive ("" without the drive
    stage): stated next to the reproductions that keep that drive."""
    feasible = _drive(Path(out)).get("drive_feasible") or {}
    parts = [f"{case}: {f['drive_inside_trials']} of {f['trials']} trials inside both drive "
             f"limits, least current {f['least_current']:.1f} A"
             for case, f in feasible.items() if f.get("seeds")]
    if not parts:
        return ""
    return ("On this drive the drive-protecting objective (the three limits as constraints, "
            "drive section) finds " + "; ".join(parts) + ".")


def section_notes(stage: str, out: Path) -> list[str]:
    """Two or three sentences interpreting a stage's figure, computed from its files ([] when
    there is nothing to say)."""
    notes = _section_notes(stage, Path(out))
    if notes and stage in ("fig7", "fig8_9"):
        extra = drive_protecting_sentence(Path(out))
        notes += [extra] if extra else []
    return notes


def _section_notes(stage: str, out: Path) -> list[str]:
    folder = Path(out) / stage
    if stage == "fig7":
        h = _fig7(Path(out))
        medians = h.get("optimizers", {})
        if "rlpf" not in medians:
            return []
        others = {k: v for k, v in medians.items() if k != "rlpf"}
        best_other = max(others, key=others.get) if others else None
        n = h["optimizer_seeds"]
        taus: dict[str, list[float]] = {}
        for run in (_read_json(folder / "fig7_runs.json") or {}).get("runs", []):
            tau = _float(run["best"].get("tau_max"))
            if run["part"] == "comparison" and math.isfinite(tau):
                taus.setdefault(run["optimizer"], []).append(tau)
        text = [f"Fig. 7's companion compares the median best tau* (the peak link torque of "
                f"each run's best trial) over {n} seed{'s' if n != 1 else ''} on the rigid "
                "leg: " + ", ".join(f"{k} {statistics.median(v):.1f} N m"
                                    for k, v in taus.items()) + "."] if taus else []
        if best_other is not None:
            better = medians["rlpf"] > others[best_other] + OPTIMIZER_MARGIN
            text.append(
                f"RLPF is {'better than' if better else 'no better than'} the best baseline "
                f"({best_other}) by the rule of this report (a median gain above "
                f"{OPTIMIZER_MARGIN} in reward, about 5 N m of tau*).")
        return text
    if stage == "fig8_9":
        meta = _read_json(folder / "landings.json")
        if not meta:
            return []
        text = []
        for case, info in meta.get("cases", {}).items():
            m = info["metrics"]
            text.append(
                f"{case}: tau* {m['none']['peak_link_torque']:.0f} -> "
                f"{m['best']['peak_link_torque']:.0f} N m with the reflex (link limit "
                f"{info['link_torque_limit']:g}), max |N Kt i| "
                f"{m['best']['peak_motor_torque_reflected']:.0f} N m against "
                f"{info['motor_torque_limit_at_link']:.0f} N m, on the "
                f"{info.get('drive', 'unlimited')} drive.")
            text += [foot_sentence(case, run, m[run]) for run in ("best", "none")
                     if "foot_held" in m[run]]
        return text
    if stage == "drive":
        h = _drive(Path(out))
        return [line.removeprefix("- ") for line in headline_lines(
            {k: v for k, v in h.items() if k.endswith("margins") or k == "drive_feasible"
             or k.endswith("safe_seeds")})]
    if stage == "identify":
        return list((_read_json(folder / "identification.json") or {}).get("summary", []))
    if stage == "claims":
        h = _claims(Path(out))
        text = [line.removeprefix("- ") for line in headline_lines(h) if "verdicts" in line]
        if h.get("marginal"):
            text.append("MARGINAL (the verdict flips within +/- 50 % of its threshold): "
                        + "; ".join(f"{k} ({v})" for k, v in h["marginal"].items()) + ".")
        return text
    if stage == "envelope":
        h = _envelope(Path(out))
        env = h.get("envelope") or {}
        text = []
        if env.get("learned"):
            e = env["learned"]
            text.append(f"The learned layer's highest safe drop, {100 * e['height']:.1f} cm "
                        f"(Kh {e['kh']:g}, Kp:Kd {e['impedance']}), is "
                        f"{e.get('produced_by') or 'its own reflex'}.")
        if h.get("settling_boundaries"):
            text.append("Below these stiffnesses the leg does not settle (the settling "
                        "boundary, bisected): " + "; ".join(
                            f"Kh {b['unsettled_kh']:.0f}-{b['settled_kh']:.0f} N m/rad for "
                            f"{b['impedance']}" for b in h["settling_boundaries"]) + ".")
        return text
    if stage == "prediction":
        data = _read_json(folder / "prediction_robustness.json")
        rows = (data or {}).get("rows", [])
        if not rows:
            return []
        return [prediction_sentence(case, [r for r in rows if r["case"] == case],
                                    _float(data["cases"][case].get("link_torque_limit")))
                for case in data.get("cases", {}) if any(r["case"] == case for r in rows)]
    if stage in ("fig3", "fig4"):
        stem = ("fig3_stiffness_transmissibility" if stage == "fig3"
                else "fig4_damping_transmissibility")
        table = (_read_json(folder / f"{stem}_table.json") or {}).get("table", [])
        if len(table) < 2:
            return []
        key = "k_N_per_m" if stage == "fig3" else "zeta"
        lo, hi = min(table, key=lambda r: r[key]), max(table, key=lambda r: r[key])
        name = "stiffness k" if stage == "fig3" else "damping ratio"
        unit = " N/m" if stage == "fig3" else ""

        def change(column: str, fmt: str, unit: str) -> str:
            return from_to(_float(lo[column]), _float(hi[column]), fmt=fmt, unit=unit)

        def moves(what: str, column: str) -> str:
            text = change(column, ".1f", " Hz")
            return f"{'leaves' if text.startswith('unchanged') else 'moves'} the {what} {text}"

        reaction = change("reaction_time_ms_at_10hz", ".1f", " ms")
        return [f"Raising the {name} from {lo[key]:g}{unit} to {hi[key]:g}{unit} "
                f"{moves('resonance', 'peak_f_hz')} (peak "
                f"{change('peak_magnitude_db', '.1f', ' dB')}) and "
                f"{moves('crossover |T| = 1', 'crossover_f_hz')}: above the crossover the "
                f"spring attenuates the impact.",
                f"The reaction time at 10 Hz "
                f"{reaction if reaction.startswith('unchanged') else 'goes ' + reaction}."]
    if stage == "leg_transmissibility":
        notes = (_read_json(folder / "leg_transmissibility.json") or {}).get("notes", [])
        return [note for note in notes if "net foot force nearly vanishes" in note]
    if stage == "spectrum":
        verdicts = (_read_json(folder / "impact_spectrum_table.json") or {}).get("verdict", [])
        return [f"{v.split(':', 1)[0]}: {v.split('->', 1)[1].split('.', 1)[0].strip()}."
                for v in verdicts if "->" in v]
    if stage == "delays":
        return delay_notes(_read_json(folder / "sensor_actuator_delays.json") or {})
    if stage == "detection":
        data = _read_json(folder / "impact_detection.json")
        grounds = (data or {}).get("grounds", [])
        return [f"{g['label']}: the detection lead is {1e3 * g['lead']:.0f} ms (the paper: "
                f"{1e3 * data['paper_lead']:.0f} ms)." for g in grounds
                if math.isfinite(_float(g.get("lead")))]
    return []


# The drive each stage's results were computed with (the drive rule, `trial.safety`).
STAGE_DRIVES = {"fig7": PAPER_DRIVE, "fig8_9": PAPER_DRIVE, "prediction": PAPER_DRIVE,
                "delays": PAPER_DRIVE, "playback": PAPER_DRIVE, "detection": PAPER_DRIVE,
                "spectrum": PAPER_DRIVE, "fig6": PAPER_DRIVE, "claims": ANSWER_DRIVE,
                "envelope": ANSWER_DRIVE}


def drive_caption(stage: str) -> str:
    """The drive line under a stage's figures ("" for stages without a drive)."""
    if stage == "drive":
        return "Drive: both drives side by side (the drive rule above)."
    drive = STAGE_DRIVES.get(stage)
    if drive is None:
        return ""
    role = "the answer's drive" if drive is ANSWER_DRIVE else "the paper's drive, kept for " \
        "the reproduction; the drive-protecting result is in the drive section"
    return f"Drive: {drive.name} ({role})."


README_FIGURE = "docs/results/envelope.png"  # the README's figure, copied by `publish`
README_ABLATION_FIGURE = "docs/results/ablation.png"  # the ablation's, when it ran
ABLATION_FIGURE_SOURCE = "ablation/ablation.png"  # in the reproduce folder
README_HEADLINE = "docs/results/summary.json"  # the headline numbers the README block shows
PUBLISHED_FIGURE_SOURCE = "envelope/envelope_heatmaps.png"  # in the reproduce folder


def write_headline(out: Path) -> dict[str, Any]:
    """Writes ``out/summary.json`` (`collect_headline`) and returns the headline."""
    from drake_hopleg.results import atomic_write_json, json_clean

    headline = json_clean(collect_headline(Path(out)))
    atomic_write_json(Path(out) / HEADLINE_FILE, headline)
    return headline


def replace_readme_block(text: str, block: str) -> str:
    """`text` with its results block (README_BEGIN ... README_END) replaced by `block`."""
    start, end = text.find(README_BEGIN), text.find(README_END)
    if start < 0 or end < start:
        raise ValueError("README has no results block (README_BEGIN ... README_END)")
    return text[:start] + block + text[end + len(README_END):]


def publish(out: Path, repo: Path) -> list[Path]:
    """Copies a full run's headline and figures (the envelope's; the ablation's when it ran)
    into the repository (README_HEADLINE, README_FIGURE, README_ABLATION_FIGURE) and rewrites
    the README's results block from them; returns the files.  A missing figure stops it before
    anything is written."""
    from drake_hopleg.results import atomic_write_bytes, atomic_write_json, atomic_write_text

    headline = write_headline(out)  # into the run's folder; the repository is written below
    copies = {README_FIGURE: Path(out) / PUBLISHED_FIGURE_SOURCE}
    if headline.get("ablation"):
        copies[README_ABLATION_FIGURE] = Path(out) / ABLATION_FIGURE_SOURCE
    for source in copies.values():
        if not source.is_file():
            raise FileNotFoundError(f"publish: {source} is missing (run its stage)")
    atomic_write_json(repo / README_HEADLINE, headline)
    for target, source in copies.items():
        atomic_write_bytes(repo / target, source.read_bytes())
    readme = repo / "README.md"
    atomic_write_text(readme, replace_readme_block(readme.read_text(encoding="utf-8"),
                                                   readme_block(headline,
                                                                figure=README_FIGURE)))
    return [repo / README_HEADLINE, *(repo / target for target in copies), readme]
