"""The whole drive: the drive-protecting objective, where the current peaks, the drive rule in
the result files, and the report's answer computed from the stages' numbers."""

from __future__ import annotations

import itertools
import json
import math
import re
import subprocess
import sys
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from drake_hopleg.analysis.drive import (
    BEFORE,
    END,
    ONSET,
    TOUCHDOWN,
    drive_peak,
    over_limit_time,
    phase_of,
)
from drake_hopleg.landing.objective import (
    DRIVE_PROTECTING,
    DropObjective,
    drive_protecting_reward,
)
from drake_hopleg.reproduce import summary
from drake_hopleg.scenario import load_scenario
from drake_hopleg.trial.safety import (
    ANSWER_DRIVE,
    CURRENT_LIMITED_DRIVE,
    DRIVE_RULE_TEXT,
    PAPER_DRIVE,
    SafetyVerdict,
    drive_label,
    drive_record,
    safety_check,
)
from drake_hopleg.trial.simulate import simulate_drop

ROOT = Path(__file__).resolve().parents[1]
SCALE = 0.001  # the paper's reward scale c [1/(N m)]


def _verdict(tau: float, motor: float, current: float) -> SafetyVerdict:
    """The verdict of a drop with these peaks (link N m, motor side N m, A) on the defaults."""
    config = load_scenario("compliant")
    metrics = SimpleNamespace(failed=False, reason="", peak_link_torque=tau,
                              peak_motor_torque_reflected=config.transmission.gear_ratio * motor,
                              peak_current=current, voltage_saturation_fraction=0.0)
    return safety_check(SimpleNamespace(metrics=metrics), config)


def test_a_landing_over_a_limit_never_scores_above_one_inside() -> None:
    taus = np.linspace(1.0, 122.9, 12)  # inside the 123 N m link limit
    inside = [_verdict(t, 1.5 * c / 17.9, c) for t in taus for c in (1.0, 10.0, 17.9)]
    outside = [_verdict(t, m, c) for t, m, c in itertools.product(
        (5.0, 60.0, 122.0, 123.0, 200.0, 400.0), (0.5, 1.53, 1.6, 3.0), (5.0, 17.9, 18.5, 40.0))]
    outside = [v for v in outside if not v.safe]
    assert all(v.safe for v in inside) and len(outside) > 40
    worst_inside = min(drive_protecting_reward(v, scale=SCALE) for v in inside)
    best_outside = max(drive_protecting_reward(v, scale=SCALE) for v in outside)
    assert best_outside < worst_inside
    # Inside, the reward is the paper's exp(-c tau*).
    assert drive_protecting_reward(inside[0], scale=SCALE) == pytest.approx(math.exp(-SCALE))
    # Outside, less violation scores higher: the learner is pushed back towards the limits.
    a, b = _verdict(50.0, 1.7, 19.0), _verdict(50.0, 2.5, 28.0)
    assert a.violation == pytest.approx((1.7 / 1.53 - 1.0) + (19.0 / 17.9 - 1.0))
    assert a.violation < b.violation
    assert drive_protecting_reward(a, scale=SCALE) > drive_protecting_reward(b, scale=SCALE)
    assert drive_protecting_reward(a, scale=SCALE) < math.exp(-SCALE * 123.0)


def test_the_drive_protecting_objective_scores_a_real_overdriven_landing_below_the_limit():
    paper = DropObjective.for_case("compliant")
    protecting = DropObjective.for_case("compliant", reward_rule=DRIVE_PROTECTING)
    assert "drive-protecting" in repr(protecting) and "reward_rule" not in repr(paper)
    params = {"t1": 0.19, "t2": 0.365, "theta_r": 0.3}
    a, b = paper(params), protecting(params)
    assert a["tau_max"] == pytest.approx(b["tau_max"])  # the same drop
    assert a["reward"] == pytest.approx(math.exp(-SCALE * a["tau_max"]))
    # Inside the link limit (~104 N m) but the unlimited drive draws ~28 A > 17.9 A.
    assert b["tau_max"] < 123.0 and b["peak_current"] > 17.9
    assert not b["safe"] and not b["drive_inside"] and b["violation"] > 0.5
    assert b["reward"] < math.exp(-SCALE * 123.0) < a["reward"]
    # On the current-limited drive the same reflex is inside all three: the paper's reward.
    clamped = DropObjective.from_config(CURRENT_LIMITED_DRIVE.applied_to(
        load_scenario("compliant")), reward_rule=DRIVE_PROTECTING)(params)
    assert clamped["safe"] and clamped["drive_inside"]
    assert clamped["reward"] == pytest.approx(math.exp(-SCALE * clamped["tau_max"]))
    with pytest.raises(ValueError, match="reward_rule must be one of"):
        DropObjective.for_case("rigid", reward_rule="motor")


def test_phase_of_names_touchdown_and_the_reflex_edges() -> None:
    edges = (0.19, 0.365)
    assert phase_of(0.10, impact=0.203, edges=(math.nan, math.nan)) == BEFORE
    assert phase_of(0.21, impact=0.203, edges=(math.nan, math.nan)) == TOUCHDOWN
    assert phase_of(0.195, impact=0.203, edges=edges) == ONSET  # an edge wins
    assert phase_of(0.368, impact=0.203, edges=edges) == END


@pytest.mark.parametrize("case", ["compliant", "rigid"])
def test_the_peak_current_splits_into_resistive_back_emf_and_inductive_parts(case: str) -> None:
    config = load_scenario(case)
    result = simulate_drop(config)
    peak = drive_peak(result, config)
    assert peak.resistive_share + peak.back_emf_share + peak.inductive_share == pytest.approx(1.0)
    assert abs(peak.inductive_share) < 0.25  # L/R = 0.7 ms: near the peak di/dt is small
    assert peak.phase == TOUCHDOWN and 0.0 < peak.after_impact < 0.03
    assert peak.current == pytest.approx(result.metrics.peak_current)
    assert peak.motor_torque_at_link == pytest.approx(result.metrics.peak_motor_torque_reflected)
    # Without the clamp the saturated voltage over the winding drives the current over 17.9 A.
    assert peak.current > 25.0 and peak.resistive_share > 0.5
    over = over_limit_time(result, 17.9)
    assert over[TOUCHDOWN] > 0.0 and over[BEFORE] == 0.0
    clamped_config = CURRENT_LIMITED_DRIVE.applied_to(config)
    clamped = drive_peak(simulate_drop(clamped_config), clamped_config)
    assert clamped.current <= 17.9 * 1.01 and "clamp" in clamped.cause or clamped.current < 17.5


def test_the_drive_rule_is_stated_once_and_named_in_labels_and_records() -> None:
    assert ANSWER_DRIVE is CURRENT_LIMITED_DRIVE
    assert ANSWER_DRIVE.name in DRIVE_RULE_TEXT and "17.9 A" in DRIVE_RULE_TEXT
    config = load_scenario("rigid")
    assert not config.controller.current_limit_enabled  # the paper's drive is the default
    assert "unlimited" in drive_label(config)
    assert "current-limited" in drive_label(ANSWER_DRIVE.applied_to(config))
    record = drive_record(load_scenario("rigid", overrides=[ANSWER_DRIVE.override]))
    assert record["drive"] == "current-limited" and record["drive_rule"] == DRIVE_RULE_TEXT
    assert load_scenario("rigid", overrides=[ANSWER_DRIVE.override,
                                             PAPER_DRIVE.override]).controller \
        .current_limit_enabled is False  # later overrides win


def test_drive_study_writes_the_rule_and_finds_the_unlimited_drive_overdriven(tmp_path: Path):
    out = tmp_path / "drive"
    subprocess.run([sys.executable, str(ROOT / "studies" / "drive_limits.py"), "--quick",
                    "--seeds", "1", "--trials", "4", "--workers", "1", "--out", str(out)],
                   check=True, capture_output=True, timeout=600)
    data = json.loads((out / "drive.json").read_text(encoding="utf-8"))
    assert data["drive_rule"] == DRIVE_RULE_TEXT and data["answer_drive"] == ANSWER_DRIVE.name
    rows = {(r["case"], r["drive"], r["reflex"]): r for r in data["landings"]}
    for case in ("compliant", "rigid"):
        none = rows[case, "unlimited", "no reflex"]
        assert none["current"] > 17.9 * 1.01 and not none["safe"]
        assert none["peak_phase"] == TOUCHDOWN
        clamped = rows[case, "current-limited", "no reflex"]
        assert clamped["current"] <= 17.9 * 1.05
        assert data["feasible"][case]["trials"] == 4
    summary_text = (out / "summary.md").read_text(encoding="utf-8")
    assert DRIVE_RULE_TEXT in summary_text
    assert f"{rows['rigid', 'unlimited', 'no reflex']['current']:.1f} A" in summary_text
    assert (out / "drive_current.png").stat().st_size > 5000


def _fake_run(out: Path) -> None:
    """A reproduce folder with the files `collect_headline` reads, with known numbers."""
    def seeds(case: str, taus: dict[str, list[float]]) -> list[dict]:
        return [dict(case=case, kind=kind, seed=i, tau_star=t, failed=False)
                for kind, values in taus.items() for i, t in enumerate(values)]

    (out / "claims").mkdir(parents=True)
    evidence = dict(drive="current-limited", seeds=[0, 1, 2, 3], cases={
        "compliant": dict(drop_height=0.2, no_reflex=dict(peak_link_torque=180.0),
                          seeds=seeds("compliant", dict(best=[100.0, 104.0, 110.0, 150.0],
                                                        detected=[106.0] * 4))),
        "rigid": dict(drop_height=0.2, no_reflex=dict(peak_link_torque=247.0),
                      seeds=seeds("rigid", dict(best=[186.0] * 4, detected=[220.0] * 4)))})
    (out / "claims" / "evidence.json").write_text(json.dumps(evidence))
    (out / "claims" / "claims.json").write_text(json.dumps(
        [dict(kind="claim", verdict="PASS")] * 5 + [dict(kind="claim", verdict="DIFFERS")] * 6
        + [dict(kind="free-fall check", verdict="PASS")] * 4))
    (out / "envelope").mkdir()
    (out / "envelope" / "envelope.csv").write_text(
        "kh,kp,kd,strategy,safe_height_m,stable\n930,1000,10,none,0.078,true\n"
        "930,1000,10,learned,0.236,true\n6000,1000,10,learned,0.061,true\n"
        "930,1000,10,detected,0.115,true\n200,1000,10,learned,0.588,false\n")
    (out / "drive").mkdir()
    landing = dict(case="compliant", drive="current-limited",
                   reflex="claims reflex (current-limited, median seed)", margin_link=0.16,
                   margin_motor=0.06, margin_current=0.06, safe=True)
    (out / "drive" / "drive.json").write_text(json.dumps(dict(
        landings=[landing],
        seed_rows=[dict(case="compliant", drive="current-limited", safe=i < 3)
                   for i in range(4)],
        feasible={c: dict(seeds=2, trials=300, feasible=False, least_current=21.5,
                          drive_inside_trials=0, safe_trials=0)
                  for c in ("compliant", "rigid")})))
    (out / "fig7").mkdir()
    (out / "fig7" / "fig7_runs.json").write_text(json.dumps(dict(runs=[
        dict(part="comparison", optimizer=name, best=dict(reward=reward))
        for name, reward in (("rlpf", 0.80), ("rlpf", 0.82), ("random", 0.83),
                             ("cmaes", 0.81))])))


def test_the_summary_numbers_are_the_stages_numbers(tmp_path: Path) -> None:
    _fake_run(tmp_path)
    h = summary.collect_headline(tmp_path)
    assert h["compliant_no_reflex"] == 180.0 and h["rigid_no_reflex"] == 247.0
    assert h["compliant_best"]["median"] == pytest.approx(107.0)  # median of the 4 seeds
    assert h["envelope"]["learned"]["height"] == pytest.approx(0.236)
    assert h["verdicts"]["claim"] == {"PASS": 5, "DIFFERS": 6}
    text = summary.summary_markdown(h)
    assert text.startswith(f"## Answer: {summary.QUESTION}")
    # "Yes": 3 of 4 seeds inside all three limits, more than half.
    assert "**Yes, for the compliant leg.**" in text and "3 of 4 seeds" in text
    assert "compliant 180 N m, rigid 247 N m" in text
    # The highest safe drop of stable gains only (Kh 200 limit-cycles: left out).
    assert "with the learned reflex 23.6 cm (Kh 930, Kp:Kd 1000:10)" in text
    assert "link +16.0 %, motor +6.0 %, current +6.0 %" in text
    assert "least current 21.5 A in 300 trials" in text
    assert "DIFFERS 6, PASS 5" in text and DRIVE_RULE_TEXT in text
    assert "no reflex found keeps the motor inside" in text
    # The Fig. 7 sentence says what the data says: RLPF's median 0.81 is below random's 0.83.
    notes = " ".join(summary.section_notes("fig7", tmp_path))
    assert "RLPF is no better than the best baseline (random)" in notes
    # ... and the reproductions on the paper's drive state the drive-protecting result.
    assert "compliant: 0 of 300 trials inside both drive limits, least current 21.5 A" in notes
    h["drive_feasible"]["rigid"]["feasible"] = True
    assert "no reflex found" not in summary.summary_markdown(h)


def _fake_ablation(out: Path) -> None:
    """ablation/ablation.json with known rows (compliant: the contact-triggered reflex is the
    first safe means on the current-limited drive; on the paper's drive it is not)."""
    def row(case, variant, drive, tau, safe, height, current=17.0, holds=True):
        return dict(case=case, variant=variant, drive=drive, tau_star=tau,
                    motor_torque_at_link=160 * 0.0855 * current, current=current, safe=safe,
                    holds=holds, safe_height=height, safe_at_hi=False)
    passive, cl, un = "passive (no drive)", "current-limited", "unlimited"
    rows = [row("compliant", "shorted", passive, 155.0, False, 0.109),
            row("compliant", "open", passive, 130.0, False, 0.172, holds=False),
            row("compliant", "impedance", cl, 180.0, False, 0.078),
            row("compliant", "impedance", un, 178.0, False, 0.016, current=28.4),
            row("compliant", "learned", cl, 119.0, True, 0.236),
            row("compliant", "learned", un, 106.0, False, 0.026, current=40.6),
            row("compliant", "detected", cl, 108.0, True, 0.223),
            row("rigid", "shorted", passive, 270.0, False, 0.025),
            row("rigid", "learned", cl, 190.0, False, 0.061)]
    (out / "ablation").mkdir()
    (out / "ablation" / "ablation.json").write_text(json.dumps(dict(
        rows=rows, quick=False, drop_height=0.2, paper_drive=un, answer_drive=cl)))
    (out / "reflex_map").mkdir()
    (out / "reflex_map" / "reflex_map.json").write_text(json.dumps(dict(plateaus=[
        dict(case="compliant", trigger="time", tolerance=0.01, theta_lo=0.23, theta_hi=0.6,
             onset_lo=-0.004, onset_hi=0.006)])))


def test_the_answer_names_what_protects_from_the_ablation(tmp_path: Path) -> None:
    _fake_run(tmp_path)
    _fake_ablation(tmp_path)
    h = summary.collect_headline(tmp_path)
    assert h["headline_format"] == summary.HEADLINE_FORMAT
    answer = summary.answer_sentences(h)
    # The first safe means, passive first, is the learned reflex; on the paper's drive it is
    # unsafe (40.6 A), so the answer names the current-limited drive.
    assert answer[0].startswith("**What protects the compliant leg is a learned timed "
                                "retraction reflex through a current-limited drive.**")
    assert "series compliance alone (motor shorted): 155 N m, unsafe at 20 cm, safe up to " \
           "10.9 cm" in answer[0]
    assert "impedance alone (the paper's gains, no reflex): 180 N m, unsafe" in answer[0]
    assert "41 A" in answer[0] and "rigid leg is protected by none (0 of 2 rows" in answer[0]
    lines = "\n".join(summary.headline_lines(h))
    assert "motor open 130 N m unsafe (collapses), 17.2 cm" in lines
    # A degenerate interval says what it means: the rigid seeds all give 186 N m.
    assert "rigid 186 N m: all 4 seeds reach the same plateau" in lines
    assert "[186, 186]" not in lines
    # The plateau's extent from the reflex map, where it exists.
    h["compliant_best"] = dict(n=10, median=103.0, lo=102.9, hi=103.1)
    assert "spans theta_r 0.23-0.60 rad at onsets -4 to +6 ms" in "\n".join(
        summary.headline_lines(h))
    # The block of a format-1 headline (before the ablation) is what it was.
    old = {k: v for k, v in h.items() if k not in ("headline_format", "ablation",
                                                      "reflex_plateaus")}
    assert "**Yes, for the compliant leg.**" in summary.readme_block(old)


def test_the_readme_results_block_is_the_committed_summary() -> None:
    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    headline = json.loads((ROOT / summary.README_HEADLINE).read_text(encoding="utf-8"))
    block = readme[readme.index(summary.README_BEGIN):
                   readme.index(summary.README_END) + len(summary.README_END)]
    assert block == summary.readme_block(headline, figure=summary.README_FIGURE)
    assert (ROOT / summary.README_FIGURE).stat().st_size > 10_000
    assert not headline.get("quick", False)
    assert re.search(r"\*\*((Yes|No|Partly), for the compliant leg|What protects the "
                     r"compliant leg is .*|Series compliance alone .*|No means tested .*)\.\*\*",
                     block)


def test_publish_writes_the_ablation_figure_or_nothing(tmp_path: Path) -> None:
    run, repo = tmp_path / "run", tmp_path / "repo"
    run.mkdir()
    _fake_run(run)
    _fake_ablation(run)
    (run / "envelope" / "envelope_heatmaps.png").write_bytes(b"envelope")
    (repo / "docs" / "results").mkdir(parents=True)
    readme = f"# x\n\n{summary.README_BEGIN}\nold\n{summary.README_END}\n"
    (repo / "README.md").write_text(readme, encoding="utf-8")
    with pytest.raises(FileNotFoundError, match="ablation.png"):
        summary.publish(run, repo)
    assert (repo / "README.md").read_text(encoding="utf-8") == readme
    assert not (repo / summary.README_HEADLINE).exists()
    (run / "ablation" / "ablation.png").write_bytes(b"ablation")
    written = summary.publish(run, repo)
    assert (repo / summary.README_ABLATION_FIGURE).read_bytes() == b"ablation"
    text = (repo / "README.md").read_text(encoding="utf-8")
    assert f"![what protects the leg]({summary.README_ABLATION_FIGURE})" in text
    assert text.count("What protects the compliant leg") == 1 and len(written) == 4
