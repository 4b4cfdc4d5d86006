"""The motor winding of the ablation (`motor.winding`: driven, shorted, open) against closed forms.

A rotor on a spring too soft to matter (K_h = 1e-6 N m/rad, D_h = 0: a free rotor) behind the
controller, the motor and the motor torque, the link locked (knee state fixed), the blocks'
parameters set by the one mapping of a scenario to them (`controller_params_vector`,
`motor_params_vector`).  The controller is asked for a large voltage (a torque error of
100 N m).  Expected values are computed here from eqs. 2 and 3:

- open (i = 0): J dw/dt = -B_m w, so w(t) = w0 exp(-B_m t / J), and i stays exactly 0;
- shorted (v = 0): L di/dt = -R i - K_w w, J dw/dt = K_t i - B_m w: the rotor decays with the
  two roots of (L s + R)(J s + B_m) + K_t K_w = 0 (the electrical and the mechanical time
  constants), its solution the matrix exponential of that system;
- driven: the voltage is the controller's (saturated at +voltage_limit).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource, MatrixGain
from scipy.linalg import expm

from drake_hopleg.scenario import (
    ConfigError,
    ControllerConfig,
    MotorConfig,
    TransmissionConfig,
    load_scenario,
)
from drake_hopleg.systems.controller import ImpedanceController
from drake_hopleg.systems.motor import DcMotor, MotorTorque
from drake_hopleg.systems.transmission import SeriesElasticTransmission
from drake_hopleg.trial.simulate import simulate_drop

STEP = 1e-5  # s: the coupling of the motor and the rotor steps is then < 1e-3 of the decay
OMEGA0 = 200.0  # rad/s, the rotor's initial speed (motor side)
FREE = TransmissionConfig(stiffness=1e-6, damping=0.0)


def _rotor(winding: str, *, current_limit: bool = False):
    """(simulator, handles) of the locked-link free rotor with `winding`."""
    motor = MotorConfig(winding=winding)
    controller = ControllerConfig(period=STEP, current_limit_enabled=current_limit)
    builder = DiagramBuilder()
    law = builder.AddNamedSystem("controller", ImpedanceController(controller, motor))
    dc = builder.AddNamedSystem("motor", DcMotor(motor, time_step=STEP))
    torque = builder.AddNamedSystem("motor_torque", MotorTorque(motor, time_step=STEP))
    rotor = builder.AddNamedSystem("rotor", SeriesElasticTransmission(FREE, time_step=STEP))
    speed = builder.AddNamedSystem("speed", MatrixGain(np.array([[0.0, 1.0]])))
    knee = builder.AddNamedSystem("knee", ConstantVectorSource([math.pi / 2, 0.0]))
    asked = builder.AddNamedSystem("measured", ConstantVectorSource([-100.0]))
    offset = builder.AddNamedSystem("offset", ConstantVectorSource([0.0]))
    connect = builder.Connect
    connect(knee.get_output_port(), law.GetInputPort("knee_state"))
    connect(asked.get_output_port(), law.GetInputPort("measured_torque"))
    connect(offset.get_output_port(), law.GetInputPort("knee_reference_offset"))
    connect(rotor.GetOutputPort("motor_state"), speed.get_input_port())
    connect(speed.get_output_port(), law.GetInputPort("motor_speed"))
    connect(law.GetOutputPort("voltage"), dc.GetInputPort("voltage"))
    connect(speed.get_output_port(), dc.GetInputPort("motor_speed"))
    connect(dc.GetOutputPort("current"), torque.GetInputPort("current"))
    connect(law.GetOutputPort("voltage"), torque.GetInputPort("voltage"))
    connect(speed.get_output_port(), torque.GetInputPort("motor_speed"))
    connect(torque.GetOutputPort("motor_torque"), rotor.GetInputPort("motor_torque"))
    connect(knee.get_output_port(), rotor.GetInputPort("knee_state"))
    diagram = builder.Build()
    simulator = Simulator(diagram)
    context = simulator.get_mutable_context()
    for block in (law, dc, torque, rotor):  # the diagram's Context starts with NaN parameters
        block.set_default_parameters(context)
    rotor.GetMyMutableContextFromRoot(context).get_mutable_discrete_state(0).SetFromVector(
        [FREE.gear_ratio * math.pi / 2, OMEGA0])
    simulator.Initialize()
    return simulator, dict(law=law, dc=dc, rotor=rotor)


def _read(simulator, h) -> tuple[float, float, float]:
    """(voltage [V], current [A], rotor speed [rad/s]) now."""
    context = simulator.get_context()
    def out(system, port):
        return system.GetOutputPort(port).Eval(system.GetMyContextFromRoot(context))
    return (out(h["law"], "voltage")[0], out(h["dc"], "current")[0],
            out(h["rotor"], "motor_state")[1])


M, T = MotorConfig(), TransmissionConfig()
KT, KW, R, L = M.torque_constant, M.back_emf_constant, M.resistance, M.inductance
J, B = T.rotor_inertia, T.rotor_damping


@pytest.mark.parametrize("current_limit", [False, True])
def test_open_winding_is_a_free_rotor_with_no_current(current_limit):
    simulator, h = _rotor("open", current_limit=current_limit)
    for t in (1e-3, 5e-3, 0.02):
        simulator.AdvanceTo(t)
        voltage, current, omega = _read(simulator, h)
        assert voltage == 0.0 and current == 0.0  # exactly: K_t = K_w = 0 and 0 V
        assert omega == pytest.approx(OMEGA0 * math.exp(-B * t / J), rel=1e-6)


@pytest.mark.parametrize("current_limit", [False, True])
def test_shorted_winding_brakes_with_the_electrical_and_mechanical_time_constants(
        current_limit):
    A = np.array([[-R / L, -KW / L], [KT / J, -B / J]])  # x = [i, omega]
    roots = np.sort(np.linalg.eigvals(A).real)
    # The two time constants: ~0.8 ms (electrical) and ~8 ms (the back-EMF brake, J R / Kt Kw).
    assert 1e-4 < -1 / roots[0] < 2e-3 and 5e-3 < -1 / roots[1] < 2e-2
    assert -1 / roots[1] == pytest.approx(J * R / (KT * KW), rel=0.15)
    simulator, h = _rotor("shorted", current_limit=current_limit)
    for t in (5e-4, 2e-3, 8e-3, 0.02):
        simulator.AdvanceTo(t)
        voltage, current, omega = _read(simulator, h)
        expected = expm(A * t) @ np.array([0.0, OMEGA0])
        assert voltage == 0.0  # whatever the torque loop asks, with or without the clamp
        assert omega == pytest.approx(expected[1], rel=2e-3, abs=1e-3 * OMEGA0)
        assert current == pytest.approx(expected[0], rel=2e-3, abs=1e-3 * KW * OMEGA0 / R)
        assert current < 0.0  # the back-EMF current opposes the motion: a brake


def test_driven_winding_applies_the_controllers_voltage():
    simulator, h = _rotor("driven")
    simulator.AdvanceTo(2e-3)
    voltage, current, _ = _read(simulator, h)
    assert voltage == ControllerConfig().voltage_limit  # 100 N m of error: saturated
    assert current > 0.0


def test_winding_is_validated_and_mapped_in_a_drop():
    with pytest.raises(ConfigError, match="motor.winding"):
        load_scenario("compliant", overrides=["motor.winding=floating"])
    config = load_scenario("compliant", overrides=["motor.winding=open",
                                                   "drop.drop_height=0.05"])
    series = simulate_drop(config).series
    assert np.all(series.current == 0.0) and np.all(series.motor_torque_reflected == 0.0)
    shorted = dataclasses.replace(config, motor=MotorConfig(winding="shorted"))
    series = simulate_drop(shorted).series
    assert np.all(series.voltage == 0.0) and np.max(np.abs(series.current)) > 1.0
