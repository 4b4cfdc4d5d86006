"""One drop trial: set the trial's numbers in a reused diagram, simulate, measure.

`simulate_drop(config, reflex)` is the whole API; it keeps one `DropSimulator` per process and per
structural configuration (`diagram.structural_key`), so a study or a learning worker builds the
diagram once and then only resets the Context and sets numeric parameters for every trial.
"""

from __future__ import annotations

import copy
import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from pydrake.systems.analysis import Simulator

from drake_hopleg.config import DropConfig, ReflexConfig, validate
from drake_hopleg.controller import ControllerState, controller_params_vector
from drake_hopleg.diagram import log_slices, make_drop_diagram, structural_key
from drake_hopleg.model import (
    BASE_BOX_SIZE,
    KNEE_SPHERE_RADIUS,
    FootKinematics,
    initial_hip_angle,
    initial_slider_height,
)
from drake_hopleg.motor import motor_params_vector
from drake_hopleg.reflex import reflex_params_vector
from drake_hopleg.transmission import transmission_params_vector

# Thresholds of the validity checks.
CONTACT_FORCE_THRESHOLD = 1e-6  # N: a normal force above this is contact
# The point-contact ground is a compliant layer: 18.5 mm compression is the analytic peak of a
# 0.2 m drop.  Deeper than this, the linear ground law (and a real floor) is out of its range.
MAX_GROUND_COMPRESSION = 0.05  # m


@dataclass
class DropTimeSeries:
    """Time series of one drop, sampled at the log period (>= 1 kHz), SI units.

    Signs as in `drake_hopleg.config`: flexion positive, link torque positive towards flexion,
    forces of the ground on the leg (F_z up, F_x forward).
    """

    time: np.ndarray  # s since release
    slider_height: np.ndarray  # z of the hip above the ground [m]
    foot_clearance: np.ndarray  # lowest point of the foot above the ground [m]
    foot_x: np.ndarray  # foot centre, forward of the slider axis [m]
    hip_angle: np.ndarray  # [rad]
    knee_angle: np.ndarray  # q_knee [rad]
    knee_velocity: np.ndarray  # [rad/s]
    motor_angle: np.ndarray  # theta_m / N, in knee units [rad]
    motor_velocity: np.ndarray  # dtheta_m/dt / N, in knee units [rad/s]
    link_torque: np.ndarray  # tau, transmission torque on the knee [N m]
    deflection_torque: np.ndarray  # K_h (theta_m/N - q), the torque sensor [N m]
    motor_torque_reflected: np.ndarray  # N K_t i [N m]
    current: np.ndarray  # i [A]
    voltage: np.ndarray  # held motor voltage [V]
    voltage_saturated: np.ndarray  # 1 where the voltage is at its limit
    torque_reference: np.ndarray  # tau_ref of the outer PD [N m]
    reflex: np.ndarray  # smoothed knee reference offset [rad]
    pulse: np.ndarray  # ideal reflex pulse [rad]
    detection_time: np.ndarray  # reflex time origin t0 [s]; -1 before a detected impact
    grf_normal: np.ndarray  # F_z [N]
    grf_tangential: np.ndarray  # F_x [N]

    def as_dict(self) -> dict[str, np.ndarray]:
        return {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}


@dataclass
class DropMetrics:
    """Scalar results of one drop.  Times in s since release unless said otherwise."""

    impact_time: float  # first touchdown of the foot (interpolated clearance = 0); nan if none
    # Peak forces include the exact touchdown value of the point-contact ground: its
    # Kelvin-Voigt law F = K x + D xdot jumps to D v_touchdown the instant the foot lands, a spike
    # shorter than any step that a sampled series cannot hold (1131 N sampled at 1 ms vs
    # 1981 N exact for the default drop).
    peak_grf: float  # max F_z over the run [N]
    peak_grf_100ms: float  # max F_z in the 100 ms after impact [N]
    peak_link_torque: float  # tau* = max |tau| over the run [N m]
    peak_link_torque_time_after_impact: float  # [s] (negative: before impact)
    peak_motor_torque_reflected: float  # max |N K_t i| [N m]
    peak_current: float  # max |i| [A]
    min_knee_angle: float  # [rad]
    max_knee_angle: float  # [rad]
    voltage_saturation_fraction: float  # fraction of samples with the voltage at its limit
    foot_slip: float  # max |foot x - foot x at impact| after impact [m]
    max_penetration: float  # deepest foot penetration [m]
    knee_at_limit: bool  # the knee reached one of its joint limits
    other_contact: bool  # base or knee touched the ground (the leg collapsed)
    reward: float  # r = exp(-c tau*); 0 when failed
    failed: bool
    reason: str  # why it failed ("" when it did not)
    touchdown_grf: float = math.nan  # D v_touchdown for point contact; nan for hydroelastic [N]
    sampled_peak_grf: float = math.nan  # max of the sampled F_z series alone [N]

    def as_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


@dataclass
class DropResult:
    """What `simulate_drop` returns."""

    config: DropConfig
    series: DropTimeSeries
    metrics: DropMetrics
    wall_time: float = field(default=0.0)  # s spent in the simulator


def total_mass(config: DropConfig) -> float:
    """Mass carried by the slider: base + thigh + shank [kg] (12.68 kg by default)."""
    leg = config.leg
    return leg.base_mass + leg.thigh_mass + leg.shank_mass


def slider_fall(config: DropConfig, t):
    """(z, zdot) of the released slider in flight, closed form [m, m/s].

    m zddot = -m g - B zdot, z(0) = z0, zdot(0) = 0 with m the total mass and B the slider
    damping:  zdot = -(m g / B)(1 - exp(-B t / m)),
    z = z0 - (m g / B)(t - (m / B)(1 - exp(-B t / m)));
    for B = 0 the free fall z0 - g t^2 / 2.  Exact as long as the leg keeps its posture (it does:
    the knee is held and the hip carries no load in flight; slider drag changes the leg's apparent
    gravity by at most B |zdot| / m, under 0.3 m/s^2 for a 0.2 m drop).
    """
    t = np.asarray(t, dtype=float)
    scenario = config.scenario
    z0 = initial_slider_height(config.leg, scenario.initial_knee_angle, scenario.drop_height)
    m, B, g = total_mass(config), config.leg.slider_damping, scenario.gravity
    if B == 0.0:
        return z0 - 0.5 * g * t * t, -g * t
    decay = np.exp(-B * t / m)
    zdot = -(m * g / B) * (1.0 - decay)
    z = z0 - (m * g / B) * (t - (m / B) * (1.0 - decay))
    return z, zdot


def predicted_touchdown_time(config: DropConfig) -> float:
    """Time from release to touchdown of the foot in the closed-form fall [s].

    sqrt(2 h / g) without slider damping (0.2019 s for 0.2 m); slightly later with it.
    """
    import scipy.optimize

    scenario = config.scenario
    h, g = scenario.drop_height, scenario.gravity
    if h == 0.0:
        return 0.0
    if g == 0.0:
        return math.inf
    z0 = initial_slider_height(config.leg, scenario.initial_knee_angle, h)
    z_touch = z0 - h
    free = math.sqrt(2.0 * h / g)
    if config.leg.slider_damping == 0.0:
        return free
    return float(scipy.optimize.brentq(lambda t: float(slider_fall(config, t)[0]) - z_touch,
                                       0.0, 10.0 * free + 1.0, xtol=1e-12))


def flight_start_time(config: DropConfig) -> float:
    """When the step-by-step simulation starts: 0, or with fast_forward_flight the last control
    sample before both (predicted touchdown - margin) and the start of an active reflex [s]."""
    sim = config.simulation
    if not sim.fast_forward_flight:
        return 0.0
    start = predicted_touchdown_time(config) - sim.fast_forward_margin
    reflex = config.reflex
    if reflex.trigger == "time" and reflex.theta_r != 0.0 and reflex.t2 > reflex.t1:
        start = min(start, reflex.t1)
    start = min(start, config.scenario.horizon)
    period = config.controller.period
    k = math.floor(start / period + 1e-9)
    return max(0.0, k * period)


def _with_reflex(config: DropConfig, reflex) -> DropConfig:
    if reflex is None:
        return config
    config = copy.deepcopy(config)
    if isinstance(reflex, ReflexConfig):
        config.reflex = copy.deepcopy(reflex)
    else:
        t1, t2, theta_r = (float(x) for x in reflex)
        config.reflex.t1, config.reflex.t2, config.reflex.theta_r = t1, t2, theta_r
    return config


class DropSimulator:
    """A built drop diagram and its Simulator, reused for every trial of one structure."""

    def __init__(self, config: DropConfig, *, meshcat=None, visualization_period: float = 1 / 64):
        validate(config)
        self._key = structural_key(config)
        self.diagram, self.handles = make_drop_diagram(
            config, meshcat=meshcat, visualization_period=visualization_period)
        self.simulator = Simulator(self.diagram)
        self._slices = log_slices()

    @property
    def key(self) -> tuple:
        return self._key

    def set_trial(self, config: DropConfig, *, start_time: float = 0.0) -> None:
        """Resets the Context to the state of `config` at `start_time` in its closed-form fall
        (the release state for 0) and sets the trial's numeric parameters."""
        h = self.handles
        context = self.simulator.get_mutable_context()
        self.diagram.SetDefaultContext(context)
        context.SetTime(start_time)
        plant_context = h.plant.GetMyMutableContextFromRoot(context)

        def params(system, vector):
            system.GetMyMutableContextFromRoot(context).get_mutable_numeric_parameter(
                system.params_index()).SetFromVector(vector)

        params(h.motor, motor_params_vector(config.motor))
        params(h.transmission, transmission_params_vector(config.transmission))
        params(h.controller, controller_params_vector(config.controller, config.motor))
        params(h.reflex, reflex_params_vector(config.reflex))

        scenario, leg = config.scenario, config.leg
        q_knee = scenario.initial_knee_angle
        h.knee.set_angle(plant_context, q_knee)
        h.hip.set_angle(plant_context, initial_hip_angle(leg, q_knee))
        z, zdot = slider_fall(config, start_time)
        h.slider.set_translation(plant_context, float(z))
        h.slider.set_translation_rate(plant_context, float(zdot))
        transmission_context = h.transmission.GetMyMutableContextFromRoot(context)
        transmission_context.get_mutable_discrete_state(0).SetFromVector(
            [config.transmission.gear_ratio * q_knee, 0.0])
        h.logger.FindMutableLog(context).Clear()

    def run(self, config: DropConfig) -> DropResult:
        """Simulates one drop of `config` (validated) and returns its result."""
        import time

        validate(config)
        if structural_key(config) != self._key:
            raise ValueError("DropSimulator.run: config differs in its structural part "
                             "(leg, ground, time steps); use simulate_drop()")
        start_time = flight_start_time(config)
        self.set_trial(config, start_time=start_time)
        start = time.perf_counter()
        reason = ""
        try:
            self.simulator.Initialize()
            self.simulator.AdvanceTo(config.scenario.horizon)
        except RuntimeError as err:  # e.g. a solver failure
            reason = f"simulator error: {err}"
        wall = time.perf_counter() - start
        series = self._series(config, start_time)
        metrics = compute_metrics(series, config, failure=reason)
        return DropResult(config=config, series=series, metrics=metrics, wall_time=wall)

    def _series(self, config: DropConfig, start_time: float) -> DropTimeSeries:
        log = self.handles.logger.FindLog(self.simulator.get_context())
        t, data = log.sample_times().copy(), log.data().copy()
        s = self._slices
        if start_time > 0.0:
            t, data = self._prepend_flight(config, t, data)
        z, q_hip, q_knee, zdot, qdot_hip, qdot_knee = data[s["plant_state"]]
        del zdot, qdot_hip
        leg, N = config.leg, config.transmission.gear_ratio
        x_foot, z_foot = FootKinematics(leg.thigh_length, leg.shank_length).foot_offset(
            q_hip, q_knee)
        theta_m, omega_m = data[s["motor_state"]]
        ctrl = data[s["controller_state"]]
        fields = ControllerState._fields
        current = data[s["current"]][0]
        grf = data[s["ground_reaction_force"]]
        return DropTimeSeries(
            time=t, slider_height=z, foot_clearance=z + z_foot - leg.foot_radius, foot_x=x_foot,
            hip_angle=q_hip, knee_angle=q_knee, knee_velocity=qdot_knee,
            motor_angle=theta_m / N, motor_velocity=omega_m / N,
            link_torque=data[s["link_torque"]][0],
            deflection_torque=data[s["deflection_torque"]][0],
            motor_torque_reflected=N * config.motor.torque_constant * current,
            current=current, voltage=ctrl[fields.index("voltage")],
            voltage_saturated=ctrl[fields.index("saturated")],
            torque_reference=ctrl[fields.index("torque_reference")],
            reflex=data[s["reflex"]][0],
            pulse=_pulse_series(t, config, data[s["detection_time"]][0]),
            detection_time=data[s["detection_time"]][0],
            grf_normal=grf[1], grf_tangential=grf[0])


    def _prepend_flight(self, config: DropConfig, t: np.ndarray, data: np.ndarray):
        """Adds the closed-form fall before the first logged sample, on the same time grid."""
        period = config.simulation.log_period
        first = t[0] if t.size else config.scenario.horizon
        n = int(round(first / period))
        t_pre = np.arange(n) * period
        t_pre = t_pre[t_pre < first - 1e-12]
        pre = np.zeros((data.shape[0], t_pre.size))
        s = self._slices
        q_knee = config.scenario.initial_knee_angle
        z, zdot = slider_fall(config, t_pre)
        state = pre[s["plant_state"]]
        state[0], state[1], state[2], state[3] = (z, initial_hip_angle(config.leg, q_knee),
                                                  q_knee, zdot)
        pre[s["plant_state"]] = state
        pre[s["motor_state"].start] = config.transmission.gear_ratio * q_knee
        pre[s["controller_state"].start + 2] = -1.0  # no sample taken
        pre[s["detection_time"].start] = 0.0 if config.reflex.trigger == "time" else -1.0
        return np.concatenate([t_pre, t]), np.concatenate([pre, data], axis=1)


def _pulse_series(t: np.ndarray, config: DropConfig, detection_time: np.ndarray) -> np.ndarray:
    """The ideal reflex pulse on the logged time grid (from the logged time origin)."""
    r = config.reflex
    since = t - detection_time
    on = (detection_time >= 0.0) & (since >= r.t1) & (since < r.t2)
    return np.where(on, r.theta_r, 0.0)


def compute_metrics(series: DropTimeSeries, config: DropConfig, *,
                    failure: str = "") -> DropMetrics:
    """The metrics of a drop from its time series (see `DropMetrics`)."""
    t = series.time
    reasons = [failure] if failure else []
    finite = all(np.all(np.isfinite(v)) for v in series.as_dict().values())
    if not finite:
        reasons.append("non-finite values in the simulation (diverged)")
    clearance = series.foot_clearance
    below = np.flatnonzero(clearance <= 0.0)
    if below.size and below[0] > 0:
        k = below[0]
        c0, c1 = clearance[k - 1], clearance[k]
        impact = float(t[k - 1] + (t[k] - t[k - 1]) * c0 / (c0 - c1))
    elif below.size:
        impact = float(t[0])
    else:
        impact = math.nan
        reasons.append("no touchdown within the horizon")
    abs_tau = np.abs(series.link_torque)
    k_peak = int(np.nanargmax(abs_tau)) if finite and abs_tau.size else 0
    peak_tau = float(abs_tau[k_peak]) if abs_tau.size else math.nan
    if math.isfinite(impact):
        window = (t >= impact) & (t <= impact + 0.1)
        after = t >= impact
        peak_100 = float(np.max(series.grf_normal[window])) if window.any() else 0.0
        k_imp = min(int(np.searchsorted(t, impact)), t.size - 1)
        slip = float(np.max(np.abs(series.foot_x[after] - series.foot_x[k_imp])))
    else:
        peak_100, slip = math.nan, math.nan
    touchdown = _touchdown_force(series, config, impact)
    sampled_peak = float(np.max(series.grf_normal)) if series.grf_normal.size else math.nan
    peak_grf = max(sampled_peak, touchdown) if math.isfinite(touchdown) else sampled_peak
    if math.isfinite(touchdown) and math.isfinite(peak_100):
        peak_100 = max(peak_100, touchdown)
    penetration = float(max(0.0, -np.min(clearance))) if clearance.size else 0.0
    if penetration > MAX_GROUND_COMPRESSION:
        reasons.append(f"foot penetrated {penetration * 1e3:.1f} mm into the ground "
                       f"(more than the {MAX_GROUND_COMPRESSION * 1e3:.0f} mm the ground law "
                       "is valid for)")
    leg = config.leg
    margin = 1e-3
    knee_at_limit = bool(np.any(series.knee_angle <= leg.knee_lower_limit + margin)
                         or np.any(series.knee_angle >= leg.knee_upper_limit - margin))
    knee_height = series.slider_height - leg.thigh_length * np.cos(series.hip_angle)
    other_contact = bool(np.any(series.slider_height < 0.5 * BASE_BOX_SIZE[2] + 1e-3)
                         or np.any(knee_height < KNEE_SPHERE_RADIUS + 1e-3))
    failed = bool(reasons)
    reward = 0.0 if failed else math.exp(-config.reward.scale * peak_tau)
    return DropMetrics(
        impact_time=impact,
        peak_grf=peak_grf,
        peak_grf_100ms=peak_100,
        peak_link_torque=peak_tau,
        peak_link_torque_time_after_impact=float(t[k_peak] - impact) if t.size else math.nan,
        peak_motor_torque_reflected=float(np.max(np.abs(series.motor_torque_reflected))),
        peak_current=float(np.max(np.abs(series.current))),
        min_knee_angle=float(np.min(series.knee_angle)),
        max_knee_angle=float(np.max(series.knee_angle)),
        voltage_saturation_fraction=float(np.mean(series.voltage_saturated > 0.5)),
        foot_slip=slip, max_penetration=penetration, knee_at_limit=knee_at_limit,
        other_contact=other_contact, reward=reward, failed=failed, reason="; ".join(reasons),
        touchdown_grf=touchdown, sampled_peak_grf=sampled_peak)


def _touchdown_force(series: DropTimeSeries, config: DropConfig, impact: float) -> float:
    """D * (downward foot speed at touchdown) [N] for the point-contact ground; nan otherwise.

    The foot's vertical speed is zdot + d/dt (foot offset below the hip), extrapolated linearly
    from the last two samples before touchdown (the flight is smooth there).
    """
    if config.ground.contact_model != "point" or not math.isfinite(impact):
        return math.nan
    t = series.time
    k = int(np.searchsorted(t, impact))  # first sample at or after touchdown
    if k < 2:
        return math.nan
    speed = -np.gradient(series.foot_clearance[:k], t[:k])
    v0 = speed[-1] + (speed[-1] - speed[-2]) * (impact - t[k - 1]) / (t[k - 1] - t[k - 2])
    return float(config.ground.damping * max(v0, 0.0))


_SIMULATORS: dict[tuple, DropSimulator] = {}


def get_simulator(config: DropConfig) -> DropSimulator:
    """The process-wide `DropSimulator` for the structure of `config` (built on first use)."""
    key = structural_key(config)
    simulator = _SIMULATORS.get(key)
    if simulator is None:
        simulator = DropSimulator(config)
        _SIMULATORS[key] = simulator
    return simulator


def simulate_drop(config: DropConfig, reflex=None) -> DropResult:
    """Simulates one drop.

    Args:
        config: the trial (validated here).
        reflex: None (use config.reflex), a `ReflexConfig`, or (t1, t2, theta_r) in
            (s since release, s since release, rad > 0 = retraction).

    Returns:
        a `DropResult` with the time series, the metrics and the config actually used.
    """
    config = _with_reflex(config, reflex)
    validate(config)
    return get_simulator(config).run(config)
