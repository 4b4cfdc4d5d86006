"""The report's figures and their generated sentences (issue 19, section 7): each test reads the
plotted data or the generated text, never the picture."""

from __future__ import annotations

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
from drake_hopleg.reproduce import summary


def test_from_to_says_unchanged_at_the_printed_precision() -> None:
    assert summary.from_to(8.7412, 8.7399, fmt=".1f", unit=" dB") == "unchanged at 8.7 dB"
    assert summary.from_to(4.9, 34.33, fmt=".1f", unit=" Hz") == "from 4.9 to 34.3 Hz"
    # 8.74 and 8.76 differ at one decimal: the sentence must show both ends.
    assert summary.from_to(8.74, 8.76, fmt=".1f") == "from 8.7 to 8.8"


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
