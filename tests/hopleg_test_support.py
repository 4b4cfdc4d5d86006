"""Helpers shared by several test modules (imported by name: pytest puts tests/ on the path)."""

from __future__ import annotations

import math
import os
from pathlib import Path

import pytest

from drake_hopleg.trial.metrics import DropMetrics

CHROMIUM = Path("/usr/bin/chromium")
IN_CI = os.environ.get("CI", "").lower() in ("1", "true", "yes")


def browser_or_skip() -> Path:
    """The headless browser; skips without one, fails under CI=true (where .ci/run installs it)."""
    if CHROMIUM.is_file():
        return CHROMIUM
    if IN_CI:
        pytest.fail(f"CI=true but there is no browser at {CHROMIUM}")
    pytest.skip(f"no browser at {CHROMIUM}")


def synthetic_metrics(peak: float, impact: float = 0.203) -> DropMetrics:
    """The metrics of a clean landing with peak link torque `peak` [N m] and the paper's reward."""
    return DropMetrics(impact_time=impact, peak_grf=1100.0, peak_grf_100ms=1100.0,
                       peak_link_torque=peak, peak_link_torque_time_after_impact=0.02,
                       peak_motor_torque_reflected=300.0, peak_current=20.0,
                       min_knee_angle=1.5, max_knee_angle=1.9, voltage_saturation_fraction=0.0,
                       foot_slip=0.0, max_penetration=0.001, knee_at_limit=False,
                       other_contact=False, reward=math.exp(-1e-3 * peak), failed=False,
                       reason="")
