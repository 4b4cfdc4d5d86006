"""The generic episodic learning loop (no Drake): ask, evaluate in parallel, tell, checkpoint.

`run_learning` evaluates trials in rounds of `batch` candidates:

    u = optimizer.ask(batch)                        # unit coordinates
    params = space.params_from_unit(u_i)            # physical values, {name: value}
    outcome = objective(params)                     # {"reward": R, "failed": bool, ...metrics}
    optimizer.tell(u, rewards, failed=...)          # failed trials are told as R = 0
    checkpoint <- optimizer state + all records     # atomic JSON, after every round

The objective is a picklable top-level callable, evaluated serially in-process (executor=None),
or through any `concurrent.futures.Executor`: a `ProcessPoolExecutor`, or a Dask
`distributed.Client(...).get_executor()` (see `parallel.make_executor`).  Records are assembled
in submission order and the optimizer only sees complete rounds, so serial, process-pool and Dask
runs with the same seed give identical records (for a deterministic objective).

Failures.  An objective that raises, a worker that dies (`BrokenProcessPool`, Dask's
`KilledWorker`...), or a trial that has not returned after `trial_timeout_s` costs one attempt;
the trial is retried (alone, so that a crashing trial cannot take innocent ones down with it) up
to `max_retries` times and then recorded as failed with reward 0 and the reason.  A broken
`ProcessPoolExecutor` is replaced by a fresh one of the same size (owned and shut down by the
runner); so is a pool whose worker hangs in a trial (its workers are killed).  Trials are never
silently dropped.  The best trial is the best valid (not failed) one; a run in which every
trial failed ends with `NoValidTrialError` (its checkpoint holds the trials).  A Dask cluster
that has had no worker for its `no_worker_timeout_s` ends the run with `ClusterError`; the
checkpoint then holds every complete round and resumes.

Checkpoint and resume.  With `checkpoint_path`, the file holds the settings (space bounds,
optimizer name and settings, seed, batch, trials, objective name), the optimizer state (with its
RNG state), every trial record and a content hash, rewritten atomically after every round
(`checkpoint`; every record is validated on load, before any trial runs).  `resume=True`
continues from it after a kill: the settings must match (CheckpointError naming the
differences; the file is not modified), except `trials`, which may be raised to extend a run.
Resuming reproduces the records of an uninterrupted run bit for bit, provided the interrupted
run had completed a whole number of rounds (always true for a kill; for a deliberately truncated
run, choose `trials` as a multiple of `batch`).  RLPF's sigma schedule uses the optimizer's own
`budget` setting, so a run truncated with a small `trials` and extended later follows the
schedule of the full budget.
"""

from __future__ import annotations

import json
import math
import os
import time
from collections.abc import Callable, Mapping, Sequence
from concurrent.futures import Executor, Future, ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from drake_hopleg.learning.checkpoint import (
    CHECKPOINT_FORMAT,
    CheckpointError,
    check_resume_settings,
    load_checkpoint,
    write_checkpoint,
)
from drake_hopleg.learning.modes import Mode, extract_modes
from drake_hopleg.learning.optimizers import Optimizer
from drake_hopleg.learning.parallel import (
    ClusterError,
    replacement_pool,
    shutdown_now,
    wait_futures,
)
from drake_hopleg.learning.policy import PolicySpace

__all__ = [
    "CHECKPOINT_FORMAT",
    "TRIAL_TIMEOUT_S",
    "CheckpointError",
    "ClusterError",
    "LearningResult",
    "NoValidTrialError",
    "load_checkpoint",
    "run_learning",
]

TRIAL_TIMEOUT_S = 900.0  # s; one drop takes about a second
_RESERVED_KEYS = ("reward", "failed", "reason")
_MAX_REASON_CHARS = 500

Objective = Callable[[dict[str, float]], Mapping[str, Any]]


class NoValidTrialError(ValueError):
    """Every trial of a learning run failed: there is no best policy to report.

    Attributes:
        records: the failed trials' records (as in `LearningResult.records`).
    """

    def __init__(self, message: str, records: Sequence[Mapping[str, Any]] = ()) -> None:
        super().__init__(message)
        self.records = list(records)


@dataclass
class LearningResult:
    """The outcome of `run_learning`.

    Attributes:
        records: one dict per trial, in trial order, with keys "trial", "round", "params"
            ({name: physical value}), "u" (unit coordinates), "reward", "failed", "reason",
            "attempts" and "metrics" (the objective's extra scalar outputs).
        best_params: physical parameters of the best valid (not failed) trial (first one on
            ties).
        best_reward: its reward.
        best_trial: its trial index.
        modes: the distinct near-optimal policies (see `modes.extract_modes`).
        mode_params: the physical parameters of each mode, same order.
        elapsed_s: wall-clock time of this call [s] (the resumed part only, after a resume).
        resumed_trials: number of trials loaded from the checkpoint (0 for a fresh run).
    """

    records: list[dict[str, Any]]
    best_params: dict[str, float]
    best_reward: float
    best_trial: int
    modes: list[Mode]
    mode_params: list[dict[str, float]]
    elapsed_s: float
    resumed_trials: int = 0
    space: PolicySpace | None = field(default=None, repr=False)

    @property
    def best_record(self) -> dict[str, Any]:
        """The record of the best trial."""
        return self.records[self.best_trial]


# --- evaluation -----------------------------------------------------------------------------


def _invoke(objective: Objective, params: dict[str, float], attempt: int) -> Mapping[str, Any]:
    """Runs one trial (in a worker).  `attempt` makes every retry a distinct task for Dask."""
    del attempt
    return objective(params)


def _describe_error(error: BaseException) -> str:
    text = f"{type(error).__name__}: {error}".strip()
    return text if len(text) <= _MAX_REASON_CHARS else text[: _MAX_REASON_CHARS - 3] + "..."


class _Evaluator:
    """Evaluates rounds of trials serially or through an executor, with retries and a bounded
    wait for every trial."""

    def __init__(self, objective: Objective, executor: Executor | None, max_retries: int,
                 timeout_s: float | None) -> None:
        self.objective = objective
        self.executor = executor
        self.max_retries = max_retries
        self.timeout_s = timeout_s
        self.owned_executors: list[Executor] = []

    def close(self, *, now: bool = False) -> None:
        for executor in self.owned_executors:
            if now:
                shutdown_now(executor)
            else:
                executor.shutdown(wait=True)

    def _replace_pool(self, *, hung: bool = False) -> None:
        old = self.executor
        # `_broken` (CPython) is False while the pool works; a failure of an earlier pool
        # reported after its replacement must not replace the healthy one again.
        if not isinstance(old, ProcessPoolExecutor):
            return
        if not hung and getattr(old, "_broken", True) is False:
            return
        if hung:  # a worker stuck in a trial: stop the whole pool, its other trials retry
            shutdown_now(old)
        else:
            old.shutdown(wait=False)
        self.executor = replacement_pool(old)
        self.owned_executors.append(self.executor)

    def _submit(self, params: dict[str, float], attempt: int) -> Future | BaseException:
        try:
            return self.executor.submit(_invoke, self.objective, params, attempt)
        except Exception as error:  # e.g. BrokenProcessPool, RuntimeError after shutdown
            return error

    def _result(self, future: Future | BaseException) -> tuple[Mapping[str, Any] | None, str]:
        if isinstance(future, BaseException):
            error: BaseException = future
        else:
            done, _ = wait_futures(self.executor, [future], timeout_s=self.timeout_s)
            if not done:
                future.cancel()
                self._replace_pool(hung=True)
                return None, f"TimeoutError: no result after {self.timeout_s:g} s"
            try:
                return future.result(), ""
            except Exception as caught:
                error = caught
        if isinstance(error, BrokenProcessPool):
            self._replace_pool()
        return None, _describe_error(error)

    def _run_once(self, params: dict[str, float], attempt: int) -> tuple[Mapping | None, str]:
        if self.executor is None:
            try:
                return _invoke(self.objective, params, attempt), ""
            except Exception as error:
                return None, _describe_error(error)
        return self._result(self._submit(params, attempt))

    def evaluate(self, batch: list[dict[str, float]]) -> list[tuple[Mapping | None, str, int]]:
        """Returns (outcome or None, last error, attempts) per trial, in submission order."""
        if self.executor is None:
            first = [self._run_once(params, 0) for params in batch]
        else:
            futures = [self._submit(params, 0) for params in batch]
            first = [self._result(future) for future in futures]
        results = []
        for params, (outcome, error) in zip(batch, first, strict=True):
            attempts = 1
            while outcome is None and attempts <= self.max_retries:
                outcome, error = self._run_once(params, attempts)
                attempts += 1
            results.append((outcome, error, attempts))
        return results


def _scalar(key: str, value: Any) -> bool | int | float | str | None:
    """A metric as stored in a record: a scalar, with NaN and infinities as None (strict JSON,
    so that a record read back from the checkpoint equals the one computed)."""
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if value is None or isinstance(value, bool | int | float | str):
        return value
    raise TypeError(
        f"objective metric {key!r} must be a scalar (bool, int, float, str or None), "
        f"got {type(value).__name__}"
    )


def _make_record(
    *,
    trial: int,
    round_index: int,
    u: np.ndarray,
    params: dict[str, float],
    outcome: Mapping[str, Any] | None,
    error: str,
    attempts: int,
) -> dict[str, Any]:
    """Normalizes one objective outcome (or failure) into a JSON-serializable record."""
    record: dict[str, Any] = {
        "trial": trial,
        "round": round_index,
        "params": params,
        "u": [float(x) for x in u],
        "reward": 0.0,
        "failed": True,
        "reason": "",
        "attempts": attempts,
        "metrics": {},
    }
    if outcome is None:
        record["reason"] = f"error after {attempts} attempt(s): {error}"
        return record
    if not isinstance(outcome, Mapping) or "reward" not in outcome or "failed" not in outcome:
        record["reason"] = (
            "invalid objective output (need a dict with 'reward' and 'failed'): "
            f"{str(outcome)[:200]}"
        )
        return record
    record["metrics"] = {
        str(key): _scalar(str(key), value)
        for key, value in outcome.items()
        if key not in _RESERVED_KEYS
    }
    reason = outcome.get("reason", "")
    record["reason"] = "" if reason is None else str(reason)
    try:
        reward = float(outcome["reward"])
    except (TypeError, ValueError):
        reward = math.nan
    failed = bool(outcome["failed"])
    if not failed and not (math.isfinite(reward) and reward >= 0.0):
        record["reason"] = f"invalid reward {outcome['reward']!r} (must be finite and >= 0)"
        return record
    record["failed"] = failed
    record["reward"] = 0.0 if failed else reward
    return record


# --- checkpoint -----------------------------------------------------------------------------


def _objective_name(objective: Objective) -> str:
    """Identifies the objective in the checkpoint: its `checkpoint_identity` (what its
    results depend on, e.g. a configuration's content hash, not the name it was given), else
    its own repr() if its class defines one (e.g. `ProblemObjective('C1', ...)`), else the
    qualified name of the function or class."""
    identity = getattr(objective, "checkpoint_identity", None)
    if isinstance(identity, str):
        return identity
    if not hasattr(objective, "__qualname__") and type(objective).__repr__ is not object.__repr__:
        return repr(objective)
    target = objective if hasattr(objective, "__qualname__") else type(objective)
    return f"{getattr(target, '__module__', '?')}.{getattr(target, '__qualname__', '?')}"


def _settings(
    objective: Objective, space: PolicySpace, optimizer: Optimizer, trials: int, batch: int
) -> dict[str, Any]:
    return json.loads(
        json.dumps(
            {
                "objective": _objective_name(objective),
                "space": space.to_dict(),
                "optimizer": optimizer.name,
                "optimizer_settings": optimizer.settings(),
                "seed": optimizer.seed,
                "batch": batch,
                "trials": trials,
            }
        )
    )


# --- the loop -------------------------------------------------------------------------------


def _check_positive_int(name: str, value: Any) -> int:
    if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < 1:
        raise ValueError(f"{name} must be an integer >= 1, got {value!r}")
    return int(value)


def run_learning(
    objective: Objective,
    space: PolicySpace,
    optimizer: Optimizer,
    *,
    trials: int,
    batch: int = 1,
    executor: Executor | None = None,
    checkpoint_path: str | os.PathLike | None = None,
    resume: bool = False,
    progress: bool = True,
    max_retries: int = 1,
    trial_timeout_s: float | None = TRIAL_TIMEOUT_S,
    mode_keep_fraction: float = 0.9,
    mode_radius: float = 0.1,
) -> LearningResult:
    """Runs episodic policy search: `trials` evaluations of `objective`, in rounds of `batch`.

    Args:
        objective: picklable callable {param_name: physical value} -> dict with "reward"
            (float >= 0, normally in [0, 1]), "failed" (bool) and optional extra scalar metrics
            ("tau_max", "impact_time", "reason", ...).  Failed trials are recorded, and told to
            the optimizer, with reward 0.
        space: the policy space (names, bounds) the optimizer's unit cube maps onto.
        optimizer: a fresh optimizer with optimizer.dim == space.dim (its state is replaced by
            the checkpoint's on resume).
        trials: total number of trials, including those of a resumed checkpoint.
        batch: trials per round (evaluated concurrently by the executor); 1 <= batch <= trials.
        executor: None (serial, in-process) or a concurrent.futures.Executor (process pool,
            Dask client executor, see `parallel.make_executor`).
        checkpoint_path: JSON checkpoint rewritten atomically after every round (None: none).
        resume: continue from `checkpoint_path` if it exists (a missing file starts afresh).
            Without resume an existing checkpoint is an error (it is never overwritten).
        progress: show a tqdm progress bar (trials, best reward, best tau_max, trials/s).
        max_retries: extra attempts for a trial whose evaluation raised, whose worker died, or
            that timed out.
        trial_timeout_s: the longest wait for one trial's result from an executor [s] (None:
            no limit); a trial evaluated in-process (executor=None) cannot be interrupted.
        mode_keep_fraction: `extract_modes` keep_fraction [-].
        mode_radius: `extract_modes` radius [unit coordinates].

    Returns:
        A LearningResult with all records, the best trial, the modes and the elapsed time.

    Raises:
        ValueError: bad trials/batch/max_retries/trial_timeout_s, or a space/optimizer mismatch.
        CheckpointError (a ValueError): a corrupt, edited or mismatched checkpoint, found before
            any trial runs (the checkpoint file is left unchanged).
        ClusterError: the Dask cluster lost every worker (the checkpoint holds every complete
            round and resumes).
        NoValidTrialError (a ValueError): every trial failed, so there is no best policy (the
            checkpoint, if any, holds every trial).
    """
    trials = _check_positive_int("trials", trials)
    batch = _check_positive_int("batch", batch)
    if batch > trials:
        raise ValueError(f"batch must be <= trials, got batch={batch} > trials={trials}")
    if isinstance(max_retries, bool) or not isinstance(max_retries, int) or max_retries < 0:
        raise ValueError(f"max_retries must be an integer >= 0, got {max_retries!r}")
    if trial_timeout_s is not None and not (
            isinstance(trial_timeout_s, int | float) and 0.0 < trial_timeout_s < math.inf):
        raise ValueError(f"trial_timeout_s must be None or a finite number > 0 s, got "
                         f"{trial_timeout_s!r}")
    if optimizer.dim != space.dim:
        raise ValueError(
            f"optimizer.dim={optimizer.dim} does not match space.dim={space.dim} ({space.names})"
        )
    start = time.perf_counter()
    settings = _settings(objective, space, optimizer, trials, batch)
    path = None if checkpoint_path is None else Path(checkpoint_path)
    records: list[dict[str, Any]] = []
    if path is not None and path.exists():
        if not resume:
            raise FileExistsError(
                f"checkpoint {path} already exists; pass resume=True to continue it, or "
                f"remove it to start a new run"
            )
        checkpoint = load_checkpoint(path, reward_of=getattr(objective, "reward_of", None))
        records = checkpoint["records"]
        check_resume_settings(path, checkpoint["settings"], settings, len(records))
        try:
            optimizer.load_state_dict(checkpoint["optimizer_state"])
        except Exception as error:  # a forged state may break the optimizer in any way
            raise CheckpointError(f"checkpoint {path}: cannot restore the optimizer: {error}") \
                from error
        if optimizer.n_told != len(records):
            raise CheckpointError(
                f"checkpoint {path} is corrupt: {len(records)} records but the optimizer "
                f"state holds {optimizer.n_told} trials"
            )
    elif optimizer.n_told:
        raise ValueError("run_learning needs a fresh optimizer (this one has told trials)")
    resumed = len(records)

    from tqdm.auto import tqdm

    evaluator = _Evaluator(objective, executor, max_retries, trial_timeout_s)
    bar = tqdm(
        total=trials,
        initial=resumed,
        unit="trial",
        disable=not progress,
        dynamic_ncols=True,
        desc=f"{optimizer.name}",
    )
    try:
        _update_bar(bar, records)
        while len(records) < trials:
            n = min(batch, trials - len(records))
            round_index = len(records) // batch
            u = optimizer.ask(n)
            params = [space.params_from_unit(row) for row in u]
            outcomes = evaluator.evaluate(params)
            new = [
                _make_record(
                    trial=len(records) + i,
                    round_index=round_index,
                    u=u[i],
                    params=params[i],
                    outcome=outcome,
                    error=error,
                    attempts=attempts,
                )
                for i, (outcome, error, attempts) in enumerate(outcomes)
            ]
            optimizer.tell(u, [r["reward"] for r in new], failed=[r["failed"] for r in new])
            records.extend(new)
            if path is not None:
                write_checkpoint(path, settings=settings,
                                 optimizer_state=optimizer.state_dict(), records=records)
            bar.update(n)
            _update_bar(bar, records)
    except BaseException:
        bar.close()
        evaluator.close(now=True)
        raise
    bar.close()
    evaluator.close()
    if _best_index(records) is None:
        saved = "" if path is None else f"; the checkpoint {path} holds them"
        raise NoValidTrialError(
            f"all {len(records)} trials failed, so no policy was learned (trial 0: "
            f"{_first_line(records[0]['reason'])}){saved}", records)
    return _result(records, space, start, resumed, mode_keep_fraction, mode_radius)


def _first_line(text: Any, limit: int = 200) -> str:
    text = " ".join(str(text).split()) or "no reason given"
    return text if len(text) <= limit else text[:limit - 3] + "..."


def _best_index(records: Sequence[Mapping[str, Any]]) -> int | None:
    """The index of the best valid (not failed) record, the first one on ties; None when every
    record failed."""
    valid = [i for i, r in enumerate(records) if not r["failed"]]
    if not valid:
        return None
    return valid[int(np.argmax([records[i]["reward"] for i in valid]))]


def _update_bar(bar: Any, records: Sequence[Mapping[str, Any]]) -> None:
    if not records or bar.disable:
        return
    index = _best_index(records)
    if index is None:
        bar.set_postfix({"failed": str(len(records))}, refresh=False)
        return
    best = records[index]
    postfix = {"best": f"{best['reward']:.4f}"}
    tau = best["metrics"].get("tau_max")
    if isinstance(tau, int | float):
        postfix["tau_max"] = f"{tau:.4g}"
    failed = sum(bool(r["failed"]) for r in records)
    if failed:
        postfix["failed"] = str(failed)
    bar.set_postfix(postfix, refresh=False)


def _result(
    records: list[dict[str, Any]],
    space: PolicySpace,
    start: float,
    resumed: int,
    keep_fraction: float,
    radius: float,
) -> LearningResult:
    best = _best_index(records)
    u = np.array([r["u"] for r in records], dtype=float).reshape(-1, space.dim)
    rewards = np.array([r["reward"] for r in records], dtype=float)
    failed = np.array([r["failed"] for r in records], dtype=bool)
    modes = extract_modes(u, rewards, keep_fraction=keep_fraction, radius=radius, failed=failed)
    return LearningResult(
        records=records,
        best_params=dict(records[best]["params"]),
        best_reward=float(records[best]["reward"]),
        best_trial=best,
        modes=modes,
        mode_params=[space.params_from_unit(mode.u) for mode in modes],
        elapsed_s=time.perf_counter() - start,
        resumed_trials=resumed,
        space=space,
    )
