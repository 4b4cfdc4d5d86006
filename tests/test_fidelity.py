"""The two fidelities of a drop trial and the closed-form start of the simulation.

- "fast" reproduces the 1 ms trial of the implementation before the blocks were made cheaper
  (numbers recorded from it, printed digits);
- "accurate" is within 1 % of a dt -> 0 run (1e-4 s throughout) on the four reference landings,
  and covers an impact or a peak the first pass left at the coarse step;
- the closed-form fall before touchdown reproduces the simulated fall.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from drake_hopleg.cli.bench import REFERENCE_LANDINGS
from drake_hopleg.diagram import make_drop_diagram
from drake_hopleg.scenario import ConfigError, load_scenario
from drake_hopleg.systems.ground_sensor import ground_reaction_force
from drake_hopleg.trial.metrics import metrics_dict
from drake_hopleg.trial.simulate import simulate_drop

G = 9.81

# The 1 ms trial before this change (its own run of the four landings): impact time [s],
# tau* [N m], peak GRF [N], peak current [A], foot slip [m], max penetration [m].
BEFORE_1MS = {
    ("compliant", None): (0.20297520837860167, 178.57950783235663, 1956.1281437076696,
                          28.902166223022363, 0.04889441966629304, 0.01702967758899186),
    ("compliant", (0.198, 0.365, 0.31)): (0.20300682046041765, 104.64550077654839,
                                          1920.497878266613, 29.510240166057823,
                                          0.002040908202391889, 0.01142046182726984),
    ("rigid", None): (0.20297942335015431, 242.66980071025225, 1954.5987205153112,
                      54.35960530976936, 0.02323374761798211, 0.016957810023413993),
    ("rigid", (0.1931, 0.3431, 0.3)): (0.20426863587802344, 192.42583902539917,
                                       1388.0523546702725, 29.214598599971303,
                                       0.007151291819152278, 0.013242166791091064),
}


def _landing(case: str, *overrides: str):
    return load_scenario(case, overrides=list(overrides))


@pytest.mark.parametrize("case,reflex", list(BEFORE_1MS))
def test_fast_fidelity_reproduces_the_previous_1ms_trial(case, reflex):
    result = simulate_drop(_landing(case, "simulation.fidelity=fast"), reflex)
    m = result.metrics
    assert result.fidelity == m.fidelity == "fast"
    assert [(s.time_step) for s in result.stages] == [1e-3]
    expected = BEFORE_1MS[(case, reflex)]
    got = (m.impact_time, m.peak_link_torque, m.peak_grf, m.peak_current, m.foot_slip,
           m.max_penetration)
    np.testing.assert_allclose(got, expected, rtol=1e-6)


def test_default_fidelity_is_accurate_and_every_result_names_it():
    config = load_scenario("compliant")
    assert config.simulation.fidelity == "accurate"
    result = simulate_drop(config)
    assert result.fidelity == "accurate"
    assert metrics_dict(result.metrics)["fidelity"] == "accurate"
    steps = [s.time_step for s in result.stages]
    assert 2.5e-4 in steps and 1e-3 in steps  # fine around the impact, 1 ms elsewhere
    fine = [s for s in result.stages if s.time_step == 2.5e-4][0]
    impact = result.metrics.impact_time
    assert fine.start < impact - 1e-3 and fine.end >= impact + config.simulation.fine_window
    # The stages are contiguous, on control samples, from the start to the horizon.
    for a, b in zip(result.stages[:-1], result.stages[1:], strict=True):
        assert a.end == b.start
    assert result.stages[-1].end == pytest.approx(config.drop.horizon)
    for s in result.stages:
        assert s.start / 1e-3 == pytest.approx(round(s.start / 1e-3), abs=1e-9)
    # One log sample per millisecond across the hand-overs.
    np.testing.assert_allclose(np.diff(result.series.time), 1e-3, atol=1e-12)


@pytest.mark.slow
@pytest.mark.parametrize("case,reflex", list(REFERENCE_LANDINGS))
def test_accurate_fidelity_is_within_one_percent_of_dt_to_zero(case, reflex):
    reference = simulate_drop(_landing(case, "simulation.fidelity=fast",
                                       "simulation.time_step=1e-4"), reflex).metrics
    accurate = simulate_drop(_landing(case), reflex).metrics
    fast = simulate_drop(_landing(case, "simulation.fidelity=fast"), reflex).metrics
    assert not accurate.failed, accurate.reason
    error = accurate.peak_link_torque / reference.peak_link_torque - 1.0
    assert abs(error) < 0.01  # measured -0.30 ... +0.39 %
    assert accurate.impact_time == pytest.approx(reference.impact_time, abs=2e-4)
    if reflex is not None:  # where 1 ms is off (measured +2.4 % and +3.6 %)
        assert fast.peak_link_torque / reference.peak_link_torque - 1.0 > 0.015


@pytest.mark.slow
@pytest.mark.parametrize("reflex", [(0.159, 0.327, 0.52), (0.179, 0.217, 0.52)])
def test_accurate_fidelity_covers_a_late_peak(reflex):
    """Rigid-case reflexes whose tau* comes 39 ms and 127 ms after the impact, beyond the fine
    window (1 ms alone: +1.0 % and +1.3 %): the trial goes on, or starts again, with fine
    steps before that peak."""
    reference = simulate_drop(_landing("rigid", "simulation.fidelity=fast",
                                       "simulation.time_step=1e-4"), reflex).metrics
    result = simulate_drop(_landing("rigid"), reflex)
    m = result.metrics
    assert abs(m.peak_link_torque / reference.peak_link_torque - 1.0) < 0.005
    peak_time = m.impact_time + m.peak_link_torque_time_after_impact
    assert any(s.start <= peak_time - 0.01 and peak_time <= s.end
               for s in result.stages if s.time_step < 1e-3)


def test_reflex_in_the_air_is_simulated_at_the_fine_step_from_its_start():
    # The reflex starts 40 ms before touchdown; it moves the knee in the air.
    reflex = (0.163, 0.374, 0.48)
    result = simulate_drop(_landing("rigid"), reflex)
    first = result.stages[0]
    assert first.time_step == 2.5e-4 and first.start == pytest.approx(0.163)
    assert first.end > result.metrics.impact_time + 0.02


def test_fine_time_step_must_be_the_time_step_over_a_power_of_two():
    load_scenario("compliant", overrides=["simulation.fine_time_step=1.25e-4"])
    load_scenario("compliant", overrides=["simulation.time_step=1e-4"])  # finer: no windows
    with pytest.raises(ConfigError, match="simulation.fine_time_step .* power of two"):
        load_scenario("compliant", overrides=["simulation.fine_time_step=3e-4"])
    with pytest.raises(ConfigError, match="simulation.fidelity"):
        load_scenario("compliant", overrides=["simulation.fidelity=exact"])


def test_plant_settings_come_from_the_scenario():
    config = load_scenario("compliant", overrides=["simulation.sap_near_rigid_threshold=0.5"])
    _, handles = make_drop_diagram(config, time_step=2.5e-4)
    assert handles.plant.time_step() == 2.5e-4
    assert handles.plant.get_sap_near_rigid_threshold() == 0.5
    assert handles.motor.time_step == 2.5e-4


# ----------------------------------------------------------------------------------------------
# The closed-form start and the simulated fall.


def _fall_pair(case: str, reflex, *overrides: str):
    base = ["simulation.fidelity=fast", "simulation.time_step=1e-4", *overrides]
    shortcut = simulate_drop(_landing(case, *base), reflex).metrics
    full = simulate_drop(_landing(case, *base, "simulation.fast_forward_flight=false"),
                         reflex).metrics
    return shortcut, full


@pytest.mark.slow
@pytest.mark.parametrize("case,reflex", [("compliant", None), ("rigid", (0.1931, 0.3431, 0.3))])
def test_closed_form_fall_matches_the_simulated_fall_without_slider_drag(case, reflex):
    """Without slider damping the released leg is weightless in its falling frame: it keeps
    its posture, and the closed form is the exact fall.  The simulated fall (1e-4 s) touches
    down earlier by its own first-order error g h t / 2 (height) over the speed g t, h/2 in
    time; tau* agrees to 0.15 % (measured 0.15 % and 0.11 %)."""
    shortcut, full = _fall_pair(case, reflex, "leg.slider_damping=0")
    h = 1e-4
    assert shortcut.impact_time - full.impact_time == pytest.approx(h / 2, abs=2e-5)
    assert full.peak_link_torque == pytest.approx(shortcut.peak_link_torque, rel=2e-3)


@pytest.mark.slow
@pytest.mark.parametrize("case,reflex", [("compliant", None), ("rigid", (0.1931, 0.3431, 0.3))])
def test_closed_form_fall_with_slider_drag_is_within_its_measured_gap(case, reflex):
    """With slider damping the drag decelerates the carriage, and in its frame the passive
    hip swings by about 5 mrad before touchdown, which the closed form leaves out: the
    simulated touchdown comes 0.06-0.08 ms later (under 0.05 % of the impact time) and tau*
    differs by 0.07 % (compliant) to 0.27 % (rigid with reflex)."""
    shortcut, full = _fall_pair(case, reflex)
    assert full.impact_time == pytest.approx(shortcut.impact_time, rel=1e-3)
    assert full.impact_time > shortcut.impact_time  # the swing lifts the foot
    assert full.peak_link_torque == pytest.approx(shortcut.peak_link_torque, rel=4e-3)


# ----------------------------------------------------------------------------------------------
# The ground force from the generalized contact forces.


@pytest.mark.parametrize("q_hip,q_knee", [(0.95, math.pi / 2), (0.3, 1.2), (-0.2, 0.6)])
def test_ground_reaction_force_inverts_the_contact_jacobian(q_hip, q_knee):
    """J^T F of a force F at a point on the shank, written here from the planar kinematics
    (x forward, z up; the knee axis turns the shank back), inverted by the sensor's law."""
    l1, lever = 0.312, 0.41  # the point need not be the foot centre (l2 = 0.434)
    F = np.array([-35.0, 820.0])

    def point(qh, qk):
        return np.array([l1 * math.sin(qh) + lever * math.sin(qh - qk),
                         -l1 * math.cos(qh) - lever * math.cos(qh - qk)])

    eps = 1e-7
    d_hip = (point(q_hip + eps, q_knee) - point(q_hip - eps, q_knee)) / (2 * eps)
    d_knee = (point(q_hip, q_knee + eps) - point(q_hip, q_knee - eps)) / (2 * eps)
    tau = [F[1], d_hip @ F, d_knee @ F]  # slider (+z), hip, knee
    f_x, f_z = ground_reaction_force(l1, q_hip, tau)
    assert f_z == F[1]
    assert f_x == pytest.approx(F[0], rel=1e-6)


def test_a_trial_simulated_again_continues_from_its_checkpoint(monkeypatch):
    """A late peak makes the accurate trial simulate again with fine steps before it; that pass
    continues from the first pass's last checkpoint before the new window (after the landing)
    instead of from the release, and gives the same trial, sample for sample."""
    from drake_hopleg.trial.stages import TrialPass

    config, reflex = _landing("rigid"), (0.159, 0.327, 0.52)
    resumed_at = []
    checkpoint_before = TrialPass.checkpoint_before

    def spy(self, time):
        checkpoint = checkpoint_before(self, time)
        resumed_at.append(None if checkpoint is None else checkpoint.time)
        return checkpoint

    monkeypatch.setattr(TrialPass, "checkpoint_before", spy)
    resumed = simulate_drop(config, reflex)
    impact = resumed.metrics.impact_time
    assert resumed_at and all(t is not None and t > impact + 0.05 for t in resumed_at)
    monkeypatch.setattr(TrialPass, "checkpoint_before", lambda self, time: None)
    again = simulate_drop(config, reflex)
    assert resumed.stages == again.stages
    for name, values in again.series.as_dict().items():
        np.testing.assert_array_equal(getattr(resumed.series, name), values, err_msg=name)
    assert metrics_dict(resumed.metrics) == metrics_dict(again.metrics)
