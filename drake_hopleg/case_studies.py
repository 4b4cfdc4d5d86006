"""Helpers shared by the paper's case studies (Sec. V, VI): learned reflexes, impact detection,
impact-time prediction and the claims table.

- Learning: the shared picklable drop objective (`drake_hopleg.rollouts.DropObjective`),
  `reflex_search_space` (the reflex box, optionally restricted to start before / after the
  predicted impact), `learn_best_reflex` (RLPF through `run_learning` and a process pool) and
  `obtain_reflex` (load ``best_reflex_<case>[_<restrict>].yaml`` from a folder, else learn it).
- Prediction: `free_fall_time` (t = sqrt(2 h / g)) and `drop_height_for_impact_time` (the drop
  height whose simulated touchdown comes at a given time).
- Detection: `first_crossing_time` and `detect_impact` (a fast foot contact sensor and the knee
  torque sensor, read post hoc from the 1 kHz log of a drop).
- Claims: `ClaimRow`, `CaseEvidence` (every simulation a claim of one case needs),
  `gather_case_evidence`, one function per claim and `evaluate_claims`, which turns the evidence
  into rows (the paper's words, the quantity, the value here, PASS / FAIL / DIFFERS, the reason).
  Every value of a row is computed from the evidence passed in; nothing is typed in except the
  paper's own numbers (quoted as such).

Verdicts: PASS = this model reproduces the statement; FAIL = this model contradicts it;
DIFFERS = the statement's direction holds or cannot be tested here, but its number does not.
"""

from __future__ import annotations

import copy
import csv
import dataclasses
import io
import math
from collections.abc import Mapping, Sequence
from concurrent.futures import Executor
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from drake_hopleg.config import CASES, ConfigError, DropConfig, make_case
from drake_hopleg.drop import DropMetrics, DropResult, predicted_touchdown_time, simulate_drop
from drake_hopleg.fileio import atomic_write_text
from drake_hopleg.learning import (
    RLPF,
    PolicySpace,
    make_executor,
    reflex_policy_space,
    run_learning,
    to_reflex_tuple,
    write_best_reflex_yaml,
    write_trials_csv,
)
from drake_hopleg.rollouts import LEG_RLPF_BETA, DropObjective

PAPER_TRIALS = 500  # RLPF trials per learning run in the paper (Sec. V)
RESTRICTIONS = (None, "post_impact", "pre_impact")
DETECTED_TRIGGERS = ("contact", "torque")
SIGNIFICANT_REDUCTION = 0.10  # a reflex "helps" when it lowers tau* by at least this fraction
GRF_EQUAL_TOLERANCE = 0.02  # relative difference below which two GRF peaks are "equal"
IMPACT_TRANSIENT = 0.010  # s: a torque peak later than this after the GRF peak is "later"
IMPACT_TIME_TOLERANCE = 0.002  # s: simulated vs closed-form impact time
PAPER_PEAK_FORCE = 1600.0  # N, Sec. V: "The peak impact force ... can reach 1600 N"
PAPER_DETECTION_LEAD = 0.025  # s, Sec. VI: audio 25 ms before the joint torque sensor
PAPER_EXPERIMENT_IMPACT = 0.125  # s, Sec. VI: impact 125 ms after release (10 cm drop)


# ----------------------------------------------------------------------------------------------
# Configuration helpers.


def case_config(case: str | DropConfig) -> DropConfig:
    """A fresh copy of a named case, or of a given config."""
    return make_case(case) if isinstance(case, str) else copy.deepcopy(case)


def _coerce(value_text: str, current: Any, name: str) -> Any:
    if isinstance(current, bool):
        lowered = value_text.strip().lower()
        if lowered not in ("true", "false", "1", "0", "yes", "no"):
            raise ConfigError(f"{name}: expected true/false, got {value_text!r}")
        return lowered in ("true", "1", "yes")
    if isinstance(current, int):
        try:
            return int(value_text)
        except ValueError as err:
            raise ConfigError(f"{name}: expected an integer, got {value_text!r}") from err
    if isinstance(current, float):
        try:
            return float(value_text)
        except ValueError as err:
            raise ConfigError(f"{name}: expected a number, got {value_text!r}") from err
    return value_text


def apply_override(config: DropConfig, assignment: str) -> DropConfig:
    """Sets one dotted field from text, in place: ``"transmission.stiffness=2000"``.

    Raises:
        ConfigError: malformed text, an unknown field, or a value of the wrong type.
    """
    if "=" not in assignment:
        raise ConfigError(f"override {assignment!r}: expected FIELD=VALUE")
    name, value_text = (part.strip() for part in assignment.split("=", 1))
    target: Any = config
    parts = name.split(".")
    for part in parts[:-1]:
        if not dataclasses.is_dataclass(target) or not hasattr(target, part):
            raise ConfigError(f"override {name}: unknown configuration field")
        target = getattr(target, part)
    leaf = parts[-1]
    if not dataclasses.is_dataclass(target) or leaf not in {f.name for f in
                                                           dataclasses.fields(target)}:
        raise ConfigError(f"override {name}: unknown configuration field")
    current = getattr(target, leaf)
    if dataclasses.is_dataclass(current):
        raise ConfigError(f"override {name}: is a group, not a field")
    setattr(target, leaf, _coerce(value_text, current, name))
    return config


def case_overrides(assignments: Sequence[str]) -> dict[str, list[str]]:
    """Splits ``CASE.field=value`` (or ``all.field=value``) assignments by case."""
    out: dict[str, list[str]] = {case: [] for case in CASES}
    for assignment in assignments:
        case, _, rest = assignment.partition(".")
        if case == "all":
            for values in out.values():
                values.append(rest)
        elif case in out:
            out[case].append(rest)
        else:
            raise ConfigError(f"override {assignment!r}: must start with one of "
                              f"{', '.join(CASES)} or all")
    return out


def configured_case(case: str, overrides: Sequence[str] = (), *,
                    horizon: float | None = None) -> DropConfig:
    """`make_case(case)` with dotted overrides and an optional horizon [s]."""
    config = make_case(case)
    for assignment in overrides:
        apply_override(config, assignment)
    if horizon is not None:
        config.scenario.horizon = float(horizon)
    return config


# ----------------------------------------------------------------------------------------------
# Prediction of the impact time.


def free_fall_time(drop_height: float, gravity: float = 9.81) -> float:
    """The paper's t = sqrt(2 x0 / g) [s] for a drop height x0 [m]."""
    return math.sqrt(2.0 * drop_height / gravity)


def drop_height_for_impact_time(config: DropConfig, impact_time: float) -> float:
    """The drop height [m] whose predicted touchdown (closed-form fall, slider damping
    included, i.e. what the simulation reproduces) comes `impact_time` [s] after release.
    Without damping this is h = g t^2 / 2."""
    import scipy.optimize

    if impact_time <= 0.0:
        raise ValueError(f"impact_time must be > 0, got {impact_time}")
    probe = copy.deepcopy(config)

    def residual(h: float) -> float:
        probe.scenario.drop_height = h
        return predicted_touchdown_time(probe) - impact_time

    guess = 0.5 * config.scenario.gravity * impact_time ** 2
    return float(scipy.optimize.brentq(residual, 1e-6, 4.0 * guess + 0.1, xtol=1e-10))


# ----------------------------------------------------------------------------------------------
# Learning the reflex.


def reflex_search_space(config: DropConfig, restrict: str | None = None) -> PolicySpace:
    """The reflex box searched by the studies.

    Timed reflex (trigger "time"): t1 in [0, 0.4] s since release (within the horizon),
    duration in [0, 0.25] s, theta_r in [0, 0.6] rad (`reflex_policy_space`).
    restrict "post_impact": t1 >= the predicted touchdown (the reflex cannot anticipate);
    "pre_impact": t1 <= the predicted touchdown.  A detected trigger ("contact" / "torque"):
    t1 in [0, 0.1] s after the detection.
    """
    if restrict not in RESTRICTIONS:
        raise ValueError(f"restrict must be one of {RESTRICTIONS}, got {restrict!r}")
    horizon = config.scenario.horizon
    if config.reflex.trigger != "time":
        if restrict is not None:
            raise ValueError("restrict applies to a timed reflex only (trigger 'time')")
        return reflex_policy_space(t1_bounds=(0.0, 0.1))
    impact = predicted_touchdown_time(config)
    t1_hi = min(0.4, horizon)
    if restrict == "post_impact":
        bounds = (impact, max(t1_hi, impact + 0.05))
    elif restrict == "pre_impact":
        bounds = (0.0, impact)
    else:
        bounds = (0.0, t1_hi)
    return reflex_policy_space(t1_bounds=bounds)


@dataclass
class LearnedReflex:
    """A best reflex and where it came from.  Times t1, t2 in s since release (or since the
    detected impact for a detected trigger), theta_r in rad (> 0 = retraction)."""

    t1: float
    t2: float
    theta_r: float
    reward: float = math.nan
    tau_max: float = math.nan
    trial: int = -1
    trials: int = 0
    seed: int = 0
    restrict: str | None = None
    trigger: str = "time"
    source: str = "learned"
    elapsed_s: float = 0.0

    def as_tuple(self) -> tuple[float, float, float]:
        return (self.t1, self.t2, self.theta_r)

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


def reflex_file_name(case: str, restrict: str | None = None, trigger: str = "time") -> str:
    """``best_reflex_<case>.yaml``, with ``_<restrict>`` or ``_<trigger>`` appended when set."""
    suffix = f"_{restrict}" if restrict else ""
    if trigger != "time":
        suffix += f"_{trigger}"
    return f"best_reflex_{case}{suffix}.yaml"


def load_reflex_yaml(path: str | Path) -> tuple[float, float, float]:
    """(t1, t2, theta_r) from a reflex YAML: top-level keys t1, t2, theta_r (or duration), or
    the same under a ``reflex:`` mapping (the format of `write_best_reflex_yaml`)."""
    import yaml

    path = Path(path)
    data = yaml.safe_load(path.read_text(encoding="utf-8")) or {}
    if isinstance(data, Mapping) and isinstance(data.get("reflex"), Mapping):
        data = data["reflex"]
    if not isinstance(data, Mapping):
        raise ConfigError(f"{path}: expected a mapping with t1, t2, theta_r")
    try:
        return to_reflex_tuple({k: float(v) for k, v in data.items()
                                if k in ("t1", "t2", "duration", "theta_r")})
    except (KeyError, ValueError) as err:
        raise ConfigError(f"{path}: not a reflex (need t1, t2, theta_r): {err}") from err


def save_reflex_yaml(path: str | Path, reflex: LearnedReflex) -> None:
    """Writes the reflex in the format of `write_best_reflex_yaml` (atomically)."""
    write_best_reflex_yaml(path, dict(t1=reflex.t1, t2=reflex.t2, theta_r=reflex.theta_r),
                           reward=None if math.isnan(reflex.reward) else reflex.reward,
                           trial=None if reflex.trial < 0 else reflex.trial)


def learn_best_reflex(
    case: str | DropConfig,
    *,
    trials: int,
    seed: int = 0,
    workers: int | None = None,
    restrict: str | None = None,
    batch: int | None = None,
    weighting: str = "sharpened",
    executor: Executor | None = None,
    trials_csv: str | Path | None = None,
    progress: bool = False,
) -> LearnedReflex:
    """Learns the best landing reflex of a case with RLPF (`run_learning`).

    Args:
        case: "compliant", "rigid" or a DropConfig (its trigger, delays, height are used).
        trials: RLPF trials (the paper: 500).
        seed: RLPF seed.
        workers: worker processes (None: serial); ignored when `executor` is given.
        restrict: None, "post_impact" (t1 >= predicted impact) or "pre_impact".
        batch: trials per round (default min(10, trials)); results do not depend on workers.
        weighting: RLPF importance weights, "sharpened" (default; the rewards exp(-0.001 tau*)
            share a large common offset that makes the paper's "raw" weights nearly uniform)
            or "raw".
        executor: an existing executor to reuse (not shut down here).
        trials_csv: optional path of the per-trial CSV.
        progress: show a progress bar.

    Returns:
        the best trial as a `LearnedReflex`.
    """
    config = case_config(case)
    label = case if isinstance(case, str) else "custom"
    space = reflex_search_space(config, restrict)
    batch = min(10, trials) if batch is None else min(batch, trials)
    optimizer = RLPF(space.dim, budget=trials, seed=seed, n_init=min(10, max(1, trials // 3)),
                     weighting=weighting, beta=LEG_RLPF_BETA)
    own = executor is None and workers is not None and workers > 1
    pool = make_executor(workers) if own else executor
    try:
        result = run_learning(DropObjective.from_config(config, case=label), space, optimizer,
                              trials=trials, batch=batch, executor=pool, progress=progress)
    finally:
        if own and pool is not None:
            pool.shutdown()
    if trials_csv is not None:
        write_trials_csv(trials_csv, result.records)
    t1, t2, theta_r = to_reflex_tuple(result.best_params)
    tau = result.best_record["metrics"].get("tau_max", math.nan)
    return LearnedReflex(t1=t1, t2=t2, theta_r=theta_r, reward=result.best_reward,
                         tau_max=float(tau) if tau is not None else math.nan,
                         trial=result.best_trial, trials=trials, seed=seed, restrict=restrict,
                         trigger=config.reflex.trigger, source="learned",
                         elapsed_s=result.elapsed_s)


def obtain_reflex(
    case: str,
    config: DropConfig,
    *,
    reflex_dir: str | Path | None,
    trials: int,
    seed: int = 0,
    workers: int | None = None,
    restrict: str | None = None,
    out_dir: str | Path | None = None,
    executor: Executor | None = None,
    weighting: str = "sharpened",
) -> LearnedReflex:
    """Loads ``reflex_dir/best_reflex_<case>[...].yaml`` if it exists, else learns the reflex.

    The reflex actually used is written to ``out_dir`` (same file name), with the per-trial
    CSV when it was learned here.
    """
    name = reflex_file_name(case, restrict, config.reflex.trigger)
    path = None if reflex_dir is None else Path(reflex_dir) / name
    if path is not None and path.exists():
        t1, t2, theta_r = load_reflex_yaml(path)
        reflex = LearnedReflex(t1=t1, t2=t2, theta_r=theta_r, restrict=restrict,
                               trigger=config.reflex.trigger, source=str(path))
    else:
        csv_path = None if out_dir is None else Path(out_dir) / name.replace(
            "best_reflex_", "trials_").replace(".yaml", ".csv")
        reflex = learn_best_reflex(config, trials=trials, seed=seed, workers=workers,
                                   restrict=restrict, executor=executor, trials_csv=csv_path,
                                   weighting=weighting)
    if out_dir is not None:
        save_reflex_yaml(Path(out_dir) / name, reflex)
    return reflex


def add_learning_arguments(parser: Any, *, default_trials: int = PAPER_TRIALS) -> None:
    """Adds --reflex-dir, --trials, --seed, --workers, --weighting to an ArgumentParser."""
    parser.add_argument("--reflex-dir", type=Path, default=None,
                        help="folder with best_reflex_<case>[_<restrict>].yaml (e.g. from "
                             "fig7_learning_convergence); missing reflexes are learned here")
    parser.add_argument("--trials", type=int, default=None,
                        help=f"RLPF trials per learning run (default {default_trials}; "
                             "--quick: 24)")
    parser.add_argument("--seed", type=int, default=0, help="RLPF seed (default 0)")
    parser.add_argument("--workers", type=int, default=2,
                        help="worker processes for the learning (default 2; 1 = serial)")
    parser.add_argument("--weighting", choices=("sharpened", "raw"), default="sharpened",
                        help="RLPF importance weights (default sharpened)")


def learning_trials(args: Any, *, quick_trials: int = 24) -> int:
    """The trial budget from parsed --trials / --quick."""
    if args.trials is not None:
        return int(args.trials)
    return quick_trials if args.quick else PAPER_TRIALS


def maybe_executor(workers: int | None) -> Executor | None:
    """A process pool for workers > 1, else None (serial)."""
    return make_executor(workers) if workers is not None and workers > 1 else None


# ----------------------------------------------------------------------------------------------
# Impact detection.


def first_crossing_time(time: np.ndarray, signal: np.ndarray, threshold: float, *,
                        baseline: float = 0.0, start: float = -math.inf) -> float:
    """The first sample time (>= start) at which |signal - baseline| > threshold; nan if none."""
    time = np.asarray(time, dtype=float)
    hits = np.flatnonzero((np.abs(np.asarray(signal, dtype=float) - baseline) > threshold)
                          & (time >= start))
    return float(time[hits[0]]) if hits.size else math.nan


@dataclass
class DetectionResult:
    """Impact detection in one drop, all times in s since release."""

    impact_time: float  # true touchdown (interpolated foot clearance = 0)
    free_fall_prediction: float  # sqrt(2 h / g)
    contact_detection: float  # fast foot contact sensor fires (sample + latency)
    torque_detection: float  # knee torque sensor fires (1 kHz sample + latency)
    lead: float  # torque_detection - contact_detection
    contact_threshold: float  # N
    torque_threshold: float  # N m
    contact_latency: float  # s
    torque_latency: float  # s
    sample_period: float  # s, both sensors read the 1 kHz log

    def as_dict(self) -> dict[str, float]:
        return dataclasses.asdict(self)


def detect_impact(result: DropResult, *, contact_threshold: float = 20.0,
                  torque_threshold: float = 10.0, contact_latency: float = 0.001,
                  torque_latency: float = 0.0) -> DetectionResult:
    """Detects the impact of a drop with two simulated sensors, post hoc on its 1 kHz log.

    Fast contact sensor (standing in for the paper's 44 kHz microphone): an ideal foot force
    switch read at the log's 1 kHz, firing at the first sample with F_z > contact_threshold,
    plus contact_latency.  Knee torque sensor: the torsion-bar deflection torque
    K_h (theta_m / N - q) read at 1 kHz, firing at the first sample after release with
    |tau_s - tau_s(0)| > torque_threshold, plus torque_latency (no filtering).
    """
    s, m = result.series, result.metrics
    config = result.config
    period = float(np.median(np.diff(s.time))) if s.time.size > 1 else math.nan
    contact = first_crossing_time(s.time, s.grf_normal, contact_threshold) + contact_latency
    torque = first_crossing_time(s.time, s.deflection_torque, torque_threshold,
                                 baseline=float(s.deflection_torque[0])) + torque_latency
    return DetectionResult(
        impact_time=m.impact_time,
        free_fall_prediction=free_fall_time(config.scenario.drop_height,
                                            config.scenario.gravity),
        contact_detection=contact, torque_detection=torque, lead=torque - contact,
        contact_threshold=contact_threshold, torque_threshold=torque_threshold,
        contact_latency=contact_latency, torque_latency=torque_latency, sample_period=period)


# ----------------------------------------------------------------------------------------------
# Claims.

VERDICTS = ("PASS", "FAIL", "DIFFERS")


@dataclass
class ClaimRow:
    """One statement of the paper checked against this model."""

    claim_id: str
    section: str
    claim: str  # the paper's words
    quantity: str  # what is measured here
    paper: str  # the paper's value or expectation
    value: str  # the value here (formatted)
    verdict: str  # PASS / FAIL / DIFFERS
    reason: str
    data: dict[str, float] = field(default_factory=dict)  # the numbers behind `value`

    def __post_init__(self) -> None:
        if self.verdict not in VERDICTS:
            raise ValueError(f"verdict must be one of {VERDICTS}, got {self.verdict!r}")


@dataclass
class CaseEvidence:
    """The simulations one case contributes to the claims (0.2 m drop unless configured)."""

    name: str
    config: DropConfig
    no_reflex: DropMetrics
    best: LearnedReflex
    best_metrics: DropMetrics
    post: LearnedReflex  # best reflex with t1 >= predicted impact
    post_metrics: DropMetrics
    grf_peak_time_after_impact: float  # s, no reflex
    predicted_impact: float  # s
    body_grf_no_reflex: float = math.nan  # N, max F_z later than IMPACT_TRANSIENT after impact
    body_grf_best: float = math.nan  # N, the same with the best reflex


def _grf_peak_after_impact(result: DropResult) -> float:
    s, m = result.series, result.metrics
    return float(s.time[int(np.argmax(s.grf_normal))] - m.impact_time)


def body_grf_peak(result: DropResult, *, after: float = IMPACT_TRANSIENT) -> float:
    """The largest normal GRF later than `after` [s] past the impact: the body's deceleration,
    without the touchdown spike [N]."""
    s, m = result.series, result.metrics
    window = s.time >= m.impact_time + after
    return float(np.max(s.grf_normal[window])) if window.any() else math.nan


def gather_case_evidence(name: str, config: DropConfig, *, best: LearnedReflex,
                         post: LearnedReflex) -> CaseEvidence:
    """Simulates a case without a reflex, with its best reflex and with its best post-impact
    reflex."""
    none = simulate_drop(config, (0.0, 0.0, 0.0))
    with_best = simulate_drop(config, best.as_tuple())
    return CaseEvidence(
        name=name, config=copy.deepcopy(config), no_reflex=none.metrics, best=best,
        best_metrics=with_best.metrics, post=post,
        post_metrics=simulate_drop(config, post.as_tuple()).metrics,
        grf_peak_time_after_impact=_grf_peak_after_impact(none),
        predicted_impact=predicted_touchdown_time(config),
        body_grf_no_reflex=body_grf_peak(none), body_grf_best=body_grf_peak(with_best))


def _reduction(before: float, after: float) -> float:
    return (before - after) / before if before > 0 else math.nan


def claim_compliant_lower_torque(compliant: CaseEvidence, rigid: CaseEvidence) -> ClaimRow:
    c, r = compliant.best_metrics.peak_link_torque, rigid.best_metrics.peak_link_torque
    c0, r0 = compliant.no_reflex.peak_link_torque, rigid.no_reflex.peak_link_torque
    ok = c < r
    return ClaimRow(
        "compliant_lower_link_torque", "V-B",
        "The compliant case has minimized the joint torque more than the rigid case",
        "peak link torque tau* with the best learned reflex of each case [N m]",
        "compliant < rigid",
        f"compliant {c:.1f}, rigid {r:.1f} (no reflex: {c0:.1f} vs {r0:.1f})",
        "PASS" if ok else "FAIL",
        (f"compliant is {100 * (r - c) / r:.0f}% lower" if ok else
         f"compliant is not lower ({c:.1f} >= {r:.1f} N m)"),
        dict(compliant=c, rigid=r, compliant_no_reflex=c0, rigid_no_reflex=r0))


def claim_compliant_larger_grf(compliant: CaseEvidence, rigid: CaseEvidence) -> ClaimRow:
    c, r = compliant.best_metrics.peak_grf_100ms, rigid.best_metrics.peak_grf_100ms
    c0, r0 = compliant.no_reflex.peak_grf_100ms, rigid.no_reflex.peak_grf_100ms
    rel = (c - r) / r if r > 0 else math.nan
    cb, rb = compliant.body_grf_best, rigid.body_grf_best
    rel_body = (cb - rb) / rb if rb > 0 else math.nan
    if abs(rel) <= GRF_EQUAL_TOLERANCE:
        spike = (f"the touchdown peaks are equal within {100 * GRF_EQUAL_TOLERANCE:.0f}% "
                 f"({100 * rel:+.1f}%: the ground damper's D*v spike, set by the impact "
                 "velocity, not by Kh)")
        if abs(rel_body) <= GRF_EQUAL_TOLERANCE:
            verdict, reason = "DIFFERS", spike + "; so is the deceleration phase"
        elif rel_body > 0:
            verdict, reason = "PASS", spike + (f"; during the deceleration the compliant GRF "
                                               f"is {100 * rel_body:.0f}% larger")
        else:
            verdict, reason = "FAIL", spike + (
                f"; during the deceleration the compliant GRF is {100 * -rel_body:.0f}% "
                "SMALLER (the soft leg decelerates the body over a longer time): here the "
                "compliant leg protects the joint and lowers the GRF")
    else:
        peak = (f"touchdown peak: compliant {100 * abs(rel):.0f}% "
                f"{'larger' if rel > 0 else 'smaller'}")
        body = (f"deceleration phase: compliant {100 * abs(rel_body):.0f}% "
                f"{'larger' if rel_body > 0 else 'smaller'}")
        if (rel > 0) == (rel_body > 0):
            verdict = "PASS" if rel > 0 else "FAIL"
        else:
            verdict = "DIFFERS"
        reason = f"{peak}; {body}"
        if verdict == "DIFFERS":
            reason += (" (the touchdown spike follows the reflex's pre-impact retraction, the "
                       "deceleration phase follows Kh)")
    return ClaimRow(
        "compliant_larger_grf", "V-B",
        "The compliant case has minimized the joint torque more than the rigid case while the "
        "ground reaction force is larger.",
        "peak normal GRF in the 100 ms after impact, best reflex of each case [N]",
        "compliant > rigid",
        f"compliant {c:.0f}, rigid {r:.0f} (no reflex: {c0:.0f} vs {r0:.0f}); after the "
        f"touchdown spike: compliant {compliant.body_grf_best:.0f}, rigid {rigid.body_grf_best:.0f}"
        f" (no reflex: {compliant.body_grf_no_reflex:.0f} vs {rigid.body_grf_no_reflex:.0f})",
        verdict, reason, dict(compliant=c, rigid=r, compliant_no_reflex=c0, rigid_no_reflex=r0,
                              compliant_body=compliant.body_grf_best,
                              rigid_body=rigid.body_grf_best))


def claim_compliant_peak_later(compliant: CaseEvidence, rigid: CaseEvidence) -> ClaimRow:
    grf = compliant.grf_peak_time_after_impact
    c0 = compliant.no_reflex.peak_link_torque_time_after_impact
    cb = compliant.best_metrics.peak_link_torque_time_after_impact
    r0 = rigid.no_reflex.peak_link_torque_time_after_impact
    later0 = c0 - grf > IMPACT_TRANSIENT
    laterb = cb - grf > IMPACT_TRANSIENT
    if later0 and laterb:
        verdict = "PASS"
        reason = (f"both peaks come > {1e3 * IMPACT_TRANSIENT:.0f} ms after the GRF peak "
                  f"({1e3 * grf:.0f} ms), while the body decelerates")
    elif later0 or laterb:
        verdict = "DIFFERS"
        reason = (f"only the {'no-reflex' if later0 else 'best-reflex'} peak comes "
                  f"> {1e3 * IMPACT_TRANSIENT:.0f} ms after the GRF peak")
    else:
        verdict, reason = "FAIL", "the compliant torque peaks within the impact transient"
    return ClaimRow(
        "compliant_peak_after_impact", "V-A",
        "In the case of compliant joint robots it can be seen that the maximum torque is not "
        "necessarily at the impact point but at the deceleration of the whole body",
        "time of the peak link torque after impact, compliant (no reflex / best reflex) vs the "
        "GRF peak; rigid for contrast [ms]",
        "later than the impact",
        f"compliant {1e3 * c0:.0f} / {1e3 * cb:.0f}, GRF peak {1e3 * grf:.0f}, "
        f"rigid {1e3 * r0:.0f}",
        verdict, reason,
        dict(compliant_no_reflex=c0, compliant_best=cb, grf_peak=grf, rigid_no_reflex=r0))


def claim_rigid_reflex_before_impact(rigid: CaseEvidence) -> ClaimRow:
    impact = rigid.best_metrics.impact_time
    lead = rigid.best.t1 - impact
    ok = lead < 0.0 and rigid.best.theta_r > 0.0
    return ClaimRow(
        "rigid_reflex_before_impact", "V-B",
        "The best reflex value is shown in Fig. 9 where the reflex is a retraction and happens "
        "just before impact (prediction is needed).",
        "onset t1 of the best rigid reflex relative to the impact [ms]; theta_r [rad]",
        "t1 < impact, theta_r > 0",
        f"t1 - t_impact = {1e3 * lead:+.0f} ms, theta_r = {rigid.best.theta_r:.2f}",
        "PASS" if ok else "FAIL",
        ("a retraction started before touchdown" if ok else
         "the best reflex does not start before the impact" if lead >= 0 else
         "not a retraction"),
        dict(t1_minus_impact=lead, theta_r=rigid.best.theta_r))


def claim_compliant_post_impact_helps(compliant: CaseEvidence, *,
                                      significant: float = SIGNIFICANT_REDUCTION) -> ClaimRow:
    before = compliant.no_reflex.peak_link_torque
    after = compliant.post_metrics.peak_link_torque
    red = _reduction(before, after)
    ok = red >= significant
    return ClaimRow(
        "compliant_post_impact_reflex_helps", "V-A, VI",
        "Only in combination with passive compliance, the active impedance control has enough "
        "time to react and reduce the impact propagation to the transmission. ... the reflex "
        "can start just after the impact",
        "compliant tau* [N m] and reward: no reflex vs the best reflex with t1 >= impact",
        f"a significant reduction (>= {100 * significant:.0f}%)",
        f"{before:.1f} -> {after:.1f} N m ({100 * red:.0f}% lower), reward "
        f"{compliant.no_reflex.reward:.3f} -> {compliant.post_metrics.reward:.3f}",
        "PASS" if ok else "FAIL",
        ("a reflex that starts after touchdown still protects the joint" if ok else
         "a post-impact reflex does not help significantly here"),
        dict(no_reflex=before, post_impact=after, reduction=red,
             reward_no_reflex=compliant.no_reflex.reward,
             reward_post_impact=compliant.post_metrics.reward, t1=compliant.post.t1))


def claim_rigid_needs_prediction(rigid: CaseEvidence, *,
                                 significant: float = SIGNIFICANT_REDUCTION) -> ClaimRow:
    before = rigid.no_reflex.peak_link_torque
    post = rigid.post_metrics.peak_link_torque
    best = rigid.best_metrics.peak_link_torque
    red_post, red_best = _reduction(before, post), _reduction(before, best)
    if red_post < significant <= red_best:
        verdict, reason = "PASS", "only a reflex that anticipates the impact helps"
    elif red_post >= significant:
        verdict, reason = "FAIL", "a reflex started after the impact already helps the rigid leg"
    else:
        verdict, reason = "DIFFERS", ("no reflex helps the rigid leg significantly, "
                                      "not even an anticipating one")
    return ClaimRow(
        "rigid_needs_prediction", "V-A, VII",
        "active compliance by itself (without passive compliance) cannot significantly reduce "
        "the landing impacts unless the impact time can be predicted in advance",
        "rigid tau* [N m]: no reflex / best reflex restricted to t1 >= impact / unrestricted",
        f"post-impact < {100 * significant:.0f}% lower, unrestricted >= "
        f"{100 * significant:.0f}% lower",
        f"{before:.1f} / {post:.1f} ({100 * red_post:.0f}%) / {best:.1f} ({100 * red_best:.0f}%)",
        verdict, reason,
        dict(no_reflex=before, post_impact=post, unrestricted=best, reduction_post=red_post,
             reduction_unrestricted=red_best))


def claim_reflex_timing_depends_on_stiffness(
        compliant: CaseEvidence, rigid: CaseEvidence, *,
        significant: float = SIGNIFICANT_REDUCTION) -> ClaimRow:
    rc = _reduction(compliant.no_reflex.peak_link_torque, compliant.post_metrics.peak_link_torque)
    rr = _reduction(rigid.no_reflex.peak_link_torque, rigid.post_metrics.peak_link_torque)
    ok = rc >= significant and rc > rr + significant / 2
    return ClaimRow(
        "timing_depends_on_stiffness", "V-B",
        "depending on the joint stiffness, the motion reflex can be applied before or after the "
        "impact",
        "tau* reduction by the best post-impact reflex, compliant vs rigid [%]",
        "compliant: yes; rigid: little",
        f"compliant {100 * rc:.0f}%, rigid {100 * rr:.0f}%",
        "PASS" if ok else "FAIL",
        ("after-impact reflexes work only with the soft transmission" if ok else
         "post-impact reflexes help both (or neither) similarly"),
        dict(compliant_reduction=rc, rigid_reduction=rr))


def claim_safe_region(compliant: CaseEvidence) -> ClaimRow:
    safety = compliant.config.safety
    link_limit = safety.link_torque_limit
    motor_limit = safety.motor_torque_limit * compliant.config.transmission.gear_ratio
    tau = compliant.best_metrics.peak_link_torque
    motor = compliant.best_metrics.peak_motor_torque_reflected
    ok_link, ok_motor = tau <= link_limit, motor <= motor_limit
    verdict = "PASS" if ok_link and ok_motor else ("DIFFERS" if ok_link else "FAIL")
    reasons = []
    reasons.append("link torque inside" if ok_link else "link torque outside")
    reasons.append("motor torque inside" if ok_motor else
                   "motor torque N Kt i outside (the PI loop saturates the voltage and the "
                   "back-EMF of the rotor driven by the impact adds current)")
    return ClaimRow(
        "compliant_safe_region", "V-A",
        "the joint torque (in blue) and motor input torque (in green) which are kept within the "
        "safe area shown with dashed lines",
        "compliant, best reflex: max |tau| vs link limit; max |N Kt i| vs N x motor peak [N m]",
        "both inside",
        f"|tau| {tau:.1f} vs {link_limit:g}; |N Kt i| {motor:.0f} vs {motor_limit:.0f}",
        verdict, "; ".join(reasons),
        dict(link=tau, link_limit=link_limit, motor=motor, motor_limit=motor_limit))


def impact_time_rows(config: DropConfig, *, heights: Sequence[float] = (0.1, 0.2),
                     height_error: float = 0.01) -> list[ClaimRow]:
    """Simulated touchdown vs t = sqrt(2h/g) for each height, and the shift for +/- error."""
    rows = []
    g = config.scenario.gravity
    impacts: dict[float, float] = {}

    def simulated(h: float) -> float:
        if h not in impacts:
            probe = copy.deepcopy(config)
            probe.scenario.drop_height = h
            probe.scenario.horizon = min(probe.scenario.horizon,
                                         predicted_touchdown_time(probe) + 0.03)
            impacts[h] = simulate_drop(probe, (0.0, 0.0, 0.0)).metrics.impact_time
        return impacts[h]

    paper_times = {0.1: "0.14 s (0.143)", 0.2: "0.202 s"}
    for h in heights:
        sim, closed = simulated(h), free_fall_time(h, g)
        ok = abs(sim - closed) <= IMPACT_TIME_TOLERANCE
        rows.append(ClaimRow(
            f"impact_time_{h:g}m", "V",
            "the landing time can be predicted from the initial drop height using x0 = 1/2 g t^2 "
            "... if x0 = 0.1, then t = 0.14 sec",
            f"first touchdown of a {h:g} m drop: simulation vs sqrt(2h/g) [s]",
            paper_times.get(round(h, 6), f"{closed:.3f} s"),
            f"simulated {sim:.4f}, closed form {closed:.4f} ({1e3 * (sim - closed):+.1f} ms)",
            "PASS" if ok else "FAIL",
            ("agrees within 2 ms (slider damping B_z delays the touchdown slightly)" if ok else
             f"differs by more than {1e3 * IMPACT_TIME_TOLERANCE:.0f} ms"),
            dict(height=h, simulated=sim, closed_form=closed)))
    for h in heights:
        up, down = simulated(h + height_error) - simulated(h), simulated(h) - simulated(
            h - height_error)
        closed_up = free_fall_time(h + height_error, g) - free_fall_time(h, g)
        paper = h == 0.1
        ok = abs(up - closed_up) <= 1e-3 and (not paper or abs(up - 0.007) <= 1e-3)
        rows.append(ClaimRow(
            f"height_error_{h:g}m", "V",
            "if the robot has a height estimation sensor with an accuracy of +/-0.01 m ... this "
            "results in an error of sqrt(0.22/9.81) - sqrt(0.2/9.81) = 7 ms",
            f"impact-time shift for a {h:g} m drop when the height is {height_error:+g} / "
            f"{-height_error:+g} m off: simulation vs closed form [ms]",
            "7 ms (the paper's formula is for 0.1 m)" if paper else
            f"{1e3 * closed_up:.1f} ms (closed form)",
            f"+{1e3 * up:.1f} / -{1e3 * down:.1f} (closed form +{1e3 * closed_up:.1f})",
            "PASS" if ok else "FAIL",
            ("matches" if ok else "does not match") + (
                "; the paper's 7 ms is the 0.1 m case" if paper else
                f"; at {h:g} m the same error gives only ~{1e3 * closed_up:.0f} ms"),
            dict(height=h, shift_up=up, shift_down=down, closed_form_up=closed_up)))
    return rows


def point_mass_peak_force(mass: float, velocity: float, stiffness: float,
                          damping: float) -> float:
    """Peak force of a point mass landing at `velocity` on a unilateral Kelvin-Voigt ground
    (numerical, 1 us steps) [N]."""
    x, v, dt, peak = 0.0, velocity, 1e-6, 0.0
    for _ in range(2_000_000):
        force = max(0.0, stiffness * x + damping * v)
        peak = max(peak, force)
        v -= force / mass * dt
        x += v * dt
        if x < 0.0:
            break
    return peak


def claim_peak_impact_force(compliant: CaseEvidence, rigid: CaseEvidence) -> ClaimRow:
    runs = {f"{e.name} {label}": m.peak_grf for e in (compliant, rigid)
            for label, m in (("no reflex", e.no_reflex), ("best", e.best_metrics))}
    sampled = max(m.sampled_peak_grf for e in (compliant, rigid)
                  for m in (e.no_reflex, e.best_metrics))
    between = sampled < PAPER_PEAK_FORCE < max(runs.values())
    worst_name = max(runs, key=runs.get)
    worst = runs[worst_name]
    config = compliant.config
    g, h = config.scenario.gravity, config.scenario.drop_height
    mass = config.leg.base_mass + config.leg.thigh_mass + config.leg.shank_mass
    velocity = math.sqrt(2 * g * h)
    point = point_mass_peak_force(mass, velocity, config.ground.stiffness, config.ground.damping)
    rel = worst / PAPER_PEAK_FORCE - 1.0
    ok = abs(rel) <= 0.15
    return ClaimRow(
        "peak_impact_force", "V",
        "The peak impact force for the given drop height can reach 1600 N.",
        f"largest normal GRF of the {h:g} m drops (both cases, with and without reflex) [N]",
        "up to 1600 N",
        f"{worst:.0f} ({worst_name}); a rigid {mass:.2f} kg point mass: {point:.0f}",
        "PASS" if ok else "DIFFERS",
        ("within 15% of 1600 N" if ok else
         f"{100 * rel:+.0f}% vs 1600 N: the linear ground's force jumps to D v at touchdown "
         "whatever the leg does after it, so any 0.2 m drop peaks near D sqrt(2 g h) = "
         f"{config.ground.damping * velocity:.0f} N (a little less here: the slider damping "
         "slows the fall); the spike is shorter than a step, so a sampled force shows less "
         f"(this model's 1 kHz series: {sampled:.0f} N)"
         + ("; the paper's 1600 N lies between the two" if between else "")),
        dict(peak=worst, paper=PAPER_PEAK_FORCE, point_mass=point))


def claim_detection_lead(detection: DetectionResult) -> ClaimRow:
    lead = detection.lead
    ok = abs(lead - PAPER_DETECTION_LEAD) <= 0.005
    return ClaimRow(
        "detection_lead", "VI",
        "The audio signal has detected the event 25 ms before it is sensed by the joint torque "
        "sensor.",
        f"0.1 m drop: torque-sensor detection (|tau_s| > {detection.torque_threshold:g} N m) "
        f"minus fast contact-sensor detection (F_z > {detection.contact_threshold:g} N, "
        f"{1e3 * detection.contact_latency:g} ms latency) [ms]",
        "25 ms",
        f"{1e3 * lead:.0f} ms (contact {1e3 * detection.contact_detection:.0f} ms, torque "
        f"{1e3 * detection.torque_detection:.0f} ms after release)",
        "PASS" if ok else "DIFFERS",
        ("matches" if ok else
         "the contact sensor leads, but by far less: the ideal, unfiltered deflection sensor "
         "feels the impact within milliseconds on the stiff K = 30 kN/m ground (the experiment "
         "used a soft rubber pad and a real, filtered torque signal)"),
        dict(lead=lead, contact=detection.contact_detection, torque=detection.torque_detection))


def claim_experiment_impact_time(detection: DetectionResult, gravity: float = 9.81) -> ClaimRow:
    sim, closed = detection.impact_time, detection.free_fall_prediction
    height = 0.5 * gravity * PAPER_EXPERIMENT_IMPACT ** 2
    return ClaimRow(
        "experiment_impact_time", "VI",
        "there is 125 ms time before the impact ... computed from the free fall formula "
        "t = sqrt(2 x0 / g) = 143 ms, but due to some uncertainties, the impact has happened a "
        "few milliseconds earlier",
        "0.1 m drop: simulated touchdown vs free fall vs the experiment's 125 ms [ms]",
        "125 ms measured, 143 ms predicted",
        f"simulated {1e3 * sim:.1f}, free fall {1e3 * closed:.1f}; 125 ms means a "
        f"{100 * height:.1f} cm drop",
        "DIFFERS",
        f"a model without uncertainty lands at the free-fall time; the experiment came "
        f"{1e3 * (closed - PAPER_EXPERIMENT_IMPACT):.0f} ms early (not 'a few'), as if dropped "
        f"{100 * (0.1 - height):.1f} cm lower (known slip 5)",
        dict(simulated=sim, free_fall=closed, experiment=PAPER_EXPERIMENT_IMPACT,
             equivalent_height=height))


def evaluate_claims(compliant: CaseEvidence, rigid: CaseEvidence, *,
                    impact_rows: Sequence[ClaimRow] = (),
                    detection: DetectionResult | None = None,
                    significant: float = SIGNIFICANT_REDUCTION) -> list[ClaimRow]:
    """Every claim row, computed from the evidence passed in; `significant` is the fraction
    by which a reflex must lower tau* to count as a significant reduction."""
    rows = [
        claim_compliant_lower_torque(compliant, rigid),
        claim_compliant_larger_grf(compliant, rigid),
        claim_compliant_peak_later(compliant, rigid),
        claim_safe_region(compliant),
        claim_rigid_reflex_before_impact(rigid),
        claim_compliant_post_impact_helps(compliant, significant=significant),
        claim_rigid_needs_prediction(rigid, significant=significant),
        claim_reflex_timing_depends_on_stiffness(compliant, rigid, significant=significant),
        claim_peak_impact_force(compliant, rigid),
    ]
    rows += list(impact_rows)
    if detection is not None:
        rows += [claim_detection_lead(detection),
                 claim_experiment_impact_time(detection, compliant.config.scenario.gravity)]
    return rows


CLAIM_COLUMNS = ("claim_id", "section", "claim", "quantity", "paper", "value", "verdict",
                 "reason")


def claims_csv_text(rows: Sequence[ClaimRow]) -> str:
    """The claims table as CSV text."""
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    writer.writerow(CLAIM_COLUMNS)
    for row in rows:
        writer.writerow([getattr(row, name) for name in CLAIM_COLUMNS])
    return buffer.getvalue()


def claims_markdown(rows: Sequence[ClaimRow], *, title: str = "Claims of the paper") -> str:
    """The claims table as Markdown."""
    def cell(text: str) -> str:
        return str(text).replace("|", "\\|").replace("\n", " ")

    lines = [f"# {title}", "", "| # | paper (section) | measured here | paper says | value here "
             "| verdict | reason |", "|---|---|---|---|---|---|---|"]
    for i, row in enumerate(rows, 1):
        lines.append(f"| {i} | \"{cell(row.claim)}\" ({row.section}) | {cell(row.quantity)} | "
                     f"{cell(row.paper)} | {cell(row.value)} | **{row.verdict}** | "
                     f"{cell(row.reason)} |")
    counts = {v: sum(r.verdict == v for r in rows) for v in VERDICTS}
    lines += ["", ", ".join(f"{v}: {n}" for v, n in counts.items())]
    return "\n".join(lines) + "\n"


def write_claims(out_dir: str | Path, rows: Sequence[ClaimRow], *,
                 title: str = "Claims of the paper") -> dict[str, Path]:
    """Writes claims.csv, claims.md and claims.json (with the numbers behind each value)."""
    from drake_hopleg.fileio import atomic_write_json

    out = Path(out_dir)
    paths = dict(csv=out / "claims.csv", md=out / "claims.md", json=out / "claims.json")
    atomic_write_text(paths["csv"], claims_csv_text(rows))
    atomic_write_text(paths["md"], claims_markdown(rows, title=title))
    atomic_write_json(paths["json"], [_jsonable(dataclasses.asdict(r)) for r in rows])
    return paths


def _jsonable(obj: Any) -> Any:
    if isinstance(obj, dict):
        return {k: _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_jsonable(v) for v in obj]
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    if isinstance(obj, np.generic):
        return _jsonable(obj.item())
    return obj


def metrics_dict(metrics: DropMetrics) -> dict[str, Any]:
    """JSON-safe metrics."""
    return _jsonable(metrics.as_dict())
