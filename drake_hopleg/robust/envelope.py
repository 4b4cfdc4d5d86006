"""The envelope under uncertainty: the max safe drop height of every sampled model.

Per model (ENVELOPE stream) and strategy the largest height h in [lo, hi] whose drop is safe
(`trial.safety`, with the envelope's drive rule: controller.current_limit_enabled on), by
bisection at "fast" and verification of the final bracket at "accurate"
(`envelope.search.max_safe_height`, `verify_safe_height`).  The model's drop-height error
(drop.drop_height, relative) is the error of the height estimate: the leg falls from h + dh
while a timed reflex is scheduled for the touchdown predicted from h.

Strategies: "none"; a timed learned reflex ("nominal", "robust"), kept fixed relative to the
predicted touchdown (`envelope.point.shifted_reflex`); a detection-triggered reflex
("contact", times after the detection).  As in `envelope.point`, a reflex strategy is layered on
the passive one: no reflex up to the passive safe height h0, the reflex above it (its safe
height is h0 when the reflex is unsafe at h0).  The distribution of the safe heights is
summarized by its quantiles and by the height safe with 95 % probability (the 5th percentile).
"""

from __future__ import annotations

import copy
import math
from collections.abc import Callable, Mapping, Sequence
from concurrent.futures import Executor
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from drake_hopleg.envelope.point import shifted_reflex
from drake_hopleg.envelope.search import SafeHeight, max_safe_height, verify_safe_height
from drake_hopleg.landing.reflex import NO_REFLEX, Reflex
from drake_hopleg.robust.drops import ModelDropTrials
from drake_hopleg.robust.samples import ENVELOPE, model_seed, run_chunks
from drake_hopleg.robust.uncertainty import UncertaintyModel
from drake_hopleg.scenario import Scenario

__all__ = ["EnvelopeSearch", "EnvelopeStrategy", "EnvelopeTask", "envelope_under_uncertainty",
           "relative_reflex", "summarize_heights"]

SAFE_PROBABILITY = 0.95


@dataclass(frozen=True)
class EnvelopeStrategy:
    """One strategy: a name, its reflex and how it is timed.

    Attributes:
        name: e.g. "none", "nominal", "robust", "contact".
        reflex: the pulse; for timing "touchdown" its times are relative to the predicted
            touchdown [s], for "detection" relative to the detected impact, for "none" unused.
        timing: "none", "touchdown" or "detection".
    """

    name: str
    reflex: Reflex = NO_REFLEX
    timing: str = "none"

    def __post_init__(self) -> None:
        if self.timing not in ("none", "touchdown", "detection"):
            raise ValueError(f"EnvelopeStrategy.timing must be none, touchdown or detection, "
                             f"got {self.timing!r}")


@dataclass(frozen=True)
class EnvelopeSearch:
    """The height bracket [lo, hi] [m], tolerance tol [m] and the simulated time after the
    predicted touchdown [s]."""

    lo: float = 0.0
    hi: float = 0.8
    tol: float = 0.01
    post_impact_horizon: float = 0.3

    def __post_init__(self) -> None:
        if not (0.0 <= self.lo < self.hi) or not self.tol > 0.0 or not (
                self.post_impact_horizon > 0.0):
            raise ValueError(f"EnvelopeSearch: need 0 <= lo < hi, tol > 0 and "
                             f"post_impact_horizon > 0, got {self!r}")


def relative_reflex(reflex: Reflex, config: Scenario) -> Reflex:
    """A timed reflex of `config` (s since release) relative to its predicted touchdown."""
    from drake_hopleg.trial.flight import predicted_touchdown_time

    touchdown = predicted_touchdown_time(config)
    return Reflex(reflex.t1 - touchdown, reflex.t2 - touchdown, reflex.theta_r)


def _height_record(found: SafeHeight) -> dict[str, Any]:
    return {"safe_height": found.height, "unsafe_height": found.unsafe_height,
            "safe_at_hi": found.safe_at_hi, "unsafe_at_lo": found.unsafe_at_lo}


@dataclass(frozen=True)
class EnvelopeTask:
    """The safe height of every strategy on each model of a chunk."""

    trials: ModelDropTrials  # at the accurate fidelity (the verification's)
    strategies: tuple[EnvelopeStrategy, ...]
    search: EnvelopeSearch

    def _predicate(self, simulator: Any, model: Scenario, fidelity: str,
                   strategy: EnvelopeStrategy, counter: list[int]) -> Callable[[float], bool]:
        from drake_hopleg.trial.flight import predicted_touchdown_time
        from drake_hopleg.trial.safety import safety_check

        nominal = self.trials.config()
        offset = model.drop.drop_height - nominal.drop.drop_height

        def is_safe_at(height: float) -> bool:
            estimate = copy.deepcopy(nominal)
            estimate.drop.drop_height = height
            trial = copy.deepcopy(model)
            trial.simulation.fidelity = fidelity
            trial.drop.drop_height = max(0.0, height + offset)
            trial.drop.horizon = predicted_touchdown_time(trial) + self.search.post_impact_horizon
            if strategy.timing == "touchdown":
                reflex = shifted_reflex(strategy.reflex, predicted_touchdown_time(estimate))
            elif strategy.timing == "detection":
                reflex = strategy.reflex
            else:
                reflex = NO_REFLEX
            trial = reflex.applied_to(trial)
            counter[0] += 1
            return safety_check(simulator.run(trial), trial).safe

        return is_safe_at

    def _search(self, simulator: Any, model: Scenario, strategy: EnvelopeStrategy, lo: float,
                counter: list[int]) -> SafeHeight:
        s = self.search
        fast = self._predicate(simulator, model, "fast", strategy, counter)
        accurate = self._predicate(simulator, model, "accurate", strategy, counter)
        found = max_safe_height(fast, lo=lo, hi=s.hi, tol=s.tol)
        return verify_safe_height(found, accurate, lo=lo, hi=s.hi, tol=s.tol)

    def one(self, values: Sequence[float]) -> dict[str, Any]:
        """{strategy: {safe_height, unsafe_height, safe_at_hi, unsafe_at_lo}} of one model,
        and "simulations"."""
        from drake_hopleg.trial.simulate import get_simulator

        model = self.trials.model_config(values)
        simulator = get_simulator(model)  # one diagram for every sampled model
        counter = [0]
        passive = self._search(simulator, model, EnvelopeStrategy("none"), self.search.lo,
                               counter)
        out: dict[str, Any] = {}
        for strategy in self.strategies:
            if strategy.timing == "none":
                out[strategy.name] = _height_record(passive)
                continue
            h0 = passive.height
            if passive.safe_at_hi or (math.isfinite(h0) and h0 >= self.search.hi):
                out[strategy.name] = {**_height_record(passive), "reflex_extends": False}
                continue
            lo = self.search.lo if not math.isfinite(h0) else h0
            found = self._search(simulator, model, strategy, lo, counter)
            if found.unsafe_at_lo and math.isfinite(h0):  # the reflex cannot take over at h0
                out[strategy.name] = {**_height_record(passive), "reflex_extends": False}
            else:
                out[strategy.name] = {**_height_record(found), "reflex_extends": True}
        out["simulations"] = counter[0]
        return out

    def __call__(self, rows: Sequence[Sequence[float]]) -> list[dict[str, Any]]:
        return [self.one(values) for values in rows]


def summarize_heights(heights: Sequence[float | None], *,
                      probability: float = SAFE_PROBABILITY) -> dict[str, Any]:
    """Quantiles of the safe heights [m] (a model with no safe height counts as 0 m) and the
    height safe with `probability` (the (1 - probability) quantile, 'lower' interpolation:
    at least that fraction of the models is safe there)."""
    h = np.array([0.0 if x is None or not math.isfinite(x) else float(x) for x in heights])
    q05, q25, median, q75 = np.percentile(h, [5, 25, 50, 75])
    safe = float(np.quantile(h, 1.0 - probability, method="lower"))
    return {"models": int(h.size), "median": float(median), "q25": float(q25),
            "q75": float(q75), "q05": float(q05), "min": float(h.min()),
            "max": float(h.max()), f"safe_{round(100 * probability)}": safe}


def envelope_under_uncertainty(
    config: Scenario,
    uncertainty: UncertaintyModel,
    strategies: Sequence[EnvelopeStrategy],
    *,
    case: str,
    n: int,
    seed: int,
    search: EnvelopeSearch = EnvelopeSearch(),
    executor: Executor | None = None,
    out_dir: str | Path | None = None,
    chunk: int = 2,
    fresh: bool = False,
    progress: bool = True,
) -> dict[str, Any]:
    """The safe-height distribution of every strategy over n ENVELOPE-stream models (module
    doc), with the current clamp on.

    Returns:
        {"case", "models", "seed", "search", "strategies": {name: `summarize_heights`},
        "nominal": {name: safe height of the nominal model [m]}, "heights": per model
        {strategy: record}, "simulations", "run": chunk statistics}.
    """
    if isinstance(n, bool) or not isinstance(n, int) or n < 1:
        raise ValueError(f"envelope models must be an integer >= 1, got {n!r}")
    clamped = copy.deepcopy(config)
    clamped.controller.current_limit_enabled = True
    trials = ModelDropTrials.from_config(clamped, uncertainty, case=case, fidelity="accurate")
    task = EnvelopeTask(trials, tuple(strategies), search)
    values = uncertainty.sample(n, seed=model_seed(seed, ENVELOPE))
    settings = {"task": repr(trials), "seed": seed, "search": search.__dict__,
                "strategies": [[s.name, list(s.reflex.as_tuple()), s.timing]
                               for s in strategies]}
    heights, run = run_chunks(f"envelope-{case}", task, values, out_dir=out_dir,
                              settings=settings, chunk=chunk, executor=executor, fresh=fresh,
                              progress=progress)
    nominal_values = uncertainty.nominal_values(trials.config())
    nominal = task.one(nominal_values)
    return {"case": case, "models": n, "seed": seed, "search": search.__dict__,
            "strategies": {s.name: summarize_heights([h[s.name]["safe_height"] for h in heights])
                           for s in strategies},
            "nominal": {s.name: nominal[s.name]["safe_height"] for s in strategies},
            "heights": heights, "simulations": sum(h["simulations"] for h in heights),
            "run": run}


def strategy_table(results: Mapping[str, Mapping[str, Any]]) -> list[dict[str, Any]]:
    """One row per (case, strategy): the 95 %-safe, median and quartile heights [cm]."""
    rows = []
    for case, result in results.items():
        for name, summary in result["strategies"].items():
            rows.append({"case": case, "strategy": name,
                         "safe_95_cm": 100 * summary["safe_95"],
                         "median_cm": 100 * summary["median"], "q25_cm": 100 * summary["q25"],
                         "q75_cm": 100 * summary["q75"],
                         "nominal_cm": _cm(result["nominal"][name])})
    return rows


def _cm(height: float | None) -> float:
    return math.nan if height is None or not math.isfinite(height) else 100.0 * height
