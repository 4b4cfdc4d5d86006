"""The envelope's tables: one flat row per point record (with its monotonicity flags), and what
each protection layer adds."""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from typing import Any

from drake_hopleg.envelope.point import DEFAULT_IMPEDANCES, IMPEDANCE_NAMES, STRATEGIES
from drake_hopleg.landing.reflex import Reflex

__all__ = ["LAYER_COLUMNS", "TABLE_COLUMNS", "envelope_table", "layer_table",
           "monotonicity_flags"]

TABLE_COLUMNS = ("kh", "kp", "kd", "impedance", "strategy", "safe_height_m", "unsafe_height_m",
                 "safe_at_hi", "unsafe_at_lo", "stable", "binding", "reflex_trigger",
                 "reflex_t1_s", "reflex_t2_s", "reflex_theta_r_rad", "peak_link_torque_nm",
                 "voltage_saturation_fraction", "source", "source_candidate",
                 "learned_safe_height_m", "seed_safe_height_m", "flags", "evaluations",
                 "wall_time_s")

LAYER_COLUMNS = ("kh", "passive_only_m", "active_impedance_m", "reflex_m",
                 "active_gain_cm", "reflex_gain_cm", "best_impedance", "best_reflex")


def _reflex_columns(stored: Mapping[str, Any] | None) -> dict[str, Any]:
    """The reflex columns of a point's stored "reflex" entry (None: no reflex)."""
    if not stored:
        return {"reflex_trigger": "", "reflex_t1_s": None, "reflex_t2_s": None,
                "reflex_theta_r_rad": None}
    reflex = Reflex.from_params(stored)
    return {"reflex_trigger": stored.get("trigger", ""), "reflex_t1_s": reflex.t1,
            "reflex_t2_s": reflex.t2, "reflex_theta_r_rad": reflex.theta_r}


def envelope_table(records: Iterable[Mapping[str, Any]]) -> list[dict[str, Any]]:
    """One flat row per point record (columns `TABLE_COLUMNS`), sorted by Kh, Kp, Kd, strategy.

    Heights in m (None when unsafe at lo), torques in N m, times in s (the learned reflex's times
    are relative to the predicted touchdown, the detected reflex's relative to detection).
    """
    rows = []
    for record in records:
        p, r = record["point"], record["result"]
        at_safe = r.get("at_safe_height") or {}
        impedance = (p["position_stiffness"], p["position_damping"])
        rows.append({
            "kh": p["transmission_stiffness"], "kp": p["position_stiffness"],
            "kd": p["position_damping"], "impedance": IMPEDANCE_NAMES.get(impedance, "custom"),
            "strategy": p["strategy"], "safe_height_m": r.get("safe_height"),
            "unsafe_height_m": r.get("unsafe_height"), "safe_at_hi": r.get("safe_at_hi"),
            "unsafe_at_lo": r.get("unsafe_at_lo"), "stable": r.get("stable"),
            "binding": "; ".join(r.get("binding") or []),
            **_reflex_columns(r.get("reflex")),
            "peak_link_torque_nm": at_safe.get("peak_link_torque"),
            "voltage_saturation_fraction": at_safe.get("voltage_saturation_fraction"),
            "source": r.get("source", ""),
            "source_candidate": r.get("source_candidate", ""),
            "learned_safe_height_m": r.get("learned_safe_height"),
            "seed_safe_height_m": r.get("seed_safe_height"),
            "evaluations": r.get("evaluations"), "wall_time_s": r.get("wall_time_s"),
        })
    order = {s: i for i, s in enumerate(STRATEGIES)}
    rows.sort(key=lambda row: (row["kh"], row["kp"], row["kd"], order[row["strategy"]]))
    for row, flags in zip(rows, monotonicity_flags(rows), strict=True):
        row["flags"] = "; ".join(flags)
    return rows


def _bracket(row: Mapping[str, Any]) -> tuple[float, float]:
    """[safe, unsafe] height of a row [m]: -inf when unsafe at lo, +inf when safe at hi."""
    safe, unsafe = row.get("safe_height_m"), row.get("unsafe_height_m")
    return (-math.inf if safe is None else float(safe),
            math.inf if unsafe is None else float(unsafe))


def _above(a: Mapping[str, Any], b: Mapping[str, Any]) -> bool:
    """Whether a's boundary lies surely above b's: a is safe at a height where b is unsafe."""
    return _bracket(a)[0] >= _bracket(b)[1]


def monotonicity_flags(rows: Sequence[Mapping[str, Any]]) -> list[list[str]]:
    """Where the safe height breaks an ordering that physics (or the construction) says must
    hold, per row of `envelope_table` (same order); an empty list where none is broken.

    - "below none": a layered strategy (learned, detected) lower than no reflex at the same
      point (the layering guarantees >=: a flag means a defect);
    - "learned below detected": the learned reflex surely lower than the contact-triggered one
      it was seeded with (its timed equivalent: timing may still differ);
    - "rises with Kh (from K)": higher than at the next softer torsion bar K of the same gains
      and strategy (a stiffer bar passes a larger impact torque to the gearbox);
    - "rises with gains (from Kp:Kd)": higher than at a softer, less damped impedance of the
      same Kh and strategy (a stiffer controller passes a larger impact torque).

    The last three compare brackets: a is surely above b only if a is safe at a height where b
    is unsafe (within the bisection tolerance is not a flag).  Unstable points (stable false)
    are not compared along Kh or gains.
    """
    flags: list[list[str]] = [[] for _ in rows]
    index = {(r["kh"], r["kp"], r["kd"], r["strategy"]): i for i, r in enumerate(rows)}

    def height(row: Mapping[str, Any]) -> float:
        value = row.get("safe_height_m")
        return -1.0 if value is None else float(value)

    for i, row in enumerate(rows):
        point = (row["kh"], row["kp"], row["kd"])
        none = index.get((*point, "none"))
        if row["strategy"] != "none" and none is not None and height(row) < height(rows[none]):
            flags[i].append("below none")
        detected = index.get((*point, "detected"))
        if row["strategy"] == "learned" and detected is not None and _above(rows[detected], row):
            flags[i].append("learned below detected")
    stable = [i for i, r in enumerate(rows) if r.get("stable") is not False]
    for i in stable:
        a = rows[i]
        for j in stable:
            b = rows[j]
            if a["strategy"] != b["strategy"] or not _above(b, a):
                continue
            if (a["kp"], a["kd"]) == (b["kp"], b["kd"]) and a["kh"] < b["kh"] and not any(
                    a["kh"] < r["kh"] < b["kh"] for r in rows
                    if (r["kp"], r["kd"], r["strategy"]) == (a["kp"], a["kd"], a["strategy"])):
                flags[j].append(f"rises with Kh (from {a['kh']:g})")
            elif a["kh"] == b["kh"] and a["kp"] <= b["kp"] and a["kd"] <= b["kd"] and (
                    a["kp"], a["kd"]) != (b["kp"], b["kd"]):
                flags[j].append(f"rises with gains (from {a['kp']:g}:{a['kd']:g})")
    return flags


def layer_table(rows: Sequence[Mapping[str, Any]], *,
                stiff: tuple[float, float] = DEFAULT_IMPEDANCES[-1]) -> list[dict[str, Any]]:
    """What each protection layer adds, per Kh, from `envelope_table` rows.

    - passive only: the stiff position control `stiff` (Kp, Kd) without reflex, so the torsion
      bar is the only compliance;
    - + active impedance: the best safe height over all impedances without reflex;
    - + reflex: the best over all impedances and strategies.

    Unstable points (stable is False) are left out; an "unsafe at lo" height counts as 0 m.
    Gains are in cm.  Missing layers (e.g. the stiff impedance not in the grid) are None.
    """
    def height(row: Mapping[str, Any]) -> float:
        value = row["safe_height_m"]
        return 0.0 if value is None else float(value)

    out = []
    for kh in sorted({row["kh"] for row in rows}):
        usable = [r for r in rows if r["kh"] == kh and r["stable"] is not False]
        passive = [r for r in usable if (r["kp"], r["kd"]) == tuple(stiff)
                   and r["strategy"] == "none"]
        active = [r for r in usable if r["strategy"] == "none"]
        best_active = max(active, key=height, default=None)
        best_all = max(usable, key=height, default=None)
        p = height(passive[0]) if passive else None
        a = height(best_active) if best_active else None
        b = height(best_all) if best_all else None
        out.append({
            "kh": kh, "passive_only_m": p, "active_impedance_m": a, "reflex_m": b,
            "active_gain_cm": None if p is None or a is None else 100.0 * (a - p),
            "reflex_gain_cm": None if a is None or b is None else 100.0 * (b - a),
            "best_impedance": (f"{best_active['kp']:g}:{best_active['kd']:g}"
                               if best_active else ""),
            "best_reflex": (f"{best_all['strategy']} @ {best_all['kp']:g}:{best_all['kd']:g}"
                            if best_all else ""),
        })
    return out
