"""Drop rollouts for the learning loop: one picklable objective, evaluated on worker processes.

`DropObjective` joins the Drake-free learner (`drake_hopleg.learning`) to the drop simulator:

    objective = DropObjective.for_case("rigid")           # or DropObjective.from_config(config)
    record = objective({"t1": 0.18, "duration": 0.05, "theta_r": 0.3})
    # {"fidelity": "fast", "reward": 0.83, "failed": False, "reason": "", "tau_max": 190.6,
    #  "impact_time": 0.2057, "peak_grf": ..., "peak_motor_torque_reflected": ..., "t2": 0.23}
    # ("t1", "t2", "theta_r" of the simulated reflex are added unless `params` has them already)

The objective simulates at its own `fidelity`, "fast" by default (exploration: the 1 ms trial,
`trial.simulate.with_fidelity`); the scenario it carries keeps its own simulation.fidelity
(the one results are reported at).  `objective.at("accurate")` is the same objective at
another fidelity: `landing.recheck` re-simulates a run's best candidates with it.  The fidelity
is part of the objective's repr and hence of a learning checkpoint's identity.

Only the objective (strings) and the parameter/record dicts cross process boundaries; every
worker parses the configuration once and builds its drop diagram once (`simulate_drop`'s
per-process cache), then reuses it for every trial.  `make_rollout_executor` makes the executor
(`learning.parallel.make_executor`, the one factory) with workers warm from the start: with the
`fork` start method the diagram is built in the parent first and inherited (pydrake survives
fork), and the factory's initializer builds it in any worker that did not inherit it (a pool
worker started later, a Dask worker).

Reward rules (`REWARD_RULES`, the objective's `reward_rule`):

- ``"paper"`` (default, Fig. 7): r = exp(-c tau*), whatever the motor does.
- ``"drive-protecting"``: the three limits of `trial.safety.safety_check` (link torque, motor
  torque N Kt i, current) are constraints.  A landing inside all three scores the paper's
  r = exp(-c tau*), which is above exp(-c tau_limit) since tau* < tau_limit; a landing outside
  any scores exp(-c tau_limit) exp(-v), v = the summed relative excess over the limits
  (`SafetyVerdict.violation`), so it is never scored above a landing inside, and the less it
  violates the higher it scores: the learner is pushed back towards the limits.  Its records
  also hold the peak current, the violation, ``safe`` and ``drive_inside`` (both drive limits
  hold).

A drop that fails (diverged, leg collapsed, foot through the ground, no touchdown, or parameters
the configuration rejects) returns reward 0 and failed True with its reason; the learning runner
records it as a failed trial.  Unexpected exceptions propagate, so that the runner retries the
trial and records the error if it persists.
"""

from __future__ import annotations

import dataclasses
import hashlib
import math
import os
from collections.abc import Mapping
from concurrent.futures import Executor, as_completed
from dataclasses import dataclass
from typing import Any

from drake_hopleg.landing.reflex import Reflex, reflex_space
from drake_hopleg.learning.parallel import make_executor
from drake_hopleg.scenario import (
    FIDELITIES,
    ConfigError,
    Scenario,
    config_from_yaml_text,
    config_to_yaml,
    load_scenario,
)
from drake_hopleg.trial.safety import SafetyVerdict, safety_check

__all__ = [
    "DRIVE_PROTECTING",
    "EXPLORATION_FIDELITY",
    "PAPER_REWARD",
    "REWARD_RULES",
    "DropObjective",
    "LearningJob",
    "make_rollout_executor",
    "prewarm",
    "run_learning_jobs",
]


# Per-process caches: YAML text -> parsed, validated Scenario; (YAML text, fidelity) -> the
# trial scenario at that fidelity.
_CONFIGS: dict[str, Scenario] = {}
_TRIAL_CONFIGS: dict[tuple[str, str], Scenario] = {}

# The fidelity every learner explores at (`trial.simulate.FIDELITIES`): the 1 ms trial, cheaper
# than "accurate" and up to 4 % off in tau* near an optimum; what is reported is re-checked at
# "accurate" (`landing.recheck`).
EXPLORATION_FIDELITY = "fast"


PAPER_REWARD, DRIVE_PROTECTING = "paper", "drive-protecting"
REWARD_RULES = (PAPER_REWARD, DRIVE_PROTECTING)


def drive_protecting_reward(verdict: SafetyVerdict, *, scale: float) -> float:
    """The drive-protecting reward of one landing (module doc): exp(-c tau*) inside all three
    limits, else exp(-c tau_limit) exp(-violation); `scale` = c [1/(N m)]."""
    return _drive_reward(verdict.safe, verdict.peak_link_torque, verdict.link_torque_limit,
                         verdict.violation, scale)


def _drive_reward(safe: bool, tau: float, tau_limit: float, violation: float,
                  scale: float) -> float:
    if safe:
        return math.exp(-scale * tau)
    return math.exp(-scale * tau_limit) * math.exp(-violation)


# RLPF's weights on the leg.  The rewards exp(-0.001 tau*) of this leg lie in about 0.6-0.9, so
# raw weights R_i / sum R are nearly uniform (rlpf.md's known weakness).  Measured on the rigid
# case (3 seeds, 150 trials, batch 10): median best reward 0.8240 raw, 0.8279 sharpened beta 5,
# 0.8285 sharpened beta 20 (tau* 192.6 vs 188.2 N m).  Every tool that learns the reflex on the
# leg uses these settings unless told otherwise (`hopleg learn --weighting raw` for the paper's).
LEG_RLPF_WEIGHTING = "sharpened"
LEG_RLPF_BETA = 20.0


# The failure reasons of `trial.metrics` that no reflex can mend: the physics is broken.
BROKEN_PHYSICS = ("diverged", "did not settle", "non-finite")


@dataclass(frozen=True)
class DropObjective:
    """The learning objective: one drop with the reflex of the given parameters.

    The reward is the paper's r = exp(-c tau*) (tau* = peak |link torque| [N m], c =
    config.reward.scale), or with reward_rule "drive-protecting" the same subject to the three
    safety limits (module doc); failed drops get r = 0.

    Args:
        case: a label for the configuration (the named case it was derived from, e.g. "rigid");
            used in `repr` (and hence in learning checkpoints) and in files.
        config_yaml: the whole `Scenario` as YAML text (`config_to_yaml`).  Strings pickle
            cheaply and compare exactly, so resume checks notice a changed configuration.
        fidelity: the fidelity every trial is simulated at (one of `FIDELITIES`; default
            EXPLORATION_FIDELITY), whatever the scenario's own simulation.fidelity says.
        reward_rule: one of `REWARD_RULES` (default "paper").
    """

    case: str
    config_yaml: str
    fidelity: str = EXPLORATION_FIDELITY
    reward_rule: str = PAPER_REWARD

    def __post_init__(self) -> None:
        if self.fidelity not in FIDELITIES:
            raise ValueError(f"DropObjective.fidelity must be one of {', '.join(FIDELITIES)}, "
                             f"got {self.fidelity!r}")
        if self.reward_rule not in REWARD_RULES:
            raise ValueError(f"DropObjective.reward_rule must be one of "
                             f"{', '.join(REWARD_RULES)}, got {self.reward_rule!r}")

    @classmethod
    def for_case(cls, case: str, *, fidelity: str = EXPLORATION_FIDELITY,
                 reward_rule: str = PAPER_REWARD) -> DropObjective:
        """The objective of a named case ("compliant" or "rigid", `config.load_scenario`)."""
        return cls.from_config(load_scenario(case), case=case, fidelity=fidelity,
                               reward_rule=reward_rule)

    @classmethod
    def from_config(cls, config: Scenario, *, case: str = "custom",
                    fidelity: str = EXPLORATION_FIDELITY,
                    reward_rule: str = PAPER_REWARD) -> DropObjective:
        """The objective of an explicit configuration (its reflex part is replaced per trial),
        simulated at `fidelity`, scored by `reward_rule`."""
        return cls(case=case, config_yaml=config_to_yaml(config), fidelity=fidelity,
                   reward_rule=reward_rule)

    def at(self, fidelity: str) -> DropObjective:
        """This objective with its trials simulated at `fidelity`."""
        return dataclasses.replace(self, fidelity=fidelity)

    @property
    def config_digest(self) -> str:
        """The first 16 hex digits of the SHA-256 of the configuration YAML."""
        return hashlib.sha256(self.config_yaml.encode("utf-8")).hexdigest()[:16]

    def __repr__(self) -> str:
        rule = "" if self.reward_rule == PAPER_REWARD else f"reward_rule={self.reward_rule!r}, "
        return (f"DropObjective(case={self.case!r}, fidelity={self.fidelity!r}, {rule}"
                f"config_sha256={self.config_digest})")

    @property
    def checkpoint_identity(self) -> str:
        """What the trials depend on, for learning checkpoints: the repr without the `case`
        label, so a run resumes with the same configuration under another name (another
        --config file name) and never with another content."""
        rule = "" if self.reward_rule == PAPER_REWARD else f"reward_rule={self.reward_rule!r}, "
        return (f"DropObjective(fidelity={self.fidelity!r}, {rule}"
                f"config_sha256={self.config_digest})")

    def reward_of(self, metrics: Mapping[str, Any]) -> float:
        """The reward of a landing from the metrics of its trial record (`__call__`'s), by
        this objective's reward rule: a checkpoint re-derives every stored reward with it.

        Raises:
            KeyError, TypeError: the metrics lack what the rule needs.
        """
        config = self.trial_config()
        scale = config.reward.scale
        tau = float(metrics["tau_max"])
        if self.reward_rule == DRIVE_PROTECTING:
            return _drive_reward(bool(metrics["safe"]), tau, config.safety.link_torque_limit,
                                 float(metrics["violation"]), scale)
        return math.exp(-scale * tau)

    def config(self) -> Scenario:
        """The parsed configuration (cached per process; do not modify it)."""
        config = _CONFIGS.get(self.config_yaml)
        if config is None:
            config = config_from_yaml_text(self.config_yaml)
            _CONFIGS[self.config_yaml] = config
        return config

    def trial_config(self) -> Scenario:
        """The configuration every trial starts from: `config()` at this objective's fidelity
        (cached per process; do not modify it)."""
        key = (self.config_yaml, self.fidelity)
        config = _TRIAL_CONFIGS.get(key)
        if config is None:
            from drake_hopleg.trial.simulate import with_fidelity

            config = with_fidelity(self.config(), self.fidelity)
            _TRIAL_CONFIGS[key] = config
        return config

    def unstable_without_reflex(self) -> str:
        """Why the scenario's own drop (no reflex, at this fidelity) is physically broken, or "".

        A diverging drive or a controller that never settles stays broken whatever the reflex;
        a reflex can only hide the limit cycle by keeping the drive saturated, so learners check
        this once before they search (a drop that merely fails, e.g. the foot through the ground
        from a great height, is not refused: a reflex may fix it).
        """
        from drake_hopleg.landing.reflex import NO_REFLEX
        from drake_hopleg.trial.simulate import simulate_drop

        metrics = simulate_drop(NO_REFLEX.applied_to(self.trial_config())).metrics
        broken = [r for r in metrics.reason.split("; ") if r.startswith(BROKEN_PHYSICS)]
        return "; ".join(broken)

    def warm(self) -> None:
        """Parses the configuration and builds this process's drop diagram (no simulation)."""
        from drake_hopleg.trial.simulate import get_simulator

        get_simulator(self.trial_config())

    def __call__(self, params: Mapping[str, float]) -> dict[str, Any]:
        """Simulates one drop with the reflex `params` ({t1, duration, theta_r} or {t1, t2,
        theta_r}; s since release, rad) and returns the trial record (see the module doc)."""
        from drake_hopleg.trial.simulate import simulate_drop

        reflex = Reflex.from_params(params)
        # The reflex as simulated; keys the caller already passed in `params` are left out so
        # that a trials table never holds the same column twice.
        record: dict[str, Any] = {
            key: value
            for key, value in (("t1", reflex.t1), ("t2", reflex.t2), ("theta_r", reflex.theta_r))
            if key not in params
        }
        drive = self.reward_rule == DRIVE_PROTECTING
        try:
            result = simulate_drop(self.trial_config(), reflex.as_tuple())
        except ConfigError as error:
            record.update(fidelity=self.fidelity, reward=0.0, failed=True,
                          reason=f"rejected reflex: {error}",
                          tau_max=math.nan, impact_time=math.nan, peak_grf=math.nan,
                          peak_motor_torque_reflected=math.nan)
            if drive:
                record.update(peak_current=math.nan, violation=math.inf, safe=False,
                              drive_inside=False)
            return record
        metrics = result.metrics
        failed = bool(metrics.failed) or not math.isfinite(metrics.reward)
        reason = metrics.reason or ("" if not failed else "non-finite reward")
        record.update(
            fidelity=self.fidelity,
            reward=0.0 if failed else float(metrics.reward),
            failed=failed,
            reason=reason,
            tau_max=float(metrics.peak_link_torque),
            impact_time=float(metrics.impact_time),
            peak_grf=float(metrics.peak_grf),
            peak_motor_torque_reflected=float(metrics.peak_motor_torque_reflected),
        )
        if drive:
            verdict = safety_check(result, self.trial_config())
            if not failed:
                record["reward"] = drive_protecting_reward(
                    verdict, scale=self.trial_config().reward.scale)
            record.update(peak_current=float(metrics.peak_current),
                          violation=verdict.violation, safe=verdict.safe,
                          drive_inside=verdict.drive_inside)
        return record


def prewarm(objective: DropObjective) -> None:
    """Builds the drop diagram of `objective` in this process (a pool initializer)."""
    objective.warm()


def make_rollout_executor(
    objective: DropObjective,
    workers: int | None = None,
    scheduler: str | None = None,
    *,
    connect_timeout_s: float = 5.0,
) -> Executor | None:
    """The executor for `run_learning` over drops, with warm workers.

    Args:
        objective: the objective the workers will evaluate (used to pre-build their diagram).
        workers: local worker processes (None: os.cpu_count()); 1 without a scheduler means
            serial, in-process evaluation (returns None).
        scheduler: None for a local process pool, or anything `learning.make_executor` accepts
            ("local" for a Dask LocalCluster, "tcp://host:port" for a running Dask scheduler).
        connect_timeout_s: how long to try reaching a remote scheduler [s].

    Returns:
        None (serial), a `ProcessPoolExecutor` or a Dask executor; shut it down when done.

    Raises:
        ValueError: workers < 1, or workers combined with a remote scheduler.
        ConnectionError: the scheduler cannot be reached.
    """
    if scheduler is None:
        if workers is None:
            workers = os.cpu_count() or 1
        if isinstance(workers, bool) or int(workers) != workers or workers < 1:
            raise ValueError(f"workers must be an integer >= 1, got {workers!r}")
        if workers == 1:
            return None
        objective.warm()  # inherited by the forked workers: they start with a built diagram
    return make_executor(workers, scheduler, connect_timeout_s=connect_timeout_s,
                         initializer=prewarm, initargs=(objective,))


@dataclass(frozen=True)
class LearningJob:
    """One whole learning run, to be executed on one worker process (see `run_learning_jobs`).

    Sequential optimizers (RLPF with batch 1, PoWER) cannot spread one run over several cores;
    independent runs (seeds, optimizers, cases) can.  A job runs its trials serially in the
    worker, so its records are those of `hopleg learn` with the same settings and --batch.

    Args:
        objective: the drop objective.
        optimizer: "rlpf", "random", "power" or "cmaes".
        seed: the optimizer's seed.
        trials: number of trials.
        batch: trials per ask/tell round (the batch variant; evaluated serially here).
        optimizer_settings: extra keyword settings of the optimizer (e.g. weighting for RLPF;
            RLPF's budget defaults to `trials`).
        space_bounds: (t1_bounds, duration_bounds, theta_bounds) of `reflex_space` (None: its
            defaults, the box T1_BOUNDS x DURATION_BOUNDS x THETA_R_BOUNDS).
        label: free text for tables and plots.
    """

    objective: DropObjective
    optimizer: str
    seed: int
    trials: int
    batch: int = 1
    optimizer_settings: tuple[tuple[str, Any], ...] = ()
    space_bounds: tuple[tuple[float, float], ...] | None = None
    label: str = ""

    def run(self) -> list[dict[str, Any]]:
        """Runs the job in this process; returns the trial records (`LearningResult.records`)."""
        from drake_hopleg.learning.optimizers import make_optimizer
        from drake_hopleg.learning.runner import run_learning

        space = reflex_space(*(self.space_bounds or ()))
        settings = dict(self.optimizer_settings)
        if self.optimizer == "rlpf":
            settings.setdefault("budget", self.trials)
        optimizer = make_optimizer(self.optimizer, space.dim, seed=self.seed, **settings)
        result = run_learning(self.objective, space, optimizer, trials=self.trials,
                              batch=self.batch, executor=None, progress=False)
        return result.records


def _run_job(job: LearningJob) -> list[dict[str, Any]]:
    return job.run()


def run_learning_jobs(
    jobs: list[LearningJob], *, workers: int | None = None, progress: bool = True
) -> list[list[dict[str, Any]]]:
    """Runs independent learning jobs on a local process pool, one job per worker at a time.

    Args:
        jobs: the jobs.
        workers: worker processes (None: os.cpu_count()); 1 runs them in this process.
        progress: a tqdm bar over the finished trials.

    Returns:
        The records of every job, in the order of `jobs`.
    """
    from tqdm.auto import tqdm

    if not jobs:
        return []
    workers = min(int(workers or os.cpu_count() or 1), len(jobs))
    total = sum(job.trials for job in jobs)
    results: list[list[dict[str, Any]] | None] = [None] * len(jobs)
    with tqdm(total=total, unit="trial", disable=not progress, dynamic_ncols=True) as bar:
        if workers == 1:
            for index, job in enumerate(jobs):
                results[index] = job.run()
                bar.update(job.trials)
            return results  # type: ignore[return-value]
        for objective in {job.objective for job in jobs}:
            objective.warm()  # inherited by the forked workers
        with make_executor(workers) as pool:
            futures = {pool.submit(_run_job, job): index for index, job in enumerate(jobs)}
            for future in as_completed(futures):
                results[futures[future]] = future.result()
                bar.update(jobs[futures[future]].trials)
    return results  # type: ignore[return-value]
