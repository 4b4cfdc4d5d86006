"""The brushless DC motor M1 as a current source driven by voltage (paper eq. 3)."""

from __future__ import annotations

import math

import numpy as np
from pydrake.common.containers import namedview
from pydrake.symbolic import Variable, exp
from pydrake.systems.framework import BasicVector, Diagram, DiagramBuilder, LeafSystem
from pydrake.systems.primitives import ConstantVectorSource, Multiplexer, SymbolicVectorSystem

from drake_hopleg.scenario import MotorConfig

MotorParams = namedview(
    "MotorParams", ["torque_constant", "back_emf_constant", "resistance", "inductance"])


def motor_params_vector(motor: MotorConfig) -> np.ndarray:
    """The numeric-parameter vector of `DcMotor` for a `MotorConfig`.  An open winding
    (motor.winding = "open") has K_t = K_w = 0: with the 0 V of `controller_params_vector` the
    current stays exactly 0 and the motor exerts no torque."""
    coupled = 0.0 if motor.winding == "open" else 1.0
    return np.array([coupled * motor.torque_constant, coupled * motor.back_emf_constant,
                     motor.resistance, motor.inductance])


class DcMotor(LeafSystem):
    """Armature current of a voltage-driven DC motor, discretized exactly.

    L di/dt + R i = v - K_w * omega_m          (eq. 3)
    tau_motor = K_t * i

    The state (current) is advanced every `time_step` with the exact zero-order-hold solution
    of eq. 3 for the voltage and the rotor speed held over the step,

        i[n+1] = a i[n] + (1 - a) (v - K_w omega_m) / R,     a = exp(-R h / L),

    so the 0.74 ms electrical time constant is resolved exactly at any step (explicit schemes
    are unstable at 1 ms): one Python update per step and no Python output.  The torque handed
    to the rotor for the coming step is K_t times the *mean* current over it (exact for the same
    held inputs; `mean_current`),

        i_mean = i_ss + (i[n] - i_ss) (1 - a) L / (R h),     i_ss = (v - K_w omega_m) / R,

    i.e. the exact motor impulse of the step: the current settles within one 1 ms step, so
    handing over i[n] instead would lag the torque by about half a step.  It is algebra of the
    current, the two inputs and the parameters: `MotorTorque` computes it in C++.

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

    Numeric parameters (`MotorParams`): torque_constant K_t [N m/A], back_emf_constant K_w
    [V s/rad], resistance R [ohm], inductance L [H].

    Args:
        motor: the default parameters.
        time_step: the update period h [s] (the plant step).
    """

    def __init__(self, motor: MotorConfig, *, time_step: float):
        super().__init__()
        self._time_step = time_step
        self._cache: dict[tuple, tuple] = {}  # coefficients per parameter values (pure function)
        self._params_index = self.DeclareNumericParameter(
            BasicVector(motor_params_vector(motor)))
        self._current_state = self.DeclareDiscreteState(1)
        self._voltage = self.DeclareVectorInputPort("voltage", 1)
        self._motor_speed = self.DeclareVectorInputPort("motor_speed", 1)
        self.DeclarePeriodicDiscreteUpdateEvent(time_step, 0.0, self._update)
        self.DeclareStateOutputPort("current", self._current_state)

    @property
    def time_step(self) -> float:
        return self._time_step

    def params_index(self) -> int:
        """The index of the `MotorParams` numeric parameter."""
        return self._params_index

    def _coefficients(self, context) -> tuple[float, float, float]:
        """(K_w, a, (1 - a) / R) with a = exp(-R h / L), computed once per parameter values."""
        key = tuple(context.get_numeric_parameter(self._params_index).value().tolist())
        cached = self._cache.get(key)
        if cached is None:
            _, Kw, R, L = key
            a = math.exp(-R * self._time_step / L)
            cached = (Kw, a, (1.0 - a) / R)
            self._cache[key] = cached
        return cached

    def _update(self, context, discrete_state):
        Kw, a, b = self._coefficients(context)
        current = discrete_state.get_mutable_value(self._current_state)  # holds i[n] on entry
        drive = self._voltage.Eval(context).item() - Kw * self._motor_speed.Eval(context).item()
        current[0] = a * current[0] + b * drive


def mean_current(current, voltage, motor_speed, back_emf_constant, resistance, inductance,
                 time_step: float, *, exp=math.exp):
    """i_mean [A], the mean current over a step of `time_step` [s] from `current` [A] with the
    voltage [V] and the rotor speed [rad/s] held (see `DcMotor`).  Works on floats, numpy
    arrays (exp=np.exp) and symbolic expressions (exp=pydrake.symbolic.exp)."""
    i_ss = (voltage - back_emf_constant * motor_speed) / resistance
    a = exp(-resistance * time_step / inductance)
    c = (1.0 - a) * inductance / (resistance * time_step)
    return i_ss + (current - i_ss) * c


class MotorTorque(Diagram):
    """The torque the motor hands to the rotor over the coming step, K_t i_mean (`DcMotor`).

    A small Diagram of C++ systems (the inputs and the motor's parameters multiplexed into a
    `SymbolicVectorSystem` of `mean_current`), so a drop evaluates it every step without a
    Python call.  K_t, K_w, R, L are the value of its "parameters" source (a numeric parameter
    of its Context, `set_parameters`), the same numbers as the motor's.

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
        builder = DiagramBuilder()
        inputs = builder.AddNamedSystem("inputs", Multiplexer([1, 1, 1, len(p)]))
        parameters = builder.AddNamedSystem("parameters",
                                            ConstantVectorSource(motor_params_vector(motor)))
        law = builder.AddNamedSystem("law", SymbolicVectorSystem(
            input=x + p, output=[Kt * mean_current(*x, Kw, R, L, time_step, exp=exp)]))
        builder.Connect(parameters.get_output_port(), inputs.get_input_port(3))
        builder.Connect(inputs.get_output_port(), law.get_input_port())
        for index, name in enumerate(("current", "voltage", "motor_speed")):
            builder.ExportInput(inputs.get_input_port(index), name)
        builder.ExportOutput(law.get_output_port(), "motor_torque")
        builder.BuildInto(self)
        self._parameters = parameters

    def set_parameters(self, root_context, motor: MotorConfig) -> None:
        """Sets K_t, K_w, R, L of `motor` in the root Context of the diagram holding this (or
        in this system's own Context)."""
        self._parameters.get_mutable_source_value(
            self._parameters.GetMyMutableContextFromRoot(root_context)).SetFromVector(
            motor_params_vector(motor))
