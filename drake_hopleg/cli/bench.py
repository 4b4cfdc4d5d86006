"""hopleg bench: per fidelity, wall time per drop trial, realtime factor, drops/s on all cores and
the error of the peak link torque tau* on the four reference landings against a dt -> 0 run.

The reference landings are the paper's two cases (0.2 m drop, 0.5 s horizon), each without a
reflex and with a reflex near its optimum (`REFERENCE_LANDINGS`).  For each fidelity it runs every
landing `--repeats` times on one core after a warm-up and reports the median wall time per
trial, the realtime factor (simulated seconds from release / wall seconds), tau* and its error
against the same landing simulated at a `--reference-step` plant step throughout (1e-4 s, the
fast fidelity at that step), and the throughput of a process pool with one worker per core.
A benchmark: it prints numbers and judges nothing.
"""

from __future__ import annotations

import argparse
import math
import os
import statistics
import sys
import time
from concurrent.futures import ProcessPoolExecutor

from drake_hopleg.cli.options import joined_negative_values
from drake_hopleg.scenario import FIDELITIES, ConfigError, load_scenario

# (case, reflex (t1 [s], t2 [s], theta_r [rad]) or None): the landings every fidelity is held to.
REFERENCE_LANDINGS: tuple[tuple[str, tuple[float, float, float] | None], ...] = (
    ("compliant", None),
    ("compliant", (0.198, 0.365, 0.31)),
    ("rigid", None),
    ("rigid", (0.1931, 0.3431, 0.3)),
)


def _label(case: str, reflex) -> str:
    return f"{case}, " + ("no reflex" if reflex is None else
                          "reflex ({:g}, {:g}, {:g})".format(*reflex))


def _landing(case: str, overrides: list[str]):
    return load_scenario(case, overrides=overrides)


def _trial(job: tuple[str, tuple | None, str]) -> float:
    from drake_hopleg.trial.simulate import simulate_drop

    case, reflex, fidelity = job
    config = _landing(case, [f"simulation.fidelity={fidelity}"])
    return simulate_drop(config, reflex).metrics.peak_link_torque


def reference_peak_torques(step: float) -> list[float]:
    """tau* [N m] of each of REFERENCE_LANDINGS at plant step `step` [s] throughout."""
    from drake_hopleg.trial.simulate import simulate_drop

    return [simulate_drop(_landing(case, ["simulation.fidelity=fast",
                                          f"simulation.time_step={step!r}"]),
                          reflex).metrics.peak_link_torque
            for case, reflex in REFERENCE_LANDINGS]


def _reference_step_problem(step: float) -> str:
    """Why `step` [s] cannot be the reference plant step ("" if it can): it must be finite,
    at most the fast fidelity's 1 ms, and a valid simulation.time_step of the landings."""
    if not (math.isfinite(step) and 0.0 < step <= 1e-3):
        return "must be a plant step in (0, 0.001] s (the dt -> 0 reference of the fidelities)"
    try:
        for case in sorted({case for case, _ in REFERENCE_LANDINGS}):
            _landing(case, ["simulation.fidelity=fast", f"simulation.time_step={step!r}"])
    except ConfigError as error:
        return str(error)
    return ""


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="hopleg bench", description=__doc__)
    parser.add_argument("--repeats", type=int, default=7,
                        help="timed trials per landing and fidelity (after one warm-up)")
    parser.add_argument("--fidelity", choices=FIDELITIES, action="append",
                        help="fidelities to measure (repeatable; default: all)")
    parser.add_argument("--reference-step", type=float, default=1e-4,
                        help="plant step of the dt -> 0 reference [s]")
    parser.add_argument("--pool-trials", type=int, default=40,
                        help="trials in the throughput test (per fidelity)")
    parser.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    args = parser.parse_args(joined_negative_values(argv, ("--reference-step",)))
    if args.repeats < 1 or args.pool_trials < 1 or args.workers < 1:
        parser.error("--repeats, --pool-trials and --workers must be >= 1")
    problem = _reference_step_problem(args.reference_step)
    if problem:
        print(f"hopleg bench: error: --reference-step {args.reference_step!r}: {problem}",
              file=sys.stderr)
        return 2
    from drake_hopleg.trial.simulate import simulate_drop

    fidelities = args.fidelity or list(FIDELITIES)
    references = reference_peak_torques(args.reference_step)
    print(f"tau* reference: plant step {args.reference_step:g} s throughout")
    import multiprocessing

    for fidelity in fidelities:
        print(f"\nfidelity {fidelity!r}")
        print(f"  {'landing':<38} {'wall/trial':>10} {'realtime':>9} {'tau* [N m]':>11} "
              f"{'reference':>10} {'error':>8}")
        walls_all = []
        for (case, reflex), reference in zip(REFERENCE_LANDINGS, references, strict=True):
            config = _landing(case, [f"simulation.fidelity={fidelity}"])
            result = simulate_drop(config, reflex)  # build and warm up
            walls = []
            for _ in range(args.repeats):
                start = time.perf_counter()
                result = simulate_drop(config, reflex)
                walls.append(time.perf_counter() - start)
            wall = statistics.median(walls)
            walls_all.extend(walls)
            tau = result.metrics.peak_link_torque
            print(f"  {_label(case, reflex):<38} {wall * 1e3:>7.1f} ms "
                  f"{config.drop.horizon / wall:>8.2f}x {tau:>11.2f} {reference:>10.2f} "
                  f"{100 * (tau - reference) / reference:>+7.2f}%")
        print(f"  median wall per trial over the landings: "
              f"{statistics.median(walls_all) * 1e3:.1f} ms")
        jobs = [(case, reflex, fidelity) for case, reflex in REFERENCE_LANDINGS]
        jobs = (jobs * (args.pool_trials // len(jobs) + 1))[:args.pool_trials]
        with ProcessPoolExecutor(args.workers,
                                 mp_context=multiprocessing.get_context("fork")) as pool:
            list(pool.map(_trial, jobs[:args.workers]))  # build and warm up every worker
            start = time.perf_counter()
            list(pool.map(_trial, jobs))
            elapsed = time.perf_counter() - start
        print(f"  pool of {args.workers} workers: {len(jobs) / elapsed:.1f} drops/s "
              f"({len(jobs)} trials in {elapsed:.2f} s)")
    return 0
