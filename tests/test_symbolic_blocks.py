"""The paper's blocks as symbolic systems: what their C++ form adds to tests/test_systems.py.

The controller's sample ordering (the motor's step from a sample sees that sample's voltage),
no Python system in the drop diagram, and trials on threads equal to trials in turn.
"""

from __future__ import annotations

import threading

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.primitives import SymbolicVectorSystem

from drake_hopleg.diagram import make_drop_diagram
from drake_hopleg.scenario import ControllerConfig, MotorConfig, load_scenario
from drake_hopleg.systems.controller import ImpedanceController
from drake_hopleg.trial.simulate import DropSimulator


def test_controller_voltage_at_a_sample_is_that_samples_voltage():
    # K_p (q_ref - q) with q_ref = pi/2, q = pi/2 - 0.01, tau_s = 0: v = k_p K_p 0.01 = 10 V.
    controller = ImpedanceController(ControllerConfig(torque_ki=0.0), MotorConfig())
    context = controller.CreateDefaultContext()
    for name, value in (("knee_state", [np.pi / 2 - 0.01, 0.0]), ("measured_torque", [0.0]),
                        ("knee_reference_offset", [0.0]), ("motor_speed", [0.0])):
        controller.GetInputPort(name).FixValue(context, value)
    voltage = controller.GetOutputPort("voltage")
    # Before the first sample's update (t = 0): the output is already that sample's voltage,
    # while the held state still says "no sample yet".
    assert voltage.Eval(context)[0] == pytest.approx(10.0, rel=1e-12)
    assert controller.GetOutputPort("controller_state").Eval(context)[2] == -1.0
    simulator = Simulator(controller, context)
    simulator.AdvanceTo(0.4e-3)  # the sample at 0 is taken and held
    assert voltage.Eval(context)[0] == pytest.approx(10.0, rel=1e-12)
    controller.GetInputPort("knee_state").FixValue(context, [np.pi / 2 - 0.02, 0.0])
    assert voltage.Eval(context)[0] == pytest.approx(10.0, rel=1e-12)  # held between samples
    simulator.AdvanceTo(1e-3)  # at the next sample, before its update: the new voltage
    assert voltage.Eval(context)[0] == pytest.approx(20.0, rel=1e-12)
    assert controller.GetOutputPort("controller_state").Eval(context)[1] == pytest.approx(10.0)


def test_drop_diagram_has_no_python_system():
    diagram, _ = make_drop_diagram(load_scenario("rigid"))
    python_systems = []

    def visit(system):
        for child in getattr(system, "GetSystems", lambda: [])():
            visit(child)
        if not hasattr(system, "GetSystems") and type(system).__module__.startswith(
                ("drake_hopleg", "__main__")):
            python_systems.append(system.get_name())

    visit(diagram)
    assert python_systems == []
    laws = [s for block in diagram.GetSystems() if hasattr(block, "GetSystems")
            for s in block.GetSystems() if isinstance(s, SymbolicVectorSystem)]
    assert len(laws) >= 7  # the four blocks, the two torque laws, the ground sensor


def test_trials_on_threads_equal_trials_in_turn():
    config = load_scenario("rigid", overrides=["simulation.fidelity=fast"])
    reflexes = [(0.19, 0.34, 0.3), (0.15, 0.3, 0.2)]
    alone = DropSimulator(config)
    expected = []
    for reflex in reflexes:
        config.reflex.t1, config.reflex.t2, config.reflex.theta_r = reflex
        expected.append(alone.run(config).metrics.peak_link_torque)
    results: dict[int, float] = {}

    def run(index, reflex):
        own = load_scenario("rigid", overrides=["simulation.fidelity=fast"])
        own.reflex.t1, own.reflex.t2, own.reflex.theta_r = reflex
        results[index] = DropSimulator(own).run(own).metrics.peak_link_torque

    threads = [threading.Thread(target=run, args=(i, r)) for i, r in enumerate(reflexes)]
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join()
    assert [results[i] for i in range(len(reflexes))] == expected


@pytest.mark.parametrize("time_step", [2.5e-4, 1e-3])
def test_linearized_motor_is_the_zoh_of_eq_3(time_step):
    # The symbolic block converts to AutoDiff: Drake's Linearize of the motor's step equals the
    # block-matrix-exponential ZOH of the continuous eq. 3 (x = i, u = [v, omega_m]).
    from pydrake.systems.framework import InputPortIndex, OutputPortIndex
    from pydrake.systems.primitives import Linearize

    from drake_hopleg.systems.discretize import zoh_discretize
    from drake_hopleg.systems.motor import DcMotor

    motor = MotorConfig()
    system = DcMotor(motor, time_step=time_step)
    context = system.CreateDefaultContext()
    for name in ("voltage", "motor_speed"):
        system.GetInputPort(name).FixValue(context, [0.0])
    R, L, Kw = motor.resistance, motor.inductance, motor.back_emf_constant
    Ad, Bd = zoh_discretize(np.array([[-R / L]]), np.array([[1.0 / L, -Kw / L]]), time_step)
    for column in (0, 1):
        linear = Linearize(system, context, input_port_index=InputPortIndex(column),
                           output_port_index=OutputPortIndex(0))
        assert linear.time_period() == time_step
        np.testing.assert_allclose(linear.A(), Ad, rtol=1e-12)
        np.testing.assert_allclose(linear.B(), Bd[:, [column]], rtol=1e-12)
        np.testing.assert_allclose(linear.C(), [[1.0]])


def test_bench_equality_of_a_tree_with_itself_is_exact(capsys):
    # The A/B machinery of `hopleg bench --baseline DIR --equal N` (children importing the
    # package from a given tree): this tree against itself differs in nothing.
    from pathlib import Path

    import drake_hopleg
    from drake_hopleg.cli.bench import compare_equality

    root = Path(drake_hopleg.__file__).resolve().parents[1]
    assert compare_equality(root, ["fast"], 0) == 0.0
    assert "largest series difference: 0 (relative)" in capsys.readouterr().out
