"""The one builder of the drop diagram.

    ReflexGenerator --knee_reference_offset--> ImpedanceController --voltage--> DcMotor
    (GroundReactionSensor and the torque sensor feed the ReflexGenerator's impact detector)
    DcMotor --current--> MotorTorque --motor_torque--> SeriesElasticTransmission
    SeriesElasticTransmission --motor_state--> TransmissionTorques --link_torque--> MultibodyPlant
    MultibodyPlant --state--> knee_state_selector --knee_state--> controller, transmission,
    transmission_torques;  TransmissionTorques --deflection_torque--> controller, reflex;
    TransmissionTorques --motor_speed--> motor (back-EMF), motor_torque and controller (current
    limit)
    MultibodyPlant --generalized_contact_forces, hip angle--> GroundReactionSensor
    everything that a drop reports --> "drop_recorder" (a sub-diagram with one named input per
    channel, multiplexed into one VectorLogSink "drop_logger") at the log period.

No Python runs while the diagram steps: the four blocks are `SymbolicBlock`s (each block's
equations as one `SymbolicVectorSystem`, evaluated in C++, in a named Diagram with the block's
ports), and every other system is Drake's (`MotorTorque`, `TransmissionTorques`,
`GroundReactionSensor`, the two selectors, the recorder).  Every update of an instant sees the
state before that instant's updates; the controller's `voltage` is the new sample's voltage at a
sample instant (direct feedthrough), so the motor's step from a sample already sees it.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np
from pydrake.geometry import SceneGraphConfig
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import AddMultibodyPlant, MultibodyPlantConfig
from pydrake.systems.framework import DiagramBuilder, TriggerType
from pydrake.systems.primitives import MatrixGain, Multiplexer, VectorLogSink

from drake_hopleg.model.ground import register_ground
from drake_hopleg.model.kinematics import initial_hip_angle, initial_slider_height
from drake_hopleg.model.plant_parameters import plant_structure
from drake_hopleg.model.urdf import MODEL_NAME, URDF_URL, configure_parser, leg_urdf
from drake_hopleg.scenario import GroundConfig, LegConfig, Scenario
from drake_hopleg.systems.controller import ControllerState, ImpedanceController
from drake_hopleg.systems.ground_sensor import GroundReactionSensor
from drake_hopleg.systems.motor import DcMotor, MotorTorque
from drake_hopleg.systems.reflex import ReflexGenerator
from drake_hopleg.systems.transmission import SeriesElasticTransmission, TransmissionTorques

# The columns of the drop logger, in order, with their sizes.
LOG_CHANNELS: tuple[tuple[str, int], ...] = (
    ("plant_state", 6),  # z, q_hip, q_knee, zdot, qdot_hip, qdot_knee
    ("current", 1),
    ("motor_state", 2),  # theta_m, omega_m
    ("link_torque", 1),
    ("deflection_torque", 1),
    ("controller_state", len(ControllerState._fields)),
    ("reflex", 1),
    ("detection_time", 1),
    ("ground_reaction_force", 2),  # F_x, F_z
)


def log_slices() -> dict[str, slice]:
    """Row slices of each channel in the drop logger's data."""
    slices, start = {}, 0
    for name, size in LOG_CHANNELS:
        slices[name] = slice(start, start + size)
        start += size
    return slices


@dataclass
class DropDiagramHandles:
    """The systems of a built drop diagram, for setting parameters and reading results."""

    plant: object
    scene_graph: object
    reflex: ReflexGenerator
    controller: ImpedanceController
    motor: DcMotor
    motor_torque: MotorTorque
    transmission: SeriesElasticTransmission
    transmission_torques: TransmissionTorques
    ground_sensor: GroundReactionSensor
    logger: VectorLogSink
    slider: object
    hip: object
    knee: object
    meshcat_visualizer: object | None = None


def _make_recorder(log_period: float):
    """A sub-diagram "drop_recorder": one named input per LOG_CHANNELS entry, multiplexed into
    one VectorLogSink sampled every `log_period` [s].  Returns (diagram, logger)."""
    builder = DiagramBuilder()
    mux = builder.AddNamedSystem("mux", Multiplexer([size for _, size in LOG_CHANNELS]))
    for index, (name, _) in enumerate(LOG_CHANNELS):
        builder.ExportInput(mux.get_input_port(index), name)
    # Periodic only: a forced publish (e.g. of a visualizer) does not add a sample.
    logger = builder.AddNamedSystem(
        "drop_logger", VectorLogSink(mux.get_output_port().size(), {TriggerType.kPeriodic},
                                     log_period))
    builder.Connect(mux.get_output_port(), logger.get_input_port())
    recorder = builder.Build()
    recorder.set_name("drop_recorder")
    return recorder, logger


def structural_key(config: Scenario, *, time_step: float | None = None) -> tuple:
    """What a built diagram depends on; configs with the same key share one diagram.

    Everything else (motor, transmission, gains, reflex, drop height, horizon, and the robot's
    masses, inertias, damping and point-contact ground, `model.plant_parameters`) is set per
    trial in the Context.  `time_step` is the plant step of the diagram (default
    simulation.time_step).
    """
    sim = config.simulation
    return (plant_structure(config),
            sim.time_step if time_step is None else time_step, sim.sap_near_rigid_threshold,
            sim.log_period, config.controller.period, config.controller.max_delay,
            config.reflex.trigger, config.drop.gravity)


def plant_config(config: Scenario, *, time_step: float | None = None) -> MultibodyPlantConfig:
    """The `MultibodyPlantConfig` of `config`'s plant (step `time_step`, default
    simulation.time_step).

    Discrete SAP: the only approximation whose dissipation is the ground's Kelvin-Voigt
    relaxation time.  use_sampled_output_ports=False: the state output is the state *now*, so
    the controller and the transmission see q(t_k) and not the sample of the step before
    (which costs a step of delay in every loop: rigid-case tau* 2.6 % off at 1 ms instead of
    0.3 %).
    """
    sim = config.simulation
    contact_model = "point" if config.ground.contact_model == "point" else \
        "hydroelastic_with_fallback"
    return MultibodyPlantConfig(
        time_step=sim.time_step if time_step is None else time_step,
        discrete_contact_approximation="sap", contact_model=contact_model,
        sap_near_rigid_threshold=sim.sap_near_rigid_threshold, use_sampled_output_ports=False)


def _scene_graph_config() -> SceneGraphConfig:
    """SceneGraph's defaults, less the default hydroelastic resolution hint: every contact
    property of the leg and the ground is explicit (model/ground.py), and a hint on the ground
    half-space would only make Drake warn that a rigid half-space cannot touch deformables."""
    config = SceneGraphConfig()
    config.default_proximity_properties.resolution_hint = None
    return config


def _add_leg(parser: Parser, leg: LegConfig, ground: GroundConfig):
    if leg == LegConfig() and ground == dataclasses.replace(
            GroundConfig(), contact_model=ground.contact_model):
        return parser.AddModels(url=URDF_URL)[0]
    return parser.AddModelsFromString(leg_urdf(leg, ground), "urdf")[0]


def add_leg_plant(builder: DiagramBuilder, config: Scenario, *, time_step: float):
    """Adds the leg's `MultibodyPlant` "plant" (step `time_step` [s], finalized) on its ground
    and its SceneGraph to `builder`; returns (plant, scene_graph, the leg's model instance)."""
    plant, scene_graph = AddMultibodyPlant(plant_config(config, time_step=time_step),
                                           _scene_graph_config(), builder)
    parser = Parser(plant)
    configure_parser(parser)
    model = _add_leg(parser, config.leg, config.ground)
    plant.RenameModelInstance(model, MODEL_NAME)
    register_ground(plant, config.ground, config.leg)
    plant.mutable_gravity_field().set_gravity_vector([0.0, 0.0, -config.drop.gravity])
    plant.Finalize()
    plant.set_name("plant")
    scene_graph.set_name("scene_graph")
    return plant, scene_graph, model


def make_drop_diagram(config: Scenario, *, time_step: float | None = None, meshcat=None,
                      visualization_period: float = 1 / 64, export_applied_force: bool = False):
    """Builds the drop diagram for `config` and returns (diagram, DropDiagramHandles).

    Args:
        config: the structural part of it is used (see `structural_key`); the per-trial part
            only provides the defaults of the numeric parameters.
        time_step: the plant step [s] (and that of the motor and the transmission); default
            simulation.time_step.
        meshcat: an optional `pydrake.geometry.Meshcat` to visualize the leg and its contact
            forces on.
        visualization_period: how often the visualizers publish to `meshcat` [s] (a recording
            gets one frame per publish).
        export_applied_force: also export the plant's applied generalized force input as the
            diagram input port "applied_generalized_force" (3-vector [F_z (N), tau_hip (N m),
            tau_knee (N m)] in the plant's velocity order), e.g. for a force at the foot mapped
            through the foot Jacobian (J^T F) in a frequency-response study.  Unconnected = 0.
    """
    sim = config.simulation
    step = sim.time_step if time_step is None else time_step
    builder = DiagramBuilder()
    plant, scene_graph, model = add_leg_plant(builder, config, time_step=step)

    slider, hip, knee = (plant.GetJointByName(n) for n in ("slider", "hip", "knee"))
    # The scene's default posture (what a default Context shows): knee at its initial angle,
    # foot under the hip, foot at the configured clearance above the ground.
    drop = config.drop
    knee.set_default_angle(drop.initial_knee_angle)
    hip.set_default_angle(initial_hip_angle(config.leg, drop.initial_knee_angle))
    slider.set_default_translation(initial_slider_height(
        config.leg, drop.initial_knee_angle, drop.drop_height))
    nq = plant.num_positions()
    selector = np.zeros((2, plant.num_multibody_states()))
    selector[0, knee.position_start()] = 1.0
    selector[1, nq + knee.velocity_start()] = 1.0
    knee_state = builder.AddNamedSystem("knee_state_selector", MatrixGain(selector))

    reflex = builder.AddNamedSystem(
        "reflex", ReflexGenerator(config.reflex, period=config.controller.period))
    controller = builder.AddNamedSystem(
        "impedance_controller", ImpedanceController(config.controller, config.motor))
    motor = builder.AddNamedSystem("dc_motor", DcMotor(config.motor, time_step=step))
    motor_torque = builder.AddNamedSystem("motor_torque",
                                          MotorTorque(config.motor, time_step=step))
    transmission = builder.AddNamedSystem(
        "series_elastic_transmission",
        SeriesElasticTransmission(config.transmission, time_step=step))
    ground_sensor = builder.AddNamedSystem("ground_reaction_sensor",
                                           GroundReactionSensor(config.leg.thigh_length))
    hip_selector = np.zeros((1, plant.num_multibody_states()))
    hip_selector[0, hip.position_start()] = 1.0
    hip_angle = builder.AddNamedSystem("hip_angle_selector", MatrixGain(hip_selector))

    connect = builder.Connect
    connect(plant.get_state_output_port(), knee_state.get_input_port())
    connect(knee_state.get_output_port(), controller.GetInputPort("knee_state"))
    connect(knee_state.get_output_port(), transmission.GetInputPort("knee_state"))
    connect(reflex.GetOutputPort("knee_reference_offset"),
            controller.GetInputPort("knee_reference_offset"))
    # The torques of the spring-damper are algebra of two states: C++, no Python call.
    torques = builder.AddNamedSystem("transmission_torques",
                                     TransmissionTorques(config.transmission))
    connect(transmission.GetOutputPort("motor_state"), torques.GetInputPort("motor_state"))
    connect(knee_state.get_output_port(), torques.GetInputPort("knee_state"))
    link_torque = torques.GetOutputPort("link_torque")
    deflection_torque = torques.GetOutputPort("deflection_torque")
    connect(deflection_torque, controller.GetInputPort("measured_torque"))
    motor_speed = torques.GetOutputPort("motor_speed")
    connect(motor_speed, controller.GetInputPort("motor_speed"))
    connect(controller.GetOutputPort("voltage"), motor.GetInputPort("voltage"))
    connect(motor_speed, motor.GetInputPort("motor_speed"))
    connect(motor.GetOutputPort("current"), motor_torque.GetInputPort("current"))
    connect(controller.GetOutputPort("voltage"), motor_torque.GetInputPort("voltage"))
    connect(motor_speed, motor_torque.GetInputPort("motor_speed"))
    connect(motor_torque.GetOutputPort("motor_torque"), transmission.GetInputPort("motor_torque"))
    connect(link_torque, plant.get_actuation_input_port())
    connect(plant.get_state_output_port(), hip_angle.get_input_port())
    connect(hip_angle.get_output_port(), ground_sensor.GetInputPort("hip_angle"))
    connect(plant.get_generalized_contact_forces_output_port(model),
            ground_sensor.GetInputPort("generalized_contact_forces"))
    connect(ground_sensor.GetOutputPort("ground_reaction_force"),
            reflex.GetInputPort("ground_reaction_force"))
    connect(deflection_torque, reflex.GetInputPort("measured_torque"))

    recorder, logger = _make_recorder(sim.log_period)
    builder.AddNamedSystem("drop_recorder", recorder)
    sources = dict(
        plant_state=plant.get_state_output_port(),
        current=motor.GetOutputPort("current"),
        motor_state=transmission.GetOutputPort("motor_state"),
        link_torque=link_torque,
        deflection_torque=deflection_torque,
        controller_state=controller.GetOutputPort("controller_state"),
        reflex=reflex.GetOutputPort("knee_reference_offset"),
        detection_time=reflex.GetOutputPort("detection_time"),
        ground_reaction_force=ground_sensor.GetOutputPort("ground_reaction_force"),
    )
    for name, _ in LOG_CHANNELS:
        connect(sources[name], recorder.GetInputPort(name))

    visualizer = None
    if meshcat is not None:
        from pydrake.multibody.meshcat import ContactVisualizer, ContactVisualizerParams
        from pydrake.visualization import ApplyVisualizationConfig, VisualizationConfig

        # Illustration only: the proximity geometry adds the ground half-space, which Meshcat
        # cannot draw (the playback draws a slab of its own).
        ApplyVisualizationConfig(VisualizationConfig(publish_period=visualization_period,
                                                     publish_proximity=False),
                                 builder, meshcat=meshcat)
        ContactVisualizer.AddToBuilder(
            builder, plant, meshcat,
            ContactVisualizerParams(publish_period=visualization_period,
                                    newtons_per_meter=2000.0, radius=0.004))
        visualizer = True

    if export_applied_force:
        builder.ExportInput(plant.get_applied_generalized_force_input_port(),
                            "applied_generalized_force")

    diagram = builder.Build()
    diagram.set_name("hopleg_drop")
    handles = DropDiagramHandles(
        plant=plant, scene_graph=scene_graph, reflex=reflex, controller=controller, motor=motor,
        motor_torque=motor_torque, transmission=transmission, transmission_torques=torques,
        ground_sensor=ground_sensor, logger=logger, slider=slider, hip=hip, knee=knee,
        meshcat_visualizer=visualizer)
    return diagram, handles
