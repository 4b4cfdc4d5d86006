"""What identification changes in the answer: the highest safe drop of the identified leg, with
and without its learned reflex, with its uncertainty, against the nominal model's.

The safe height is the envelope's (`drake_hopleg.envelope`): the three limits of
`trial.safety` on the answer's drive (current clamp on, `SweepSettings.current_clamp`), found by
bisection at "fast" and verified at "accurate"; the learned strategy is the envelope's learned
layer (RLPF at the passive safe height + reference_offset, seeded, layered on no reflex).  Each
mean model (nominal, identified) is one envelope point (`evaluate_point`) at its own K_h and the
case's gains.  The uncertainty: parameter sets drawn from the fit's covariance (log-normal),
each searched with the identified leg's learned reflex kept fixed relative to the predicted
touchdown (`robust.envelope.EnvelopeTask`, the safe height of a sampled model), summarized by
quantiles and the height safe in 95 % of the draws.
"""

from __future__ import annotations

import copy
import math
from collections.abc import Sequence
from concurrent.futures import Executor
from typing import Any

import numpy as np

from drake_hopleg.envelope.point import GridPoint, SweepSettings, evaluate_point, sweep_base_config
from drake_hopleg.landing.reflex import Reflex
from drake_hopleg.robust.drops import ModelDropTrials
from drake_hopleg.robust.envelope import (
    EnvelopeSearch,
    EnvelopeStrategy,
    EnvelopeTask,
    summarize_heights,
)
from drake_hopleg.robust.uncertainty import UncertainParameter, UncertaintyModel
from drake_hopleg.scenario import Scenario

__all__ = ["predict_safe_heights"]


def _point(config: Scenario, strategy: str) -> GridPoint:
    return GridPoint(config.transmission.stiffness, config.controller.position_stiffness,
                     config.controller.position_damping, strategy)


def _sample_model(fields: Sequence[str], samples: np.ndarray) -> UncertaintyModel:
    """The sampled fields as an `UncertaintyModel` whose box holds every draw (the draws are
    made here, from the covariance; the model only carries them into `EnvelopeTask`)."""
    return UncertaintyModel(tuple(
        UncertainParameter(name, "uniform", float(samples[:, j].min()) * 0.999,
                           float(samples[:, j].max()) * 1.001 + 1e-300,
                           source="identification: drawn from the fit's covariance")
        for j, name in enumerate(fields)))


def _heights(record: dict[str, Any]) -> dict[str, Any]:
    keys = ("safe_height", "unsafe_height", "safe_at_hi", "unsafe_at_lo", "reflex_extends",
            "passive_safe_height", "source", "reflex")
    return {k: record.get(k) for k in keys if k in record}


def predict_safe_heights(nominal: Scenario, identified: Scenario, fields: Sequence[str],
                         samples: np.ndarray, *, settings: SweepSettings,
                         executor: Executor | None = None) -> dict[str, Any]:
    """The highest safe drop of the nominal and the identified leg (no reflex; the learned
    reflex), and its spread over `samples` (n, len(fields)) of the identified parameters.

    Returns:
        {"nominal": {"none": ..., "learned": ...}, "identified": {...} (envelope point
        records: safe_height [m] ...), "samples": {"n", "none": summarize_heights, "learned":
        ..., "heights": per draw}, "settings", "drive"}.
    """
    bases = {name: sweep_base_config(settings, config)
             for name, config in (("nominal", nominal), ("identified", identified))}
    jobs = [(name, strategy) for name in bases for strategy in ("none", "learned")]
    if executor is None:
        records = [evaluate_point(_point(bases[n], s), settings, bases[n]) for n, s in jobs]
    else:
        futures = [executor.submit(evaluate_point, _point(bases[n], s), settings, bases[n])
                   for n, s in jobs]
        records = [f.result() for f in futures]
    out: dict[str, Any] = {name: {} for name in bases}
    for (name, strategy), record in zip(jobs, records, strict=True):
        out[name][strategy] = _heights(record)
    learned = out["identified"]["learned"].get("reflex")
    strategies = [EnvelopeStrategy("none")]
    if learned:
        strategies.append(EnvelopeStrategy(
            "learned", Reflex(learned["t1"], learned["t2"], learned["theta_r"]), "touchdown"))
    n = int(samples.shape[0])
    if n:
        model = _sample_model(fields, samples)
        base = copy.deepcopy(bases["identified"])
        trials = ModelDropTrials.from_config(base, model, case="identified",
                                             fidelity="accurate")
        search = EnvelopeSearch(lo=settings.lo, hi=settings.hi, tol=settings.tol,
                                post_impact_horizon=settings.post_impact_horizon)
        task = EnvelopeTask(trials, tuple(strategies), search)
        rows = [[float(v) for v in row] for row in samples]
        if executor is None:
            heights = [task.one(row) for row in rows]
        else:
            heights = [f.result() for f in [executor.submit(task.one, row) for row in rows]]
        summary = {s.name: summarize_heights([h[s.name]["safe_height"] for h in heights])
                   for s in strategies}
        if not learned:  # the reflex does not extend the passive height: the same
            summary["learned"] = summary["none"]
        out["samples"] = {"n": n, **summary, "heights": heights}
    else:
        out["samples"] = {"n": 0}
    out["settings"] = settings.as_dict()
    out["drive"] = "current-limited (the answer's drive; the envelope's current clamp)"
    return out


def height_text(height: float | None) -> str:
    """A height in cm for tables ("-" when none)."""
    if height is None or not isinstance(height, int | float) or not math.isfinite(height):
        return "-"
    return f"{100 * height:.1f} cm"
