"""The released leg's flight in closed form: the slider's fall, the predicted touchdown, and the
drop height for a given impact time.
"""

from __future__ import annotations

import copy
import dataclasses
import math

import numpy as np

from drake_hopleg.model.kinematics import (
    initial_slider_height,
    total_mass,
)
from drake_hopleg.scenario import Scenario


def slider_fall(config: Scenario, t):
    """(z, zdot) of the released slider in flight, closed form [m, m/s].

    m zddot = -m g - B zdot, z(0) = z0, zdot(0) = 0 with m the total mass and B the slider
    damping:  zdot = -(m g / B)(1 - exp(-B t / m)),
    z = z0 - (m g / B)(t - (m / B)(1 - exp(-B t / m)));
    for B = 0 the free fall z0 - g t^2 / 2.  Exact as long as the leg keeps its posture (it does:
    the knee is held and the hip carries no load in flight; slider drag changes the leg's apparent
    gravity by at most B |zdot| / m, under 0.3 m/s^2 for a 0.2 m drop).
    """
    t = np.asarray(t, dtype=float)
    drop = config.drop
    z0 = initial_slider_height(config.leg, drop.initial_knee_angle, drop.drop_height)
    m, B, g = total_mass(config), config.leg.slider_damping, drop.gravity
    if B == 0.0:
        return z0 - 0.5 * g * t * t, -g * t
    decay = np.exp(-B * t / m)
    zdot = -(m * g / B) * (1.0 - decay)
    z = z0 - (m * g / B) * (t - (m / B) * (1.0 - decay))
    return z, zdot


_TOUCHDOWN_TIMES: dict[tuple, float] = {}


def predicted_touchdown_time(config: Scenario) -> float:
    """Time from release to touchdown of the foot in the closed-form fall [s].

    sqrt(2 h / g) without slider damping (0.2019 s for 0.2 m); slightly later with it.  Solved
    once per leg and drop (a root search of about 1 ms; a learner's trials differ only in
    their reflex).
    """
    key = (dataclasses.astuple(config.leg), dataclasses.astuple(config.drop))
    touchdown = _TOUCHDOWN_TIMES.get(key)
    if touchdown is None:
        if len(_TOUCHDOWN_TIMES) > 1024:
            _TOUCHDOWN_TIMES.clear()
        touchdown = _TOUCHDOWN_TIMES[key] = _solve_touchdown_time(config)
    return touchdown


def _solve_touchdown_time(config: Scenario) -> float:
    import scipy.optimize

    drop = config.drop
    h, g = drop.drop_height, drop.gravity
    if h == 0.0:
        return 0.0
    if g == 0.0:
        return math.inf
    z0 = initial_slider_height(config.leg, drop.initial_knee_angle, h)
    z_touch = z0 - h
    free = math.sqrt(2.0 * h / g)
    if config.leg.slider_damping == 0.0:
        return free
    return float(scipy.optimize.brentq(lambda t: float(slider_fall(config, t)[0]) - z_touch,
                                       0.0, 10.0 * free + 1.0, xtol=1e-12))


def flight_start_time(config: Scenario) -> float:
    """When the step-by-step simulation starts: 0, or with fast_forward_flight the last control
    sample before both (predicted touchdown - margin) and the start of an active reflex [s]."""
    sim = config.simulation
    if not sim.fast_forward_flight:
        return 0.0
    start = predicted_touchdown_time(config) - sim.fast_forward_margin
    reflex = config.reflex
    if reflex.trigger == "time" and reflex.theta_r != 0.0 and reflex.t2 > reflex.t1:
        start = min(start, reflex.t1)
    start = min(start, config.drop.horizon)
    period = config.controller.period
    k = math.floor(start / period + 1e-9)
    return max(0.0, k * period)


def free_fall_time(drop_height: float, gravity: float = 9.81) -> float:
    """The paper's t = sqrt(2 x0 / g) [s] for a drop height x0 [m]."""
    return math.sqrt(2.0 * drop_height / gravity)


def drop_height_for_impact_time(config: Scenario, impact_time: float) -> float:
    """The drop height [m] whose predicted touchdown (closed-form fall, slider damping
    included, i.e. what the simulation reproduces) comes `impact_time` [s] after release.
    Without damping this is h = g t^2 / 2."""
    import scipy.optimize

    if impact_time <= 0.0:
        raise ValueError(f"impact_time must be > 0, got {impact_time}")
    probe = copy.deepcopy(config)

    def residual(h: float) -> float:
        probe.drop.drop_height = h
        return predicted_touchdown_time(probe) - impact_time

    guess = 0.5 * config.drop.gravity * impact_time ** 2
    return float(scipy.optimize.brentq(residual, 1e-6, 4.0 * guess + 0.1, xtol=1e-10))
