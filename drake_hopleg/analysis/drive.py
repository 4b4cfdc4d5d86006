"""Where and why a drop overdrives the motor: the peak current, its phase and its cause.

The reflected motor torque N Kt i is proportional to the current, so both peak at one sample.
The current obeys eq. (3), L di/dt = V - Ke N dq_m/dt - R i (q_m = theta_m / N, knee units).
Its time constant L / R is 0.7 ms, so at a peak (di/dt = 0) the current splits exactly into

    i = V / R  -  Ke N dq_m/dt / R  -  (L / R) di/dt
        resistive   back-EMF           inductive (0 at the exact peak, small at a sample)

`drive_peak` reports each part's share of the peak (signed: > 0 adds to it), the voltage and
whether it sat at its limit, and the phase the peak falls in (`PHASES`): before touchdown, at
touchdown (within `TOUCHDOWN_WINDOW` after it), at the reflex's onset or end (within
`EDGE_WINDOW` of the edge of its pulse), or later.  `over_limit_time` sums the time the current
spends over a limit in each phase.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from drake_hopleg.scenario import Scenario

TOUCHDOWN_WINDOW = 0.030  # s after touchdown that count as "touchdown" (the impact transient)
EDGE_WINDOW = 0.010  # s either side of an edge of the reflex pulse that count as that edge
BEFORE, TOUCHDOWN, ONSET, END, LATER = ("before touchdown", "touchdown", "reflex onset",
                                        "reflex end", "later")
PHASES = (BEFORE, TOUCHDOWN, ONSET, END, LATER)


def reflex_edges(series: Any) -> tuple[float, float]:
    """(onset, end) of the reflex pulse [s since release]: the first and last samples where the
    ideal pulse is non-zero; (nan, nan) without a reflex."""
    active = np.flatnonzero(np.abs(np.asarray(series.pulse)) > 0.0)
    if active.size == 0:
        return math.nan, math.nan
    return float(series.time[active[0]]), float(series.time[active[-1]])


def phase_of(t: float, *, impact: float, edges: tuple[float, float]) -> str:
    """The phase (`PHASES`) of time `t` [s]: a reflex edge within EDGE_WINDOW wins, then
    before touchdown, touchdown (within TOUCHDOWN_WINDOW after it), later."""
    onset, end = edges
    if math.isfinite(onset) and abs(t - onset) <= EDGE_WINDOW:
        return ONSET
    if math.isfinite(end) and abs(t - end) <= EDGE_WINDOW:
        return END
    if not math.isfinite(impact) or t < impact:
        return BEFORE
    if t <= impact + TOUCHDOWN_WINDOW:
        return TOUCHDOWN
    return LATER


@dataclass(frozen=True)
class DrivePeak:
    """The peak |i| of one drop and what drove it.

    Attributes:
        time: when [s since release].
        after_impact: time - touchdown [s] (negative: before).
        phase: one of `PHASES`.
        current: |i| at the peak [A].
        motor_torque_at_link: |N Kt i| at the peak [N m].
        voltage: the held voltage [V].
        voltage_saturated: the voltage sat at its limit.
        resistive_share, back_emf_share, inductive_share: each part of i (module doc) over i
            [-]; they sum to 1.
        cause: one line naming the dominant part.
    """

    time: float
    after_impact: float
    phase: str
    current: float
    motor_torque_at_link: float
    voltage: float
    voltage_saturated: bool
    resistive_share: float
    back_emf_share: float
    inductive_share: float
    cause: str

    def as_dict(self) -> dict[str, Any]:
        return asdict(self)


def drive_peak(result: Any, config: Scenario) -> DrivePeak:
    """The peak current of the drop `result` (`DropResult`) of `config` and its cause."""
    s, m = result.series, result.metrics
    motor, n = config.motor, config.transmission.gear_ratio
    k = int(np.argmax(np.abs(s.current)))
    i, v = float(s.current[k]), float(s.voltage[k])
    emf = motor.back_emf_constant * n * float(s.motor_velocity[k])
    resistive, back_emf = v / motor.resistance, -emf / motor.resistance
    inductive = i - resistive - back_emf
    shares = [x / i if i != 0.0 else math.nan for x in (resistive, back_emf, inductive)]
    saturated = bool(s.voltage_saturated[k] > 0.5)
    t = float(s.time[k])
    impact = float(m.impact_time)
    control = config.controller
    if control.current_limit_enabled and abs(i) >= 0.98 * control.current_limit:
        cause = (f"held at the current limit {control.current_limit:g} A by the clamp "
                 f"(voltage {v:+.1f} V, back-EMF {-emf:+.1f} V)")
    elif shares[0] >= shares[1]:
        cause = (f"the voltage {'at its limit' if saturated else 'of the torque loop'} "
                 f"({v:+.1f} V) over the winding: V/R is {100 * shares[0]:.0f} %")
    else:
        cause = (f"the back-EMF of the rotor driven by the leg ({-emf:+.1f} V): "
                 f"{100 * shares[1]:.0f} %, the voltage {100 * shares[0]:.0f} %")
    return DrivePeak(
        time=t, after_impact=t - impact,
        phase=phase_of(t, impact=impact, edges=reflex_edges(s)),
        current=abs(i), motor_torque_at_link=abs(float(s.motor_torque_reflected[k])),
        voltage=v, voltage_saturated=saturated, resistive_share=shares[0],
        back_emf_share=shares[1], inductive_share=shares[2], cause=cause)


def over_limit_time(result: Any, limit: float) -> dict[str, float]:
    """The time the current spends over `limit` [A] in each phase ({phase: s}, every phase)."""
    s, m = result.series, result.metrics
    edges = reflex_edges(s)
    dt = np.diff(s.time, append=s.time[-1]) if s.time.size else np.zeros(0)
    totals = dict.fromkeys(PHASES, 0.0)
    for k in np.flatnonzero(np.abs(s.current) > limit):
        totals[phase_of(float(s.time[k]), impact=float(m.impact_time), edges=edges)] += \
            float(dt[k])
    return totals
