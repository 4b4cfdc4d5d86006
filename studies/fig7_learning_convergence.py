"""Fig. 7: learning convergence of the landing reflex, and RLPF against its baselines.

1. RLPF (sequential, as in the paper) learns (t1, t2, theta_r) over 500 drops (--quick: 40) for
   the compliant and the rigid case; reward per trial and best so far (the paper's Fig. 7 shows
   the rigid case).
2. RLPF, uniform random search, PoWER (started at the centre) and CMA-ES on the same budget for
   the rigid case, several seeds: median best-so-far reward and its spread (min-max band).

Independent runs execute in parallel on --workers processes (each run is serial in its worker,
so the records equal those of `hopleg learn --batch 1` with the same seed).  The runs explore at
the fast fidelity; then, per case, the best distinct trials and modes of all its runs are
simulated again at the accurate fidelity (`drake_hopleg.landing.recheck`, --recheck) and the
accurate best is the case's reflex.  The paper's drive and reward (the drive rule,
drake_hopleg.trial.safety.DRIVE_RULE_TEXT; the drive is named in the titles and the JSON).
Writes into --out, raw data first: fig7_trials.csv (every
trial of every run, fast), fig7_rechecked_<case>.csv (the re-checked candidates at both
fidelities), fig7_runs.json (settings, the best of each run at fast, the re-checked best of each
case), best_reflex_compliant.yaml and best_reflex_rigid.yaml (the accurate best of each case;
`hopleg drop --reflex-file`), then fig7_learning_convergence.png/.svg and
fig7_optimizer_comparison.png/.svg.  --replot remakes the figures from the CSV.
"""

from __future__ import annotations

import argparse
import csv
import io
import os
import sys
import time
from collections import defaultdict
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from drake_hopleg.cli import study
from drake_hopleg.landing.objective import LEG_RLPF_BETA, LEG_RLPF_WEIGHTING
from drake_hopleg.landing.recheck import RECHECK_TOP
from drake_hopleg.landing.reflex import Reflex
from drake_hopleg.results import atomic_write_json, atomic_write_text
from drake_hopleg.scenario import load_scenario
from drake_hopleg.trial.safety import drive_label, drive_record

CASES = ("compliant", "rigid")
METHODS = ("rlpf", "random", "power", "cmaes")
METHOD_LABELS = {"rlpf": "RLPF", "random": "uniform random", "power": "PoWER (centre start)",
                 "cmaes": "CMA-ES"}
COLUMNS = ("part", "case", "optimizer", "seed", "trial", "reward", "failed", "t1", "duration",
           "t2", "theta_r", "tau_max", "impact_time", "peak_grf", "reason")


def _sizes(quick: bool) -> dict:
    if quick:
        return {"convergence_trials": 40, "comparison_seeds": 1, "comparison_trials": 20}
    # 2 x 500 + 4 methods x 3 seeds x 200 = 3400 trials: ~7.5 min on one core at 0.13 s/trial
    # (the reproduce command runs it beside the envelope sweep, so a full report stays < 15 min).
    return {"convergence_trials": 500, "comparison_seeds": 3, "comparison_trials": 200}


def _simulate(args: argparse.Namespace) -> None:
    from drake_hopleg.landing.objective import DropObjective, LearningJob, run_learning_jobs
    from drake_hopleg.landing.recheck import recheck_records, write_rechecked_reflex
    from drake_hopleg.learning.modes import extract_modes

    sizes = _sizes(args.quick)
    objectives = {case: DropObjective.for_case(case) for case in CASES}
    rlpf = (("weighting", args.weighting), ("beta", args.beta))
    jobs = [LearningJob(objectives[case], "rlpf", 0, sizes["convergence_trials"],
                        optimizer_settings=rlpf, label="convergence") for case in CASES]
    jobs += [LearningJob(objectives["rigid"], method, seed, sizes["comparison_trials"],
                         optimizer_settings=rlpf if method == "rlpf" else (),
                         label="comparison")
             for method in METHODS for seed in range(sizes["comparison_seeds"])]
    total = sum(job.trials for job in jobs)
    print(f"{len(jobs)} runs, {total} drops on {args.workers or os.cpu_count()} workers",
          flush=True)
    start = time.perf_counter()
    all_records = run_learning_jobs(jobs, workers=args.workers)
    wall = time.perf_counter() - start

    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    writer.writerow(COLUMNS)
    runs = []
    pooled: dict[str, list[dict]] = defaultdict(list)
    for job, records in zip(jobs, all_records, strict=True):
        case = job.objective.case
        for r in records:
            m, p = r["metrics"], r["params"]
            t1, t2, theta_r = Reflex.from_params(p).as_tuple()
            writer.writerow([job.label, case, job.optimizer, job.seed, r["trial"],
                             repr(r["reward"]), "true" if r["failed"] else "false",
                             repr(t1), repr(p["duration"]), repr(t2), repr(theta_r),
                             repr(m.get("tau_max")), repr(m.get("impact_time")),
                             repr(m.get("peak_grf")), r["reason"]])
        best = max(records, key=lambda r: r["reward"])
        t1, t2, theta_r = Reflex.from_params(best["params"]).as_tuple()
        label = f"{job.label}/{job.optimizer}/seed {job.seed}"
        pooled[case] += [dict(r, run=label) for r in records]
        run = {"part": job.label, "case": case, "optimizer": job.optimizer, "seed": job.seed,
               "trials": job.trials, "failed": sum(bool(r["failed"]) for r in records),
               "fidelity": job.objective.fidelity,
               "best": {"trial": best["trial"], "reward": best["reward"], "t1": t1, "t2": t2,
                        "theta_r": theta_r, "tau_max": best["metrics"].get("tau_max"),
                        "impact_time": best["metrics"].get("impact_time"),
                        "t1_minus_impact": t1 - best["metrics"].get("impact_time")}}
        runs.append(run)
    atomic_write_text(args.out / "fig7_trials.csv", buffer.getvalue())
    # The accurate re-check, per case over all its runs (the records of one space).
    checks, start = {}, time.perf_counter()
    for case, records in pooled.items():
        u = np.array([r["u"] for r in records], dtype=float)
        modes = extract_modes(u, [r["reward"] for r in records],
                              failed=[r["failed"] for r in records])
        checks[case] = recheck_records(records, objectives[case], modes=modes,
                                       top=args.recheck)
    recheck_wall = time.perf_counter() - start
    best_reflex = {}
    for case, checked in checks.items():
        checked.write_csv(args.out / f"fig7_rechecked_{case}.csv")
        write_rechecked_reflex(args.out / f"best_reflex_{case}.yaml", checked)
        best_reflex[case] = dict(checked.best_summary(), run=checked.best.run,
                                 recheck=checked.summary())
    atomic_write_json(args.out / "fig7_runs.json", {
        "figure": "Fig. 7", **drive_record(objectives["rigid"].config()), "quick": args.quick,
        "sizes": sizes, "weighting": args.weighting,
        "wall_s": wall, "drops": total, "recheck_wall_s": recheck_wall, "runs": runs,
        "best_reflex": best_reflex})
    print(f"simulated {total} drops in {wall:.1f} s ({total / wall:.1f} drops/s); re-checked "
          f"{sum(len(c.trials) for c in checks.values())} at 'accurate' in {recheck_wall:.1f} s")
    for case, b in best_reflex.items():
        print(f"  best reflex {case} ({b['run']}, trial {b['trial']}): r {b['reward']:.5f} "
              f"(tau* {b['tau_max']:.2f} N m, accurate; fast {b['fast_tau_max']:.2f} N m)")
    for run in runs:
        b = run["best"]
        print(f"  {run['part']:<11} {run['case']:<9} {run['optimizer']:<6} seed {run['seed']}: "
              f"best r {b['reward']:.5f} (tau* {b['tau_max']:.2f} N m) at trial {b['trial']}; "
              f"t1 {b['t1']:.4f} t2 {b['t2']:.4f} s, theta_r {b['theta_r']:.3f} rad, "
              f"t1 - impact {1e3 * b['t1_minus_impact']:+.1f} ms; {run['failed']} failed")


def _load(path: Path) -> dict:
    """{(part, case, optimizer, seed): {"reward", "failed", "tau_max": array}} from the CSV."""
    runs: dict = defaultdict(lambda: {"reward": [], "failed": [], "tau_max": []})
    with open(path, newline="", encoding="utf-8") as handle:
        for row in csv.DictReader(handle):
            key = (row["part"], row["case"], row["optimizer"], int(row["seed"]))
            runs[key]["reward"].append(float(row["reward"]))
            runs[key]["failed"].append(row["failed"] == "true")
            runs[key]["tau_max"].append(float(row["tau_max"]))
    return {k: {n: np.array(v) for n, v in d.items()} for k, d in runs.items()}


def best_tau_so_far(reward: np.ndarray, failed: np.ndarray, tau_max: np.ndarray) -> np.ndarray:
    """After each trial, the tau* [N m] of the best-rewarded trial so far (the optimizer's best;
    failed trials, reward 0 and tau* NaN, never count): one value per trial, NaN only before the
    first trial that did not fail."""
    score = np.where(failed | ~np.isfinite(reward), -np.inf, reward)
    best = np.full(reward.size, np.nan)
    current, where = -np.inf, -1
    for k, value in enumerate(score):
        if value > current:
            current, where = value, k
        if where >= 0:
            best[k] = tau_max[where]
    return best


def comparison_curves(runs: dict) -> dict[str, np.ndarray]:
    """{optimizer: (seeds x trials) best tau* so far} of the comparison part, rigid case."""
    curves: dict[str, list[np.ndarray]] = defaultdict(list)
    for key, d in sorted(runs.items()):
        if key[0] == "comparison":
            curves[key[2]].append(best_tau_so_far(d["reward"], d["failed"], d["tau_max"]))
    return {method: np.array(c) for method, c in curves.items()}


def _plot(out: Path) -> None:
    runs = _load(out / "fig7_trials.csv")
    plt = study.pyplot()
    fig, axes = plt.subplots(1, 2, figsize=(11, 4), layout="constrained", sharey=False)
    for ax, case in zip(axes, CASES, strict=True):
        key = next(k for k in runs if k[0] == "convergence" and k[1] == case)
        reward, failed = runs[key]["reward"], runs[key]["failed"]
        trial = np.arange(reward.size)
        ax.plot(trial[~failed], reward[~failed], ".", ms=3, alpha=0.6, color="tab:blue",
                label="reward of trial")
        if failed.any():
            ax.plot(trial[failed], reward[failed], "x", ms=3, color="tab:red",
                    label=f"failed ({int(failed.sum())}), r = 0")
        ax.plot(trial, np.maximum.accumulate(reward), "k-", lw=1.5, label="best so far")
        ok = reward[~failed]
        ax.set_ylim(max(0.0, ok.min() - 0.03) if not failed.any() else -0.02,
                    min(1.0, ok.max() + 0.02))
        ax.set_title(f"{case} case (Kh = {'930' if case == 'compliant' else '6000'} N m/rad)")
        ax.set_xlabel("trial [-]")
        ax.set_ylabel(r"reward $r = e^{-0.001\,\tau^*}$ [-]")
        ax.grid(True, alpha=0.3)
        ax.legend(loc="lower right", fontsize=8)
    drive = drive_label(load_scenario("rigid"))
    fig.suptitle(f"Fig. 7: learning convergence of the landing reflex (RLPF), the paper's "
                 f"reward\n{drive}")
    study.finish_figure(fig, out, "fig7_learning_convergence", dpi=150, tight=False)

    fig = draw_comparison(comparison_curves(runs), drive=drive)
    study.finish_figure(fig, out, "fig7_optimizer_comparison", dpi=150, tight=False)
    print(f"wrote {out}/fig7_learning_convergence.png/.svg, fig7_optimizer_comparison.png/.svg")


def draw_comparison(curves: dict[str, np.ndarray], *, drive: str):
    """The companion figure: per optimizer the median over seeds of the best tau* so far [N m]
    (band = min to max), every curve to the last trial, its end marked and valued (the curves
    meet on a plateau within a fraction of a N m: distinct line styles keep each visible)."""
    plt = study.pyplot()
    fig, ax = plt.subplots(figsize=(7.5, 4.5), layout="constrained")
    styles = dict(zip(METHODS, (("k", "-"), ("tab:orange", "--"), ("tab:green", "-."),
                                ("tab:purple", ":")), strict=True))
    for method in METHODS:
        if method not in curves:
            continue
        color, style = styles[method]
        runs = curves[method]
        trial = np.arange(1, runs.shape[1] + 1)
        with np.errstate(all="ignore"):  # all-NaN columns before any run's first success
            median = np.nanmedian(runs, axis=0) if np.isfinite(runs).any() else runs[0]
        ax.plot(trial, median, color=color, ls=style, lw=1.6,
                label=f"{METHOD_LABELS[method]} (median of {len(runs)}): "
                      f"{median[-1]:.1f} N m at trial {trial[-1]}")
        ax.plot([trial[-1]], [median[-1]], "o", color=color, ms=5)
        ax.fill_between(trial, np.nanmin(runs, axis=0), np.nanmax(runs, axis=0), color=color,
                        alpha=0.12)
    ax.set_xscale("log")
    ax.set_xlabel("trial [-]")
    ax.set_ylabel(r"best $\tau^*$ so far (peak link torque) [N m]")
    ax.set_title("Fig. 7 (companion): RLPF vs baselines, rigid case, same budget\n"
                 f"median over seeds, band = min to max; {drive}", fontsize=9)
    ax.grid(True, which="both", alpha=0.3)
    fig.legend(loc="outside lower center", ncols=2, fontsize=8)
    return fig


def main(argv: Sequence[str] | None = None) -> int:
    parser = study.study_parser(
        __doc__, default_out="results/fig7", raw_description=True,
        quick_help="short mode: 40 trials per case, 1 seed x 20 trials per method")
    parser.add_argument("--workers", type=int, default=None,
                        help="worker processes (default: all cores)")
    parser.add_argument("--beta", type=float, default=LEG_RLPF_BETA,
                        help="RLPF sharpening exponent (default %(default)s)")
    parser.add_argument("--weighting", choices=("raw", "sharpened"), default=LEG_RLPF_WEIGHTING,
                        help="RLPF resampling weights (default sharpened; raw is the paper's "
                             "R_i / sum R)")
    parser.add_argument("--recheck", type=int, default=RECHECK_TOP, metavar="N",
                        help="per case, the N best distinct trials and modes of all its runs "
                             "re-simulated at the accurate fidelity (default %(default)s)")
    parser.add_argument("--replot", action="store_true",
                        help="only remake the figures from --out/fig7_trials.csv")
    args = parser.parse_args(argv)
    if args.workers is not None and args.workers < 1:
        parser.error(f"--workers must be >= 1, got {args.workers}")
    if args.recheck < 1:
        parser.error(f"--recheck must be >= 1 (the reflexes are reported at 'accurate'), got "
                     f"{args.recheck}")
    if args.replot:
        if not (args.out / "fig7_trials.csv").exists():
            parser.error(f"--replot: {args.out / 'fig7_trials.csv'} does not exist")
    else:
        _simulate(args)
    _plot(args.out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
