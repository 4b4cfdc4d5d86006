"""The report's figures and their generated sentences (issue 19, section 7): each test reads the
plotted data or the generated text, never the picture."""

from __future__ import annotations

from pathlib import Path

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
