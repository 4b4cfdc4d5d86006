"""What protects the leg, and by how much: the answer as an ablation (beyond the paper).

For both legs (compliant Kh = 930, rigid Kh = 6000 N m/rad) the study takes the leg's means of
protection away one at a time and measures, at the 20 cm drop (accurate fidelity) and in the
envelope (the highest safe drop, by the envelope's own search `drake_hopleg.envelope`):

- passive, motor shorted (``motor.winding = shorted``: 0 V, the back-EMF brakes the rotor) and
  open (``open``: i = 0, the spring's motor end is a free rotor): no drive acts, so these rows
  are the same for both drives;
- stiff position control (Kp:Kd 2500:25, the envelope's "stiff position") without a reflex;
- impedance control with the leg's own gains (the paper's) without a reflex;
- the same + the learned timed reflex (RLPF at the fast fidelity, best candidates re-checked at
  the accurate one: `drake_hopleg.landing.learn`; in the envelope the learned layer of
  `drake_hopleg.envelope.learned`);
- the same + the contact-triggered reflex (learned at 20 cm the same way; in the envelope the
  detected layer);

each active row on the paper's voltage-limited drive and on the current-limited one
(`drake_hopleg.trial.safety.DRIVES`).  It also measures why the shorted compliant leg sees less
link torque than its impedance controller (the mechanism, from the two drops' time series).

Writes, raw data first: ablation.json (rows, mechanism, settings), ablation.csv, then
ablation.png/.svg and summary.md (sentences computed from the data).

    python studies/protection_ablation.py [--quick] [--out DIR] [--workers N] [--trials T]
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
from drake_hopleg.envelope import SweepSettings
from drake_hopleg.landing.learn import RECHECK_TOP
from drake_hopleg.results import atomic_write_json, json_clean, write_table_csv
from drake_hopleg.scenario import CASES, Scenario, load_scenario
from drake_hopleg.trial.safety import ANSWER_DRIVE, DRIVES, PAPER_DRIVE, safety_check

DROP_HEIGHT = 0.2  # m, the paper's drop
TRIALS, QUICK_TRIALS = 120, 8  # RLPF trials per learned reflex at 20 cm
STIFF_POSITION = (2500.0, 25.0)  # Kp [N m/rad], Kd [N m s/rad]: the envelope's stiff position
PASSIVE = "passive (no drive)"
QUICK_RECHECK = 2  # accurate re-checks of the learned reflex in --quick (else RECHECK_TOP)


@dataclasses.dataclass(frozen=True)
class Variant:
    """One row of the ablation: a way the leg meets the ground.

    Attributes:
        name: a short key ("shorted", "open", "position", "impedance", "learned", "detected").
        label: for tables and figures.
        winding: motor.winding.
        gains: (Kp, Kd) of the outer PD, None: the leg's own (the paper's).
        strategy: the envelope's strategy ("none", "learned", "detected").
    """

    name: str
    label: str
    winding: str = "driven"
    gains: tuple[float, float] | None = None
    strategy: str = "none"

    @property
    def passive(self) -> bool:
        return self.winding != "driven"


VARIANTS = (
    Variant("shorted", "passive, motor shorted", winding="shorted"),
    Variant("open", "passive, motor open", winding="open"),
    Variant("position", "stiff position control", gains=STIFF_POSITION),
    Variant("impedance", "impedance (paper's gains), no reflex"),
    Variant("learned", "+ learned timed reflex", strategy="learned"),
    Variant("detected", "+ contact-triggered reflex", strategy="detected"),
)
VARIANT_BY_NAME = {v.name: v for v in VARIANTS}
SHORT_LABELS = {"shorted": "passive\nshorted", "open": "passive\nopen",
                "position": "stiff\nposition", "impedance": "impedance\n(paper)",
                "learned": "+ learned\ntimed reflex", "detected": "+ contact-\ntriggered"}
# The envelope's search in --quick: 3 cm tolerance up to 40 cm, 6 RLPF trials, no seeds.
QUICK_SETTINGS = SweepSettings(hi=0.4, tol=0.03, learning_trials=6, detected_theta_grid=(0.2,),
                               check_stability=False, learned_seeds=False)


def variant_config(case: str, variant: Variant, drive_name: str, *, quick: bool) -> Scenario:
    """The leg `case` with the variant's winding and gains and the drive, no reflex."""
    config = load_scenario(case, overrides=study.quick_overrides(quick))
    if drive_name != PASSIVE:
        config = next(d for d in DRIVES if d.name == drive_name).applied_to(config)
    config.motor.winding = variant.winding
    if variant.gains is not None:
        config.controller.position_stiffness, config.controller.position_damping = variant.gains
    config.drop.drop_height = DROP_HEIGHT
    return config


def _knee_holds(result: Any) -> bool:
    """The knee stays off its flexion limit (a leg that collapses onto it does not land)."""
    upper = result.config.leg.knee_upper_limit
    return bool(np.max(result.series.knee_angle) < upper - 0.02)


def _at_drop(config: Scenario, variant: Variant, trials: int, quick: bool) -> dict[str, Any]:
    """The 20 cm drop of the variant at the accurate fidelity (the reflex learned here)."""
    from drake_hopleg.landing.learn import learn_best_reflex
    from drake_hopleg.trial.simulate import simulate_drop

    reflex, learned = None, None
    if variant.strategy != "none":
        trial = copy.deepcopy(config)
        if variant.strategy == "detected":
            trial.reflex.trigger = "contact"
        found = learn_best_reflex(trial, trials=trials, seed=0,
                                  recheck_top=QUICK_RECHECK if quick else RECHECK_TOP)
        reflex, learned = found.reflex, found.to_dict()
        config = reflex.applied_to(trial)
    result = simulate_drop(config)
    verdict = safety_check(result, result.config)
    N = config.transmission.gear_ratio
    return dict(tau_star=verdict.peak_link_torque,
                motor_torque_at_link=N * verdict.peak_motor_torque,
                current=verdict.peak_current, safe=verdict.safe,
                violations=list(verdict.violations), holds=_knee_holds(result),
                voltage_saturation_fraction=verdict.voltage_saturation_fraction,
                reflex=None if reflex is None else dataclasses.asdict(reflex),
                learned=learned)


def _envelope(config: Scenario, variant: Variant, quick: bool) -> dict[str, Any]:
    """The highest safe drop of the variant: the envelope's point evaluation (its search, its
    learned and detected layers) with this scenario as the base."""
    from drake_hopleg.envelope import GridPoint, evaluate_point

    settings = QUICK_SETTINGS if quick else SweepSettings(check_stability=False)
    settings = dataclasses.replace(settings,
                                   current_clamp=config.controller.current_limit_enabled)
    c = config.controller
    point = GridPoint(config.transmission.stiffness, c.position_stiffness, c.position_damping,
                      variant.strategy)
    base = copy.deepcopy(config)
    base.drop.horizon = 0.5  # the envelope sets each drop's own horizon
    found = evaluate_point(point, settings, base)
    return dict(safe_height=found["safe_height"], safe_at_hi=found["safe_at_hi"],
                unsafe_at_lo=found["unsafe_at_lo"], binding=found.get("binding", []),
                envelope_source=found.get("source"), envelope_reflex=found.get("reflex"),
                envelope_bracket=[found["safe_height"], found["unsafe_height"]])


def run_row(task: tuple[str, str, str, bool, int]) -> dict[str, Any]:
    """One row (leg, variant, drive): the 20 cm drop and the highest safe drop (a worker)."""
    case, name, drive, quick, trials = task
    variant = VARIANT_BY_NAME[name]
    start = time.perf_counter()
    config = variant_config(case, variant, drive, quick=quick)
    row = dict(case=case, variant=name, label=variant.label, drive=drive,
               kh=config.transmission.stiffness, kp=config.controller.position_stiffness,
               kd=config.controller.position_damping, winding=variant.winding,
               drop_height=DROP_HEIGHT)
    row.update(_at_drop(config, variant, trials, quick))
    row.update(_envelope(config, variant, quick))
    row["wall_time_s"] = time.perf_counter() - start
    return json_clean(row)


def tasks(quick: bool, trials: int) -> list[tuple[str, str, str, bool, int]]:
    """Every row to compute, the heaviest (learned) first."""
    out = []
    for case in CASES:
        for variant in VARIANTS:
            drives = [PASSIVE] if variant.passive else [d.name for d in DRIVES]
            out += [(case, variant.name, drive, quick, trials) for drive in drives]
    weight = {"learned": 0, "detected": 1}
    return sorted(out, key=lambda t: weight.get(t[1], 2))


# ----------------------------------------------------------------------------------------------
# The mechanism: shorted motor vs impedance control on the compliant leg at 20 cm.


def _peak_state(result: Any) -> dict[str, float]:
    s, m, c = result.series, result.metrics, result.config
    k = int(np.argmax(np.abs(s.link_torque)))
    early = (s.time >= m.impact_time) & (s.time <= s.time[k])
    N = c.transmission.gear_ratio
    # Rotor speed in knee units; the motor's torque at the link N Kt i (+ = towards flexion).
    return dict(
        tau_star=float(abs(s.link_torque[k])), peak_after_touchdown=float(s.time[k] -
                                                                        m.impact_time),
        knee_flexion_at_peak=float(s.knee_angle[k] - c.drop.initial_knee_angle),
        knee_velocity_at_peak=float(s.knee_velocity[k]),
        rotor_velocity_at_peak=float(s.motor_velocity[k]),
        spring_deflection_at_peak=float(s.motor_angle[k] - s.knee_angle[k]),
        motor_torque_at_link_at_peak=float(s.motor_torque_reflected[k]),
        torque_reference_at_peak=float(s.torque_reference[k]),
        voltage_at_peak=float(s.voltage[k]),
        max_voltage_to_peak=float(np.max(np.abs(s.voltage[early]))) if early.any() else 0.0,
        saturated_fraction_to_peak=float(np.mean(s.voltage_saturated[early]))
        if early.any() else 0.0,
        mean_motor_torque_at_link_to_peak=float(np.mean(s.motor_torque_reflected[early]))
        if early.any() else 0.0,
        rotor_travel_to_peak=float(s.motor_angle[k] - s.motor_angle[early][0])
        if early.any() else 0.0, N=N)


def mechanism(quick: bool) -> dict[str, Any]:
    """Why the shorted compliant leg sees less than its impedance controller: both drops'
    state at the peak, and the back-EMF brake reflected to the knee, N^2 Kt Kw / R."""
    from drake_hopleg.trial.simulate import simulate_drop

    out: dict[str, Any] = {}
    for key, variant, drive in (("shorted", VARIANT_BY_NAME["shorted"], PASSIVE),
                                ("impedance_paper_drive", VARIANT_BY_NAME["impedance"],
                                 PAPER_DRIVE.name),
                                ("impedance_current_limited", VARIANT_BY_NAME["impedance"],
                                 ANSWER_DRIVE.name)):
        out[key] = _peak_state(simulate_drop(variant_config("compliant", variant, drive,
                                                            quick=quick)))
    config = load_scenario("compliant")
    m, t, c = config.motor, config.transmission, config.controller
    N = t.gear_ratio
    out["back_emf_damping_at_knee"] = N * N * m.torque_constant * m.back_emf_constant / \
        m.resistance
    out["rotor_inertia_at_knee"] = N * N * t.rotor_inertia
    out["transmission_stiffness"] = t.stiffness
    out["position_stiffness"] = c.position_stiffness
    out["series_stiffness"] = 1.0 / (1.0 / t.stiffness + 1.0 / c.position_stiffness)
    return out


def mechanism_sentences(mech: dict[str, Any]) -> list[str]:
    """The mechanism in words, every number from `mech` (rotor travel in knee units, + =
    towards flexion: the way the landing bends the knee, so a + travel relieves the spring by
    K_h x travel and a - travel winds it up)."""
    s, i = mech["shorted"], mech["impedance_paper_drive"]
    kh = mech["transmission_stiffness"]
    return [
        f"Shorted, the winding is a damper on the rotor: N^2 Kt Kw / R = "
        f"{mech['back_emf_damping_at_knee']:.0f} N m s/rad at the knee (behind the rotor's "
        f"{mech['rotor_inertia_at_knee']:.2f} kg m^2), so the spring's motor end gives way: "
        f"from touchdown to the peak the rotor turns {s['rotor_travel_to_peak']:+.3f} rad "
        f"(knee units, + = with the knee's flexion), which relieves the spring by "
        f"{kh * s['rotor_travel_to_peak']:.0f} N m; at the peak it turns at "
        f"{s['rotor_velocity_at_peak']:.2f} rad/s and the brake carries "
        f"{abs(s['motor_torque_at_link_at_peak']):.0f} N m (N Kt i).  The peak, "
        f"{s['tau_star']:.0f} N m, comes {1e3 * s['peak_after_touchdown']:.0f} ms after "
        f"touchdown at {s['knee_flexion_at_peak']:.3f} rad of flexion.",
        f"The impedance controller instead fights the deflection: its torque loop tracks the "
        f"PD's tau_ref ({i['torque_reference_at_peak']:.0f} N m at the peak, Kp = "
        f"{mech['position_stiffness']:g} N m/rad on the knee angle), and to do so it drives "
        f"the rotor the other way, {i['rotor_travel_to_peak']:+.3f} rad from touchdown to the "
        f"peak, winding the spring up by {abs(kh * i['rotor_travel_to_peak']):.0f} N m; the "
        f"voltage reaches {i['max_voltage_to_peak']:.0f} V (saturated in "
        f"{100 * i['saturated_fraction_to_peak']:.0f} % of the samples before the peak) and "
        f"the motor's torque at the link averages "
        f"{i['mean_motor_torque_at_link_to_peak']:+.0f} N m over them (- = towards "
        f"extension, against the landing).  The peak, {i['tau_star']:.0f} N m, comes after "
        f"{1e3 * i['peak_after_touchdown']:.0f} ms at {i['knee_flexion_at_peak']:.3f} rad: "
        f"a stiffer, earlier stop than the shorted leg's yielding damper.",
    ]


# ----------------------------------------------------------------------------------------------
# Tables, sentences, the figure.


COLUMNS = ("case", "variant", "label", "drive", "kh", "kp", "kd", "tau_star",
           "motor_torque_at_link", "current", "safe", "holds", "safe_height", "safe_at_hi",
           "envelope_source", "wall_time_s")


def _cm(height: Any) -> str:
    return "none" if height is None else f"{100 * height:.1f} cm"


def markdown_table(rows: Sequence[dict[str, Any]]) -> list[str]:
    lines = ["| leg | means | drive | tau* [N m] | N Kt i [N m] | i [A] | safe at 20 cm | "
             "highest safe drop |", "|---|---|---|---|---|---|---|---|"]
    for r in rows:
        safe = "yes" if r["safe"] else "no"
        if not r["holds"]:
            safe += " (the knee collapses onto its limit)"
        lines.append(f"| {r['case']} | {r['label']} | {r['drive']} | {r['tau_star']:.0f} | "
                     f"{r['motor_torque_at_link']:.0f} | {r['current']:.1f} | {safe} | "
                     f"{_cm(r['safe_height'])}{'+' if r['safe_at_hi'] else ''} |")
    return lines


def row_of(rows: Sequence[dict[str, Any]], case: str, variant: str,
           drive: str | None = None) -> dict[str, Any] | None:
    for r in rows:
        if r["case"] == case and r["variant"] == variant and (
                drive is None or r["drive"] == drive):
            return r
    return None


def summary_sentences(rows: Sequence[dict[str, Any]]) -> list[str]:
    """Which means protects, from the rows (the answer's drive for the active rows)."""
    text = []
    for case in CASES:
        parts = []
        for name in ("shorted", "impedance", "learned", "detected"):
            r = row_of(rows, case, name, None if VARIANT_BY_NAME[name].passive
                       else ANSWER_DRIVE.name)
            if r is not None:
                parts.append(f"{r['label']} {r['tau_star']:.0f} N m "
                             f"({'safe' if r['safe'] else 'unsafe'}; highest safe drop "
                             f"{_cm(r['safe_height'])})")
        if parts:
            text.append(f"{case}, 20 cm, {ANSWER_DRIVE.name} drive: " + "; ".join(parts) + ".")
    for case in CASES:
        r = row_of(rows, case, "learned", PAPER_DRIVE.name)
        if r is not None:
            text.append(f"{case} + learned reflex on the paper's drive: tau* "
                        f"{r['tau_star']:.0f} N m, N Kt i {r['motor_torque_at_link']:.0f} N m, "
                        f"i {r['current']:.1f} A: {'safe' if r['safe'] else 'unsafe'}"
                        + (f" ({'; '.join(r['violations'])})" if r["violations"] else "") + ".")
    return text


def plot(data: dict[str, Any], out: Path) -> list[Path]:
    plt = study.pyplot()
    rows = data["rows"]
    fig, axes = plt.subplots(1, 2, figsize=(12, 4.8))
    names = [v.name for v in VARIANTS]
    labels = [SHORT_LABELS[v.name] for v in VARIANTS]
    series = [(case, drive) for case in CASES for drive in (PAPER_DRIVE.name,
                                                            ANSWER_DRIVE.name)]
    width = 0.8 / len(series)
    x = np.arange(len(names))
    for j, (case, drive) in enumerate(series):
        taus, heights = [], []
        for name in names:
            r = row_of(rows, case, name, PASSIVE if VARIANT_BY_NAME[name].passive else drive)
            taus.append(np.nan if r is None else r["tau_star"])
            heights.append(np.nan if r is None or r["safe_height"] is None
                           else 100 * r["safe_height"])
        offset = (j - (len(series) - 1) / 2) * width
        hatch = "//" if drive == PAPER_DRIVE.name else None
        color = "tab:blue" if case == "compliant" else "tab:red"
        for ax, values in ((axes[0], taus), (axes[1], heights)):
            ax.bar(x + offset, values, width, color=color, alpha=0.85, hatch=hatch,
                   edgecolor="k", linewidth=0.4, label=f"{case}, {drive}")
    limit = data.get("link_torque_limit", 123.0)
    axes[0].axhline(limit, color="k", ls="--", lw=1, label=f"link limit {limit:g} N m")
    axes[0].set_ylabel("peak link torque tau* at 20 cm [N m]")
    axes[1].set_ylabel("highest safe drop (all three limits) [cm]")
    for ax in axes:
        ax.set_xticks(x, labels, fontsize=8)
        ax.grid(axis="y", alpha=0.3)
    handles, names_ = axes[0].get_legend_handles_labels()
    fig.legend(handles, names_, fontsize=7, loc="lower center", ncol=5)
    fig.subplots_adjust(bottom=0.2)
    fig.suptitle("What protects the leg (beyond the paper): passive rows have no drive "
                 "(the same for both); hatched = the paper's voltage-limited drive",
                 fontsize=9)
    fig.tight_layout(rect=(0, 0.07, 1, 0.95))
    return study.finish_figure(fig, out, "ablation", dpi=130, tight=False)


def write_summary(data: dict[str, Any], out: Path) -> Path:
    lines = ["# What protects the leg: the ablation", "",
             *markdown_table(data["rows"]), "",
             "Highest safe drop: the envelope's search (fast bisection, accurate re-check) with "
             "the variant's scenario; '+' = safe at the top of the bracket; 'none' = unsafe "
             "even at 0 cm.  Passive rows: no drive acts (0 V / i = 0), so they are the same "
             "for both drives.", "",
             *summary_sentences(data["rows"]), "",
             "Why the shorted leg sees less than its impedance controller:", "",
             *mechanism_sentences(data["mechanism"]), ""]
    return study.write_summary(out, lines)


def run(argv: Sequence[str] | None = None) -> dict[str, Path]:
    parser = study.study_parser(__doc__, default_out="results/ablation", raw_description=True,
                                plot_only=True,
                                workers=True,
                                quick_help="short mode: 8 RLPF trials, the envelope's quick "
                                           "settings (2 cm tolerance), 0.35 s horizon")
    parser.add_argument("--trials", type=int, default=None,
                        help=f"RLPF trials per reflex at 20 cm (default {TRIALS})")
    args = parser.parse_args(argv)
    out: Path = args.out
    out.mkdir(parents=True, exist_ok=True)
    if args.plot_only:
        data = study.read_json(out / "ablation.json")
    else:
        trials = args.trials or (QUICK_TRIALS if args.quick else TRIALS)
        if trials < 2:
            parser.error(f"--trials must be >= 2, got {trials}")
        start = time.perf_counter()
        todo = tasks(args.quick, trials)
        with study.learning_pool(args.workers) as pool:
            rows = list(pool.map(run_row, todo)) if pool is not None else \
                [run_row(t) for t in todo]
        order = {(c, v.name): i for i, (c, v) in enumerate((c, v) for c in CASES
                                                           for v in VARIANTS)}
        rows.sort(key=lambda r: (order[r["case"], r["variant"]], r["drive"]))
        data = json_clean(dict(
            quick=args.quick, trials=trials, drop_height=DROP_HEIGHT,
            link_torque_limit=load_scenario("compliant").safety.link_torque_limit,
            answer_drive=ANSWER_DRIVE.name, paper_drive=PAPER_DRIVE.name, rows=rows,
            mechanism=mechanism(args.quick), wall_time_s=time.perf_counter() - start))
        atomic_write_json(out / "ablation.json", data)
        write_table_csv(out / "ablation.csv", data["rows"], COLUMNS)
    written = {"ablation.json": out / "ablation.json"}
    written.update(study.by_name(plot(data, out)))
    written["summary.md"] = write_summary(data, out)
    return written


def main(argv: Sequence[str] | None = None) -> int:
    """Runs the study (options: ``--help``); the exit code, 0 on success."""
    return study.main_printing(run, argv)


if __name__ == "__main__":
    sys.exit(main())
