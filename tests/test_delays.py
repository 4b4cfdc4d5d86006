"""The delays study at the largest delay: the fixed reflex, no reflex and the re-learned reflex
must differ (an actuation delay equal to controller.max_delay once sent 0 V for the whole drop,
so all three were the same drop and the learner's reward was flat: it returned trial 0, its
prior, no reflex), and the report's sentence is computed from those rows."""

from __future__ import annotations

import json
from pathlib import Path

from hopleg_test_support import load_study as _study

from drake_hopleg.landing.learn import reflex_file_name
from drake_hopleg.landing.reflex import Reflex
from drake_hopleg.reproduce.summary import section_notes

STUDIES = Path(__file__).resolve().parents[1] / "studies"


def test_relearning_at_the_largest_delay_is_not_a_flat_reward(tmp_path: Path) -> None:
    reflexes = tmp_path / "reflexes"
    Reflex(0.20, 0.30, 0.30).write(reflexes / reflex_file_name("compliant"))
    out = tmp_path / "delays"
    _study("sensor_actuator_delays").main(
        ["--quick", "--cases", "compliant", "--out", str(out), "--reflex-dir", str(reflexes),
         "--delays-ms", "0", "20", "--max-delay", "0.02", "--relearn-ms", "20",
         "--relearn-trials", "8"])
    data = json.loads((out / "sensor_actuator_delays.json").read_text(encoding="utf-8"))
    largest = {r["kind"]: r for r in data["rows"] if r["delay_ms"] == 20.0}
    act = largest["actuation"]
    # the delay buffer is as long as the delay: the motor gets the delayed voltage, not 0 V
    assert abs(act["tau_fixed"] - act["tau_none"]) > 5.0
    for row in largest.values():
        assert not row["failed_none"] and not row["reason_relearned"]
        # a flat reward returns the prior (trial 0, no reflex): tau* equal to no reflex's
        assert row["relearned_trial"] > 0
        assert abs(row["tau_relearned"] - row["tau_none"]) > 5.0
        assert row["tau_relearned"] < row["tau_none"]
    notes = section_notes("delays", tmp_path)
    assert notes[0].startswith("compliant: with the reflex learned at zero delay")
    assert f"found at trial {act['relearned_trial']}" in notes[0]
    assert f"{act['tau_fixed']:.0f} N m at a 20 ms actuation delay" in notes[0]
