"""Robust reflex learning: the reflex that does best over sampled models, not on one.

The robust score of a reflex x over K sampled models m_1..m_K is a risk measure of its rewards
r(x; m_k) (`RiskMeasure`): their mean (the expected reward) or their CVaR at level alpha (the
mean of the worst alpha-fraction; alpha = 1 is the mean).  `run_robust_learning` is the learning
loop of `learning.runner` with one change: every round draws K fresh models from the LEARNING
stream (`samples.model_seed(seed, LEARNING, round)`) and every candidate of the round is scored
on the *same* K models (common random numbers: two candidates of a round differ only by their
reflex, never by their luck), then the optimizer is told the robust scores.

    trials = ModelDropTrials.for_case("rigid", uncertainty)         # the sampled-model drops
    run = run_robust_learning(trials, uncertainty, space, optimizer, settings=settings)
    checked = recheck_robust(run, trials, uncertainty, settings=settings)   # accurate, CRN

Each (model, round) is one task on the executor (the round's candidates are simulated one
after another on one diagram built for that model), so a round of K models runs K-wide on any
executor of `learning.make_executor`, a Dask cluster included.  The records are those of
`learning.runner` (checkpointed atomically after every round with `learning.checkpoint`, so a
resumed run reproduces an uninterrupted one bit for bit); a record's reward is its robust score,
its metrics hold the mean, CVaR and worst reward and the median/worst tau* over the round's
models.  Multi-fidelity as in `landing.recheck`: the search runs at "fast"; the best candidates
(`recheck_candidates`) are simulated again at "accurate" on RECHECK-stream models, the same for
all, and the reported reflex is the accurate robust best.
"""

from __future__ import annotations

import dataclasses
import hashlib
import math
import time
from collections.abc import Callable, Mapping, Sequence
from concurrent.futures import Executor
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from drake_hopleg.learning.checkpoint import (
    check_resume_settings,
    load_checkpoint,
    write_checkpoint,
)
from drake_hopleg.learning.modes import Mode, extract_modes
from drake_hopleg.learning.optimizer import Optimizer
from drake_hopleg.learning.policy import PolicySpace
from drake_hopleg.robust.samples import LEARNING, RECHECK, gather, model_seed

__all__ = [
    "RISK_MEASURES",
    "ModelSampler",
    "RiskMeasure",
    "RobustLearningResult",
    "RobustRecheck",
    "RobustSettings",
    "recheck_robust",
    "run_robust_learning",
    "within_round_advantage",
]

RISK_MEASURES = ("mean", "cvar")

# ModelTrials(values, params_list) -> one outcome {"reward", "failed", ...} per params: the
# candidates of a round on one sampled model (values in the order of the model's names).
ModelTrials = Callable[[Sequence[float], Sequence[Mapping[str, float]]], list[Mapping[str, Any]]]


class ModelSampler(Protocol):
    """What the loop needs of an uncertainty model (`robust.uncertainty.UncertaintyModel`)."""

    @property
    def names(self) -> tuple[str, ...]: ...

    def sample(self, n: int, *, seed: int) -> np.ndarray: ...


def _is_int(value: Any) -> bool:
    return not isinstance(value, bool) and isinstance(value, int | np.integer)


@dataclass(frozen=True)
class RiskMeasure:
    """The robust score of a reflex from its rewards on K models.

    "mean": (1/K) sum r_k.  "cvar": CVaR_alpha of the reward's lower tail, the mean of the
    worst alpha K rewards (a fractional last one weighted by its fraction; alpha K < 1: the
    worst reward), so alpha = 1 is the mean and alpha -> 0 the worst case.

    Args:
        measure: "mean" or "cvar".
        alpha: the CVaR level, in (0, 1] [-] (unused by "mean").
    """

    measure: str = "cvar"
    alpha: float = 0.1

    def __post_init__(self) -> None:
        if self.measure not in RISK_MEASURES:
            raise ValueError(f"robust risk must be one of {', '.join(RISK_MEASURES)}, got "
                             f"{self.measure!r}")
        if isinstance(self.alpha, bool) or not isinstance(self.alpha, int | float) or not (
                0.0 < self.alpha <= 1.0):
            raise ValueError(f"robust cvar_alpha must be in (0, 1], got {self.alpha!r}")

    def __call__(self, rewards: Sequence[float]) -> float:
        r = np.sort(np.asarray(rewards, dtype=float))
        if r.size == 0:
            raise ValueError("RiskMeasure: no rewards")
        if self.measure == "mean":
            return float(np.mean(r))
        return cvar(r, self.alpha)

    def describe(self) -> str:
        return "mean" if self.measure == "mean" else f"CVaR {100 * self.alpha:g} %"


def cvar(rewards: Sequence[float], alpha: float) -> float:
    """CVaR_alpha of the lower tail of `rewards`: the mean of the worst alpha-fraction."""
    r = np.sort(np.asarray(rewards, dtype=float))
    mass = alpha * r.size
    whole = int(math.floor(mass + 1e-9))
    if whole >= r.size:
        return float(np.mean(r))
    if mass < 1.0:
        return float(r[0])
    fraction = mass - whole
    return float((np.sum(r[:whole]) + fraction * r[whole]) / mass)


@dataclass(frozen=True)
class RobustSettings:
    """The robust learning run.

    Attributes:
        trials: candidate reflexes tried (each on models_per_round models) [-].
        batch: candidates per round (they share the round's models) [-].
        models_per_round: K, the sampled models of every round [-].
        risk: the risk measure, "mean" or "cvar".
        cvar_alpha: the CVaR level in (0, 1] [-].
        seed: the optimizer's seed and the model streams' seed [-].
        recheck_top: the best candidates re-checked at the accurate fidelity [-] (0: none).
        recheck_models: models of the accurate re-check (RECHECK stream) [-].
    """

    trials: int = 150
    batch: int = 10
    models_per_round: int = 16
    risk: str = "cvar"
    cvar_alpha: float = 0.1
    seed: int = 0
    recheck_top: int = 5
    recheck_models: int = 32

    def __post_init__(self) -> None:
        for name, lowest in (("trials", 1), ("batch", 1), ("models_per_round", 1),
                             ("seed", 0), ("recheck_top", 0), ("recheck_models", 1)):
            value = getattr(self, name)
            if not _is_int(value) or value < lowest:
                raise ValueError(f"robust {name} must be an integer >= {lowest}, got {value!r}")
        if self.batch > self.trials:
            raise ValueError(f"robust batch must be <= trials ({self.trials}), got {self.batch}")
        RiskMeasure(self.risk, self.cvar_alpha)  # validates both

    @property
    def risk_measure(self) -> RiskMeasure:
        return RiskMeasure(self.risk, self.cvar_alpha)

    def as_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


@dataclass
class RobustLearningResult:
    """The outcome of `run_robust_learning` (records as `learning.LearningResult`'s).

    Attributes:
        records: one per candidate; reward = its robust score [-].
        best_params, best_score, best_trial: the best candidate by robust score.
        modes: its distinct near-optimal candidates (`extract_modes`).
        round_seeds: the model-sampling seed of every round [-].
        elapsed_s: wall time of this call [s]; resumed_trials: candidates loaded.
        simulations: model trials simulated by this call [-].
    """

    records: list[dict[str, Any]]
    best_params: dict[str, float]
    best_score: float
    best_trial: int
    modes: list[Mode]
    round_seeds: list[int]
    elapsed_s: float
    resumed_trials: int
    simulations: int


def _model_task(trials: ModelTrials, values: Sequence[float],
                params: Sequence[Mapping[str, float]]) -> list[Mapping[str, Any]]:
    return trials(values, params)


def _score_round(outcomes: Sequence[Sequence[Mapping[str, Any]]], n: int,
                 risk: RiskMeasure) -> list[tuple[float, bool, str, dict[str, Any]]]:
    """(score, failed, reason, metrics) per candidate from outcomes[model][candidate]."""
    scored = []
    for i in range(n):
        per_model = [outcome[i] for outcome in outcomes]
        rewards = [0.0 if o["failed"] or not math.isfinite(float(o["reward"]))
                   else float(o["reward"]) for o in per_model]
        failed_models = sum(bool(o["failed"]) for o in per_model)
        tau = [float(o["tau_max"]) for o in per_model
               if o.get("tau_max") is not None and math.isfinite(float(o["tau_max"]))]
        failed = failed_models == len(per_model)
        reasons = sorted({str(o.get("reason") or "") for o in per_model if o["failed"]})
        metrics = {"mean_reward": float(np.mean(rewards)), "cvar_reward": cvar(rewards, 0.1),
                   "worst_reward": float(min(rewards)), "failed_models": failed_models,
                   "models": len(per_model),
                   "tau_max_median": float(np.median(tau)) if tau else None,
                   "tau_max_worst": float(max(tau)) if tau else None}
        score = 0.0 if failed else risk(rewards)
        scored.append((score, failed, "; ".join(r for r in reasons if r)[:500], metrics))
    return scored


def _describe(trials: ModelTrials) -> str:
    text = repr(trials)
    return text if len(text) <= 300 else hashlib.sha256(text.encode()).hexdigest()


def _model_digest(model: ModelSampler) -> str:
    return hashlib.sha256(repr(model).encode("utf-8")).hexdigest()[:16]


def run_robust_learning(
    trials: ModelTrials,
    model: ModelSampler,
    space: PolicySpace,
    optimizer: Optimizer,
    *,
    settings: RobustSettings,
    executor: Executor | None = None,
    checkpoint_path: str | Path | None = None,
    resume: bool = False,
    progress: bool = True,
) -> RobustLearningResult:
    """Learns the reflex of the best robust score (module doc).

    Args:
        trials: the model trials (picklable; e.g. `ModelDropTrials`).
        model: the uncertainty model the rounds sample from.
        space: the policy space of the optimizer's unit cube.
        optimizer: a fresh optimizer of dimension space.dim (seeded by the caller).
        settings: trials, batch, models per round, risk, seed.
        executor: None (in-process) or an executor; the results do not depend on it.
        checkpoint_path: JSON checkpoint rewritten atomically after every round.
        resume: continue from checkpoint_path (its settings must match).
        progress: a tqdm bar over the candidates.

    Returns:
        A `RobustLearningResult`.

    Raises:
        ValueError: a space/optimizer mismatch, or every candidate failed on every model.
        CheckpointError: a corrupt or mismatched checkpoint (before any trial).
    """
    from tqdm.auto import tqdm

    if optimizer.dim != space.dim:
        raise ValueError(f"optimizer.dim={optimizer.dim} does not match space.dim={space.dim}")
    start = time.perf_counter()
    risk = settings.risk_measure
    run_settings = {
        "objective": (f"robust({_describe(trials)}, model_sha256={_model_digest(model)}, "
                      f"models_per_round={settings.models_per_round}, risk={risk.measure}, "
                      f"cvar_alpha={settings.cvar_alpha!r}, model_seed={settings.seed})"),
        "space": space.to_dict(), "optimizer": optimizer.name,
        "optimizer_settings": optimizer.settings(), "seed": optimizer.seed,
        "batch": settings.batch, "trials": settings.trials}
    import json

    run_settings = json.loads(json.dumps(run_settings))
    path = None if checkpoint_path is None else Path(checkpoint_path)
    records: list[dict[str, Any]] = []
    if path is not None and path.exists():
        if not resume:
            raise FileExistsError(f"checkpoint {path} already exists; resume it or remove it")
        data = load_checkpoint(path)
        check_resume_settings(path, data["settings"], run_settings, len(data["records"]))
        records = data["records"]
        optimizer.load_state_dict(data["optimizer_state"])
    resumed = len(records)
    simulations = 0
    round_seeds = [model_seed(settings.seed, LEARNING, r)
                   for r in range(math.ceil(settings.trials / settings.batch))]
    with tqdm(total=settings.trials, initial=resumed, unit="candidate", desc="robust",
              disable=not progress, dynamic_ncols=True) as bar:
        while len(records) < settings.trials:
            n = min(settings.batch, settings.trials - len(records))
            round_index = len(records) // settings.batch
            models = model.sample(settings.models_per_round, seed=round_seeds[round_index])
            u = optimizer.ask(n)
            params = [space.params_from_unit(row) for row in u]
            outcomes = gather(_model_task, [(trials, [float(x) for x in values], params)
                                            for values in models], executor=executor)
            simulations += n * len(models)
            scored = _score_round(outcomes, n, risk)
            new = [{"trial": len(records) + i, "round": round_index, "params": params[i],
                    "u": [float(x) for x in u[i]], "reward": float(score), "failed": failed,
                    "reason": reason, "attempts": 1, "metrics": metrics}
                   for i, (score, failed, reason, metrics) in enumerate(scored)]
            optimizer.tell(u, [r["reward"] for r in new], failed=[r["failed"] for r in new])
            records.extend(new)
            if path is not None:
                write_checkpoint(path, settings=run_settings,
                                 optimizer_state=optimizer.state_dict(), records=records)
            bar.update(n)
            best = max(r["reward"] for r in records)
            bar.set_postfix({"best": f"{best:.4f}"}, refresh=False)
    valid = [i for i, r in enumerate(records) if not r["failed"]]
    if not valid:
        raise ValueError(f"robust learning: all {len(records)} candidates failed on every model")
    best = valid[int(np.argmax([records[i]["reward"] for i in valid]))]
    u = np.array([r["u"] for r in records], dtype=float).reshape(-1, space.dim)
    modes = extract_modes(u, np.array([r["reward"] for r in records]),
                          failed=np.array([r["failed"] for r in records], dtype=bool))
    return RobustLearningResult(
        records=records, best_params=dict(records[best]["params"]),
        best_score=float(records[best]["reward"]), best_trial=best, modes=modes,
        round_seeds=round_seeds, elapsed_s=time.perf_counter() - start,
        resumed_trials=resumed, simulations=simulations)


@dataclass(frozen=True)
class RobustRecheck:
    """The accurate re-check of a robust run's best candidates on common RECHECK models.

    Attributes:
        rows: per candidate: trial, params, explored score, accurate score, mean, CVaR 10 %,
            worst reward, failed models, rank (1 = best accurate score).
        best_params: the parameters of rank 1.
        best_score: its accurate robust score [-].
        models: the number of re-check models [-].
        elapsed_s: wall time [s].
    """

    rows: tuple[dict[str, Any], ...]
    best_params: dict[str, float]
    best_score: float
    models: int
    elapsed_s: float


@dataclass(frozen=True)
class _RecheckTask:
    """The candidates `params` on each model of a chunk (`samples.run_chunks`)."""

    trials: Any
    params: tuple[dict[str, float], ...]

    def __call__(self, rows: Sequence[Sequence[float]]) -> list[list[Mapping[str, Any]]]:
        return [list(self.trials(values, list(self.params))) for values in rows]


def within_round_advantage(records: Sequence[Mapping[str, Any]]) -> list[float]:
    """Each record's robust score minus the mean score of its round [-].

    Scores of one round share their models (common random numbers), so their differences
    measure the reflexes; scores of different rounds also differ by the luck of the round's
    models (a round of soft floors scores every reflex high).  Ranking by the advantage keeps
    a lucky round from filling the re-check with its reflexes, good or not.
    """
    by_round: dict[int, list[float]] = {}
    for record in records:
        by_round.setdefault(int(record["round"]), []).append(float(record["reward"]))
    means = {r: float(np.mean(v)) for r, v in by_round.items()}
    return [float(record["reward"]) - means[int(record["round"])] for record in records]


def recheck_robust(result: RobustLearningResult, trials: Any, model: ModelSampler, *,
                   settings: RobustSettings, fidelity: str = "accurate",
                   executor: Executor | None = None, out_dir: str | Path | None = None,
                   name: str = "recheck",
                   extra: Sequence[Mapping[str, float]] = ()) -> RobustRecheck:
    """Simulates the best candidates of `result` again with `trials.at(fidelity)` on
    `settings.recheck_models` RECHECK-stream models, the same for every candidate, and ranks
    them by their robust score there.

    The candidates (`landing.recheck.recheck_candidates`): the `settings.recheck_top` best by
    explored score with the best modes, and the `settings.recheck_top` best by advantage within
    their round (`within_round_advantage`); plus `extra` parameter sets (e.g. the nominal
    reflex, so that the robust choice is never worse than it on the re-check models), listed
    with trial -1.  With `out_dir` every model's outcomes are stored as a chunk file
    ``<name>-<index>.json`` (`samples.run_chunks`) and a repeated call loads them.
    """
    from drake_hopleg.landing.recheck import recheck_candidates
    from drake_hopleg.robust.samples import run_chunks

    start = time.perf_counter()
    top = max(1, settings.recheck_top)
    chosen = [position for position, _ in recheck_candidates(result.records, result.modes,
                                                             top=top)]
    advantage = within_round_advantage(result.records)
    shadow = [{**record, "reward": 1.0 + a, "failed": record["failed"]}
              for record, a in zip(result.records, advantage, strict=True)]
    chosen += [position for position, _ in recheck_candidates(shadow, top=top)
               if position not in chosen]
    params = [dict(result.records[position]["params"]) for position in chosen]
    params += [dict(p) for p in extra]
    trial_of = [int(result.records[position]["trial"]) for position in chosen]
    trial_of += [-1] * len(extra)
    explored = [float(result.records[position]["reward"]) for position in chosen]
    explored += [math.nan] * len(extra)
    models = model.sample(settings.recheck_models, seed=model_seed(settings.seed, RECHECK))
    checked = trials.at(fidelity)
    outcomes, _ = run_chunks(name, _RecheckTask(checked, tuple(params)), models,
                             out_dir=out_dir, settings={"trials": repr(checked),
                                                        "params": params},
                             chunk=1, executor=executor, progress=False)
    scored = _score_round(outcomes, len(params), settings.risk_measure)
    order = sorted(range(len(params)), key=lambda i: (-scored[i][0], i))
    rank = {i: r for r, i in enumerate(order, start=1)}
    rows = []
    for i in range(len(params)):
        score, failed, _reason, metrics = scored[i]
        rows.append({"trial": trial_of[i], **params[i], "explored_score": explored[i],
                     "score": score, "failed": failed, **metrics, "rank": rank[i]})
    best = order[0]
    return RobustRecheck(rows=tuple(rows), best_params=params[best],
                         best_score=scored[best][0], models=len(models),
                         elapsed_s=time.perf_counter() - start)
