"""Sensor and actuator delays (announced in the paper's introduction, never shown): peak link
torque vs a sensing delay and vs an actuation delay of 0-20 ms, compliant vs rigid.

The reflex is FIXED: the best timed reflex learned at zero delay (RLPF, 500 trials; --quick:
24; or read from --reflex-dir) is replayed at every delay, next to the leg without a reflex.
With --relearn-ms (default in full mode: 10 20; none in --quick) the reflex is also re-learned
at those delays (--relearn-trials each) to show what adaptation recovers.  The sensing delay
holds back every measurement the impedance controller uses (knee angle and velocity, deflection
torque); the actuation delay holds back the motor voltage; both in whole 1 kHz periods, with one
diagram whose delay buffers are --max-delay long (controller.max_delay).  A trial whose loop
goes unstable is marked failed (reason in the table).  Saves delays.csv / .json, then the
figure (PNG, SVG).
"""

from __future__ import annotations

import copy
import math
import sys
import time
from collections.abc import Sequence
from pathlib import Path

from drake_hopleg.cli import study
from drake_hopleg.cli.options import learning_trials
from drake_hopleg.landing.learn import learn_best_reflex
from drake_hopleg.landing.reflex import NO_REFLEX
from drake_hopleg.results import atomic_write_json, atomic_write_text, json_clean
from drake_hopleg.scenario import load_scenario
from drake_hopleg.trial.simulate import simulate_drop

STEM = "sensor_actuator_delays"
KINDS = {"sensing": "sensor_delay", "actuation": "actuation_delay"}


def delayed(config, kind: str, delay_ms: float):
    probe = copy.deepcopy(config)
    setattr(probe.controller, KINDS[kind], round(delay_ms) * 1e-3)
    return probe


def sensing_vs_actuation(rows: Sequence[dict]) -> float:
    """Largest |tau*(sensing delay d) - tau*(actuation delay d)| over cases and delays [N m]."""
    by_key = {(r["case"], r["kind"], r["delay_ms"]): r for r in rows}
    diffs = [abs(r["tau_fixed"] - by_key[(r["case"], "actuation", r["delay_ms"])]["tau_fixed"])
             for r in rows if r["kind"] == "sensing"
             and (r["case"], "actuation", r["delay_ms"]) in by_key]
    return max(diffs) if diffs else math.nan


def relearned(probe, args, executor, path: Path, none) -> dict:
    """The reflex re-learned at the delay of `probe` (RLPF, --relearn-trials), written to
    `path`: its tau*, times, theta_r and the trial that found it (trial 0 is the learner's
    prior, no reflex: a re-learned reflex from trial 0 means the reward never moved).  Not
    learned when the leg without a reflex fails at this delay (`none`: its metrics): the
    learner starts from that drop, and a limit-cycling impedance loop has nothing to start
    from; the reason is recorded instead."""
    if none.failed:
        return dict(reason_relearned=f"not re-learned: without a reflex the drop fails "
                                     f"({none.reason})")
    learned = learn_best_reflex(probe, trials=args.relearn_trials, seed=args.seed,
                                executor=executor, weighting=args.weighting)
    learned.reflex.write(path, reward=learned.reward, trial=learned.trial)
    return dict(tau_relearned=learned.tau_max, relearned_t1=learned.t1,
                relearned_t2=learned.t2, relearned_theta_r=learned.theta_r,
                relearned_trial=learned.trial)


def plot(data: dict, out: Path) -> list[Path]:
    plt = study.pyplot()
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.3), sharey=True)
    colors = {"compliant": "tab:blue", "rigid": "tab:orange"}
    for ax, kind in zip(axes, KINDS, strict=True):
        for index, case in enumerate(data["cases"]):
            rows = [r for r in data["rows"] if r["case"] == case and r["kind"] == kind]
            d = [r["delay_ms"] for r in rows]
            fixed = [math.nan if r["failed_fixed"] else r["tau_fixed"] for r in rows]
            none = [math.nan if r["failed_none"] else r["tau_none"] for r in rows]
            ax.plot(d, fixed, "-o", color=colors.get(case), label=f"{case}, fixed reflex")
            ax.plot(d, none, ":s", color=colors.get(case), label=f"{case}, no reflex")
            top = 0.98 - 0.08 * index  # the case's height on the top edge, axes units
            for kind_key, marker_y in (("fixed", top), ("none", top - 0.04)):
                # A failed trial at its tau* when it has one, else on the top edge of the axis.
                for r in rows:
                    if not r[f"failed_{kind_key}"]:
                        continue
                    tau = r[f"tau_{kind_key}"]
                    finite = tau is not None and math.isfinite(tau)
                    ax.plot([r["delay_ms"]], [tau if finite else marker_y], "x",
                            color=colors.get(case), ms=9, mew=2, clip_on=False,
                            transform=ax.transData if finite else ax.get_xaxis_transform(),
                            label=f"{case}, failed trial")
            re = [(r["delay_ms"], r["tau_relearned"]) for r in rows
                  if r["tau_relearned"] is not None and math.isfinite(r["tau_relearned"])]
            if re:
                ax.plot(*zip(*re, strict=True), "*", color=colors.get(case), ms=12,
                        label=f"{case}, re-learned")
        ax.axhline(data["link_torque_limit"], color="tab:red", ls="--", lw=1,
                   label="link torque limit")
        ax.set_xlabel(f"{kind} delay [ms]")
        ax.set_title(f"{kind} delay")
        ax.grid(alpha=0.3)
    axes[0].set_ylabel("peak link torque τ* [N m]")
    for ax in axes:  # one legend entry per label (a failure marker is drawn per trial)
        handles = dict(zip(*reversed(ax.get_legend_handles_labels()), strict=True))
        if ax is axes[0] or any("failed" in label for label in handles):
            ax.legend(handles.values(), handles.keys(), fontsize=7)
    fig.suptitle("Sensor and actuator delays (beyond the paper; reflex learned at zero delay, "
                 "fixed)\nx = failed trial, at its τ* or near the top edge when it has none")
    return study.finish_figure(fig, out, STEM, dpi=130)


def run(argv: Sequence[str] | None = None) -> dict[str, Path]:
    """Parses `argv`, runs the study and writes its results: {name: file written}."""
    parser = study.study_parser(
        __doc__, default_out="results/delays",
        quick_help="short mode: delays 0, 10, 20 ms, few trials, 0.35 s horizon",
        plot_only="remake the figure from the saved JSON in --out", cases=True, learning=True)
    parser.add_argument("--delays-ms", type=float, nargs="+", default=None,
                        help="delays [ms, whole] (default 0 2 5 10 15 20)")
    parser.add_argument("--max-delay", type=float, default=0.02,
                        help="delay buffer length controller.max_delay [s] (default 0.02)")
    parser.add_argument("--relearn-ms", type=float, nargs="*", default=None,
                        help="delays at which the reflex is also re-learned [ms] (default "
                             "10 20; --quick: none)")
    parser.add_argument("--relearn-trials", type=int, default=150,
                        help="RLPF trials per re-learning (default 150)")
    args = parser.parse_args(argv)
    out = args.out
    if args.plot_only:
        return study.by_name(plot(study.read_json(out / f"{STEM}.json"), out))
    delays = args.delays_ms or ([0.0, 10.0, 20.0] if args.quick else
                                [0.0, 2.0, 5.0, 10.0, 15.0, 20.0])
    if max(delays) * 1e-3 > args.max_delay + 1e-12:
        parser.error(f"--delays-ms up to {max(delays)} ms exceed --max-delay {args.max_delay} s")
    relearn = args.relearn_ms if args.relearn_ms is not None else ([] if args.quick
                                                                    else [10.0, 20.0])
    trials = learning_trials(args)
    start = time.perf_counter()
    data: dict = dict(delays_ms=delays, relearn_ms=relearn, trials=trials, seed=args.seed,
                      relearn_trials=args.relearn_trials, max_delay=args.max_delay,
                      quick=bool(args.quick), reflex_policy="fixed: learned at zero delay",
                      cases={}, rows=[])
    with study.learning_pool(args.workers) as executor:
        for case in args.cases:
            config = load_scenario(case, overrides=study.quick_overrides(args.quick))
            config.controller.max_delay = args.max_delay
            data["link_torque_limit"] = config.safety.link_torque_limit
            reflex = study.study_reflex(args, case, config, trials=trials, executor=executor)
            data["cases"][case] = dict(reflex=reflex.to_dict())
            for kind in KINDS:
                for delay_ms in delays:
                    probe = delayed(config, kind, delay_ms)
                    fixed = simulate_drop(reflex.reflex.applied_to(probe)).metrics
                    none = simulate_drop(NO_REFLEX.applied_to(probe)).metrics
                    row = dict(case=case, kind=kind, delay_ms=float(delay_ms),
                               tau_fixed=fixed.peak_link_torque, failed_fixed=fixed.failed,
                               reason_fixed=fixed.reason, tau_none=none.peak_link_torque,
                               failed_none=none.failed, reason_none=none.reason,
                               tau_relearned=math.nan, relearned_t1=math.nan,
                               relearned_t2=math.nan, relearned_theta_r=math.nan,
                               relearned_trial=None, reason_relearned="")
                    if any(abs(delay_ms - r) < 1e-9 for r in relearn):
                        row.update(relearned(probe, args, executor, out / (
                            f"best_reflex_{case}_{kind}_{delay_ms:g}ms.yaml"), none))
                    data["rows"].append(row)
    data["elapsed_s"] = time.perf_counter() - start
    data["max_difference_sensing_vs_actuation"] = sensing_vs_actuation(data["rows"])
    paths = dict(json=out / f"{STEM}.json", csv=out / f"{STEM}.csv", md=out / f"{STEM}.md")
    atomic_write_json(paths["json"], json_clean(data))
    study.write_rows_csv(paths["csv"], data["rows"])
    lines = ["# Peak link torque vs delay (reflex learned at zero delay, fixed)", "",
             "| case | delay kind | delay [ms] | tau* fixed reflex [N m] | tau* no reflex [N m] "
             "| tau* re-learned [N m] (trial) |", "|---|---|---|---|---|---|"]

    def cell(value, failed=False):
        if value is None or not math.isfinite(value):
            return "-"
        return f"{value:.1f}" + (" (failed)" if failed else "")

    def relearned_cell(r):
        if r["reason_relearned"]:
            return "not re-learned (no-reflex drop fails)"
        if r["relearned_trial"] is None:
            return "-"
        return f"{cell(r['tau_relearned'])} (trial {r['relearned_trial']})"

    for r in data["rows"]:
        lines.append(f"| {r['case']} | {r['kind']} | {r['delay_ms']:g} | "
                     f"{cell(r['tau_fixed'], r['failed_fixed'])} | "
                     f"{cell(r['tau_none'], r['failed_none'])} | {relearned_cell(r)} |")
    failed = [f"{r['case']} {r['kind']} {r['delay_ms']:g} ms" for r in data["rows"]
              if r["failed_none"]]
    if failed:
        lines += ["", "Without a reflex the drop fails (the impedance loop limit-cycles at the "
                  "voltage limits) at: " + ", ".join(failed) + "."]
    lines += ["", f"Largest difference between a sensing and an actuation delay of the same "
              f"length: {data['max_difference_sensing_vs_actuation']:.3g} N m.  A sensing delay "
              "delays the measurements (q, dq, tau_s) but not the reflex, which the controller "
              "computes itself; an actuation delay also delays the reflex's effect on the "
              "voltage."]
    atomic_write_text(paths["md"], "\n".join(lines) + "\n")
    data = study.read_json(paths["json"])
    png, svg = plot(data, out)
    paths.update(png=png, svg=svg)
    print("\n".join(lines))
    study.print_written(paths)
    return paths


def main(argv: Sequence[str] | None = None) -> int:
    """Runs the study (options: ``--help``); the exit code, 0 on success."""
    run(argv)
    return 0


if __name__ == "__main__":
    sys.exit(main())
