"""Unit tests of each LeafSystem alone (fixed input ports) against closed-form results.

Every expected value is computed here from the governing equation (eqs. 2-4 of the paper, the
sampled PI law of docs/parameters.md, the first-order low-pass of the reflex) with numpy/scipy,
never read back from the system under test.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from scipy import integrate

from drake_hopleg.scenario import ControllerConfig, MotorConfig, ReflexConfig, TransmissionConfig
from drake_hopleg.systems.controller import ImpedanceController
from drake_hopleg.systems.motor import DcMotor, MotorTorque
from drake_hopleg.systems.reflex import ReflexGenerator, filtered_pulse
from drake_hopleg.systems.transmission import SeriesElasticTransmission, TransmissionTorques

MOTOR = MotorConfig()
TRANSMISSION = TransmissionConfig()
KT, KW, R, L = (MOTOR.torque_constant, MOTOR.back_emf_constant, MOTOR.resistance,
                MOTOR.inductance)
N, JM, BM, KH, DH = (TRANSMISSION.gear_ratio, TRANSMISSION.rotor_inertia,
                     TRANSMISSION.rotor_damping, TRANSMISSION.stiffness, TRANSMISSION.damping)


def _fixed(system, context, **inputs):
    for name, value in inputs.items():
        system.GetInputPort(name).FixValue(context, np.atleast_1d(np.asarray(value, float)))


def _out(system, context, name) -> np.ndarray:
    return system.GetOutputPort(name).Eval(context).copy()


# ----------------------------------------------------------------------------------------------
# DcMotor (eq. 3): L di/dt + R i = v - Kw omega, tau = Kt i.


@pytest.mark.parametrize("time_step", [1e-5, 1e-4, 2.5e-4, 1e-3])
def test_motor_locked_rotor_step_is_exact_first_order_response(time_step):
    motor = DcMotor(MOTOR, time_step=time_step)
    context = motor.CreateDefaultContext()
    v = 12.0
    _fixed(motor, context, voltage=v, motor_speed=0.0)
    simulator = Simulator(motor, context)
    simulator.Initialize()
    tau_e = L / R  # 0.738 ms
    for n in (1, 2, 3, 5, 10, 40):
        t = n * time_step
        simulator.AdvanceTo(t)
        expected = v / R * (1.0 - math.exp(-t / tau_e))
        current = _out(motor, context, "current")[0]
        assert current == pytest.approx(expected, rel=1e-9, abs=1e-12)
    # Long after: the locked-rotor current v / R.
    simulator.AdvanceTo(40 * time_step + 30 * tau_e)
    assert _out(motor, context, "current")[0] == pytest.approx(v / R, rel=1e-9)


def test_motor_no_load_speed_gives_zero_current():
    motor = DcMotor(MOTOR, time_step=1e-4)
    context = motor.CreateDefaultContext()
    v = 24.0
    _fixed(motor, context, voltage=v, motor_speed=v / KW)  # back-EMF cancels v
    simulator = Simulator(motor, context)
    simulator.Initialize()
    simulator.AdvanceTo(0.01)
    assert abs(_out(motor, context, "current")[0]) < 1e-12
    torque = MotorTorque(MOTOR, time_step=1e-4)
    torque_context = torque.CreateDefaultContext()
    _fixed(torque, torque_context, current=0.0, voltage=v, motor_speed=v / KW)
    assert abs(_out(torque, torque_context, "motor_torque")[0]) < 1e-12
    # From a nonzero current it decays to zero with L/R.
    context.get_mutable_discrete_state(0).SetFromVector([5.0])
    t0 = context.get_time()
    simulator.AdvanceTo(t0 + 1e-3)
    assert _out(motor, context, "current")[0] == pytest.approx(
        5.0 * math.exp(-1e-3 * R / L), rel=1e-9)


def test_motor_steady_current_with_back_emf():
    motor = DcMotor(MOTOR, time_step=5e-4)
    context = motor.CreateDefaultContext()
    v, omega = 20.0, 150.0
    _fixed(motor, context, voltage=v, motor_speed=omega)
    simulator = Simulator(motor, context)
    simulator.AdvanceTo(0.05)  # 68 electrical time constants
    assert _out(motor, context, "current")[0] == pytest.approx((v - KW * omega) / R, rel=1e-9)


@pytest.mark.parametrize("time_step", [1e-4, 1e-3])
@pytest.mark.parametrize("i0,v,omega", [(0.0, 12.0, 0.0), (3.0, -8.0, 40.0), (-2.0, 30.0, -100.0)])
def test_motor_torque_is_kt_times_mean_current_over_the_step(time_step, i0, v, omega):
    torque = MotorTorque(MOTOR, time_step=time_step)
    torque_context = torque.CreateDefaultContext()
    _fixed(torque, torque_context, current=i0, voltage=v, motor_speed=omega)

    # Independent: integrate [i, Q = int i] of eq. 3 over the step with tight tolerances.
    def rhs(_, x):
        return [(v - KW * omega - R * x[0]) / L, x[0]]

    sol = integrate.solve_ivp(rhs, (0.0, time_step), [i0, 0.0], method="DOP853",
                              rtol=1e-12, atol=1e-14)
    mean_current = sol.y[1, -1] / time_step
    assert _out(torque, torque_context, "motor_torque")[0] == pytest.approx(
        KT * mean_current, rel=1e-8, abs=1e-12)
    # ... and the motor's step itself lands on the ODE's end value.
    motor = DcMotor(MOTOR, time_step=time_step)
    context = motor.CreateDefaultContext()
    context.get_mutable_discrete_state(0).SetFromVector([i0])
    _fixed(motor, context, voltage=v, motor_speed=omega)
    simulator = Simulator(motor, context)
    simulator.AdvanceTo(time_step)
    assert _out(motor, context, "current")[0] == pytest.approx(sol.y[0, -1], rel=1e-9, abs=1e-12)


def test_motor_torque_parameters_are_set_per_context():
    # The parameters live in the Context: a weaker motor (half K_t) gives half the torque.
    torque = MotorTorque(MOTOR, time_step=1e-3)
    context = torque.CreateDefaultContext()
    _fixed(torque, context, current=2.0, voltage=12.0, motor_speed=10.0)
    full = _out(torque, context, "motor_torque")[0]
    weaker = MotorConfig(torque_constant=0.5 * KT)
    torque.set_parameters(context, weaker)
    assert _out(torque, context, "motor_torque")[0] == pytest.approx(0.5 * full, rel=1e-12)


# ----------------------------------------------------------------------------------------------
# SeriesElasticTransmission (eqs. 2, 4).


def _transmission(time_step=1e-3, config=TRANSMISSION):
    system = SeriesElasticTransmission(config, time_step=time_step)
    return system, system.CreateDefaultContext()


def _torques(theta_m, omega_m, q, qdot, config=TRANSMISSION):
    """(link torque, deflection torque) [N m] of `TransmissionTorques` for these states."""
    system = TransmissionTorques(config)
    context = system.CreateDefaultContext()
    _fixed(system, context, motor_state=[theta_m, omega_m], knee_state=[q, qdot])
    return (_out(system, context, "link_torque")[0],
            _out(system, context, "deflection_torque")[0])


@pytest.mark.parametrize("theta_knee,omega_knee,q,qdot", [
    (0.60, 0.0, 0.55, 0.0),      # theta_m/N > q: flexion torque
    (0.50, 0.0, 0.55, 0.0),      # theta_m/N < q: extension torque
    (0.50, 2.0, 0.52, -1.0),
    (1.2, -3.0, 1.25, 4.0),
])
def test_transmission_link_and_deflection_torque(theta_knee, omega_knee, q, qdot):
    link, deflection = _torques(N * theta_knee, N * omega_knee, q, qdot)
    assert deflection == pytest.approx(KH * (theta_knee - q), rel=1e-12)
    assert link == pytest.approx(KH * (theta_knee - q) + DH * (omega_knee - qdot), rel=1e-12)
    if omega_knee == qdot == 0.0:
        assert np.sign(link) == np.sign(theta_knee - q)  # theta_m/N > q => flexion (tau > 0)
    system, context = _transmission()
    context.get_mutable_discrete_state(0).SetFromVector([N * theta_knee, N * omega_knee])
    np.testing.assert_array_equal(_out(system, context, "motor_state"),
                                  [N * theta_knee, N * omega_knee])


def test_transmission_torque_parameters_are_set_per_context():
    system = TransmissionTorques(TRANSMISSION)
    context = system.CreateDefaultContext()
    _fixed(system, context, motor_state=[N * 0.6, 0.0], knee_state=[0.55, 0.0])
    rigid = TransmissionConfig(stiffness=6000.0)
    system.set_parameters(context, rigid)
    assert _out(system, context, "deflection_torque")[0] == pytest.approx(6000.0 * 0.05,
                                                                         rel=1e-12)


@pytest.mark.parametrize("time_step", [1e-4, 1e-3])
@pytest.mark.parametrize("stiffness", [930.0, 6000.0])
def test_transmission_rotor_step_matches_ode_with_held_inputs(time_step, stiffness):
    config = TransmissionConfig(stiffness=stiffness)
    system, context = _transmission(time_step, config)
    x0 = np.array([N * 0.8, 35.0])
    u_motor, q, qdot = 0.7, 0.79, -0.5
    context.get_mutable_discrete_state(0).SetFromVector(x0)
    _fixed(system, context, motor_torque=u_motor, knee_state=[q, qdot])

    def rhs(_, x):
        tau = stiffness * (x[0] / N - q) + DH * (x[1] / N - qdot)
        return [x[1], (u_motor - BM * x[1] - tau / N) / JM]

    steps = 5
    sol = integrate.solve_ivp(rhs, (0.0, steps * time_step), x0, method="DOP853", rtol=1e-13,
                              atol=1e-12, t_eval=time_step * np.arange(1, steps + 1))
    simulator = Simulator(system, context)
    for k in range(steps):
        simulator.AdvanceTo((k + 1) * time_step)
        state = context.get_discrete_state(0).value()
        np.testing.assert_allclose(state, sol.y[:, k], rtol=1e-8, atol=1e-8)


def test_transmission_static_equilibrium_carries_n_kt_i():
    # Knee clamped at q = 0.3 rad, constant motor torque Kt i: tau -> N Kt i once the rotor
    # has settled (decay rate (Bm + Dh/N^2) / (2 Jm) = 2.4 1/s; the ZOH is exact at any step).
    system, context = _transmission(time_step=1e-2)
    current = 4.0
    q = 0.3
    context.get_mutable_discrete_state(0).SetFromVector([N * q, 0.0])
    _fixed(system, context, motor_torque=KT * current, knee_state=[q, 0.0])
    simulator = Simulator(system, context)
    simulator.AdvanceTo(15.0)
    expected = N * KT * current  # 54.72 N m
    theta_m, omega_m = context.get_discrete_state(0).value()
    link, deflection = _torques(theta_m, omega_m, q, 0.0)
    assert link == pytest.approx(expected, rel=1e-6)
    assert deflection == pytest.approx(expected, rel=1e-6)
    assert theta_m / N - q == pytest.approx(expected / KH, rel=1e-6)


# ----------------------------------------------------------------------------------------------
# ImpedanceController: an independent reference of the sampled PD + PI law.


def _reference_controller(inputs, config: ControllerConfig, motor: MotorConfig = MOTOR):
    """(voltages, integrals-after-update) of the sampled law for samples inputs[k] =
    (q, dq, tau_s, offset, omega_m), written from docs/parameters.md's description."""
    T = config.period
    integral = 0.0
    voltages, integrals = [], []
    for q, dq, tau_s, offset, omega in inputs:
        tau_ref = config.position_stiffness * (config.knee_reference + offset - q) \
            - config.position_damping * dq
        e = tau_ref - tau_s
        v_raw = config.torque_kp * e + config.torque_ki * integral
        hi, lo = config.voltage_limit, -config.voltage_limit
        if config.current_limit_enabled:
            # v such that the steady current (v - Kw omega)/R stays within +/- i_max.
            hi = min(hi, motor.back_emf_constant * omega + motor.resistance * config.current_limit)
            lo = max(lo, motor.back_emf_constant * omega - motor.resistance * config.current_limit)
            lo = min(lo, hi)
        v = float(np.clip(v_raw, lo, hi))
        pushes_further = (v_raw > hi and e > 0.0) or (v_raw < lo and e < 0.0)
        if not pushes_further:
            integral += e * T
        voltages.append(v)
        integrals.append(integral)
    return np.array(voltages), np.array(integrals)


def _run_controller(config: ControllerConfig, inputs_at, n_substeps: int, substep: float):
    """Steps the controller alone; inputs_at(j) gives the inputs held on [t_j, t_j+1).

    Returns (times, the voltage held on [t_j, t_j+1) once the inputs of t_j are set (the
    controller's sample at t_j, if there is one, is an update event: it sees them), integral
    state).
    """
    controller = ImpedanceController(config, MOTOR)
    context = controller.CreateDefaultContext()

    def set_inputs(values):
        q, dq, tau_s, offset, omega = values
        _fixed(controller, context, knee_state=[q, dq], measured_torque=tau_s,
               knee_reference_offset=offset, motor_speed=omega)

    set_inputs(inputs_at(0))
    simulator = Simulator(controller, context)
    simulator.Initialize()
    times, voltages, integrals = [], [], []
    for j in range(n_substeps):
        t = j * substep
        simulator.AdvanceTo(t)  # processes the updates before t, not the one at t
        set_inputs(inputs_at(j))
        simulator.AdvanceTo(t + 0.5 * substep)  # the update at t, with these inputs
        times.append(t)
        voltages.append(_out(controller, context, "voltage")[0])
        integrals.append(_out(controller, context, "controller_state")[0])
    return np.array(times), np.array(voltages), np.array(integrals)


def _varying_inputs(j: int):
    """Inputs that change at every 0.25 ms substep (q, dq, tau_s, offset, omega_m)."""
    t = j * 2.5e-4
    return (math.pi / 2 + 0.01 * math.sin(400 * t), 0.5 * math.cos(300 * t),
            3.0 * math.sin(250 * t), (0.002 * j) % 0.01, 50.0 * math.sin(100 * t))


def test_controller_pd_and_pi_at_the_samples_and_hold_between():
    config = ControllerConfig(position_stiffness=1000.0, position_damping=10.0, torque_kp=1.0,
                              torque_ki=2.5)
    substep, per = 2.5e-4, 4
    n = 40 * per
    times, voltages, _ = _run_controller(config, _varying_inputs, n, substep)
    samples = [_varying_inputs(j) for j in range(0, n, per)]
    expected, _ = _reference_controller(samples, config)
    assert np.max(np.abs(expected)) < config.voltage_limit  # this case stays linear
    held = np.repeat(expected, per)
    np.testing.assert_allclose(voltages, held, rtol=1e-12, atol=1e-12)
    # The held voltage does not change inside a period although every input does.
    for k in range(40):
        block = voltages[k * per:(k + 1) * per]
        assert np.all(block == block[0])
    # Spot check of the law itself at sample 0: PD then PI with an empty integral.
    q, dq, tau_s, offset, _ = samples[0]
    tau_ref = 1000.0 * (math.pi / 2 + offset - q) - 10.0 * dq
    assert voltages[0] == pytest.approx(1.0 * (tau_ref - tau_s), rel=1e-12)


def test_controller_torque_reference_is_pd_law():
    config = ControllerConfig()
    controller = ImpedanceController(config, MOTOR)
    context = controller.CreateDefaultContext()
    q, dq, offset = 1.4, -2.0, 0.05
    _fixed(controller, context, knee_state=[q, dq], measured_torque=7.0,
           knee_reference_offset=offset, motor_speed=0.0)
    simulator = Simulator(controller, context)
    simulator.AdvanceTo(0.5e-3)  # the sample at 0 has been taken and is held
    state = _out(controller, context, "controller_state")
    tau_ref = 1000.0 * (math.pi / 2 + offset - q) - 10.0 * dq  # = 240.8 N m (flexion)
    assert state[3] == pytest.approx(tau_ref, rel=1e-12)
    assert state[2] == 0.0  # sample time
    assert state[1] == pytest.approx(40.0)  # kp e = 233.8 V -> saturated
    assert state[4] == 1.0


def test_controller_saturation_and_conditional_integration():
    # ki = 500 so that the integral alone can saturate the PI; current limit on so that a large
    # rotor speed moves the lower bound above zero (saturated low while the error is positive).
    config = ControllerConfig(torque_ki=500.0, current_limit_enabled=True, current_limit=17.9)
    q0 = config.knee_reference
    phases = [  # (tau_s, omega_m) for 10 samples each
        (-100.0, 0.0),  # e = +100: saturated high, pushes further -> frozen
        (10.0, 0.0),  # e = -10: integrates until -10 + 500 I < -R i_max, then frozen
        (300.0, 0.0),  # e = -300: saturated low, pushes further -> frozen
        (-5.0, 700.0),  # e = +5 but lo = Kw 700 - R i_max = 38.0 V: saturated low, pushes back
    ]

    def inputs(j):
        tau_s, omega = phases[j // 40]
        return (q0, 0.0, tau_s, 0.0, omega)

    n = len(phases) * 40
    _, voltages, integrals = _run_controller(config, inputs, n, 2.5e-4)
    samples = [inputs(j) for j in range(0, n, 4)]
    expected_v, expected_integral = _reference_controller(samples, config)
    np.testing.assert_allclose(voltages[::4], expected_v, rtol=1e-12, atol=1e-12)
    # The integral read at the substep after each sample (its update has been processed).
    np.testing.assert_allclose(integrals[1::4], expected_integral, rtol=1e-12, atol=1e-15)

    limit = R * 17.9  # 21.84 V < 40 V at omega = 0
    integral_after = integrals[1::4]  # after each sample's update
    v = voltages[::4]
    assert np.allclose(v[:10], limit, rtol=1e-12) and np.all(integral_after[:10] == 0.0)
    # Phase 2: integrates (e < 0) while linear, then freezes at saturation.
    assert integral_after[10] == pytest.approx(-0.01) and integral_after[11] == pytest.approx(-0.02)
    saturated_from = 10 + int(np.argmax(np.isclose(v[10:20], -limit, rtol=1e-12)))
    assert 12 <= saturated_from < 20
    frozen = integral_after[saturated_from - 1]
    assert np.all(integral_after[saturated_from:30] == frozen)  # frozen through phase 3
    assert np.allclose(v[saturated_from:30], -limit, rtol=1e-12)
    # Phase 4: held at the (positive) lower bound, and the integral grows by e T each sample.
    lower = KW * 700.0 - limit
    assert np.allclose(v[30:], lower, rtol=1e-12)
    np.testing.assert_allclose(np.diff(integral_after[29:]), 5.0 * 1e-3, rtol=1e-9)


@pytest.mark.parametrize("omega", [0.0, 200.0, -500.0])
def test_controller_current_limit(omega):
    config = ControllerConfig(current_limit_enabled=True, current_limit=17.9)

    def inputs(j):
        tau_s = -200.0 if j < 20 else 200.0
        return (config.knee_reference, 0.0, tau_s, 0.0, omega)

    _, voltages, _ = _run_controller(config, inputs, 40, 2.5e-4)
    hi = min(40.0, KW * omega + R * 17.9)
    lo = min(max(-40.0, KW * omega - R * 17.9), hi)
    assert voltages[0] == pytest.approx(hi, rel=1e-12)
    assert voltages[-1] == pytest.approx(lo, rel=1e-12)
    # The steady current these voltages would drive stays within the limit (when feasible).
    if lo < hi:
        assert (voltages[0] - KW * omega) / R == pytest.approx(min(17.9, (40 - KW * omega) / R))
        assert abs((voltages[-1] - KW * omega) / R) <= 17.9 + 1e-9


@pytest.mark.parametrize("delay_samples", [1, 2, 3])  # up to and including max_delay
def test_controller_sensor_delay_uses_inputs_of_n_samples_earlier(delay_samples):
    delayed_config = ControllerConfig(max_delay=3e-3, sensor_delay=delay_samples * 1e-3)
    per, n_samples = 4, 30
    _, voltages, _ = _run_controller(delayed_config, _varying_inputs, n_samples * per, 2.5e-4)
    samples = [_varying_inputs(j) for j in range(0, n_samples * per, per)]
    # Undelayed law fed with the measurement of n samples earlier (the first one before that);
    # the reference offset is the controller's own signal and is not delayed.
    shifted = [samples[max(k - delay_samples, 0)][:3] + (samples[k][3],)
               + samples[max(k - delay_samples, 0)][4:] for k in range(n_samples)]
    expected, _ = _reference_controller(shifted, ControllerConfig())
    np.testing.assert_allclose(voltages[::per], expected, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(voltages, np.repeat(expected, per), rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("delay_samples", [1, 2, 3])  # up to and including max_delay
def test_controller_actuation_delay_shifts_the_voltage(delay_samples):
    config = ControllerConfig(max_delay=3e-3, actuation_delay=delay_samples * 1e-3)
    per, n_samples = 4, 30
    _, voltages, _ = _run_controller(config, _varying_inputs, n_samples * per, 2.5e-4)
    samples = [_varying_inputs(j) for j in range(0, n_samples * per, per)]
    undelayed, _ = _reference_controller(samples, ControllerConfig())
    expected = np.concatenate([np.zeros(delay_samples), undelayed[:-delay_samples]])
    np.testing.assert_allclose(voltages, np.repeat(expected, per), rtol=1e-12, atol=1e-12)


# ----------------------------------------------------------------------------------------------
# Reflex: pulse through T dy/dt + y = pulse.


def _lowpass_ode(times, t1, t2, theta_r, T):
    """y(times) of the low-pass driven by the pulse, by numerical integration (piecewise, with
    dense output); times < 0 give 0.  Accepts a scalar or an array."""
    times = np.asarray(times, dtype=float)
    t_end = max(float(np.max(times)), 0.0)
    y, pieces = 0.0, []
    edges = sorted({0.0, min(t1, t_end), min(t2, t_end), t_end})
    for a, b in zip(edges[:-1], edges[1:], strict=True):
        u = theta_r if t1 <= a < t2 else 0.0
        sol = integrate.solve_ivp(lambda _, x, u=u: [(u - x[0]) / T], (a, b), [y],
                                  method="DOP853", rtol=1e-12, atol=1e-14, dense_output=True)
        pieces.append((a, b, sol.sol))
        y = sol.y[0, -1]
    out = np.zeros_like(times)
    for i, t in np.ndenumerate(times):
        for a, b, f in pieces:
            if a <= t <= b:
                out[i] = f(t)[0]
                break
    return out if out.ndim else float(out)


def test_filtered_pulse_shape():
    t1, t2, theta_r, T = 0.05, 0.09, 0.4, 0.01
    assert filtered_pulse(t1 - 1e-6, t1, t2, theta_r, T) == 0.0
    assert filtered_pulse(0.0, t1, t2, theta_r, T) == 0.0
    assert filtered_pulse(t1, t1, t2, theta_r, T) == pytest.approx(0.0, abs=1e-15)
    assert filtered_pulse(t1 + T, t1, t2, theta_r, T) == pytest.approx(
        theta_r * (1.0 - 1.0 / math.e), rel=1e-12)
    y2 = filtered_pulse(t2, t1, t2, theta_r, T)
    assert y2 == pytest.approx(theta_r * (1.0 - math.exp(-4.0)), rel=1e-12)
    assert filtered_pulse(t2 + T, t1, t2, theta_r, T) == pytest.approx(y2 / math.e, rel=1e-12)
    assert filtered_pulse(t2 + 3 * T, t1, t2, theta_r, T) == pytest.approx(y2 * math.exp(-3),
                                                                           rel=1e-12)
    # Against the ODE, on a grid spanning before, during and after the pulse.
    grid = np.array([0.02, 0.055, 0.07, 0.0899, 0.095, 0.12, 0.2])
    np.testing.assert_allclose(filtered_pulse(grid, t1, t2, theta_r, T),
                               _lowpass_ode(grid, t1, t2, theta_r, T), rtol=1e-9, atol=1e-12)
    # Continuous at t2, non-negative, bounded by theta_r.
    assert filtered_pulse(t2 - 1e-9, t1, t2, theta_r, T) == pytest.approx(y2, rel=1e-6)
    dense = filtered_pulse(np.linspace(0, 0.3, 3001), t1, t2, theta_r, T)
    assert np.all(dense >= 0.0) and np.all(dense < theta_r)


def test_filtered_pulse_zero_time_constant_is_ideal_pulse():
    t = np.array([0.0, 0.0499, 0.05, 0.07, 0.0899, 0.09, 0.2])
    np.testing.assert_array_equal(filtered_pulse(t, 0.05, 0.09, 0.3, 0.0),
                                  [0, 0, 0.3, 0.3, 0.3, 0, 0])


def _run_reflex(config: ReflexConfig, force_at, torque_at, t_end, substep=2.5e-4):
    reflex = ReflexGenerator(config, period=1e-3)
    context = reflex.CreateDefaultContext()

    def set_inputs(t):
        _fixed(reflex, context, ground_reaction_force=[0.0, force_at(t)],
               measured_torque=torque_at(t))

    set_inputs(0.0)
    simulator = Simulator(reflex, context)
    simulator.Initialize()
    rows = []
    for j in range(int(round(t_end / substep)) + 1):
        t = j * substep
        simulator.AdvanceTo(t)
        set_inputs(t)
        rows.append((t, _out(reflex, context, "knee_reference_offset")[0],
                     _out(reflex, context, "pulse")[0],
                     _out(reflex, context, "detection_time")[0]))
    return np.array(rows).T


def test_reflex_time_trigger_follows_filtered_pulse():
    config = ReflexConfig(t1=0.01, t2=0.03, theta_r=0.3, filter_time_constant=0.01)
    t, offset, pulse, detection = _run_reflex(config, lambda t: 0.0, lambda t: 0.0, 0.06)
    np.testing.assert_allclose(offset, _lowpass_ode(t, 0.01, 0.03, 0.3, 0.01), rtol=1e-9,
                               atol=1e-12)
    np.testing.assert_array_equal(pulse, np.where((t >= 0.01 - 1e-12) & (t < 0.03 - 1e-12),
                                                  0.3, 0.0))
    assert np.all(detection == 0.0)


@pytest.mark.parametrize("latency", [0.0, 3e-3])
def test_reflex_contact_trigger_starts_at_detection(latency):
    t_contact = 0.0205  # between two detector samples: detected at 0.021
    config = ReflexConfig(t1=0.0, t2=0.02, theta_r=0.25, filter_time_constant=0.01,
                          trigger="contact", contact_force_threshold=20.0,
                          detection_latency=latency)

    def force(t):
        return 5.0 if t < t_contact else 150.0  # below the threshold in "flight"

    t, offset, _, detection = _run_reflex(config, force, lambda t: 0.0, 0.07)
    t0 = 0.021 + latency
    before = t < 0.021 + 1e-12  # the sample at 0.021 is processed when leaving it
    assert np.all(offset[before] == 0.0)
    assert np.all(detection[before] == -1.0)
    after = t > 0.021 + 1e-12
    np.testing.assert_allclose(detection[after], t0, rtol=0, atol=1e-15)
    expected = np.where(t >= t0, _lowpass_ode(np.maximum(t - t0, 0.0), 0.0, 0.02, 0.25, 0.01),
                        0.0)
    np.testing.assert_allclose(offset, expected, rtol=1e-9, atol=1e-12)
    assert offset[after].max() > 0.1


def test_reflex_torque_trigger_uses_absolute_torque():
    config = ReflexConfig(t1=0.002, t2=0.01, theta_r=0.2, filter_time_constant=0.0,
                          trigger="torque", torque_threshold=10.0)
    t, offset, pulse, detection = _run_reflex(config, lambda t: 500.0,
                                              lambda t: -3.0 if t < 0.0102 else -30.0, 0.03)
    # The contact force is ignored; the extension torque -30 N m (|tau| > 10) fires at 0.011.
    t0 = 0.011
    assert np.all(detection[t <= t0 + 1e-12] == -1.0)
    assert np.all(detection[t > t0 + 1e-12] == t0)
    on = (t - t0 >= 0.002 - 1e-12) & (t - t0 < 0.01 - 1e-12)
    np.testing.assert_array_equal(offset, np.where(on, 0.2, 0.0))
    np.testing.assert_array_equal(pulse, offset)
