"""The rotor, harmonic drive and series torsion bar between motor M1 and the knee (eqs. 2, 4)."""

from __future__ import annotations

import functools

import numpy as np
from pydrake.common.containers import namedview
from pydrake.symbolic import Variable
from pydrake.systems.primitives import SymbolicVectorSystem

from drake_hopleg.scenario import TransmissionConfig
from drake_hopleg.systems.discretize import zoh_discretize
from drake_hopleg.systems.symbolic_block import SymbolicBlock

TransmissionParams = namedview(
    "TransmissionParams",
    ["gear_ratio", "rotor_inertia", "rotor_damping", "stiffness", "damping"])


def transmission_params_vector(transmission: TransmissionConfig) -> np.ndarray:
    """The numeric-parameter vector of `SeriesElasticTransmission`."""
    t = transmission
    return np.array([t.gear_ratio, t.rotor_inertia, t.rotor_damping, t.stiffness, t.damping])


@functools.lru_cache(maxsize=64)
def rotor_step_matrices(gear_ratio: float, rotor_inertia: float, rotor_damping: float,
                        stiffness: float, damping: float, time_step: float):
    """(Ad, Bd) of the rotor on its spring for x = [theta_m, omega_m], u = [K_t i, q, qdot].

    Continuous model (eq. 2 with eq. 4 and the damper substituted, knee state as input):
        J_m domega_m/dt = K_t i - B_m omega_m - tau / N,
        tau = K_h (theta_m / N - q) + D_h (omega_m / N - qdot).
    """
    N, J, B = gear_ratio, rotor_inertia, rotor_damping
    A = np.array([[0.0, 1.0],
                  [-stiffness / (N * N * J), -(B + damping / (N * N)) / J]])
    Bu = np.array([[0.0, 0.0, 0.0],
                   [1.0 / J, stiffness / (N * J), damping / (N * J)]])
    return zoh_discretize(A, Bu, time_step)


# The law's parameters: the entries of (Ad, Bd) of `rotor_step_matrices`, row by row.
RotorStepParams = namedview(
    "RotorStepParams", ["a00", "a01", "a10", "a11", "b00", "b01", "b02", "b10", "b11", "b12"])


def rotor_step_parameters(transmission: TransmissionConfig, time_step: float) -> np.ndarray:
    """The numeric-parameter vector of `SeriesElasticTransmission` (`RotorStepParams`): the
    exact step of `transmission` over `time_step` [s]."""
    Ad, Bd = rotor_step_matrices(*transmission_params_vector(transmission).tolist(), time_step)
    return np.concatenate([Ad.ravel(), Bd.ravel()])


class SeriesElasticTransmission(SymbolicBlock):
    """Motor rotor behind a gear and a series spring-damper that drives the knee.

    J_m ddtheta_m + B_m dtheta_m + tau / N = K_t i                       (eq. 2)
    tau = K_h (theta_m / N - q_knee) + D_h (dtheta_m / N - dq_knee)       (eq. 4 + damper)

    tau is the link (transmission) torque: it acts on the shank about the knee axis (+ = towards
    flexion) and its reaction on the thigh; it is the torque the harmonic drive must survive and
    the paper's "link torque".  The torque sensor measures only the torsion-bar deflection,
    tau_s = K_h (theta_m / N - q_knee) (the paper's eq. 4), which the torque loop feeds back.

    The rotor state x = [theta_m, omega_m] is advanced every `time_step` with the exact
    zero-order-hold solution of the linear rotor-on-spring model for the motor torque and the
    knee state u = [K_t i, q, qdot] held over the step, x[n+1] = Ad x[n] + Bd u[n]
    (`rotor_step_matrices`: the matrix exponential of the continuous model, whose entries are
    the law's parameters, `set_parameters`).  The two torques are algebra of the rotor state,
    the knee state and the parameters: `TransmissionTorques` computes them (the drop diagram
    feeds it `motor_state`), and `link_torque` / `deflection_torque` after a run.

    A `SymbolicBlock`: the step is a `SymbolicVectorSystem` (a periodic discrete update of
    period h, evaluated in C++).

    .. pydrake_system::

        name: SeriesElasticTransmission
        input_ports:
        - motor_torque
        - knee_state
        output_ports:
        - motor_state

    Ports (SI):
        motor_torque: K_t i on the motor side [N m].
        knee_state: [q_knee, dq_knee] [rad, rad/s] (flexion positive).
        motor_state: [theta_m, omega_m] on the motor side [rad, rad/s] (the state).

    Numeric parameters (`RotorStepParams`, `rotor_step_parameters`): the entries of Ad and Bd
    for gear_ratio N [-], rotor_inertia J_m [kg m^2], rotor_damping B_m [N m s/rad], stiffness
    K_h [N m/rad], damping D_h [N m s/rad] (`TransmissionParams`).

    Args:
        transmission: the default parameters.
        time_step: the update period h [s] (the plant step).
    """

    def __init__(self, transmission: TransmissionConfig, *, time_step: float):
        super().__init__()
        self._time_step = time_step
        x = [Variable(name) for name in ("theta_m", "omega_m")]
        u = [Variable(name) for name in ("motor_torque", "q_knee", "qdot_knee")]
        p = RotorStepParams(np.array([Variable(name) for name in RotorStepParams._fields]))
        a = [[p.a00, p.a01], [p.a10, p.a11]]
        b = [[p.b00, p.b01, p.b02], [p.b10, p.b11, p.b12]]
        dynamics = [a[row][0] * x[0] + a[row][1] * x[1]
                    + b[row][0] * u[0] + b[row][1] * u[1] + b[row][2] * u[2] for row in (0, 1)]
        law = SymbolicVectorSystem(state=x, input=u, parameter=list(p[:]), dynamics=dynamics,
                                   output=x, time_period=time_step)
        self._build(law, [("motor_torque", 1), ("knee_state", 2)], [("motor_state", 2)],
                    default_parameters=rotor_step_parameters(transmission, time_step))

    @property
    def time_step(self) -> float:
        return self._time_step

    def set_parameters(self, root_context, transmission: TransmissionConfig) -> None:
        """Sets the step of `transmission` in the root Context of the diagram holding this (or
        in this system's own Context)."""
        self.set_parameter_vector(root_context,
                                  rotor_step_parameters(transmission, self._time_step))


TransmissionTorqueParams = namedview("TransmissionTorqueParams",
                                     ["gear_ratio", "stiffness", "damping"])


def transmission_torque_params_vector(transmission: TransmissionConfig) -> np.ndarray:
    """The numeric-parameter vector of `TransmissionTorques` (N, K_h, D_h)."""
    t = transmission
    return np.array([t.gear_ratio, t.stiffness, t.damping])


class TransmissionTorques(SymbolicBlock):
    """The torques of the series spring-damper (eq. 4): the link torque and the torque sensor.

    tau   = K_h (theta_m / N - q_knee) + D_h (omega_m / N - dq_knee)     (`link_torque`)
    tau_s = K_h (theta_m / N - q_knee)                                    (`deflection_torque`)

    and the rotor speed omega_m, for the motor's back-EMF and the current limit.  A
    `SymbolicBlock` of the two functions (C++, no Python call per step) whose parameters N,
    K_h, D_h are the transmission's (`TransmissionTorqueParams`; `set_parameters`).

    .. pydrake_system::

        name: TransmissionTorques
        input_ports:
        - motor_state
        - knee_state
        output_ports:
        - link_torque
        - deflection_torque
        - motor_speed

    Ports (SI):
        motor_state: [theta_m, omega_m] on the motor side [rad, rad/s].
        knee_state: [q_knee, dq_knee] [rad, rad/s] (flexion positive).
        link_torque: tau [N m], applied to the knee actuator of the plant.
        deflection_torque: tau_s [N m], the torque sensor.
        motor_speed: omega_m [rad/s].

    Args:
        transmission: the default parameters.
    """

    def __init__(self, transmission: TransmissionConfig):
        super().__init__()
        x = [Variable(name) for name in ("theta_m", "omega_m", "q_knee", "qdot_knee")]
        p = [Variable(name) for name in TransmissionTorqueParams._fields]
        N, stiffness, damping = p
        law = SymbolicVectorSystem(
            input=x, parameter=p, output=[link_torque(N, stiffness, damping, *x),
                                          deflection_torque(N, stiffness, x[0], x[2]), x[1]])
        self._build(law, [("motor_state", 2), ("knee_state", 2)],
                    [("link_torque", 1), ("deflection_torque", 1), ("motor_speed", 1)],
                    default_parameters=transmission_torque_params_vector(transmission))

    def set_parameters(self, root_context, transmission: TransmissionConfig) -> None:
        """Sets N, K_h, D_h of `transmission` in the root Context of the diagram holding this
        (or in this system's own Context)."""
        self.set_parameter_vector(root_context, transmission_torque_params_vector(transmission))


def link_torque(gear_ratio, stiffness, damping, theta_m, omega_m, q, qdot):
    """tau = K_h (theta_m / N - q) + D_h (omega_m / N - qdot) [N m] (eq. 4 with the damper);
    scalars or numpy arrays (the drop's series are computed with it after the run)."""
    return (stiffness * (theta_m / gear_ratio - q)
            + damping * (omega_m / gear_ratio - qdot))


def deflection_torque(gear_ratio, stiffness, theta_m, q):
    """tau_s = K_h (theta_m / N - q) [N m], the torque sensor (eq. 4); scalars or arrays."""
    return stiffness * (theta_m / gear_ratio - q)
