"""The brushless DC motor M1 as a current source driven by voltage (paper eq. 3)."""

from __future__ import annotations

import math

import numpy as np
from pydrake.common.containers import namedview
from pydrake.symbolic import Variable, exp
from pydrake.systems.primitives import SymbolicVectorSystem

from drake_hopleg.scenario import MotorConfig
from drake_hopleg.systems.symbolic_block import SymbolicBlock

MotorParams = namedview(
    "MotorParams", ["torque_constant", "back_emf_constant", "resistance", "inductance"])


def motor_params_vector(motor: MotorConfig) -> np.ndarray:
    """The numeric-parameter vector of `DcMotor` for a `MotorConfig`.  An open winding
    (motor.winding = "open") has K_t = K_w = 0: with the 0 V of `controller_params_vector` the
    current stays exactly 0 and the motor exerts no torque."""
    coupled = 0.0 if motor.winding == "open" else 1.0
    return np.array([coupled * motor.torque_constant, coupled * motor.back_emf_constant,
                     motor.resistance, motor.inductance])


def current_step(current, voltage, motor_speed, back_emf_constant, resistance, inductance,
                 time_step: float, *, exp=math.exp):
    """i[n+1] [A]: the exact solution of eq. 3 over a step of `time_step` [s] from `current`
    [A] with the voltage [V] and the rotor speed [rad/s] held (see `DcMotor`).  Works on floats
    and symbolic expressions (exp=pydrake.symbolic.exp)."""
    a = exp(-resistance * time_step / inductance)
    return a * current + (1.0 - a) / resistance * (voltage - back_emf_constant * motor_speed)


class DcMotor(SymbolicBlock):
    """Armature current of a voltage-driven DC motor, discretized exactly.

    L di/dt + R i = v - K_w * omega_m          (eq. 3)
    tau_motor = K_t * i

    The state (current) is advanced every `time_step` with the exact zero-order-hold solution
    of eq. 3 for the voltage and the rotor speed held over the step (`current_step`),

        i[n+1] = a i[n] + (1 - a) (v - K_w omega_m) / R,     a = exp(-R h / L),

    so the 0.74 ms electrical time constant is resolved exactly at any step (explicit schemes
    are unstable at 1 ms).  The torque handed to the rotor for the coming step is K_t times the
    *mean* current over it (exact for the same held inputs; `mean_current`),

        i_mean = i_ss + (i[n] - i_ss) (1 - a) L / (R h),     i_ss = (v - K_w omega_m) / R,

    i.e. the exact motor impulse of the step: the current settles within one 1 ms step, so
    handing over i[n] instead would lag the torque by about half a step.  It is algebra of the
    current, the two inputs and the parameters: `MotorTorque` computes it.

    A `SymbolicBlock`: the step is a `SymbolicVectorSystem` (a periodic discrete update of
    period h, evaluated in C++) with the parameters below as its numeric parameter.

    .. pydrake_system::

        name: DcMotor
        input_ports:
        - voltage
        - motor_speed
        output_ports:
        - current

    Ports (SI, positive = driving the knee towards flexion):
        voltage: terminal voltage v [V].
        motor_speed: rotor speed omega_m = dtheta_m/dt on the motor side [rad/s].
        current: armature current i [A] (the state).

    Numeric parameters (`MotorParams`, `motor_params_vector`): torque_constant K_t [N m/A],
    back_emf_constant K_w [V s/rad], resistance R [ohm], inductance L [H].

    Args:
        motor: the default parameters.
        time_step: the update period h [s] (the plant step).
    """

    def __init__(self, motor: MotorConfig, *, time_step: float):
        super().__init__()
        self._time_step = time_step
        current = Variable("current")
        u = [Variable(name) for name in ("voltage", "motor_speed")]
        p = [Variable(name) for name in MotorParams._fields]
        _, Kw, R, L = p
        law = SymbolicVectorSystem(
            state=[current], input=u, parameter=p,
            dynamics=[current_step(current, *u, Kw, R, L, time_step, exp=exp)],
            output=[current], time_period=time_step)
        self._build(law, [("voltage", 1), ("motor_speed", 1)], [("current", 1)],
                    default_parameters=motor_params_vector(motor))

    @property
    def time_step(self) -> float:
        return self._time_step


def mean_current(current, voltage, motor_speed, back_emf_constant, resistance, inductance,
                 time_step: float, *, exp=math.exp):
    """i_mean [A], the mean current over a step of `time_step` [s] from `current` [A] with the
    voltage [V] and the rotor speed [rad/s] held (see `DcMotor`).  Works on floats, numpy
    arrays (exp=np.exp) and symbolic expressions (exp=pydrake.symbolic.exp)."""
    i_ss = (voltage - back_emf_constant * motor_speed) / resistance
    a = exp(-resistance * time_step / inductance)
    c = (1.0 - a) * inductance / (resistance * time_step)
    return i_ss + (current - i_ss) * c


class MotorTorque(SymbolicBlock):
    """The torque the motor hands to the rotor over the coming step, K_t i_mean (`DcMotor`).

    A `SymbolicBlock` of `mean_current` (C++, no Python call per step) whose parameters are the
    motor's (`MotorParams`, the same numbers as `DcMotor`'s; `set_parameters`).

    .. pydrake_system::

        name: MotorTorque
        input_ports:
        - current
        - voltage
        - motor_speed
        output_ports:
        - motor_torque

    Ports (SI):
        current: i [A] (the motor's state).
        voltage: v [V], held over the step.
        motor_speed: omega_m [rad/s], held over the step.
        motor_torque: K_t i_mean on the motor side [N m] (direct feedthrough).

    Args:
        motor: the default parameters.
        time_step: the step h [s] (structural: the motor's update period).
    """

    def __init__(self, motor: MotorConfig, *, time_step: float):
        super().__init__()
        x = [Variable(name) for name in ("current", "voltage", "motor_speed")]
        p = [Variable(name) for name in MotorParams._fields]
        Kt, Kw, R, L = p
        law = SymbolicVectorSystem(
            input=x, parameter=p, output=[Kt * mean_current(*x, Kw, R, L, time_step, exp=exp)])
        self._build(law, [(name, 1) for name in ("current", "voltage", "motor_speed")],
                    [("motor_torque", 1)], default_parameters=motor_params_vector(motor))

    def set_parameters(self, root_context, motor: MotorConfig) -> None:
        """Sets K_t, K_w, R, L of `motor` in the root Context of the diagram holding this (or
        in this system's own Context)."""
        self.set_parameter_vector(root_context, motor_params_vector(motor))
