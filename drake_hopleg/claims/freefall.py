"""The free-fall checks F1-F4: the impact time the paper predicts from the drop height
(t = sqrt(2 h / g), Sec. V) against the touchdown of a drop simulated **from release**.

Every learning trial starts from the closed-form fall shortly before touchdown
(simulation.fast_forward_flight), so a check on such a trial would compare the closed form with
itself.  These checks switch the fast-forward off (`drake_hopleg.claims.evidence.
simulated_impact_times`): the whole flight runs through the plant, the slider's damping
included, so the simulated touchdown is an independent number.  They are arithmetic more than
claims, so they are counted apart (kind FREE_FALL_CHECK), each graded with its tolerance's
margin (`drake_hopleg.claims.verdicts.graded`).
"""

from __future__ import annotations

from collections.abc import Sequence

from drake_hopleg.claims.evidence import simulated_impact_times
from drake_hopleg.claims.verdicts import (
    FAIL,
    FREE_FALL_CHECK,
    NOT_STATED,
    PASS,
    ClaimRow,
    graded,
    milliseconds,
)
from drake_hopleg.scenario import Scenario
from drake_hopleg.trial.flight import free_fall_time

IMPACT_TIME_TOLERANCE = 0.002  # s: simulated vs closed-form impact time
SHIFT_TOLERANCE = 0.001  # s: simulated vs closed-form shift of the impact time
PAPER_SHIFT = 0.007  # s, Sec. V: a +/-0.01 m height error moves the 0.1 m impact by 7 ms
PAPER_IMPACT_TIMES = {0.1: "0.14 s"}  # the paper's one worked example (Sec. V)


def impact_time_row(height: float, simulated: float, gravity: float, *,
                    tolerance: float = IMPACT_TIME_TOLERANCE) -> ClaimRow:
    """F1/F2: the touchdown of a `height` [m] drop simulated from release [s] against
    sqrt(2 h / g), PASS within `tolerance` [s]."""
    closed = free_fall_time(height, gravity)
    ok = abs(simulated - closed) <= tolerance
    return ClaimRow(
        f"impact_time_{height:g}m", "V",
        "the landing time can be predicted from the initial drop height using x0 = 1/2 g t^2 "
        "... if x0 = 0.1, then t = 0.14 sec",
        f"first touchdown of a {height:g} m drop simulated from release (no closed-form "
        "flight) vs sqrt(2h/g) [s]",
        PAPER_IMPACT_TIMES.get(round(height, 6), NOT_STATED),
        f"simulated {simulated:.4f}, closed form {closed:.4f} "
        f"({1e3 * (simulated - closed):+.1f} ms)",
        PASS if ok else FAIL,
        (f"agrees within {milliseconds(tolerance)} (slider damping B_z delays the touchdown "
         "slightly)" if ok else f"differs by more than {milliseconds(tolerance)}"),
        dict(height=height, simulated=simulated, closed_form=closed, from_release=True),
        kind=FREE_FALL_CHECK)


def height_error_row(height: float, up: float, down: float, gravity: float, *,
                     height_error: float = 0.01,
                     tolerance: float = SHIFT_TOLERANCE) -> ClaimRow:
    """F3/F4: the shift of the simulated touchdown when the height is `height_error` [m] off
    (`up`, `down` [s]) against the closed form, PASS within `tolerance` [s] (and, for the
    paper's 0.1 m, within `tolerance` of its 7 ms)."""
    closed_up = free_fall_time(height + height_error, gravity) - free_fall_time(height, gravity)
    paper = abs(height - 0.1) < 1e-9
    ok = abs(up - closed_up) <= tolerance and (not paper or abs(up - PAPER_SHIFT) <= tolerance)
    return ClaimRow(
        f"height_error_{height:g}m", "V",
        "if the robot has a height estimation sensor with an accuracy of +/-0.01 m ... this "
        "results in an error of sqrt(0.22/9.81) - sqrt(0.2/9.81) = 7 ms",
        f"impact-time shift for a {height:g} m drop when the height is {height_error:+g} / "
        f"{-height_error:+g} m off: simulation from release vs closed form [ms]",
        "7 ms (the paper's formula is for 0.1 m)" if paper else NOT_STATED,
        f"+{1e3 * up:.1f} / -{1e3 * down:.1f} (closed form +{1e3 * closed_up:.1f})",
        PASS if ok else FAIL,
        ("matches" if ok else "does not match") + (
            "; the paper's 7 ms is the 0.1 m case" if paper else
            f"; at {height:g} m the same error gives only ~{1e3 * closed_up:.0f} ms"),
        dict(height=height, shift_up=up, shift_down=down, closed_form_up=closed_up,
             from_release=True),
        kind=FREE_FALL_CHECK)


def impact_time_rows(config: Scenario, *, heights: Sequence[float] = (0.1, 0.2),
                     height_error: float = 0.01) -> list[ClaimRow]:
    """F1-F4 for each height: the touchdown simulated from release vs t = sqrt(2h/g), and its
    shift for +/- `height_error` [m]; each graded with its tolerance's margin."""
    g = config.drop.gravity
    heights = tuple(heights)
    impacts = simulated_impact_times(
        config, [x for h in heights for x in (h, h + height_error, h - height_error)],
        from_release=True)
    rows = [graded(lambda t, h=h: impact_time_row(h, impacts[h], g, tolerance=t),
                   IMPACT_TIME_TOLERANCE, name="impact-time tolerance", fmt=milliseconds)
            for h in heights]
    for h in heights:
        up = impacts[h + height_error] - impacts[h]
        down = impacts[h] - impacts[h - height_error]
        rows.append(graded(
            lambda t, h=h, up=up, down=down: height_error_row(
                h, up, down, g, height_error=height_error, tolerance=t),
            SHIFT_TOLERANCE, name="shift tolerance", fmt=milliseconds))
    return rows
