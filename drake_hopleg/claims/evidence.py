"""The evidence the paper's claims are checked against: the simulations each claim needs.

For one case (`gather_case_evidence` -> `CaseEvidence`): a drop without reflex and, for each
learning seed, the drop with the seed's best learned reflex of each kind (`SeedRun`): ``BEST``,
the timed reflex searched over every onset (it may anticipate the predicted impact), and
``DETECTED``, the reflex *without prediction*: started by the detected impact (trigger
`DETECTED_TRIGGER`, the foot contact sensor), never timed at the predicted impact.  The
representative run of each kind is the seed whose tau* is the median (for the single-run
claims); the per-seed samples feed the claims graded over seeds (`drake_hopleg.claims.stats`).
Also the body's deceleration GRF (`body_grf_peak`).  For the impact-time claims: the simulated
touchdown of drops from several heights (`simulated_impact_times`).  For the peak-force claim, on
each ground (`ground_forces`): the normal GRF of each drop named for what it is (`ForcePeaks`):
the simulated series' peak, the peak of the touchdown re-simulated at a 0.1 ms step
(`touchdown_close_up`), and the ground law's closed-form value at touchdown, D v0.
`SOFT_PAD_SCENARIOS` names the soft-pad ground of the paper's experiment for each case.
`evidence_dict` is the JSON form saved beside the table, `seed_rows` the per-seed table.
Nothing here decides a verdict (that is `drake_hopleg.claims.rows`).
"""

from __future__ import annotations

import copy
import dataclasses
import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from drake_hopleg.landing.reflex import NO_REFLEX, LearnedReflex, Reflex
from drake_hopleg.scenario import Scenario
from drake_hopleg.trial.flight import predicted_touchdown_time
from drake_hopleg.trial.metrics import DropMetrics, DropResult, metrics_dict
from drake_hopleg.trial.safety import PAPER_DRIVE
from drake_hopleg.trial.simulate import simulate_drop

IMPACT_TRANSIENT = 0.010  # s: a torque peak later than this after the GRF peak is "later"
IMPACT_PROBE_MARGIN = 0.03  # s simulated past the predicted touchdown of an impact-time probe
CLOSE_UP_STEP = 1e-4  # s: plant step and log period of the touchdown close-up
CLOSE_UP_AFTER = 0.020  # s simulated past the predicted touchdown in the close-up
# The soft rubber pad of the paper's experiment (Sec. VI) under each case's leg: entries of
# drake_hopleg/scenarios.yaml, where their ground values and reasons are stated.
SOFT_PAD_SCENARIOS = {"compliant": "compliant_soft_pad", "rigid": "rigid_soft_pad"}


BEST, DETECTED = "best", "detected"  # the two kinds of learned reflex of a case
REFLEX_KINDS = (BEST, DETECTED)
DETECTED_TRIGGER = "contact"  # the sensor that starts the reflex "without prediction"


def with_trigger(config: Scenario, trigger: str = DETECTED_TRIGGER) -> Scenario:
    """A copy of `config` whose reflex is started by `trigger` ("time", "contact", "torque")."""
    if trigger not in ("time", "contact", "torque"):
        raise ValueError(f"trigger must be 'time', 'contact' or 'torque', got {trigger!r}")
    out = copy.deepcopy(config)
    out.reflex.trigger = trigger
    return out


@dataclass
class SeedRun:
    """One learning seed's best reflex of one kind (`REFLEX_KINDS`) and its drop's metrics."""

    case: str
    kind: str
    seed: int
    reflex: LearnedReflex
    metrics: DropMetrics

    def __post_init__(self) -> None:
        if self.kind not in REFLEX_KINDS:
            raise ValueError(f"kind must be one of {REFLEX_KINDS}, got {self.kind!r}")


@dataclass
class CaseEvidence:
    """The simulations one case contributes to the claims (0.2 m drop unless configured).

    `best` / `detected` (and their metrics) are the representative runs (median-tau* seed);
    `runs` every seed's run.  Without `runs` the representative runs are the only samples."""

    name: str
    config: Scenario
    no_reflex: DropMetrics
    best: LearnedReflex
    best_metrics: DropMetrics
    detected: LearnedReflex  # best reflex started by the detected impact (no prediction)
    detected_metrics: DropMetrics
    grf_peak_time_after_impact: float  # s, no reflex
    predicted_impact: float  # s
    body_grf_no_reflex: float = math.nan  # N, max F_z later than IMPACT_TRANSIENT after impact
    body_grf_best: float = math.nan  # N, the same with the best reflex
    runs: list[SeedRun] = field(default_factory=list)
    detected_trigger: str = DETECTED_TRIGGER
    # The representative best reflex dropped on the paper's drive (voltage limit only): what
    # the current clamp of the answer's drive prevents (None: not simulated).
    paper_drive_metrics: DropMetrics | None = None

    def seed_runs(self, kind: str) -> list[SeedRun]:
        """The runs of `kind` over the seeds (the representative run alone without `runs`)."""
        if kind not in REFLEX_KINDS:
            raise ValueError(f"kind must be one of {REFLEX_KINDS}, got {kind!r}")
        runs = [r for r in self.runs if r.kind == kind]
        if runs:
            return runs
        reflex, metrics = ((self.best, self.best_metrics) if kind == BEST
                           else (self.detected, self.detected_metrics))
        return [SeedRun(self.name, kind, int(getattr(reflex, "seed", 0) or 0), reflex, metrics)]

    def taus(self, kind: str) -> list[float]:
        """tau* [N m] of each seed's reflex of `kind` (failed drops: NaN)."""
        return [math.nan if r.metrics.failed else r.metrics.peak_link_torque
                for r in self.seed_runs(kind)]

    def reductions(self, kind: str) -> list[float]:
        """The fraction by which each seed's reflex of `kind` lowers tau* below no reflex."""
        before = self.no_reflex.peak_link_torque
        return [(before - tau) / before if before > 0 else math.nan for tau in self.taus(kind)]

    def onset_leads(self) -> list[float]:
        """t1 minus the simulated impact [s] of each seed's BEST (timed) reflex."""
        return [r.reflex.t1 - r.metrics.impact_time for r in self.seed_runs(BEST)]


def _grf_peak_after_impact(result: DropResult) -> float:
    s, m = result.series, result.metrics
    return float(s.time[int(np.argmax(s.grf_normal))] - m.impact_time)


def body_grf_peak(result: DropResult, *, after: float = IMPACT_TRANSIENT) -> float:
    """The largest normal GRF later than `after` [s] past the impact: the body's deceleration,
    without the touchdown spike [N]."""
    s, m = result.series, result.metrics
    window = s.time >= m.impact_time + after
    return float(np.max(s.grf_normal[window])) if window.any() else math.nan


def median_run(runs: Sequence[SeedRun]) -> SeedRun:
    """The run whose tau* is the median (the lower middle one for an even count; failed runs
    last)."""
    if not runs:
        raise ValueError("median_run: no runs")
    ranked = sorted(runs, key=lambda r: (r.metrics.failed, r.metrics.peak_link_torque, r.seed))
    ok = [r for r in ranked if not r.metrics.failed] or ranked
    return ok[(len(ok) - 1) // 2]


def gather_case_evidence(name: str, config: Scenario, *, best: Mapping[int, LearnedReflex],
                         detected: Mapping[int, LearnedReflex],
                         trigger: str = DETECTED_TRIGGER) -> CaseEvidence:
    """Simulates a case without a reflex and with each seed's reflexes: `best` {seed: timed
    reflex}, `detected` {seed: reflex started by `trigger` on `config`'s sensors}."""
    if not best or not detected:
        raise ValueError("gather_case_evidence: at least one seed of each kind is needed")
    none = simulate_drop(NO_REFLEX.applied_to(config))
    timed, sensed = with_trigger(config, "time"), with_trigger(config, trigger)
    results: dict[int, DropResult] = {}
    runs = []
    for kind, reflexes, base in ((BEST, best, timed), (DETECTED, detected, sensed)):
        for seed, reflex in reflexes.items():
            result = simulate_drop(reflex.reflex.applied_to(base))
            if kind == BEST:
                results[seed] = result
            runs.append(SeedRun(name, kind, int(seed), reflex, result.metrics))
    rep_best = median_run([r for r in runs if r.kind == BEST])
    rep_detected = median_run([r for r in runs if r.kind == DETECTED])
    return CaseEvidence(
        name=name, config=copy.deepcopy(config), no_reflex=none.metrics, best=rep_best.reflex,
        best_metrics=rep_best.metrics, detected=rep_detected.reflex,
        detected_metrics=rep_detected.metrics,
        grf_peak_time_after_impact=_grf_peak_after_impact(none),
        predicted_impact=predicted_touchdown_time(config),
        body_grf_no_reflex=body_grf_peak(none),
        body_grf_best=body_grf_peak(results[rep_best.seed]), runs=runs,
        detected_trigger=trigger,
        paper_drive_metrics=simulate_drop(rep_best.reflex.reflex.applied_to(
            PAPER_DRIVE.applied_to(timed))).metrics)


SEED_COLUMNS = ("case", "kind", "trigger", "seed", "t1", "t2", "theta_r", "tau_star",
                "tau_no_reflex", "reduction", "impact_time", "peak_motor_torque_reflected",
                "reward", "failed", "source")


def seed_rows(evidence: CaseEvidence) -> list[dict[str, Any]]:
    """The per-seed table of a case (columns `SEED_COLUMNS`; times [s], torques [N m])."""
    before = evidence.no_reflex.peak_link_torque
    rows = []
    for kind in REFLEX_KINDS:
        for run, reduction in zip(evidence.seed_runs(kind), evidence.reductions(kind),
                                  strict=True):
            m = run.metrics
            rows.append(dict(
                case=evidence.name, kind=kind,
                trigger="time" if kind == BEST else evidence.detected_trigger, seed=run.seed,
                t1=run.reflex.t1, t2=run.reflex.t2, theta_r=run.reflex.theta_r,
                tau_star=m.peak_link_torque, tau_no_reflex=before, reduction=reduction,
                impact_time=m.impact_time,
                peak_motor_torque_reflected=m.peak_motor_torque_reflected, reward=m.reward,
                failed=m.failed, source=run.reflex.source))
    return rows


def simulated_impact_times(config: Scenario, heights: Iterable[float], *,
                           from_release: bool = False) -> dict[float, float]:
    """The simulated first touchdown [s since release] of a drop without reflex from each of
    `heights` [m]; each probe stops `IMPACT_PROBE_MARGIN` after its predicted touchdown.  With
    `from_release` the whole flight is simulated (simulation.fast_forward_flight off), so the
    touchdown does not start from the closed-form fall it is checked against."""
    impacts: dict[float, float] = {}
    for h in heights:
        if h in impacts:
            continue
        probe = NO_REFLEX.applied_to(config)
        probe.drop.drop_height = h
        if from_release:
            probe.simulation.fast_forward_flight = False
        probe.drop.horizon = min(probe.drop.horizon,
                                 predicted_touchdown_time(probe) + IMPACT_PROBE_MARGIN)
        impacts[h] = simulate_drop(probe).metrics.impact_time
    return impacts


def evidence_dict(evidence: CaseEvidence) -> dict[str, Any]:
    """The JSON form of a case's evidence: its reflexes, the metrics of every run and the
    inputs that matter (transmission stiffness [N m/rad], Kp [N m/rad], drop height [m])."""
    config = evidence.config
    return dict(
        name=evidence.name, best=evidence.best.to_dict(),
        detected=evidence.detected.to_dict(), detected_trigger=evidence.detected_trigger,
        no_reflex=metrics_dict(evidence.no_reflex),
        best_metrics=metrics_dict(evidence.best_metrics),
        detected_metrics=metrics_dict(evidence.detected_metrics),
        seeds=seed_rows(evidence),
        grf_peak_time_after_impact=evidence.grf_peak_time_after_impact,
        predicted_impact=evidence.predicted_impact,
        body_grf_no_reflex=evidence.body_grf_no_reflex, body_grf_best=evidence.body_grf_best,
        paper_drive_metrics=(None if evidence.paper_drive_metrics is None
                             else metrics_dict(evidence.paper_drive_metrics)),
        stiffness=config.transmission.stiffness, kp=config.controller.position_stiffness,
        drop_height=config.drop.drop_height)


def touchdown_close_up(config: Scenario, *, step: float = CLOSE_UP_STEP,
                       after: float = CLOSE_UP_AFTER) -> DropResult:
    """The drop of `config` re-simulated from just before touchdown (the closed-form flight, as
    every trial) to `after` [s] past the predicted touchdown, the plant stepping and the log
    sampling every `step` [s] (default 0.1 ms) throughout: the touchdown force that a 1 ms or
    1/4 ms trial cannot resolve.  The time series is that of the short window only."""
    probe = copy.deepcopy(config)
    sim = probe.simulation
    sim.fidelity = "fast"  # one step size throughout: `step`
    sim.time_step = sim.fine_time_step = sim.log_period = step
    probe.drop.horizon = min(probe.drop.horizon, predicted_touchdown_time(probe) + after)
    return simulate_drop(probe)


@dataclass
class ForcePeaks:
    """The normal ground reaction force of one drop, each value named for what it is [N]."""

    run: str  # e.g. "compliant, no reflex"
    sampled: float  # peak of the simulated series (the trial's fidelity, 1 ms log)
    close_up: float  # peak of the touchdown re-simulated at `close_up_step`
    touchdown: float  # D v0: the ground law F = K x + D xdot the instant the foot lands
    close_up_step: float = CLOSE_UP_STEP  # s
    max_penetration: float = math.nan  # m, deepest foot compression of the ground
    failed: bool = False  # the trial failed (e.g. compressed the ground beyond its law's range)


@dataclass
class GroundForces:
    """The `ForcePeaks` of a few drops on one ground (stiffness [N/m], damping [N s/m])."""

    ground: str  # e.g. "paper's ground", "soft pad"
    stiffness: float
    damping: float
    runs: list[ForcePeaks] = field(default_factory=list)

    def as_dict(self) -> dict[str, Any]:
        return dict(ground=self.ground, stiffness=self.stiffness, damping=self.damping,
                    runs=[dataclasses.asdict(r) for r in self.runs])


def force_peaks(run: str, config: Scenario) -> ForcePeaks:
    """The `ForcePeaks` of the drop of `config` (its reflex applied): the trial itself and its
    touchdown close-up."""
    metrics = simulate_drop(config).metrics
    close = touchdown_close_up(config).series
    return ForcePeaks(run=run, sampled=metrics.sampled_peak_grf,
                      close_up=float(np.max(close.grf_normal)) if close.grf_normal.size
                      else math.nan, touchdown=metrics.touchdown_grf,
                      max_penetration=metrics.max_penetration, failed=metrics.failed)


def ground_forces(ground: str, runs: Mapping[str, tuple[Scenario, Reflex]]) -> GroundForces:
    """The `ForcePeaks` of each run {name: (config, reflex)}, all on one ground (that of the
    first config)."""
    configs = [config for config, _ in runs.values()]
    if any(c.ground != configs[0].ground for c in configs):
        raise ValueError("ground_forces: every run must be on the same ground")
    return GroundForces(ground=ground, stiffness=configs[0].ground.stiffness,
                        damping=configs[0].ground.damping,
                        runs=[force_peaks(name, reflex.applied_to(config))
                              for name, (config, reflex) in runs.items()])
