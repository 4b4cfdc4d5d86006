"""hopleg bench: per fidelity, wall time per drop trial, realtime factor, drops/s on all cores and
the error of the peak link torque tau* on the four reference landings against a dt -> 0 run;
with --baseline, the same trials timed against an earlier checkout of the package in the same
run, with the share of the time in the plant, the blocks and the rest.

The reference landings are the paper's two cases (0.2 m drop, 0.5 s horizon), each without a
reflex and with a reflex near its optimum (`REFERENCE_LANDINGS`).  For each fidelity it runs every
landing `--repeats` times on one core after a warm-up and reports the median wall time per
trial, the realtime factor (simulated seconds from release / wall seconds), tau* and its error
against the same landing simulated at a `--reference-step` plant step throughout (1e-4 s, the
fast fidelity at that step), and the throughput of a process pool with one worker per core.

`--baseline DIR` (a checkout of an earlier commit, e.g. `git worktree add /tmp/base 319ccae`)
times the same trials in child processes of this package (A) and of DIR's (B), in turn (B A B A
..., `--rounds` pairs), and prints per fidelity the median wall and CPU time per trial of each
with the ratio A/B (the median of the per-round ratios, with their range): a machine whose
speed drifts slows both alike.  The time of a trial is split into the plant (the same
`MultibodyPlant` stepped alone over the trial's stages with the trial's link torque, measured
in A's child: the plant is the same in both), the rest of `Simulator.AdvanceTo` (the blocks and
the framework: the systems around the plant, their ports and caches) and the rest (Python: the
trial's set-up, its loop between stages, the series and metrics).  `--equal N` (with
--baseline) instead compares every metric and time series of the reference landings and N
random reflexes per leg between A and B.  A benchmark: it prints numbers and judges nothing; on a
loaded machine (load average above the cores) it says so.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import statistics
import subprocess
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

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


# -- the timed trials (run in a child process of either version of the package) ---------------


def _timed_simulator_class():
    """A `Simulator` that adds the wall time of its `AdvanceTo` calls to `spent` [s]."""
    from pydrake.systems.analysis import Simulator

    class TimedSimulator(Simulator):
        spent = 0.0

        def AdvanceTo(self, boundary_time, *args, **kwargs):  # noqa: N802 (Drake's name)
            start = time.perf_counter()
            try:
                return super().AdvanceTo(boundary_time, *args, **kwargs)
            finally:
                TimedSimulator.spent += time.perf_counter() - start

    return TimedSimulator


def _plant_alone_time(result) -> float:
    """The wall time [s] of the trial's plant stepped alone over the trial's stages (each at its
    step), driven by the trial's logged link torque (zero-order hold), from the logged state at
    each stage's start."""
    import numpy as np
    from pydrake.systems.analysis import Simulator
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.primitives import TrajectorySource
    from pydrake.trajectories import PiecewisePolynomial

    from drake_hopleg.diagram import add_leg_plant

    s, spent = result.series, 0.0
    rates = [np.gradient(s.slider_height, s.time), np.gradient(s.hip_angle, s.time)]
    for stage in result.stages:
        builder = DiagramBuilder()
        plant, _, _ = add_leg_plant(builder, result.config, time_step=stage.time_step)
        torque = builder.AddSystem(TrajectorySource(PiecewisePolynomial.ZeroOrderHold(
            s.time, s.link_torque[np.newaxis, :])))
        builder.Connect(torque.get_output_port(), plant.get_actuation_input_port())
        simulator = Simulator(builder.Build())
        context = simulator.get_mutable_context()
        k = int(np.searchsorted(s.time, stage.start - 1e-9))
        context.SetTime(stage.start)
        plant.SetPositionsAndVelocities(plant.GetMyMutableContextFromRoot(context), [
            s.slider_height[k], s.hip_angle[k], s.knee_angle[k], rates[0][k], rates[1][k],
            s.knee_velocity[k]])
        simulator.Initialize()
        start = time.perf_counter()
        simulator.AdvanceTo(stage.end)
        spent += time.perf_counter() - start
    return spent


def time_trials(fidelities: list[str], repeats: int, *, plant: bool) -> dict:
    """Per fidelity, medians per trial over REFERENCE_LANDINGS x `repeats` (after a warm-up of
    each) [s]: "wall", "cpu" (this process's CPU time), "advance" (inside Simulator.AdvanceTo)
    and, with `plant`, "plant" (`_plant_alone_time`).  Uses only `simulate_drop`, so it times
    any version of the package."""
    import drake_hopleg.trial.simulate as simulate_module

    timed = _timed_simulator_class()
    simulate_module.Simulator = timed  # the stage diagrams are built with it
    out = {}
    for fidelity in fidelities:
        rows = {"wall": [], "cpu": [], "advance": [], "plant": []}
        for case, reflex in REFERENCE_LANDINGS:
            config = _landing(case, [f"simulation.fidelity={fidelity}"])
            result = simulate_module.simulate_drop(config, reflex)  # build and warm up
            for _ in range(repeats):
                advance, cpu, wall = timed.spent, time.process_time(), time.perf_counter()
                result = simulate_module.simulate_drop(config, reflex)
                rows["wall"].append(time.perf_counter() - wall)
                rows["cpu"].append(time.process_time() - cpu)
                rows["advance"].append(timed.spent - advance)
                if plant:
                    rows["plant"].append(_plant_alone_time(result))
        out[fidelity] = {name: statistics.median(values) for name, values in rows.items()
                         if values}
    return out


def _child(root: Path, fidelities: list[str], repeats: int, *, plant: bool) -> dict:
    """`time_trials` in a child process that imports `drake_hopleg` from `root`."""
    env = dict(os.environ, PYTHONPATH=str(root))
    command = [sys.executable, str(Path(__file__).resolve()), "--child", ",".join(fidelities),
               str(repeats), "1" if plant else "0"]
    done = subprocess.run(command, env=env, capture_output=True, text=True, check=False,
                          cwd=str(root))
    if done.returncode != 0:
        raise RuntimeError(f"hopleg bench: the timing child of {root} failed:\n{done.stderr}")
    return json.loads(done.stdout.strip().splitlines()[-1])


def equality_landings(n_random: int, seed: int = 22) -> list[tuple[str, tuple | None]]:
    """REFERENCE_LANDINGS and `n_random` reflexes per leg drawn uniformly from the learning
    box (`landing.reflex`'s bounds, t2 = t1 + duration)."""
    import numpy as np

    from drake_hopleg.landing.reflex import DURATION_BOUNDS, T1_BOUNDS, THETA_R_BOUNDS

    rng = np.random.default_rng(seed)
    out = list(REFERENCE_LANDINGS)
    for case in ("compliant", "rigid"):
        for _ in range(n_random):
            t1, duration, theta = (float(rng.uniform(*bounds)) for bounds in (
                T1_BOUNDS, DURATION_BOUNDS, THETA_R_BOUNDS))
            out.append((case, (t1, t1 + duration, theta)))
    return out


def dump_landings(path: str, fidelities: list[str], n_random: int) -> None:
    """Simulates `equality_landings(n_random)` at each fidelity and saves every metric (the
    numbers) and every time series into the npz `path` (keys fidelity/index/name)."""
    import dataclasses

    import numpy as np

    from drake_hopleg.trial.simulate import simulate_drop

    arrays = {}
    for fidelity in fidelities:
        for index, (case, reflex) in enumerate(equality_landings(n_random)):
            result = simulate_drop(_landing(case, [f"simulation.fidelity={fidelity}"]), reflex)
            for name, value in dataclasses.asdict(result.metrics).items():
                if isinstance(value, bool | int | float):
                    arrays[f"{fidelity}/{index}/metric.{name}"] = np.float64(value)
            for field in dataclasses.fields(result.series):
                arrays[f"{fidelity}/{index}/{field.name}"] = np.asarray(
                    getattr(result.series, field.name), dtype=float)
    np.savez(path, **arrays)


def compare_equality(baseline: Path, fidelities: list[str], n_random: int) -> float:
    """Simulates `equality_landings(n_random)` with this package and with `baseline` (child
    processes) and prints the largest difference of a metric (relative) and of a time series
    (relative to its largest magnitude); returns the largest of the two."""
    import tempfile

    import numpy as np

    import drake_hopleg

    root = Path(drake_hopleg.__file__).resolve().parents[1]
    with tempfile.TemporaryDirectory() as folder:
        files = {}
        for name, tree in (("A", root), ("B", baseline)):
            files[name] = str(Path(folder) / f"{name}.npz")
            command = [sys.executable, str(Path(__file__).resolve()), "--dump", files[name],
                       ",".join(fidelities), str(n_random)]
            done = subprocess.run(command, env=dict(os.environ, PYTHONPATH=str(tree)),
                                  capture_output=True, text=True, check=False, cwd=str(tree))
            if done.returncode != 0:
                raise RuntimeError(f"hopleg bench: the simulation child of {tree} failed:\n"
                                   f"{done.stderr}")
        a, b = np.load(files["A"]), np.load(files["B"])
        if set(a.files) != set(b.files):
            raise RuntimeError("hopleg bench: A and B report different metrics or series")
        worst = {"metric": (0.0, ""), "series": (0.0, "")}
        for key in a.files:
            x, y = a[key], b[key]
            if x.shape != y.shape:
                worst["series"] = (np.inf, key)
                continue
            both_nan = np.isnan(x) & np.isnan(y)
            scale = max(float(np.nanmax(np.abs(np.concatenate([x.ravel(), y.ravel()])),
                                        initial=0.0)), 1e-300)
            difference = float(np.max(np.where(both_nan, 0.0, np.abs(x - y)), initial=0.0))
            kind = "metric" if "/metric." in key else "series"
            if difference / scale > worst[kind][0]:
                worst[kind] = (difference / scale, key)
    trials = len(equality_landings(n_random)) * len(fidelities)
    print(f"\nequality, A = {_revision(root)} against B = {_revision(baseline)}: {trials} trials "
          f"({len(REFERENCE_LANDINGS)} reference landings and {n_random} random reflexes per "
          f"leg, {', '.join(fidelities)})")
    for kind, (value, key) in worst.items():
        print(f"  largest {kind} difference: {value:.3g} (relative){f', at {key}' if key else ''}")
    return max(worst["metric"][0], worst["series"][0])


def _revision(root: Path) -> str:
    done = subprocess.run(["git", "-C", str(root), "rev-parse", "--short", "HEAD"],
                          capture_output=True, text=True, check=False)
    return done.stdout.strip() or str(root)


def _machine_state() -> str:
    load, cores = os.getloadavg()[0], os.cpu_count() or 1
    return (f"load average {load:.1f} on {cores} cores" +
            (": loaded, compare the ratios" if load > cores else ""))


def compare_to_baseline(baseline: Path, fidelities: list[str], *, repeats: int,
                        rounds: int) -> None:
    """Prints A (this package) against B (`baseline`) per fidelity, interleaved B A B A ..."""
    import drake_hopleg

    root = Path(drake_hopleg.__file__).resolve().parents[1]
    a_runs, b_runs = [], []
    for _ in range(rounds):
        b_runs.append(_child(baseline, fidelities, repeats, plant=False))
        a_runs.append(_child(root, fidelities, repeats, plant=True))
    print(f"\nA = {_revision(root)} ({root}), B = {_revision(baseline)} ({baseline}); "
          f"{rounds} rounds B A, {repeats} x {len(REFERENCE_LANDINGS)} trials each; "
          f"{_machine_state()}")
    for fidelity in fidelities:
        print(f"\nfidelity {fidelity!r}, per trial (medians over the rounds)")
        print(f"  {'':4} {'wall':>9} {'cpu':>9} {'plant':>7} {'blocks':>7} {'rest':>7}")
        plant = statistics.median(run[fidelity]["plant"] for run in a_runs)
        for name, runs in (("B", b_runs), ("A", a_runs)):
            wall = statistics.median(run[fidelity]["wall"] for run in runs)
            cpu = statistics.median(run[fidelity]["cpu"] for run in runs)
            advance = statistics.median(run[fidelity]["advance"] for run in runs)
            shares = [plant / wall, max(advance - plant, 0.0) / wall, (wall - advance) / wall]
            print(f"  {name:4} {wall * 1e3:>6.1f} ms {cpu * 1e3:>6.1f} ms "
                  + " ".join(f"{100 * x:>6.0f}%" for x in shares))
        for figure in ("wall", "cpu"):
            ratios = [a[fidelity][figure] / b[fidelity][figure]
                      for a, b in zip(a_runs, b_runs, strict=True)]
            print(f"  A/B {figure}: {statistics.median(ratios):.2f} "
                  f"(rounds {min(ratios):.2f}-{max(ratios):.2f})")
    print("  plant = the plant stepped alone over the same stages (A's child); blocks = the rest "
          "of Simulator.AdvanceTo; rest = Python outside it")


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
    argv = sys.argv[1:] if argv is None else argv
    if argv[:1] == ["--child"]:  # a timing child (see `_child`): one JSON line out
        fidelities, repeats, plant = argv[1].split(","), int(argv[2]), argv[3] == "1"
        print(json.dumps(time_trials(fidelities, repeats, plant=plant)))
        return 0
    if argv[:1] == ["--dump"]:  # a simulation child of `compare_equality`
        dump_landings(argv[1], argv[2].split(","), int(argv[3]))
        return 0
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
    parser.add_argument("--baseline", type=Path, default=None,
                        help="a checkout of an earlier commit to time against (its root folder)")
    parser.add_argument("--rounds", type=int, default=3,
                        help="with --baseline: B A pairs of timing children")
    parser.add_argument("--equal", type=int, default=None, metavar="N",
                        help="with --baseline: only compare every metric and time series of the "
                             "reference landings and N random reflexes per leg, A against B")
    args = parser.parse_args(joined_negative_values(argv, ("--reference-step",)))
    if args.repeats < 1 or args.pool_trials < 1 or args.workers < 1 or args.rounds < 1:
        parser.error("--repeats, --pool-trials, --workers and --rounds must be >= 1")
    if args.equal is not None and (args.equal < 0 or args.baseline is None):
        parser.error("--equal N needs N >= 0 and --baseline")
    if args.baseline is not None and not (args.baseline / "drake_hopleg").is_dir():
        parser.error(f"--baseline {args.baseline}: no drake_hopleg package in that folder")
    problem = _reference_step_problem(args.reference_step)
    if problem:
        print(f"hopleg bench: error: --reference-step {args.reference_step!r}: {problem}",
              file=sys.stderr)
        return 2
    from drake_hopleg.trial.simulate import simulate_drop

    fidelities = args.fidelity or list(FIDELITIES)
    if args.equal is not None:
        compare_equality(args.baseline.resolve(), fidelities, args.equal)
        return 0
    references = reference_peak_torques(args.reference_step)
    print(f"tau* reference: plant step {args.reference_step:g} s throughout; {_machine_state()}")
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
    if args.baseline is not None:
        compare_to_baseline(args.baseline.resolve(), fidelities, repeats=args.repeats,
                            rounds=args.rounds)
    return 0


if __name__ == "__main__":  # a timing child of `compare_to_baseline`
    sys.exit(main())
