"""Benchmark and proof of the early stop (`drake_hopleg.trial.decided`): every trial of the
verification sets simulated to its horizon and with stop="decided", on the same simulator, the
order alternating from trial to trial (A/B interleaved), at both fidelities.

Sets: the four reference landings of `hopleg bench`; random reflexes per leg (compliant, rigid;
uniform in the learning box of `landing.reflex`: t1, duration, theta_r); the envelope's points
(`envelope.point.DEFAULT_KH` x `DEFAULT_IMPEDANCES`, current clamp on, no reflex, each from the
heights of its search bracket, simulated to the predicted touchdown + post_impact_horizon as the
envelope's search does).  For each trial it checks that tau*, the reward, the safety verdict
(`trial.safety.safety_check`, all fields) and the failure flags are identical, and records how
long each run took and when the stopped one stopped.

Writes bench_early_stop.json into --out (every trial) and prints, per set and fidelity, the
trials, the identical ones, the stopped ones and the wall time saved per trial.  A mismatch
makes the script exit with status 1.
"""

from __future__ import annotations

import math
import sys
import time
from collections.abc import Sequence
from typing import Any

import numpy as np

from drake_hopleg.cli import study
from drake_hopleg.results import atomic_write_json

HEIGHTS = (0.05, 0.2, 0.4, 0.8)  # m: the envelope's bracket [0, 0.8] and two inside it
FIELDS = ("peak_link_torque", "reward", "failed", "reason", "peak_current",
          "peak_motor_torque_reflected", "peak_stored_energy", "energy_budget", "current_bound",
          "limit_reversals", "settle_rms_knee_velocity", "voltage_saturation_fraction",
          "knee_at_limit", "other_contact")


def reference_trials() -> list[tuple[str, Any]]:
    """("reference", config) of the four reference landings of `hopleg bench`."""
    from drake_hopleg.cli.bench import REFERENCE_LANDINGS
    from drake_hopleg.landing.reflex import Reflex
    from drake_hopleg.scenario import load_scenario

    out = []
    for case, reflex in REFERENCE_LANDINGS:
        config = load_scenario(case)
        out.append(("reference", config if reflex is None else Reflex(*reflex).applied_to(config)))
    return out


def random_reflex_trials(n: int, *, seed: int = 0) -> list[tuple[str, Any]]:
    """(leg, config) for `n` random reflexes of the learning box on each leg (0.2 m drop)."""
    from drake_hopleg.landing.reflex import DURATION_BOUNDS, T1_BOUNDS, THETA_R_BOUNDS, Reflex
    from drake_hopleg.scenario import load_scenario

    rng = np.random.Generator(np.random.PCG64(seed))
    out = []
    for case in ("compliant", "rigid"):
        config = load_scenario(case)
        for t1, duration, theta in rng.uniform(
                [T1_BOUNDS[0], DURATION_BOUNDS[0], THETA_R_BOUNDS[0]],
                [T1_BOUNDS[1], DURATION_BOUNDS[1], THETA_R_BOUNDS[1]], size=(n, 3)):
            out.append((f"random {case}",
                        Reflex(float(t1), float(t1 + duration), float(theta)).applied_to(config)))
    return out


def envelope_trials(*, kh: Sequence[float] | None = None,
                    impedances: Sequence[tuple[float, float]] | None = None,
                    heights: Sequence[float] = HEIGHTS) -> list[tuple[str, Any]]:
    """("envelope", config) of the envelope's points at `heights` (module doc)."""
    from drake_hopleg.envelope.point import (
        DEFAULT_IMPEDANCES,
        DEFAULT_KH,
        SweepSettings,
        _trial_at,
        make_grid,
        point_config,
        sweep_base_config,
    )

    settings = SweepSettings()
    base = sweep_base_config(settings)
    grid = make_grid(kh or DEFAULT_KH, impedances or DEFAULT_IMPEDANCES, ["none"])
    return [("envelope", _trial_at(point_config(point, base), h, settings)[0])
            for point in grid for h in heights]


def compare(config, *, decided_first: bool = False) -> dict[str, Any]:
    """One trial of `config` to its horizon and with stop="decided" (in the order given): the
    fields that differ (none when the outcome is identical), the two wall times, when it
    stopped."""
    from drake_hopleg.trial.safety import safety_check
    from drake_hopleg.trial.simulate import get_simulator

    simulator = get_simulator(config)
    runs = {}
    for stop in (("decided", "horizon") if decided_first else ("horizon", "decided")):
        start = time.perf_counter()
        result = simulator.run(config, stop=stop)
        runs[stop] = (result, time.perf_counter() - start)
    full, stopped = runs["horizon"][0], runs["decided"][0]
    differ = [name for name in FIELDS if not _same(getattr(full.metrics, name),
                                                   getattr(stopped.metrics, name))]
    if safety_check(full, config) != safety_check(stopped, config):
        differ.append("safety verdict")
    return {"differ": differ, "wall_horizon": runs["horizon"][1],
            "wall_decided": runs["decided"][1], "stopped_at": stopped.stopped_at,
            "horizon": config.drop.horizon, "tau": full.metrics.peak_link_torque,
            "safe": safety_check(full, config).safe, "failed": full.metrics.failed}


def _same(a: Any, b: Any) -> bool:
    if isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b):
        return True
    return a == b


def run(trials: list[tuple[str, Any]], fidelities: Sequence[str]) -> list[dict[str, Any]]:
    """`compare` on every (set, config) at every fidelity, alternating the order."""
    from drake_hopleg.trial.simulate import with_fidelity

    rows = []
    for fidelity in fidelities:
        for k, (name, config) in enumerate(trials):
            row = compare(with_fidelity(config, fidelity), decided_first=bool(k % 2))
            rows.append({"set": name, "fidelity": fidelity, **row})
    return rows


def summary_lines(rows: list[dict[str, Any]]) -> list[str]:
    """Per set and fidelity: trials, identical, stopped, mean wall times and the saving."""
    lines = [f"{'set':<18} {'fidelity':<9} {'trials':>6} {'same':>5} {'stopped':>7} "
             f"{'horizon ms':>10} {'decided ms':>10} {'saved':>7}"]
    keys = sorted({(r["set"], r["fidelity"]) for r in rows})
    for name, fidelity in keys + [("all", "all")]:
        group = [r for r in rows if (name == "all" or (r["set"], r["fidelity"]) ==
                                     (name, fidelity))]
        a = float(np.mean([r["wall_horizon"] for r in group])) * 1e3
        b = float(np.mean([r["wall_decided"] for r in group])) * 1e3
        lines.append(f"{name:<18} {fidelity:<9} {len(group):>6} "
                     f"{sum(not r['differ'] for r in group):>5} "
                     f"{sum(r['stopped_at'] is not None for r in group):>7} {a:>10.1f} "
                     f"{b:>10.1f} {100 * (1 - b / a):>6.1f}%")
    return lines


def main(argv: list[str] | None = None) -> int:
    parser = study.study_parser(__doc__, default_out="results/bench_early_stop",
                                quick_help="10 random reflexes per leg, 2 envelope points")
    parser.add_argument("--random", type=int, default=200, help="random reflexes per leg")
    parser.add_argument("--fidelity", action="append", choices=("fast", "accurate"),
                        help="fidelities (repeatable; default both)")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    trials = reference_trials()
    if args.quick:
        trials += random_reflex_trials(10, seed=args.seed)
        trials += envelope_trials(kh=(930.0, 6000.0), impedances=((1000.0, 10.0),),
                                  heights=(0.05, 0.4))
    else:
        trials += random_reflex_trials(args.random, seed=args.seed) + envelope_trials()
    rows = run(trials, args.fidelity or ("fast", "accurate"))
    args.out.mkdir(parents=True, exist_ok=True)
    atomic_write_json(args.out / "bench_early_stop.json", {"rows": rows})
    for line in summary_lines(rows):
        print(line)
    bad = [r for r in rows if r["differ"]]
    for r in bad:
        print(f"DIFFERS: {r['set']} {r['fidelity']}: {', '.join(r['differ'])}")
    study.print_written({"results": args.out / "bench_early_stop.json"})
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
