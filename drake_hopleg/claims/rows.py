"""The claims table: `ClaimRow`, one function per claim of the paper turning evidence into a row
(the paper's words, the quantity, the value here, PASS / FAIL / DIFFERS and the reason), the
paper's own numbers, and `evaluate_claims`, which computes every row.

Every value of a row is computed from the evidence passed in (`drake_hopleg.claims.evidence`);
nothing is typed in except the paper's own numbers (quoted as such; where the paper states no
number the row says so).  Verdicts: PASS = this model reproduces the statement; FAIL = this model
contradicts it; DIFFERS = the statement's direction holds or cannot be tested here, but its
number does not (or the statistical rule is inconclusive).  The claims on tau* are graded over
the learning seeds by the one rule of `drake_hopleg.claims.stats` (the median's 90 % bootstrap
interval against a practical threshold); "without prediction" always means the reflex started
by the detected impact, and claims 6, 7 and 8 all read it from `no_prediction_effect`.  Each
row has a kind (`KINDS`): a substantive claim of the paper, or a check of the free-fall
arithmetic (the impact-time rows), counted apart.  The writers are in
`drake_hopleg.claims.report`.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

from drake_hopleg.analysis.detection import DetectionResult
from drake_hopleg.claims.evidence import (
    BEST,
    DETECTED,
    IMPACT_TRANSIENT,
    CaseEvidence,
    ForcePeaks,
    GroundForces,
    simulated_impact_times,
)
from drake_hopleg.claims.stats import (
    ABOVE,
    BELOW,
    PRACTICAL_REDUCTION,
    Spread,
    compare,
    helps,
    rule_text,
)
from drake_hopleg.model.ground import point_mass_peak_force
from drake_hopleg.model.kinematics import total_mass
from drake_hopleg.scenario import Scenario
from drake_hopleg.trial.flight import free_fall_time
from drake_hopleg.trial.safety import MOTOR_LIMIT_ALLOWANCE, drive_label, motor_limit_at_link

DETECTED_TRIGGERS = ("contact", "torque")
# A reflex "helps" when it lowers tau* by more than this fraction, by the rule of
# `drake_hopleg.claims.stats` (the 90 % bootstrap interval of the median over seeds).
SIGNIFICANT_REDUCTION = PRACTICAL_REDUCTION
GRF_EQUAL_TOLERANCE = 0.02  # relative difference below which two GRF peaks are "equal"
IMPACT_TIME_TOLERANCE = 0.002  # s: simulated vs closed-form impact time
PAPER_PEAK_FORCE = 1600.0  # N, Sec. V: "The peak impact force ... can reach 1600 N"
PAPER_DETECTION_LEAD = 0.025  # s, Sec. VI: audio 25 ms before the joint torque sensor
PAPER_EXPERIMENT_IMPACT = 0.125  # s, Sec. VI: impact 125 ms after release (10 cm drop)
VERDICTS = ("PASS", "FAIL", "DIFFERS")
CLAIM, FREE_FALL_CHECK = "claim", "free-fall check"
KINDS = (CLAIM, FREE_FALL_CHECK)  # a substantive claim of the paper / free-fall arithmetic
NOT_STATED = "not stated"  # the paper column of a check whose number the paper does not give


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
    data: dict[str, float | str] = field(default_factory=dict)  # the numbers behind `value`
    kind: str = CLAIM  # one of KINDS

    def __post_init__(self) -> None:
        if self.verdict not in VERDICTS:
            raise ValueError(f"verdict must be one of {VERDICTS}, got {self.verdict!r}")
        if self.kind not in KINDS:
            raise ValueError(f"kind must be one of {KINDS}, got {self.kind!r}")


def _reduction(before: float, after: float) -> float:
    return (before - after) / before if before > 0 else math.nan


def _pct(spread: Spread) -> str:
    return spread.text(100.0, ".0f", "%")


def _nm(spread: Spread) -> str:
    return spread.text(1.0, ".1f")


def no_prediction_effect(case: CaseEvidence, *,
                         significant: float = SIGNIFICANT_REDUCTION) -> tuple[Spread, str]:
    """THE evidence of the "without prediction" claims (6, 7 and 8, so they cannot disagree):
    the reduction of tau* by the reflex started by the detected impact, over seeds, and its
    grade by `drake_hopleg.claims.stats.helps` (ABOVE = helps, BELOW = does not help)."""
    spread = Spread.of(case.reductions(DETECTED))
    return spread, helps(spread, threshold=significant)


def prediction_effect(case: CaseEvidence, *,
                      significant: float = SIGNIFICANT_REDUCTION) -> tuple[Spread, str]:
    """The same for the best timed reflex, which may anticipate the predicted impact."""
    spread = Spread.of(case.reductions(BEST))
    return spread, helps(spread, threshold=significant)


def _grade_words(grade: str) -> str:
    return {ABOVE: "helps", BELOW: "does not help"}.get(grade, "is inconclusive")


def claim_compliant_lower_torque(compliant: CaseEvidence, rigid: CaseEvidence, *,
                                 significant: float = SIGNIFICANT_REDUCTION) -> ClaimRow:
    c_taus, r_taus = compliant.taus(BEST), rigid.taus(BEST)
    c, r = Spread.of(c_taus), Spread.of(r_taus)
    c0, r0 = compliant.no_reflex.peak_link_torque, rigid.no_reflex.peak_link_torque
    n = min(len(c_taus), len(r_taus))  # paired by seed order
    lower = Spread.of([_reduction(rt, ct) for ct, rt in zip(c_taus[:n], r_taus[:n], strict=True)])
    grade = helps(lower, threshold=significant)
    verdict = "PASS" if grade == ABOVE else "FAIL" if grade == BELOW else "DIFFERS"
    return ClaimRow(
        "compliant_lower_link_torque", "V-B",
        "The compliant case has minimized the joint torque more than the rigid case",
        "peak link torque tau* with the best learned reflex of each case, over seeds [N m]; "
        "how much lower the compliant one is, paired by seed [%]",
        "compliant < rigid",
        f"compliant {_nm(c)}, rigid {_nm(r)} (no reflex: {c0:.1f} vs {r0:.1f}); compliant "
        f"lower by {_pct(lower)}",
        verdict,
        (f"compliant is lower by more than {100 * significant:.0f}%" if verdict == "PASS" else
         f"compliant is not lower by {100 * significant:.0f}%" if verdict == "FAIL" else
         f"inconclusive: the interval straddles {100 * significant:.0f}%"),
        dict(compliant=c.median, rigid=r.median, compliant_no_reflex=c0, rigid_no_reflex=r0,
             lower=lower.median, lower_lo=lower.lo, lower_hi=lower.hi, n=lower.n))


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
        "normal GRF in the 100 ms after impact, best reflex of each case: the touchdown peak "
        "(the closed-form D v0 where it exceeds the simulated samples) and, after the touchdown "
        "spike, the simulated deceleration peak [N]",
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
    leads = Spread.of(rigid.onset_leads())
    theta = Spread.of([r.reflex.theta_r for r in rigid.seed_runs(BEST)])
    side = compare(leads, 0.0)
    before = sum(lead < 0 for lead in rigid.onset_leads())
    if side == BELOW and theta.median > 0.0:
        verdict, reason = "PASS", "a retraction started before touchdown"
    elif side == BELOW:
        verdict, reason = "FAIL", "not a retraction"
    elif side == ABOVE:
        verdict, reason = "FAIL", "the best reflex does not start before the impact"
    else:
        verdict, reason = "DIFFERS", "the onset's interval straddles the impact"
    return ClaimRow(
        "rigid_reflex_before_impact", "V-B",
        "The best reflex value is shown in Fig. 9 where the reflex is a retraction and happens "
        "just before impact (prediction is needed).",
        "onset t1 of the best rigid reflex relative to the impact, over seeds [ms]; theta_r "
        "[rad]",
        "a retraction just before impact",
        f"t1 - t_impact = {leads.text(1e3, '+.0f', ' ms')}, theta_r = {theta.median:.2f}; "
        f"{before} of {leads.n} seeds before impact",
        verdict, reason,
        dict(t1_minus_impact=leads.median, t1_minus_impact_lo=leads.lo,
             t1_minus_impact_hi=leads.hi, theta_r=theta.median, seeds_before=before,
             n=leads.n))


def claim_compliant_post_impact_helps(compliant: CaseEvidence, *,
                                      significant: float = SIGNIFICANT_REDUCTION) -> ClaimRow:
    red, grade = no_prediction_effect(compliant, significant=significant)
    verdict = "PASS" if grade == ABOVE else "FAIL" if grade == BELOW else "DIFFERS"
    return ClaimRow(
        "compliant_post_impact_reflex_helps", "V-A, VI",
        "Only in combination with passive compliance, the active impedance control has enough "
        "time to react and reduce the impact propagation to the transmission. ... the reflex "
        "can start just after the impact",
        f"compliant: reduction of tau* by the best reflex started by the detected impact "
        f"({compliant.detected_trigger} sensor, no prediction), over seeds [%]; {rule_text()}",
        "a reflex started just after the impact reduces it",
        f"{compliant.no_reflex.peak_link_torque:.1f} N m -> "
        f"{Spread.of(compliant.taus(DETECTED)).text(1.0, '.1f', ' N m')}; lower by "
        f"{_pct(red)}",
        verdict,
        f"a reflex started by the detected impact {_grade_words(grade)} "
        f"(threshold {100 * significant:.0f}%)",
        dict(no_reflex=compliant.no_reflex.peak_link_torque,
             detected=Spread.of(compliant.taus(DETECTED)).median, reduction=red.median,
             reduction_lo=red.lo, reduction_hi=red.hi, n=red.n, grade=grade))


def claim_rigid_needs_prediction(rigid: CaseEvidence, *,
                                 significant: float = SIGNIFICANT_REDUCTION) -> ClaimRow:
    detected, g_detected = no_prediction_effect(rigid, significant=significant)
    best, g_best = prediction_effect(rigid, significant=significant)
    if g_detected == ABOVE:
        verdict = "FAIL"
        reason = "a reflex started by the detected impact already helps the rigid leg"
    elif g_detected == BELOW and g_best == ABOVE:
        verdict, reason = "PASS", "only a reflex timed from the predicted impact helps"
    elif g_detected == BELOW:
        verdict = "DIFFERS"
        reason = ("no reflex helps the rigid leg significantly, not even one timed from the "
                  "prediction" if g_best == BELOW else
                  "the detected reflex does not help; whether the predicted one does is "
                  "inconclusive")
    else:
        verdict = "DIFFERS"
        reason = "inconclusive: the detected reflex's interval straddles the threshold"
    return ClaimRow(
        "rigid_needs_prediction", "V-A, VII",
        "active compliance by itself (without passive compliance) cannot significantly reduce "
        "the landing impacts unless the impact time can be predicted in advance",
        f"rigid: reduction of tau* over seeds [%] by the best reflex started by the detected "
        f"impact ({rigid.detected_trigger} sensor, no prediction) and by the best timed "
        f"reflex (may anticipate the impact); {rule_text(significant)}",
        "no significant reduction unless the impact time is predicted",
        f"no reflex {rigid.no_reflex.peak_link_torque:.1f} N m; detected: lower by "
        f"{_pct(detected)}; timed: lower by {_pct(best)}",
        verdict, reason,
        dict(no_reflex=rigid.no_reflex.peak_link_torque,
             detected=Spread.of(rigid.taus(DETECTED)).median,
             unrestricted=Spread.of(rigid.taus(BEST)).median,
             reduction_detected=detected.median, reduction_detected_lo=detected.lo,
             reduction_detected_hi=detected.hi, reduction_unrestricted=best.median,
             reduction_unrestricted_lo=best.lo, reduction_unrestricted_hi=best.hi,
             n=detected.n, rigid_no_prediction_grade=g_detected, prediction_grade=g_best))


def claim_reflex_timing_depends_on_stiffness(
        compliant: CaseEvidence, rigid: CaseEvidence, *,
        significant: float = SIGNIFICANT_REDUCTION) -> ClaimRow:
    rc, gc = no_prediction_effect(compliant, significant=significant)
    rr, gr = no_prediction_effect(rigid, significant=significant)
    if gc == ABOVE and gr == BELOW:
        verdict = "PASS"
        reason = "a reflex started by the detected impact helps only the soft transmission"
    elif gr == ABOVE:
        verdict, reason = "FAIL", "a reflex started by the detected impact helps both"
    elif gc == BELOW:
        verdict, reason = "FAIL", ("a reflex started by the detected impact helps neither"
                                   if gr == BELOW else
                                   "a reflex started by the detected impact does not help "
                                   "the compliant leg")
    else:
        verdict = "DIFFERS"
        reason = (f"inconclusive: compliant {_grade_words(gc)}, rigid {_grade_words(gr)}")
    return ClaimRow(
        "timing_depends_on_stiffness", "V-B",
        "depending on the joint stiffness, the motion reflex can be applied before or after the "
        "impact",
        f"reduction of tau* by the best reflex started by the detected impact (no prediction), "
        f"compliant vs rigid, over seeds [%]; {rule_text(significant)}",
        "after the impact with a soft joint; before it (predicted) with a stiff one",
        f"compliant lower by {_pct(rc)}, rigid lower by {_pct(rr)}",
        verdict, reason,
        dict(compliant_reduction=rc.median, compliant_reduction_lo=rc.lo,
             compliant_reduction_hi=rc.hi, rigid_reduction=rr.median,
             rigid_reduction_lo=rr.lo, rigid_reduction_hi=rr.hi, compliant_grade=gc,
             rigid_no_prediction_grade=gr))


def claim_safe_region(compliant: CaseEvidence) -> ClaimRow:
    """Both torques of the compliant leg's best reflex inside the safe region, on the drive of
    its configuration (the drive rule, `drake_hopleg.trial.safety`); the motor check allows
    `MOTOR_LIMIT_ALLOWANCE` (a clamped current sits at its limit)."""
    config = compliant.config
    link_limit = config.safety.link_torque_limit
    motor_limit = motor_limit_at_link(config)
    tau = compliant.best_metrics.peak_link_torque
    motor = compliant.best_metrics.peak_motor_torque_reflected
    ok_link = tau <= link_limit
    ok_motor = motor <= motor_limit * (1.0 + MOTOR_LIMIT_ALLOWANCE)
    runs = compliant.seed_runs(BEST)
    inside = sum(r.metrics.peak_link_torque <= link_limit
                 and r.metrics.peak_motor_torque_reflected
                 <= motor_limit * (1.0 + MOTOR_LIMIT_ALLOWANCE) for r in runs)
    verdict = "PASS" if ok_link and ok_motor else ("DIFFERS" if ok_link else "FAIL")
    clamped = config.controller.current_limit_enabled
    reasons = [f"{drive_label(config)}",
               "link torque inside" if ok_link else "link torque outside"]
    if clamped:
        reasons.append("motor torque inside by construction (the current clamp)" if ok_motor
                       else "motor torque outside although the current is clamped")
    else:
        reasons.append("motor torque inside" if ok_motor else
                       "motor torque N Kt i outside: the torque loop saturates the voltage at "
                       "touchdown and at the reflex's edges, and V/R drives the current over "
                       "the limit (the drive stage)")
    return ClaimRow(
        "compliant_safe_region", "V-A",
        "the joint torque (in blue) and motor input torque (in green) which are kept within the "
        "safe area shown with dashed lines",
        "compliant, best reflex: max |tau| vs link limit; max |N Kt i| vs N x motor peak [N m]",
        "both inside",
        f"|tau| {tau:.1f} vs {link_limit:g}; |N Kt i| {motor:.0f} vs {motor_limit:.0f}; "
        f"{inside} of {len(runs)} seeds inside both",
        verdict, "; ".join(reasons),
        dict(link=tau, link_limit=link_limit, motor=motor, motor_limit=motor_limit,
             seeds_inside=inside, seeds=len(runs), current_limited=bool(clamped)))


def impact_time_rows(config: Scenario, *, heights: Sequence[float] = (0.1, 0.2),
                     height_error: float = 0.01) -> list[ClaimRow]:
    """Simulated touchdown vs t = sqrt(2h/g) for each height, and the shift for +/- error."""
    rows = []
    g = config.drop.gravity
    heights = tuple(heights)
    impacts = simulated_impact_times(
        config, [x for h in heights for x in (h, h + height_error, h - height_error)])

    def simulated(h: float) -> float:
        return impacts[h]

    paper_times = {0.1: "0.14 s"}  # the paper's one worked example (Sec. V)
    for h in heights:
        sim, closed = simulated(h), free_fall_time(h, g)
        ok = abs(sim - closed) <= IMPACT_TIME_TOLERANCE
        rows.append(ClaimRow(
            f"impact_time_{h:g}m", "V",
            "the landing time can be predicted from the initial drop height using x0 = 1/2 g t^2 "
            "... if x0 = 0.1, then t = 0.14 sec",
            f"first touchdown of a {h:g} m drop: simulation vs sqrt(2h/g) [s]",
            paper_times.get(round(h, 6), NOT_STATED),
            f"simulated {sim:.4f}, closed form {closed:.4f} ({1e3 * (sim - closed):+.1f} ms)",
            "PASS" if ok else "FAIL",
            ("agrees within 2 ms (slider damping B_z delays the touchdown slightly)" if ok else
             f"differs by more than {1e3 * IMPACT_TIME_TOLERANCE:.0f} ms"),
            dict(height=h, simulated=sim, closed_form=closed), kind=FREE_FALL_CHECK))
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
            "7 ms (the paper's formula is for 0.1 m)" if paper else NOT_STATED,
            f"+{1e3 * up:.1f} / -{1e3 * down:.1f} (closed form +{1e3 * closed_up:.1f})",
            "PASS" if ok else "FAIL",
            ("matches" if ok else "does not match") + (
                "; the paper's 7 ms is the 0.1 m case" if paper else
                f"; at {h:g} m the same error gives only ~{1e3 * closed_up:.0f} ms"),
            dict(height=h, shift_up=up, shift_down=down, closed_form_up=closed_up),
            kind=FREE_FALL_CHECK))
    return rows


def _finite_max(*values: float) -> float:
    finite = [v for v in values if math.isfinite(v)]
    return max(finite) if finite else math.nan


def _largest(forces: GroundForces, name: str) -> tuple[float, str]:
    """The largest value of field `name` over the runs of `forces`, and its run."""
    values = {r.run: getattr(r, name) for r in forces.runs if math.isfinite(getattr(r, name))}
    if not values:
        return math.nan, ""
    run = max(values, key=values.get)
    return values[run], run


def claim_peak_impact_force(compliant: CaseEvidence, rigid: CaseEvidence, *,
                            grounds: Sequence[GroundForces] = ()) -> ClaimRow:
    """The paper's 1600 N against the model's normal GRF of the 0.2 m drops, each value named
    for what it is: the simulated series' peak (1 ms samples), the touchdown re-simulated at a
    0.1 ms step, and the ground law's closed-form value at touchdown D v0 (which a sampled series
    cannot hold: the spike decays within about a millisecond).  `grounds[0]` holds the runs on
    the paper's ground; further grounds (the soft pad of the experiment) are shown beside it.
    Graded on D v0, the force the simulation converges to as its step shrinks (on a ground whose
    law has no D v0, on the largest simulated value)."""
    config = compliant.config
    g, h = config.drop.gravity, config.drop.drop_height
    mass = total_mass(config)
    velocity = g * free_fall_time(h, g)  # the free-fall impact speed sqrt(2 g h) [m/s]
    point = point_mass_peak_force(mass, velocity, config.ground.stiffness, config.ground.damping)
    if not grounds:  # the metrics alone: the sampled series and D v0
        grounds = [GroundForces("paper's ground", config.ground.stiffness, config.ground.damping,
                                [ForcePeaks(f"{e.name}, {label}", m.sampled_peak_grf, math.nan,
                                            m.touchdown_grf)
                                 for e in (compliant, rigid)
                                 for label, m in (("no reflex", e.no_reflex),
                                                  ("best reflex", e.best_metrics))])]
    paper_ground = grounds[0]
    sampled, sampled_run = _largest(paper_ground, "sampled")
    close, close_run = _largest(paper_ground, "close_up")
    touchdown, touchdown_run = _largest(paper_ground, "touchdown")
    simulated = _finite_max(sampled, close)
    graded = touchdown if math.isfinite(touchdown) else simulated
    rel = graded / PAPER_PEAK_FORCE - 1.0
    ok = abs(rel) <= 0.15
    step_ms = 1e3 * (paper_ground.runs[0].close_up_step if paper_ground.runs else math.nan)
    value = (f"{paper_ground.ground} (K = {paper_ground.stiffness:g} N/m, D = "
             f"{paper_ground.damping:g} N s/m): simulated {sampled:.0f} N (1 ms samples, "
             f"{sampled_run})")
    if math.isfinite(close):
        value += f", {close:.0f} N at a {step_ms:g} ms step ({close_run})"
    value += (f"; closed form at touchdown D v0 = {touchdown:.0f} N ({touchdown_run}); a rigid "
              f"{mass:.2f} kg point mass: {point:.0f} N")
    data = dict(paper=PAPER_PEAK_FORCE, sampled=sampled, close_up=close, touchdown=touchdown,
                graded=graded, point_mass=point)
    others = []
    for other in grounds[1:]:
        o_sampled, _ = _largest(other, "sampled")
        o_close, _ = _largest(other, "close_up")
        o_touchdown, _ = _largest(other, "touchdown")
        o_simulated = _finite_max(o_sampled, o_close)
        value += (f"; {other.ground} (K = {other.stiffness:g} N/m, D = {other.damping:g} N s/m):"
                  f" simulated {o_sampled:.0f} N (1 ms samples)"
                  + (f", {o_close:.0f} N at a {step_ms:g} ms step" if math.isfinite(o_close)
                     else "") + f", D v0 = {o_touchdown:.0f} N")
        appears = abs(o_simulated / PAPER_PEAK_FORCE - 1.0) <= 0.15
        others.append(f"on the {other.ground} the largest simulated force is "
                      f"{o_simulated:.0f} N: 1600 N {'appears' if appears else 'does not appear'}"
                      " (the body's deceleration on the spring, not a touchdown spike, sets it)")
        key = other.ground.replace(" ", "_").replace("'", "")
        data.update({f"{key}_sampled": o_sampled, f"{key}_close_up": o_close,
                     f"{key}_touchdown": o_touchdown})
    if ok:
        reason = "within 15% of 1600 N"
    else:
        reason = (f"D v0 is {100 * rel:+.0f}% vs 1600 N: the linear ground's force jumps to D v "
                  "the instant the foot lands, whatever the leg does after it (a little below "
                  "D sqrt(2 g h): the slider damping slows the fall), and decays within about a "
                  "millisecond, so a sampled series shows less the coarser it is"
                  + (f" ({sampled:.0f} N at 1 ms samples, {close:.0f} N at {step_ms:g} ms)"
                     if math.isfinite(close) else f" ({sampled:.0f} N at 1 ms samples)")
                  + ("; the paper's 1600 N lies between the sampled peak and D v0"
                     if sampled < PAPER_PEAK_FORCE < touchdown else ""))
    reason = "; ".join([reason, *others])
    return ClaimRow(
        "peak_impact_force", "V",
        "The peak impact force for the given drop height can reach 1600 N.",
        f"largest normal GRF of the {h:g} m drops (both cases, with and without reflex), "
        "simulated and at touchdown in closed form [N]",
        "up to 1600 N", value, "PASS" if ok else "DIFFERS", reason, data)


def claim_detection_lead(detection: DetectionResult, *,
                         pad: DetectionResult | None = None,
                         pad_ground: str = "soft pad") -> ClaimRow:
    """The paper's 25 ms lead of the audio over the joint torque sensor against the simulated
    sensors' lead, on the paper's ground (`detection`) and on the soft pad of the experiment
    (`pad`, when given).  PASS when the lead is within 5 ms of 25 ms on either ground."""
    def matches(d: DetectionResult) -> bool:
        return abs(d.lead - PAPER_DETECTION_LEAD) <= 0.005

    def text(d: DetectionResult) -> str:
        return (f"{1e3 * d.lead:.0f} ms (contact {1e3 * d.contact_detection:.0f} ms, torque "
                f"{1e3 * d.torque_detection:.0f} ms after release)")

    value = f"paper's ground: {text(detection)}"
    data = dict(lead=detection.lead, contact=detection.contact_detection,
                torque=detection.torque_detection)
    ok = matches(detection)
    if pad is not None:
        value += f"; {pad_ground}: {text(pad)}"
        data.update(pad_lead=pad.lead, pad_contact=pad.contact_detection,
                    pad_torque=pad.torque_detection)
        ok = ok or matches(pad)
    if ok:
        reason = "matches" + (f" on the {pad_ground}" if pad is not None and matches(pad)
                              else " on the paper's ground")
    else:
        reason = ("the contact sensor leads, but by far less: the ideal, unfiltered deflection "
                  "sensor feels the impact within milliseconds on the K = 30 kN/m ground")
        if pad is not None:
            reason += (f", and still within {1e3 * pad.lead:.0f} ms on the {pad_ground} of the "
                       "experiment: a softer, less damped ground delays the torque by a few "
                       "milliseconds only; the 25 ms is not the ground's (the experiment's real, "
                       "filtered torque signal and its audio detector are not modelled)")
        else:
            reason += " (the experiment used a soft rubber pad and a real, filtered torque signal)"
    return ClaimRow(
        "detection_lead", "VI",
        "The audio signal has detected the event 25 ms before it is sensed by the joint torque "
        "sensor.",
        f"0.1 m drop: torque-sensor detection (|tau_s| > {detection.torque_threshold:g} N m) "
        f"minus fast contact-sensor detection (F_z > {detection.contact_threshold:g} N, "
        f"{1e3 * detection.contact_latency:g} ms latency) [ms]",
        "25 ms", value, "PASS" if ok else "DIFFERS", reason, data)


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
                    pad_detection: DetectionResult | None = None,
                    grounds: Sequence[GroundForces] = (),
                    significant: float = SIGNIFICANT_REDUCTION) -> list[ClaimRow]:
    """Every claim row, computed from the evidence passed in; `significant` is the fraction
    by which a reflex must lower tau* to count as a significant reduction; `grounds` the GRF
    of the 0.2 m drops on the paper's ground and on the soft pad, `pad_detection` the 0.1 m
    detection on the soft pad (both optional)."""
    rows = [
        claim_compliant_lower_torque(compliant, rigid, significant=significant),
        claim_compliant_larger_grf(compliant, rigid),
        claim_compliant_peak_later(compliant, rigid),
        claim_safe_region(compliant),
        claim_rigid_reflex_before_impact(rigid),
        claim_compliant_post_impact_helps(compliant, significant=significant),
        claim_rigid_needs_prediction(rigid, significant=significant),
        claim_reflex_timing_depends_on_stiffness(compliant, rigid, significant=significant),
        claim_peak_impact_force(compliant, rigid, grounds=grounds),
    ]
    rows += list(impact_rows)
    if detection is not None:
        rows += [claim_detection_lead(detection, pad=pad_detection),
                 claim_experiment_impact_time(detection, compliant.config.drop.gravity)]
    return rows
