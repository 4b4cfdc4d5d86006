"""The robustness study, end to end: `run_robust(out_dir, ...)` (used by `hopleg robust`, the
study script and the report).

For each of the paper's legs (compliant, rigid) and each reflex trigger (timed, "time"; and
detection-triggered, "contact"):

1. the nominal reflex (`landing.learn.obtain_reflex`: RLPF at "fast", re-checked at
   "accurate"; loaded from OUT/learning when it is there);
2. the robust reflex (`robust.drops.learn_robust_reflex`: CVaR 10 % over K fresh models per
   round, common random numbers, accurate re-check; checkpointed in OUT/learning);
3. both, and no reflex, on the held-out models (`robust.heldout.compare_heldout`);

then, per leg, the safe-height distribution of every strategy (`robust.envelope`).  Every
sample is a task of one executor (`learning.make_executor(workers, scheduler)`); every stage
stores its work as it goes (checkpoints, chunk files), so a killed run resumes where it was.

Outputs in OUT: reflexes.csv (every learned reflex), heldout.csv (per leg, trigger and strategy:
the tau* distribution, limit-exceedance probabilities, the nominal-model tau*), envelope.csv
(the safe-height distribution per leg and strategy), robust.json (all of it, with per-model
outcomes), robust_heldout.{png,svg}, summary.md (computed sentences).
"""

from __future__ import annotations

import json
import math
import os
import time
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from drake_hopleg.landing.reflex import NO_REFLEX, Reflex
from drake_hopleg.results import atomic_write_json, atomic_write_text, json_clean, write_table_csv
from drake_hopleg.robust.envelope import (
    EnvelopeSearch,
    EnvelopeStrategy,
    envelope_under_uncertainty,
    relative_reflex,
    strategy_table,
)
from drake_hopleg.robust.heldout import compare_heldout
from drake_hopleg.robust.learn import RobustSettings
from drake_hopleg.scenario import Scenario, load_scenario
from drake_hopleg.trial.safety import ANSWER_DRIVE, drive_label

__all__ = ["CASES", "TRIGGERS", "RobustPlan", "run_robust", "run_robust_study",
           "write_summary"]

CASES = ("compliant", "rigid")
TRIGGERS = ("time", "contact")
HELDOUT_STRATEGIES = ("none", "nominal", "robust")
ENVELOPE_STRATEGIES = ("none", "nominal", "robust", "contact", "contact_robust")
# Two tau* percentiles closer than this count as the same in the summary [N m].
SAME_TAU = 0.5


@dataclass(frozen=True)
class RobustPlan:
    """The sizes of a robustness run.

    Attributes:
        nominal_trials: RLPF trials of every nominal reflex [-].
        nominal_recheck_top: its candidates re-checked at "accurate" [-].
        robust: the robust learning runs (`RobustSettings`; its seed is the run's).
        heldout_models: held-out models per leg and trigger [-].
        envelope_models: envelope models per leg [-].
        envelope: the safe-height search.
        uncertainty: the name of the uncertainty model (`load_uncertainty`).
    """

    nominal_trials: int = 150
    nominal_recheck_top: int = 5
    robust: RobustSettings = field(default_factory=RobustSettings)
    heldout_models: int = 200
    envelope_models: int = 48
    envelope: EnvelopeSearch = field(default_factory=EnvelopeSearch)
    uncertainty: str = "default"

    @classmethod
    def quick(cls, *, seed: int = 0) -> RobustPlan:
        """The smoke-test sizes (a minute on 2 cores)."""
        return cls(nominal_trials=20, nominal_recheck_top=2,
                   robust=RobustSettings(trials=20, batch=10, models_per_round=4, seed=seed,
                                         recheck_top=2, recheck_models=4),
                   heldout_models=8, envelope_models=3,
                   envelope=EnvelopeSearch(hi=0.5, tol=0.05))

    @classmethod
    def full(cls, *, seed: int = 0) -> RobustPlan:
        return cls(robust=RobustSettings(seed=seed))


def _scenario(case: str, trigger: str) -> Scenario:
    """The case on the answer's drive (`trial.safety.ANSWER_DRIVE`, the drive rule) with the
    reflex `trigger`."""
    config = ANSWER_DRIVE.applied_to(load_scenario(case))
    config.reflex.trigger = trigger
    return config


def _label(case: str, trigger: str) -> str:
    return case if trigger == "time" else f"{case}_{trigger}"


def run_robust(out_dir: str | Path, *, quick: bool = False, seed: int = 0,
               workers: int | None = None, scheduler: str | None = None,
               progress: bool = True, plan: RobustPlan | None = None,
               cases: Sequence[str] = CASES, measure_throughput: bool = False
               ) -> dict[str, Any]:
    """Runs the robust learning, held-out comparison and envelope stages into `out_dir`
    (module doc) and writes summary.md; resumes from what `out_dir` holds.

    Args:
        out_dir: the output folder.
        quick: the smoke-test plan (`RobustPlan.quick`), unless `plan` is given.
        seed: the run seed (optimizers and every model stream) [-].
        workers: local worker processes (None: os.cpu_count()); 1: in-process.
        scheduler: None, "local" (a Dask LocalCluster) or "tcp://host:port".
        progress: tqdm bars.
        plan: explicit sizes (overrides `quick`; its robust seed is replaced by `seed`).
        cases: the legs.
        measure_throughput: also measure drops/s and the parallel efficiency on 2 local
            workers and a 2-worker Dask LocalCluster (`robust.scaling`; OUT/scaling.csv).

    Returns:
        The results (as written to robust.json, without the per-model outcomes).
    """
    from drake_hopleg.landing.learn import obtain_reflex
    from drake_hopleg.learning.parallel import make_executor, shutdown_now
    from drake_hopleg.robust.drops import learn_robust_reflex
    from drake_hopleg.robust.uncertainty import load_uncertainty

    start = time.perf_counter()
    plan = plan or (RobustPlan.quick(seed=seed) if quick else RobustPlan.full(seed=seed))
    if plan.robust.seed != seed:
        import dataclasses

        plan = dataclasses.replace(plan, robust=dataclasses.replace(plan.robust, seed=seed))
    out = Path(out_dir)
    learning_dir = out / "learning" / ANSWER_DRIVE.name  # reflexes of the answer's drive
    learning_dir.mkdir(parents=True, exist_ok=True)
    uncertainty = load_uncertainty(plan.uncertainty)
    if scheduler is None and workers is None:
        workers = os.cpu_count() or 1
    executor = make_executor(None if scheduler is None and workers == 1 else workers,
                             scheduler)
    simulations = 0
    timings = {"nominal_learning": 0.0, "robust_learning": 0.0, "heldout": 0.0,
               "envelope": 0.0}
    reflex_rows, heldout, envelopes = [], {}, {}
    learned: dict[str, dict[str, Reflex]] = {}
    try:
        for case in cases:
            for trigger in TRIGGERS:
                label = _label(case, trigger)
                config = _scenario(case, trigger)
                clock = time.perf_counter()
                nominal = obtain_reflex(case, config, reflex_dir=learning_dir,
                                        trials=plan.nominal_trials, seed=seed,
                                        executor=executor, out_dir=learning_dir,
                                        recheck_top=plan.nominal_recheck_top)
                timings["nominal_learning"] += time.perf_counter() - clock
                clock = time.perf_counter()
                robust, run, checked = learn_robust_reflex(
                    config, uncertainty, case=label, settings=plan.robust, executor=executor,
                    checkpoint_path=learning_dir / f"robust_{label}.checkpoint.json",
                    resume=True, records_csv=learning_dir / f"robust_{label}.csv",
                    rechecked_csv=learning_dir / f"robust_rechecked_{label}.csv",
                    progress=progress, nominal=nominal.reflex)
                simulations += run.simulations + (
                    len(checked.rows) * checked.models if checked else 0)
                timings["robust_learning"] += time.perf_counter() - clock
                learned[label] = {"none": NO_REFLEX, "nominal": nominal.reflex,
                                  "robust": robust.reflex}
                for name, reflex, score in (("nominal", nominal, nominal.reward),
                                            ("robust", robust, robust.reward)):
                    reflex_rows.append({"case": case, "trigger": trigger, "reflex": name,
                                        "t1": reflex.t1, "t2": reflex.t2,
                                        "theta_r": reflex.theta_r, "score": score,
                                        "source": reflex.source})
                clock = time.perf_counter()
                result = compare_heldout(config, uncertainty, learned[label], case=label,
                                         n=plan.heldout_models, seed=seed, executor=executor,
                                         out_dir=out / "heldout", progress=progress)
                simulations += len(HELDOUT_STRATEGIES) * result["run"]["computed_models"]
                heldout[label] = result
                timings["heldout"] += time.perf_counter() - clock
        clock = time.perf_counter()
        for case in cases:
            config = _scenario(case, "time")
            strategies = [
                EnvelopeStrategy("none"),
                EnvelopeStrategy("nominal", relative_reflex(learned[case]["nominal"], config),
                                 "touchdown"),
                EnvelopeStrategy("robust", relative_reflex(learned[case]["robust"], config),
                                 "touchdown"),
                EnvelopeStrategy("contact", learned[f"{case}_contact"]["nominal"], "detection"),
                EnvelopeStrategy("contact_robust", learned[f"{case}_contact"]["robust"],
                                 "detection"),
            ]
            contact = _scenario(case, "contact")
            # The detected strategies need the contact trigger; the others ignore it (a
            # timed reflex fires on the clock whatever the trigger), so one run on the
            # time-triggered scenario covers the timed ones and one on the contact one the
            # detected ones.
            timed = envelope_under_uncertainty(
                config, uncertainty, strategies[:3], case=case, n=plan.envelope_models,
                seed=seed, search=plan.envelope, executor=executor, out_dir=out / "envelope",
                progress=progress)
            detected = envelope_under_uncertainty(
                contact, uncertainty, [strategies[0], *strategies[3:]], case=f"{case}_contact",
                n=plan.envelope_models, seed=seed, search=plan.envelope, executor=executor,
                out_dir=out / "envelope", progress=progress)
            merged = dict(timed)
            merged["strategies"] = {**timed["strategies"],
                                    **{k: v for k, v in detected["strategies"].items()
                                       if k != "none"}}
            merged["nominal"] = {**timed["nominal"],
                                 **{k: v for k, v in detected["nominal"].items() if k != "none"}}
            merged["simulations"] = timed["simulations"] + detected["simulations"]
            merged["heights"] = [{**a, **{k: v for k, v in b.items() if k != "none"}}
                                 for a, b in zip(timed["heights"], detected["heights"],
                                                 strict=True)]
            simulations += merged["simulations"]
            envelopes[case] = merged
        timings["envelope"] = time.perf_counter() - clock
    except BaseException:  # Ctrl+C, a lost cluster: stop the workers now, keep what is stored
        shutdown_now(executor)
        raise
    if executor is not None:
        executor.shutdown()
    elapsed = time.perf_counter() - start
    results = {"plan": json_clean(asdict(plan)), "seed": seed, "workers": workers,
               "scheduler": scheduler, "elapsed_s": elapsed, "simulations": simulations,
               "timings_s": timings,
               "reflexes": reflex_rows,
               "heldout": {k: {key: v[key] for key in ("case", "models", "seed", "strategies",
                                                       "price_of_robustness")}
                           for k, v in heldout.items()},
               "envelope": {k: {key: v[key] for key in ("case", "models", "seed", "search",
                                                        "strategies", "nominal",
                                                        "simulations")}
                            for k, v in envelopes.items()}}
    write_table_csv(out / "reflexes.csv", reflex_rows)
    write_table_csv(out / "heldout.csv", heldout_rows(results["heldout"]))
    write_table_csv(out / "envelope.csv", strategy_table(envelopes))
    if measure_throughput:
        from drake_hopleg.robust.scaling import measure_scaling

        results["scaling"] = measure_scaling(workers=2, seed=seed)
        write_table_csv(out / "scaling.csv", results["scaling"])
    stored = json_clean({**results,
                         "heldout_outcomes": {k: v["outcomes"] for k, v in heldout.items()},
                         "envelope_heights": {k: v["heights"] for k, v in envelopes.items()}})
    atomic_write_json(out / "robust.json", stored)
    plot_results(out, stored)
    write_summary(out / "summary.md", results)
    return results


def run_robust_study(out_dir: str | Path, *, quick: bool = False, seed: int = 0,
                     workers: int | None = None, scheduler: str | None = None,
                     progress: bool = True, sensitivity: bool = True,
                     measure_throughput: bool = False) -> dict[str, Any]:
    """The whole of `hopleg robust`: the sensitivity stage
    (`drake_hopleg.robust.sensitivity.run_sensitivity`, into OUT/sensitivity) and then
    `run_robust` into OUT; OUT/summary.md ends with the sensitivity summary.  The reproduce
    stage of issue 14.

    Returns:
        The results of `run_robust`, with "sensitivity": the sensitivity stage's result (None
        when skipped or not available).
    """
    sensitivity_result = None
    if scheduler is None and workers is None:
        workers = os.cpu_count() or 1
    if sensitivity:
        from drake_hopleg.robust.sensitivity import run_sensitivity

        sensitivity_result = run_sensitivity(Path(out_dir) / "sensitivity", quick=quick,
                                             seed=seed, workers=workers, scheduler=scheduler,
                                             progress=progress)
    results = run_robust(out_dir, quick=quick, seed=seed, workers=workers, scheduler=scheduler,
                         progress=progress, measure_throughput=measure_throughput)
    results["sensitivity"] = sensitivity_result
    return results


def heldout_rows(heldout: Mapping[str, Mapping[str, Any]]) -> list[dict[str, Any]]:
    """One row per (leg and trigger, strategy) of the held-out comparison."""
    rows = []
    for label, result in heldout.items():
        for name, s in result["strategies"].items():
            rows.append({"case": label, "strategy": name, "models": s["models"],
                         "tau_median": s["tau_median"], "tau_iqr": s["tau_iqr"],
                         "tau_p90": s["tau_p90"], "p_over_link_torque": s["p_over_link_torque"],
                         "p_over_motor_torque": s["p_over_motor_torque"],
                         "p_over_current": s["p_over_current"], "p_unsafe": s["p_unsafe"],
                         "p_failed": s["p_failed"], "nominal_tau": s["nominal_tau"]})
    return rows


def plot_results(out: str | Path, results: Mapping[str, Any]) -> None:
    """robust_heldout.{png,svg} from the data of robust.json: tau* on the held-out models per
    leg, trigger and strategy (box plots), and the safe-height distributions per leg and
    strategy."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from drake_hopleg.results import save_figure

    fig, (left, right) = plt.subplots(1, 2, figsize=(12, 4.5))
    data, labels = [], []
    for label, outcomes in results["heldout_outcomes"].items():
        for name in HELDOUT_STRATEGIES:
            tau = [o[name]["tau_max"] for o in outcomes
                   if not o[name]["failed"] and o[name]["tau_max"] is not None]
            data.append(tau or [math.nan])
            labels.append(f"{label}\n{name}")
    left.boxplot(data, whis=(10, 90), showfliers=False)
    left.set_xticks(range(1, len(labels) + 1), labels, rotation=90, fontsize=7)
    left.set_ylabel("tau* on held-out models [N m] (whiskers 10-90 %)")
    left.set_title("Held-out models: peak link torque")
    drive = _scenario(CASES[0], "time")  # every drop of the stage runs on this drive
    limit = drive.safety.link_torque_limit
    left.axhline(limit, color="tab:red", ls="--", lw=1, label=f"link torque limit {limit:g} N m")
    left.legend(fontsize=7, loc="upper left")
    data, labels = [], []
    for case, heights in results["envelope_heights"].items():
        for name in _ordered(results["envelope"][case]["strategies"]):
            data.append([100 * (h[name]["safe_height"] or 0.0) for h in heights])
            labels.append(f"{case}\n{name}")
    right.boxplot(data, whis=(5, 95), showfliers=False)
    right.set_xticks(range(1, len(labels) + 1), labels, rotation=90, fontsize=7)
    right.set_ylabel("max safe drop height [cm] (whiskers 5-95 %)")
    right.set_title("Envelope under uncertainty (current clamp on)")
    fig.suptitle(f"Beyond the paper: the reflexes under model uncertainty; {drive_label(drive)}",
                 fontsize=10)
    fig.tight_layout()
    save_figure(fig, Path(out), "robust_heldout")
    plt.close(fig)


def _ordered(strategies: Mapping[str, Any]) -> list[str]:
    return [name for name in ENVELOPE_STRATEGIES if name in strategies]


def _pct(p: float) -> str:
    return f"{100 * p:.0f} %"


def write_summary(path: str | Path, results: Mapping[str, Any]) -> None:
    """summary.md: what survives the uncertainty, in computed sentences."""
    plan = results["plan"]
    robust = plan["robust"]
    risk = ("the mean reward" if robust["risk"] == "mean"
            else f"CVaR {100 * robust['cvar_alpha']:g} % of the reward")
    lines = ["# Does the protection survive what we do not know?", "",
             f"Robust reflexes maximize {risk} over {robust['models_per_round']} freshly sampled "
             f"models per round of {robust['batch']} candidates ({robust['trials']} candidates, "
             "common random numbers), explored at 'fast' and re-checked at 'accurate' on "
             f"{robust['recheck_models']} models.  Nominal reflexes: RLPF on the nominal model "
             f"({plan['nominal_trials']} trials).  All are compared on "
             f"{plan['heldout_models']} held-out models (a seed stream never used in learning), "
             f"at 'accurate'.  Every drop: {drive_label(_scenario(CASES[0], 'time'))} (the drive "
             "rule of the answer and the envelope).", "", "## Held-out comparison", ""]
    for label, result in results["heldout"].items():
        s = result["strategies"]
        nom, rob, none = s["nominal"], s["robust"], s["none"]
        lines.append(
            f"- **{label}**: tau* median {rob['tau_median']:.1f} N m (IQR {rob['tau_iqr']:.1f}, "
            f"p90 {rob['tau_p90']:.1f}) with the robust reflex, {nom['tau_median']:.1f} N m "
            f"(IQR {nom['tau_iqr']:.1f}, p90 {nom['tau_p90']:.1f}) with the nominal one, "
            f"{none['tau_median']:.1f} N m (p90 {none['tau_p90']:.1f}) without a reflex.  "
            f"P(link torque over its limit): {_pct(rob['p_over_link_torque'])} robust, "
            f"{_pct(nom['p_over_link_torque'])} nominal, {_pct(none['p_over_link_torque'])} "
            f"none; motor torque {_pct(rob['p_over_motor_torque'])} / "
            f"{_pct(nom['p_over_motor_torque'])} / {_pct(none['p_over_motor_torque'])}; current "
            f"{_pct(rob['p_over_current'])} / {_pct(nom['p_over_current'])} / "
            f"{_pct(none['p_over_current'])}.  Price of robustness: "
            f"{result['price_of_robustness']:+.1f} N m of tau* on the nominal model "
            f"({rob['nominal_tau']:.1f} vs {nom['nominal_tau']:.1f} N m).  "
            + ("The robust choice is the nominal reflex itself (no robust candidate beat it "
               "on the re-check models).  " if rob["reflex"] == nom["reflex"] else "")
            + _verdict(nom, rob, none))
    lines += ["", "## The envelope under uncertainty", "",
              "Max safe drop height per sampled model (current clamp on; bisection at 'fast', "
              "bracket verified at 'accurate'), reported as the height safe with 95 % "
              "probability (5th percentile over the models) and the median:", ""]
    for case, result in results["envelope"].items():
        parts = []
        for name in _ordered(result["strategies"]):
            summary = result["strategies"][name]
            nominal = result["nominal"].get(name)
            nominal_text = "-" if nominal is None else f"{100 * nominal:.1f}"
            parts.append(f"{name} {100 * summary['safe_95']:.1f} cm (median "
                         f"{100 * summary['median']:.1f}, nominal model {nominal_text})")
        lines.append(f"- **{case}** ({result['models']} models): " + "; ".join(parts) + ".")
    if results["simulations"] and results["elapsed_s"]:
        rate = results["simulations"] / results["elapsed_s"]
        done = (f"{results['simulations']} simulated drops in {results['elapsed_s']:.0f} s "
                f"({rate:.1f} drops/s; the rest, if any, loaded from an earlier run")
    else:
        done = (f"no drop simulated in this run: every result loaded from an earlier run "
                f"({results['elapsed_s']:.0f} s")
    lines += ["", f"Run: {done}; workers {results['workers']}, scheduler "
              f"{results['scheduler']}), seed {results['seed']}."]
    for row in results.get("scaling") or ():
        lines.append(f"- {row['executor']} ({row['workers']} workers): "
                     f"{row['drops_per_s']:.1f} drops/s, parallel efficiency "
                     f"{100 * row['efficiency']:.0f} %")
    sensitivity = Path(path).parent / "sensitivity" / "summary.md"
    if sensitivity.exists():
        text = sensitivity.read_text(encoding="utf-8").strip().splitlines()
        lines += ["", "## Sensitivity (sensitivity/summary.md)", ""]
        lines += [f"#{line}" if line.startswith("#") else line for line in text]
    lines.append("")
    atomic_write_text(path, "\n".join(lines))


def _verdict(nominal: Mapping[str, Any], robust: Mapping[str, Any],
             none: Mapping[str, Any]) -> str:
    if robust["tau_p90"] < nominal["tau_p90"] - SAME_TAU:
        better = "The robust reflex lowers the 90th-percentile tau*"
    elif robust["tau_p90"] > nominal["tau_p90"] + SAME_TAU:
        better = "The nominal reflex keeps the lower 90th-percentile tau*"
    else:
        better = "Both reflexes give the same 90th-percentile tau*"
    survives = ("the nominal reflex's protection survives the uncertainty (its p90 stays "
                "below the no-reflex p90)" if nominal["tau_p90"] < none["tau_p90"] - SAME_TAU
                else "the nominal reflex's protection does not survive (its p90 is not below "
                "the no-reflex p90)")
    return f"{better}; {survives}."


def load_results(out_dir: str | Path) -> dict[str, Any]:
    """robust.json of a finished run."""
    return json.loads((Path(out_dir) / "robust.json").read_text(encoding="utf-8"))
