"""The claims graded over seeds: the statistical rule on known samples, the grading of claims on
synthetic evidence (pass, fail, inconclusive), claims 7 and 8 consistent by construction, and
"without prediction" meaning a reflex started by the detected impact."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from hopleg_test_support import synthetic_metrics as _metrics

from drake_hopleg.claims.evidence import (
    BEST,
    DETECTED,
    DETECTED_TRIGGER,
    CaseEvidence,
    SeedRun,
    gather_case_evidence,
    seed_rows,
    with_trigger,
)
from drake_hopleg.claims.report import claims_summary
from drake_hopleg.claims.rows import (
    claim_compliant_lower_torque,
    claim_compliant_post_impact_helps,
    claim_reflex_timing_depends_on_stiffness,
    claim_rigid_needs_prediction,
    claim_rigid_reflex_before_impact,
    no_prediction_effect,
)
from drake_hopleg.claims.stats import (
    ABOVE,
    BELOW,
    CONFIDENCE,
    INCONCLUSIVE,
    PRACTICAL_REDUCTION,
    Spread,
    compare,
    helps,
)
from drake_hopleg.landing.reflex import LearnedReflex
from drake_hopleg.scenario import load_scenario
from drake_hopleg.trial.simulate import simulate_drop

# --- the rule on known samples ----------------------------------------------------------------


def test_spread_of_known_samples() -> None:
    s = Spread.of([1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0, 9.0, 10.0, math.nan])
    assert s.n == 10 and s.median == 5.5  # the NaN is dropped
    assert (s.q25, s.q75) == (pytest.approx(3.25), pytest.approx(7.75))
    assert s.lo <= s.median <= s.hi and s.confidence == CONFIDENCE
    # a percentile bootstrap interval of the median lies between sample values
    assert 2.0 <= s.lo < 5.5 < s.hi <= 9.0
    assert Spread.of([1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0, 9.0, 10.0]) == s  # reproducible
    one = Spread.of([0.3])
    assert (one.n, one.median, one.lo, one.hi) == (1, 0.3, 0.3, 0.3)
    same = Spread.of([0.2] * 5)
    assert same.lo == same.hi == same.median == 0.2
    empty = Spread.of([])
    assert empty.n == 0 and math.isnan(empty.median)
    with pytest.raises(ValueError, match="confidence"):
        Spread.of([1.0, 2.0], confidence=1.5)


def test_bootstrap_interval_of_the_median_matches_its_large_sample_width() -> None:
    # The median of n normal samples has standard error sqrt(pi / 2) sigma / sqrt(n): the 90 %
    # interval is about +/- 1.645 of it.
    n, sigma = 400, 1.0
    x = np.random.default_rng(1).normal(0.0, sigma, n)
    s = Spread.of(x)
    expected = 1.645 * math.sqrt(math.pi / 2) * sigma / math.sqrt(n)
    assert 0.5 * (s.hi - s.lo) == pytest.approx(expected, rel=0.3)
    assert s.lo < 0.0 < s.hi


def test_the_rule_grades_above_below_and_inconclusive() -> None:
    assert compare(Spread.of([0.30, 0.32, 0.35, 0.31, 0.33]), 0.1) == ABOVE
    assert compare(Spread.of([0.01, 0.03, 0.02, 0.04, 0.00]), 0.1) == BELOW
    assert compare(Spread.of([0.02, 0.05, 0.08, 0.12, 0.15, 0.18]), 0.1) == INCONCLUSIVE
    assert compare(Spread.of([]), 0.1) == INCONCLUSIVE
    # one sample: a single run against the threshold
    assert helps(Spread.of([0.11])) == ABOVE and helps(Spread.of([0.09])) == BELOW
    # the threshold is a parameter, with PRACTICAL_REDUCTION the default
    assert helps(Spread.of([0.15] * 3), threshold=0.2) == BELOW
    assert helps(Spread.of([PRACTICAL_REDUCTION + 1e-3] * 3)) == ABOVE
    text = Spread.of([0.1, 0.2, 0.3]).text(100.0, ".0f", "%")
    assert text.startswith("20% [") and "n = 3" in text and "IQR" in text


# --- claims on synthetic evidence -------------------------------------------------------------


def _case(name: str, none: float, best: list[float], detected: list[float], *,
          t1: float = 0.19) -> CaseEvidence:
    """A case whose seeds' reflexes give the tau* values `best` and `detected` [N m]."""
    timed, sensed = LearnedReflex(t1, 0.26, 0.5), LearnedReflex(0.0, 0.12, 0.35,
                                                                 trigger="contact")
    runs = ([SeedRun(name, BEST, i, dataclasses.replace(timed, seed=i), _metrics(t))
             for i, t in enumerate(best)]
            + [SeedRun(name, DETECTED, i, dataclasses.replace(sensed, seed=i), _metrics(t))
               for i, t in enumerate(detected)])
    return CaseEvidence(name=name, config=load_scenario(name), no_reflex=_metrics(none),
                        best=timed, best_metrics=_metrics(best[0]), detected=sensed,
                        detected_metrics=_metrics(detected[0]), grf_peak_time_after_impact=0.0,
                        predicted_impact=0.203, runs=runs)


def _around(value: float, n: int = 10, spread: float = 0.02) -> list[float]:
    return list(value * (1.0 + np.linspace(-spread, spread, n)))


COMPLIANT = _case("compliant", 180.0, _around(100.0), _around(105.0))  # ~42 % lower
RIGID_PASS = _case("rigid", 240.0, _around(185.0), _around(236.0))  # timed 23 %, detected 2 %


def test_claims_pass_on_evidence_that_reproduces_the_paper() -> None:
    assert claim_compliant_lower_torque(COMPLIANT, RIGID_PASS).verdict == "PASS"
    assert claim_rigid_reflex_before_impact(RIGID_PASS).verdict == "PASS"
    six = claim_compliant_post_impact_helps(COMPLIANT)
    assert six.verdict == "PASS" and six.data["n"] == 10
    assert six.data["reduction_lo"] > PRACTICAL_REDUCTION
    seven = claim_rigid_needs_prediction(RIGID_PASS)
    assert seven.verdict == "PASS", seven.reason
    assert seven.data["reduction_detected"] == pytest.approx(1 - 236 / 240, abs=1e-3)
    assert "[" in seven.value and "n = 10" in seven.value  # the spread is shown
    assert claim_reflex_timing_depends_on_stiffness(COMPLIANT, RIGID_PASS).verdict == "PASS"


def test_claims_fail_on_evidence_that_contradicts_the_paper() -> None:
    rigid = _case("rigid", 240.0, _around(185.0), _around(200.0))  # detected: 17 % lower
    seven = claim_rigid_needs_prediction(rigid)
    eight = claim_reflex_timing_depends_on_stiffness(COMPLIANT, rigid)
    assert seven.verdict == "FAIL" and eight.verdict == "FAIL"
    assert "helps both" in eight.reason
    weak = _case("compliant", 180.0, _around(100.0), _around(175.0))
    assert claim_compliant_post_impact_helps(weak).verdict == "FAIL"
    assert claim_compliant_lower_torque(RIGID_PASS, COMPLIANT).verdict == "FAIL"
    late = _case("rigid", 240.0, _around(185.0), _around(236.0), t1=0.22)
    assert claim_rigid_reflex_before_impact(late).verdict == "FAIL"


def test_borderline_evidence_is_inconclusive_not_a_verdict() -> None:
    # the rigid detected reductions straddle 10 %: 0 % ... 20 %
    rigid = _case("rigid", 240.0, _around(185.0), list(240.0 * (1 - np.linspace(0, 0.2, 10))))
    seven = claim_rigid_needs_prediction(rigid)
    eight = claim_reflex_timing_depends_on_stiffness(COMPLIANT, rigid)
    assert seven.verdict == eight.verdict == "DIFFERS"
    assert "inconclusive" in seven.reason and "inconclusive" in eight.reason
    assert seven.data["reduction_detected_lo"] < PRACTICAL_REDUCTION
    assert seven.data["reduction_detected_hi"] > PRACTICAL_REDUCTION
    # one seed only: a zero-width interval, so the single run decides (5 % < 10 %)
    single = _case("rigid", 240.0, [185.0], [240.0 * 0.95])
    assert claim_rigid_needs_prediction(single).verdict == "PASS"


def test_claims_7_and_8_agree_by_construction() -> None:
    rng = np.random.default_rng(3)
    for _ in range(40):
        mean = rng.uniform(-0.05, 0.35)
        rigid = _case("rigid", 240.0, _around(185.0),
                      list(240.0 * (1 - rng.normal(mean, 0.05, 10))))
        compliant = _case("compliant", 180.0, _around(100.0),
                          list(180.0 * (1 - rng.normal(rng.uniform(0.0, 0.5), 0.05, 10))))
        seven = claim_rigid_needs_prediction(rigid)
        eight = claim_reflex_timing_depends_on_stiffness(compliant, rigid)
        grade = no_prediction_effect(rigid)[1]
        # one evidence quantity and one grade, read by both claims
        assert seven.data["rigid_no_prediction_grade"] == grade
        assert eight.data["rigid_no_prediction_grade"] == grade
        assert seven.data["reduction_detected"] == pytest.approx(eight.data["rigid_reduction"])
        # "a detected reflex helps the rigid leg" (claim 7 FAIL) <=> claim 8 finds it helps too
        assert (seven.verdict == "FAIL") == (grade == ABOVE)
        if grade == ABOVE:
            assert eight.verdict == "FAIL"
        if eight.verdict == "PASS":  # "rigid: does not help after the impact"
            assert grade == BELOW and seven.verdict in ("PASS", "DIFFERS")


def test_without_prediction_reads_only_the_detected_reflex() -> None:
    # The timed reflexes (which may anticipate the impact) do not enter claims 6 and 8 at all.
    other = _case("compliant", 180.0, _around(170.0), _around(105.0))
    for claim in (claim_compliant_post_impact_helps,):
        assert claim(other).value == claim(COMPLIANT).value
    assert (claim_reflex_timing_depends_on_stiffness(other, RIGID_PASS).value
            == claim_reflex_timing_depends_on_stiffness(COMPLIANT, RIGID_PASS).value)
    assert "detected impact" in claim_rigid_needs_prediction(RIGID_PASS).quantity
    with pytest.raises(ValueError, match="trigger"):
        with_trigger(load_scenario("rigid"), "predicted")
    with pytest.raises(ValueError, match="kind"):
        COMPLIANT.seed_runs("post_impact")


def test_detected_runs_are_simulated_with_the_sensor_trigger() -> None:
    config = load_scenario("rigid", overrides=["drop.horizon=0.3"])
    timed = LearnedReflex(0.19, 0.26, 0.5)
    sensed = LearnedReflex(0.0, 0.06, 0.5, trigger=DETECTED_TRIGGER)
    evidence = gather_case_evidence("rigid", config, best={0: timed}, detected={0: sensed})
    assert evidence.detected_trigger == "contact"
    run = evidence.seed_runs(DETECTED)[0]
    on_contact = simulate_drop(sensed.reflex.applied_to(with_trigger(config))).metrics
    at_time = simulate_drop(sensed.reflex.applied_to(config)).metrics  # t1 = 0: at release
    assert run.metrics.peak_link_torque == pytest.approx(on_contact.peak_link_torque)
    assert run.metrics.peak_link_torque != pytest.approx(at_time.peak_link_torque, rel=1e-3)
    rows = seed_rows(evidence)
    assert [(r["kind"], r["trigger"]) for r in rows] == [("best", "time"),
                                                         ("detected", "contact")]
    assert rows[1]["reduction"] == pytest.approx(
        1 - on_contact.peak_link_torque / evidence.no_reflex.peak_link_torque)


def test_summary_states_the_counts_and_the_spread() -> None:
    from drake_hopleg.claims.rows import ClaimRow

    rows = [claim_rigid_needs_prediction(RIGID_PASS),
            ClaimRow("x", "V", "", "", "", "", "FAIL", ""),
            ClaimRow("f", "V", "", "", "", "", "PASS", "", kind="free-fall check")]
    text = claims_summary(rows, COMPLIANT, RIGID_PASS, trials=300)
    assert ("2 substantive claims this model gives PASS: 1, FAIL: 1, DIFFERS: 0, MARGINAL: 0"
            in text)
    assert "1 free-fall checks" in text and "10 seeds of 300 RLPF trials" in text
    assert "n = 10" in text and "lower end exceeds 10%" in text
    assert 3 <= text.count(". ") + 1 <= 6  # a few sentences
