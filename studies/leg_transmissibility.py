"""Beyond the paper: the leg model's transmissibility, standing (foot force -> link torque).

The paper's Sec. III (Figs. 3-5) reasons with a 1-DOF mass-spring-damper.  This study measures the
frequency response of the simulated leg itself — Drake plant on its SAP ground, series-elastic
transmission, DC motor, sampled impedance controller — by a stepped sine
(`drake_hopleg.analysis.leg_response`): the leg stands on the ground (set down at 90 deg knee,
settled), a small vertical force F0 sin(2 pi f t) is added at the foot as J^T F (J fixed at the
standing configuration), and the link torque's phasor is fitted at f after the transient.

Four cases: compliant (Kh 930) and rigid (Kh 6000) transmissions, each with the paper's impedance
gains (Kp 1000 / 2000, Kd 10) and with a stiff position-control setting (Kp 20000, Kd 200 asked
for; if a setting fails the kick test — the knee-velocity kick must decay to half within 0.3 s
without voltage saturation — the stiffest stable one of --stiff-candidates, Kd = Kp / 100, is
used and the table says so).

Two transfer functions per case: H_applied = tau / F (the ground is in parallel at the foot, so
it tends to 0 at low frequency) and H_foot = tau / (F + dGRF_z), the net foot force, the view of a
landing (tends to the lever arm at low frequency).  They are compared with the paper's 1-DOF model
T(s) of the shank on the series spring (m = I_knee / r^2, k = Kh / r^2, b = Dh / r^2) scaled by the
static lever arm r, and the reaction time the phase lag leaves the controller, -phase / (360 f),
is reported at 10 and 30 Hz.

Raw results (CSV, JSON) are saved first; the figure (PNG, SVG) is drawn from the CSV
(--plot-only redraws it).
"""

from __future__ import annotations

import csv
import math
import sys
import time
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from drake_hopleg.cli import study
from drake_hopleg.results import atomic_write_json, atomic_write_text, save_figure

STEM = "leg_transmissibility"
CASE_NAMES = ("compliant-impedance", "compliant-stiff", "rigid-impedance", "rigid-stiff")
FULL_FREQUENCIES_HZ = (1.0, 1.5, 2.0, 3.0, 4.0, 5.0, 6.0, 8.0, 10.0, 13.0, 16.0, 20.0, 25.0,
                       30.0, 40.0, 50.0, 60.0)
QUICK_FREQUENCIES_HZ = (1.0, 3.0, 10.0, 30.0)
STIFF_CANDIDATES = (20000.0, 10000.0, 5000.0, 4000.0, 3000.0, 2500.0, 2000.0)
QUICK_STIFF_CANDIDATES = (20000.0, 5000.0, 3000.0, 2000.0)
PROBE_HZ = (10.0, 30.0)
# Above QUASI_STATIC_HZ and below this |F_foot / F| the net foot force has (nearly) vanished:
# tau / F_foot is then a ratio of a finite torque to ~0 N, not a transmissibility; the figure
# leaves such points out of its axis scaling (open markers on the top edge) and the notes say why.
# Below QUASI_STATIC_HZ the ground takes the force statically (|F_foot / F| ~ 0.02 at 1 Hz) and
# tau / F_foot is the lever arm, as it should be.
FOOT_FORCE_FLOOR = 0.05
QUASI_STATIC_HZ = 2.0
CURVE_COLUMNS = (
    "case", "f_hz", "h_foot_re", "h_foot_im", "h_foot_magnitude_m", "h_foot_phase_deg",
    "h_applied_re", "h_applied_im", "h_applied_magnitude_m", "h_applied_phase_deg",
    "grf_over_force_re", "grf_over_force_im", "foot_force_over_force_magnitude",
    "one_dof_magnitude_m", "one_dof_phase_deg",
    "fit_residual", "max_saturation", "min_normal_force_N", "max_friction_ratio",
)


def _interp_log(f: np.ndarray, values: np.ndarray, f0: float) -> float:
    """Linear interpolation in log f (exact on the grid); NaN outside it."""
    if f0 < f[0] - 1e-12 or f0 > f[-1] + 1e-12:
        return math.nan
    return float(np.interp(math.log(f0), np.log(f), values))


def measure(args) -> dict:
    """Runs every requested case; returns everything the files are written from."""
    from drake_hopleg.analysis.leg_response import (
        StandingLeg,
        default_cases,
        one_dof_equivalent,
        stiffest_stable,
    )

    quick = bool(args.quick)
    settle_s = args.settle if args.settle is not None else (1.0 if quick else 1.5)
    stepping = (dict(ramp_s=0.05, discard_s=0.25, cycles=2, min_window_s=0.2) if quick else
                dict(ramp_s=0.1, discard_s=0.3, cycles=2, min_window_s=0.25))
    frequencies = sorted(args.frequencies or (QUICK_FREQUENCIES_HZ if quick
                                              else FULL_FREQUENCIES_HZ))
    candidates = args.stiff_candidates or (QUICK_STIFF_CANDIDATES if quick else STIFF_CANDIDATES)
    requested = {case.name: case for case in default_cases(stiff_kp=args.stiff_kp,
                                                           stiff_kd=args.stiff_kd)}
    cases = [requested[name] for name in args.cases]
    leg = StandingLeg(cases[0].config())
    results, stability, searches = [], {}, {}
    start = time.perf_counter()
    for case in cases:
        if case.stiff:
            asked = [(args.stiff_kp, args.stiff_kd)] + [
                (kp, kp / 100.0) for kp in candidates if kp < args.stiff_kp]
            case, tried, kick = stiffest_stable(leg, case, asked, settle_s=settle_s)
            searches[case.name] = tried
            standing = leg.standing
        else:
            standing = leg.settle(case.config(), duration=settle_s)
            kick = leg.kick_test()
        stability[case.name] = kick
        response = leg.frequency_response(case, frequencies, amplitude=args.amplitude,
                                          **stepping)
        model = one_dof_equivalent(case.config(), abs(standing.lever_arm))
        results.append((response, model, kick))
        print(f"{case.name}: {len(frequencies)} frequencies in {response.wall_time:.1f} s "
              f"(Kp {case.position_stiffness:g}, Kd {case.position_damping:g}, "
              f"kick decay ratio {kick.decay_ratio:.3g})", flush=True)
    return dict(results=results, searches=searches, frequencies=frequencies,
                settle_s=settle_s, stepping=stepping, wall_time=time.perf_counter() - start,
                candidates=list(candidates))


def curve_rows(results) -> list[dict]:
    rows = []
    for response, model, _ in results:
        f = response.f_hz
        h_foot = response.array("tau_over_foot_force")
        h_applied = response.array("tau_over_force")
        grf = response.array("grf_over_force")
        t_model = model.frequency_response(f)
        r = abs(response.standing.lever_arm)
        phase_foot = response.phase_deg("tau_over_foot_force")
        phase_applied = response.phase_deg("tau_over_force")
        for k, point in enumerate(response.points):
            rows.append(dict(
                case=response.case.name, f_hz=float(f[k]),
                h_foot_re=h_foot[k].real, h_foot_im=h_foot[k].imag,
                h_foot_magnitude_m=abs(h_foot[k]), h_foot_phase_deg=float(phase_foot[k]),
                h_applied_re=h_applied[k].real, h_applied_im=h_applied[k].imag,
                h_applied_magnitude_m=abs(h_applied[k]),
                h_applied_phase_deg=float(phase_applied[k]),
                grf_over_force_re=grf[k].real, grf_over_force_im=grf[k].imag,
                foot_force_over_force_magnitude=abs(1.0 + grf[k]),
                one_dof_magnitude_m=r * float(t_model.magnitude[k]),
                one_dof_phase_deg=float(t_model.phase_deg[k]),
                fit_residual=point.fit_residual, max_saturation=point.max_saturation,
                min_normal_force_N=point.min_normal_force,
                max_friction_ratio=point.max_friction_ratio,
            ))
    return rows


def summary_rows(results) -> list[dict]:
    from drake_hopleg.analysis.transmissibility import reaction_time_at

    rows = []
    for response, model, kick in results:
        case, standing = response.case, response.standing
        config = case.config()
        f = response.f_hz
        h_foot = response.array("tau_over_foot_force")
        h_applied = response.array("tau_over_force")
        phase = response.phase_deg("tau_over_foot_force")
        magnitude = np.abs(h_foot)
        k_peak = int(np.argmax(magnitude))
        row = dict(
            case=case.name, label=case.label,
            stiffness_N_m_per_rad=config.transmission.stiffness,
            position_stiffness=case.position_stiffness, position_damping=case.position_damping,
            kick_decay_ratio=kick.decay_ratio, stable=kick.stable,
            standing_knee_angle_deg=math.degrees(float(standing.positions[2])),
            standing_link_torque_N_m=standing.link_torque,
            standing_grf_z_N=float(standing.grf[1]),
            lever_arm_m=standing.lever_arm,
            jacobian_plant_vs_closed_form=float(np.max(np.abs(
                standing.jacobian - standing.jacobian_closed_form))),
            lowest_f_hz=float(f[0]),
            h_foot_lowest_re_m=float(h_foot[0].real),
            h_foot_lowest_over_lever_arm=float(h_foot[0].real / standing.lever_arm),
            h_applied_lowest_m=float(abs(h_applied[0])),
            grf_over_force_lowest_re=float(response.array("grf_over_force")[0].real),
            mass_fraction_above_knee=(config.leg.base_mass + config.leg.thigh_mass)
            / (config.leg.base_mass + config.leg.thigh_mass + config.leg.shank_mass),
            min_foot_force_over_force=float(np.min(np.abs(1.0 + response.array(
                "grf_over_force")))),
            min_foot_force_f_hz=float(f[int(np.argmin(np.abs(1.0 + response.array(
                "grf_over_force"))))]),
            h_foot_peak_m=float(magnitude[k_peak]), h_foot_peak_f_hz=float(f[k_peak]),
            one_dof_fn_hz=model.natural_frequency_hz, one_dof_zeta=model.damping_ratio,
            max_fit_residual=float(response.array("fit_residual").max()),
            max_saturation=float(response.array("max_saturation").max()),
            wall_time_s=response.wall_time,
        )
        for probe in PROBE_HZ:
            p = _interp_log(f, phase, probe)
            row[f"h_foot_phase_deg_at_{probe:g}hz"] = p
            row[f"reaction_time_ms_at_{probe:g}hz"] = -1e3 * p / (360.0 * probe)
            row[f"h_foot_magnitude_m_at_{probe:g}hz"] = math.exp(
                _interp_log(f, np.log(magnitude), probe))
            row[f"h_applied_magnitude_m_at_{probe:g}hz"] = math.exp(
                _interp_log(f, np.log(np.abs(h_applied)), probe))
            row[f"one_dof_phase_deg_at_{probe:g}hz"] = float(model.phase_deg([probe])[0])
            row[f"one_dof_reaction_time_ms_at_{probe:g}hz"] = 1e3 * reaction_time_at(
                model, probe)
        rows.append(row)
    return rows


def notes(summary: list[dict], searches: dict, requested: tuple[float, float]) -> list[str]:
    """The findings in words, computed from the numbers."""
    lines = []
    for row in summary:
        name = row["case"]
        lines.append(
            f"{name}: standing at {row['standing_knee_angle_deg']:.1f} deg knee, tau = "
            f"{row['standing_link_torque_N_m']:.1f} N m, lever arm r = {row['lever_arm_m']:.4f} m; "
            f"at {row['lowest_f_hz']:g} Hz tau/F_foot = {row['h_foot_lowest_re_m']:.4f} m "
            f"= {row['h_foot_lowest_over_lever_arm']:.3f} r (the body and thigh carried by the "
            f"knee are {row['mass_fraction_above_knee']:.3f} of the mass), tau/F_applied only "
            f"{row['h_applied_lowest_m']:.4f} m (dGRF/F = {row['grf_over_force_lowest_re']:.3f}: "
            "the ground takes the force); |tau/F_foot| "
            f"peaks at {row['h_foot_peak_m']:.3f} m near {row['h_foot_peak_f_hz']:g} Hz "
            f"(1-DOF model: fn = {row['one_dof_fn_hz']:.1f} Hz); reaction time "
            + ", ".join(f"{row[f'reaction_time_ms_at_{p:g}hz']:.1f} ms at {p:g} Hz"
                        for p in PROBE_HZ)
            + " (1-DOF model: "
            + ", ".join(f"{row[f'one_dof_reaction_time_ms_at_{p:g}hz']:.1f} ms" for p in PROBE_HZ)
            + ")."
        )
        if (row["min_foot_force_over_force"] < FOOT_FORCE_FLOOR
                and row["min_foot_force_f_hz"] > QUASI_STATIC_HZ):
            lines.append(
                f"{name}: at {row['min_foot_force_f_hz']:g} Hz the net foot force nearly "
                f"vanishes (|F_foot / F| = {row['min_foot_force_over_force']:.4f}: the ground's "
                "force change cancels the applied force). tau/F_foot is the response of the leg "
                "driven by the force on its foot, i.e. with the foot free vertically, and that "
                "leg resonates there: a finite link torque needs almost no net foot force, so "
                "the ratio is large and its phase jumps. It is a resonance of the ratio, not a "
                "large torque: tau/F_applied (the ground attached) stays moderate. The figure "
                f"keeps points with |F_foot / F| < {FOOT_FORCE_FLOOR:g} (above "
                f"{QUASI_STATIC_HZ:g} Hz) out of its axis scaling "
                "(open markers on the top edge, value written beside them).")
    for name, tried in searches.items():
        chosen = next(t for t in tried if t["stable"])
        failed = [t for t in tried if not t["stable"]]
        if failed:
            lines.append(
                f"{name}: the requested stiff setting Kp {requested[0]:g}, Kd {requested[1]:g} "
                "is not stable standing (kick decay ratio "
                f"{failed[0]['kick_decay_ratio']:.3g}, saturated {failed[0]['saturated']}); "
                f"stiffest stable candidate: Kp {chosen['position_stiffness']:g}, Kd "
                f"{chosen['position_damping']:g} (tried "
                + ", ".join(f"{t['position_stiffness']:g}" for t in tried) + ").")
        else:
            lines.append(f"{name}: Kp {chosen['position_stiffness']:g}, Kd "
                         f"{chosen['position_damping']:g} is stable standing (kick decay ratio "
                         f"{chosen['kick_decay_ratio']:.3g}).")
    lines.append("A lead (positive phase) gives a negative 'reaction time': the torque leads the "
                 "force there.")
    return lines


def table_markdown(summary: list[dict]) -> str:
    header = ["case", "Kh", "Kp", "Kd", "r (m)", "tau/F_foot at f_min / r",
              "peak abs(tau/F_foot) (m)", "at (Hz)"]
    for p in PROBE_HZ:
        header += [f"phase @ {p:g} Hz (deg)", f"reaction @ {p:g} Hz (ms)",
                   f"1-DOF reaction @ {p:g} Hz (ms)", f"abs(tau/F_applied) @ {p:g} Hz (m)"]
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    for row in summary:
        cells = [row["case"], f"{row['stiffness_N_m_per_rad']:g}", f"{row['position_stiffness']:g}",
                 f"{row['position_damping']:g}", f"{row['lever_arm_m']:.4f}",
                 f"{row['h_foot_lowest_over_lever_arm']:.3f}", f"{row['h_foot_peak_m']:.3f}",
                 f"{row['h_foot_peak_f_hz']:g}"]
        for p in PROBE_HZ:
            cells += [f"{row[f'h_foot_phase_deg_at_{p:g}hz']:.1f}",
                      f"{row[f'reaction_time_ms_at_{p:g}hz']:.2f}",
                      f"{row[f'one_dof_reaction_time_ms_at_{p:g}hz']:.2f}",
                      f"{row[f'h_applied_magnitude_m_at_{p:g}hz']:.4f}"]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def read_curves(path: Path) -> dict[str, dict[str, np.ndarray]]:
    curves: dict[str, dict[str, list[float]]] = {}
    with open(path, newline="", encoding="utf-8") as handle:
        for row in csv.DictReader(handle):
            curve = curves.setdefault(row["case"], {c: [] for c in CURVE_COLUMNS[1:]})
            for column in CURVE_COLUMNS[1:]:
                curve[column].append(float(row[column]))
    return {k: {c: np.asarray(v) for c, v in curve.items()} for k, curve in curves.items()}


def off_scale(curve: dict[str, np.ndarray]) -> np.ndarray:
    """The frequencies (mask) where tau / F_foot divides by a vanishing net foot force
    (|F_foot / F| < FOOT_FORCE_FLOOR above QUASI_STATIC_HZ, `notes`): left out of the figure's
    axis scaling."""
    return ((curve["foot_force_over_force_magnitude"] < FOOT_FORCE_FLOOR)
            & (curve["f_hz"] > QUASI_STATIC_HZ))


def draw(curves: dict[str, dict[str, np.ndarray]], labels: dict[str, str]):
    """The figure of `read_curves` data (a matplotlib Figure, not attached to pyplot)."""
    from matplotlib.figure import Figure

    figure = Figure(figsize=(12.0, 7.5), layout="constrained")
    axes = figure.subplots(2, 2, sharex=True)
    colours = {"compliant-impedance": "tab:blue", "compliant-stiff": "tab:cyan",
               "rigid-impedance": "tab:red", "rigid-stiff": "tab:orange"}
    drawn_model = set()
    masked = []  # (axis, f, value, colour, |F_foot/F|) of the off-scale points
    for name, curve in curves.items():
        colour = colours.get(name, "k")
        f = curve["f_hz"]
        for column, (prefix, title) in enumerate((
                ("h_foot", "tau / F_foot (net vertical force on the foot)"),
                ("h_applied", "tau / F_applied (force added at the foot, ground in parallel)"))):
            axis_mag, axis_phase = axes[0, column], axes[1, column]
            magnitude = curve[f"{prefix}_magnitude_m"].copy()
            phase = curve[f"{prefix}_phase_deg"].copy()
            if prefix == "h_foot":
                hidden = off_scale(curve)
                for k in np.flatnonzero(hidden):
                    masked.append((axis_mag, f[k], magnitude[k], colour,
                                   curve["foot_force_over_force_magnitude"][k]))
                    masked.append((axis_phase, f[k], phase[k], colour, math.nan))
                magnitude[hidden], phase[hidden] = np.nan, np.nan
            axis_mag.loglog(f, magnitude, "o-", color=colour, markersize=3,
                            label=labels.get(name, name))
            axis_phase.semilogx(f, phase, "o-", color=colour,
                                markersize=3, label=labels.get(name, name))
            axis_mag.set_title(title, fontsize="medium")
        transmission = name.split("-")[0]
        if transmission not in drawn_model:
            drawn_model.add(transmission)
            for axis, column in ((axes[0, 0], "one_dof_magnitude_m"),
                                 (axes[1, 0], "one_dof_phase_deg")):
                axis.plot(f, curve[column], "--", color=colour, linewidth=1.2,
                          label=f"1-DOF r T(s), {transmission} Kh")
    for axis, f, value, colour, ratio in masked:
        # The limits are those of the plotted (finite) points; the masked point sits on the edge.
        top = axis.get_ylim()[1]
        axis.plot([f], [top], marker="^" if value > top else "o", markerfacecolor="none",
                  markeredgecolor=colour, markersize=7, clip_on=False, linestyle="none")
        text = (f"{value:.3g} m off scale: |F_foot/F| = {ratio:.3f}" if math.isfinite(ratio)
                else f"{value:.0f} deg (off scale)")
        axis.annotate(text, xy=(f, top), xytext=(-6, -10), textcoords="offset points",
                      ha="right", va="top", fontsize="x-small", color=colour)
    for axis in axes[0]:
        axis.set_ylabel("|tau / F| (N m / N = m)")
    for axis in axes[1]:
        axis.set_ylabel("phase of tau / (F sign r) (deg, negative = lag)")
        axis.set_xlabel("excitation frequency (Hz)")
        for probe in PROBE_HZ:
            axis.axvline(probe, color="0.6", linestyle=":", linewidth=0.8)
    for axis in axes.ravel():
        axis.grid(True, which="both", linewidth=0.3)
    axes[0, 0].legend(fontsize="x-small", loc="upper left")
    axes[1, 1].legend(fontsize="x-small")
    title = ("Beyond the paper (cf. Figs. 3-5): the leg model's transmissibility, standing, "
             "vertical foot force -> link torque (stepped sine on the Drake model)")
    if masked:
        title += (f"\nopen markers: the net foot force vanishes (|F_foot/F| < "
                  f"{FOOT_FORCE_FLOOR:g}), tau/F_foot is a resonance of the ratio, kept out "
                  "of the axis scaling (notes)")
    figure.suptitle(title)
    return figure


def plot(out: Path) -> list[Path]:
    """Draws the figure from the saved curves CSV (and the labels from the JSON)."""
    curves = read_curves(out / f"{STEM}_curves.csv")
    meta = study.read_json(out / f"{STEM}.json")
    labels = {row["case"]: row["label"] for row in meta["table"]}
    return save_figure(draw(curves, labels), out, STEM, dpi=150)


def run(argv: Sequence[str] | None = None) -> dict[str, Path]:
    """Parses `argv`, runs the study and writes its results: {name: file written}."""
    parser = study.study_parser(
        __doc__, default_out="results/leg_transmissibility",
        quick_help="4 frequencies, shorter settle and windows, coarse stiff search",
        plot_only="redraw the figure from the data in --out", cases=CASE_NAMES)
    parser.add_argument("--frequencies", type=float, nargs="+", default=None, metavar="HZ",
                        help="excitation frequencies, Hz (default: 17 from 1 to 60 Hz; "
                             "--quick: 1 3 10 30)")
    parser.add_argument("--amplitude", type=float, default=2.0,
                        help="foot force amplitude F0, N (default 2)")
    parser.add_argument("--settle", type=float, default=None,
                        help="standing settle time, s (default 1.5; --quick 1.0)")
    parser.add_argument("--stiff-kp", type=float, default=20000.0,
                        help="requested stiff Kp, N m/rad")
    parser.add_argument("--stiff-kd", type=float, default=200.0,
                        help="requested stiff Kd, N m s/rad")
    parser.add_argument("--stiff-candidates", type=float, nargs="+", default=None, metavar="KP",
                        help="fallback Kp values (Kd = Kp/100) tried in order if the requested "
                             "stiff setting is unstable")
    args = parser.parse_args(argv)
    out = args.out
    out.mkdir(parents=True, exist_ok=True)
    if args.plot_only:
        return {path.suffix.lstrip("."): path for path in plot(out)}
    measured = measure(args)
    results = measured["results"]
    curves = curve_rows(results)
    summary = summary_rows(results)
    words = notes(summary, measured["searches"], (args.stiff_kp, args.stiff_kd))
    paths = {"curves_csv": out / f"{STEM}_curves.csv", "table_csv": out / f"{STEM}_table.csv",
             "json": out / f"{STEM}.json", "table_md": out / f"{STEM}_table.md"}
    study.write_rows_csv(paths["curves_csv"], curves, CURVE_COLUMNS)
    study.write_rows_csv(paths["table_csv"], summary)
    standing = {
        response.case.name: dict(
            positions=[float(x) for x in response.standing.positions],
            jacobian=[float(x) for x in response.standing.jacobian],
            jacobian_closed_form=[float(x) for x in response.standing.jacobian_closed_form],
            link_torque_N_m=response.standing.link_torque,
            grf_N=[float(x) for x in response.standing.grf],
            max_speed=response.standing.max_speed,
        ) for response, _, _ in results}
    atomic_write_json(paths["json"], dict(
        title="Transmissibility of the leg model (simulated, standing), vertical foot force -> "
              "link torque",
        parameters=dict(frequencies_hz=measured["frequencies"], amplitude_N=args.amplitude,
                        settle_s=measured["settle_s"], stepping=measured["stepping"],
                        stiff_requested=[args.stiff_kp, args.stiff_kd],
                        stiff_candidates=measured["candidates"], quick=bool(args.quick),
                        jacobian="fixed at the standing configuration"),
        units=dict(h="m (N m of link torque per N of vertical foot force)",
                   phase="deg of tau / (F sign r), unwrapped; negative = lag",
                   reaction_time="ms = -phase / (360 deg f)"),
        standing=standing,
        stiff_search=measured["searches"],
        table=[{k: study.finite_or_text(v) for k, v in row.items()} for row in summary],
        notes=words, wall_time_s=measured["wall_time"],
    ))
    title = ("Transmissibility of the leg model (simulated, standing), vertical foot force -> "
             "link torque")
    atomic_write_text(paths["table_md"], f"# {title}\n\n" + table_markdown(summary) + "\n"
                      + "".join(f"- {line}\n" for line in words))
    paths["png"], paths["svg"] = plot(out)
    print(paths["table_md"].read_text(encoding="utf-8"))
    print(f"measured in {measured['wall_time']:.1f} s")
    study.print_written(paths)
    return paths


def main(argv: Sequence[str] | None = None) -> int:
    """Runs the study (options: ``--help``); the exit code, 0 on success."""
    run(argv)
    return 0


if __name__ == "__main__":
    sys.exit(main())
