"""Closed-form tests of the transmissibility T(s) = (b s + k)/(m s^2 + b s + k) and its studies."""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path

import numpy as np
import pytest
from hopleg_test_support import load_study
from scipy import optimize

from drake_hopleg.analysis.bode_plots import (
    phase_column,
    reaction_time_column,
    read_curves_csv,
    read_table_csv,
)
from drake_hopleg.analysis.transmissibility import (
    MassSpringDamper,
    frequency_grid_hz,
    reaction_time,
    reaction_time_at,
    time_delay_from_phase,
)

ZETAS = [0.01, 0.05, 0.1, 0.2, 0.5, 0.707, 1.0, 2.0, 5.0]
STUDIES = Path(__file__).resolve().parents[1] / "studies"


def closed_form_T(m: float, k: float, b: float, w: float) -> complex:
    """T(jw) evaluated directly from eq. (5), independent of scipy."""
    s = 1j * w
    return (b * s + k) / (m * s**2 + b * s + k)


def closed_form_phase_deg(m: float, k: float, b: float, w: float) -> float:
    """Phase of T(jw) from atan2 of numerator and denominator, degrees (in (-180, 0] here)."""
    return math.degrees(math.atan2(b * w, k) - math.atan2(b * w, k - m * w**2))


# --- construction and modal quantities ------------------------------------------------------------


def test_from_damping_ratio_round_trip() -> None:
    system = MassSpringDamper.from_damping_ratio(m=2.0, k=800.0, zeta=0.3)
    assert system.b == pytest.approx(2 * 0.3 * math.sqrt(800.0 * 2.0))
    assert system.damping_ratio == pytest.approx(0.3)
    assert system.natural_frequency_rad_s == pytest.approx(20.0)
    assert system.natural_frequency_hz == pytest.approx(20.0 / (2 * math.pi))


def test_dataclass_is_frozen_and_stores_floats() -> None:
    system = MassSpringDamper(m=1, k=1000, b=3)
    assert isinstance(system.k, float)
    with pytest.raises(AttributeError):
        system.k = 5.0  # type: ignore[misc]


def test_transfer_function_coefficients() -> None:
    tf = MassSpringDamper(m=1.5, k=900.0, b=7.0).transfer_function()
    # scipy normalises to a monic denominator: compare num / den[0] and den / den[0].
    np.testing.assert_allclose(np.asarray(tf.num) * 1.5 / tf.den[0], [7.0, 900.0])
    np.testing.assert_allclose(np.asarray(tf.den) * 1.5 / tf.den[0], [1.5, 7.0, 900.0])


# --- closed-form frequency response ---------------------------------------------------------------


@pytest.mark.parametrize("zeta", ZETAS)
@pytest.mark.parametrize("k", [1000.0, 2000.0, 50000.0])
def test_unit_magnitude_at_sqrt2_wn(zeta: float, k: float) -> None:
    system = MassSpringDamper.from_damping_ratio(m=1.0, k=k, zeta=zeta)
    f_cross = math.sqrt(2.0) * system.natural_frequency_hz
    assert system.crossover_frequency_hz == pytest.approx(f_cross, rel=1e-12)
    assert system.magnitude([f_cross])[0] == pytest.approx(1.0, rel=1e-9)
    # Amplification just below the crossover, attenuation just above it.
    below, above = system.magnitude([0.99 * f_cross, 1.01 * f_cross])
    assert below > 1.0 > above


@pytest.mark.parametrize("zeta", ZETAS)
def test_unit_gain_and_zero_phase_at_low_frequency(zeta: float) -> None:
    system = MassSpringDamper.from_damping_ratio(m=1.0, k=1000.0, zeta=zeta)
    response = system.frequency_response([1e-6])
    assert response.magnitude[0] == pytest.approx(1.0, abs=1e-9)
    assert response.magnitude_db[0] == pytest.approx(0.0, abs=1e-7)
    assert response.phase_deg[0] == pytest.approx(0.0, abs=1e-4)
    assert abs(closed_form_T(1.0, 1000.0, system.b, 0.0)) == 1.0


@pytest.mark.parametrize("zeta", ZETAS)
def test_response_at_natural_frequency(zeta: float) -> None:
    # T(j wn) = (k + j b wn) / (j b wn) = 1 - j k / (b wn) = 1 - j / (2 zeta), as b wn = 2 zeta k.
    m, k = 1.0, 2000.0
    system = MassSpringDamper.from_damping_ratio(m=m, k=k, zeta=zeta)
    wn = system.natural_frequency_rad_s
    exact = 1 - 1j / (2 * zeta)
    assert closed_form_T(m, k, system.b, wn) == pytest.approx(exact, rel=1e-12)
    response = system.frequency_response([system.natural_frequency_hz])
    magnitude_exact = math.sqrt(1 + 4 * zeta**2) / (2 * zeta)
    phase_exact_deg = -math.degrees(math.atan(1 / (2 * zeta)))
    assert response.magnitude[0] == pytest.approx(magnitude_exact, rel=1e-9)
    assert response.phase_deg[0] == pytest.approx(phase_exact_deg, abs=1e-7)
    assert response.response[0] == pytest.approx(exact, rel=1e-9)


def test_scipy_response_matches_eq5_on_a_grid() -> None:
    m, k, zeta = 1.0, 5000.0, 0.35
    system = MassSpringDamper.from_damping_ratio(m=m, k=k, zeta=zeta)
    f_hz = frequency_grid_hz(0.01, 1e4, points_per_decade=50)
    response = system.frequency_response(f_hz)
    expected = np.array([closed_form_T(m, k, system.b, 2 * math.pi * f) for f in f_hz])
    np.testing.assert_allclose(response.response, expected, rtol=1e-9)
    np.testing.assert_allclose(response.magnitude_db, 20 * np.log10(np.abs(expected)), atol=1e-8)
    expected_phase = [closed_form_phase_deg(m, k, system.b, 2 * math.pi * f) for f in f_hz]
    np.testing.assert_allclose(response.phase_deg, expected_phase, atol=1e-7)
    np.testing.assert_allclose(response.phase_lag_deg, -response.phase_deg)
    np.testing.assert_allclose(system.magnitude(f_hz), response.magnitude)
    np.testing.assert_allclose(system.magnitude_db(f_hz), response.magnitude_db)
    np.testing.assert_allclose(system.phase_deg(f_hz), response.phase_deg)


@pytest.mark.parametrize("zeta", [0.05, 0.2, 1.0, 2.0])
def test_phase_is_a_lag_tending_to_minus_90(zeta: float) -> None:
    system = MassSpringDamper.from_damping_ratio(m=1.0, k=1000.0, zeta=zeta)
    phase = system.phase_deg(frequency_grid_hz(0.01, 1e5, points_per_decade=100))
    assert np.all(phase < 0.0)
    assert np.all(phase > -180.0)
    assert phase[-1] == pytest.approx(-90.0, abs=0.5)


@pytest.mark.parametrize("zeta", [0.1, 0.2, 1.0, 2.0])
def test_high_frequency_slope_is_minus_20_db_per_decade(zeta: float) -> None:
    system = MassSpringDamper.from_damping_ratio(m=1.0, k=1000.0, zeta=zeta)
    f_high = 1e3 * system.natural_frequency_hz
    low, high = system.magnitude_db([f_high, 10 * f_high])
    assert high - low == pytest.approx(-20.0, abs=0.01)
    # and the asymptote itself: |T| -> b / (m w)
    assert system.magnitude([f_high])[0] == pytest.approx(
        system.b / (system.m * 2 * math.pi * f_high), rel=1e-4
    )


# --- resonance peak -------------------------------------------------------------------------------


def test_resonance_peak_of_the_zeta_01_curve() -> None:
    zeta = 0.1
    system = MassSpringDamper.from_damping_ratio(m=1.0, k=2000.0, zeta=zeta)
    wn = system.natural_frequency_rad_s
    w_p = wn * math.sqrt(math.sqrt(1 + 8 * zeta**2) - 1) / (2 * zeta)
    r2 = (w_p / wn) ** 2
    peak_exact = math.sqrt((1 + 4 * zeta**2 * r2) / ((1 - r2) ** 2 + 4 * zeta**2 * r2))
    peak = system.resonance_peak()
    assert peak.frequency_rad_s == pytest.approx(w_p, rel=1e-12)
    assert peak.frequency_hz == pytest.approx(w_p / (2 * math.pi), rel=1e-12)
    assert peak.magnitude == pytest.approx(peak_exact, rel=1e-12)
    assert peak.magnitude_db == pytest.approx(20 * math.log10(peak_exact), rel=1e-12)
    # numerically: the maximum of the scipy response on a dense grid around wn
    f_hz = np.linspace(0.5, 1.5, 200001) * system.natural_frequency_hz
    magnitude = system.magnitude(f_hz)
    i = int(np.argmax(magnitude))
    assert f_hz[i] == pytest.approx(peak.frequency_hz, rel=1e-5)
    assert magnitude[i] == pytest.approx(peak.magnitude, rel=1e-9)
    assert peak.magnitude == pytest.approx(5.123, abs=1e-3)


@pytest.mark.parametrize("zeta", ZETAS)
def test_resonance_peak_matches_numerical_maximisation(zeta: float) -> None:
    system = MassSpringDamper.from_damping_ratio(m=1.0, k=1000.0, zeta=zeta)
    fn = system.natural_frequency_hz
    result = optimize.minimize_scalar(
        lambda f: -system.magnitude([f])[0],
        bounds=(1e-3 * fn, math.sqrt(2) * fn),
        method="bounded",
        options={"xatol": 1e-10 * fn},
    )
    peak = system.resonance_peak()
    assert -result.fun == pytest.approx(peak.magnitude, rel=1e-9)
    assert result.x == pytest.approx(peak.frequency_hz, rel=1e-4)
    assert peak.frequency_rad_s < system.natural_frequency_rad_s
    assert peak.magnitude > 1.0


def test_undamped_peak_is_infinite_at_wn() -> None:
    peak = MassSpringDamper(m=1.0, k=1000.0, b=0.0).resonance_peak()
    assert peak.frequency_rad_s == pytest.approx(math.sqrt(1000.0))
    assert math.isinf(peak.magnitude)


# --- reaction time --------------------------------------------------------------------------------


def test_reaction_time_formula_and_paper_slip() -> None:
    assert reaction_time(120.0, 10.0) == pytest.approx(1 / 30)  # 33.3 ms, not 333 ms
    assert reaction_time(360.0, 1.0) == pytest.approx(1.0)
    assert reaction_time(0.0, 5.0) == 0.0
    assert time_delay_from_phase is reaction_time


def test_reaction_time_for_k1000_zeta02_at_10hz() -> None:
    m, k, zeta, f = 1.0, 1000.0, 0.2, 10.0
    b = 2 * zeta * math.sqrt(k * m)
    w = 2 * math.pi * f
    phase_deg = math.degrees(math.atan2(b * w, k) - math.atan2(b * w, k - m * w**2))
    expected = -phase_deg / (360.0 * f)
    system = MassSpringDamper.from_damping_ratio(m=m, k=k, zeta=zeta)
    assert reaction_time_at(system, f) == pytest.approx(expected, abs=1e-3)
    assert reaction_time_at(system, f) == pytest.approx(expected, rel=1e-9)
    # the paper's "about 120 degrees": 126.4 deg, i.e. 35.1 ms (33.3 ms at the paper's 120 deg)
    assert -phase_deg == pytest.approx(126.4, abs=0.05)
    assert 1e3 * expected == pytest.approx(35.1, abs=0.05)


def test_softer_spring_buys_more_time_at_10hz() -> None:
    times = [
        reaction_time_at(MassSpringDamper.from_damping_ratio(m=1.0, k=k, zeta=0.2), 10.0)
        for k in (1000.0, 2000.0, 5000.0, 10000.0, 50000.0)
    ]
    assert times == sorted(times, reverse=True)


# --- bad input ------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"m": 0.0, "k": 1000.0, "b": 1.0}, "m"),
        ({"m": -1.0, "k": 1000.0, "b": 1.0}, "m"),
        ({"m": 1.0, "k": -1.0, "b": 1.0}, "k"),
        ({"m": 1.0, "k": 0.0, "b": 1.0}, "k"),
        ({"m": 1.0, "k": 1000.0, "b": -0.1}, "b"),
        ({"m": float("nan"), "k": 1000.0, "b": 1.0}, "m"),
        ({"m": 1.0, "k": float("inf"), "b": 1.0}, "k"),
        ({"m": 1.0, "k": 1000.0, "b": float("nan")}, "b"),
        ({"m": 1.0, "k": "stiff", "b": 1.0}, "k"),
    ],
)
def test_bad_parameters_name_the_field(kwargs: dict, field: str) -> None:
    with pytest.raises(ValueError, match=rf"^{field} must"):
        MassSpringDamper(**kwargs)


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"m": 1.0, "k": 1000.0, "zeta": -0.2}, "zeta"),
        ({"m": 1.0, "k": 1000.0, "zeta": float("nan")}, "zeta"),
        ({"m": 0.0, "k": 1000.0, "zeta": 0.2}, "m"),
        ({"m": 1.0, "k": -5.0, "zeta": 0.2}, "k"),
    ],
)
def test_bad_damping_ratio_names_the_field(kwargs: dict, field: str) -> None:
    with pytest.raises(ValueError, match=rf"^{field} must"):
        MassSpringDamper.from_damping_ratio(**kwargs)


@pytest.mark.parametrize(
    "grid",
    [
        [],
        np.array([]),
        [0.0, 1.0],
        [-1.0],
        [1.0, float("nan")],
        [1.0, float("inf")],
        [10.0, 1.0],
        [[1.0, 2.0]],
    ],
)
def test_bad_frequency_grid(grid: object) -> None:
    system = MassSpringDamper.from_damping_ratio(m=1.0, k=1000.0, zeta=0.2)
    with pytest.raises(ValueError, match="f_hz"):
        system.frequency_response(grid)


@pytest.mark.parametrize(
    ("f_min", "f_max", "field"),
    [
        (10.0, 10.0, "f_max_hz"),
        (10.0, 1.0, "f_max_hz"),
        (0.0, 1.0, "f_min_hz"),
        (float("nan"), 1.0, "f_min_hz"),
    ],
)
def test_bad_frequency_range(f_min: float, f_max: float, field: str) -> None:
    with pytest.raises(ValueError, match=field):
        frequency_grid_hz(f_min, f_max)


def test_bad_reaction_time_input() -> None:
    system = MassSpringDamper.from_damping_ratio(m=1.0, k=1000.0, zeta=0.2)
    with pytest.raises(ValueError, match="phase_lag_deg"):
        reaction_time(-120.0, 10.0)
    with pytest.raises(ValueError, match="phase_lag_deg"):
        reaction_time(float("nan"), 10.0)
    with pytest.raises(ValueError, match="f_hz"):
        reaction_time(120.0, 0.0)
    with pytest.raises(ValueError, match="f_hz"):
        reaction_time_at(system, -10.0)


def test_frequency_grid_ends_and_density() -> None:
    grid = frequency_grid_hz(0.1, 1000.0, points_per_decade=10)
    assert grid[0] == pytest.approx(0.1)
    assert grid[-1] == pytest.approx(1000.0)
    assert grid.size == 41
    assert np.all(np.diff(grid) > 0)


# --- studies (smoke, --quick) ---------------------------------------------------------------------


@pytest.mark.parametrize(
    ("name", "extra_args", "expected_systems"),
    [
        (
            "fig3_stiffness_transmissibility",
            ["--stiffnesses", "1000", "5000", "20000"],
            [
                MassSpringDamper.from_damping_ratio(m=1.0, k=k, zeta=0.2)
                for k in (1000.0, 5000.0, 20000.0)
            ],
        ),
        (
            "fig4_damping_transmissibility",
            [],
            [
                MassSpringDamper.from_damping_ratio(m=1.0, k=2000.0, zeta=z)
                for z in (0.1, 0.2, 0.5, 0.707, 1.0, 2.0)
            ],
        ),
    ],
)
def test_study_quick_writes_consistent_outputs(
    tmp_path: Path,
    capsys: pytest.CaptureFixture,
    name: str,
    extra_args: list,
    expected_systems: list,
) -> None:
    out = tmp_path / name
    paths = load_study(name).run(["--out", str(out), "--quick", *extra_args])
    assert set(paths) == {"curves_csv", "table_csv", "table_json", "table_md", "png", "svg"}
    for path in paths.values():
        assert path.parent == out
        assert path.is_file() and path.stat().st_size > 500, path
    assert paths["png"].read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    svg = paths["svg"].read_text(encoding="utf-8")
    assert "<svg" in svg
    figure_number = "Fig. 3" if name.startswith("fig3") else "Fig. 4"
    assert figure_number in paths["table_md"].read_text(encoding="utf-8")
    printed = capsys.readouterr().out
    assert str(paths["png"]) in printed

    rows = read_table_csv(paths["table_csv"])
    assert len(rows) == len(expected_systems)
    for row, system in zip(rows, expected_systems, strict=True):
        peak = system.resonance_peak()
        assert row["k_N_per_m"] == system.k and row["zeta"] == pytest.approx(system.damping_ratio)
        assert row["wn_rad_s"] == pytest.approx(system.natural_frequency_rad_s, rel=1e-12)
        assert row["peak_f_hz"] == pytest.approx(peak.frequency_hz, rel=1e-12)
        assert row["peak_magnitude"] == pytest.approx(peak.magnitude, rel=1e-12)
        assert row["crossover_f_hz"] == pytest.approx(system.crossover_frequency_hz, rel=1e-12)
        for f in (10.0, 30.0):
            w = 2 * math.pi * f
            assert row[phase_column(f)] == pytest.approx(
                closed_form_phase_deg(system.m, system.k, system.b, w), abs=1e-8
            )
            assert row[reaction_time_column(f)] == pytest.approx(
                1e3 * reaction_time_at(system, f), rel=1e-12
            )

    curves = read_curves_csv(paths["curves_csv"])
    assert list(curves) == [row["label"] for row in rows]
    for curve, system in zip(curves.values(), expected_systems, strict=True):
        assert curve["f_hz"].size >= 50
        np.testing.assert_allclose(curve["magnitude_db"], system.magnitude_db(curve["f_hz"]))
        np.testing.assert_allclose(curve["phase_deg"], system.phase_deg(curve["f_hz"]))

    summary = json.loads(paths["table_json"].read_text(encoding="utf-8"))
    assert summary["parameters"]["quick"] is True
    assert len(summary["table"]) == len(rows)
    with open(paths["table_csv"], newline="", encoding="utf-8") as handle:
        assert "reaction_time_ms_at_10hz" in next(csv.reader(handle))


def test_fig3_states_the_333_ms_correction(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    paths = load_study("fig3_stiffness_transmissibility").run(
        ["--out", str(tmp_path), "--quick", "--stiffnesses", "2000"]
    )
    printed = capsys.readouterr().out
    expected_ms = 1e3 * reaction_time_at(
        MassSpringDamper.from_damping_ratio(m=1.0, k=1000.0, zeta=0.2), 10.0
    )
    for text in (printed, paths["table_md"].read_text(encoding="utf-8")):
        assert "the paper writes 120°/360 = 333 ms at 10 Hz" in text
        assert "φ/(360°·f) ≈ 33 ms" in text
        assert f"{expected_ms:.1f} ms" in text
        assert "Nm/rad" in text and "N/m" in text
    notes = json.loads(paths["table_json"].read_text(encoding="utf-8"))["notes"]
    assert any("333 ms" in note for note in notes)


def test_study_cli_rejects_bad_stiffness(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="^k must"):
        load_study("fig3_stiffness_transmissibility").main(
            ["--out", str(tmp_path), "--quick", "--stiffnesses", "-5"]
        )
    assert not any(tmp_path.iterdir())
