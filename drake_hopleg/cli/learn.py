"""hopleg learn: learn the landing reflex (t1, t2, theta_r) by policy search over simulated drops.

Every trial is one drop of the leg (`simulate_drop`) with the reflex proposed by
the optimizer; reward r = exp(-0.001 tau*), tau* the peak link torque [N m] (Sec. V); a failed
drop scores 0.  The reflex is searched as (t1, duration = t2 - t1, theta_r), so t1 <= t2 always.

Multi-fidelity: the trials are simulated at the fast fidelity (1 ms steps); after the run the
--recheck best distinct trials and best modes are simulated again at the accurate fidelity
(the default of every reported number, within 1 % of dt -> 0), and the reported best reflex is
the accurate best of those (`drake_hopleg.landing.recheck`).  --recheck 0 reports the fast
best.

Writes into --out: trials.csv (every trial, fast), rechecked.csv (each re-checked candidate at
both fidelities and its rank change), best_reflex.yaml (for `hopleg drop --reflex-file`; its
reward is the accurate one), modes.yaml (alternative near-optimal reflexes, fast rewards),
checkpoint.json (resume with --resume), config.yaml (the drop configuration used),
summary.json and convergence.png/.svg.

Parallelism: a round of --batch trials is evaluated concurrently on --workers local processes
(default: all cores) or on a Dask cluster (--scheduler tcp://host:port, or 'local' with
--workers processes).  --batch 1 is the sequential algorithm of the paper: it runs in-process
whatever --workers says.  The trial records depend on the seed and --batch, never on the
workers.

Robustness: --out is checked and locked before any work (a second run into it stops at once);
a trial without a result after --trial-timeout is retried, then recorded as failed; a Dask
cluster without workers for --no-worker-timeout ends the run (exit 1); Ctrl+C ends it (exit
130).  In every case the checkpoint holds every complete round: rerun with --resume.
"""

from __future__ import annotations

import argparse
import math
import os
import sys
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from drake_hopleg.cli.options import (
    add_scenario_arguments,
    check_parallel_flags,
    run_reporting_errors,
    scenario_from_args,
)
from drake_hopleg.landing.learn import leg_optimizer
from drake_hopleg.landing.objective import LEG_RLPF_BETA, LEG_RLPF_WEIGHTING
from drake_hopleg.landing.recheck import RECHECK_FIDELITY, RECHECK_TOP
from drake_hopleg.landing.reflex import (
    DURATION_BOUNDS,
    T1_BOUNDS,
    THETA_R_BOUNDS,
    Reflex,
    reflex_space,
    write_reflex_modes_yaml,
)
from drake_hopleg.learning.files import write_trials_csv
from drake_hopleg.learning.optimizers import OPTIMIZERS
from drake_hopleg.learning.parallel import NO_WORKER_TIMEOUT_S, ClusterError, shutdown_now
from drake_hopleg.learning.policy import PolicySpace
from drake_hopleg.learning.runner import TRIAL_TIMEOUT_S, load_checkpoint, run_learning
from drake_hopleg.results import (
    OutputFolderError,
    atomic_savefig,
    atomic_write_json,
    atomic_write_text,
    locked_folder,
    prepare_output_folder,
)

__all__ = [
    "build_parser",
    "convergence_figure",
    "main",
    "ordered_records",
]

CHECKPOINT_NAME = "checkpoint.json"
OUTPUT_FILES = (CHECKPOINT_NAME, "trials.csv", "rechecked.csv", "best_reflex.yaml", "modes.yaml",
                "config.yaml", "summary.json", "convergence.png", "convergence.svg")


class UsageError(ValueError):
    """Bad command-line input (exit code 2)."""


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="hopleg learn",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    add_scenario_arguments(parser)
    parser.add_argument("--trials", type=int, default=500, help="number of drops (default 500)")
    parser.add_argument(
        "--optimizer", default="rlpf", help=f"one of {', '.join(OPTIMIZERS)} (default rlpf)"
    )
    parser.add_argument(
        "--batch",
        type=int,
        default=1,
        help="trials per round, evaluated in parallel (default 1 = sequential)",
    )
    parser.add_argument(
        "--workers",
        type=int,
        default=None,
        help="local worker processes, or the workers of --scheduler local (default: all "
        "cores, at most --batch)",
    )
    parser.add_argument(
        "--scheduler",
        default=None,
        help="Dask scheduler address tcp://host:port, or 'local' for a LocalCluster",
    )
    parser.add_argument(
        "--trial-timeout",
        type=float,
        default=TRIAL_TIMEOUT_S,
        help="longest wait for one trial's result from a worker [s] (default %(default)g); "
        "then it is retried once and recorded as failed",
    )
    parser.add_argument(
        "--no-worker-timeout",
        type=float,
        default=NO_WORKER_TIMEOUT_S,
        help="how long a Dask cluster may have no worker before the run stops [s] "
        "(default %(default)g)",
    )
    parser.add_argument("--seed", type=int, default=0, help="optimizer seed (default 0)")
    parser.add_argument(
        "--recheck",
        type=int,
        default=RECHECK_TOP,
        metavar="N",
        help=f"after the run, simulate the N best distinct trials and the N best modes again "
        f"at the {RECHECK_FIDELITY!r} fidelity and report the best of those (default "
        "%(default)s; 0: report the fast best)",
    )
    parser.add_argument(
        "--out",
        type=Path,
        default=Path("results/learn"),
        help="output folder (default results/learn)",
    )
    parser.add_argument(
        "--resume", action="store_true", help="continue the run whose checkpoint.json is in --out"
    )
    parser.add_argument(
        "--budget",
        type=int,
        default=None,
        help="RLPF: planned trials of the sigma schedule (default: --trials, or "
        "the checkpoint's on --resume)",
    )
    parser.add_argument(
        "--weighting",
        choices=("raw", "sharpened"),
        default=LEG_RLPF_WEIGHTING,
        help="RLPF resampling weights: sharpened exp(beta (R - R_min) / (R_max - R_min)) "
        "(default %(default)s; the leg's rewards share a large offset) or raw = R_i / sum R "
        "(the paper's)",
    )
    parser.add_argument(
        "--beta",
        type=float,
        default=LEG_RLPF_BETA,
        help="RLPF sharpening exponent (with --weighting sharpened; default %(default)s, "
        "measured best on the leg, see drake_hopleg.landing.objective.LEG_RLPF_BETA)",
    )
    parser.add_argument(
        "--n-init",
        type=int,
        default=None,
        help="RLPF initial uniform trials (default: a third of the budget, at most 10; "
        "drake_hopleg.learning.default_n_init)",
    )
    parser.add_argument(
        "--t1-min",
        type=float,
        default=T1_BOUNDS[0],
        help="reflex onset lower bound [s since release] (default %(default)s)",
    )
    parser.add_argument(
        "--t1-max",
        type=float,
        default=T1_BOUNDS[1],
        help="reflex onset upper bound [s since release] (default %(default)s; impact "
        "is near 0.2 s for a 0.2 m drop)",
    )
    parser.add_argument(
        "--duration-max",
        type=float,
        default=DURATION_BOUNDS[1],
        help="reflex duration t2 - t1 upper bound [s] (default %(default)s)",
    )
    parser.add_argument(
        "--theta-max",
        type=float,
        default=THETA_R_BOUNDS[1],
        help=f"retraction angle upper bound [rad] (default %(default)s; lower bound "
        f"{THETA_R_BOUNDS[0]})",
    )
    parser.add_argument(
        "--filter-tau",
        type=float,
        default=None,
        help="reflex low-pass time constant [s] (default: the config's)",
    )
    parser.add_argument("--quiet", action="store_true", help="no progress bar")
    return parser


def _checked(args: argparse.Namespace) -> tuple[Any, PolicySpace, Any, int]:
    """Validates everything that can be validated before touching --out or starting workers.

    Returns (objective, space, optimizer, budget).  Raises UsageError.
    """
    from drake_hopleg.landing.objective import DropObjective
    from drake_hopleg.scenario import ConfigError, validate

    if args.trials < 1:
        raise UsageError(f"--trials must be >= 1, got {args.trials}")
    if args.batch < 1:
        raise UsageError(f"--batch must be >= 1, got {args.batch}")
    if args.batch > args.trials:
        raise UsageError(f"--batch ({args.batch}) must not exceed --trials ({args.trials})")
    if args.optimizer not in OPTIMIZERS:
        raise UsageError(
            f"unknown --optimizer {args.optimizer!r}; choose one of {', '.join(OPTIMIZERS)}"
        )
    try:
        check_parallel_flags(args.workers, args.scheduler,
                             {"--trial-timeout": args.trial_timeout,
                              "--no-worker-timeout": args.no_worker_timeout})
    except ValueError as error:
        raise UsageError(str(error)) from error
    if args.seed < 0:
        raise UsageError(f"--seed must be >= 0, got {args.seed}")
    if args.recheck < 0:
        raise UsageError(f"--recheck must be an integer >= 0 (0: no re-check), got "
                         f"{args.recheck}")
    if args.n_init is not None and args.n_init < 0:
        raise UsageError(f"--n-init must be >= 0, got {args.n_init}")
    if not (math.isfinite(args.beta) and args.beta > 0):
        raise UsageError(f"--beta must be finite and > 0, got {args.beta}")
    try:
        space = reflex_space(
            (args.t1_min, args.t1_max),
            (DURATION_BOUNDS[0], args.duration_max),
            (THETA_R_BOUNDS[0], args.theta_max),
        )
    except ValueError as error:
        raise UsageError(f"bad policy-space bounds: {error}") from error
    label = "+".join(
        [args.case]
        + ([args.config.name] if args.config is not None else [])
        + (["set"] if args.overrides else [])
    )
    if args.filter_tau is not None:
        args.overrides = [
            *args.overrides,
            f"reflex.filter_time_constant={float(args.filter_tau)!r}",
        ]
    try:
        config = scenario_from_args(args)
        # The extreme reflex of the space must be a valid configuration too.
        extreme = Reflex.from_params(space.params_from_unit(np.ones(space.dim)))
        try:
            validate(extreme.applied_to(config))
        except ConfigError as error:
            raise UsageError(
                f"bad policy-space bounds (--t1-max/--duration-max/--theta-max): the extreme "
                f"reflex t1={extreme.t1}, t2={extreme.t2}, theta_r={extreme.theta_r} is not "
                f"valid: {error}"
            ) from error
    except ConfigError as error:
        raise UsageError(str(error)) from error
    if args.t1_max >= config.drop.horizon:
        raise UsageError(
            f"--t1-max ({args.t1_max} s) must be below the horizon ({config.drop.horizon} s)"
        )
    objective = DropObjective.from_config(config, case=label)
    broken = objective.unstable_without_reflex()
    if broken:
        raise UsageError(f"the scenario's own drop (no reflex) is broken, so no reflex can be "
                         f"learned for it: {broken}")

    try:
        prepare_output_folder(args.out, files=OUTPUT_FILES)
    except OutputFolderError as error:
        raise UsageError(str(error)) from error
    budget = args.budget
    checkpoint = args.out / CHECKPOINT_NAME
    if args.resume and not checkpoint.exists():
        raise UsageError(
            f"--resume: there is no {checkpoint} to continue; start the run without --resume"
        )
    if args.resume:
        try:
            stored = load_checkpoint(checkpoint, reward_of=objective.reward_of)
        except ValueError as error:
            raise UsageError(str(error)) from error
        if budget is None:
            budget = stored["settings"].get("optimizer_settings", {}).get("budget")
    elif checkpoint.exists():
        raise UsageError(
            f"{checkpoint} exists; pass --resume to continue that run or choose "
            "another --out (nothing was overwritten)"
        )
    if budget is None:
        budget = args.trials
    if budget < 1:
        raise UsageError(f"--budget must be >= 1, got {budget}")
    try:
        optimizer = leg_optimizer(
            args.optimizer,
            space.dim,
            seed=args.seed,
            budget=int(budget),
            weighting=args.weighting,
            beta=args.beta,
            n_init=args.n_init,
        )
    except ValueError as error:
        raise UsageError(str(error)) from error
    return objective, space, optimizer, int(budget)


def convergence_figure(records: Sequence[Mapping[str, Any]], *, title: str):
    """Reward per trial (dots; failed trials as red crosses at 0) and the best so far (line).

    Returns a matplotlib Figure (Agg backend).
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    trials = np.array([r["trial"] for r in records], dtype=int)
    rewards = np.array([r["reward"] for r in records], dtype=float)
    failed = np.array([bool(r["failed"]) for r in records])
    best = np.maximum.accumulate(rewards) if rewards.size else rewards
    fig, ax = plt.subplots(figsize=(7.0, 4.0), layout="constrained")
    ax.plot(
        trials[~failed],
        rewards[~failed],
        ".",
        ms=3,
        color="tab:blue",
        alpha=0.6,
        label="reward of trial",
    )
    if failed.any():
        ax.plot(
            trials[failed],
            rewards[failed],
            "x",
            ms=4,
            color="tab:red",
            label=f"failed trial ({int(failed.sum())})",
        )
    ax.plot(trials, best, "-", color="k", lw=1.5, label="best so far")
    ok = rewards[~failed]
    if ok.size:
        lo, hi = float(ok.min()), float(ok.max())
        pad = max(0.02, 0.1 * (hi - lo))
        ax.set_ylim(max(0.0, lo - pad) if not failed.any() else -0.02, min(1.0, hi + pad))
    ax.set_xlabel("trial [-]")
    ax.set_ylabel(r"reward $r = e^{-0.001\,\tau^*}$ [-]")
    ax.set_title(title)
    ax.grid(True, alpha=0.3)
    ax.legend(loc="lower right", fontsize=8)
    return fig


_METRIC_ORDER = (
    "tau_max",
    "impact_time",
    "peak_grf",
    "peak_motor_torque_reflected",
    "t1",
    "t2",
    "theta_r",
    "fidelity",
)


def ordered_records(records: Sequence[Mapping[str, Any]], space: PolicySpace) -> list[dict]:
    """The records with their params in the space's order and their metrics in a fixed order.

    Records reloaded from a checkpoint come back with sorted keys; ordering them here makes the
    trials table of a resumed run byte-identical to that of an uninterrupted one.
    """
    out = []
    for record in records:
        record = dict(record)
        params = record["params"]
        record["params"] = {name: params[name] for name in space.names if name in params} | {
            k: v for k, v in params.items() if k not in space.names
        }
        metrics = record.get("metrics", {})
        keys = [k for k in _METRIC_ORDER if k in metrics] + sorted(
            k for k in metrics if k not in _METRIC_ORDER
        )
        record["metrics"] = {k: metrics[k] for k in keys}
        out.append(record)
    return out


def _summary(result, objective, args, budget: int, workers: int | str,
             checked) -> dict[str, Any]:
    explored = result.best_record
    reflex = Reflex.from_params(result.best_params)
    explored_best = {
        "trial": result.best_trial,
        "reward": result.best_reward,
        "t1": reflex.t1,
        "t2": reflex.t2,
        "theta_r": reflex.theta_r,
        "tau_max": explored["metrics"].get("tau_max"),
        "impact_time": explored["metrics"].get("impact_time"),
        "fidelity": objective.fidelity,
    }
    best = dict(explored_best, rechecked=False) if checked is None else checked.best_summary()
    return {
        "case": objective.case,
        "config_sha256": objective.config_digest,
        "optimizer": args.optimizer,
        "seed": args.seed,
        "trials": len(result.records),
        "batch": args.batch,
        "budget": budget,
        "workers": workers,
        "fidelity": objective.fidelity,
        "failed_trials": int(sum(bool(r["failed"]) for r in result.records)),
        "best": best,
        "explored_best": explored_best,
        "recheck": None if checked is None else dict(checked.summary(), file="rechecked.csv"),
        "elapsed_s": result.elapsed_s,
        "resumed_trials": result.resumed_trials,
    }


def _saved(out: Path) -> str:
    """What an interrupted run leaves: the trials of its checkpoint, and how to go on."""
    try:
        done = len(load_checkpoint(out / CHECKPOINT_NAME)["records"])
    except ValueError:
        return f"no complete round was saved in {out}; rerun without --resume"
    return f"{done} trials are saved in {out / CHECKPOINT_NAME}; rerun with --resume to continue"


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    return run_reporting_errors("hopleg learn", lambda: _main(args),
                                saved=lambda: _saved(args.out))


def _main(args: argparse.Namespace) -> int:
    try:
        objective, space, optimizer, budget = _checked(args)
    except UsageError as error:
        print(f"hopleg learn: error: {error}", file=sys.stderr)
        return 2

    from drake_hopleg.landing.objective import make_rollout_executor

    if args.scheduler is None:
        workers: int | str = min(args.workers or os.cpu_count() or 1, args.batch)
        if args.batch == 1 and (args.workers or 1) > 1:
            print(
                "hopleg learn: note: --batch 1 evaluates one trial at a time; running "
                "in-process (use --batch B to use several workers)",
                file=sys.stderr,
            )
    else:
        workers = args.scheduler
    try:
        executor = make_rollout_executor(
            objective,
            workers=(
                int(workers)
                if args.scheduler is None
                else (min(args.workers, args.batch) if args.workers is not None else None)
            ),
            scheduler=args.scheduler,
        )
    except (ValueError, ConnectionError, OSError, TimeoutError) as error:
        print(f"hopleg learn: error: {error} (nothing was written)", file=sys.stderr)
        return 2
    if hasattr(executor, "no_worker_timeout_s"):
        executor.no_worker_timeout_s = float(args.no_worker_timeout)

    out: Path = args.out
    finished = False
    try:
        with locked_folder(out):
            result = run_learning(
                objective,
                space,
                optimizer,
                trials=args.trials,
                batch=args.batch,
                executor=executor,
                checkpoint_path=out / CHECKPOINT_NAME,
                resume=args.resume,
                progress=not args.quiet,
                trial_timeout_s=float(args.trial_timeout),
            )
            checked = _recheck(result, objective, args.recheck, executor)
            finished = True
            if executor is not None:
                executor.shutdown()
            _write_results(result, objective, space, args, budget, workers, checked)
    except (ValueError, FileExistsError) as error:  # OutputFolderError, CheckpointError...
        print(f"hopleg learn: error: {error}", file=sys.stderr)
        return 2
    except ClusterError as error:
        print(f"hopleg learn: error: {error}; {_saved(out)}", file=sys.stderr)
        return 1
    finally:
        if not finished:
            shutdown_now(executor)
    return 0


def _recheck(result, objective, top: int, executor):
    """The accurate re-check of the run's best candidates (None with --recheck 0 or when every
    trial failed)."""
    from drake_hopleg.landing.recheck import recheck

    if top == 0 or all(r["failed"] for r in result.records):
        return None
    return recheck(result, objective, top=top, fidelity=RECHECK_FIDELITY, executor=executor)


def _write_results(result, objective, space: PolicySpace, args: argparse.Namespace,
                   budget: int, workers: int | str, checked) -> None:
    """Writes the results of a finished run into --out and prints the summary lines."""
    from drake_hopleg.landing.recheck import write_rechecked_reflex
    from drake_hopleg.scenario import config_to_yaml

    out: Path = args.out
    # Raw results first, the figure last.
    write_trials_csv(out / "trials.csv", ordered_records(result.records, space))
    if checked is None:
        (out / "rechecked.csv").unlink(missing_ok=True)
        Reflex.from_params(result.best_params).write(
            out / "best_reflex.yaml", reward=result.best_reward, trial=result.best_trial
        )
    else:
        checked.write_csv(out / "rechecked.csv")
        write_rechecked_reflex(out / "best_reflex.yaml", checked)
    write_reflex_modes_yaml(out / "modes.yaml", result)
    atomic_write_text(out / "config.yaml", config_to_yaml(objective.config()))
    summary = _summary(result, objective, args, budget, workers, checked)
    atomic_write_json(out / "summary.json", summary)
    import matplotlib.pyplot as plt

    fig = convergence_figure(
        result.records,
        title=f"Learning convergence (cf. Fig. 7): {objective.case} case, {args.optimizer}, "
        f"seed {args.seed}",
    )
    for suffix in ("png", "svg"):
        atomic_savefig(fig, out / f"convergence.{suffix}", dpi=150)
    plt.close(fig)

    best = summary["best"]
    tau = best["tau_max"]
    print(
        f"best reward {best['reward']:.5f} (tau* {tau:.2f} N m, {best['fidelity']}) at trial "
        f"{best['trial']} of {summary['trials']}: t1 {best['t1']:.4f} s, t2 {best['t2']:.4f} s, "
        f"theta_r {best['theta_r']:.4f} rad; impact at {best['impact_time']:.4f} s; "
        f"{summary['failed_trials']} failed; {result.elapsed_s:.1f} s"
    )
    if checked is not None:
        explored = summary["explored_best"]
        print(
            f"re-checked {len(checked.trials)} candidates at {checked.fidelity!r} in "
            f"{checked.elapsed_s:.1f} s; the {objective.fidelity!r} best (trial "
            f"{explored['trial']}, reward {explored['reward']:.5f}) ranks "
            f"{checked.explored_best.rank} there"
        )
    print(
        f"wrote {out}/trials.csv, "
        + ("rechecked.csv, " if checked is not None else "")
        + "best_reflex.yaml, modes.yaml, checkpoint.json, convergence.png/.svg"
    )


if __name__ == "__main__":
    sys.exit(main())
