"""What a drop trial returns: its time series, its metrics (`compute_metrics`) and the result."""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from drake_hopleg.model.ground import MAX_GROUND_COMPRESSION
from drake_hopleg.model.kinematics import (
    BASE_BOX_SIZE,
    KNEE_SPHERE_RADIUS,
)
from drake_hopleg.results import json_clean
from drake_hopleg.scenario import Scenario

# Thresholds of the validity checks.
CONTACT_FORCE_THRESHOLD = 1e-6  # N: a normal force above this is contact

# Physical validity (`PhysicsCheck`): a drop whose numbers no physical leg with this drive can
# produce, or whose drive does not settle, is failed, whatever its torque.  Measured on 1,931
# normal drops (200 random reflexes of the learning box for both cases, fast and accurate; heights
# 0-0.8 m with and without reflexes; the envelope's Kh x impedance grid at 0.05-0.8 m with and
# without reflexes): stored energy at most 0.23 of the budget, current at most 0.20 of its bound,
# at most 2 limit reversals; diverged trials store 3e3-3e4 times the budget.
#
# The energy stored in the drive (rotor, torsion bar, winding) may exceed what the fall and the
# drive can supply by at most this factor [-] (the zero-order-hold voltage and the 1 ms steps
# may add a little energy; a divergence adds orders of magnitude).
ENERGY_MARGIN = 2.0
# The drive's limit cycle: the voltage swinging between its two limits at least this many times
# [-] within the quiet part of the run (below), which no normal drop does (at most 2 reversals
# measured there; a limit cycle reverses every 5-30 ms).
LIMIT_CYCLE_REVERSALS = 4
# The quiet part of a run is every time at least this long after the latest excitation (the
# release, the first touchdown, an edge of the reflex pulse) [s]: the drive's transients after
# an excitation are over by then (an impact reverses the saturated voltage up to twice within
# 0.1 s; a retraction saturates it in one direction).
TRANSIENT_TIME = 0.1
# A voltage this close to its limit (relative) counts as at the limit [-].
VOLTAGE_LIMIT_TOLERANCE = 1e-6
# The knee at rest at the end of a long run: RMS knee velocity over the last SETTLE_WINDOW [s]
# below SETTLE_RMS_LIMIT [rad/s] (the numbers of `drake_hopleg.envelope.point.settles`, so the
# two agree), checked when the window starts at least TRANSIENT_SETTLE_TIME [s] after the last
# excitation (a landing takes about 0.5 s to come to rest; the envelope's 2 cm settle test
# leaves 0.94 s).
SETTLE_WINDOW = 0.5
SETTLE_RMS_LIMIT = 0.05
TRANSIENT_SETTLE_TIME = 0.5


@dataclass
class DropTimeSeries:
    """Time series of one drop, sampled at the log period (>= 1 kHz), SI units.

    Signs as in `drake_hopleg.scenario`: flexion positive, link torque positive towards flexion,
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
    fidelity: str = ""  # simulation.fidelity of the trial ("accurate" or "fast")
    # The physical-validity numbers (`physics_failures`):
    energy_budget: float = math.nan  # what the fall and the drive can supply [J]
    peak_stored_energy: float = math.nan  # max energy in rotor + torsion bar + winding [J]
    current_bound: float = math.nan  # the largest current the drive can carry [A]
    limit_reversals: int = 0  # voltage reversals between its limits in the quiet part [-]
    settle_rms_knee_velocity: float = math.nan  # over the last SETTLE_WINDOW; nan: too short
    # The foot on the ground after impact (`foot_traction`).  foot_slip above is the foot's whole
    # x travel, flight phases of a bounce included; ground_slip is its travel while in contact.
    peak_tangential_grf: float = math.nan  # max |F_x| after impact [N]
    peak_friction_ratio: float = math.nan  # max |F_x| / (mu F_z) in contact [-]; 1: sliding
    ground_slip: float = math.nan  # x travel of the foot while in contact [m]
    sliding_time: float = math.nan  # time in contact on the friction cone (SLIDING_RATIO) [s]

    def as_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


@dataclass
class DropResult:
    """What `simulate_drop` returns."""

    config: Scenario
    series: DropTimeSeries
    metrics: DropMetrics
    wall_time: float = field(default=0.0)  # s spent in the simulator
    fidelity: str = ""  # simulation.fidelity it was simulated at
    stages: tuple = ()  # the trial's `drake_hopleg.trial.simulate.Stage`s (time step per span)


def compute_metrics(series: DropTimeSeries, config: Scenario, *,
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
    physics = PhysicsCheck.of(series, config, impact=impact) if finite and t.size else None
    if physics is not None:
        reasons.extend(physics.failures())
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
        touchdown_grf=touchdown, sampled_peak_grf=sampled_peak,
        fidelity=config.simulation.fidelity,
        **foot_traction(series, config, impact),
        **(physics.as_metrics() if physics is not None else {}))


# The foot slides (Coulomb) where |F_x| reaches SLIDING_RATIO of mu F_z; the ratio is taken where
# the normal force is at least FRICTION_MIN_NORMAL [N] (near lift-off both forces vanish and
# their ratio is noise).  A sticking foot still creeps a little (SAP's regularized friction:
# about 1 mm over a landing), which ground_slip includes.
SLIDING_RATIO = 0.99
FRICTION_MIN_NORMAL = 10.0


def foot_traction(series: DropTimeSeries, config: Scenario, impact: float) -> dict[str, float]:
    """The foot's traction after `impact` [s] (NaN without an impact): the peak tangential
    force |F_x| [N]; the peak friction ratio |F_x| / (mu F_z) [-] (1 = on the Coulomb cone);
    the foot's x travel while in contact, the sum of |dx| over consecutive contact samples [m];
    and the time in contact on the cone (ratio >= SLIDING_RATIO) [s]."""
    t = series.time
    if not math.isfinite(impact) or t.size < 2:
        return dict(peak_tangential_grf=math.nan, peak_friction_ratio=math.nan,
                    ground_slip=math.nan, sliding_time=math.nan)
    after = t >= impact
    f_t, f_n = np.abs(series.grf_tangential), series.grf_normal
    mu = config.ground.friction
    loaded = after & (f_n >= FRICTION_MIN_NORMAL)
    ratio = np.zeros_like(f_n)
    if mu > 0:
        ratio[loaded] = f_t[loaded] / (mu * f_n[loaded])
    contact = after & (f_n > CONTACT_FORCE_THRESHOLD)
    both = contact[1:] & contact[:-1]
    step = np.diff(t, append=t[-1])
    return dict(peak_tangential_grf=float(np.max(f_t[after])),
                peak_friction_ratio=float(np.max(ratio)) if mu > 0 else math.nan,
                ground_slip=float(np.sum(np.abs(np.diff(series.foot_x))[both])),
                sliding_time=float(np.sum(step[loaded & (ratio >= SLIDING_RATIO)])))


@dataclass(frozen=True)
class PhysicsCheck:
    """Whether the numbers of one drop are physically possible and settle (module constants).

    The energy budget of a drop is what the fall and the drive can supply [J]:

        E_budget = M g (z_0 + MAX_GROUND_COMPRESSION)   the whole leg falling from its release
                                                        height to the deepest valid penetration
                 + V_max^2 / (4 R) T                    the drive over the run of length T: a
                                                        winding R on a supply |v| <= V_max delivers
                                                        at most v i - R i^2 <= V_max^2 / (4 R)
                 + E_s(0)                               what is stored at release,

    and the drive stores E_s(t) = 1/2 J_m omega_m^2 + tau_s^2 / (2 K_h) + 1/2 L i^2 (rotor,
    torsion bar, winding): no physical drop has max E_s > E_budget.  The current of the exact
    zero-order-hold motor never exceeds (V_max + K_w omega_max) / R, with omega_max the fastest
    rotor the energy allows, sqrt(2 ENERGY_MARGIN E_budget / J_m).  Both fail a diverged trial
    (far beyond them) and never a normal one (below a quarter of them).

    Not settling: the drive in a limit cycle swings its voltage between +V_max and -V_max
    (`limit_reversals`, counted over the quiet part of the run: at least TRANSIENT_TIME after
    the release, the first touchdown and every reflex edge); a run long enough to judge (the
    SETTLE_WINDOW before the horizon starts at least TRANSIENT_SETTLE_TIME after the last
    excitation) must end with the knee at rest.

    Attributes:
        fall_energy: M g (z_0 + MAX_GROUND_COMPRESSION) [J].
        drive_energy: V_max^2 T / (4 R) [J].
        energy_budget: fall_energy + drive_energy + E_s(0) [J].
        peak_stored_energy: max_t E_s(t) [J].
        peak_current: max |i| [A].
        current_bound: (V_max + K_w omega_max) / R [A].
        voltage_limit: V_max [V].
        quiet_time: length of the quiet part of the run [s].
        limit_reversals: reversals of the voltage between its limits in the quiet part [-].
        settle_rms: RMS knee velocity over the last SETTLE_WINDOW [rad/s]; nan when the run is
            too short to judge.
    """

    fall_energy: float
    drive_energy: float
    energy_budget: float
    peak_stored_energy: float
    peak_current: float
    current_bound: float
    voltage_limit: float
    quiet_time: float
    limit_reversals: int
    settle_rms: float

    @classmethod
    def of(cls, series: DropTimeSeries, config: Scenario, *, impact: float) -> PhysicsCheck:
        """The check of a drop's (finite) time series; `impact` is its first touchdown [s]
        (nan if none)."""
        t = series.time
        leg, motor = config.leg, config.motor
        transmission, controller = config.transmission, config.controller
        mass = leg.base_mass + leg.thigh_mass + leg.shank_mass
        fall = mass * config.drop.gravity * (float(series.slider_height[0])
                                             + MAX_GROUND_COMPRESSION)
        v_max = controller.voltage_limit
        drive = v_max ** 2 / (4.0 * motor.resistance) * float(t[-1] - t[0])
        omega_m = transmission.gear_ratio * series.motor_velocity
        stored = (0.5 * transmission.rotor_inertia * omega_m ** 2
                  + series.deflection_torque ** 2 / (2.0 * transmission.stiffness)
                  + 0.5 * motor.inductance * series.current ** 2)
        budget = fall + drive + float(stored[0])
        omega_max = math.sqrt(2.0 * ENERGY_MARGIN * budget / transmission.rotor_inertia)
        current_bound = max(abs(float(series.current[0])),
                            (v_max + motor.back_emf_constant * omega_max) / motor.resistance)
        excitations = _excitations(series, impact)
        at_limit = np.abs(series.voltage) >= v_max * (1.0 - VOLTAGE_LIMIT_TOLERANCE)
        reversals, quiet_time = 0, 0.0
        for start, end in zip(excitations, [*excitations[1:], math.inf], strict=True):
            quiet = (t >= start + TRANSIENT_TIME) & (t < end)
            if quiet.any():
                quiet_time += float(t[quiet][-1] - t[quiet][0])
                signs = np.sign(series.voltage[quiet & at_limit])
                reversals += int(np.count_nonzero(signs[1:] != signs[:-1]))
        last = excitations[-1]
        horizon = config.drop.horizon
        settle_rms = math.nan
        if horizon - SETTLE_WINDOW >= last + TRANSIENT_SETTLE_TIME:
            late = t >= horizon - SETTLE_WINDOW
            settle_rms = float(np.sqrt(np.mean(series.knee_velocity[late] ** 2)))
        return cls(fall_energy=fall, drive_energy=drive, energy_budget=budget,
                   peak_stored_energy=float(np.max(stored)),
                   peak_current=float(np.max(np.abs(series.current))),
                   current_bound=current_bound, voltage_limit=v_max, quiet_time=quiet_time,
                   limit_reversals=reversals, settle_rms=settle_rms)

    def failures(self) -> list[str]:
        """One text per violated criterion (empty for a physical drop that settles)."""
        out = []
        if self.peak_stored_energy > ENERGY_MARGIN * self.energy_budget:
            out.append(f"diverged: the drive stored {self.peak_stored_energy:.3g} J, more than "
                       f"{ENERGY_MARGIN:g} x the {self.energy_budget:.3g} J the fall and the "
                       "drive can supply")
        if self.peak_current > self.current_bound:
            out.append(f"diverged: current {self.peak_current:.4g} A beyond the "
                       f"{self.current_bound:.4g} A this drive can carry")
        if self.limit_reversals >= LIMIT_CYCLE_REVERSALS:
            out.append(f"did not settle: the voltage swung between its limits +/-"
                       f"{self.voltage_limit:g} V {self.limit_reversals} times in the "
                       f"{self.quiet_time:.3f} s without a touchdown or reflex edge (a limit "
                       "cycle)")
        if self.settle_rms >= SETTLE_RMS_LIMIT:
            out.append(f"did not settle: RMS knee velocity {self.settle_rms:.3g} rad/s over the "
                       f"last {SETTLE_WINDOW:g} s (at rest: < {SETTLE_RMS_LIMIT:g} rad/s)")
        return out

    def as_metrics(self) -> dict[str, Any]:
        """The `DropMetrics` fields of this check."""
        return dict(energy_budget=self.energy_budget,
                    peak_stored_energy=self.peak_stored_energy,
                    current_bound=self.current_bound, limit_reversals=self.limit_reversals,
                    settle_rms_knee_velocity=self.settle_rms)


def _excitations(series: DropTimeSeries, impact: float) -> list[float]:
    """The sorted times that excite the drive [s since release]: the start of the series, the
    first touchdown `impact` (if any) and every edge of the reflex pulse.  Later touchdowns are
    not excitations: a leg in a limit cycle hops, and a normal bounce is part of its landing."""
    t = series.time
    times = {float(t[0])}
    if math.isfinite(impact):
        times.add(float(impact))
    edges = np.flatnonzero(series.pulse[1:] != series.pulse[:-1])
    times.update(float(x) for x in t[edges + 1])
    return sorted(times)


def _touchdown_force(series: DropTimeSeries, config: Scenario, impact: float) -> float:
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


def metrics_dict(metrics: DropMetrics) -> dict[str, Any]:
    """JSON-safe metrics."""
    return json_clean(metrics.as_dict())
