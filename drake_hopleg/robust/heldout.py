"""The held-out comparison: reflexes on sampled models that no learner has seen.

The HELDOUT stream (`samples.model_seed(seed, HELDOUT)`) is disjoint from the learning and
re-check streams.  Every sampled model is one task: each strategy's reflex is dropped on it at
the accurate fidelity (`ModelDropTrials`), and the chunks of models are stored as they finish
(`samples.run_chunks`, resumable).  Per strategy the summary gives the distribution of tau*
(median, quartiles, IQR, 90th percentile [N m]), the probability of exceeding each drive limit
of `trial.safety` (link torque, motor torque, current) and of an unsafe or failed drop, and
tau* on the nominal model; the price of robustness is the nominal-model tau* the robust reflex
gives up against the nominal one.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from concurrent.futures import Executor
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from drake_hopleg.landing.reflex import Reflex
from drake_hopleg.robust.drops import LIMITS, ModelDropTrials
from drake_hopleg.robust.samples import HELDOUT, model_seed, run_chunks
from drake_hopleg.robust.uncertainty import UncertaintyModel
from drake_hopleg.scenario import Scenario

__all__ = ["HeldoutTask", "compare_heldout", "heldout_models", "summarize_outcomes"]

_KEEP = ("reward", "failed", "tau_max", "peak_motor_torque", "peak_current", "safe",
         *(f"over_{limit}" for limit in LIMITS))


def heldout_models(uncertainty: UncertaintyModel, n: int, *, seed: int) -> np.ndarray:
    """The n held-out models of run seed `seed` (the HELDOUT stream), (n, d)."""
    return uncertainty.sample(n, seed=model_seed(seed, HELDOUT))


@dataclass(frozen=True)
class HeldoutTask:
    """Every strategy's reflex on each model of a chunk: {strategy: outcome} per model."""

    trials: ModelDropTrials
    reflexes: tuple[tuple[str, Reflex], ...]

    def __call__(self, rows: Sequence[Sequence[float]]) -> list[dict[str, Any]]:
        out = []
        for values in rows:
            outcomes = self.trials(values, [reflex for _, reflex in self.reflexes])
            out.append({name: {key: outcome[key] for key in _KEEP}
                        for (name, _), outcome in zip(self.reflexes, outcomes, strict=True)})
        return out


def _nan_if_none(value: Any) -> float:
    return math.nan if value is None else float(value)


def summarize_outcomes(outcomes: Sequence[Mapping[str, Any]]) -> dict[str, Any]:
    """The distribution of one strategy's outcomes over the models: tau* median, q25, q75,
    IQR, p90 [N m] (failed drops excluded), P(over each limit), P(unsafe), P(failed) [-]."""
    tau = np.array([_nan_if_none(o["tau_max"]) for o in outcomes if not o["failed"]])
    tau = tau[np.isfinite(tau)]
    n = len(outcomes)
    q25, median, q75, p90 = (np.percentile(tau, [25, 50, 75, 90]) if tau.size
                             else (math.nan,) * 4)
    summary = {"models": n, "tau_median": float(median), "tau_q25": float(q25),
               "tau_q75": float(q75), "tau_iqr": float(q75 - q25), "tau_p90": float(p90),
               "p_unsafe": sum(not o["safe"] for o in outcomes) / n,
               "p_failed": sum(bool(o["failed"]) for o in outcomes) / n,
               "mean_reward": float(np.mean([o["reward"] for o in outcomes]))}
    for limit in LIMITS:
        summary[f"p_over_{limit}"] = sum(bool(o[f"over_{limit}"]) for o in outcomes) / n
    return summary


def compare_heldout(
    config: Scenario,
    uncertainty: UncertaintyModel,
    reflexes: Mapping[str, Reflex],
    *,
    case: str,
    n: int,
    seed: int,
    executor: Executor | None = None,
    out_dir: str | Path | None = None,
    chunk: int = 8,
    fresh: bool = False,
    progress: bool = True,
) -> dict[str, Any]:
    """Compares `reflexes` on the n held-out models of `config` (module doc).

    Args:
        config: the nominal scenario (its trigger applies to every reflex).
        uncertainty: the distribution of the models.
        reflexes: strategy name -> reflex (e.g. "none", "nominal", "robust").
        case: a label for the chunk files.
        n: held-out models [-]; seed: the run seed (HELDOUT stream) [-].
        executor: None (in-process) or an executor.
        out_dir: the folder of the chunk files (None: not stored).
        chunk: models per task [-]; fresh: recompute stored chunks.
        progress: a tqdm bar.

    Returns:
        {"case", "models", "seed", "strategies": {name: summary (`summarize_outcomes`) +
        "nominal_tau" [N m] + "reflex"}, "price_of_robustness" [N m] (nominal-model tau* of
        "robust" minus that of "nominal", when both are given), "outcomes": per model
        {strategy: outcome}, "run": chunk statistics}.
    """
    if isinstance(n, bool) or not isinstance(n, int) or n < 1:
        raise ValueError(f"heldout models must be an integer >= 1, got {n!r}")
    from drake_hopleg.robust.drops import simulate_on_model
    from drake_hopleg.trial.simulate import DropSimulator

    trials = ModelDropTrials.from_config(config, uncertainty, case=case, fidelity="accurate")
    pairs = tuple((name, reflex) for name, reflex in reflexes.items())
    values = heldout_models(uncertainty, n, seed=seed)
    settings = {"task": repr(trials), "seed": seed,
                "reflexes": {name: list(reflex.as_tuple()) for name, reflex in pairs}}
    outcomes, run = run_chunks(f"heldout-{case}", HeldoutTask(trials, pairs), values,
                               out_dir=out_dir, settings=settings, chunk=chunk,
                               executor=executor, fresh=fresh, progress=progress)
    nominal = trials.config()
    simulator = DropSimulator(nominal)
    strategies = {}
    for name, reflex in pairs:
        summary = summarize_outcomes([o[name] for o in outcomes])
        summary["nominal_tau"] = simulate_on_model(simulator, nominal, reflex)["tau_max"]
        summary["reflex"] = list(reflex.as_tuple())
        strategies[name] = summary
    price = math.nan
    if "robust" in strategies and "nominal" in strategies:
        price = strategies["robust"]["nominal_tau"] - strategies["nominal"]["nominal_tau"]
    return {"case": case, "models": n, "seed": seed, "strategies": strategies,
            "price_of_robustness": price, "outcomes": outcomes, "run": run}
