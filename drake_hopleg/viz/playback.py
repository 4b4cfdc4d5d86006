"""Meshcat playback of one drop: the leg, its contact force, and its torques against the limits.

The drop is the very trial `simulate_drop` runs (same fidelity, same closed-form flight; the
simulator replays it on Meshcat afterwards, one frame per period from release), recorded into a
Meshcat animation: the leg (Drake's default visualizer), the ground reaction force
(ContactVisualizer, green arrow) and, to the right of the leg, a torque chart: |link torque| tau
(blue) and |reflected motor torque| N K_t i (orange) against time, each with its safety limit (thin
line of the same colour), a cursor that sweeps the chart in step with the leg and a dot riding each
trace, so one sees when the peak happens. Meshcat draws no text, so the chart's axes (time [s]
across, torque [N m] up) are named in the caption (`chart_axes_text`). The camera is orthographic
on the x-z plane (`Set2dRenderMode`). The reflex is a `drake_hopleg.landing.reflex.Reflex` (or
None: the scenario's own; the older (t1, t2, theta_r) tuple is still read).

`record_drop_html(config, reflex, path=...)` writes the recording as one self-contained HTML file
(`Meshcat.StaticHtml()`, three.js inlined: it opens offline).  The file plays in slow motion
(`SLOW_MOTION`, set through the Animations > default > timeScale control of the page) and carries a
caption with the case, the reflex and the peaks.
"""

from __future__ import annotations

import copy
import html
import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from drake_hopleg.landing.reflex import Reflex
from drake_hopleg.model.kinematics import initial_slider_height
from drake_hopleg.results import atomic_write_text
from drake_hopleg.scenario import Scenario, validate
from drake_hopleg.trial.safety import motor_limit_at_link

FRAMES_PER_SECOND = 250.0  # recorded frames per simulated second (the impact lasts ~20 ms)
SLOW_MOTION = 0.1  # playback speed of the saved HTML (1 = real time)
OVERLAY_PATH = "/hopleg_overlay"  # meshcat path of everything this module draws itself
# Torque chart, in world metres on the x-z plane (right of the leg).
CHART_X0, CHART_WIDTH = 0.45, 0.75
CHART_Z0, CHART_HEIGHT = 0.05, 0.55
CHART_Y = -0.2  # in front of the leg (the camera looks along +y)
LINK_COLOR = (0.12, 0.47, 0.71)
MOTOR_COLOR = (1.0, 0.50, 0.05)


@dataclass
class DropRecording:
    """What `record_drop` returns: the drop's result and the Meshcat that holds its recording."""

    result: Any  # drake_hopleg.trial.metrics.DropResult
    meshcat: Any  # pydrake.geometry.Meshcat
    frames: int  # recorded animation frames


ReflexLike = Reflex | Sequence[float] | None  # a Reflex, or the older (t1, t2, theta_r) form


def playback_config(config: Scenario, reflex: ReflexLike = None) -> Scenario:
    """A copy of `config` with `reflex` set (None keeps config.reflex; a (t1, t2, theta_r) tuple
    is read with `Reflex.of`): the trial that `simulate_drop` would run."""
    config = copy.deepcopy(config) if reflex is None else Reflex.of(reflex).applied_to(config)
    return validate(config)


def _rgba(color: tuple[float, float, float], alpha: float = 1.0):
    from pydrake.geometry import Rgba

    return Rgba(*color, alpha)


def chart_scale(result) -> float:
    """Metres of chart height per N m: the largest of the peaks and the limits fills 90 %."""
    config, metrics = result.config, result.metrics
    top = max(config.safety.link_torque_limit, motor_limit_at_link(config),
              float(np.nan_to_num(metrics.peak_link_torque)),
              float(np.nan_to_num(metrics.peak_motor_torque_reflected)), 1.0)
    return 0.9 * CHART_HEIGHT / top


def _draw_static(meshcat, result) -> None:
    """Ground, chart axes, the limits and the torque traces (drawn once, not animated)."""
    from pydrake.geometry import Box, Sphere
    from pydrake.math import RigidTransform

    config, series = result.config, result.series
    horizon = config.drop.horizon
    scale = chart_scale(result)
    meshcat.Delete(OVERLAY_PATH)
    # The ground is a half space, which Meshcat does not draw: a thin slab stands in for it.
    meshcat.SetObject(f"{OVERLAY_PATH}/ground", Box(6.0, 0.4, 0.02), _rgba((0.55, 0.45, 0.35)))
    meshcat.SetTransform(f"{OVERLAY_PATH}/ground", RigidTransform([0.0, 0.0, -0.01]))

    def x_of(t):
        return CHART_X0 + CHART_WIDTH * np.asarray(t) / horizon

    def line(name, xs, zs, color, width=2.0, alpha=1.0):
        vertices = np.vstack([xs, np.full_like(xs, CHART_Y), zs])
        meshcat.SetLine(f"{OVERLAY_PATH}/chart/{name}", vertices, line_width=width,
                        rgba=_rgba(color, alpha))

    edge = np.array([CHART_X0, CHART_X0 + CHART_WIDTH])
    line("time_axis", edge, np.full(2, CHART_Z0), (0.2, 0.2, 0.2))
    line("torque_axis", np.full(2, CHART_X0), np.array([CHART_Z0, CHART_Z0 + CHART_HEIGHT]),
         (0.2, 0.2, 0.2))
    line("link_limit", edge, np.full(2, CHART_Z0 + scale * config.safety.link_torque_limit),
         LINK_COLOR, width=1.0, alpha=0.6)
    line("motor_limit", edge, np.full(2, CHART_Z0 + scale * motor_limit_at_link(config)),
         MOTOR_COLOR, width=1.0, alpha=0.6)
    impact = result.metrics.impact_time
    if math.isfinite(impact):
        line("impact", np.full(2, x_of(impact)), np.array([CHART_Z0, CHART_Z0 + CHART_HEIGHT]),
             (0.5, 0.5, 0.5), width=1.0, alpha=0.5)
    line("link_torque", x_of(series.time), CHART_Z0 + scale * np.abs(series.link_torque),
         LINK_COLOR)
    line("motor_torque", x_of(series.time),
         CHART_Z0 + scale * np.abs(series.motor_torque_reflected), MOTOR_COLOR)
    cursor = np.vstack([np.zeros(2), np.zeros(2), [CHART_Z0, CHART_Z0 + CHART_HEIGHT]])
    meshcat.SetLine(f"{OVERLAY_PATH}/cursor/line", cursor, line_width=1.0,
                    rgba=_rgba((0.1, 0.1, 0.1)))
    meshcat.SetObject(f"{OVERLAY_PATH}/link_dot/sphere", Sphere(0.012), _rgba(LINK_COLOR))
    meshcat.SetObject(f"{OVERLAY_PATH}/motor_dot/sphere", Sphere(0.012), _rgba(MOTOR_COLOR))


def _animate_chart(meshcat, result, times: np.ndarray) -> None:
    """Records the cursor and the two dots at `times` [s]."""
    from pydrake.math import RigidTransform

    config, series = result.config, result.series
    scale = chart_scale(result)
    link = np.interp(times, series.time, np.abs(series.link_torque))
    motor = np.interp(times, series.time, np.abs(series.motor_torque_reflected))
    for t, tau, tau_m in zip(times, link, motor, strict=True):
        x = CHART_X0 + CHART_WIDTH * t / config.drop.horizon
        meshcat.SetTransform(f"{OVERLAY_PATH}/cursor", RigidTransform([x, CHART_Y, 0.0]),
                             float(t))
        meshcat.SetTransform(f"{OVERLAY_PATH}/link_dot",
                             RigidTransform([x, CHART_Y - 0.01, CHART_Z0 + scale * tau]), float(t))
        meshcat.SetTransform(f"{OVERLAY_PATH}/motor_dot",
                             RigidTransform([x, CHART_Y - 0.01, CHART_Z0 + scale * tau_m]),
                             float(t))


def _set_camera(meshcat, config: Scenario, *, aspect: float = 4.0 / 3.0) -> None:
    """Orthographic x-z view of the leg at release, the chart and room for the caption.

    Args:
        aspect: width / height of the view; the smaller extent is widened to it.
    """
    from pydrake.math import RigidTransform

    hip = initial_slider_height(config.leg, config.drop.initial_knee_angle,
                                config.drop.drop_height)
    x_left, x_right = -0.35, CHART_X0 + CHART_WIDTH + 0.1
    z_bottom, z_top = -0.08, max(hip + 0.12, CHART_Z0 + CHART_HEIGHT + 0.45)
    width, height = x_right - x_left, z_top - z_bottom
    if width < aspect * height:
        pad = 0.5 * (aspect * height - width)
        x_left, x_right = x_left - pad, x_right + pad
    else:
        z_top = z_bottom + width / aspect
    meshcat.Set2dRenderMode(X_WC=RigidTransform([0.0, -2.0, 0.0]), xmin=x_left, xmax=x_right,
                            ymin=z_bottom, ymax=z_top)


def record_drop(config: Scenario, reflex: ReflexLike = None, *, meshcat=None,
                frames_per_second: float = FRAMES_PER_SECOND) -> DropRecording:
    """Simulates one drop of `config` (exactly as `simulate_drop`) and records it on `meshcat`.

    Args:
        config: the trial.
        reflex: None (config.reflex), a `Reflex`, or (t1 [s], t2 [s], theta_r [rad]).
        meshcat: the Meshcat to record on; a new one on an ephemeral port when None.
        frames_per_second: recorded frames per simulated second.

    Returns:
        the drop's result (that of `simulate_drop` for the same config) and the Meshcat, whose
        recording is published (`PublishRecording`).
    """
    from pydrake.geometry import Meshcat

    from drake_hopleg.trial.simulate import DropSimulator

    if not frames_per_second > 0.0:
        raise ValueError(f"frames_per_second must be > 0, got {frames_per_second}")
    config = playback_config(config, reflex)
    if meshcat is None:
        meshcat = Meshcat(port=0)
    # One pass: the visualizers publish once per frame, and the recording keeps those frames.
    sim = DropSimulator(config, meshcat=meshcat, visualization_period=1.0 / frames_per_second)
    _set_camera(meshcat, config)
    meshcat.DeleteRecording()
    meshcat.StartRecording(frames_per_second=frames_per_second,
                           set_visualizations_while_recording=False)
    result = sim.run(config)  # a failed drop still shows what happened until the failure
    horizon = config.drop.horizon
    frame_times = np.arange(0.0, horizon + 0.5 / frames_per_second, 1.0 / frames_per_second)
    frame_times = frame_times[frame_times <= horizon + 1e-12]
    _animate_chart(meshcat, result, frame_times)
    meshcat.StopRecording()
    _draw_static(meshcat, result)  # the chart's traces need the whole drop
    recording = meshcat.get_mutable_recording()
    recording.set_loop_mode(recording.LoopMode.kLoopRepeat)
    recording.set_repetitions(1000)
    recording.set_clamp_when_finished(True)
    meshcat.PublishRecording()
    return DropRecording(result=result, meshcat=meshcat, frames=int(frame_times.size))


def describe(result, *, label: str = "") -> list[str]:
    """Caption lines: the case and its peaks (times in ms after impact)."""
    config, m = result.config, result.metrics
    reflex = Reflex.from_config(config)
    lines = [label or "drop"]
    lines.append(f"drop height {config.drop.drop_height:g} m, K_h "
                 f"{config.transmission.stiffness:g} N m/rad, K_p "
                 f"{config.controller.position_stiffness:g} N m/rad")
    if reflex.active:
        lines.append(f"reflex {reflex.describe()}")
    elif "no reflex" not in lines[0]:  # said once, in the title or here
        lines.append(reflex.describe())
    lines.append(f"impact at {m.impact_time * 1e3:.1f} ms after release")
    link_limit, motor_limit = config.safety.link_torque_limit, motor_limit_at_link(config)
    link_verdict = "OVER" if m.peak_link_torque > link_limit else "ok"
    motor_verdict = "OVER" if m.peak_motor_torque_reflected > motor_limit else "ok"
    lines.append(f"peak |link torque| {m.peak_link_torque:.1f} N m at "
                 f"{m.peak_link_torque_time_after_impact * 1e3:+.1f} ms after impact "
                 f"(limit {link_limit:g} N m, {link_verdict})")
    lines.append(f"peak |motor torque| N K_t i {m.peak_motor_torque_reflected:.1f} N m at the "
                 f"link (limit {motor_limit:g} N m, {motor_verdict})")
    if m.failed:
        lines.append(f"FAILED: {m.reason}")
    lines.append(chart_axes_text(result))
    return lines


def chart_axes_text(result) -> str:
    """The torque chart's axes with their units and spans (Meshcat draws no text)."""
    top = CHART_HEIGHT / chart_scale(result)
    return (f"chart axes: time since release [s] from 0 to {result.config.drop.horizon:g} s "
            f"(across), |torque| [N m] from 0 to {top:.0f} N m (up)")


def _css_color(color: tuple[float, float, float]) -> str:
    return "#" + "".join(f"{int(255 * c):02x}" for c in color)


def _caption_html(lines: Sequence[str], slow_motion: float) -> str:
    """A caption box and a script that sets the playback speed once the animation is loaded."""
    items = "<br>".join(html.escape(line) for line in lines[1:])
    link, motor = (_css_color(c) for c in (LINK_COLOR, MOTOR_COLOR))
    return f"""
<div id="hopleg-caption" style="position:fixed;right:8px;top:28px;z-index:10;max-width:46%;
  font:12px/1.35 sans-serif;background:rgba(255,255,255,0.85);padding:6px 8px;border-radius:4px">
<b>{html.escape(lines[0])}</b><br>{items}<br>
chart: <span style="color:{link}">&#9632; |link torque|</span>,
<span style="color:{motor}">&#9632; |motor torque| at the link</span>; thin lines: limits;
grey line: impact; green arrow at the foot: contact force. Played at {slow_motion:g}x
(Open Controls &gt; Animations &gt; timeScale).
</div>
<script>
(function () {{
  var tries = 0;
  var timer = setInterval(function () {{
    tries += 1;
    if (typeof viewer !== "undefined" && viewer.animator && viewer.animator.actions.length) {{
      viewer.animator.mixer.timeScale = {slow_motion!r};
      clearInterval(timer);
    }} else if (tries > 200) {{
      clearInterval(timer);
    }}
  }}, 50);
}})();
</script>
"""


def static_html(meshcat, *, caption: Sequence[str] = (), slow_motion: float = SLOW_MOTION) -> str:
    """`meshcat.StaticHtml()` with a caption and the slow-motion playback speed added."""
    page = meshcat.StaticHtml()
    extra = _caption_html(list(caption) or ["drop"], slow_motion)
    index = page.rfind("</body>")
    if index < 0:
        return page + extra
    return page[:index] + extra + page[index:]


def record_drop_html(config: Scenario, reflex: ReflexLike = None, *,
                     path: str | Path, label: str = "",
                     frames_per_second: float = FRAMES_PER_SECOND,
                     slow_motion: float = SLOW_MOTION) -> Path:
    """Records one drop and writes it as a self-contained HTML playback (atomically).

    Args:
        config: the trial (as `simulate_drop` runs it).
        reflex: None (config.reflex), a `Reflex`, or (t1 [s], t2 [s], theta_r [rad]).
        path: the HTML file to write.
        label: the caption's title (e.g. "compliant, no reflex").
        frames_per_second: recorded frames per simulated second.
        slow_motion: playback speed of the page (1 = real time).

    Returns:
        `path`.
    """
    recording = record_drop(config, reflex, frames_per_second=frames_per_second)
    path = Path(path)
    atomic_write_text(path, static_html(recording.meshcat,
                                        caption=describe(recording.result, label=label),
                                        slow_motion=slow_motion))
    return path
