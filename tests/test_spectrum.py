"""Tests of the impact spectrum (closed-form signals), its study, and the leg-response study."""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path

import numpy as np
import pytest
from hopleg_test_support import load_study
from scipy import signal

from drake_hopleg.analysis.spectrum import (
    DEFAULT_WINDOW,
    cumulative_energy_frequency,
    energy_band,
    impact_window,
    minus_20db_frequency,
    power_spectrum,
    spectral_peak,
)

STUDIES = Path(__file__).resolve().parents[1] / "studies"
FS = 1000.0


def time_grid(duration: float, fs: float = FS) -> np.ndarray:
    return np.arange(round(duration * fs)) / fs


# --- closed-form signals --------------------------------------------------------------------------


@pytest.mark.parametrize(("window", "max_bins"), [(DEFAULT_WINDOW, 12), ("hann", 4)])
def test_pure_sine_peak_and_narrow_band(window, max_bins: int) -> None:
    """A 12 Hz sine: peak at 12 Hz, 99 % band around it and a few resolution bins wide.

    Zero-padding exposes the window's leakage: Tukey(0.1)'s short tapers leave sidelobes falling
    as 1/f^2, so the last 1 % of the energy spreads over ~5 bins (1/T) each side; Hann's fall as
    1/f^6 and keep it within ~2.
    """
    duration = 2.0
    t = time_grid(duration)
    spectrum = power_spectrum(t, 1.7 * np.sin(2 * np.pi * 12.0 * t + 0.4), window=window)
    f_peak, _ = spectral_peak(spectrum)
    assert f_peak == pytest.approx(12.0, abs=spectrum.df_hz)
    band = energy_band(spectrum, 0.99)
    assert band.contains(12.0)
    assert band.width_hz < max_bins / duration
    # A band of the wrong fraction is wider (more energy asks for more leakage).
    assert energy_band(spectrum, 0.999).width_hz > band.width_hz


@pytest.mark.parametrize(("window", "tolerance"), [(DEFAULT_WINDOW, 0.01), ("hann", 1e-3)])
def test_two_sines_energy_fractions(window, tolerance: float) -> None:
    """3 sin(2 pi 10.3 t) + 1 sin(2 pi 40.7 t + 1): energy shares A_i^2 / sum A^2 = 0.9 and 0.1
    (non-integer cycles on purpose).  Tolerance: the leakage outside +/-5 Hz of each line."""
    t = time_grid(1.5)
    x = 3.0 * np.sin(2 * np.pi * 10.3 * t) + 1.0 * np.sin(2 * np.pi * 40.7 * t + 1.0)
    spectrum = power_spectrum(t, x, window=window)
    assert spectrum.band_fraction(5.3, 15.3) == pytest.approx(0.9, abs=tolerance)
    assert spectrum.band_fraction(35.7, 45.7) == pytest.approx(0.1, abs=tolerance)
    # The -20 dB point must pass the second line (-9.5 dB), not stop at the first dip after the
    # peak: "falls 20 dB below and stays below".
    assert minus_20db_frequency(spectrum) > 40.7
    first_dip = spectrum.f_hz[np.argmax((spectrum.f_hz > 10.3) & (spectrum.psd_db < -20.0))]
    assert first_dip < 20.0


@pytest.mark.parametrize("window", ["boxcar", DEFAULT_WINDOW, "hann"])
@pytest.mark.parametrize("detrend", ["none", "constant", "linear"])
def test_parseval_on_the_same_signal(window, detrend: str) -> None:
    """sum(psd) df equals the mean square of the detrended, windowed signal, computed here from
    the time samples independently of the module."""
    rng = np.random.default_rng(7)
    t = time_grid(0.3)
    x = 5.0 + 20.0 * t + np.cumsum(rng.normal(size=t.size)) + 3 * np.sin(2 * np.pi * 31 * t)
    spectrum = power_spectrum(t, x, window=window, detrend=detrend)
    x_d = x if detrend == "none" else signal.detrend(x, type=detrend)
    w = signal.get_window(window, t.size, fftbins=True)
    expected = float(np.sum((x_d * w) ** 2) / np.sum(w**2))
    assert spectrum.total_energy == pytest.approx(expected, rel=1e-10)
    assert spectrum.mean_square == pytest.approx(expected, rel=1e-12)
    if window == "boxcar":
        assert spectrum.total_energy == pytest.approx(np.mean(x_d**2), rel=1e-10)
    assert spectrum.cumulative_fraction[-1] == pytest.approx(1.0, abs=1e-12)


def test_exponential_minus_20db_matches_closed_form() -> None:
    """x = exp(-t / tau): |X(f)|^2 ~ 1 / (1 + (2 pi f tau)^2), so the PSD is 20 dB below its DC
    peak at f = sqrt(99) / (2 pi tau) = 79.18 Hz for tau = 20 ms.

    Tolerance: the sampled sequence (fs = 10 kHz, 1 s = 50 tau, truncation e^-50) has the exact
    DTFT |X|^2 ~ 1 / (1 - 2 a cos w + a^2), a = exp(-1 / (fs tau)), whose -20 dB point differs
    from the continuous one by O((2 pi f / fs)^2) (1e-4 here); the zero-padded grid
    (df = 0.076 Hz) with linear-in-dB interpolation adds < 0.05 Hz.  So: 0.1 % against the
    discrete closed form, 0.5 % against the continuous one.
    """
    tau, fs = 0.02, 10_000.0
    t = time_grid(1.0, fs)
    spectrum = power_spectrum(t, np.exp(-t / tau), window="boxcar", detrend="none")
    measured = minus_20db_frequency(spectrum)
    continuous = math.sqrt(99.0) / (2 * math.pi * tau)
    a = math.exp(-1.0 / (fs * tau))
    discrete = math.acos((1 + a * a - 100 * (1 - a) ** 2) / (2 * a)) * fs / (2 * math.pi)
    assert measured == pytest.approx(discrete, rel=1e-3)
    assert measured == pytest.approx(continuous, rel=5e-3)
    # and a 30 dB drop lands at sqrt(999) / (2 pi tau) by the same law
    assert minus_20db_frequency(spectrum, drop_db=30.0) == pytest.approx(
        math.sqrt(999.0) / (2 * math.pi * tau), rel=5e-3)
    # The one-sided PSD doubles every bin but DC (and Nyquist), so the peak is the first bin
    # above 0 Hz; the threshold is then relative to the two-sided level at f -> 0, as it should.
    assert spectral_peak(spectrum)[0] == pytest.approx(spectrum.df_hz)


def test_cumulative_energy_frequency_is_consistent_with_the_spectrum() -> None:
    t = time_grid(0.3)
    x = np.exp(-t / 0.01) * np.sin(2 * np.pi * 60 * t)
    spectrum = power_spectrum(t, x)
    for fraction in (0.5, 0.9, 0.99):
        f = cumulative_energy_frequency(spectrum, fraction)
        assert np.interp(f, spectrum.f_hz, spectrum.cumulative_fraction) == pytest.approx(fraction)
    band = energy_band(spectrum, 0.99)
    assert spectrum.band_fraction(0.0, band.high_hz) >= 0.995 - spectrum.energy.max() / (
        spectrum.total_energy)


def test_minus_20db_is_nan_when_the_psd_never_falls() -> None:
    """A unit impulse has a flat spectrum: it never falls 20 dB (DC and Nyquist are 3 dB down,
    not doubled in a one-sided PSD)."""
    t = time_grid(0.3)
    impulse = np.zeros(t.size)
    impulse[10] = 1.0
    spectrum = power_spectrum(t, impulse, window="boxcar", detrend="none")
    assert math.isnan(minus_20db_frequency(spectrum))
    assert cumulative_energy_frequency(spectrum, 0.5) == pytest.approx(250.0, abs=1.0)


def test_impact_window_cuts_the_requested_span() -> None:
    t = time_grid(0.6)
    t_w, x_w = impact_window(t, np.sin(t), 0.2035)
    assert t_w[0] == pytest.approx(0.184, abs=1e-9)
    assert t_w.size == 300
    assert np.allclose(x_w, np.sin(t_w))


# --- bad inputs -----------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("t", "x", "name"),
    [
        (np.array([]), np.array([]), "t"),
        (time_grid(0.1), np.array([]), "x"),
        (time_grid(0.1), np.where(np.arange(100) == 5, np.nan, 1.0), "x"),
        (np.where(np.arange(100) == 5, np.inf, time_grid(0.1)), np.ones(100), "t"),
        (np.sort(np.random.default_rng(1).uniform(0, 1, 100)), np.ones(100), "t"),
        (time_grid(0.1)[::-1], np.ones(100), "t"),
        (time_grid(0.1), np.ones(99), "x"),
        (time_grid(0.1).reshape(10, 10), np.ones((10, 10)), "t"),
    ],
    ids=["empty-t", "empty-x", "nan-x", "inf-t", "non-uniform-t", "decreasing-t", "length-x",
         "2d"],
)
def test_bad_signals_raise_value_error_naming_the_argument(t, x, name: str) -> None:
    with pytest.raises(ValueError, match=rf"^{name} "):
        power_spectrum(t, x)


def test_bad_options_raise_value_error_naming_the_argument() -> None:
    t = time_grid(0.3)
    x = np.sin(2 * np.pi * 5 * t)
    with pytest.raises(ValueError, match="^detrend"):
        power_spectrum(t, x, detrend="quadratic")
    with pytest.raises(ValueError, match="^pad_factor"):
        power_spectrum(t, x, pad_factor=0)
    with pytest.raises(ValueError, match="^window"):
        power_spectrum(t, x, window="no-such-window")
    spectrum = power_spectrum(t, x)
    for bad in (0.0, 1.0, 1.5, math.nan):
        with pytest.raises(ValueError, match="^fraction"):
            energy_band(spectrum, bad)
    with pytest.raises(ValueError, match="^drop_db"):
        minus_20db_frequency(spectrum, drop_db=-3.0)
    with pytest.raises(ValueError, match="^impact_time"):
        impact_window(t, x, math.nan)
    with pytest.raises(ValueError, match="^after_s"):
        impact_window(t, x, 0.1, after_s=0.28)
    with pytest.raises(ValueError, match="^impact_time - before_s"):
        impact_window(t, x, 0.01)
    with pytest.raises(ValueError, match="zero energy"):
        minus_20db_frequency(power_spectrum(t, np.full(t.size, 4.0)))


# --- the studies ----------------------------------------------------------------------------------


def test_impact_spectrum_study_quick(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    out = tmp_path / "impact_spectrum"
    paths = load_study("impact_spectrum").run(["--quick", "--out", str(out)])
    for key in ("table_csv", "table_json", "table_md", "npz", "png", "svg"):
        assert paths[key].is_file() and paths[key].stat().st_size > 1000, key
    assert paths["png"].read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert "<svg" in paths["svg"].read_text(encoding="utf-8")
    assert "30 Hz" in capsys.readouterr().out

    meta = json.loads(paths["table_json"].read_text(encoding="utf-8"))
    data = np.load(paths["npz"])
    main_rows = [r for r in meta["table"] if r["window"] == "300 ms"]
    assert {(r["case"], r["signal"]) for r in main_rows} == {
        (c, s) for c in ("compliant", "rigid") for s in ("grf_normal", "link_torque")}
    for row in main_rows:
        key = f"{row['case']}_dt1ms_{row['signal']}"
        f, psd = data[f"{key}_f"], data[f"{key}_psd"]
        x = data[f"{key}_x"]
        assert x.size == 300  # -20 ms .. +280 ms at 1 kHz
        # Parseval on the saved spectrum against the saved signal.
        x_d = x - x.mean()
        w = signal.get_window(DEFAULT_WINDOW, x.size, fftbins=True)
        df = f[1] - f[0]
        assert np.sum(psd) * df == pytest.approx(np.sum((x_d * w) ** 2) / np.sum(w**2),
                                                 rel=1e-9)
        # The saved band is the saved spectrum's: 99 % of sum(psd) below f99...
        cumulative = np.cumsum(psd) / np.sum(psd)
        assert np.interp(row["f99_hz"], f, cumulative) == pytest.approx(0.99, abs=1e-9)
        # ...and the PSD is 20 dB down above the -20 dB point and not just before it.
        threshold = psd.max() / 100.0
        assert np.all(psd[f > row["minus_20db_hz"] + df] < threshold)
        assert psd[f <= row["minus_20db_hz"]][-1] >= threshold
        assert row["peak_hz"] == pytest.approx(f[np.argmax(psd)])
        assert row["band99_low_hz"] < row["peak_hz"] < row["band99_high_hz"]
    torque = {r["case"]: r for r in main_rows if r["signal"] == "link_torque"}
    # The stiffer transmission passes higher frequencies into the link torque.
    assert torque["rigid"]["minus_20db_hz"] > torque["compliant"]["minus_20db_hz"]


def test_leg_transmissibility_study_quick(tmp_path: Path) -> None:
    """Three frequencies on the compliant leg with the paper's gains.

    Physics checked: at 1 Hz the net vertical foot force reaches the knee through the static lever
    arm (tau / F_foot within 20 % of r = -dz_foot/dq_knee from the closed-form kinematics at the
    standing posture, same sign); the force *added* at the foot goes into the ground instead
    (dGRF = -F, tau / F_applied small).
    """
    from drake_hopleg.analysis.leg_response import foot_vertical_jacobian_closed_form
    from drake_hopleg.scenario import LegConfig

    out = tmp_path / "leg"
    paths = load_study("leg_transmissibility").run(
        ["--quick", "--cases", "compliant-impedance", "--frequencies", "1", "10", "30",
         "--out", str(out)])
    for key in ("curves_csv", "table_csv", "json", "table_md", "png", "svg"):
        assert paths[key].is_file() and paths[key].stat().st_size > 500, key
    meta = json.loads(paths["json"].read_text(encoding="utf-8"))
    (row,) = meta["table"]
    standing = meta["standing"]["compliant-impedance"]
    leg = LegConfig()
    _, q_hip, q_knee = standing["positions"]
    jacobian = foot_vertical_jacobian_closed_form(leg.thigh_length, leg.shank_length, q_hip,
                                                  q_knee)
    lever_arm = -jacobian[2]
    assert lever_arm < -0.2
    assert row["lever_arm_m"] == pytest.approx(lever_arm, rel=1e-9)
    assert np.allclose(standing["jacobian"], jacobian, atol=1e-9)
    assert 0.8 <= row["h_foot_lowest_re_m"] / lever_arm <= 1.2
    with open(paths["curves_csv"], newline="", encoding="utf-8") as handle:
        curves = list(csv.DictReader(handle))
    assert [float(c["f_hz"]) for c in curves] == [1.0, 10.0, 30.0]
    low = curves[0]
    assert float(low["grf_over_force_re"]) == pytest.approx(-1.0, abs=0.05)
    assert float(low["h_applied_magnitude_m"]) < 0.05 * abs(lever_arm)
    for curve in curves:
        assert float(curve["max_saturation"]) == 0.0
        assert float(curve["min_normal_force_N"]) > 50.0
        assert float(curve["fit_residual"]) < 0.05
    assert row["stable"] is True
    assert math.isfinite(row["reaction_time_ms_at_10hz"])
    assert math.isfinite(row["reaction_time_ms_at_30hz"])
