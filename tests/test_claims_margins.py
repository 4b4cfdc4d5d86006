"""Threshold-based verdicts: the MARGINAL rule on constructed cases, claim 2's like-with-like
touchdown forces against the closed-form Kelvin-Voigt force D v0, and claim 4's "by
construction" beside the paper's drive."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from hopleg_test_support import synthetic_metrics as _metrics

from drake_hopleg.claims.evidence import (
    BEST,
    DETECTED,
    CaseEvidence,
    SeedRun,
    ground_forces,
    simulated_impact_times,
)
from drake_hopleg.claims.forces import (
    CLOSE_UP_TOLERANCE,
    claim_compliant_larger_grf,
    touchdown_peaks,
)
from drake_hopleg.claims.rows import (
    claim_rigid_needs_prediction,
    claim_safe_region,
    evaluate_claims,
)
from drake_hopleg.claims.verdicts import MARGINAL, VERDICTS, Margin, graded
from drake_hopleg.landing.reflex import NO_REFLEX, LearnedReflex
from drake_hopleg.scenario import load_scenario
from drake_hopleg.trial.flight import predicted_touchdown_time, slider_fall
from drake_hopleg.trial.safety import ANSWER_DRIVE


def _case(name: str, none: float, best: float, detected: float, n: int = 10) -> CaseEvidence:
    """A case whose seeds all give tau* `best` (timed) and `detected` [N m] (zero-width
    intervals, as the clamped optimum gives)."""
    timed, sensed = LearnedReflex(0.19, 0.26, 0.5), LearnedReflex(0.0, 0.12, 0.35,
                                                                 trigger="contact")
    runs = ([SeedRun(name, BEST, i, timed, _metrics(best)) for i in range(n)]
            + [SeedRun(name, DETECTED, i, sensed, _metrics(detected)) for i in range(n)])
    return CaseEvidence(name=name, config=load_scenario(name, overrides=[ANSWER_DRIVE.override]),
                        no_reflex=_metrics(none), best=timed, best_metrics=_metrics(best),
                        detected=sensed, detected_metrics=_metrics(detected),
                        grf_peak_time_after_impact=0.0, predicted_impact=0.203, runs=runs)


COMPLIANT = _case("compliant", 180.0, 103.0, 105.0)


def test_the_margin_of_a_step_verdict_is_where_it_flips() -> None:
    # "PASS when the value 0.11 exceeds the threshold": flips at 0.11.
    margin = Margin.of(lambda t: "PASS" if 0.11 > t else "FAIL", 0.10)
    assert margin.verdict == "PASS" and margin.nearest[0] == pytest.approx(0.11, rel=1e-9)
    assert margin.margin == pytest.approx(0.10, rel=1e-6) and margin.marginal
    assert (margin.low, margin.high, margin.other) == ("PASS", "FAIL", "FAIL")
    far = Margin.of(lambda t: "PASS" if 0.40 > t else "FAIL", 0.10)
    assert far.margin == pytest.approx(3.0, rel=1e-6) and not far.marginal
    never = Margin.of(lambda t: "PASS", 0.10)
    assert never.nearest is None and math.isnan(never.margin) and not never.marginal
    below = Margin.of(lambda t: "PASS" if 0.06 < t else "FAIL", 0.10)  # flips 40 % below
    assert below.margin == pytest.approx(-0.4, rel=1e-6) and below.marginal
    with pytest.raises(ValueError, match="threshold"):
        Margin.of(lambda t: "PASS", 0.0)


def test_a_reduction_of_11_percent_against_10_is_marginal_and_40_is_not() -> None:
    assert MARGINAL in VERDICTS
    # The rigid leg's contact-triggered reflex: 247 -> 220 N m is 11 % (the full run's case).
    eleven = _case("rigid", 247.0, 185.0, 247.0 * 0.89)
    row = graded(lambda t: claim_rigid_needs_prediction(eleven, significant=t), 0.10,
                 name="practical reduction", depends="tau* 220 N m against 123 N m")
    assert row.verdict == MARGINAL
    assert row.data["verdict_at_threshold"] == "FAIL"  # 11 % > 10 %: "a detected reflex helps"
    assert row.data["nearest_flip"] == pytest.approx(0.11, rel=1e-6)
    assert row.data["margin"] == pytest.approx(0.10, rel=1e-5)
    assert "FAIL at the 10 % practical reduction, PASS from 11 %" == row.qualifier
    assert "220 N m against 123 N m" in row.reason and "margin +10 %" in row.margin
    forty = _case("rigid", 247.0, 185.0, 247.0 * 0.60)
    row = graded(lambda t: claim_rigid_needs_prediction(forty, significant=t), 0.10,
                 name="practical reduction")
    assert row.verdict == "FAIL" and not row.data["marginal"]
    assert row.data["margin"] == pytest.approx(3.0, rel=1e-5) and row.qualifier == ""
    assert "sensitivity: FAIL at 5 %, FAIL at 10 %, FAIL at 15 %" in row.margin


def test_evaluate_claims_grades_claims_7_and_8_as_marginal_and_names_the_limit() -> None:
    rigid = _case("rigid", 247.0, 185.0, 220.0)
    rows = {r.claim_id: r for r in evaluate_claims(COMPLIANT, rigid)}
    for claim_id in ("rigid_needs_prediction", "timing_depends_on_stiffness"):
        row = rows[claim_id]
        assert row.verdict == MARGINAL, row.reason
        assert ("the rigid leg with the contact-triggered reflex sees 220 N m against the 123 "
                "N m limit (outside)") in row.reason
        assert "not protected without prediction stands although the reduction is 11 %" \
            in row.reason
    # claim 6 passes on the same rule with a 42 % reduction: not marginal, its margin shown
    six = rows["compliant_post_impact_reflex_helps"]
    assert six.verdict == "PASS" and six.margin and not six.data["marginal"]
    assert rows["compliant_lower_link_torque"].verdict == "PASS"


def test_claim_4_passes_by_construction_and_shows_the_paper_drive() -> None:
    paper = dataclasses.replace(_metrics(105.0), peak_motor_torque_reflected=444.0)
    clamped = dataclasses.replace(COMPLIANT, best_metrics=dataclasses.replace(
        _metrics(103.0), peak_motor_torque_reflected=244.8), paper_drive_metrics=paper)
    row = claim_safe_region(clamped)
    assert row.verdict == "PASS" and row.qualifier == "by construction of the current clamp"
    assert "paper's drive (voltage limit only, Fig. 8): |N Kt i| 444 vs 245" in row.value
    assert "1.8 x its limit: the clamp, not the reflex" in row.reason
    assert row.data["paper_drive_motor"] == 444.0


def test_claim_2_compares_like_with_like_against_the_closed_form_touchdown_force() -> None:
    """Both legs dropped without a reflex land at the same speed v0, so the Kelvin-Voigt force
    at touchdown is D v0 for both, v0 from the closed-form fall (slider damping included); claim
    2's touchdown numbers come from one method, the 0.1 ms close-ups, and agree with D v0
    within CLOSE_UP_TOLERANCE (and with each other within 1 %)."""
    configs = {case: load_scenario(case, overrides=[ANSWER_DRIVE.override])
               for case in ("compliant", "rigid")}
    forces = ground_forces("paper's ground", {
        f"{case}, {label}": (config, NO_REFLEX)
        for case, config in configs.items() for label in ("no reflex", "best reflex")})
    cases = {case: dataclasses.replace(_case(case, 180.0, 103.0, 105.0), config=config)
             for case, config in configs.items()}
    peaks = touchdown_peaks(cases["compliant"], cases["rigid"], [forces])
    assert peaks["method"] == "touchdown re-simulated at a 0.1 ms step"
    for case, config in configs.items():
        _, zdot = slider_fall(config, predicted_touchdown_time(config))
        dv0 = config.ground.damping * abs(float(zdot))  # closed form, no contact simulated
        assert dv0 == pytest.approx(1000.0 * math.sqrt(2 * 9.81 * 0.2), rel=0.02)
        for run in ("best", "no_reflex"):
            assert peaks[f"{case}_{run}"] == pytest.approx(dv0, rel=CLOSE_UP_TOLERANCE)
            assert peaks[f"{case}_{run}"] < dv0  # the discrete contact averages the spike
    assert peaks["compliant_best"] == pytest.approx(peaks["rigid_best"], rel=0.01)
    row = claim_compliant_larger_grf(cases["compliant"], cases["rigid"], grounds=[forces])
    assert (row.data["compliant"], row.data["rigid"]) == (peaks["compliant_best"],
                                                         peaks["rigid_best"])
    assert "equal within" in row.reason
    # Without close-ups both legs' closed-form D v0, never one of each.
    landed = {case: dataclasses.replace(e, best_metrics=dataclasses.replace(
        e.best_metrics, touchdown_grf=1950.0 + i)) for i, (case, e) in enumerate(cases.items())}
    bare = touchdown_peaks(landed["compliant"], landed["rigid"])
    assert bare["method"] == "closed form D v0"
    assert (bare["compliant_best"], bare["rigid_best"]) == (1950.0, 1951.0)


def test_free_fall_probes_simulate_the_flight_from_release() -> None:
    config = load_scenario("compliant")
    released = simulated_impact_times(config, [0.1, 0.2], from_release=True)
    for height, impact in released.items():
        probe = load_scenario("compliant", overrides=[f"drop.drop_height={height}"])
        # the simulated flight lands where the closed-form fall (with slider damping) does
        assert impact == pytest.approx(predicted_touchdown_time(probe), abs=1e-3)
        assert impact == pytest.approx(math.sqrt(2 * height / 9.81), abs=2e-3)
    assert np.isfinite(list(released.values())).all()
