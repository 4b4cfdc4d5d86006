"""The mechanism of the reflex, shown: a map of tau* over the reflex box and the current at the
clamp (beyond the paper).

On the current-limited drive many different reflexes give the same tau*: the learned optimum is
a *saturated* retraction (the current at its clamp from the onset to the peak), so beyond some
theta_r the reflex's height no longer matters, only its timing.  For both legs at the 20 cm
drop this study

1. learns the timed reflex (`drake_hopleg.landing.learn.learn_best_reflex`: RLPF at the fast
   fidelity, the best candidates re-checked at the accurate one);
2. maps tau* over onset (relative to the predicted impact) x theta_r at the learned duration,
   at the fast fidelity, and re-checks the map's optimum at the accurate one;
3. reports the plateau: the cells within PLATEAU_TOLERANCE of the map's optimum, their theta_r
   and onset ranges;
4. simulates the learned optimum at the accurate fidelity and records the current against the
   clamp over time (the fraction of the time from the onset to the peak spent at the clamp).

Writes reflex_map.json and reflex_map.npz (the maps, the current series) first, then
reflex_map.png/.svg and summary.md.

    python studies/reflex_map.py [--quick] [--out DIR] [--workers N] [--trials T]
"""

from __future__ import annotations

import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from drake_hopleg.cli import study
from drake_hopleg.landing.reflex import Reflex
from drake_hopleg.results import atomic_save_npz, atomic_write_json, json_clean
from drake_hopleg.scenario import CASES, Scenario, load_scenario
from drake_hopleg.trial.safety import ANSWER_DRIVE

DROP_HEIGHT = 0.2  # m
PLATEAU_TOLERANCE = 0.01  # a cell is on the plateau within 1 % of the map's optimum tau*
ONSETS = np.linspace(-0.04, 0.02, 25)  # s relative to the predicted impact (2.5 ms)
THETAS = np.linspace(0.0, 0.6, 13)  # rad
QUICK_ONSETS, QUICK_THETAS = np.linspace(-0.04, 0.02, 5), np.linspace(0.0, 0.6, 4)
# The contact-triggered reflex: onset after the detected contact [s].
CONTACT_ONSETS, QUICK_CONTACT_ONSETS = np.linspace(0.0, 0.05, 11), np.linspace(0.0, 0.04, 3)
TRIGGERS = ("time", "contact")
ORIGIN = {"time": "the predicted impact", "contact": "the detected contact"}
TRIALS, QUICK_TRIALS = 100, 6
AT_CLAMP = 0.9  # |i| >= this fraction of the limit counts as "at the clamp"
SATURATED = 0.5  # a saturated retraction: the drive at a limit for most of onset-to-peak


def leg_config(case: str, quick: bool, trigger: str = "time") -> Scenario:
    """The leg at the 20 cm drop on the answer's drive, its reflex started by `trigger`."""
    config = ANSWER_DRIVE.applied_to(load_scenario(case,
                                                   overrides=study.quick_overrides(quick)))
    config.drop.drop_height = DROP_HEIGHT
    config.reflex.trigger = trigger
    return config


def reflex_origin(config: Scenario) -> float:
    """The time the map's onsets count from [s]: the predicted impact (timed reflex), 0 for a
    contact-triggered one (its times already count from the detection)."""
    from drake_hopleg.trial.flight import predicted_touchdown_time

    return predicted_touchdown_time(config) if config.reflex.trigger == "time" else 0.0


def map_row(task: tuple[str, str, float, float, tuple[float, ...], bool]) -> list[float]:
    """tau* [N m] (fast) along the onsets at one theta_r (a worker); NaN where a drop fails."""
    from drake_hopleg.trial.simulate import simulate_drop, with_fidelity

    case, trigger, theta_r, duration, onsets, quick = task
    config = with_fidelity(leg_config(case, quick, trigger), "fast")
    origin = reflex_origin(config)
    out = []
    for onset in onsets:
        t1 = max(0.0, origin + onset)
        result = simulate_drop(Reflex(t1, t1 + duration, theta_r).applied_to(config))
        m = result.metrics
        out.append(float("nan") if m.failed else float(m.peak_link_torque))
    return out


def plateau(tau: np.ndarray, onsets: np.ndarray, thetas: np.ndarray,
            tolerance: float = PLATEAU_TOLERANCE) -> dict[str, Any]:
    """The cells of `tau` (thetas x onsets) within `tolerance` of its least value: their
    theta_r and onset ranges, the count and the optimum cell."""
    best = float(np.nanmin(tau))
    on = tau <= best * (1.0 + tolerance)
    rows, cols = np.nonzero(on)
    k = np.unravel_index(int(np.nanargmin(tau)), tau.shape)
    return dict(tolerance=tolerance, tau_min=best, n_cells=int(on.sum()),
                n_total=int(np.isfinite(tau).sum()),
                theta_lo=float(thetas[rows].min()), theta_hi=float(thetas[rows].max()),
                onset_lo=float(onsets[cols].min()), onset_hi=float(onsets[cols].max()),
                optimum_theta=float(thetas[k[0]]), optimum_onset=float(onsets[k[1]]))


def clamp_series(config: Scenario, reflex: Reflex) -> dict[str, Any]:
    """The optimum at the accurate fidelity: the drive's saturation from the onset to the peak
    (the voltage at its clamp: the current band of the current limit or the supply), split
    into the time at the current clamp (|i| >= AT_CLAMP x limit) and at the supply voltage."""
    from drake_hopleg.trial.simulate import simulate_drop

    result = simulate_drop(reflex.applied_to(config))
    s, m = result.series, result.metrics
    c = config.controller
    k = int(np.argmax(np.abs(s.link_torque)))
    detected = s.detection_time[s.detection_time >= 0.0]
    start = reflex.t1 + (float(detected[0]) if config.reflex.trigger != "time"
                         and detected.size else 0.0)
    window = (s.time >= start) & (s.time <= s.time[k])

    def fraction(mask: np.ndarray) -> float:
        return float(np.mean(mask[window])) if window.any() else 0.0

    N, kw = config.transmission.gear_ratio, config.motor.back_emf_constant
    return dict(time=s.time, current=s.current, voltage=s.voltage, pulse=s.pulse,
                link_torque=s.link_torque, tau_star=float(m.peak_link_torque),
                impact_time=float(m.impact_time), peak_time=float(s.time[k]),
                saturated_fraction=fraction(s.voltage_saturated > 0.5),
                current_clamp_fraction=fraction(np.abs(s.current) >= AT_CLAMP *
                                                c.current_limit),
                supply_fraction=fraction(np.abs(s.voltage) >= c.voltage_limit * (1 - 1e-9)),
                peak_rotor_speed=float(np.max(np.abs(N * s.motor_velocity[window])))
                if window.any() else 0.0,
                no_load_speed=c.voltage_limit / kw, current_limit=c.current_limit,
                voltage_limit=c.voltage_limit)


def study_leg(case: str, trigger: str, args: Any,
              pool: Any) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
    """One leg and trigger: the learned reflex, the map, its plateau, the optimum's drive."""
    from drake_hopleg.landing.learn import learn_best_reflex
    from drake_hopleg.trial.flight import predicted_touchdown_time
    from drake_hopleg.trial.simulate import simulate_drop

    config = leg_config(case, args.quick, trigger)
    impact = reflex_origin(config)
    learned = learn_best_reflex(config, trials=args.trials, seed=0,
                                recheck_top=2 if args.quick else 5)
    if trigger == "time":
        onsets = QUICK_ONSETS if args.quick else ONSETS
    else:
        onsets = QUICK_CONTACT_ONSETS if args.quick else CONTACT_ONSETS
    thetas = QUICK_THETAS if args.quick else THETAS
    duration = learned.t2 - learned.t1
    tasks = [(case, trigger, float(theta), duration, tuple(float(x) for x in onsets),
              args.quick) for theta in thetas]
    tau = np.array(list(pool.map(map_row, tasks) if pool is not None else map(map_row, tasks)))
    flat = plateau(tau, onsets, thetas)
    t1 = max(0.0, impact + flat["optimum_onset"])  # impact: the onsets' origin
    optimum = Reflex(t1, t1 + duration, flat["optimum_theta"])
    accurate = float(simulate_drop(optimum.applied_to(config)).metrics.peak_link_torque)
    # The optimum: the better of the learned reflex and the map's, both at accurate.
    best, which = ((learned.reflex, "learned") if learned.tau_max <= accurate
                   else (optimum, "map"))
    clamp = clamp_series(config, best)
    entry = dict(case=case, trigger=trigger, origin=impact,
                 impact_time=predicted_touchdown_time(config), duration=duration,
                 learned=dict(onset=learned.t1 - impact, theta_r=learned.theta_r,
                              duration=duration, tau_star=learned.tau_max,
                              source=learned.source),
                 map_optimum=dict(onset=flat["optimum_onset"], theta_r=flat["optimum_theta"],
                                  tau_star_fast=flat["tau_min"],
                                  tau_star_accurate=accurate),
                 plateau={k: v for k, v in flat.items() if not k.startswith("optimum")},
                 clamp=dict(optimum=which, reflex=dict(t1=best.t1, t2=best.t2,
                                                       theta_r=best.theta_r),
                            tau_star=clamp["tau_star"],
                            **{k: clamp[k] for k in (
                                "saturated_fraction", "current_clamp_fraction",
                                "supply_fraction", "peak_rotor_speed", "no_load_speed",
                                "current_limit", "voltage_limit")},
                            peak_after_impact=clamp["peak_time"] - clamp["impact_time"]))
    key = f"{case}_{trigger}"
    arrays = {f"{key}_tau": tau, f"{key}_onsets": onsets, f"{key}_thetas": thetas,
              **{f"{key}_{k}": np.asarray(clamp[k]) for k in ("time", "current", "voltage",
                                                                 "pulse", "link_torque")}}
    return entry, arrays


def summary_lines(data: dict[str, Any]) -> list[str]:
    lines = ["# The mechanism: the reflex map", ""]
    for leg in data["legs"]:
        p, lr, mo, c = leg["plateau"], leg["learned"], leg["map_optimum"], leg["clamp"]
        saturated = c["saturated_fraction"] > SATURATED
        lines.append(
            f"- {leg['case']}, {leg['trigger']}-triggered: the learned reflex (onset "
            f"{1e3 * lr['onset']:+.0f} ms from {ORIGIN[leg['trigger']]}, theta_r "
            f"{lr['theta_r']:.2f} rad, {1e3 * lr['duration']:.0f} ms)"
            f" gives tau* {lr['tau_star']:.1f} N m (accurate); the map's optimum "
            f"({1e3 * mo['onset']:+.0f} ms, {mo['theta_r']:.2f} rad) {mo['tau_star_fast']:.1f} "
            f"N m fast, {mo['tau_star_accurate']:.1f} N m accurate.  The plateau (within "
            f"{100 * p['tolerance']:g} % of the map's optimum: {p['n_cells']} of "
            f"{p['n_total']} cells) spans theta_r {p['theta_lo']:.2f}-{p['theta_hi']:.2f} rad "
            f"and onsets {1e3 * p['onset_lo']:+.0f} to {1e3 * p['onset_hi']:+.0f} ms.  At the "
            f"optimum ({c['optimum']}'s, {c['tau_star']:.1f} N m) the drive is saturated "
            f"for {100 * c['saturated_fraction']:.0f} % of the time from the onset to the "
            f"peak: at its {c['current_limit']:g} A current clamp for "
            f"{100 * c['current_clamp_fraction']:.0f} % (the retraction accelerating the "
            f"rotor), at the {c['voltage_limit']:g} V supply for "
            f"{100 * c['supply_fraction']:.0f} % (the rotor at up to "
            f"{c['peak_rotor_speed']:.0f} rad/s, "
            + (f"beyond the no-load speed {c['no_load_speed']:.0f} rad/s: the back-EMF "
               "exceeds the supply and the current reverses): "
               if c["peak_rotor_speed"] > c["no_load_speed"] else
               f"below the no-load speed {c['no_load_speed']:.0f} rad/s): ")
            + ("mostly a saturated retraction, so above the plateau's lowest theta_r a larger "
               "retraction asks for more than the drive gives and only the timing matters; "
               "seeds that land anywhere on the plateau report the same tau* (a degenerate "
               "bootstrap interval is this plateau, not a precise optimum)."
               if saturated else "not a saturated retraction."))
    return lines


def plot(data: dict[str, Any], arrays: dict[str, np.ndarray], out: Path) -> list[Path]:
    plt = study.pyplot()
    triggers = [t for t in TRIGGERS if any(leg["trigger"] == t for leg in data["legs"])]
    fig, grid = plt.subplots(len(triggers), len(CASES) + 1,
                             figsize=(5 * (len(CASES) + 1), 4.2 * len(triggers)), squeeze=False)
    for axes, trigger in zip(grid, triggers, strict=True):
        legs = [leg for leg in data["legs"] if leg["trigger"] == trigger]
        for ax, leg in zip(axes, legs, strict=False):
            key = f"{leg['case']}_{trigger}"
            tau, on, th = arrays[f"{key}_tau"], arrays[f"{key}_onsets"], arrays[f"{key}_thetas"]
            mesh = ax.pcolormesh(1e3 * on, th, tau, shading="nearest", cmap="viridis")
            fig.colorbar(mesh, ax=ax, label="tau* [N m] (fast)")
            best = leg["plateau"]["tau_min"]
            if np.nanmax(tau) > best * (1 + PLATEAU_TOLERANCE) and min(tau.shape) > 1:
                ax.contour(1e3 * on, th, tau, levels=[best * (1 + PLATEAU_TOLERANCE)],
                           colors="w", linewidths=1)
            lr, mo = leg["learned"], leg["map_optimum"]
            ax.plot(1e3 * lr["onset"], lr["theta_r"], "r*", ms=12, label="learned optimum")
            ax.plot(1e3 * mo["onset"], mo["theta_r"], "wx", ms=9, label="map optimum")
            ax.set_xlabel(f"reflex onset - {ORIGIN[trigger].removeprefix('the ')} [ms]")
            ax.set_ylabel("theta_r [rad]")
            ax.set_title(f"{leg['case']}, {trigger}-triggered: tau* (white: within 1 % of "
                         "the optimum)", fontsize=8)
            ax.legend(fontsize=7, loc="lower left")
        ax = axes[-1]
        twin = ax.twinx()
        for leg, color in zip(legs, ("tab:blue", "tab:red"), strict=False):
            key = f"{leg['case']}_{trigger}"
            t = arrays[f"{key}_time"] - leg["impact_time"]
            ax.plot(1e3 * t, arrays[f"{key}_current"], color=color,
                    label=f"{leg['case']}, the optimum ({leg['clamp']['optimum']}'s)")
            twin.plot(1e3 * t, arrays[f"{key}_voltage"], color=color, ls=":", lw=1)
        twin.set_ylabel("voltage [V] (dotted)")
        limit = legs[0]["clamp"]["current_limit"]
        for sign in (1, -1):
            ax.axhline(sign * limit, color="k", ls="--", lw=1)
        ax.set_xlim(-60, 150)
        ax.set_xlabel("time from the predicted impact [ms]")
        ax.set_ylabel("current i [A] (dashed: the clamp)")
        ax.set_title(f"{trigger}-triggered: the optimum's current against its clamp "
                     "(accurate)", fontsize=8)
        ax.legend(fontsize=7)
    fig.suptitle("The reflex's mechanism (beyond the paper): 20 cm drop, current-limited drive",
                 fontsize=10)
    return study.finish_figure(fig, out, "reflex_map", dpi=110)


def run(argv: Sequence[str] | None = None) -> dict[str, Path]:
    parser = study.study_parser(__doc__, default_out="results/reflex_map", raw_description=True,
                                plot_only=True,
                                workers=True,
                                quick_help="short mode: a 5 x 4 map, 6 RLPF trials, 0.35 s "
                                           "horizon")
    parser.add_argument("--trials", type=int, default=None,
                        help=f"RLPF trials per leg (default {TRIALS})")
    args = parser.parse_args(argv)
    args.trials = args.trials or (QUICK_TRIALS if args.quick else TRIALS)
    if args.trials < 2:
        parser.error(f"--trials must be >= 2, got {args.trials}")
    out: Path = args.out
    out.mkdir(parents=True, exist_ok=True)
    if args.plot_only:
        data = study.read_json(out / "reflex_map.json")
        with np.load(out / "reflex_map.npz") as npz:
            arrays = dict(npz)
    else:
        start = time.perf_counter()
        legs, arrays = [], {}
        with study.learning_pool(args.workers) as pool:
            for case in CASES:
                for trigger in TRIGGERS:
                    entry, more = study_leg(case, trigger, args, pool)
                    legs.append(entry)
                    arrays.update(more)
        plateaus = [dict(case=leg["case"], trigger=leg["trigger"], **leg["plateau"])
                    for leg in legs]
        data = json_clean(dict(quick=args.quick, drive=ANSWER_DRIVE.name,
                               drop_height=DROP_HEIGHT, trials=args.trials, legs=legs,
                               plateaus=plateaus, wall_time_s=time.perf_counter() - start))
        atomic_write_json(out / "reflex_map.json", data)
        atomic_save_npz(out / "reflex_map.npz", **arrays)
    written = {"reflex_map.json": out / "reflex_map.json"}
    written.update(study.by_name(plot(data, arrays, out)))
    written["summary.md"] = study.write_summary(out, summary_lines(data))
    return written


def main(argv: Sequence[str] | None = None) -> int:
    """Runs the study (options: ``--help``); the exit code, 0 on success."""
    return study.main_printing(run, argv)


if __name__ == "__main__":
    sys.exit(main())
