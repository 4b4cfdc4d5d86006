"""The protection ablation (`studies/protection_ablation.py`): its rows obey the physics.

The passive legs are checked against eq. 2 on their own series (the open winding: the spring
alone drives a free rotor, tau = -N^2 (J_m dOmega/dt + B_m Omega); shorted: plus N K_t i),
against the back-EMF brake law, and against their rotor side (spring, rotor, winding) integrated
independently with scipy from the simulated knee motion; the quick study's rows against
orderings and limits that hold whatever the learner finds.
"""

from __future__ import annotations

import importlib
import json
from pathlib import Path

import numpy as np
import pytest

from drake_hopleg.scenario import load_scenario
from drake_hopleg.trial.simulate import simulate_drop


def _module():
    return importlib.import_module("drake_hopleg.studies.protection_ablation")


@pytest.mark.parametrize("winding", ["open", "shorted"])
def test_passive_leg_torque_is_the_rotor_equation(winding):
    """The rotor's eq. 2 from the logged motion: tau = N K_t i - N^2 (J_m dOmega/dt + B_m Omega)
    (Omega = the rotor speed in knee units), at the landing's peak."""
    config = load_scenario("compliant", overrides=[f"motor.winding={winding}",
                                                   "simulation.fidelity=fast"])
    s = simulate_drop(config).series
    t = config.transmission
    N, J, B, kt = t.gear_ratio, t.rotor_inertia, t.rotor_damping, config.motor.torque_constant
    acceleration = np.gradient(s.motor_velocity, s.time)
    current = 0.5 * (s.current[1:] + s.current[:-1])  # the step's mean, as the rotor gets it
    tau = N * kt * np.r_[current, current[-1]] - N * N * (J * acceleration + B * s.motor_velocity)
    k = int(np.argmax(np.abs(s.link_torque)))
    window = slice(k - 5, k + 6)
    assert np.abs(s.link_torque[k]) > 100.0
    np.testing.assert_allclose(tau[window], s.link_torque[window], rtol=0.05, atol=3.0)
    if winding == "open":
        assert np.all(s.current == 0.0)


def test_quick_ablation_orders_the_means_of_protection(tmp_path: Path):
    module = _module()
    paths = module.run(["--quick", "--out", str(tmp_path), "--workers", "1"])
    data = json.loads(paths["ablation.json"].read_text(encoding="utf-8"))
    rows = data["rows"]

    def row(case, variant, drive=None):
        found = module.row_of(rows, case, variant, drive)
        assert found is not None, (case, variant, drive)
        return found

    limit = load_scenario("compliant").controller.current_limit
    for case in ("compliant", "rigid"):
        assert row(case, "open")["current"] == 0.0
        assert row(case, "open")["motor_torque_at_link"] == 0.0
        for variant in ("position", "impedance", "learned", "detected"):
            assert row(case, variant, "current-limited")["current"] <= 1.01 * limit
        assert row(case, "impedance", "unlimited")["current"] > limit  # the paper's drive
    # Series compliance: the shorted compliant leg sees much less than the shorted rigid one,
    # and less than its own impedance controller (the finding the mechanism explains).
    shorted = row("compliant", "shorted")["tau_star"]
    assert shorted < 0.7 * row("rigid", "shorted")["tau_star"]
    impedance = row("compliant", "impedance", "current-limited")["tau_star"]
    assert shorted < impedance - 10.0
    # A contact-triggered retraction lowers the compliant leg's peak below no reflex.
    assert row("compliant", "detected", "current-limited")["tau_star"] < impedance - 20.0
    # The rigid leg stays over the 123 N m link limit with every means (the paper's point).
    assert all(not r["safe"] for r in rows if r["case"] == "rigid")
    mech = data["mechanism"]
    assert mech["back_emf_damping_at_knee"] == pytest.approx(
        160.0 ** 2 * 0.0855 ** 2 / 1.22, rel=1e-9)
    # Shorted, the rotor gives way with the knee; impedance control drives it the other way.
    assert mech["shorted"]["rotor_travel_to_peak"] > 0.0
    assert mech["impedance_paper_drive"]["rotor_travel_to_peak"] < 0.0
    text = (tmp_path / "summary.md").read_text(encoding="utf-8")
    assert f"{shorted:.0f} N m" in text and "fights the deflection" in text
    assert (tmp_path / "ablation.png").stat().st_size > 10_000


def test_shorted_winding_is_the_back_emf_brake_at_the_peak():
    """Shorted, the winding's current follows i = -K_w omega_m / R within its 0.74 ms time
    constant (the landing's peak comes ~40 ms after touchdown): at the peak the motor's torque
    at the link is the brake N^2 K_t K_w / R times the rotor speed (knee units)."""
    config = load_scenario("compliant", overrides=["motor.winding=shorted"])
    s = simulate_drop(config).series
    m, N = config.motor, config.transmission.gear_ratio
    brake = N * N * m.torque_constant * m.back_emf_constant / m.resistance  # N m s/rad
    k = int(np.argmax(np.abs(s.link_torque)))
    assert brake == pytest.approx(153.4, abs=0.1)
    assert s.motor_torque_reflected[k] == pytest.approx(-brake * s.motor_velocity[k], rel=0.03)
    assert np.all(s.voltage == 0.0)


@pytest.mark.parametrize("winding", ["open", "shorted"])
def test_passive_rotor_side_integrated_independently(winding):
    """The passive leg's rotor side (the series spring-damper ending in the rotor, knee units:
    J N^2, B_m N^2; shorted: plus the winding L di/dt = -R i - K_w N Omega and N K_t i on the
    rotor) integrated here with scipy from the simulated knee motion: the link torque at the
    landing's peak agrees with the drop's to 1 %."""
    from scipy.integrate import solve_ivp

    config = load_scenario("compliant", overrides=[f"motor.winding={winding}"])
    s = simulate_drop(config).series
    t, m = config.transmission, config.motor
    N = t.gear_ratio
    J, B, K, D = t.rotor_inertia * N * N, t.rotor_damping * N * N, t.stiffness, t.damping
    coupled = 1.0 if winding == "shorted" else 0.0

    def rates(time, y):
        theta, omega, current = y
        q, qdot = np.interp(time, s.time, s.knee_angle), np.interp(time, s.time,
                                                                   s.knee_velocity)
        tau = K * (theta - q) + D * (omega - qdot)
        return [omega, (N * m.torque_constant * coupled * current - B * omega - tau) / J,
                (-m.resistance * current - coupled * m.back_emf_constant * N * omega)
                / m.inductance]

    solution = solve_ivp(rates, (0.0, s.time[-1]), [s.knee_angle[0], 0.0, 0.0],
                         t_eval=s.time, method="LSODA", max_step=2e-4, rtol=1e-8, atol=1e-10)
    tau = K * (solution.y[0] - s.knee_angle) + D * (solution.y[1] - s.knee_velocity)
    k = int(np.argmax(np.abs(s.link_torque)))
    assert tau[k] == pytest.approx(s.link_torque[k], rel=0.01)
    assert np.max(np.abs(tau)) == pytest.approx(np.max(np.abs(s.link_torque)), rel=0.01)
