"""The safety rule of one drop: the gearbox, the motor and the current against their limits.

    peak |tau| < safety.link_torque_limit          (the harmonic drive, 123 N m)
    peak |N Kt i| / N <= safety.motor_torque_limit (the motor, 1.53 N m motor side)
    peak |i| <= controller.current_limit           (the drive's current)
    the drop did not fail (diverged, did not settle, foot through the ground, no touchdown:
    `drake_hopleg.trial.metrics.PhysicsCheck`)

The drive rule (`DriveRule`, `ANSWER_DRIVE`, `DRIVE_RULE_TEXT`): which drive a result is computed
with, stated here once and named in every caption and result file (`drive_label`,
`drive_record`).  The paper's drive (`PAPER_DRIVE`) limits only the voltage; the current-limited
drive (`CURRENT_LIMITED_DRIVE`) also clamps the voltage so that |i| <= controller.current_limit,
which bounds N Kt i by construction.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass
from typing import Any

from drake_hopleg.scenario import ControllerConfig, SafetyConfig, Scenario

# The current clamp holds |i| at current_limit up to the control discretization, and
# current_limit * Kt = 1.5305 N m is a hair above 1.53 N m: a clamped drive must not read as a
# violation, so the motor checks allow this relative excess [-].
MOTOR_LIMIT_ALLOWANCE = 0.01


@dataclass(frozen=True)
class SafetyVerdict:
    """Whether one drop was safe, and why not.

    Attributes:
        safe: no violation.
        violations: one short text per violated limit (empty when safe).
        peak_link_torque: max |tau| [N m].
        peak_motor_torque: max |Kt i|, motor side [N m].
        peak_current: max |i| [A].
        voltage_saturation_fraction: fraction of samples with the voltage at its clamp [-].
        link_torque_limit, motor_torque_limit, current_limit: the limits checked [N m, N m
            motor side, A].
    """

    safe: bool
    violations: tuple[str, ...]
    peak_link_torque: float
    peak_motor_torque: float
    peak_current: float
    voltage_saturation_fraction: float
    link_torque_limit: float = float("nan")
    motor_torque_limit: float = float("nan")
    current_limit: float = float("nan")

    def margins(self) -> dict[str, float]:
        """The relative margin of each limit, 1 - peak / limit [-]: > 0 inside, < 0 over."""
        return {"link_torque": 1.0 - self.peak_link_torque / self.link_torque_limit,
                "motor_torque": 1.0 - self.peak_motor_torque / self.motor_torque_limit,
                "current": 1.0 - self.peak_current / self.current_limit}

    def excess(self) -> dict[str, float]:
        """The relative excess of each limit, max(0, peak / limit - 1) [-]: 0 inside."""
        return {name: max(0.0, -margin) for name, margin in self.margins().items()}

    @property
    def violation(self) -> float:
        """The summed relative excess of the three limits [-] (0 when every peak is inside;
        NaN peaks count as infinitely far outside)."""
        values = list(self.excess().values())
        return float("inf") if any(v != v for v in values) else float(sum(values))

    @property
    def drive_inside(self) -> bool:
        """Both drive limits (motor torque and current) hold, with `MOTOR_LIMIT_ALLOWANCE`."""
        allowance = 1.0 + MOTOR_LIMIT_ALLOWANCE
        return bool(self.peak_motor_torque <= self.motor_torque_limit * allowance
                    and self.peak_current <= self.current_limit * allowance)

    def as_dict(self) -> dict[str, Any]:
        """Peaks, limits and margins of the three limits, the verdict and its reasons."""
        return {"safe": self.safe, "violations": list(self.violations),
                "peak_link_torque": self.peak_link_torque,
                "link_torque_limit": self.link_torque_limit,
                "peak_motor_torque": self.peak_motor_torque,
                "motor_torque_limit": self.motor_torque_limit,
                "peak_current": self.peak_current, "current_limit": self.current_limit,
                "margins": self.margins(),
                "voltage_saturation_fraction": self.voltage_saturation_fraction}

    def table(self, gear_ratio: float) -> str:
        """Lines for people: each limit's peak, limit and margin (motor torque at the link)."""
        rows = [("link torque tau*", self.peak_link_torque, self.link_torque_limit, "N m"),
                ("motor torque N Kt i at the link", gear_ratio * self.peak_motor_torque,
                 gear_ratio * self.motor_torque_limit, "N m"),
                ("current", self.peak_current, self.current_limit, "A")]
        margins = list(self.margins().values())
        lines = [f"{'drive limits':<36} {'peak':>10} {'limit':>10}       {'margin':>7}"]
        lines += [f"  {name:<34} {peak:>10.4g} {limit:>10.4g} {unit:<5} {100 * margin:>+6.0f} %"
                  for (name, peak, limit, unit), margin in zip(rows, margins, strict=True)]
        lines.append(f"{'safe landing':<36} {'yes' if self.safe else 'no':>10} "
                     + "; ".join(self.violations))
        return "\n".join(lines)


def safety_check(result: Any, config: Scenario) -> SafetyVerdict:
    """Checks one drop (`DropResult`) against the safety limits of `config` (module doc).

    The motor checks allow `MOTOR_LIMIT_ALLOWANCE` of relative excess (a clamped current sits at
    its limit); the link-torque check is strict (peak < limit).
    """
    m = result.metrics
    N = config.transmission.gear_ratio
    motor_torque = float(m.peak_motor_torque_reflected) / N
    allowance = 1.0 + MOTOR_LIMIT_ALLOWANCE
    violations = []
    if m.failed:
        violations.append(f"failed: {m.reason}")
    tau_limit = config.safety.link_torque_limit
    if not float(m.peak_link_torque) < tau_limit:
        violations.append(f"link torque {m.peak_link_torque:.1f} >= {tau_limit:g} N m")
    motor_limit = config.safety.motor_torque_limit
    if not motor_torque <= motor_limit * allowance:
        violations.append(f"motor torque {motor_torque:.3f} > {motor_limit:g} N m")
    current_limit = config.controller.current_limit
    if not float(m.peak_current) <= current_limit * allowance:
        violations.append(f"current {m.peak_current:.1f} > {current_limit:g} A")
    return SafetyVerdict(
        safe=not violations, violations=tuple(violations),
        peak_link_torque=float(m.peak_link_torque), peak_motor_torque=motor_torque,
        peak_current=float(m.peak_current),
        voltage_saturation_fraction=float(m.voltage_saturation_fraction),
        link_torque_limit=tau_limit, motor_torque_limit=motor_limit,
        current_limit=current_limit)


def is_safe(result: Any, config: Scenario) -> bool:
    """True when the drop `result` of `config` violates no safety limit (`safety_check`)."""
    return safety_check(result, config).safe


def motor_limit_at_link(config: Scenario) -> float:
    """The motor's peak torque seen at the link, N tau_m,max [N m]."""
    return config.transmission.gear_ratio * config.safety.motor_torque_limit


@dataclass(frozen=True)
class DriveRule:
    """A motor drive: whether the controller clamps the current (`controller.current_limit`).

    Attributes:
        name: a short name for tables and files ("unlimited", "current-limited").
        current_limit_enabled: the value of controller.current_limit_enabled it sets.
        description: one line for captions.
    """

    name: str
    current_limit_enabled: bool
    description: str

    @property
    def override(self) -> str:
        """This drive as a ``--set`` override (put first: later overrides win)."""
        return f"controller.current_limit_enabled={str(self.current_limit_enabled).lower()}"

    def applied_to(self, config: Scenario) -> Scenario:
        """A copy of `config` with this drive."""
        out = copy.deepcopy(config)
        out.controller.current_limit_enabled = self.current_limit_enabled
        return out


PAPER_DRIVE = DriveRule(
    "unlimited", False,
    "the paper's drive: the voltage saturates at controller.voltage_limit, the current is not "
    "limited")
CURRENT_LIMITED_DRIVE = DriveRule(
    "current-limited", True,
    "a real drive: the voltage is also clamped so that |i| <= controller.current_limit, which "
    "bounds N Kt i by construction")
DRIVES = (PAPER_DRIVE, CURRENT_LIMITED_DRIVE)

# THE drive rule: the drive of the answer (the report's summary, the claims) and of the
# envelope.  The reproductions of Figs. 7-9 keep the paper's drive, with the drive-protecting
# result (the `drive` stage) stated beside them.
ANSWER_DRIVE = CURRENT_LIMITED_DRIVE
DRIVE_RULE_TEXT = (
    "Drive rule: the answer (summary, claims) and the envelope use the current-limited drive "
    f"(|i| <= controller.current_limit = {ControllerConfig().current_limit:g} A, so N Kt i "
    f"stays within N x {SafetyConfig().motor_torque_limit:g} N m by construction); Figs. 7-9 "
    "keep the paper's unlimited drive.  Reason: with the unlimited "
    "drive the torque loop saturates the voltage at touchdown and at the reflex's edges, so the "
    "current exceeds the motor's limit on every landing, and the drive-protecting search (the "
    "three limits as constraints) finds no reflex that keeps it inside (`drive` stage); a real "
    "drive limits its current.")


def drive_of(config: Scenario) -> DriveRule:
    """The `DriveRule` a configuration runs with."""
    return CURRENT_LIMITED_DRIVE if config.controller.current_limit_enabled else PAPER_DRIVE


def drive_label(config: Scenario) -> str:
    """The drive of `config` for a caption, e.g. "drive: current-limited (|i| <= 17.9 A)"."""
    if config.controller.current_limit_enabled:
        return f"drive: current-limited (|i| <= {config.controller.current_limit:g} A)"
    return (f"drive: unlimited, the paper's (|V| <= {config.controller.voltage_limit:g} V, "
            "current not limited)")


def drive_record(config: Scenario) -> dict[str, Any]:
    """The drive of `config` for a result file: name, label, current limit and the rule."""
    return {"drive": drive_of(config).name, "drive_label": drive_label(config),
            "current_limit_enabled": bool(config.controller.current_limit_enabled),
            "current_limit": config.controller.current_limit,
            "answer_drive": ANSWER_DRIVE.name, "drive_rule": DRIVE_RULE_TEXT}
