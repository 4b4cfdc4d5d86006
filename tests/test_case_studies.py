"""Smoke and consistency tests of the case studies (Figs. 6, 8, 9, the claims table,
prediction robustness, impact detection, delays) and their library helpers.

Every study runs in its --quick mode with tiny budgets; most read fixed reflexes from a
--reflex-dir so that only one test exercises the learning itself.
"""

from __future__ import annotations

import csv
import dataclasses
import json
import math
from pathlib import Path

import numpy as np
import pytest
from hopleg_test_support import load_study as _study
from hopleg_test_support import synthetic_metrics as _metrics

from drake_hopleg.claims.rows import (
    claim_compliant_lower_torque,
    claim_rigid_needs_prediction,
    impact_time_rows,
)
from drake_hopleg.landing.learn import reflex_file_name, reflex_search_space
from drake_hopleg.landing.reflex import LearnedReflex, Reflex
from drake_hopleg.scenario import ConfigError, apply_override, load_scenario
from drake_hopleg.trial.flight import (
    drop_height_for_impact_time,
    free_fall_time,
    predicted_touchdown_time,
)
from drake_hopleg.trial.safety import ANSWER_DRIVE, DRIVE_RULE_TEXT

STUDIES = Path(__file__).resolve().parents[1] / "studies"


def _outputs(folder: Path, stem: str, kinds=("png", "svg", "csv", "json")) -> dict[str, Path]:
    """The files a study wrote into `folder` as `stem.<kind>` (independent of what its main()
    returns)."""
    return {kind: folder / f"{stem}.{kind}" for kind in kinds}


def _nontrivial(path: Path, min_bytes: int = 500) -> None:
    assert path.exists(), path
    assert path.stat().st_size > min_bytes, f"{path} is only {path.stat().st_size} bytes"


@pytest.fixture
def reflex_dir(tmp_path: Path) -> Path:
    """Fixed reflexes for every file the studies look for (no learning needed)."""
    folder = tmp_path / "reflexes"
    fixed = {
        reflex_file_name("compliant"): (0.20, 0.30, 0.30),
        reflex_file_name("rigid"): (0.19, 0.26, 0.50),
        reflex_file_name("compliant", "post_impact"): (0.205, 0.35, 0.40),
        reflex_file_name("rigid", "post_impact"): (0.205, 0.35, 0.40),
        reflex_file_name("compliant", trigger="contact"): (0.0, 0.12, 0.35),
        reflex_file_name("rigid", trigger="contact"): (0.0, 0.12, 0.35),
    }
    for name, (t1, t2, theta_r) in fixed.items():
        Reflex(t1, t2, theta_r).write(folder / name)
    return folder


# --- library helpers ------------------------------------------------------------------------


def test_free_fall_time_matches_the_paper() -> None:
    assert free_fall_time(0.1) == pytest.approx(0.1428, abs=1e-4)
    assert free_fall_time(0.2) == pytest.approx(0.2019, abs=1e-4)
    # The paper's +/-0.01 m example: sqrt(0.22/9.81) - sqrt(0.2/9.81) = 7 ms.
    assert free_fall_time(0.11) - free_fall_time(0.1) == pytest.approx(0.00697, abs=1e-4)


def test_drop_height_for_impact_time_inverts_the_prediction() -> None:
    config = load_scenario("compliant")
    nominal = predicted_touchdown_time(config)
    for shift in (-0.02, -0.007, 0.0, 0.007, 0.02):
        h = drop_height_for_impact_time(config, nominal + shift)
        probe = load_scenario("compliant")
        probe.drop.drop_height = h
        assert predicted_touchdown_time(probe) == pytest.approx(nominal + shift, abs=1e-8)
        # close to the paper's h = g t^2 / 2 (the slider damping adds < 2 %)
        assert h == pytest.approx(0.5 * 9.81 * (nominal + shift) ** 2, rel=0.02)


def test_impact_time_rows_match_the_closed_form_and_follow_their_input() -> None:
    config = load_scenario("compliant")
    rows = {r.claim_id: r for r in impact_time_rows(config, heights=(0.1, 0.2))}
    for h in (0.1, 0.2):
        data = rows[f"impact_time_{h:g}m"].data
        assert data["closed_form"] == pytest.approx(math.sqrt(2 * h / 9.81))
        assert abs(data["simulated"] - data["closed_form"]) < 2e-3
        assert rows[f"impact_time_{h:g}m"].verdict == "PASS"
    shift = rows["height_error_0.1m"].data
    assert shift["shift_up"] == pytest.approx(0.007, abs=1e-3)
    # A different drop height is a different row, with a different simulated value.
    other = impact_time_rows(config, heights=(0.15,))[0]
    assert other.claim_id == "impact_time_0.15m"
    assert other.data["simulated"] != pytest.approx(rows["impact_time_0.1m"].data["simulated"])
    assert other.data["simulated"] == pytest.approx(math.sqrt(0.3 / 9.81), abs=2e-3)


def test_claim_verdicts_are_computed_from_the_evidence() -> None:
    from drake_hopleg.claims.evidence import CaseEvidence

    reflex = LearnedReflex(0.19, 0.26, 0.5)

    def evidence(name, none, best, detected):
        return CaseEvidence(name=name, config=load_scenario(name), no_reflex=_metrics(none),
                            best=reflex, best_metrics=_metrics(best), detected=reflex,
                            detected_metrics=_metrics(detected), grf_peak_time_after_impact=0.0,
                            predicted_impact=0.203)

    compliant = evidence("compliant", 180.0, 100.0, 105.0)
    rigid = evidence("rigid", 240.0, 190.0, 235.0)
    row = claim_compliant_lower_torque(compliant, rigid)
    assert row.verdict == "PASS" and "100.0" in row.value and "190.0" in row.value
    swapped = claim_compliant_lower_torque(rigid, compliant)
    assert swapped.verdict == "FAIL"
    assert claim_rigid_needs_prediction(rigid).verdict == "PASS"
    helped = dataclasses.replace(rigid, detected_metrics=_metrics(200.0))
    assert claim_rigid_needs_prediction(helped).verdict == "FAIL"
    assert claim_rigid_needs_prediction(helped, significant=0.2).verdict == "PASS"
    neither = dataclasses.replace(rigid, best_metrics=_metrics(235.0))
    assert claim_rigid_needs_prediction(neither).verdict == "DIFFERS"


def test_reflex_yaml_round_trip_and_formats(tmp_path: Path) -> None:
    path = tmp_path / "r.yaml"
    learned = LearnedReflex(0.2, 0.31, 0.4, reward=0.9, trial=3)
    learned.reflex.write(path, reward=learned.reward, trial=learned.trial)
    assert Reflex.read(path).as_tuple() == pytest.approx((0.2, 0.31, 0.4))
    assert "# reward: 0.9 (trial 3)" in path.read_text(encoding="utf-8")
    flat = tmp_path / "flat.yaml"
    flat.write_text("t1: 0.1\nt2: 0.2\ntheta_r: 0.3\n", encoding="utf-8")
    assert Reflex.read(flat).as_tuple() == pytest.approx((0.1, 0.2, 0.3))
    bad = tmp_path / "bad.yaml"
    bad.write_text("t1: 0.1\n", encoding="utf-8")
    with pytest.raises(ConfigError):
        Reflex.read(bad)


def test_overrides_and_restricted_spaces() -> None:
    config = load_scenario("compliant")
    config = apply_override(config, "transmission.stiffness=2000")
    config = apply_override(config, "reflex.trigger=contact")
    assert config.transmission.stiffness == 2000.0 and config.reflex.trigger == "contact"
    with pytest.raises(ConfigError):
        apply_override(config, "transmission.stiff=1")
    with pytest.raises(ConfigError):
        apply_override(config, "transmission.stiffness=soft")
    timed = load_scenario("rigid")
    impact = predicted_touchdown_time(timed)
    post = reflex_search_space(timed, "post_impact").parameters[0]
    pre = reflex_search_space(timed, "pre_impact").parameters[0]
    assert post.lo == pytest.approx(impact) and pre.hi == pytest.approx(impact)


# --- studies in their short mode ------------------------------------------------------------


def test_fig6_study(tmp_path: Path) -> None:
    _study("fig6_reflex_examples").main(["--quick", "--out", str(tmp_path)])
    paths = _outputs(tmp_path, "fig6_reflex_examples", ("png", "svg", "csv", "npz", "json"))
    for key in ("png", "svg", "csv", "npz", "json"):
        _nontrivial(paths[key], 200)
    lines = paths["csv"].read_text(encoding="utf-8").splitlines()
    assert lines[0].count("ideal") == 3 and len(lines) > 100


def test_fig8_fig9_study_learns_when_no_reflex_is_given(tmp_path: Path) -> None:
    out = tmp_path / "out"
    _study("fig8_fig9_landings").main(
        ["--quick", "--out", str(out), "--cases", "compliant", "--trials", "3", "--workers", "1"])
    _nontrivial(out / "fig8_compliant_landing.png", 5000)
    _nontrivial(out / "fig8_compliant_landing.svg", 5000)
    _nontrivial(out / "landings.npz")
    saved = Reflex.read(out / "best_reflex_compliant.yaml")
    _nontrivial(out / "trials_compliant.csv", 100)
    # The saved reflex is the accurate best of the three (fast) trials re-checked at the
    # accurate fidelity, and the figure's drop with it is that re-checked drop: same reward,
    # and the reward is exp(-c tau*) of its peak link torque.
    with (out / "trials_compliant.csv").open(encoding="utf-8") as handle:
        trials = list(csv.DictReader(handle))
    assert len(trials) == 3
    with (out / "rechecked_compliant.csv").open(encoding="utf-8") as handle:
        best = next(row for row in csv.DictReader(handle) if row["accurate_rank"] == "1")
    assert saved.as_tuple() == pytest.approx(Reflex.from_params(
        {name: float(best[name]) for name in ("t1", "duration", "theta_r")}).as_tuple(),
        abs=1e-12)
    landing = json.loads((out / "landings.json").read_text(encoding="utf-8"))
    landed = landing["cases"]["compliant"]["metrics"]["best"]
    assert landed["reward"] == pytest.approx(float(best["accurate_reward"]), rel=1e-9)
    scale = load_scenario("compliant").reward.scale
    assert landed["reward"] == pytest.approx(math.exp(-scale * landed["peak_link_torque"]))


def test_fig8_fig9_study_with_given_reflexes(tmp_path: Path, reflex_dir: Path) -> None:
    out = tmp_path / "out"
    module = _study("fig8_fig9_landings")
    assert module.main(["--quick", "--out", str(out), "--reflex-dir", str(reflex_dir)]) == 0
    meta = json.loads((out / "landings.json").read_text(encoding="utf-8"))
    assert set(meta["cases"]) == {"compliant", "rigid"}
    assert meta["cases"]["compliant"]["reflex"]["t1"] == pytest.approx(0.20)
    assert meta["cases"]["rigid"]["motor_torque_limit_at_link"] == pytest.approx(1.53 * 160)
    for case in ("compliant", "rigid"):  # Figs. 8/9 keep the paper's drive, and say so
        assert meta["cases"][case]["drive"] == "unlimited"
        assert meta["cases"][case]["drive_rule"] == DRIVE_RULE_TEXT
    for case in ("compliant", "rigid"):  # every GRF named for what it is
        forces = meta["cases"][case]["metrics"]["none"]["grf"]
        assert forces["close_up_step"] == pytest.approx(1e-4)
        assert forces["simulated_peak"] < forces["close_up_peak"] < forces["touchdown_closed_form"]
        assert forces["touchdown_closed_form"] == pytest.approx(1000 * math.sqrt(2 * 9.81 * 0.2),
                                                                rel=0.03)
    for case in ("compliant", "rigid"):  # the foot: traction, and the landing with it held
        landing = meta["cases"][case]["metrics"]["none"]
        assert landing["foot_held"]["friction"] == module.HELD_FRICTION
        assert 0.0 <= landing["ground_slip"] and 0.0 < landing["peak_friction_ratio"] <= 1.0001
        assert landing["peak_tangential_grf"] > 0.0
    with np.load(out / "landings.npz") as data:
        step = np.diff(data["rigid_none_close_up_time"])
        assert step == pytest.approx(1e-4)
        assert data["rigid_none_close_up_grf_normal"].max() == pytest.approx(
            meta["cases"]["rigid"]["metrics"]["none"]["grf"]["close_up_peak"])
    for name in ("fig8_compliant_landing", "fig9_rigid_landing"):
        _nontrivial(out / f"{name}.png", 5000)
        (out / f"{name}.png").unlink()
    assert module.main(["--out", str(out), "--plot-only"]) == 0  # figures from the saved data
    _nontrivial(out / "fig9_rigid_landing.png", 5000)


def test_claims_table_is_computed_from_the_simulations(tmp_path: Path,
                                                        reflex_dir: Path) -> None:
    module = _study("claims_table")
    base = ["--quick", "--seeds", "1", "--reflex-dir", str(reflex_dir)]
    module.main(base + ["--out", str(tmp_path / "a")])
    paths = _outputs(tmp_path / "a", "claims", ("csv", "md", "json"))
    paths["evidence"] = tmp_path / "a" / "evidence.json"
    for key in ("csv", "md", "json", "evidence"):
        _nontrivial(paths[key])
    rows = {r["claim_id"]: r for r in json.loads(paths["json"].read_text(encoding="utf-8"))}
    # The verdicts these fixed reflexes give (see the fixture): the compliant leg is lower but its
    # touchdown spike equals the rigid one and its deceleration GRF is smaller (DIFFERS); the
    # linear ground's D v spike is above the paper's 1600 N (DIFFERS); the ideal contact sensor
    # leads the torque sensor by 2 ms, not 25 ms (DIFFERS).  "Without prediction" is the
    # contact-triggered reflex: the fixed one lowers the rigid tau* by 11 % (> 10 %), so claim 7
    # fails at the 10 % threshold and passes from 10.8 %: MARGINAL, and claim 8, which reads the
    # same evidence, with it; D v0 is 22 % above 1600 N against a 15 % tolerance: MARGINAL.
    expected = {
        "compliant_lower_link_torque": "PASS", "compliant_larger_grf": "DIFFERS",
        "compliant_peak_after_impact": "PASS", "rigid_reflex_before_impact": "PASS",
        "compliant_post_impact_reflex_helps": "PASS", "rigid_needs_prediction": "MARGINAL",
        "timing_depends_on_stiffness": "MARGINAL", "compliant_safe_region": "PASS",
        "impact_time_0.1m": "PASS", "impact_time_0.2m": "PASS", "height_error_0.1m": "PASS",
        "peak_impact_force": "MARGINAL", "detection_lead": "DIFFERS"}
    for claim_id, verdict in expected.items():
        assert claim_id in rows
        assert rows[claim_id]["verdict"] == verdict, (claim_id, rows[claim_id]["reason"])
    with paths["csv"].open(encoding="utf-8") as handle:  # the CSV is the same table
        assert [(r["claim_id"], r["verdict"]) for r in csv.DictReader(handle)] == [
            (r["claim_id"], r["verdict"]) for r in rows.values()]
    assert rows["impact_time_0.1m"]["verdict"] == "PASS"
    assert rows["rigid_reflex_before_impact"]["verdict"] == "PASS"  # t1 = 0.19 < 0.203
    assert (rows["rigid_needs_prediction"]["data"]["rigid_no_prediction_grade"]
            == rows["timing_depends_on_stiffness"]["data"]["rigid_no_prediction_grade"])
    seven = rows["rigid_needs_prediction"]
    assert seven["data"]["verdict_at_threshold"] == "FAIL" and seven["data"]["marginal"]
    assert 0.0 < seven["data"]["margin"] < 0.5 and "FAIL at the 10 %" in seven["qualifier"]
    assert "against the 123 N m limit (outside)" in seven["reason"] and "stands" in seven["reason"]
    # Claim 4 passes by construction of the clamp and shows the paper's drive beside it.
    four = rows["compliant_safe_region"]
    assert four["qualifier"] == "by construction of the current clamp"
    assert four["data"]["paper_drive_motor"] > four["data"]["motor_limit"]
    assert "paper's drive" in four["value"]
    # Claim 2 compares like with like: both touchdown peaks from the 0.1 ms close-ups.
    two = rows["compliant_larger_grf"]["data"]
    assert two["method"] == "touchdown re-simulated at a 0.1 ms step"
    evidence_grounds = json.loads(paths["evidence"].read_text(encoding="utf-8"))
    close = {r["run"]: r["close_up"] for r in evidence_grounds["grounds"][0]["runs"]}
    assert (two["compliant"], two["rigid"]) == (close["compliant, best reflex"],
                                                close["rigid, best reflex"])
    assert evidence_grounds["cases"]["compliant"]["paper_drive_metrics"] is not None
    evidence = json.loads(paths["evidence"].read_text(encoding="utf-8"))
    # The claims run on the answer's drive (the drive rule), and every result file says so.
    assert evidence["drive"] == ANSWER_DRIVE.name and evidence["drive_rule"] == DRIVE_RULE_TEXT
    assert ANSWER_DRIVE.name in paths["md"].read_text(encoding="utf-8")
    assert ANSWER_DRIVE.name in (tmp_path / "a" / "summary.md").read_text(encoding="utf-8")
    for case in ("compliant", "rigid"):  # "without prediction": the contact sensor's reflex
        assert evidence["cases"][case]["detected"]["trigger"] == "contact"
        assert {(r["kind"], r["trigger"]) for r in evidence["cases"][case]["seeds"]} == {
            ("best", "time"), ("detected", "contact")}
    _nontrivial(tmp_path / "a" / "seeds.csv", 200)
    assert "substantive claims" in (tmp_path / "a" / "summary.md").read_text(encoding="utf-8")
    assert "90% bootstrap interval" in paths["md"].read_text(encoding="utf-8")  # the rule
    # Make the rigid leg compliant: the comparison row must follow the simulations.
    module.main(base + ["--out", str(tmp_path / "b"),
                        "--set", "rigid.transmission.stiffness=930",
                        "--set", "rigid.controller.position_stiffness=1000"])
    same = _outputs(tmp_path / "b", "claims", ("md", "json"))
    changed = {r["claim_id"]: r for r in json.loads(same["json"].read_text(encoding="utf-8"))}
    before, after = rows["compliant_lower_link_torque"], changed["compliant_lower_link_torque"]
    assert after["value"] != before["value"]
    assert after["data"]["rigid"] != pytest.approx(before["data"]["rigid"])
    assert after["data"]["rigid_no_reflex"] == pytest.approx(after["data"]["compliant_no_reflex"])
    assert "claims of dallali" in same["md"].read_text(encoding="utf-8").lower()


def test_prediction_robustness_study(tmp_path: Path, reflex_dir: Path) -> None:
    _study("prediction_robustness").main(
        ["--quick", "--out", str(tmp_path), "--reflex-dir", str(reflex_dir),
         "--shifts-ms", "-7", "7"])
    paths = _outputs(tmp_path, "prediction_robustness")
    _nontrivial(paths["png"], 5000)
    data = json.loads(paths["json"].read_text(encoding="utf-8"))
    assert len(data["rows"]) == 4
    for case in ("compliant", "rigid"):
        rows = [r for r in data["rows"] if r["case"] == case]
        nominal = data["cases"][case]["nominal_impact"]
        for row in rows:  # the drop height moves the simulated impact by the requested shift
            assert row["impact_time"] == pytest.approx(nominal + 1e-3 * row["shift_ms"], abs=1e-3)
        assert rows[0]["drop_height"] < 0.2 < rows[1]["drop_height"]


def test_impact_detection_study(tmp_path: Path) -> None:
    _study("impact_detection").main(["--quick", "--out", str(tmp_path)])
    paths = _outputs(tmp_path, "impact_detection")
    _nontrivial(paths["png"], 5000)
    meta = json.loads(paths["json"].read_text(encoding="utf-8"))
    g = meta["grounds"][0]
    assert g["free_fall_prediction"] == pytest.approx(math.sqrt(0.2 / 9.81))
    assert g["impact_time"] == pytest.approx(g["free_fall_prediction"], abs=2e-3)
    assert g["impact_time"] <= g["contact_detection"] <= g["torque_detection"]
    # The ground's force jumps to D v0 (~1.4 kN here, far above the 20 N threshold) at
    # touchdown: the foot switch fires at the first 1 kHz sample after the impact, plus its
    # latency; the lead is the difference of the two detections.
    period = g["sample_period"]
    assert period == pytest.approx(1e-3)
    first_sample = (math.floor(g["impact_time"] / period + 1e-9) + 1) * period
    assert g["contact_detection"] == pytest.approx(first_sample + g["contact_latency"], abs=1e-9)
    assert g["lead"] == pytest.approx(g["torque_detection"] - g["contact_detection"], abs=1e-12)
    assert g["in_loop_contact"] == pytest.approx(g["contact_detection"], abs=1e-9)
    assert g["in_loop_torque"] == pytest.approx(g["torque_detection"], abs=1e-9)
    leads = [s["lead"] for s in g["sweep"]]
    assert leads == sorted(leads)  # a higher torque threshold detects later
    # The soft pad of the experiment is the second ground, in --quick too: the same touchdown,
    # a smaller D v0 and a torque sensor that fires later (the force builds up with compression).
    pad = meta["grounds"][1]
    assert pad["label"] == "pad"
    assert (pad["ground_stiffness"], pad["ground_damping"]) == (15000.0, 100.0)
    assert pad["impact_time"] == pytest.approx(g["impact_time"], abs=1e-4)
    assert pad["touchdown_grf"] == pytest.approx(0.1 * g["touchdown_grf"], rel=0.01)
    assert pad["lead"] > g["lead"]
    assert pad["sampled_peak_grf"] < g["sampled_peak_grf"]


def test_sensor_actuator_delays_study(tmp_path: Path, reflex_dir: Path) -> None:
    _study("sensor_actuator_delays").main(
        ["--quick", "--out", str(tmp_path), "--reflex-dir", str(reflex_dir),
         "--delays-ms", "0", "10"])
    paths = _outputs(tmp_path, "sensor_actuator_delays", ("png", "json", "md"))
    _nontrivial(paths["png"], 5000)
    data = json.loads(paths["json"].read_text(encoding="utf-8"))
    assert len(data["rows"]) == 2 * 2 * 2
    zero = [r for r in data["rows"] if r["delay_ms"] == 0.0]
    for row in zero:  # zero delay in the delay-buffered diagram = the plain drop
        assert math.isfinite(row["tau_fixed"]) and not row["failed_fixed"]
    assert "fixed" in paths["md"].read_text(encoding="utf-8")


def test_claims_report_writes_the_rows_it_is_given(tmp_path: Path) -> None:
    from drake_hopleg.claims.report import CLAIM_COLUMNS, write_claims
    from drake_hopleg.claims.rows import ClaimRow

    rows = [ClaimRow("a", "V", 'says "x", y', "tau [N m]", "< 1", "0.5", "PASS", "ok | fine",
                     dict(value=0.5, missing=math.nan)),
            ClaimRow("b", "VI", "z", "t [s]", "1", "2", "DIFFERS", "two\nlines")]
    paths = write_claims(tmp_path, rows, title="T")
    with paths["csv"].open(encoding="utf-8", newline="") as handle:
        table = list(csv.reader(handle))
    assert table[0] == list(CLAIM_COLUMNS)
    assert table[1] == ["a", "V", 'says "x", y', "tau [N m]", "< 1", "0.5", "PASS", "", "",
                        "ok | fine"]
    assert table[2][-1] == "two\nlines"
    md = paths["md"].read_text(encoding="utf-8")
    assert md.startswith("# T\n") and "ok \\| fine" in md and "two lines" in md
    assert md.rstrip().endswith("PASS: 1, FAIL: 0, DIFFERS: 1, MARGINAL: 0")
    saved = json.loads(paths["json"].read_text(encoding="utf-8"))
    assert saved[0]["data"] == {"value": 0.5, "missing": None}  # strict JSON: NaN -> null
    with pytest.raises(ValueError, match="verdict"):
        ClaimRow("c", "V", "", "", "", "", "MAYBE", "")


# --- the studies' shared command line (drake_hopleg.cli.study) ------------------------------


def test_study_parser_has_the_shared_flags_and_defaults() -> None:
    from drake_hopleg.cli.study import QUICK_HORIZON_S, quick_overrides, study_parser
    from drake_hopleg.scenario import CASES

    parser = study_parser("doc", default_out="results/x", quick_help="short", plot_only=True,
                          cases=True, learning=True)
    args = parser.parse_args([])
    assert (args.out, args.quick, args.plot_only, args.cases) == (
        Path("results/x"), False, False, list(CASES))
    assert args.workers == 2 and args.reflex_dir is None
    args = parser.parse_args(["--quick", "--plot-only", "--cases", "rigid", "--out", "o"])
    assert (args.out, args.quick, args.plot_only, args.cases) == (Path("o"), True, True, ["rigid"])
    with pytest.raises(SystemExit):
        parser.parse_args(["--cases", "soft"])
    bare = study_parser("doc", default_out="r", quick_help="short").parse_args([])
    assert not hasattr(bare, "plot_only") and not hasattr(bare, "cases")
    # The quick horizon is a number the scenario loader accepts and applies.
    assert quick_overrides(False) == []
    assert load_scenario("compliant", overrides=quick_overrides(True)).drop.horizon == \
        QUICK_HORIZON_S == 0.35


def test_study_rows_csv_keeps_full_precision_and_python_booleans() -> None:
    import numpy as np

    from drake_hopleg.cli.study import finite_or_text, rows_csv_text

    rows = [dict(case="rigid", tau=0.1 + 0.2, failed=np.bool_(True), note=None),
            dict(case="compliant", tau=np.float64(math.nan), failed=False)]
    text = rows_csv_text(rows)
    assert text == ("case,tau,failed,note\nrigid,0.30000000000000004,True,\n"
                    "compliant,nan,False,\n")
    assert list(csv.DictReader(text.splitlines()))[0]["tau"] == repr(0.1 + 0.2)
    assert finite_or_text(np.float64(1.5)) == 1.5 and type(finite_or_text(np.float64(1.5))) is float
    assert finite_or_text(math.inf) == "inf" and finite_or_text(np.bool_(False)) is False
    assert finite_or_text("x") == "x"


# --- the soft pad of the paper's experiment; honest forces ----------------------------------


def test_soft_pad_scenarios_change_only_the_ground() -> None:
    from drake_hopleg.claims.evidence import SOFT_PAD_SCENARIOS
    from drake_hopleg.scenario import CASES, scenario_names

    assert CASES == ("compliant", "rigid")  # the paper's cases are unchanged
    for case, name in SOFT_PAD_SCENARIOS.items():
        assert name in scenario_names()
        pad, paper = load_scenario(name), load_scenario(case)
        assert (pad.ground.stiffness, pad.ground.damping) == (15000.0, 100.0)
        assert (paper.ground.stiffness, paper.ground.damping) == (30000.0, 1000.0)
        pad.ground = paper.ground
        assert pad == paper
    # The damping's stated reason: loss factor 0.23 at the pad's frequency with the 12.68 kg leg.
    pad = load_scenario("compliant_soft_pad").ground
    assert pad.damping == pytest.approx(0.23 * math.sqrt(pad.stiffness * 12.68), rel=0.01)


def test_soft_pad_forces_follow_the_ground_law() -> None:
    """On the soft pad the force at touchdown is D v0 (a fifth of the paper ground's, by D) and
    the peak is the body's deceleration on the spring, bounded by a rigid point mass's."""
    from drake_hopleg.claims.evidence import ground_forces
    from drake_hopleg.landing.reflex import NO_REFLEX
    from drake_hopleg.model.ground import point_mass_peak_force
    from drake_hopleg.model.kinematics import total_mass

    pad_config = load_scenario("compliant_soft_pad")
    paper, pad = (ground_forces(label, {"no reflex": (config, NO_REFLEX)}).runs[0]
                  for label, config in (("paper", load_scenario("compliant")),
                                        ("pad", pad_config)))
    v0 = math.sqrt(2 * 9.81 * 0.2)
    assert paper.touchdown == pytest.approx(1000.0 * v0, rel=0.03)
    assert pad.touchdown == pytest.approx(100.0 * v0, rel=0.03)
    # A sampled series cannot hold the paper ground's D v0 spike; 0.1 ms resolves more of it.
    assert paper.sampled < paper.close_up < paper.touchdown
    assert paper.close_up > 0.9 * paper.touchdown
    rigid_mass = point_mass_peak_force(total_mass(pad_config), v0, 15000.0, 100.0)
    assert 0.6 * rigid_mass < pad.sampled < 1.05 * rigid_mass
    assert pad.sampled < 0.5 * 1600.0 and not pad.failed
    assert pad.max_penetration < 0.05  # inside the range the linear ground law is checked for


def _detection(lead: float):
    from drake_hopleg.analysis.detection import DetectionResult

    return DetectionResult(impact_time=0.143, free_fall_prediction=0.1428,
                           contact_detection=0.145, torque_detection=0.145 + lead, lead=lead,
                           contact_threshold=20.0, torque_threshold=10.0, contact_latency=1e-3,
                           torque_latency=0.0, sample_period=1e-3)


def test_detection_lead_is_graded_on_both_grounds() -> None:
    from drake_hopleg.claims.rows import claim_detection_lead

    assert claim_detection_lead(_detection(0.002)).verdict == "DIFFERS"
    both = claim_detection_lead(_detection(0.002), pad=_detection(0.006))
    assert both.verdict == "DIFFERS"
    assert "soft pad: 6 ms" in both.value and both.data["pad_lead"] == pytest.approx(0.006)
    on_pad = claim_detection_lead(_detection(0.002), pad=_detection(0.024))
    assert on_pad.verdict == "PASS" and "soft pad" in on_pad.reason
    assert claim_detection_lead(_detection(0.029)).verdict == "PASS"


def test_peak_force_claim_names_each_force_and_grades_on_the_touchdown_value() -> None:
    from drake_hopleg.claims.evidence import CaseEvidence, ForcePeaks, GroundForces
    from drake_hopleg.claims.rows import claim_peak_impact_force

    reflex = LearnedReflex(0.19, 0.26, 0.5)
    landed = dataclasses.replace(_metrics(100.0), sampled_peak_grf=1100.0, touchdown_grf=1950.0)
    cases = [CaseEvidence(name=name, config=load_scenario(name), no_reflex=landed,
                          best=reflex, best_metrics=_metrics(90.0), detected=reflex,
                          detected_metrics=_metrics(95.0), grf_peak_time_after_impact=0.0,
                          predicted_impact=0.203) for name in ("compliant", "rigid")]

    def grounds(touchdown: float, pad_sampled: float) -> list[GroundForces]:
        return [GroundForces("paper's ground", 30e3, 1e3,
                             [ForcePeaks("compliant, no reflex", 1131.0, 1830.0, touchdown)]),
                GroundForces("soft pad", 15e3, 100.0,
                             [ForcePeaks("compliant, no reflex", pad_sampled, 400.0, 195.0)])]

    row = claim_peak_impact_force(*cases, grounds=grounds(1953.0, 700.0))
    assert row.verdict == "DIFFERS"
    assert "simulated 1131 N (1 ms samples" in row.value and "1830 N at a 0.1 ms step" in row.value
    assert "D v0 = 1953 N" in row.value and "soft pad" in row.value
    assert "1600 N does not appear" in row.reason
    assert row.data["sampled"] == 1131.0 and row.data["touchdown"] == 1953.0
    assert row.data["soft_pad_sampled"] == 700.0
    # Graded on D v0: a touchdown value within 15 % of 1600 N passes, whatever was sampled.
    assert claim_peak_impact_force(*cases, grounds=grounds(1700.0, 700.0)).verdict == "PASS"
    assert "1600 N appears" in claim_peak_impact_force(
        *cases, grounds=grounds(1953.0, 1650.0)).reason
    # Without the close-ups, the metrics' own sampled and touchdown values are used.
    bare = claim_peak_impact_force(*cases)
    assert bare.data["sampled"] == 1100.0 and math.isnan(bare.data["close_up"])
    assert bare.data["touchdown"] == 1950.0 and bare.verdict == "DIFFERS"


def test_free_fall_checks_are_counted_apart_and_quote_only_what_the_paper_states(
        tmp_path: Path) -> None:
    from drake_hopleg.claims.report import claims_markdown
    from drake_hopleg.claims.rows import FREE_FALL_CHECK, NOT_STATED, ClaimRow

    rows = {r.claim_id: r for r in impact_time_rows(load_scenario("compliant"),
                                                    heights=(0.1, 0.2))}
    assert all(r.kind == FREE_FALL_CHECK for r in rows.values())
    assert rows["impact_time_0.1m"].paper == "0.14 s"
    assert rows["impact_time_0.2m"].paper == NOT_STATED  # the paper states no 0.202 s
    assert rows["height_error_0.2m"].paper == NOT_STATED  # nor 5.0 ms
    claim = ClaimRow("a", "V", "x", "q", "1", "1", "FAIL", "r")
    md = claims_markdown([claim, *rows.values()], title="T")
    head, checks = md.split("## Free-fall checks")
    assert "Claims: PASS: 0, FAIL: 1, DIFFERS: 0, MARGINAL: 0" in head and "0.2030" not in head
    assert "| F4 |" in checks and checks.rstrip().endswith(
        "PASS: 4, FAIL: 0, DIFFERS: 0, MARGINAL: 0")
    # Simulated from release, not from the closed-form fall they are checked against.
    assert all(r.data["from_release"] for r in rows.values())
    with pytest.raises(ValueError, match="kind"):
        ClaimRow("c", "V", "", "", "", "", "PASS", "", kind="maybe")


def test_drop_table_names_the_simulated_and_the_closed_form_force() -> None:
    from drake_hopleg.cli.drop import metrics_record, metrics_table
    from drake_hopleg.trial.simulate import simulate_drop

    config = load_scenario("compliant", overrides=["drop.horizon=0.3"])
    result = simulate_drop(config)
    table = metrics_table(result.metrics, result.series)
    assert "GRF simulated peak (1 ms samples)" in table
    assert "GRF at touchdown D v0 (closed form)" in table
    assert "peak GRF" not in table  # the max of the two is no longer printed as one number
    record = metrics_record(result.series, result.metrics)
    assert "peak_grf" not in record and "peak_grf_100ms" not in record
    assert record["sampled_peak_grf"] == pytest.approx(float(result.series.grf_normal.max()))
    assert record["sampled_peak_grf"] < record["touchdown_grf"]
