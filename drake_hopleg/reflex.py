"""The retraction reflex: a pulse in the knee reference, smoothed by a first-order low-pass."""

from __future__ import annotations

import math

import numpy as np
from pydrake.common.containers import namedview
from pydrake.systems.framework import BasicVector, LeafSystem, NumericParameterIndex

from drake_hopleg.config import ReflexConfig

ReflexParams = namedview("ReflexParams", ["t1", "t2", "theta_r", "filter_time_constant"])


def reflex_params_vector(reflex: ReflexConfig) -> np.ndarray:
    """The numeric-parameter vector of `ReflexGenerator`."""
    return np.array([reflex.t1, reflex.t2, reflex.theta_r, reflex.filter_time_constant])


def filtered_pulse(t, t1: float, t2: float, theta_r: float, time_constant: float):
    """A pulse theta_r on [t1, t2) through T dy/dt + y = pulse, y(0) = 0 (closed form) [rad].

        y = 0                                            t < t1
        y = theta_r (1 - exp(-(t - t1)/T))               t1 <= t < t2
        y = y(t2) exp(-(t - t2)/T)                       t >= t2
    With T = 0 the pulse itself.  Works on scalars and numpy arrays of t [s].
    """
    t = np.asarray(t, dtype=float)
    if time_constant <= 0.0:
        y = np.where((t >= t1) & (t < t2), theta_r, 0.0)
    else:
        rise = theta_r * (1.0 - np.exp(-np.clip(t - t1, 0.0, None) / time_constant))
        at_t2 = theta_r * (1.0 - math.exp(-max(t2 - t1, 0.0) / time_constant))
        fall = at_t2 * np.exp(-np.clip(t - t2, 0.0, None) / time_constant)
        y = np.where(t < t1, 0.0, np.where(t < t2, rise, fall))
    return y if y.ndim else float(y)


class ReflexGenerator(LeafSystem):
    """The landing reflex of Fig. 6 as a knee-reference offset (a pure function of time).

    pulse(t) = theta_r for t1 <= t < t2, else 0     (t in seconds since release)
    T dy/dt + y = pulse,  y(0) = 0                  (first-order low-pass, solved in closed form)

    The output is exact at any time, so the controller's 1 kHz sampling is the only
    discretization.  theta_r > 0 asks for more knee flexion (a retraction).

    .. pydrake_system::

        name: ReflexGenerator
        output_ports:
        - knee_reference_offset
        - pulse

    Ports:
        knee_reference_offset: y(t), the smoothed reflex [rad].
        pulse: the ideal pulse [rad].

    Numeric parameters (`ReflexParams`): t1 [s], t2 [s], theta_r [rad], filter_time_constant T [s].
    """

    def __init__(self, reflex: ReflexConfig):
        super().__init__()
        self._params_index = self.DeclareNumericParameter(
            BasicVector(reflex_params_vector(reflex)))
        tickets = {self.time_ticket(), self.numeric_parameter_ticket(NumericParameterIndex(self._params_index))}
        self.DeclareVectorOutputPort("knee_reference_offset", 1, self._calc_offset,
                                     prerequisites_of_calc=tickets)
        self.DeclareVectorOutputPort("pulse", 1, self._calc_pulse,
                                     prerequisites_of_calc=tickets)

    def params_index(self) -> int:
        """The index of the `ReflexParams` numeric parameter."""
        return self._params_index

    def _calc_offset(self, context, output):
        t1, t2, theta_r, T = context.get_numeric_parameter(self._params_index).value()
        output.SetAtIndex(0, _filtered_pulse_scalar(context.get_time(), t1, t2, theta_r, T))

    def _calc_pulse(self, context, output):
        t1, t2, theta_r, _ = context.get_numeric_parameter(self._params_index).value()
        t = context.get_time()
        output.SetAtIndex(0, theta_r if t1 <= t < t2 else 0.0)


def _filtered_pulse_scalar(t: float, t1: float, t2: float, theta_r: float, T: float) -> float:
    """`filtered_pulse` for one time, without numpy overhead (called at every sample)."""
    if t < t1:
        return 0.0
    if T <= 0.0:
        return theta_r if t < t2 else 0.0
    if t < t2:
        return theta_r * (1.0 - math.exp(-(t - t1) / T))
    return theta_r * (1.0 - math.exp(-(t2 - t1) / T)) * math.exp(-(t - t2) / T)
