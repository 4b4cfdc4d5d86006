"""Protect the whole drive: where and why the motor limits are exceeded, whether any reflex keeps
the paper's unlimited drive inside them, and the two drives side by side.

1. Landings (accurate fidelity, both cases, both drives of `drake_hopleg.trial.safety.DRIVES`):
   no reflex, Fig. 7's reflex (learned on the paper's unlimited drive with the paper's reward),
   and the median-tau* seed of the claims' reflexes (learned on the answer's current-limited
   drive, timed and detected).  For each: tau*, N Kt i, current and their margins, the safety
   verdict and where and why the current peaks (`drake_hopleg.analysis.drive`).
2. The drive-protecting objective (`DropObjective(reward_rule="drive-protecting")`: the three
   limits as constraints) learned on the unlimited drive with RLPF over --seeds seeds of
   --trials trials per case (fast fidelity, the best candidates re-checked at the accurate one):
   whether any trial kept the drive inside its limits, the best feasible tau* (or the least
   violation).
3. The learned reflexes of the two drives over seeds: the claims' seeds (current-limited) and
   Fig. 7's reflex, each dropped on both drives.

The reflexes are read from --reflex-dir (Fig. 7's best_reflex_<case>.yaml) and --claims-dir (the
claims' evidence.json); what is absent is learned here (one seed of --trials).  Writes, raw data
first: drive.json (everything, with the drive rule), drive_landings.csv, drive_learning.csv,
drive_seeds.csv, then drive_current.png/.svg and summary.md (sentences computed from the data).
"""

from __future__ import annotations

import json
import math
import statistics
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from drake_hopleg.analysis.drive import drive_peak, over_limit_time
from drake_hopleg.cli import study
from drake_hopleg.landing.objective import (
    DRIVE_PROTECTING,
    LEG_RLPF_BETA,
    LEG_RLPF_WEIGHTING,
    DropObjective,
    LearningJob,
    run_learning_jobs,
)
from drake_hopleg.landing.recheck import recheck_records
from drake_hopleg.landing.reflex import NO_REFLEX, Reflex
from drake_hopleg.results import atomic_write_json, atomic_write_text, json_clean, write_table_csv
from drake_hopleg.scenario import CASES, Scenario, load_scenario
from drake_hopleg.trial.safety import (
    ANSWER_DRIVE,
    DRIVE_RULE_TEXT,
    DRIVES,
    MOTOR_LIMIT_ALLOWANCE,
    PAPER_DRIVE,
    drive_label,
    safety_check,
)
from drake_hopleg.trial.simulate import simulate_drop

SEEDS, QUICK_SEEDS = 4, 2  # drive-protecting learning seeds per case
TRIALS, QUICK_TRIALS = 150, 20  # RLPF trials per seed
RECHECK = 5  # best distinct candidates (and modes) of each run re-checked at 'accurate'
LANDING_COLUMNS = ("case", "drive", "reflex", "t1", "t2", "theta_r", "tau_star",
                   "motor_torque_at_link", "current", "margin_link", "margin_motor",
                   "margin_current", "safe", "violations", "peak_phase", "peak_after_impact_ms",
                   "peak_voltage", "voltage_saturated", "resistive_share", "back_emf_share",
                   "cause", "over_limit_ms")
LEARNING_COLUMNS = ("case", "drive", "seed", "trials", "drive_inside_trials", "safe_trials",
                    "least_current", "least_violation", "best_t1", "best_t2", "best_theta_r",
                    "best_tau_star", "best_current", "best_motor_torque_at_link",
                    "best_safe", "best_drive_inside", "best_violation")


def landing_row(case: str, config: Scenario, reflex: Reflex, label: str) -> dict[str, Any]:
    """One drop of `config` with `reflex`, its three limits and where the current peaks."""
    result = simulate_drop(config, reflex.as_tuple() if reflex.active else None)
    verdict = safety_check(result, config)
    peak = drive_peak(result, config)
    limit = config.controller.current_limit * (1.0 + MOTOR_LIMIT_ALLOWANCE)
    over = over_limit_time(result, limit)
    margins = verdict.margins()
    return dict(
        case=case, drive=("current-limited" if config.controller.current_limit_enabled
                          else "unlimited"), reflex=label,
        t1=reflex.t1, t2=reflex.t2, theta_r=reflex.theta_r,
        tau_star=verdict.peak_link_torque,
        motor_torque_at_link=config.transmission.gear_ratio * verdict.peak_motor_torque,
        current=verdict.peak_current, margin_link=margins["link_torque"],
        margin_motor=margins["motor_torque"], margin_current=margins["current"],
        safe=verdict.safe, violations="; ".join(verdict.violations),
        peak_phase=peak.phase, peak_after_impact_ms=1e3 * peak.after_impact,
        peak_voltage=peak.voltage, voltage_saturated=peak.voltage_saturated,
        resistive_share=peak.resistive_share, back_emf_share=peak.back_emf_share,
        cause=peak.cause,
        over_limit_ms="; ".join(f"{phase} {1e3 * s:.0f}" for phase, s in over.items() if s > 0),
        series=dict(time=result.series.time, current=result.series.current))


def claims_seed_reflexes(claims_dir: Path | None) -> dict[str, dict[str, list[Reflex]]]:
    """{case: {kind: [reflex per seed]}} from the claims' evidence.json ({} when absent); kind
    "best" is the timed reflex (the one dropped here), "detected" the contact-triggered one."""
    path = None if claims_dir is None else claims_dir / "evidence.json"
    if path is None or not path.is_file():
        return {}
    evidence = json.loads(path.read_text(encoding="utf-8"))
    out: dict[str, dict[str, list[Reflex]]] = {}
    for case, entry in evidence.get("cases", {}).items():
        for row in entry.get("seeds", []):
            out.setdefault(case, {}).setdefault(row["kind"], []).append(
                Reflex(row["t1"], row["t2"], row["theta_r"]))
    return out


def learn(jobs: list[LearningJob], *, workers: int | None) -> list[dict[str, Any]]:
    """Runs the jobs, re-checks each run's best at 'accurate'; one summary per job."""
    records = run_learning_jobs(jobs, workers=workers, progress=False)
    out = []
    for job, recs in zip(jobs, records, strict=True):
        metrics = [r["metrics"] for r in recs]
        entry: dict[str, Any] = dict(case=job.objective.case, seed=job.seed, trials=job.trials,
                                     reward_rule=job.objective.reward_rule)
        if job.objective.reward_rule == DRIVE_PROTECTING:
            entry.update(
                drive_inside_trials=sum(bool(m.get("drive_inside")) for m in metrics),
                safe_trials=sum(bool(m.get("safe")) for m in metrics),
                least_current=min((m["peak_current"] for m in metrics
                                   if math.isfinite(m.get("peak_current", math.nan))),
                                  default=math.nan),
                least_violation=min((m["violation"] for m in metrics), default=math.inf))
        if any(not r["failed"] for r in recs):
            best = recheck_records(recs, job.objective, top=RECHECK).best
            entry["best"] = best.reflex
        else:
            entry["best"] = None
        out.append(entry)
    return out


def _median_seed(reflexes: list[Reflex], config: Scenario) -> tuple[Reflex, list[float]]:
    """The reflex of median tau* on `config` and every seed's tau* [N m]."""
    taus = [simulate_drop(config, r.as_tuple()).metrics.peak_link_torque for r in reflexes]
    order = sorted(range(len(taus)), key=lambda i: taus[i])
    return reflexes[order[(len(order) - 1) // 2]], taus


def run(argv: Sequence[str] | None = None) -> dict[str, Path]:
    """Parses `argv`, runs the study and writes its results: {name: file written}."""
    parser = study.study_parser(__doc__, default_out="results/drive", raw_description=True,
                                workers=True,
                                quick_help="short mode: 2 seeds x 20 trials, 0.35 s horizon")
    parser.add_argument("--reflex-dir", type=Path, default=None,
                        help="Fig. 7's folder (best_reflex_<case>.yaml, the paper's drive)")
    parser.add_argument("--claims-dir", type=Path, default=None,
                        help="the claims' folder (evidence.json, the answer's drive)")
    parser.add_argument("--seeds", type=int, default=None, help="drive-protecting seeds")
    parser.add_argument("--trials", type=int, default=None, help="RLPF trials per seed")
    args = parser.parse_args(argv)
    seeds = args.seeds or (QUICK_SEEDS if args.quick else SEEDS)
    trials = args.trials or (QUICK_TRIALS if args.quick else TRIALS)
    if seeds < 1 or trials < 2:
        parser.error(f"--seeds must be >= 1 and --trials >= 2, got {seeds}, {trials}")
    start = time.perf_counter()
    horizon = study.quick_overrides(args.quick)
    configs = {(case, d.name): d.applied_to(load_scenario(case, overrides=horizon))
               for case in CASES for d in DRIVES}
    rlpf = (("weighting", LEG_RLPF_WEIGHTING), ("beta", LEG_RLPF_BETA))

    fig7: dict[str, Reflex] = {}
    for case in CASES:
        path = None if args.reflex_dir is None else args.reflex_dir / f"best_reflex_{case}.yaml"
        if path is not None and path.is_file():
            fig7[case] = Reflex.read(path)
    claimed = claims_seed_reflexes(args.claims_dir)
    jobs = [LearningJob(DropObjective.from_config(configs[case, PAPER_DRIVE.name], case=case,
                                                  reward_rule=DRIVE_PROTECTING),
                        "rlpf", seed, trials, batch=min(10, trials), optimizer_settings=rlpf)
            for case in CASES for seed in range(seeds)]
    missing = [case for case in CASES if case not in fig7]
    jobs += [LearningJob(DropObjective.from_config(configs[case, PAPER_DRIVE.name], case=case),
                         "rlpf", 0, trials, batch=min(10, trials), optimizer_settings=rlpf,
                         label="fig7") for case in missing]
    missing_claims = [case for case in CASES if "best" not in claimed.get(case, {})]
    jobs += [LearningJob(DropObjective.from_config(configs[case, ANSWER_DRIVE.name], case=case),
                         "rlpf", 0, trials, batch=min(10, trials), optimizer_settings=rlpf,
                         label="claims") for case in missing_claims]
    learned = learn(jobs, workers=args.workers)
    for job, entry in zip(jobs, learned, strict=True):
        if job.label == "fig7" and entry["best"] is not None:
            fig7[job.objective.case] = entry["best"]
        if job.label == "claims" and entry["best"] is not None:
            claimed.setdefault(job.objective.case, {})["best"] = [entry["best"]]
    protecting = [e for job, e in zip(jobs, learned, strict=True) if not job.label]

    landings, seed_rows = [], []
    for case in CASES:
        answer_config = configs[case, ANSWER_DRIVE.name]
        median, taus = (_median_seed(claimed[case]["best"], answer_config)
                        if claimed.get(case, {}).get("best") else (None, []))
        reflexes = [("no reflex", NO_REFLEX), ("Fig. 7 reflex (paper's drive)", fig7.get(case)),
                    ("claims reflex (current-limited, median seed)", median)]
        reflexes += [(f"drive-protecting, seed {e['seed']}", e["best"])
                     for e in protecting if e["case"] == case and e["best"] is not None][:1]
        for drive in DRIVES:
            for label, reflex in reflexes:
                if reflex is not None:
                    landings.append(landing_row(case, configs[case, drive.name], reflex, label))
        for seed, reflex in enumerate(claimed.get(case, {}).get("best", [])):
            for drive in DRIVES:
                row = landing_row(case, configs[case, drive.name], reflex, "claims reflex")
                seed_rows.append({k: row[k] for k in ("case", "drive", "tau_star",
                                                      "motor_torque_at_link", "current", "safe")}
                                 | dict(seed=seed))
    learning_rows = []
    for e in protecting:
        config = configs[e["case"], PAPER_DRIVE.name]
        row = dict(case=e["case"], drive=PAPER_DRIVE.name, seed=e["seed"], trials=e["trials"],
                   drive_inside_trials=e["drive_inside_trials"], safe_trials=e["safe_trials"],
                   least_current=e["least_current"], least_violation=e["least_violation"])
        if e["best"] is not None:
            b = landing_row(e["case"], config, e["best"], "drive-protecting")
            verdict_inside = b["margin_motor"] >= -MOTOR_LIMIT_ALLOWANCE and \
                b["margin_current"] >= -MOTOR_LIMIT_ALLOWANCE
            row.update(best_t1=b["t1"], best_t2=b["t2"], best_theta_r=b["theta_r"],
                       best_tau_star=b["tau_star"],
                       best_current=b["current"],
                       best_motor_torque_at_link=b["motor_torque_at_link"],
                       best_safe=b["safe"], best_drive_inside=verdict_inside,
                       best_violation=sum(max(0.0, -b[k]) for k in
                                          ("margin_link", "margin_motor", "margin_current")))
        learning_rows.append(row)

    result = dict(
        drive_rule=DRIVE_RULE_TEXT, answer_drive=ANSWER_DRIVE.name,
        drives={d.name: dict(description=d.description,
                             label=drive_label(configs[CASES[0], d.name])) for d in DRIVES},
        current_limit=configs[CASES[0], PAPER_DRIVE.name].controller.current_limit,
        quick=bool(args.quick), seeds=seeds, trials=trials,
        landings=[{k: v for k, v in r.items() if k != "series"} for r in landings],
        drive_protecting=learning_rows, seed_rows=seed_rows,
        feasible=summarize_feasibility(learning_rows),
        elapsed_s=time.perf_counter() - start)
    out = args.out
    paths = dict(json=out / "drive.json", landings=out / "drive_landings.csv",
                 learning=out / "drive_learning.csv", seeds=out / "drive_seeds.csv",
                 summary=out / "summary.md")
    atomic_write_json(paths["json"], json_clean(result))
    write_table_csv(paths["landings"], [{k: r[k] for k in LANDING_COLUMNS} for r in landings],
                    LANDING_COLUMNS)
    write_table_csv(paths["learning"], learning_rows, LEARNING_COLUMNS)
    write_table_csv(paths["seeds"], seed_rows, ("case", "drive", "seed", "tau_star",
                                                 "motor_torque_at_link", "current", "safe"))
    plot(out, landings, configs)
    atomic_write_text(paths["summary"], drive_summary_markdown(result))
    study.print_written(paths)
    return paths


def summarize_feasibility(rows: list[dict[str, Any]]) -> dict[str, Any]:
    """Per case: trials, trials inside the drive limits, safe trials, the least current [A]."""
    out = {}
    for case in CASES:
        mine = [r for r in rows if r["case"] == case]
        out[case] = dict(
            seeds=len(mine), trials=sum(r["trials"] for r in mine),
            drive_inside_trials=sum(r["drive_inside_trials"] for r in mine),
            safe_trials=sum(r["safe_trials"] for r in mine),
            least_current=min((r["least_current"] for r in mine), default=math.nan),
            best_tau_star=[r.get("best_tau_star", math.nan) for r in mine],
            feasible=any(r["drive_inside_trials"] > 0 for r in mine))
    return out


def drive_summary_markdown(result: dict[str, Any]) -> str:
    """summary.md of the study: the drive rule and sentences computed from `result`."""
    lines = ["# The drive: where the motor limits are exceeded, and the drive rule", "",
             result["drive_rule"], ""]
    sentences = []
    for case in CASES:
        rows = {(r["drive"], r["reflex"]): r for r in result["landings"] if r["case"] == case}
        none = rows.get((PAPER_DRIVE.name, "no reflex"))
        fig7 = rows.get((PAPER_DRIVE.name, "Fig. 7 reflex (paper's drive)"))
        if none:
            sentences.append(
                f"On the paper's drive the {case} leg without reflex peaks at "
                f"{none['current']:.1f} A (N Kt i {none['motor_torque_at_link']:.0f} N m) at "
                f"{none['peak_phase']} ({none['peak_after_impact_ms']:+.0f} ms): "
                f"{none['cause']}.")
        if fig7:
            sentences.append(
                f"With Fig. 7's reflex it peaks at {fig7['current']:.1f} A at "
                f"{fig7['peak_phase']} ({fig7['peak_after_impact_ms']:+.0f} ms after impact; "
                f"over the limit: {fig7['over_limit_ms'] or 'never'} ms by phase).")
        feas = result["feasible"].get(case, {})
        if feas.get("seeds"):
            inside = feas["drive_inside_trials"]
            sentences.append(
                f"The drive-protecting search ({feas['seeds']} seeds, {feas['trials']} trials) "
                + (f"found {inside} trials inside both drive limits."
                   if inside else
                   f"found no reflex that keeps the unlimited drive inside its limits: the "
                   f"least peak current was {feas['least_current']:.1f} A against the "
                   f"{result['current_limit']:g} A limit."))
        clamped = [r for r in result["seed_rows"] if r["case"] == case
                   and r["drive"] == ANSWER_DRIVE.name]
        if clamped:
            taus = [r["tau_star"] for r in clamped]
            sentences.append(
                f"On the current-limited drive the claims' {len(clamped)} learned reflexes give "
                f"tau* median {statistics.median(taus):.0f} N m (range {min(taus):.0f}-"
                f"{max(taus):.0f}), {sum(bool(r['safe']) for r in clamped)} of {len(clamped)} "
                f"inside all three limits.")
    lines += [" ".join(sentences), "", "The claims' learned reflexes (one per seed, learned on "
              "the current-limited drive) dropped on each drive, medians over the seeds:", "",
              "| case | drive | seeds | tau* (N m) | N Kt i (N m) | i (A) | inside all three |",
              "|---|---|---|---|---|---|---|"]
    for case in CASES:
        for drive in DRIVES:
            mine = [r for r in result["seed_rows"] if r["case"] == case
                    and r["drive"] == drive.name]
            if not mine:
                continue

            def med(key: str, rows: list[dict[str, Any]] = mine) -> float:
                return statistics.median(r[key] for r in rows)

            lines.append(f"| {case} | {drive.name} | {len(mine)} | {med('tau_star'):.0f} | "
                         f"{med('motor_torque_at_link'):.0f} | {med('current'):.1f} | "
                         f"{sum(bool(r['safe']) for r in mine)} of {len(mine)} |")
    lines += ["", "Every landing (accurate fidelity):", "",
              "| case | drive | reflex | tau* (N m) | N Kt i (N m) | "
              "i (A) | margins link / motor / current | safe | current peak: phase, cause |",
              "|---|---|---|---|---|---|---|---|---|"]
    for r in result["landings"]:
        lines.append(
            f"| {r['case']} | {r['drive']} | {r['reflex']} | {r['tau_star']:.1f} | "
            f"{r['motor_torque_at_link']:.0f} | {r['current']:.1f} | "
            f"{100 * r['margin_link']:+.0f} / {100 * r['margin_motor']:+.0f} / "
            f"{100 * r['margin_current']:+.0f} % | {'yes' if r['safe'] else 'no'} | "
            f"{r['peak_phase']} ({r['peak_after_impact_ms']:+.0f} ms), {r['cause']} |")
    return "\n".join(lines) + "\n"


def plot(out: Path, landings: list[dict[str, Any]], configs: dict) -> None:
    """drive_current.png: the current of each landing on both drives, with the limit."""
    study.finish_figure(draw(landings, configs), out, "drive_current", dpi=130, tight=False)


def draw(landings: list[dict[str, Any]], configs: dict):
    """The current of each landing, one panel per case and drive, with the limit; one legend for
    all panels, below them, so that no legend covers the band near -limit where the clamp
    acts (one colour per reflex in every panel)."""
    plt = study.pyplot()
    fig, axes = plt.subplots(2, 2, figsize=(11, 7.0), layout="constrained", sharex=True)
    reflexes = list(dict.fromkeys(r["reflex"] for r in landings))
    colours = {name: f"C{k}" for k, name in enumerate(reflexes)}
    for row_axes, case in zip(axes, CASES, strict=True):
        for ax, drive in zip(row_axes, DRIVES, strict=True):
            config = configs[case, drive.name]
            for r in landings:
                if r["case"] == case and r["drive"] == drive.name:
                    s = r["series"]
                    ax.plot(1e3 * s["time"], s["current"], lw=1.0, color=colours[r["reflex"]],
                            label=r["reflex"])
            limit = config.controller.current_limit
            for sign in (1, -1):
                ax.axhline(sign * limit, color="k", ls="--", lw=0.8,
                           label="current limit" if sign > 0 else None)
            ax.set_title(f"{case}: {drive_label(config)}", fontsize=9)
            ax.set_ylabel("current i [A]")
            ax.grid(alpha=0.3)
    handles: dict[str, Any] = {}
    for ax in axes.ravel():
        for handle, label in zip(*ax.get_legend_handles_labels(), strict=True):
            handles.setdefault(label, handle)
    fig.legend(handles.values(), handles.keys(), loc="outside lower center", ncols=2,
               fontsize=7)
    for ax in axes[-1]:
        ax.set_xlabel("time since release [ms]")
    fig.suptitle("The drive: motor current of the landings on both drives (Fig. 8/9 "
                 "companion); dashed: the current limit of each drive")
    return fig


def main(argv: Sequence[str] | None = None) -> int:
    """Runs the study (options: ``--help``); the exit code, 0 on success."""
    run(argv)
    return 0


if __name__ == "__main__":
    sys.exit(main())

