"""The retraction reflex: a pulse in the knee reference, smoothed by a first-order low-pass."""

from __future__ import annotations

import numpy as np
from pydrake.common.containers import namedview
from pydrake.symbolic import Variable, exp, if_then_else, logical_and, logical_or
from pydrake.systems.primitives import SymbolicVectorSystem

from drake_hopleg.scenario import ReflexConfig
from drake_hopleg.systems.symbolic_block import SymbolicBlock

ReflexParams = namedview(
    "ReflexParams",
    ["t1", "t2", "theta_r", "filter_time_constant", "trigger", "detection_latency",
     "contact_force_threshold", "torque_threshold"])


TRIGGERS = ("time", "contact", "torque")
_NOT_DETECTED = -1.0


def reflex_params_vector(reflex: ReflexConfig) -> np.ndarray:
    """The numeric-parameter vector of `ReflexGenerator` (trigger as its index in TRIGGERS)."""
    return np.array([reflex.t1, reflex.t2, reflex.theta_r, reflex.filter_time_constant,
                     float(TRIGGERS.index(reflex.trigger)), reflex.detection_latency,
                     reflex.contact_force_threshold, reflex.torque_threshold])


def filtered_pulse_law(since, t1, t2, theta_r, time_constant, *, exp, where):
    """The reflex offset y [rad] `since` [s] after the reflex's origin t0 (eq. of Fig. 6): a
    pulse theta_r on [t1, t2) through T dy/dt + y = pulse, y(0) = 0, in closed form,

        y = 0                                            since < t1
        y = theta_r (1 - exp(-(since - t1)/T))           t1 <= since < t2
        y = y(t2) exp(-(since - t2)/T)                   since >= t2
    and the pulse itself with T <= 0.  `where(condition, a, b)` is the elementwise choice:
    `numpy.where` (with `exp=numpy.exp`) or `pydrake.symbolic.if_then_else` (with
    `exp=pydrake.symbolic.exp`, the `ReflexGenerator`'s law).  t2 >= t1.
    """
    rise = theta_r * (1.0 - exp(-(since - t1) / time_constant))
    fall = theta_r * (1.0 - exp(-(t2 - t1) / time_constant)) * exp(-(since - t2) / time_constant)
    return where(since < t1, 0.0,
                 where(time_constant <= 0.0, where(since < t2, theta_r, 0.0),
                       where(since < t2, rise, fall)))


def filtered_pulse(t, t1: float, t2: float, theta_r: float, time_constant: float):
    """`filtered_pulse_law` at times t [s] since the origin (scalars or numpy arrays) [rad]."""
    t = np.asarray(t, dtype=float)
    t1, t2, theta_r, time_constant = (np.float64(x) for x in (t1, t2, theta_r, time_constant))
    with np.errstate(over="ignore", divide="ignore", invalid="ignore"):  # the unused branches
        y = np.asarray(filtered_pulse_law(t, t1, t2, theta_r, time_constant, exp=np.exp,
                                          where=np.where), dtype=float)
    return y if y.ndim else float(y)


def reflex_pulse(t, detection_time, t1: float, t2: float, theta_r: float) -> np.ndarray:
    """The ideal pulse (the `pulse` port) at times t [s] with t0 = detection_time [s] (-1 = not
    detected): theta_r for t1 <= t - t0 < t2, else 0 [rad]; numpy arrays of equal shape (the
    drop's series compute it after the run from the logged detection time)."""
    t = np.asarray(t, dtype=float)
    t0 = np.asarray(detection_time, dtype=float)
    since = t - t0
    return np.where((t0 != _NOT_DETECTED) & (t1 <= since) & (since < t2), theta_r, 0.0)


class ReflexGenerator(SymbolicBlock):
    """The landing reflex of Fig. 6 as a knee-reference offset.

    pulse(t) = theta_r for t1 <= t - t0 < t2, else 0
    T dy/dt + y = pulse,  y = 0 before the pulse    (first-order low-pass, solved in closed form:
                                                     `filtered_pulse_law`, a function of time)

    t0 = 0 (release) with trigger "time", the paper's policy that does not know the impact.
    With trigger "contact" or "torque" t0 is the time the impact is detected: at the first
    control sample at which the foot contact sensor reads F_z > contact_force_threshold, or
    the knee torque sensor reads |tau_s| > torque_threshold (tau_s is zero in flight), plus
    detection_latency.  The trigger is structural (the detector and its inputs are only used
    when it is not "time"); it is also stored in the parameters.  The detector runs at the
    control period, so the controller, which samples at the same instants, sees the reflex start
    one period after the crossing at the earliest.  theta_r > 0 asks for more knee flexion
    (a retraction).

    A `SymbolicBlock`: the outputs are a `SymbolicVectorSystem`'s functions of time, the
    detection state and the parameters (no direct feedthrough); the detector is its periodic
    discrete update.  It samples at the controller's instants and, as every update of an
    instant, sees the state before them: the controller's sample at the detecting instant
    still reads the offset of "not detected".

    .. pydrake_system::

        name: ReflexGenerator
        input_ports:
        - ground_reaction_force
        - measured_torque
        output_ports:
        - knee_reference_offset
        - pulse
        - detection_time

    Ports:
        ground_reaction_force: [F_x, F_z] [N] (only F_z, the contact sensor, is used).
        measured_torque: tau_s, the knee torque sensor [N m].
        knee_reference_offset: y(t), the smoothed reflex [rad].
        pulse: the ideal pulse [rad].
        detection_time: t0 [s] (the state); -1 while no impact has been detected (always 0
            for "time").

    Numeric parameters (`ReflexParams`, `reflex_params_vector`): t1 [s], t2 [s], theta_r [rad],
    filter_time_constant T [s], trigger (index in TRIGGERS), detection_latency [s],
    contact_force_threshold [N], torque_threshold [N m].

    Args:
        reflex: the default parameters.
        period: the detector's sampling period [s] (the control period).
    """

    def __init__(self, reflex: ReflexConfig, *, period: float):
        super().__init__()
        self._trigger = reflex.trigger
        t = Variable("t")
        force_x, force_z, torque = (Variable(name) for name in ("F_x", "F_z", "tau_s"))
        p = ReflexParams(np.array([Variable(name) for name in ReflexParams._fields]))
        if reflex.trigger == "time":  # no detector: t0 = 0 (structure)
            origin, state, dynamics = 0.0, [], []
        else:  # the state: [detected (0 before the impact is detected, then 1), t0]
            state = [Variable("detected"), Variable("detection_time")]
            fired = logical_or(
                logical_and(p.trigger == 1.0, force_z > p.contact_force_threshold),
                logical_and(p.trigger != 1.0, abs(torque) > p.torque_threshold))
            fires = logical_and(state[0] == 0.0, fired)
            dynamics = [if_then_else(fires, 1.0, state[0]),
                        if_then_else(fires, t + p.detection_latency, state[1])]
            origin = if_then_else(state[0] == 0.0, _NOT_DETECTED, state[1])
        since = t - origin
        detected = origin != _NOT_DETECTED
        offset = filtered_pulse_law(since, p.t1, p.t2, p.theta_r, p.filter_time_constant,
                                    exp=exp, where=if_then_else)
        pulse = if_then_else(logical_and(detected, logical_and(p.t1 <= since, since < p.t2)),
                             p.theta_r, 0.0)
        law = SymbolicVectorSystem(
            time=t, state=state, input=[force_x, force_z, torque], parameter=list(p[:]),
            dynamics=dynamics,
            output=[if_then_else(detected, offset, 0.0), pulse, origin + 0.0 * t],
            time_period=period if state else 0.0)
        self._build(law, [("ground_reaction_force", 2), ("measured_torque", 1)],
                    [("knee_reference_offset", 1), ("pulse", 1), ("detection_time", 1)],
                    default_parameters=reflex_params_vector(reflex))

    @property
    def trigger(self) -> str:
        """The trigger this generator was built for (structural)."""
        return self._trigger
