"""Drops on sampled models: the model trials of robust learning, the held-out set and the
envelope, and the robust reflex of a scenario (`learn_robust_reflex`).

`ModelDropTrials(values, reflexes)` applies one sampled model (`UncertaintyModel.apply`) to the
scenario and simulates every reflex on the process's drop simulator of its structure
(`trial.simulate.get_simulator`: a sampled robot's numbers are set in the Context, so one built
diagram serves every model), returning one outcome per reflex: the reward r = exp(-c tau*) (0 for
a failed drop), tau* [N m] and the drive-limit check of `trial.safety.safety_check` (link
torque, motor torque, current).  It is a frozen, picklable
value, so it travels to any worker (process pool, Dask).
"""

from __future__ import annotations

import dataclasses
import hashlib
import math
from collections.abc import Mapping, Sequence
from concurrent.futures import Executor
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from drake_hopleg.landing.learn import leg_optimizer, reflex_search_space
from drake_hopleg.landing.reflex import LearnedReflex, Reflex
from drake_hopleg.results import write_table_csv
from drake_hopleg.robust.learn import (
    RobustLearningResult,
    RobustRecheck,
    RobustSettings,
    recheck_robust,
    run_robust_learning,
)
from drake_hopleg.robust.uncertainty import UncertaintyModel
from drake_hopleg.scenario import (
    FIDELITIES,
    ConfigError,
    Scenario,
    config_from_yaml_text,
    config_to_yaml,
)

__all__ = ["LIMITS", "ModelDropTrials", "learn_robust_reflex", "simulate_on_model"]

# The drive limits of `trial.safety`, as outcome keys.
LIMITS = ("link_torque", "motor_torque", "current")

_BASES: dict[tuple[str, str], Scenario] = {}


def _base(config_yaml: str, fidelity: str) -> Scenario:
    key = (config_yaml, fidelity)
    config = _BASES.get(key)
    if config is None:
        from drake_hopleg.trial.simulate import with_fidelity

        config = with_fidelity(config_from_yaml_text(config_yaml), fidelity)
        _BASES[key] = config
    return config


def _failed_outcome(reason: str) -> dict[str, Any]:
    return {"reward": 0.0, "failed": True, "reason": reason, "tau_max": math.nan,
            "peak_motor_torque": math.nan, "peak_current": math.nan, "impact_time": math.nan,
            "safe": False, **{f"over_{limit}": False for limit in LIMITS}}


def simulate_on_model(simulator: Any, config: Scenario, reflex: Reflex) -> dict[str, Any]:
    """One drop of `config` with `reflex` on a built `DropSimulator` of its structure: the
    outcome (module doc)."""
    from drake_hopleg.trial.safety import safety_check

    try:
        trial = reflex.applied_to(config)
        result = simulator.run(trial)
    except ConfigError as error:
        return _failed_outcome(f"rejected reflex: {error}")
    m = result.metrics
    verdict = safety_check(result, trial)
    failed = bool(m.failed) or not math.isfinite(float(m.reward))
    margins = verdict.margins()
    allowance = {"link_torque": 0.0, "motor_torque": 0.01, "current": 0.01}
    return {"reward": 0.0 if failed else float(m.reward), "failed": failed,
            "reason": m.reason or ("non-finite reward" if failed else ""),
            "tau_max": float(m.peak_link_torque),
            "peak_motor_torque": verdict.peak_motor_torque,
            "peak_current": verdict.peak_current, "impact_time": float(m.impact_time),
            "safe": verdict.safe,
            # over a limit as safety_check counts it (the motor checks allow 1 %)
            **{f"over_{limit}": bool(margins[limit] < -allowance[limit]
                                     or (limit == "link_torque" and margins[limit] <= 0.0))
               for limit in LIMITS}}


@dataclass(frozen=True)
class ModelDropTrials:
    """The drops of a list of reflexes on one sampled model of a scenario.

    Args:
        case: a label ("compliant", "rigid", ... ; with the trigger for a detected reflex).
        config_yaml: the nominal scenario (`config_to_yaml`).
        uncertainty: the uncertainty model whose values `__call__` receives.
        fidelity: the fidelity of every drop (one of `FIDELITIES`).
    """

    case: str
    config_yaml: str
    uncertainty: UncertaintyModel
    fidelity: str = "fast"

    def __post_init__(self) -> None:
        if self.fidelity not in FIDELITIES:
            raise ValueError(f"ModelDropTrials.fidelity must be one of {', '.join(FIDELITIES)}, "
                             f"got {self.fidelity!r}")

    @classmethod
    def from_config(cls, config: Scenario, uncertainty: UncertaintyModel, *, case: str,
                    fidelity: str = "fast") -> ModelDropTrials:
        return cls(case=case, config_yaml=config_to_yaml(config), uncertainty=uncertainty,
                   fidelity=fidelity)

    def at(self, fidelity: str) -> ModelDropTrials:
        """These trials at another fidelity."""
        return dataclasses.replace(self, fidelity=fidelity)

    def __repr__(self) -> str:
        digest = hashlib.sha256(self.config_yaml.encode("utf-8")).hexdigest()[:16]
        model = hashlib.sha256(repr(self.uncertainty).encode("utf-8")).hexdigest()[:16]
        return (f"ModelDropTrials(case={self.case!r}, fidelity={self.fidelity!r}, "
                f"config_sha256={digest}, uncertainty_sha256={model})")

    def config(self) -> Scenario:
        """The nominal scenario at this fidelity (cached per process; do not modify it)."""
        return _base(self.config_yaml, self.fidelity)

    def model_config(self, values: Sequence[float]) -> Scenario:
        """The scenario of one sampled model (validated)."""
        return self.uncertainty.apply(self.config(), [float(v) for v in values])

    def __call__(self, values: Sequence[float],
                 reflexes: Sequence[Mapping[str, float] | Reflex]) -> list[dict[str, Any]]:
        """The outcomes of `reflexes` (Reflex or parameter dicts, {t1, duration, theta_r} or
        {t1, t2, theta_r}) on the model `values`."""
        from drake_hopleg.trial.simulate import get_simulator

        try:
            config = self.model_config(values)
        except ConfigError as error:
            return [_failed_outcome(f"rejected model: {error}") for _ in reflexes]
        simulator = get_simulator(config)
        return [simulate_on_model(simulator, config,
                                  r if isinstance(r, Reflex) else Reflex.from_params(r))
                for r in reflexes]


def learn_robust_reflex(
    config: Scenario,
    uncertainty: UncertaintyModel,
    *,
    case: str,
    settings: RobustSettings,
    executor: Executor | None = None,
    checkpoint_path: str | Path | None = None,
    resume: bool = False,
    records_csv: str | Path | None = None,
    rechecked_csv: str | Path | None = None,
    progress: bool = False,
    nominal: Reflex | None = None,
) -> tuple[LearnedReflex, RobustLearningResult, RobustRecheck | None]:
    """Learns the robust reflex of `config` with RLPF (the leg's settings, `leg_optimizer`)
    over `uncertainty` at the fast fidelity and re-checks the best at the accurate one.

    Args:
        config: the nominal scenario (its trigger decides the reflex space,
            `landing.learn.reflex_search_space`).
        uncertainty: the sampled models' distribution.
        case: a label for files and checkpoints.
        settings: the robust run.
        executor: None (in-process) or an executor.
        checkpoint_path, resume: the learning checkpoint (resumable).
        records_csv, rechecked_csv: optional tables of the candidates and of the re-check.
        progress: a tqdm bar.
        nominal: the nominal reflex, re-checked with the robust candidates (the robust reflex
            is then the nominal one where no candidate beats it on the re-check models).

    Returns:
        (the reflex: the accurate robust best, reward = its accurate robust score; the run;
        the re-check or None when settings.recheck_top is 0).
    """
    space = reflex_search_space(config)
    optimizer = leg_optimizer("rlpf", space.dim, budget=settings.trials, seed=settings.seed)
    trials = ModelDropTrials.from_config(config, uncertainty, case=case, fidelity="fast")
    run = run_robust_learning(trials, uncertainty, space, optimizer, settings=settings,
                              executor=executor, checkpoint_path=checkpoint_path,
                              resume=resume, progress=progress)
    if records_csv is not None:
        write_table_csv(records_csv, [{"trial": r["trial"], "round": r["round"], **r["params"],
                                       "score": r["reward"], "failed": r["failed"],
                                       **r["metrics"]} for r in run.records])
    checked = None
    params, score, source = run.best_params, run.best_score, "robust, fast"
    if settings.recheck_top:
        checked = recheck_robust(
            run, trials, uncertainty, settings=settings, executor=executor,
            out_dir=None if checkpoint_path is None else Path(checkpoint_path).parent,
            name=f"robust_recheck_{case}",
            extra=() if nominal is None else (nominal.params(),))
        params, score = checked.best_params, checked.best_score
        source = "robust, learned at 'fast', re-checked at 'accurate'"
        if rechecked_csv is not None:
            write_table_csv(rechecked_csv, list(checked.rows))
    reflex = Reflex.from_params(params)
    if checked is not None and nominal is not None and min(
            checked.rows, key=lambda row: row["rank"])["trial"] == -1:
        source = "the nominal reflex (no robust candidate beat it on the re-check models)"
    learned = LearnedReflex.from_reflex(
        reflex, reward=score, trial=run.best_trial, trials=settings.trials, seed=settings.seed,
        trigger=config.reflex.trigger, source=source,
        elapsed_s=run.elapsed_s + (checked.elapsed_s if checked else 0.0))
    return learned, run, checked
