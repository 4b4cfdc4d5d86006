"""Figures of one drop, in the style of the paper's Figs. 8 and 9 (headless matplotlib)."""

from __future__ import annotations

import numpy as np

from drake_hopleg.scenario import Scenario
from drake_hopleg.trial.safety import drive_label, motor_limit_at_link


def _normalized(x: np.ndarray) -> np.ndarray:
    peak = np.max(np.abs(x)) if x.size else 0.0
    return x / peak if peak > 0 else x


def plot_drop(series, metrics, config: Scenario, *, title: str):
    """A 3-panel figure: (a) normalized reflex, motor and link velocities; (b) motor (N K_t i)
    and link torques with the dashed safe region; (c) the ground reaction force as simulated
    (the sampled series), with the ground law's closed-form value at touchdown D v0 marked
    apart (a spike shorter than a step: no sample holds it).

    Returns a matplotlib Figure (not attached to pyplot).
    """
    from matplotlib.figure import Figure

    t = series.time * 1e3
    fig = Figure(figsize=(7.5, 8.0), constrained_layout=True)
    ax_a, ax_b, ax_c = fig.subplots(3, 1, sharex=True)
    ax_a.plot(t, _normalized(series.reflex), "k-", label="reflex (knee ref. - 90 deg)")
    ax_a.plot(t, _normalized(series.motor_velocity), color="tab:green", label="motor velocity")
    ax_a.plot(t, _normalized(series.knee_velocity), color="tab:blue", label="link velocity")
    ax_a.set_ylabel("normalized [-]")
    ax_a.set_title("(a) reflex and velocities")
    ax_b.plot(t, series.link_torque, color="tab:blue", label="link torque")
    ax_b.plot(t, series.motor_torque_reflected, color="tab:green", label="motor torque N Kt i")
    link, motor = config.safety.link_torque_limit, motor_limit_at_link(config)
    for level, color, name in ((link, "tab:blue", "link limit"),
                               (motor, "tab:green", "N x motor peak")):
        for sign in (1, -1):
            ax_b.axhline(sign * level, color=color, ls="--", lw=0.8,
                         label=f"safe region: {name}" if sign > 0 else None)
    ax_b.set_ylabel("torque [N m]")
    ax_b.set_title(f"(b) torques; dashed: safe region; {drive_label(config)}", fontsize=9)
    step_ms = 1e3 * float(series.time[1] - series.time[0]) if series.time.size > 1 else 1.0
    ax_c.plot(t, series.grf_normal, color="tab:red", label="normal (simulated)")
    ax_c.plot(t, series.grf_tangential, color="tab:orange", label="tangential (simulated)")
    touchdown = getattr(metrics, "touchdown_grf", float("nan"))
    if np.isfinite(touchdown) and np.isfinite(metrics.impact_time):
        ax_c.plot([metrics.impact_time * 1e3], [touchdown], "k*", ms=8,
                  label=f"D v0 at touchdown (closed form) {touchdown:.0f} N")
    ax_c.set_ylabel("GRF [N]")
    ax_c.set_xlabel("time since release [ms]")
    ax_c.set_title(f"(c) ground reaction force, simulated ({step_ms:g} ms samples): peak "
                   f"{np.max(series.grf_normal):.0f} N")
    if np.isfinite(metrics.impact_time):
        for ax in (ax_a, ax_b, ax_c):
            ax.axvline(metrics.impact_time * 1e3, color="0.5", ls=":", lw=1.0)
    for ax in (ax_a, ax_b, ax_c):
        ax.legend(loc="upper left", fontsize=7)
        ax.grid(alpha=0.3)
    fig.suptitle(title)
    return fig
