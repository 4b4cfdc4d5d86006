"""The envelope map and its narrative: max safe height over Kh x gains per strategy, as a table
(CSV + Markdown) and a few sentences drawn from the data (`envelope_summary`), from the rows
of `drake_hopleg.envelope.tables.envelope_table`."""

from __future__ import annotations

import math
import os
import statistics
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from drake_hopleg.envelope.point import IMPEDANCE_NAMES, STRATEGIES
from drake_hopleg.results import atomic_write_text, write_table_csv

__all__ = ["envelope_summary", "height_map", "markdown_table", "write_envelope_map"]


def _kh_column(kh: float) -> str:
    return f"kh_{kh:g}_cm"


def _cm(row: Mapping[str, Any]) -> float:
    """The safe height of a row [cm]; 0 when unsafe at lo."""
    value = row.get("safe_height_m")
    return 0.0 if value is None else 100.0 * float(value)


def height_map(rows: Sequence[Mapping[str, Any]]) -> tuple[list[dict[str, Any]], list[str]]:
    """The max safe height [cm] over Kh (columns) x impedance (rows), per strategy.

    Returns:
        (map rows, columns): one row per (strategy, Kp, Kd), in the order of `STRATEGIES` and
        of increasing (Kp, Kd), with columns strategy, kp, kd, impedance and one
        ``kh_<Kh>_cm`` per Kh (None where the grid has no point), then ``flagged``: the Kh
        values whose row has a monotonicity flag (`monotonicity_flags`), and ``unstable``: the
        Kh values whose leg does not settle.
    """
    kh = sorted({r["kh"] for r in rows})
    columns = ["strategy", "kp", "kd", "impedance", *(_kh_column(k) for k in kh), "flagged",
               "unstable"]
    order = {s: i for i, s in enumerate(STRATEGIES)}
    keys = sorted({(r["strategy"], r["kp"], r["kd"]) for r in rows},
                  key=lambda key: (order[key[0]], key[1], key[2]))
    out = []
    for strategy, kp, kd in keys:
        cells = {r["kh"]: r for r in rows
                 if (r["strategy"], r["kp"], r["kd"]) == (strategy, kp, kd)}
        out.append({
            "strategy": strategy, "kp": kp, "kd": kd,
            "impedance": IMPEDANCE_NAMES.get((kp, kd), "custom"),
            **{_kh_column(k): (_cm(cells[k]) if k in cells else None) for k in kh},
            "flagged": " ".join(f"{k:g}" for k in kh if k in cells and cells[k].get("flags")),
            "unstable": " ".join(f"{k:g}" for k in kh
                                 if k in cells and cells[k].get("stable") is False),
        })
    return out, columns


def markdown_table(rows: Sequence[Mapping[str, Any]], columns: Sequence[str], *,
                   headers: Sequence[str] | None = None) -> str:
    """A GitHub-flavoured Markdown table (floats with 1 decimal, None as "-")."""
    def cell(value: Any) -> str:
        if value is None or value == "":
            return "-"
        if isinstance(value, float):
            return f"{value:.1f}" if math.isfinite(value) else "-"
        return str(value).replace("|", "\\|")

    headers = list(columns) if headers is None else list(headers)
    lines = ["| " + " | ".join(headers) + " |", "|" + "---|" * len(headers)]
    lines += ["| " + " | ".join(cell(row.get(c)) for c in columns) + " |" for row in rows]
    return "\n".join(lines) + "\n"


def _map_markdown(rows: Sequence[Mapping[str, Any]]) -> str:
    """The map as Markdown: heights in cm; "!" marks a flagged point, "s" a learned point
    whose height came from a seed, "u" an unstable point."""
    kh = sorted({r["kh"] for r in rows})
    by_key = {(r["strategy"], r["kp"], r["kd"], r["kh"]): r for r in rows}
    table, _ = height_map(rows)
    body = []
    for line in table:
        out = {"strategy": line["strategy"],
               "gains": f"{line['kp']:g}:{line['kd']:g} ({line['impedance']})"}
        for k in kh:
            row = by_key.get((line["strategy"], line["kp"], line["kd"], k))
            if row is None:
                out[k] = "-"
                continue
            marks = ("!" if row.get("flags") else "") + (
                "s" if row.get("source") == "seed" and row["strategy"] == "learned" else "") + (
                "u" if row.get("stable") is False else "")
            out[k] = f"{_cm(row):.1f}" + (f" {marks}" if marks else "")
        body.append(out)
    text = markdown_table(body, ["strategy", "gains", *kh],
                          headers=["strategy", "Kp:Kd", *(f"Kh {k:g}" for k in kh)])
    return text + ("\nMax safe drop height [cm] per strategy, Kh [N m/rad] and gains Kp:Kd "
                   "[N m/rad : N m s/rad].  !: flagged (see the flags column of "
                   "envelope.csv), s: the learned layer's height is a seed's, u: the leg does "
                   "not settle.\n")


def write_envelope_map(rows: Sequence[Mapping[str, Any]], out: str | os.PathLike) -> list[Path]:
    """Writes OUT/envelope_map.csv (heights in cm, `height_map`) and OUT/envelope_map.md
    (the same as Markdown, with the flags marked), atomically; returns both paths."""
    out = Path(out)
    table, columns = height_map(rows)
    paths = [out / "envelope_map.csv", out / "envelope_map.md"]
    write_table_csv(paths[0], table, columns)
    atomic_write_text(paths[1], _map_markdown(rows))
    return paths


def _range_text(values: Sequence[float]) -> str:
    lo, hi = min(values), max(values)
    return f"{lo:.1f} cm" if math.isclose(lo, hi, abs_tol=0.05) else f"{lo:.1f} to {hi:.1f} cm"


def produced_by(row: Mapping[str, Any]) -> str:
    """Which reflex produced a learned-layer row's height, in words ("" for other strategies):
    the learner's own reflex, or a seed (the detected reflex's timed equivalent: onset at the
    predicted touchdown + detection latency, its duration and theta_r), with the learner's own
    best height beside it."""
    if row.get("strategy") != "learned" or not row.get("source"):
        return ""  # not the learned layer, or a table that does not say
    own = row.get("learned_safe_height_m")
    own_text = "" if own is None else f"; RLPF's own reflex reached {100 * float(own):.1f} cm"
    candidate = row.get("source_candidate") or ""
    if row.get("source") == "learned":
        return f"RLPF's own reflex ({candidate or 'learned'})"
    if candidate == "no reflex":
        return "no reflex (no candidate extended the passive height)" + own_text
    t1, t2, theta = (row.get(k) for k in ("reflex_t1_s", "reflex_t2_s", "reflex_theta_r_rad"))
    shape = ("" if None in (t1, t2, theta) else
             f": onset {1e3 * float(t1):+.0f} ms from the predicted touchdown, "
             f"{1e3 * (float(t2) - float(t1)):.0f} ms, {float(theta):.2g} rad")
    return f"the seed pulse ({candidate or 'a seed'}{shape})" + own_text


def envelope_summary(rows: Sequence[Mapping[str, Any]],
                     layers: Sequence[Mapping[str, Any]],
                     boundaries: Sequence[Mapping[str, Any]] = ()) -> str:
    """A short narrative (Markdown, 3 to 7 sentences) of the envelope, from the data: what each
    layer adds (`layer_table` rows), the best stiffness and the settling boundary
    (`drake_hopleg.envelope.boundary` records), the learned layer's sources, naming the reflex
    behind its highest height, and the flagged points (`envelope_table` rows).  Points whose
    leg does not settle are left out of every comparison."""
    stable = [r for r in rows if r.get("stable") is not False]
    sentences = []
    active = [row["active_gain_cm"] for row in layers if row["active_gain_cm"] is not None]
    reflex = [row["reflex_gain_cm"] for row in layers if row["reflex_gain_cm"] is not None]
    kh = sorted({r["kh"] for r in rows})
    if active or reflex:
        parts = []
        if active:
            parts.append(f"active impedance (the best gains without reflex, against the stiff "
                         f"position control) adds {_range_text(active)} (median "
                         f"{statistics.median(active):.1f} cm)")
        if reflex:
            parts.append(f"a reflex on top adds {_range_text(reflex)} (median "
                         f"{statistics.median(reflex):.1f} cm)")
        sentences.append(f"Over Kh {kh[0]:g} to {kh[-1]:g} N m/rad, " + "; ".join(parts) + ".")
    best_parts = []
    for strategy in STRATEGIES:
        chosen = [r for r in stable if r["strategy"] == strategy]
        if chosen:
            top = max(chosen, key=_cm)
            best_parts.append(f"{strategy} {_cm(top):.1f} cm (Kh {top['kh']:g}, "
                              f"{top['kp']:g}:{top['kd']:g})")
    if best_parts:
        sentences.append("The highest safe drop per strategy: " + ", ".join(best_parts) + ".")
    if stable:
        per_kh = {k: max(_cm(r) for r in stable if r["kh"] == k)
                  for k in kh if any(r["kh"] == k for r in stable)}
        best_kh = max(per_kh, key=per_kh.get)
        unsettled = sorted({r["kh"] for r in rows if r.get("stable") is False})
        at_edge = bool(unsettled) and best_kh == min(per_kh) and min(unsettled) < best_kh
        sentences.append(f"The best transmission stiffness is Kh {best_kh:g} N m/rad "
                         f"({per_kh[best_kh]:.1f} cm with its best gains and strategy; "
                         f"{min(per_kh.values()):.1f} cm at the worst Kh)"
                         + (": the softest Kh of the grid at which the leg settles, a "
                            "stability boundary rather than an optimum" if at_edge else "")
                         + ".")
    if boundaries:
        sentences.append("Below the settling boundary the leg does not settle: it lies at Kh "
                         + "; ".join(f"{b['unsettled_kh']:.0f}-{b['settled_kh']:.0f} N m/rad for "
                                     f"{b['kp']:g}:{b['kd']:g}" for b in boundaries)
                         + " (bisected between the grid's stiffnesses).")
    learned = [r for r in rows if r["strategy"] == "learned"]
    if learned:
        own = sum(r.get("source") == "learned" for r in learned)
        text = (f"The learned layer's height is its own RLPF reflex's at {own} of "
                f"{len(learned)} points and a seed's (the detected reflex's timed equivalent, "
                f"or no reflex) at {len(learned) - own}, so it is never below no reflex; where a "
                "seed wins, RLPF runs again from it, so the learner is never below its seed")
        settled = [r for r in learned if r.get("stable") is not False]
        if settled:
            top = max(settled, key=_cm)
            text += (f"; its highest height, {_cm(top):.1f} cm (Kh {top['kh']:g}, "
                     f"{top['kp']:g}:{top['kd']:g}), is {produced_by(top)}")
        if any(r["strategy"] == "detected" for r in rows):
            below = sum("learned below detected" in (r.get("flags") or "") for r in learned)
            text += f"; it is surely below the contact-triggered reflex at {below} points"
        sentences.append(text + ".")
    flagged = [r for r in rows if r.get("flags")]
    if flagged:
        listed = "; ".join(f"{r['strategy']} at Kh {r['kh']:g}, {r['kp']:g}:{r['kd']:g} "
                           f"({r['flags']})" for r in flagged[:6])
        more = f" and {len(flagged) - 6} more" if len(flagged) > 6 else ""
        sentences.append(f"{len(flagged)} of {len(rows)} points break an expected ordering "
                         f"(flagged, not corrected): {listed}{more}.")
    else:
        sentences.append(f"No point of {len(rows)} breaks an expected ordering (reflex layers "
                         "at least no reflex, the height not rising with Kh or with the gains "
                         "beyond the bisection tolerance).")
    return "# The safe-landing envelope\n\n" + " ".join(sentences) + "\n"
