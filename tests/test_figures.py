"""The report's figures and their generated sentences (issue 19, section 7): each test reads the
plotted data or the generated text, never the picture."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from drake_hopleg.analysis.bode_plots import (
    SweepCase,
    plot_bode,
    read_curves_csv,
    write_sweep_study,
)
from drake_hopleg.analysis.transmissibility import MassSpringDamper, frequency_grid_hz
from drake_hopleg.reproduce import sentences, summary


def test_from_to_says_unchanged_at_the_printed_precision() -> None:
    assert sentences.from_to(8.7412, 8.7399, fmt=".1f", unit=" dB") == "unchanged at 8.7 dB"
    assert sentences.from_to(4.9, 34.33, fmt=".1f", unit=" Hz") == "from 4.9 to 34.3 Hz"
    # 8.74 and 8.76 differ at one decimal: the sentence must show both ends.
    assert sentences.from_to(8.74, 8.76, fmt=".1f") == "from 8.7 to 8.8"


def _sweep(tmp_path: Path, stage: str, cases: list[SweepCase]) -> Path:
    stem = {"fig3": "fig3_stiffness_transmissibility", "fig4": "fig4_damping_transmissibility"}
    write_sweep_study(cases, out_dir=tmp_path / stage, stem=stem[stage], title=stage,
                      f_hz=frequency_grid_hz(0.1, 1000.0, points_per_decade=20),
                      parameters={})
    return tmp_path


def test_fig3_sentence_says_the_peak_is_unchanged(tmp_path: Path) -> None:
    # At fixed zeta the resonance peak |T| depends on zeta only: 8.7 dB for every k.
    cases = [SweepCase(f"k = {k:g}", MassSpringDamper.from_damping_ratio(m=1.0, k=k, zeta=0.2))
             for k in (1000.0, 50000.0)]
    text = " ".join(summary.section_notes("fig3", _sweep(tmp_path, "fig3", cases)))
    assert "peak unchanged at 8.7 dB" in text
    assert "8.7 to 8.7" not in text
    assert "moves the resonance from 4.9 to 34.3 Hz" in text


def test_fig4_sentence_says_the_crossover_is_unchanged(tmp_path: Path) -> None:
    # The crossover sqrt(2) fn = sqrt(2) sqrt(2000)/(2 pi) = 10.07 Hz whatever zeta.
    cases = [SweepCase(f"zeta = {z:g}",
                       MassSpringDamper.from_damping_ratio(m=1.0, k=2000.0, zeta=z))
             for z in (0.1, 2.0)]
    text = " ".join(summary.section_notes("fig4", _sweep(tmp_path, "fig4", cases)))
    assert "leaves the crossover |T| = 1 unchanged at 10.1 Hz" in text
    assert "10.1 to 10.1" not in text
    assert "peak from 14.2 to" in text


def test_bode_probe_lines_are_labelled(tmp_path: Path) -> None:
    cases = [SweepCase("k = 1000", MassSpringDamper.from_damping_ratio(m=1.0, k=1e3, zeta=0.2))]
    _sweep(tmp_path, "fig3", cases)
    curves = read_curves_csv(tmp_path / "fig3" / "fig3_stiffness_transmissibility_curves.csv")
    figure = plot_bode(curves, title="t", probe_frequencies_hz=(10.0, 30.0))
    labels = {text.get_text(): text.xy[0] for axis in figure.axes for text in axis.texts}
    assert labels == {"10 Hz": pytest.approx(10.0), "30 Hz": pytest.approx(30.0)}


def _leg_study():
    import importlib

    return importlib.import_module("drake_hopleg.studies.leg_transmissibility")


def _leg_curve(f: np.ndarray, ratio: np.ndarray, h_foot: np.ndarray) -> dict[str, np.ndarray]:
    curve = {column: np.zeros_like(f) for column in _leg_study().CURVE_COLUMNS[1:]}
    curve.update(f_hz=f, foot_force_over_force_magnitude=ratio, h_foot_magnitude_m=h_foot,
                 h_applied_magnitude_m=np.full_like(f, 0.1), one_dof_magnitude_m=0.25 + 0 * f)
    return curve


def test_leg_transmissibility_masks_the_vanishing_foot_force() -> None:
    leg = _leg_study()
    f = np.array([1.0, 10.0, 30.0, 60.0])
    # 1 Hz: the ground takes the force statically (ratio 0.017) and tau/F_foot is the lever
    # arm: plotted. 60 Hz: the net foot force vanishes (0.007), the ratio is 16.9 m: masked.
    rigid = _leg_curve(f, np.array([0.017, 0.46, 0.44, 0.007]),
                       np.array([0.23, 0.24, 0.21, 16.9]))
    assert leg.off_scale(rigid).tolist() == [False, False, False, True]
    figure = leg.draw({"rigid-impedance": rigid}, {"rigid-impedance": "rigid"})
    magnitude_axis = figure.axes[0]
    plotted = magnitude_axis.lines[0].get_ydata()
    assert plotted[0] == pytest.approx(0.23) and np.isnan(plotted[3])
    assert magnitude_axis.get_ylim()[1] < 2.0  # the axis is scaled by the 0.2-0.3 m points
    texts = [t.get_text() for t in magnitude_axis.texts]
    assert any("16.9 m off scale" in t and "0.007" in t for t in texts)


def test_leg_transmissibility_note_explains_the_spike() -> None:
    leg = _leg_study()
    row = dict(case="rigid-impedance", standing_knee_angle_deg=90.8,
               standing_link_torque_N_m=-27.4, lever_arm_m=-0.2549, lowest_f_hz=1.0,
               h_foot_lowest_re_m=-0.2276, h_foot_lowest_over_lever_arm=0.893,
               mass_fraction_above_knee=0.921, h_applied_lowest_m=0.0038,
               grf_over_force_lowest_re=-1.016, h_foot_peak_m=16.9, h_foot_peak_f_hz=60.0,
               one_dof_fn_hz=52.1, min_foot_force_over_force=0.0067, min_foot_force_f_hz=60.0,
               **{f"{name}_at_{p:g}hz": 1.0 for p in leg.PROBE_HZ
                  for name in ("reaction_time_ms", "one_dof_reaction_time_ms")})
    text = " ".join(leg.notes([row], {}, (20000.0, 200.0)))
    assert "at 60 Hz the net foot force nearly vanishes (|F_foot / F| = 0.0067" in text
    assert "foot free vertically" in text and "out of its axis scaling" in text


def _covered_by_legend(axis, x: float, y: float) -> bool:
    """Whether the axis' legend box covers the data point (x, y) once the figure is drawn."""
    axis.figure.canvas.draw()
    box = axis.get_legend().get_window_extent()
    return bool(box.contains(*axis.transData.transform((x, y))))


def test_impact_detection_legend_leaves_the_release_marker_visible() -> None:
    import importlib

    detection = importlib.import_module("drake_hopleg.studies.impact_detection")
    t = np.linspace(0.0, 0.25, 251)
    after = np.clip(t - 0.143, 0.0, None)
    data, grounds = {}, []
    for label in ("ground", "pad"):
        data.update({f"{label}_time": t, f"{label}_knee_velocity": after,
                     f"{label}_deflection_torque": -after, f"{label}_link_torque": -after,
                     f"{label}_grf_normal": 1e4 * after})
        grounds.append(dict(label=label, contact_detection=0.145, torque_detection=0.147,
                            free_fall_prediction=0.143, impact_time=0.143, lead=0.002,
                            ground_stiffness=3e4, ground_damping=1e3))
    figure = detection.draw(dict(grounds=grounds, drop_height=0.1, case="compliant"), data)
    for axis in figure.axes:
        for x_ms in (0.0, 145.0, 147.0):  # release, contact and torque detections, y = 0
            assert not _covered_by_legend(axis, x_ms, 0.0), x_ms


def _fig7_study():
    import importlib

    return importlib.import_module("drake_hopleg.studies.fig7_learning_convergence")


def test_best_tau_so_far_follows_the_best_reward_and_skips_failures() -> None:
    fig7 = _fig7_study()
    scale = 1e-3  # the paper's reward r = exp(-0.001 tau*)
    tau = np.array([np.nan, 240.0, 250.0, 190.0, np.nan, 200.0])
    failed = np.array([True, False, False, False, True, False])
    reward = np.where(failed, 0.0, np.exp(-scale * np.nan_to_num(tau)))
    best = fig7.best_tau_so_far(reward, failed, tau)
    assert np.isnan(best[0])  # nothing but a failure yet
    assert best[1:].tolist() == [240.0, 240.0, 190.0, 190.0, 190.0]


def test_fig7_comparison_curves_all_reach_the_last_trial(tmp_path: Path) -> None:
    import csv

    fig7 = _fig7_study()
    rng = np.random.default_rng(0)
    rows = []
    for method in fig7.METHODS:
        for seed in range(2):
            for trial in range(200):
                failed = bool(rng.random() < 0.1)
                tau = float(rng.uniform(187.0, 245.0))
                rows.append(dict(part="comparison", case="rigid", optimizer=method, seed=seed,
                                 trial=trial, reward=0.0 if failed else np.exp(-1e-3 * tau),
                                 failed="true" if failed else "false",
                                 tau_max=math.nan if failed else tau))
    path = tmp_path / "fig7_trials.csv"
    with open(path, "w", newline="", encoding="utf-8") as handle:
        writer = csv.DictWriter(handle, fieldnames=fig7.COLUMNS, restval="0")
        writer.writeheader()
        writer.writerows(rows)
    curves = fig7.comparison_curves(fig7._load(path))
    assert set(curves) == set(fig7.METHODS)
    figure = fig7.draw_comparison(curves, drive="test drive")
    medians = [line for line in figure.axes[0].lines if line.get_linestyle() != "None"]
    assert len(medians) == len(fig7.METHODS)
    for line in medians:
        x, y = line.get_xdata(), line.get_ydata()
        assert x[-1] == 200 and np.isfinite(y[-1])  # every curve reaches trial 200
        assert 187.0 <= y[-1] < 200.0  # tau* in N m, not a reward
    labels = [t.get_text() for t in figure.legends[0].get_texts()]
    assert all("at trial 200" in label for label in labels)


def test_fig7_note_states_tau_star_in_newton_metres(tmp_path: Path) -> None:
    import json

    (tmp_path / "fig7").mkdir()
    runs = [dict(part="comparison", optimizer=name, best=dict(reward=math.exp(-1e-3 * tau),
                                                              tau_max=tau))
            for name, tau in (("rlpf", 187.7), ("rlpf", 188.1), ("random", 190.1),
                              ("power", 187.9), ("cmaes", 187.8))]
    (tmp_path / "fig7" / "fig7_runs.json").write_text(json.dumps(dict(runs=runs)))
    text = " ".join(summary.section_notes("fig7", tmp_path))
    assert "rlpf 187.9 N m, random 190.1 N m, power 187.9 N m, cmaes 187.8 N m" in text
    assert "0.82" not in text  # no reward differences in the sentence


def test_drive_current_legend_leaves_the_clamp_band_clear() -> None:
    import importlib

    from drake_hopleg.scenario import CASES, load_scenario
    from drake_hopleg.trial.safety import DRIVES

    drive = importlib.import_module("drake_hopleg.studies.drive_limits")
    configs = {(case, d.name): d.applied_to(load_scenario(case)) for case in CASES
               for d in DRIVES}
    t = np.linspace(0.0, 0.3, 301)
    # A current that sits on the clamp at -17.9 A from 150 to 200 ms (the band the old legend
    # covered, lower right).
    clamped = np.where((t > 0.15) & (t < 0.2), -17.9, -5.0 * np.sin(20 * t))
    landings = [dict(case=case, drive=d.name, reflex=name, series=dict(time=t, current=clamped))
                for case in CASES for d in DRIVES for name in ("no reflex", "Fig. 7 reflex")]
    figure = drive.draw(landings, configs)
    assert all(axis.get_legend() is None for axis in figure.axes)
    (legend,) = figure.legends
    figure.canvas.draw()
    box = legend.get_window_extent()
    for axis in figure.axes:
        assert not box.overlaps(axis.get_window_extent())
    # One colour per reflex, the same in every panel.
    colours = {(line.get_label(), line.get_color()) for axis in figure.axes
               for line in axis.lines if not line.get_label().startswith(("_", "current"))}
    assert len(colours) == 2
    assert [t.get_text() for t in legend.get_texts()] == ["no reflex", "Fig. 7 reflex",
                                                          "current limit"]


def test_delays_figure_draws_every_failed_trial(tmp_path: Path, monkeypatch) -> None:
    import importlib

    from drake_hopleg.cli import study

    delays = importlib.import_module("drake_hopleg.studies.sensor_actuator_delays")
    captured = []
    monkeypatch.setattr(study, "finish_figure",
                        lambda fig, out, stem, **kw: captured.append(fig) or [])
    rows = []
    for kind in delays.KINDS:
        for delay in (0.0, 10.0, 20.0):
            failed = delay == 20.0
            rows.append(dict(case="compliant", kind=kind, delay_ms=delay,
                             tau_fixed=None if failed else 110.0 + delay,
                             failed_fixed=failed, tau_none=180.0 if kind == "sensing" else 250.0,
                             failed_none=failed and kind == "actuation",
                             tau_relearned=None))
    delays.plot(dict(cases=["compliant"], rows=rows, link_torque_limit=123.0), tmp_path)
    (figure,) = captured
    sensing, actuation = figure.axes

    def failures(axis):
        return [(line.get_xdata()[0], line.get_ydata()[0]) for line in axis.lines
                if line.get_marker() == "x"]
    # The failed fixed-reflex trial has no tau*: drawn near the top edge (y = 0.98 in axes units);
    # the failed no-reflex trial at its tau* (250 N m).
    assert failures(sensing) == [(20.0, 0.98)]
    assert sorted(failures(actuation)) == [(20.0, 0.98), (20.0, 250.0)]
    assert "compliant, failed trial" in [t.get_text()
                                         for t in actuation.get_legend().get_texts()]


def test_robust_heldout_draws_the_link_limit_and_names_the_drive(tmp_path: Path,
                                                                   monkeypatch) -> None:
    from drake_hopleg import results as results_module
    from drake_hopleg.robust import stage
    from drake_hopleg.trial.safety import ANSWER_DRIVE

    captured = []
    monkeypatch.setattr(results_module, "save_figure",
                        lambda fig, out, stem, **kw: captured.append(fig) or [])
    outcome = {name: dict(tau_max=100.0 + 10 * k, failed=False)
               for k, name in enumerate(stage.HELDOUT_STRATEGIES)}
    data = dict(heldout_outcomes={"compliant": [outcome, outcome]},
                envelope_heights={"compliant": [{"none": dict(safe_height=0.08)}]},
                envelope={"compliant": {"strategies": {"none": {}}}})
    stage.plot_results(tmp_path, data)
    (figure,) = captured
    left = figure.axes[0]
    limits = [line for line in left.lines if line.get_label().startswith("link torque limit")]
    assert len(limits) == 1 and limits[0].get_ydata()[0] == pytest.approx(123.0)
    assert "123 N m" in limits[0].get_label()
    assert ANSWER_DRIVE.name in figure._suptitle.get_text()


def test_diagram_overview_shows_the_paper_blocks_with_named_ports() -> None:
    from drake_hopleg.diagram import make_drop_diagram
    from drake_hopleg.reproduce.builtins import OVERVIEW_BLOCKS, overview_dot
    from drake_hopleg.scenario import load_scenario

    diagram, _ = make_drop_diagram(load_scenario("compliant"))
    text = overview_dot(diagram)
    for name in OVERVIEW_BLOCKS:
        assert f"  {name} [label=<" in text
    # The signal path of the paper's Fig. 2, port to port, and a selector drawn as its edge.
    for edge in ("reflex:out_knee_reference_offset:e -> impedance_controller:in_knee_reference_"
                 "offset:w", "impedance_controller:out_voltage:e -> dc_motor:in_voltage:w",
                 "transmission_torques:out_link_torque:e -> plant:in_actuation:w",
                 'plant:out_state:e -> impedance_controller:in_knee_state:w [label="knee_state"'):
        assert edge in text, edge
    # What the full graph has and the overview leaves out.
    for hidden in ("scene_graph", "drop_recorder", "_selector", "geometry_pose"):
        assert hidden not in text


def test_report_draws_the_overview_and_links_the_full_graph(tmp_path: Path) -> None:
    from drake_hopleg.reproduce.report import diagram_section

    full = tmp_path / "drop_diagram.svg"
    full.write_text('<svg width="4071pt" height="694pt" viewBox="0 0 4071 694"></svg>')
    overview = tmp_path / "drop_overview.svg"
    overview.write_text('<svg width="1539pt" height="482pt"></svg>')
    text = "\n".join(diagram_section({full: "diagram/drop_diagram.svg",
                                      overview: "diagram/drop_overview.svg"}))
    assert "![drop diagram overview](diagram/drop_overview.svg)" in text
    assert "4071 x 694 pt): [drop_diagram.svg](diagram/drop_diagram.svg)" in text
    assert "![drop diagram](diagram/drop_diagram.svg)" not in text


def test_foot_sentence_says_where_the_foot_went_and_whether_it_matters() -> None:
    landing = dict(foot_slip=0.049, ground_slip=0.0014, peak_tangential_grf=1325.0,
                   peak_friction_ratio=1.0, sliding_time=0.001, peak_link_torque=187.5,
                   foot_held=dict(friction=10.0, peak_link_torque=187.6))
    text = sentences.foot_sentence("rigid", "best", landing)
    assert "rigid, with the reflex: after the impact the foot moves up to 4.9 cm along x" in text
    assert "in contact 1.4 mm (the rest in the air" in text
    assert "peaks at 1325 N and |F_t| / (mu F_n) at 1.00, on the cone (sliding) for 1 ms" in text
    assert "tau* is 187.6 N m (+0.1): the slip does not matter" in text
    landing["foot_held"]["peak_link_torque"] = 195.0
    landing["sliding_time"] = 0.0
    text = sentences.foot_sentence("rigid", "none", landing)
    assert "never on the cone" in text and "(+7.5): the slip matters." in text


def test_prediction_note_says_both_legs(tmp_path: Path) -> None:
    import json

    rows = []
    for case, timed, contact in (
            ("compliant", (143.0, 110.0, 103.0, 108.0, 133.0), (121.0, 118.0, 103.0, 110.0, 115.0)),
            ("rigid", (240.0, 225.0, 220.4, 222.0, 239.0), (221.0, 220.5, 220.4, 220.4, 221.0))):
        for shift, t, c in zip((-20.0, -7.0, 0.0, 7.0, 20.0), timed, contact, strict=True):
            rows.append(dict(case=case, shift_ms=shift, tau_timed=t, tau_learned_contact=c,
                             tau_no_reflex=180.0 if case == "compliant" else 247.0,
                             failed_timed=False, failed_learned_contact=False))
    (tmp_path / "prediction").mkdir()
    (tmp_path / "prediction" / "prediction_robustness.json").write_text(json.dumps(dict(
        rows=rows, cases={c: dict(link_torque_limit=123.0) for c in ("compliant", "rigid")})))
    compliant, rigid = summary.section_notes("prediction", tmp_path)
    assert compliant.startswith("compliant: the learned timed reflex gives tau* 143 at -20")
    assert "goes unsafe (above the 123 N m link limit) at -20 ms and +20 ms (143 and 133 N m)" \
        in compliant
    assert "the contact-triggered reflex stays <= 121 N m (inside the limit)" in compliant
    assert rigid.startswith("rigid:") and "above the 123 N m link limit already at the" \
        in rigid


def test_cannot_say_names_the_unmeasured_numbers_and_the_robustness_study() -> None:
    text = sentences.cannot_say()
    assert text.startswith(sentences.CANNOT_SAY)
    for part in ("N = 160 (", "D_h = 5 N m s/rad (", "Kp = 1000/2000 N m/rad (",
                 "Kd = 10 N m s/rad", "the current limit = 17.9 A",
                 "the link-torque limit = 123 N m (the CSD-25-160's limit for repeated peak torque",
                 "momentary rating"):
        assert part in text, part
    # What the robustness study samples is read from its uncertainty model, not typed.
    assert "`hopleg robust`" in text and "samples D_h; N, Kp," in text
    assert text in summary.summary_markdown({})
