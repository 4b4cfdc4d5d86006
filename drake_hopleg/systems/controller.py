"""The knee's impedance controller (paper Fig. 2): outer PD on the angle, inner PI on the torque."""

from __future__ import annotations

import math

import numpy as np
from pydrake.common.containers import namedview
from pydrake.symbolic import (
    Variable,
    floor,
    if_then_else,
    logical_and,
    logical_or,
    max,
    min,
)
from pydrake.systems.primitives import SymbolicVectorSystem

from drake_hopleg.scenario import ControllerConfig, MotorConfig
from drake_hopleg.systems.symbolic_block import SymbolicBlock

ControllerParams = namedview(
    "ControllerParams",
    ["position_stiffness", "position_damping", "torque_kp", "torque_ki", "knee_reference",
     "voltage_limit", "current_limit", "back_emf_constant", "resistance", "sensor_delay_samples",
     "actuation_delay_samples"])


# What the controller holds between samples (its `controller_state`; sample_time = -1 before the
# first sample).
ControllerState = namedview(
    "ControllerState", ["torque_integral", "voltage", "sample_time", "torque_reference",
                        "saturated"])


_NEVER = -1.0


def controller_params_vector(controller: ControllerConfig, motor: MotorConfig) -> np.ndarray:
    """The numeric-parameter vector of `ImpedanceController` (current_limit = inf when off).

    A shorted or open winding (motor.winding != "driven") gets 0 V whatever the law asks:
    voltage_limit = 0 and no current clamp (the clamp's band around the back-EMF would let a
    voltage through)."""
    c = controller
    current_limit = c.current_limit if c.current_limit_enabled else math.inf
    voltage_limit = c.voltage_limit
    if motor.winding != "driven":
        voltage_limit, current_limit = 0.0, math.inf
    return np.array([c.position_stiffness, c.position_damping, c.torque_kp, c.torque_ki,
                     c.knee_reference, voltage_limit, current_limit,
                     motor.back_emf_constant, motor.resistance,
                     delay_samples(c.sensor_delay, c.period),
                     delay_samples(c.actuation_delay, c.period)])


def delay_samples(delay: float, period: float) -> int:
    """A delay [s] as a whole number of control periods."""
    return int(round(delay / period))


# One buffered measurement (of the sensor delay): q, dq, tau_s, omega_m.
_MEASUREMENT = ("q", "dq", "tau_s", "omega_m")


def _select(values, index):
    """values[index] for a symbolic whole-number `index` in [0, len(values)) (the last one for
    any other)."""
    chosen = values[-1]
    for j in range(len(values) - 2, -1, -1):
        chosen = if_then_else(index == j, values[j], chosen)
    return chosen


class ImpedanceController(SymbolicBlock):
    """Sampled impedance control of the knee, voltage out (Fig. 2).

    At every sample t_k = k T (T = 1 ms):
        theta_ref = knee_reference + reflex offset
        tau_ref   = K_p (theta_ref - q) - K_d dq                     outer PD [N m]
        e         = tau_ref - tau_s                                 torque error [N m]
        v         = sat(k_p e + k_i I)                              inner PI [V]
        I        += e T   unless v is saturated and e pushes further (conditional integration)
    and v is held on [t_k, t_k + T) (zero-order hold).  There is no other delay: v_k uses the
    measurements at t_k.  sat() clamps to +/- voltage_limit and, when a current limit is set, to
    [K_w omega_m - R i_max, K_w omega_m + R i_max] (the steady-state current stays within i_max).
    With a sensor delay of n_s samples the law reads the measurements (q, dq, tau_s, omega_m)
    of t_{k - n_s} (the oldest there is before n_s samples were taken; the reflex offset is the
    controller's own signal and is never delayed); with an actuation delay of n_a samples the
    applied voltage is v_{k - n_a} (0 V before there was one).

    A `SymbolicBlock`: the sample is the periodic discrete update of a `SymbolicVectorSystem`.
    The `voltage` output is the voltage applied since the last sample, except *at* a sample
    instant before its update, where it is the voltage of that sample computed from the inputs
    (direct feedthrough): the motor's step from t_k, an update of the same instant that sees the
    state before it, then drives the motor with v_k, not v_{k-1}.  `controller_state` is the
    state held since the last sample.

    .. pydrake_system::

        name: ImpedanceController
        input_ports:
        - knee_state
        - measured_torque
        - knee_reference_offset
        - motor_speed
        output_ports:
        - voltage
        - controller_state

    Ports (SI, flexion positive):
        knee_state: [q_knee, dq_knee] [rad, rad/s].
        measured_torque: the torsion-bar torque tau_s [N m].
        knee_reference_offset: the reflex, added to knee_reference [rad] (> 0 = retraction).
        motor_speed: omega_m [rad/s], used only by the current limit.
        voltage: the motor voltage applied on [t_k, t_k + T) (that of actuation_delay samples
            earlier with a delay) [V].
        controller_state: [torque_integral (N m s), voltage (V), sample_time (s),
            torque_reference (N m), saturated (0/1)] as held since the last sample (the state).

    Numeric parameters (`ControllerParams`, `controller_params_vector`): K_p [N m/rad], K_d
    [N m s/rad], k_p [V/(N m)], k_i [V/(N m s)], knee_reference [rad], voltage_limit [V],
    current_limit [A] (inf = off), back_emf_constant [V s/rad] and resistance [ohm] of the motor
    (for the current limit), sensor_delay_samples and actuation_delay_samples [periods].

    Args:
        controller: default gains and limits; its `period` and `max_delay` are structural.
        motor: the motor constants used by the current limit.
    """

    def __init__(self, controller: ControllerConfig, motor: MotorConfig):
        super().__init__()
        T = self._period = controller.period
        B = delay_samples(controller.max_delay, T)  # the longest delay [samples]
        t = Variable("t")
        live = [Variable(name) for name in _MEASUREMENT]  # q, dq, tau_s, omega_m
        offset = Variable("knee_reference_offset")
        p = ControllerParams(np.array([Variable(name) for name in ControllerParams._fields]))
        held = ControllerState(np.array([Variable(name) for name in ControllerState._fields]))
        applied = Variable("applied_voltage")
        sampled = Variable("sampled")  # 0 before the first sample, then 1
        state = [*held[:], applied, sampled]
        measured = live
        if B > 0:
            # The measurements of the last B samples (newest first), how many of them were
            # taken, and the voltages of the last B + 1 samples (newest first; 0 V = none yet).
            buffer = [[Variable(f"{name}_{j + 1}") for name in _MEASUREMENT] for j in range(B)]
            count = Variable("samples_taken")
            voltages = [Variable(f"voltage_{j}") for j in range(B + 1)]
            state += [count, *(x for row in buffer for x in row), *voltages]
            oldest = min(min(p.sensor_delay_samples, B), count) - 1
            undelayed = logical_or(p.sensor_delay_samples == 0, count == 0)
            measured = [if_then_else(undelayed, live[f], _select([row[f] for row in buffer],
                                                                 oldest))
                        for f in range(len(_MEASUREMENT))]
        q, dq, tau_s, omega_m = measured
        tau_ref = p.position_stiffness * (p.knee_reference + offset - q) - p.position_damping * dq
        error = tau_ref - tau_s
        v_unsat = p.torque_kp * error + p.torque_ki * held.torque_integral
        # sat(): with current_limit = inf the current bounds are +/- inf.
        back_emf = p.back_emf_constant * omega_m
        hi = min(p.voltage_limit, back_emf + p.resistance * p.current_limit)
        lo = min(max(-p.voltage_limit, back_emf - p.resistance * p.current_limit), hi)
        v = min(max(v_unsat, lo), hi)
        saturated = v != v_unsat
        frozen = logical_and(saturated, (v_unsat - v) * error > 0.0)
        integral = if_then_else(frozen, held.torque_integral, held.torque_integral + error * T)
        sample = [integral, v, t, tau_ref, if_then_else(saturated, 1.0, 0.0)]
        if B > 0:
            new_voltages = [v, *voltages[:-1]]
            new_applied = _select(new_voltages, p.actuation_delay_samples)
            dynamics = [*sample, new_applied, 1.0, min(count + 1.0, float(B)), *live,
                        *(x for row in buffer[:-1] for x in row), *new_voltages]
        else:
            new_applied = v
            dynamics = [*sample, new_applied, 1.0]
        # At a sample instant, before its update: the voltage of this sample (see above).
        at_sample = logical_and(logical_or(sampled == 0.0, t - held.sample_time > 0.5 * T),
                                abs(t / T - floor(t / T + 0.5)) < 1e-6)
        reported = list(held[:])
        reported[ControllerState._fields.index("sample_time")] = if_then_else(
            sampled == 0.0, _NEVER, held.sample_time)
        output = [if_then_else(at_sample, new_applied, applied), *reported]
        law = SymbolicVectorSystem(time=t, state=state, input=[live[0], live[1], live[2], offset,
                                                               live[3]],
                                   parameter=list(p[:]), dynamics=dynamics, output=output,
                                   time_period=T)
        self._build(law, [("knee_state", 2), ("measured_torque", 1),
                          ("knee_reference_offset", 1), ("motor_speed", 1)],
                    [("voltage", 1), ("controller_state", len(ControllerState._fields))],
                    default_parameters=controller_params_vector(controller, motor))

    @property
    def period(self) -> float:
        return self._period
