"""The paper's claims (Sec. V-VII) checked against this model: claims.csv, claims.md, claims.json,
the per-seed table seeds.csv and a short summary.md.

Every value is computed here from simulations, never typed in, on the answer's drive
(drake_hopleg.trial.safety.ANSWER_DRIVE: the current-limited drive; --set all.controller.
current_limit_enabled=false gives the paper's).  For each case (compliant,
rigid) and each of --seeds learning seeds: the best timed reflex (it may anticipate the
predicted impact) and the best reflex *without prediction*, started by the detected impact (the
foot contact sensor: trigger "contact"), each learned with RLPF (fast fidelity, the best
candidates re-checked at the accurate one; 150 trials per seed; --quick: 24) and dropped once;
plus a drop without reflex.  The claims on tau* are graded over the seeds by one rule
(drake_hopleg.claims.stats): the median's 90 % bootstrap interval against --significant.
The single-run claims (GRF, timing, safe region) use each case's median-tau* seed.  Drops of
0.09-0.21 m give the impact-time predictions; a 0.1 m drop with simulated sensors the detection
claims (Sec. VI).  The peak-force and detection claims are also checked on the soft rubber pad
of the paper's experiment (each case's configuration on the ground of scenario <case>_soft_pad),
and every GRF is named for what it is: the simulated series' peak, the touchdown re-simulated
at a 0.1 ms step, the closed-form D v0 at touchdown.  The free-fall checks of the impact time
are counted apart from the paper's claims.  The first seed's reflexes (--seed) are read from
--reflex-dir when there (best_reflex_<case>.yaml, best_reflex_<case>_contact.yaml); the other
seeds are always learned here (into seeds/seed_<k>/).  Inputs can be changed with
--set CASE.FIELD=VALUE (CASE: compliant, rigid or all), e.g.
--set rigid.transmission.stiffness=3000;
the table follows.

The raw evidence (metrics of every run, the reflexes) is saved as evidence.json before the table.
Verdicts: PASS = reproduced; FAIL = contradicted; DIFFERS = direction holds or cannot be tested
here, the number does not, or the statistical rule is inconclusive; MARGINAL = the verdict flips
when its threshold (the practical reduction, a tolerance) moves within +/- 50 % of itself
(drake_hopleg.claims.verdicts): every threshold-based row shows its margin and sensitivity.
The free-fall checks simulate the flight from release (every trial otherwise starts from the
closed-form fall they are checked against).
"""

from __future__ import annotations

import argparse
import copy
import dataclasses
import sys
import time
from collections.abc import Sequence
from concurrent.futures import Executor
from pathlib import Path

from drake_hopleg.analysis.detection import detect_impact
from drake_hopleg.claims.evidence import (
    DETECTED_TRIGGER,
    SEED_COLUMNS,
    SOFT_PAD_SCENARIOS,
    evidence_dict,
    gather_case_evidence,
    ground_forces,
    seed_rows,
    with_trigger,
)
from drake_hopleg.claims.freefall import impact_time_rows
from drake_hopleg.claims.report import claims_summary, write_claims
from drake_hopleg.claims.rows import SIGNIFICANT_REDUCTION, evaluate_claims
from drake_hopleg.claims.stats import rule_text
from drake_hopleg.cli import study
from drake_hopleg.landing.learn import obtain_reflex
from drake_hopleg.landing.reflex import NO_REFLEX, LearnedReflex
from drake_hopleg.results import atomic_write_json, atomic_write_text, write_table_csv
from drake_hopleg.scenario import CASES, Scenario, case_overrides, load_scenario, validate
from drake_hopleg.trial.safety import ANSWER_DRIVE, drive_label, drive_record
from drake_hopleg.trial.simulate import simulate_drop


def on_soft_pad(config: Scenario, case: str) -> Scenario:
    """`config` (a case with its overrides) on the soft-pad ground of its `case`."""
    pad = copy.deepcopy(config)
    pad.ground = load_scenario(SOFT_PAD_SCENARIOS[case]).ground
    return validate(pad)


def detect(config: Scenario, height: float):
    """The simulated sensors' detection of a drop of `config` without reflex from `height`."""
    probe = NO_REFLEX.applied_to(config)
    probe.drop.drop_height = height
    return detect_impact(simulate_drop(probe),
                         contact_threshold=probe.reflex.contact_force_threshold,
                         torque_threshold=probe.reflex.torque_threshold)


CLAIMS_TRIALS = 150  # RLPF trials per seed and reflex kind (the paper: 500, one seed); at 300
# the ten seeds agree within 1 % on tau*, so 150 keeps the full run to a few minutes
CLAIMS_SEEDS, QUICK_SEEDS = 10, 3  # learning seeds of a full / --quick run
QUICK_TRIALS = 24


def seed_reflex(args: argparse.Namespace, case: str, config: Scenario, *, seed: int,
                trials: int, executor: Executor | None) -> LearnedReflex:
    """One seed's best reflex of `config` (its trigger): the first seed's from --reflex-dir when
    there (saved into --out), the others learned into --out/seeds/seed_<seed>/."""
    first = seed == args.seed
    return obtain_reflex(case, config, reflex_dir=args.reflex_dir if first else None,
                         trials=trials, seed=seed,
                         out_dir=args.out if first else args.out / "seeds" / f"seed_{seed}",
                         executor=executor, weighting=args.weighting)


def run(argv: Sequence[str] | None = None) -> dict[str, Path]:
    """Parses `argv`, runs the study and writes its results: {name: file written}."""
    parser = study.study_parser(
        __doc__, default_out="results/claims",
        quick_help="short mode: few RLPF trials, 0.35 s horizon (smoke test)", learning=True)
    parser.add_argument("--set", dest="overrides", action="append", default=[],
                        metavar="CASE.FIELD=VALUE",
                        help="config override, CASE = compliant, rigid or all (repeatable)")
    parser.add_argument("--significant", type=float, default=SIGNIFICANT_REDUCTION,
                        help="fraction by which a reflex must lower tau* to count as a "
                             "significant reduction (default %(default)s)")
    parser.add_argument("--seeds", type=int, default=None,
                        help=f"learning seeds per case and reflex kind, from --seed on (default "
                             f"{CLAIMS_SEEDS}; --quick: {QUICK_SEEDS})")
    parser.add_argument("--detection-height", type=float, default=0.1,
                        help="drop height of the detection claims [m] (paper: 0.1)")
    args = parser.parse_args(argv)
    n_seeds = args.seeds if args.seeds is not None else (
        QUICK_SEEDS if args.quick else CLAIMS_SEEDS)
    if n_seeds < 1:
        parser.error(f"--seeds must be >= 1, got {n_seeds}")
    if not 0.0 < args.significant < 1.0:
        parser.error(f"--significant must be in (0, 1), got {args.significant}")
    out = args.out
    trials = args.trials if args.trials is not None else (
        QUICK_TRIALS if args.quick else CLAIMS_TRIALS)
    seeds = range(args.seed, args.seed + n_seeds)
    quick_horizon = study.quick_overrides(args.quick)
    overrides = case_overrides(args.overrides)
    start = time.perf_counter()
    evidence = {}
    with study.learning_pool(args.workers) as executor:
        for case in CASES:
            config = load_scenario(case, overrides=[ANSWER_DRIVE.override, *overrides[case],
                                                    *quick_horizon])
            detected = with_trigger(config, DETECTED_TRIGGER)
            best = {s: seed_reflex(args, case, config, seed=s, trials=trials,
                                   executor=executor) for s in seeds}
            sensed = {s: seed_reflex(args, case, detected, seed=s, trials=trials,
                                     executor=executor) for s in seeds}
            evidence[case] = gather_case_evidence(case, config, best=best, detected=sensed)
    grounds = []
    for ground, place in (("paper's ground", lambda c, case: c), ("soft pad", on_soft_pad)):
        grounds.append(ground_forces(ground, {
            f"{case}, {label}": (place(e.config, case), reflex)
            for case, e in evidence.items()
            for label, reflex in (("no reflex", NO_REFLEX), ("best reflex", e.best.reflex))}))
    base = load_scenario("compliant", overrides=[ANSWER_DRIVE.override,
                                                 *overrides["compliant"], *quick_horizon])
    impact_rows = impact_time_rows(base, heights=(0.1, 0.2), height_error=0.01)
    detection = detect(base, args.detection_height)
    pad_detection = detect(on_soft_pad(base, "compliant"), args.detection_height)
    atomic_write_json(out / "evidence.json", dict(
        cases={case: evidence_dict(e) for case, e in evidence.items()},
        impact_time_rows=[dataclasses.asdict(r) for r in impact_rows],
        grounds=[g.as_dict() for g in grounds],
        detection=detection.as_dict(), pad_detection=pad_detection.as_dict(),
        soft_pad_scenarios=SOFT_PAD_SCENARIOS, overrides=args.overrides, trials=trials,
        seed=args.seed, seeds=list(seeds), detected_trigger=DETECTED_TRIGGER,
        quick=bool(args.quick), significant=args.significant, **drive_record(base),
        elapsed_s=time.perf_counter() - start))
    rows = evaluate_claims(evidence["compliant"], evidence["rigid"], impact_rows=impact_rows,
                           detection=detection, pad_detection=pad_detection, grounds=grounds,
                           significant=args.significant)
    note = (f"Graded over {n_seeds} learning seed{'s' if n_seeds != 1 else ''} ({trials} RLPF "
            f"trials each): {rule_text(args.significant)}.  \"Without prediction\" is the "
            f"reflex started by the detected impact ({DETECTED_TRIGGER} sensor).  Every run "
            f"uses the answer's drive, {drive_label(base)} (the drive rule: the `drive` "
            f"stage).")
    paths = write_claims(out, rows, title="Claims of Dallali et al. (2014) checked against "
                                          "this model", note=note)
    paths["evidence"] = out / "evidence.json"
    paths["seeds"] = out / "seeds.csv"
    write_table_csv(paths["seeds"], [row for e in evidence.values() for row in seed_rows(e)],
                    SEED_COLUMNS)
    paths["summary"] = out / "summary.md"
    atomic_write_text(paths["summary"], claims_summary(rows, evidence["compliant"],
                                                       evidence["rigid"], trials=trials,
                                                       significant=args.significant))
    for row in rows:
        print(f"{row.verdict:8s} {row.claim_id}: {row.value}")
    study.print_written(paths)
    return paths


def main(argv: Sequence[str] | None = None) -> int:
    """Runs the study (options: ``--help``); the exit code, 0 on success."""
    run(argv)
    return 0


if __name__ == "__main__":
    sys.exit(main())
