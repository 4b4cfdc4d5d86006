"""Sentences of the report computed from the stages' numbers (`drake_hopleg.reproduce.summary`
puts them in place): a change that may be none (`from_to`), the foot of a landing
(`foot_sentence`), a leg's robustness to a mispredicted impact (`prediction_sentence`) and what
the model cannot say (`cannot_say`)."""

from __future__ import annotations

import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from drake_hopleg.results import read_json

CASES = ("compliant", "rigid")


def read_json_or_none(path: Path) -> Any:
    """The JSON data of a result file, None when it is missing or unreadable."""
    try:
        return read_json(path)
    except (OSError, ValueError):
        return None


def number(text: Any) -> float:
    """`text` as a float; NaN when it is none (None, "", "n/a")."""
    try:
        return float(text)
    except (TypeError, ValueError):
        return math.nan


def from_to(start: float, end: float, *, fmt: str, unit: str = "") -> str:
    """ "from 4.9 to 34.3 Hz", or "unchanged at 8.7 dB" when both ends print the same at `fmt`
    (a sweep that leaves a quantity where it was must not read like a typo)."""
    a, b = format(start, fmt), format(end, fmt)
    return f"unchanged at {a}{unit}" if a == b else f"from {a} to {b}{unit}"


CANNOT_SAY = (
    "What the model cannot say: the leg is a planar model on a vertical slider with a "
    "Kelvin-Voigt point-contact ground; the soft pad's stiffness and damping are assumptions; "
    "no measured data of the real leg enter (its transmissibility here is the model's); and "
    "the claims rest on one drop height.")
# The numbers the verdict rests on that were never measured on this leg: (dotted Scenario field,
# symbol, why it is what it is).
UNMEASURED = (
    ("transmission.gear_ratio", "N", "a catalogue ratio beside this motor"),
    ("transmission.damping", "D_h", "chosen for a stable in-air knee loop"),
    ("controller.position_stiffness", "Kp", "the paper's gains, not identified on a robot"),
    ("controller.position_damping", "Kd", ""),
    ("controller.torque_kp", "the torque loop's kp", ""),
    ("controller.torque_ki", "ki", ""),
    ("controller.current_limit", "the current limit", "peak torque / Kt"),
    ("safety.link_torque_limit", "the link-torque limit",
     "the CSD-25-160's limit for repeated peak torque, chosen for a leg that lands again and "
     "again; the catalogue's momentary rating, for rare events, is higher, and a verdict "
     "against it would be less strict"),
)


def _field_value(dotted: str) -> str:
    """ "1000/2000 N m/rad": the value of a Scenario field in the compliant (and, when it
    differs, the rigid) case, with its unit."""
    import dataclasses

    from drake_hopleg.scenario import load_scenario

    group, name = dotted.split(".")
    values = []
    for case in CASES:
        section = getattr(load_scenario(case), group)
        values.append(f"{getattr(section, name):g}")
        unit = next(f.metadata.get("unit", "") for f in dataclasses.fields(section)
                    if f.name == name)
    text = "/".join(dict.fromkeys(values))
    return text + ("" if unit in ("", "-") else f" {unit}")


def cannot_say() -> str:
    """CANNOT_SAY, then the unmeasured numbers of UNMEASURED with their values (from the
    scenarios) and which of them the robustness study samples (`robust/uncertainty.yaml`)."""
    from drake_hopleg.robust.uncertainty import load_uncertainty

    sampled = {p.field for p in load_uncertainty().parameters}
    parts = [f"{symbol} = {_field_value(dotted)}" + (f" ({why})" if why else "")
             for dotted, symbol, why in UNMEASURED]
    inside = [symbol for dotted, symbol, _ in UNMEASURED if dotted in sampled]
    fixed = [symbol for dotted, symbol, _ in UNMEASURED if dotted not in sampled]
    return (CANNOT_SAY + " The verdict also rests on numbers nobody measured on this leg: "
            + "; ".join(parts) + ". The robustness study (opt-in: `hopleg robust`, or the "
            "stage `robust`; sensitivity indices and held-out robots) samples "
            + (", ".join(inside) if inside else "none of them")
            + (f"; {', '.join(fixed)} stay fixed there" if fixed else "") + ".")


def prediction_sentence(case: str, rows: list[dict[str, Any]], limit: float) -> str:
    """One leg of the prediction-robustness stage: the timed reflex's tau* at every impact
    shift and where it crosses the link limit, against the contact-triggered reflex's worst."""
    rows = sorted(rows, key=lambda r: r["shift_ms"])

    def unsafe(key: str) -> list[dict[str, Any]]:
        return [r for r in rows if r.get(f"failed_{key}") or number(r[f"tau_{key}"]) > limit]

    timed = ", ".join(f"{number(r['tau_timed']):.0f} at {r['shift_ms']:+.0f}" for r in rows)
    over = unsafe("timed")
    contact = max(number(r["tau_learned_contact"]) for r in rows)
    none = [number(r["tau_no_reflex"]) for r in rows]
    if any(r["shift_ms"] == 0 for r in over):
        verdict = f"it is above the {limit:g} N m link limit already at the predicted impact"
    elif over:
        verdict = (f"it goes unsafe (above the {limit:g} N m link limit) at "
                   + " and ".join(f"{r['shift_ms']:+.0f} ms" for r in over) + " ("
                   + " and ".join(f"{number(r['tau_timed']):.0f}" for r in over) + " N m)")
    else:
        verdict = f"it stays inside the {limit:g} N m link limit at every shift"
    return (f"{case}: the learned timed reflex gives tau* {timed} ms of misprediction (N m); "
            f"{verdict}, while the contact-triggered reflex stays <= {contact:.0f} N m "
            f"({'above' if unsafe('learned_contact') else 'inside'} the limit); no reflex: "
            f"{min(none):.0f}-{max(none):.0f} N m.")


# Below this change of tau* [N m] holding the foot (no sliding) leaves the landing as it was.
FOOT_TAU_TOLERANCE = 1.0


def foot_sentence(case: str, run: str, m: Mapping[str, Any]) -> str:
    """Where the foot went in one landing of the Figs. 8/9 stage and whether it matters: its x
    travel in all and in contact, the tangential force against the friction cone, and tau* with
    the foot held (`fig8_fig9_landings.HELD_FRICTION`)."""
    held = m["foot_held"]
    change = number(held["peak_link_torque"]) - number(m["peak_link_torque"])
    ratio = number(m.get("peak_friction_ratio"))
    cone = number(m.get("sliding_time"))
    matters = abs(change) >= FOOT_TAU_TOLERANCE
    travel, on_ground = number(m["foot_slip"]), number(m.get("ground_slip"))
    return (f"{case}, {'with the reflex' if run == 'best' else 'no reflex'}: after the impact "
            f"the foot moves up to {100 * travel:.1f} cm along x, in contact "
            f"{1e3 * on_ground:.1f} mm"
            + (" (the rest in the air, between bounces)" if on_ground < 0.5 * travel else "")
            + f"; the tangential force peaks at {number(m.get('peak_tangential_grf')):.0f} N "
            f"and |F_t| / (mu F_n) at {ratio:.2f}"
            + (f", on the cone (sliding) for {1e3 * cone:.0f} ms" if cone > 0 else
               ", never on the cone (the foot sticks)")
            + f". With the foot held (mu = {held['friction']:g}) tau* is "
            f"{number(held['peak_link_torque']):.1f} N m ({change:+.1f}): the slip "
            + ("matters." if matters else
               f"does not matter (below {FOOT_TAU_TOLERANCE:g} N m)."))


def delay_notes(data: Mapping[str, Any]) -> list[str]:
    """The delays stage in a few sentences: per case, tau* at zero delay and at the largest
    sensing and actuation delay with the fixed reflex, without a reflex and re-learned (with
    the trial that found it: trial 0 is the learner's prior, no reflex), and the largest
    difference between the two kinds of delay."""
    rows = data.get("rows", [])

    def tau(r: Mapping[str, Any], key: str, failed: str | None = None) -> str:
        value = number(r.get(key))
        if not math.isfinite(value):
            return "n/a"
        return f"{value:.0f} N m" + (", a failed drop: the impedance loop limit-cycles"
                                      if failed and r.get(failed) else "")

    text = []
    for case in ("compliant", "rigid"):
        mine = [r for r in rows if r["case"] == case]
        if not mine:
            continue
        zero = next((r for r in mine if r["delay_ms"] == 0.0), None)
        parts = []
        for kind in ("sensing", "actuation"):
            kinds = [r for r in mine if r["kind"] == kind]
            if not kinds:
                continue
            worst = max(kinds, key=lambda r: r["delay_ms"])
            part = (f"{tau(worst, 'tau_fixed', 'failed_fixed')} at a {worst['delay_ms']:.0f} ms "
                    f"{kind} delay (no reflex {tau(worst, 'tau_none', 'failed_none')}")
            if worst.get("reason_relearned"):
                part += "; so not re-learned"
            elif worst.get("relearned_trial") is not None:
                part += (f"; re-learned {tau(worst, 'tau_relearned')}, found at trial "
                         f"{worst['relearned_trial']}")
            parts.append(part + ")")
        if parts:
            start = f"from {tau(zero, 'tau_fixed')} at no delay " if zero else ""
            text.append(f"{case}: with the reflex learned at zero delay tau* goes {start}to "
                        + " and to ".join(parts) + ".")
    diff = number(data.get("max_difference_sensing_vs_actuation"))
    if math.isfinite(diff):
        text.append(f"A sensing delay holds back the measurements but not the reflex, which the "
                    f"controller computes itself; an actuation delay holds back the reflex too: "
                    f"the two differ by up to {diff:.0f} N m.")
    return text
