"""The claims table: one function per claim of the paper turning evidence into a `ClaimRow`
(`drake_hopleg.claims.verdicts`: the paper's words, the quantity, the value here, the verdict
and the reason), the paper's own numbers, and `evaluate_claims`, which computes every row and
grades every threshold-based one with its margin (`graded`: MARGINAL when the verdict flips
within +/- 50 % of its threshold).  The ground-force claims are in `drake_hopleg.claims.forces`,
the free-fall checks in `drake_hopleg.claims.freefall`.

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

from drake_hopleg.analysis.detection import DetectionResult
from drake_hopleg.claims.evidence import (
    BEST,
    DETECTED,
    IMPACT_TRANSIENT,
    CaseEvidence,
    GroundForces,
)
from drake_hopleg.claims.forces import (  # noqa: F401  (re-exported: the claims live here)
    GRF_EQUAL_TOLERANCE,
    PAPER_PEAK_FORCE,
    PEAK_FORCE_TOLERANCE,
    claim_compliant_larger_grf,
    claim_peak_impact_force,
)
from drake_hopleg.claims.freefall import (  # noqa: F401  (re-exported)
    IMPACT_TIME_TOLERANCE,
    impact_time_rows,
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
from drake_hopleg.claims.verdicts import (  # noqa: F401  (re-exported)
    CLAIM,
    FREE_FALL_CHECK,
    KINDS,
    MARGINAL,
    NOT_STATED,
    VERDICTS,
    ClaimRow,
    graded,
    milliseconds,
    percent,
)
from drake_hopleg.trial.safety import MOTOR_LIMIT_ALLOWANCE, drive_label, motor_limit_at_link

DETECTED_TRIGGERS = ("contact", "torque")
# A reflex "helps" when it lowers tau* by more than this fraction, by the rule of
# `drake_hopleg.claims.stats` (the 90 % bootstrap interval of the median over seeds).
SIGNIFICANT_REDUCTION = PRACTICAL_REDUCTION
PAPER_DETECTION_LEAD = 0.025  # s, Sec. VI: audio 25 ms before the joint torque sensor
DETECTION_TOLERANCE = 0.005  # s: a simulated lead within this of 25 ms matches
PAPER_EXPERIMENT_IMPACT = 0.125  # s, Sec. VI: impact 125 ms after release (10 cm drop)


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


def claim_compliant_peak_later(compliant: CaseEvidence, rigid: CaseEvidence, *,
                               transient: float = IMPACT_TRANSIENT) -> ClaimRow:
    grf = compliant.grf_peak_time_after_impact
    c0 = compliant.no_reflex.peak_link_torque_time_after_impact
    cb = compliant.best_metrics.peak_link_torque_time_after_impact
    r0 = rigid.no_reflex.peak_link_torque_time_after_impact
    later0 = c0 - grf > transient
    laterb = cb - grf > transient
    if later0 and laterb:
        verdict = "PASS"
        reason = (f"both peaks come > {milliseconds(transient)} after the GRF peak "
                  f"({1e3 * grf:.0f} ms), while the body decelerates")
    elif later0 or laterb:
        verdict = "DIFFERS"
        reason = (f"only the {'no-reflex' if later0 else 'best-reflex'} peak comes "
                  f"> {milliseconds(transient)} after the GRF peak")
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
    `MOTOR_LIMIT_ALLOWANCE` (a clamped current sits at its limit).  On the current-limited
    drive the motor check passes by construction of the clamp: the row says so in its
    qualifier and shows the same reflex on the paper's drive beside it
    (`CaseEvidence.paper_drive_metrics`, the drop of Fig. 8)."""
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
    paper = compliant.paper_drive_metrics
    beside, data = "", {}
    if paper is not None:
        p_motor, p_link = paper.peak_motor_torque_reflected, paper.peak_link_torque
        beside = (f"; the same reflex on the paper's drive (voltage limit only, Fig. 8): "
                  f"|N Kt i| {p_motor:.0f} vs {motor_limit:.0f}, |tau| {p_link:.1f} vs "
                  f"{link_limit:g}")
        data = dict(paper_drive_motor=p_motor, paper_drive_link=p_link)
    qualifier = ""
    if clamped:
        reasons.append("motor torque inside by construction (the current clamp)" if ok_motor
                       else "motor torque outside although the current is clamped")
        if ok_motor:
            qualifier = "by construction of the current clamp"
            if paper is not None:
                reasons.append(
                    "on the paper's drive the motor torque is "
                    + ("inside too" if paper.peak_motor_torque_reflected
                       <= motor_limit * (1.0 + MOTOR_LIMIT_ALLOWANCE) else
                       f"{paper.peak_motor_torque_reflected / motor_limit:.1f} x its limit: "
                       "the clamp, not the reflex, keeps the motor inside"))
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
        f"{inside} of {len(runs)} seeds inside both{beside}",
        verdict, "; ".join(reasons),
        dict(link=tau, link_limit=link_limit, motor=motor, motor_limit=motor_limit,
             seeds_inside=inside, seeds=len(runs), current_limited=bool(clamped), **data),
        qualifier=qualifier)


def claim_detection_lead(detection: DetectionResult, *,
                         pad: DetectionResult | None = None,
                         pad_ground: str = "soft pad",
                         tolerance: float = DETECTION_TOLERANCE) -> ClaimRow:
    """The paper's 25 ms lead of the audio over the joint torque sensor against the simulated
    sensors' lead, on the paper's ground (`detection`) and on the soft pad of the experiment
    (`pad`, when given).  PASS when the lead is within `tolerance` (5 ms) of 25 ms on either
    ground."""
    def matches(d: DetectionResult) -> bool:
        return abs(d.lead - PAPER_DETECTION_LEAD) <= tolerance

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


def _against_limit(case: CaseEvidence, kind: str) -> str:
    """tau* of a case's reflex of `kind` (median over seeds) against the link torque limit."""
    tau, limit = Spread.of(case.taus(kind)).median, case.config.safety.link_torque_limit
    reflex = "the contact-triggered reflex" if kind == DETECTED else "the best timed reflex"
    return (f"the {case.name} leg with {reflex} sees {tau:.0f} N m against the {limit:g} N m "
            f"limit ({'inside' if tau < limit else 'outside'})")


def _reduction_depends(compliant: CaseEvidence, rigid: CaseEvidence) -> dict[str, str]:
    """What each reduction-graded claim rests on apart from the practical threshold: the
    absolute tau* against the gearbox's limit, which no threshold moves."""
    rigid_detected = Spread.of(rigid.reductions(DETECTED)).median
    rigid_point = (f"{_against_limit(rigid, DETECTED)}, so the paper's point that the rigid "
                   "leg is not protected without prediction "
                   + ("stands" if Spread.of(rigid.taus(DETECTED)).median
                      >= rigid.config.safety.link_torque_limit else "does not stand")
                   + f" although the reduction is {100 * rigid_detected:.0f} %")
    return {
        "compliant_lower_link_torque": f"{_against_limit(compliant, BEST)}; "
                                       f"{_against_limit(rigid, BEST)}",
        "compliant_post_impact_reflex_helps": _against_limit(compliant, DETECTED),
        "rigid_needs_prediction": rigid_point,
        "timing_depends_on_stiffness": f"{_against_limit(compliant, DETECTED)}; {rigid_point}",
    }


def evaluate_claims(compliant: CaseEvidence, rigid: CaseEvidence, *,
                    impact_rows: Sequence[ClaimRow] = (),
                    detection: DetectionResult | None = None,
                    pad_detection: DetectionResult | None = None,
                    grounds: Sequence[GroundForces] = (),
                    significant: float = SIGNIFICANT_REDUCTION) -> list[ClaimRow]:
    """Every claim row, computed from the evidence passed in; `significant` is the fraction
    by which a reflex must lower tau* to count as a significant reduction; `grounds` the GRF
    of the 0.2 m drops on the paper's ground and on the soft pad, `pad_detection` the 0.1 m
    detection on the soft pad (both optional).  Every threshold-based row is `graded`: its
    margin and sensitivity shown, MARGINAL when it flips within +/- 50 % of its threshold."""
    depends = _reduction_depends(compliant, rigid)

    def reduction(claim, *cases) -> ClaimRow:
        claim_id = claim(*cases, significant=significant).claim_id
        return graded(lambda t: claim(*cases, significant=t), significant,
                      name="practical reduction", depends=depends[claim_id])

    rows = [
        reduction(claim_compliant_lower_torque, compliant, rigid),
        graded(lambda t: claim_compliant_larger_grf(compliant, rigid, grounds=grounds,
                                                    equal_tolerance=t),
               GRF_EQUAL_TOLERANCE, name="equal-GRF tolerance"),
        graded(lambda t: claim_compliant_peak_later(compliant, rigid, transient=t),
               IMPACT_TRANSIENT, name="impact transient", fmt=milliseconds),
        claim_safe_region(compliant),
        claim_rigid_reflex_before_impact(rigid),
        reduction(claim_compliant_post_impact_helps, compliant),
        reduction(claim_rigid_needs_prediction, rigid),
        reduction(claim_reflex_timing_depends_on_stiffness, compliant, rigid),
        graded(lambda t: claim_peak_impact_force(compliant, rigid, grounds=grounds,
                                                 tolerance=t),
               PEAK_FORCE_TOLERANCE, name="tolerance around 1600 N"),
    ]
    rows += list(impact_rows)
    if detection is not None:
        rows += [graded(lambda t: claim_detection_lead(detection, pad=pad_detection,
                                                       tolerance=t),
                        DETECTION_TOLERANCE, name="tolerance around 25 ms", fmt=milliseconds),
                 claim_experiment_impact_time(detection, compliant.config.drop.gravity)]
    return rows
