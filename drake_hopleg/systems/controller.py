"""The knee's impedance controller (paper Fig. 2): outer PD on the angle, inner PI on the torque."""

from __future__ import annotations

import math

import numpy as np
from pydrake.common.containers import namedview
from pydrake.systems.framework import BasicVector, LeafSystem

from drake_hopleg.scenario import ControllerConfig, MotorConfig

ControllerParams = namedview(
    "ControllerParams",
    ["position_stiffness", "position_damping", "torque_kp", "torque_ki", "knee_reference",
     "voltage_limit", "current_limit", "back_emf_constant", "resistance", "sensor_delay_samples",
     "actuation_delay_samples"])


# Discrete state of the controller: what it holds between samples.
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


# One buffered sample: q, dq, tau_s, reflex offset (kept for the record; the controller uses
# the live reference), omega_m.
_MEASUREMENT_SIZE = 5


class ImpedanceController(LeafSystem):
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

    The sample is one periodic *unrestricted* update: Drake applies unrestricted updates before
    the discrete updates of the same instant, so the motor's step from t_k already sees v_k
    through the `voltage` state port.  No output of this system calls back into Python.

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
        voltage: the motor voltage held since the last sample (that of actuation_delay samples
            earlier with a delay) [V] (the state).
        controller_state: [torque_integral (N m s), voltage (V), sample_time (s),
            torque_reference (N m), saturated (0/1)] as held since the last sample (the state).

    Numeric parameters (`ControllerParams`): K_p [N m/rad], K_d [N m s/rad], k_p [V/(N m)],
    k_i [V/(N m s)], knee_reference [rad], voltage_limit [V], current_limit [A] (inf = off),
    back_emf_constant [V s/rad] and resistance [ohm] of the motor (for the current limit),
    sensor_delay_samples and actuation_delay_samples [periods].

    Args:
        controller: default gains and limits; its `period` is structural.
        motor: the motor constants used by the current limit.
    """

    def __init__(self, controller: ControllerConfig, motor: MotorConfig):
        super().__init__()
        self._period = controller.period
        self._params_index = self.DeclareNumericParameter(
            BasicVector(controller_params_vector(controller, motor)))
        initial = np.zeros(len(ControllerState._fields))
        initial[ControllerState._fields.index("sample_time")] = _NEVER
        self._state_index = self.DeclareDiscreteState(initial)
        self._voltage_index = self.DeclareDiscreteState(1)
        self._buffer_size = delay_samples(controller.max_delay, self._period)
        self._buffer_index = None
        if self._buffer_size > 0:
            # The last n measurements (newest first), then the voltages of this sample and the
            # n before it (newest first, n + 1 of them: a delay of n samples reads the last one);
            # NaN = none yet.
            self._buffer_index = self.DeclareDiscreteState(
                np.full(self._buffer_size * _MEASUREMENT_SIZE + self._buffer_size + 1, np.nan))
        self._knee_state = self.DeclareVectorInputPort("knee_state", 2)
        self._measured_torque = self.DeclareVectorInputPort("measured_torque", 1)
        self._reference_offset = self.DeclareVectorInputPort("knee_reference_offset", 1)
        self._motor_speed = self.DeclareVectorInputPort("motor_speed", 1)
        self.DeclarePeriodicUnrestrictedUpdateEvent(self._period, 0.0, self._sample)
        self.DeclareStateOutputPort("voltage", self._voltage_index)
        self.DeclareStateOutputPort("controller_state", self._state_index)

    @property
    def period(self) -> float:
        return self._period

    def params_index(self) -> int:
        """The index of the `ControllerParams` numeric parameter."""
        return self._params_index

    def _measurement(self, context) -> tuple[float, float, float, float, float]:
        """(q, dq, tau_s, reflex offset, omega_m) at this instant."""
        q, qdot = self._knee_state.Eval(context)
        return (q, qdot, self._measured_torque.Eval(context)[0],
                self._reference_offset.Eval(context)[0], self._motor_speed.Eval(context)[0])

    def _delayed_measurement(self, context, n_s: int):
        buffer = context.get_discrete_state(self._buffer_index).value()
        k = min(n_s, self._buffer_size) - 1
        old = buffer[k * _MEASUREMENT_SIZE:(k + 1) * _MEASUREMENT_SIZE]
        if np.isnan(old[0]):  # not that many samples yet: the oldest one there is
            valid = np.flatnonzero(~np.isnan(buffer[:self._buffer_size * _MEASUREMENT_SIZE:
                                                    _MEASUREMENT_SIZE]))
            if valid.size == 0:
                return self._measurement(context)
            j = valid[-1]
            old = buffer[j * _MEASUREMENT_SIZE:(j + 1) * _MEASUREMENT_SIZE]
        return tuple(old)

    def _sample(self, context, state):
        """The sample at t_k: the PD + PI law, the integral, the held and the applied voltage."""
        (Kp, Kd, kp, ki, knee_reference, voltage_limit, current_limit, back_emf_constant,
         resistance, n_s, n_a) = context.get_numeric_parameter(self._params_index).value().tolist()
        discrete = state.get_mutable_discrete_state()
        held = discrete.get_mutable_value(self._state_index)  # the state before the sample
        integral = held[0]
        if n_s > 0 and self._buffer_index is not None:
            q, qdot, tau_s, _, omega_m = self._delayed_measurement(context, int(n_s))
        else:  # the common case, without the buffer (and omega_m only when it is needed)
            q, qdot = self._knee_state.Eval(context).tolist()
            tau_s = self._measured_torque.Eval(context).item()
            omega_m = None
        # The reference (reflex) is computed in the controller itself: never delayed by sensing.
        theta_ref = knee_reference + self._reference_offset.Eval(context).item()
        tau_ref = Kp * (theta_ref - q) - Kd * qdot
        error = tau_ref - tau_s
        v_unsat = kp * error + ki * integral
        hi, lo = voltage_limit, -voltage_limit
        if current_limit != math.inf:
            if omega_m is None:
                omega_m = self._motor_speed.Eval(context).item()
            back_emf = back_emf_constant * omega_m
            hi = min(hi, back_emf + resistance * current_limit)
            lo = min(max(lo, back_emf - resistance * current_limit), hi)
        v = min(max(v_unsat, lo), hi)
        saturated = v != v_unsat
        if not (saturated and (v_unsat - v) * error > 0.0):  # conditional integration
            integral += error * self._period
        held[:] = (integral, v, context.get_time(), tau_ref, 1.0 if saturated else 0.0)
        applied = v
        if self._buffer_index is not None:
            n, m = self._buffer_size, _MEASUREMENT_SIZE
            buffer = discrete.get_mutable_value(self._buffer_index)
            old = buffer.copy()
            buffer[m:n * m] = old[:(n - 1) * m]
            buffer[:m] = self._measurement(context)
            buffer[n * m + 1:] = old[n * m:-1]
            buffer[n * m] = v
            if n_a > 0:  # the voltage computed n_a <= n samples ago (0 V before there was one)
                applied = buffer[n * m + int(n_a)]
                applied = 0.0 if math.isnan(applied) else applied
        discrete.get_mutable_value(self._voltage_index)[0] = applied
