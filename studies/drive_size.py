"""The drive it takes: the answer as a function of the drive's current limit and the gearbox's
torque rating (beyond the paper).

The verdict rests on two numbers the model assumes: the drive's current limit
(controller.current_limit, 17.9 A = the motor's 1.53 N m peak / Kt) and the gearbox's rating
(safety.link_torque_limit, 123 N m: the CSD-25-160's limit for repeated peak torque, the right
rating for a leg that lands again and again).  For both legs, on the current-limited drive:

1. the highest safe drop with the learned reflex versus the current limit (the motor sized with
   its drive: safety.motor_torque_limit = Kt x current_limit, so a larger drive is a larger
   motor, not an overloaded one);
2. versus the link-torque limit: the verdict at the 20 cm drop (the reflex learned there) and
   the highest safe drop with the learned reflex.

Each highest safe drop is the envelope's learned strategy at that point
(`drake_hopleg.envelope.evaluate_point`: RLPF at the fast fidelity seeded with the detected
reflex's timed equivalents, the bisection at the fast fidelity, its final bracket re-checked at
the accurate one); the 20 cm reflex is `drake_hopleg.landing.learn.learn_best_reflex` (fast,
re-checked at accurate).  Writes drive_size.json and drive_size.csv first, then
drive_size.png/.svg and summary.md.

    python studies/drive_size.py [--quick] [--out DIR] [--workers N]
"""

from __future__ import annotations

import copy
import dataclasses
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from drake_hopleg.cli import study
from drake_hopleg.envelope import GridPoint, SweepSettings, evaluate_point
from drake_hopleg.results import atomic_write_json, json_clean, write_table_csv
from drake_hopleg.scenario import CASES, Scenario, load_scenario
from drake_hopleg.trial.safety import ANSWER_DRIVE, safety_check

CURRENT_LIMITS = (5.0, 10.0, 17.9, 30.0, 45.0, 60.0)  # A
TORQUE_LIMITS = (100.0, 123.0, 150.0, 200.0, 250.0)  # N m
QUICK_CURRENT_LIMITS, QUICK_TORQUE_LIMITS = (10.0, 30.0), (123.0, 200.0)
DROP_HEIGHT = 0.2  # m
TRIALS_20CM, QUICK_TRIALS_20CM = 60, 6
# The envelope's learned strategy per point, on a budget (the stage's full run: <= 3 min on 2
# cores): a 1 cm bracket, 30 RLPF trials, two seeds.
SETTINGS = SweepSettings(tol=0.01, learning_trials=30, detected_theta_grid=(0.2, 0.4),
                         check_stability=False)
QUICK_SETTINGS = SweepSettings(hi=0.4, tol=0.04, learning_trials=4, detected_theta_grid=(0.2,),
                               check_stability=False, learned_seeds=False)
# The gearbox's momentary (rare-event) rating: not found in the sources this study could
# search (the Harmonic Drive CSD-2A/2UH catalogues' rating tables were not reachable).
MOMENTARY_RATING = (
    "the catalogue's momentary-torque rating of the CSD-25-160 could not be confirmed from a "
    "source available here; the drive_size stage's torque curve gives the verdict for any "
    "rating from 100 to 250 N m.")


def leg_config(case: str, *, quick: bool) -> Scenario:
    """The leg on the answer's drive, no reflex."""
    return ANSWER_DRIVE.applied_to(load_scenario(case, overrides=study.quick_overrides(quick)))


def with_current_limit(config: Scenario, limit: float) -> Scenario:
    """`config` with the drive's current limit [A] and the motor sized to it (Kt x limit)."""
    out = copy.deepcopy(config)
    out.controller.current_limit = float(limit)
    out.safety.motor_torque_limit = float(limit) * out.motor.torque_constant
    return out


def with_link_limit(config: Scenario, limit: float) -> Scenario:
    out = copy.deepcopy(config)
    out.safety.link_torque_limit = float(limit)
    return out


def highest_safe_drop(config: Scenario, quick: bool) -> dict[str, Any]:
    """The envelope's learned strategy at the leg's own (Kh, Kp, Kd) with `config` as base."""
    settings = QUICK_SETTINGS if quick else SETTINGS
    c = config.controller
    point = GridPoint(config.transmission.stiffness, c.position_stiffness, c.position_damping,
                      "learned")
    base = copy.deepcopy(config)
    base.drop.horizon = 0.5  # each drop's own horizon is set by the envelope
    found = evaluate_point(point, settings, base)
    return dict(safe_height=found["safe_height"], unsafe_height=found["unsafe_height"],
                safe_at_hi=found["safe_at_hi"], unsafe_at_lo=found["unsafe_at_lo"],
                source=found.get("source"), binding=found.get("binding", []),
                passive_safe_height=found.get("passive_safe_height", found["safe_height"]))


def run_point(task: tuple[str, str, float, bool]) -> dict[str, Any]:
    """One point of a curve (a worker): ("current" | "torque", case, limit, quick)."""
    curve, case, limit, quick = task
    start = time.perf_counter()
    config = leg_config(case, quick=quick)
    config = (with_current_limit if curve == "current" else with_link_limit)(config, limit)
    row = dict(curve=curve, case=case, limit=limit, **highest_safe_drop(config, quick))
    row["wall_time_s"] = time.perf_counter() - start
    return json_clean(row)


def reflex_at_20cm(case: str, quick: bool) -> dict[str, Any]:
    """The reflex learned at the 20 cm drop (current-limited drive, 17.9 A) and its drop."""
    from drake_hopleg.landing.learn import learn_best_reflex
    from drake_hopleg.trial.simulate import simulate_drop

    config = leg_config(case, quick=quick)
    config.drop.drop_height = DROP_HEIGHT
    found = learn_best_reflex(config, trials=QUICK_TRIALS_20CM if quick else TRIALS_20CM,
                              seed=0, recheck_top=2 if quick else 5)
    result = simulate_drop(found.reflex.applied_to(config))
    verdict = safety_check(result, result.config)
    return dict(case=case, reflex=dataclasses.asdict(found.reflex),
                tau_star=verdict.peak_link_torque, drive_inside=verdict.drive_inside,
                peak_current=verdict.peak_current)


def torque_verdicts(rows: list[dict[str, Any]], at_20cm: dict[str, dict[str, Any]]) -> None:
    """Adds the 20 cm verdict to each torque-curve row: safe iff tau* < the limit and the
    drive's limits hold (they do not depend on the link limit)."""
    for row in rows:
        if row["curve"] == "torque":
            drop = at_20cm[row["case"]]
            row["tau_star_20cm"] = drop["tau_star"]
            row["safe_at_20cm"] = bool(drop["tau_star"] < row["limit"] and drop["drive_inside"])


def current_enough(rows: Sequence[dict[str, Any]], tol: float) -> dict[str, float | None]:
    """Per leg, the least current limit [A] from which the highest safe drop no longer grows
    (within `tol` [m] of the curve's highest): more current buys nothing there."""
    out: dict[str, float | None] = {}
    for case in CASES:
        mine = sorted((r for r in rows if r["case"] == case and r["safe_height"] is not None),
                      key=lambda r: r["limit"])
        if not mine:
            continue
        top = max(r["safe_height"] for r in mine)
        out[case] = next(r["limit"] for r in mine if r["safe_height"] >= top - tol)
    return out


def _cm(height: Any) -> str:
    return "none" if height is None else f"{100 * height:.1f} cm"


def summary_lines(data: dict[str, Any]) -> list[str]:
    lines = ["# The drive it takes", ""]
    for case in CASES:
        current = [r for r in data["current_curve"] if r["case"] == case]
        if current:
            lines.append(f"- {case}, highest safe drop with the learned reflex vs the current "
                         "limit (motor sized to it): " + ", ".join(
                             f"{r['limit']:g} A: {_cm(r['safe_height'])}"
                             f"{'+' if r['safe_at_hi'] else ''}" for r in current) + ".")
            enough = (data.get("current_enough") or {}).get(case)
            if enough is not None:
                top = max(r["safe_height"] or 0.0 for r in current)
                lines.append(f"  From {enough:g} A on, more current buys nothing (the height "
                             f"stays within the bracket of {_cm(top)}): the gearbox's link "
                             "torque binds there, not the drive.")
        torque = [r for r in data["torque_curve"] if r["case"] == case]
        if torque:
            drop = data["at_20cm"][case]
            lines.append(f"- {case}, vs the link-torque limit (17.9 A drive): the 20 cm reflex "
                         f"gives tau* {drop['tau_star']:.0f} N m, so the 20 cm drop is safe for "
                         "a rating above it; " + ", ".join(
                             f"{r['limit']:g} N m: {'safe' if r['safe_at_20cm'] else 'unsafe'} "
                             f"at 20 cm, up to {_cm(r['safe_height'])}"
                             f"{'+' if r['safe_at_hi'] else ''}" for r in torque) + ".")
    lines += ["", f"Gearbox rating: the model uses the repeated-peak rating 123 N m; "
              f"{data['momentary_rating']}", "",
              f"Precision: {data['precision']}", ""]
    return lines


def plot(data: dict[str, Any], out: Path) -> list[Path]:
    plt = study.pyplot()
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2))
    colors = {"compliant": "tab:blue", "rigid": "tab:red"}
    for ax, key, unit, mark in ((axes[0], "current_curve", "A", 17.9),
                                (axes[1], "torque_curve", "N m", 123.0)):
        for case in CASES:
            rows = [r for r in data[key] if r["case"] == case]
            if not rows:
                continue
            x = [r["limit"] for r in rows]
            y = [np.nan if r["safe_height"] is None else 100 * r["safe_height"] for r in rows]
            ax.plot(x, y, "o-", color=colors[case], label=f"{case}, learned reflex")
            if key == "torque_curve":
                for r, yy in zip(rows, y, strict=True):
                    ax.annotate("safe at 20 cm" if r.get("safe_at_20cm") else "",
                                (r["limit"], yy), fontsize=6, xytext=(3, 3),
                                textcoords="offset points")
        ax.axvline(mark, color="k", ls=":", lw=1, label=f"the model's {mark:g} {unit}")
        ax.axhline(100 * DROP_HEIGHT, color="0.5", ls="--", lw=1, label="the paper's 20 cm")
        ax.set_ylabel("highest safe drop [cm]")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    axes[0].set_xlabel("drive current limit [A] (motor torque limit Kt x limit)")
    axes[1].set_xlabel("gearbox link-torque limit [N m] (17.9 A drive)")
    fig.suptitle("The drive it takes (beyond the paper): current-limited drive, learned reflex",
                 fontsize=10)
    return study.finish_figure(fig, out, "drive_size", dpi=130)


def run(argv: Sequence[str] | None = None) -> dict[str, Path]:
    parser = study.study_parser(__doc__, default_out="results/drive_size", raw_description=True,
                                plot_only=True,
                                workers=True,
                                quick_help="short mode: two limits per curve, 4 cm bracket, "
                                           "4 RLPF trials, 0.35 s horizon")
    args = parser.parse_args(argv)
    out: Path = args.out
    out.mkdir(parents=True, exist_ok=True)
    if args.plot_only:
        data = study.read_json(out / "drive_size.json")
    else:
        start = time.perf_counter()
        currents = QUICK_CURRENT_LIMITS if args.quick else CURRENT_LIMITS
        torques = QUICK_TORQUE_LIMITS if args.quick else TORQUE_LIMITS
        todo = [("current", case, x, args.quick) for case in CASES for x in currents]
        todo += [("torque", case, x, args.quick) for case in CASES for x in torques]
        with study.learning_pool(args.workers) as pool:
            run_map = pool.map if pool is not None else map
            rows = list(run_map(run_point, todo))
            at_20cm = {r["case"]: r for r in run_map(reflex_at_20cm, CASES,
                                                     [args.quick] * len(CASES))}
        torque_verdicts(rows, at_20cm)
        settings = QUICK_SETTINGS if args.quick else SETTINGS
        precision = (f"each height is bracketed to {100 * settings.tol:g} cm (accurate "
                     f"re-check) with a reflex learned on {settings.learning_trials} RLPF "
                     "trials per point (and the detected reflex's timed seeds "
                     f"{list(settings.detected_theta_grid)} rad): a point's height may sit a "
                     "few cm below what a 500-trial learner finds; the trend, not the last cm, "
                     "is the result.")
        data = json_clean(dict(
            quick=args.quick, drive=ANSWER_DRIVE.name, current_limit=17.9,
            link_torque_limit=load_scenario("compliant").safety.link_torque_limit,
            current_curve=[r for r in rows if r["curve"] == "current"],
            torque_curve=[r for r in rows if r["curve"] == "torque"], at_20cm=at_20cm,
            current_enough=current_enough([r for r in rows if r["curve"] == "current"],
                                          settings.tol),
            momentary_rating=MOMENTARY_RATING, precision=precision,
            settings=settings.as_dict(), wall_time_s=time.perf_counter() - start))
        atomic_write_json(out / "drive_size.json", data)
        write_table_csv(out / "drive_size.csv", data["current_curve"] + data["torque_curve"],
                        ("curve", "case", "limit", "safe_height", "safe_at_hi", "source",
                         "tau_star_20cm", "safe_at_20cm", "wall_time_s"))
    written = {"drive_size.json": out / "drive_size.json"}
    written.update(study.by_name(plot(data, out)))
    written["summary.md"] = study.write_summary(out, summary_lines(data))
    return written


def main(argv: Sequence[str] | None = None) -> int:
    """Runs the study (options: ``--help``); the exit code, 0 on success."""
    return study.main_printing(run, argv)


if __name__ == "__main__":
    sys.exit(main())
