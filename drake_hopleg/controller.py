"""The knee's impedance controller (paper Fig. 2): outer PD on the angle, inner PI on the torque."""

from __future__ import annotations

import math

import numpy as np
from pydrake.common.containers import namedview
from pydrake.systems.framework import BasicVector, LeafSystem, NumericParameterIndex

from drake_hopleg.config import ControllerConfig, MotorConfig

ControllerParams = namedview(
    "ControllerParams",
    ["position_stiffness", "position_damping", "torque_kp", "torque_ki", "knee_reference",
     "voltage_limit", "current_limit", "back_emf_constant", "resistance"])

# Discrete state of the controller: what it holds between samples.
ControllerState = namedview(
    "ControllerState", ["torque_integral", "voltage", "sample_time", "torque_reference",
                        "saturated"])

_NEVER = -1.0


def controller_params_vector(controller: ControllerConfig, motor: MotorConfig) -> np.ndarray:
    """The numeric-parameter vector of `ImpedanceController` (current_limit = inf when off)."""
    c = controller
    current_limit = c.current_limit if c.current_limit_enabled else math.inf
    return np.array([c.position_stiffness, c.position_damping, c.torque_kp, c.torque_ki,
                     c.knee_reference, c.voltage_limit, current_limit,
                     motor.back_emf_constant, motor.resistance])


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
        - torque_loop

    Ports (SI, flexion positive):
        knee_state: [q_knee, dq_knee] [rad, rad/s].
        measured_torque: the torsion-bar torque tau_s [N m].
        knee_reference_offset: the reflex, added to knee_reference [rad] (> 0 = retraction).
        motor_speed: omega_m [rad/s], used only by the current limit.
        voltage: the held motor voltage [V].
        controller_state: [torque_integral (N m s), voltage (V), sample_time (s),
            torque_reference (N m), saturated (0/1)] as held since the last sample.
        torque_loop: what a sample taken now would give: [v (V), e (N m), tau_ref (N m),
            saturated (0/1), unsaturated v (V)]; the update and `voltage` share it (cached).

    Numeric parameters (`ControllerParams`): K_p [N m/rad], K_d [N m s/rad], k_p [V/(N m)],
    k_i [V/(N m s)], knee_reference [rad], voltage_limit [V], current_limit [A] (inf = off),
    back_emf_constant [V s/rad] and resistance [ohm] of the motor (for the current limit).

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
        self._knee_state = self.DeclareVectorInputPort("knee_state", 2)
        self._measured_torque = self.DeclareVectorInputPort("measured_torque", 1)
        self._reference_offset = self.DeclareVectorInputPort("knee_reference_offset", 1)
        self._motor_speed = self.DeclareVectorInputPort("motor_speed", 1)
        self.DeclarePeriodicDiscreteUpdateEvent(self._period, 0.0, self._update)
        inputs = {port.ticket() for port in (self._knee_state, self._measured_torque,
                                             self._reference_offset, self._motor_speed)}
        state_and_params = {self.discrete_state_ticket(self._state_index),
                            self.numeric_parameter_ticket(
                                NumericParameterIndex(self._params_index))}
        self._torque_loop = self.DeclareVectorOutputPort(
            "torque_loop", 5, self._calc_torque_loop,
            prerequisites_of_calc=inputs | state_and_params)
        self.DeclareVectorOutputPort(
            "voltage", 1, self._calc_voltage,
            prerequisites_of_calc=inputs | state_and_params | {self.time_ticket()})
        self.DeclareStateOutputPort("controller_state", self._state_index)

    @property
    def period(self) -> float:
        return self._period

    def params_index(self) -> int:
        """The index of the `ControllerParams` numeric parameter."""
        return self._params_index

    def _is_sample_time(self, t: float) -> bool:
        k = round(t / self._period)
        return abs(t - k * self._period) <= 1e-9 * max(1.0, t)

    def _calc_torque_loop(self, context, output):
        """[v, e, tau_ref, saturated, v_unsat] for the measurements and integral in `context`."""
        (Kp, Kd, kp, ki, knee_reference, voltage_limit, current_limit, back_emf_constant,
         resistance) = context.get_numeric_parameter(self._params_index).value()
        integral = context.get_discrete_state(self._state_index).GetAtIndex(0)
        q, qdot = self._knee_state.Eval(context)
        theta_ref = knee_reference + self._reference_offset.Eval(context)[0]
        tau_ref = Kp * (theta_ref - q) - Kd * qdot
        error = tau_ref - self._measured_torque.Eval(context)[0]
        v_unsat = kp * error + ki * integral
        hi, lo = voltage_limit, -voltage_limit
        if current_limit != math.inf:
            back_emf = back_emf_constant * self._motor_speed.Eval(context)[0]
            hi = min(hi, back_emf + resistance * current_limit)
            lo = min(max(lo, back_emf - resistance * current_limit), hi)
        v = min(max(v_unsat, lo), hi)
        output.SetFromVector([v, error, tau_ref, 1.0 if v != v_unsat else 0.0, v_unsat])

    def _update(self, context, discrete_state):
        v, error, tau_ref, saturated, v_unsat = self._torque_loop.Eval(context)
        integral = context.get_discrete_state(self._state_index).GetAtIndex(0)
        winding_up = saturated and (v_unsat - v) * error > 0.0
        if not winding_up:
            integral += error * self._period
        discrete_state.get_mutable_vector(self._state_index).SetFromVector(
            [integral, v, context.get_time(), tau_ref, saturated])

    def _calc_voltage(self, context, output):
        t = context.get_time()
        state = context.get_discrete_state(self._state_index)
        if state.GetAtIndex(2) != t and self._is_sample_time(t):
            # The sample at t has not been taken yet (we are before its update): compute it.
            output.SetAtIndex(0, self._torque_loop.Eval(context)[0])
        else:
            output.SetAtIndex(0, state.GetAtIndex(1))
