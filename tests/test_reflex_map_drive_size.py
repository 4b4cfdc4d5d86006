"""The reflex map and the drive-size studies in their quick modes: their numbers obey physics.

The map's theta_r = 0 row is no reflex at all, so it must equal the no-reflex drop simulated
here; the optimum is a saturated retraction; a looser gearbox rating never lowers the passive
safe height, and the 20 cm verdict is tau* against the rating.
"""

from __future__ import annotations

import importlib
import json
from pathlib import Path

import numpy as np
import pytest

from drake_hopleg.scenario import load_scenario
from drake_hopleg.trial.simulate import simulate_drop, with_fidelity


def _study(name: str):
    return importlib.import_module(f"drake_hopleg.studies.{name}")


def test_reflex_map_quick(tmp_path: Path):
    module = _study("reflex_map")
    paths = module.run(["--quick", "--out", str(tmp_path)])
    data = json.loads(paths["reflex_map.json"].read_text(encoding="utf-8"))
    with np.load(tmp_path / "reflex_map.npz") as npz:
        arrays = dict(npz)
    assert {(leg["case"], leg["trigger"]) for leg in data["legs"]} == {
        (c, t) for c in ("compliant", "rigid") for t in ("time", "contact")}
    for leg in data["legs"]:
        case, key = leg["case"], f"{leg['case']}_{leg['trigger']}"
        tau, thetas = arrays[f"{key}_tau"], arrays[f"{key}_thetas"]
        # theta_r = 0 is no reflex: every onset gives the no-reflex drop's tau*.
        config = with_fidelity(module.leg_config(case, True), "fast")
        none = simulate_drop(config).metrics.peak_link_torque
        assert thetas[0] == 0.0
        np.testing.assert_allclose(tau[0], none, rtol=1e-9)
        p, optimum = leg["plateau"], leg["map_optimum"]
        assert p["n_cells"] >= 1 and p["tau_min"] < none - 10.0  # a retraction helps
        assert p["theta_lo"] <= optimum["theta_r"] <= p["theta_hi"]
        assert np.nanmin(tau) == pytest.approx(p["tau_min"])
        # The accurate re-check of the map's optimum agrees with the fast map within 4 %.
        assert optimum["tau_star_accurate"] == pytest.approx(optimum["tau_star_fast"], rel=0.04)
        # The optimum is a saturated retraction: the drive at its clamp most of the time from
        # the onset to the peak, the rotor driven beyond its no-load speed by the landing.
        clamp = leg["clamp"]
        assert clamp["saturated_fraction"] > module.SATURATED
        if leg["trigger"] == "time":  # started before the impact: the rotor is up to speed
            assert clamp["peak_rotor_speed"] > clamp["no_load_speed"]
        assert clamp["no_load_speed"] == pytest.approx(40.0 / 0.0855)
    assert [(p["case"], p["trigger"]) for p in data["plateaus"]][:2] == [
        ("compliant", "time"), ("compliant", "contact")]
    assert (tmp_path / "reflex_map.png").stat().st_size > 10_000


def test_drive_size_quick(tmp_path: Path):
    module = _study("drive_size")
    paths = module.run(["--quick", "--out", str(tmp_path), "--workers", "1"])
    data = json.loads(paths["drive_size.json"].read_text(encoding="utf-8"))
    for case in ("compliant", "rigid"):
        torque = sorted((r for r in data["torque_curve"] if r["case"] == case),
                        key=lambda r: r["limit"])
        assert len(torque) == 2
        # The same no-reflex drops against a looser rating: never a lower passive height.
        lo, hi = (r["passive_safe_height"] for r in torque)
        assert hi >= lo
        drop = data["at_20cm"][case]
        for r in torque:
            assert r["safe_at_20cm"] == (drop["tau_star"] < r["limit"] and drop["drive_inside"])
        assert len([r for r in data["current_curve"] if r["case"] == case]) == 2
    # The rigid leg lands above the 123 N m rating at 20 cm, its reflex or not.
    assert data["at_20cm"]["rigid"]["tau_star"] > 123.0
    config = module.with_current_limit(load_scenario("compliant"), 30.0)
    assert config.safety.motor_torque_limit == pytest.approx(30.0 * 0.0855)
    text = (tmp_path / "summary.md").read_text(encoding="utf-8")
    assert "could not be confirmed" in text and "Precision:" in text
