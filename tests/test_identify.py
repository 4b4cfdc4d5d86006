"""Identification from recorded drops: the reader's checks, recovery of known parameters from
the project's own synthetic recordings (noise-free to tight tolerance, the nominal model's own
data to the nominal values, and the coverage of the intervals over noise seeds), and the
outputs (the overlay that --config accepts, strict JSON, nothing written on bad input)."""

from __future__ import annotations

import json
import math
import shutil
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from drake_hopleg.identify.fit import Problem, fit
from drake_hopleg.identify.model import DropModel, to_log
from drake_hopleg.identify.recordings import (
    RecordingError,
    quantization_step,
    read_recordings,
    shipped_data_dir,
)
from drake_hopleg.identify.synthetic import simulated_recordings
from drake_hopleg.identify.uncertainty import uncertainty_of

DATA = shipped_data_dir()
FIELDS = ("transmission.stiffness", "ground.damping")
TRUTH = np.array([1000.0, 700.0])  # N m/rad, N s/m: a leg that differs from the nominal


def _short(recordings, names=("drop_h20",), until=0.3):
    """A few recordings cut at `until` [s] (the landing and its first rebound): small fits."""
    kept = []
    for r in recordings.recordings:
        if r.name in names:
            keep = r.time <= until + 1e-9
            kept.append(replace(r, columns={k: v[keep] for k, v in r.columns.items()}))
    return replace(recordings, recordings=tuple(kept))


@pytest.fixture(scope="module")
def template():
    return _short(read_recordings(DATA))


def _fit(recordings, fields, start, max_nfev=20):
    model = DropModel.from_recordings(recordings, fields)
    problem = Problem(recordings, model, recordings.fit_channels())
    return model, problem, fit(problem, to_log(start), max_nfev=max_nfev)


# --- the reader -------------------------------------------------------------------------------


def test_shipped_recordings_read_with_their_encoder_steps():
    recordings = read_recordings(DATA)
    assert [r.name for r in recordings.recordings] == [
        "drop_h10", "drop_h20", "drop_h30", "drop_h20_reflex"]
    assert recordings.case == "compliant" and recordings.current_limit_enabled is False
    # 2^17 counts per turn on the joints, 2000 lines x 4 on the motor, 10 um on the slider
    assert recordings.quantization["q_knee"] == pytest.approx(2 * math.pi / 2 ** 17, rel=1e-3)
    assert recordings.quantization["theta_m"] == pytest.approx(2 * math.pi / 8000, rel=1e-3)
    assert recordings.quantization["z"] == pytest.approx(1e-5, rel=1e-3)
    assert recordings.sigma("torque_sensor") == pytest.approx(0.4)
    q = recordings.quantization["q_hip"]
    assert recordings.sigma("q_hip") == pytest.approx(math.sqrt(2e-5 ** 2 + q ** 2 / 12))
    assert recordings.recordings[3].reflex.theta_r == pytest.approx(0.3)


def test_quantization_step_of_known_counts():
    rng = np.random.default_rng(1)
    counts = np.cumsum(rng.integers(-3, 4, 500)) + 32768
    assert quantization_step(counts * 7.5e-4) == pytest.approx(7.5e-4, rel=1e-4)
    assert quantization_step(np.full(10, 2.0)) == 0.0


def _copy(tmp_path):
    folder = tmp_path / "drops"
    shutil.copytree(DATA, folder)
    for path in folder.iterdir():
        path.chmod(0o644)
    return folder


def _edit_csv(path: Path, edit):
    lines = path.read_text().splitlines()
    path.write_text("\n".join(edit(lines)) + "\n")


@pytest.mark.parametrize("edit, message", [
    (lambda lines: [",".join(x.split(",")[:-1]) for x in lines], "missing column 'grf_t'"),
    (lambda lines: [lines[0]] + lines[1::2], "wrong sampling"),
    (lambda lines: lines[:40] + [lines[40].replace(lines[40].split(",")[5], "nan", 1)]
     + lines[41:], "line 41: current is nan"),
    (lambda lines: lines[:150], "shorter than its impact"),
])
def test_bad_recordings_fail_with_one_line(tmp_path, edit, message):
    folder = _copy(tmp_path)
    _edit_csv(folder / "drop_h20.csv", edit)
    with pytest.raises(RecordingError) as error:
        read_recordings(folder)
    text = str(error.value)
    assert message in text and "\n" not in text and text.startswith("drop_h20.csv")


def test_cli_bad_input_writes_nothing(tmp_path):
    folder = _copy(tmp_path)
    _edit_csv(folder / "drop_h10.csv", lambda lines: lines[:100])
    out = tmp_path / "out"
    run = subprocess.run([sys.executable, "-m", "drake_hopleg.cli", "identify", str(folder),
                          "--out", str(out)], capture_output=True, text=True, timeout=300)
    assert run.returncode == 2
    assert run.stderr.count("\n") == 1 and "drop_h10.csv" in run.stderr
    assert not out.exists()
    run = subprocess.run([sys.executable, "-m", "drake_hopleg.cli", "identify", str(DATA),
                          "--params", "ground.softness", "--out", str(out)],
                         capture_output=True, text=True, timeout=300)
    assert run.returncode == 2 and "ground.softness" in run.stderr and not out.exists()


# --- recovery of known parameters --------------------------------------------------------------


def test_noise_free_data_recover_the_parameters_tightly(template):
    model = DropModel.from_recordings(template, FIELDS)
    data = simulated_recordings(template, model, TRUTH, seed=None, noise=False)
    _, _, result = _fit(data, FIELDS, model.nominal())
    np.testing.assert_allclose(result.values, TRUTH, rtol=2e-3)
    assert result.cost < 1e-2 * data.recordings[0].time.size


def test_the_nominal_models_own_data_return_the_nominal_values(template):
    model = DropModel.from_recordings(template, FIELDS)
    nominal = model.nominal()
    data = simulated_recordings(template, model, nominal, seed=None, noise=False)
    _, _, result = _fit(data, FIELDS, nominal * np.array([1.08, 0.8]))
    np.testing.assert_allclose(result.values, nominal, rtol=2e-3)


@pytest.mark.slow
def test_intervals_cover_the_truth_over_noise_seeds(template):
    """Coverage of the 95 % Gauss-Newton intervals over 4 noise seeds x 2 parameters: at least
    6 of the 8 must hold (for independent 95 % intervals, P(<= 5 of 8) = 0.6 %)."""
    model = DropModel.from_recordings(template, FIELDS)
    clean = simulated_recordings(template, model, TRUTH, seed=None, noise=False)
    from drake_hopleg.identify.synthetic import noisy_copy

    covered, z = 0, []
    for seed in range(4):
        data = noisy_copy(clean, seed=seed)
        _, _, result = _fit(data, FIELDS, TRUTH * np.array([0.95, 1.1]))
        u = uncertainty_of(result)
        assert u.chi2_per_dof == pytest.approx(1.0, abs=0.1)  # the noise model is right
        low, high = u.interval()
        covered += int(np.sum((low <= TRUTH) & (TRUTH <= high)))
        z += list((result.x - np.log(TRUTH)) / u.sigma_log)
        if seed == 0:
            held_out = result.values
    assert covered >= 6, z
    assert np.std(z) < 2.0  # the stated sigma is not far too small
    # Held-out drops (heights not in the data): the estimate predicts tau* within 1 %.
    from drake_hopleg.trial.simulate import simulate_drop

    for height in (0.12, 0.35):
        tau = []
        for values in (held_out, TRUTH):
            config = model.scenario(values)
            config.drop.drop_height, config.drop.horizon = height, 0.45
            tau.append(simulate_drop(config).metrics.peak_link_torque)
        assert tau[0] == pytest.approx(tau[1], rel=0.01), (height, tau)


# --- outputs ------------------------------------------------------------------------------------


def test_outputs_overlay_is_a_config_and_json_is_strict(tmp_path, template):
    from drake_hopleg.identify.pipeline import IdentifySettings, identify
    from drake_hopleg.identify.report import write_outputs
    from drake_hopleg.identify.synthetic import write_recordings
    from drake_hopleg.scenario import load_scenario

    folder = write_recordings(template, tmp_path / "d")
    settings = replace(IdentifySettings.quick(("transmission.stiffness",)), max_nfev=2,
                       predict=False)
    ident = identify(folder, settings=settings)
    record = write_outputs(ident, tmp_path / "out")
    text = (tmp_path / "out" / "identified.yaml").read_text()
    config = load_scenario("compliant", text=text)
    assert config.transmission.stiffness == pytest.approx(
        record["parameters"]["transmission.stiffness"]["estimate"], rel=1e-12)

    def no_constants(name):
        raise AssertionError(f"non-strict JSON constant {name}")

    json.loads((tmp_path / "out" / "identification.json").read_text(),
               parse_constant=no_constants)
    assert set(record["residuals"]["identified"]["drop_h20"]) >= {"z", "grf_n", "tau_star"}
    assert "![overlay_drop_h20](overlay_drop_h20.png)" in (
        tmp_path / "out" / "report.md").read_text()


def test_poorly_informed_directions_are_named():
    from drake_hopleg.identify.uncertainty import Uncertainty, directions_in_words

    # two parameters known only through their sum: a strong and a very weak direction
    J = np.array([[1.0, 1.0], [1.0, 1.0 + 1e-4], [2.0, 2.0]])
    covariance = np.linalg.inv(J.T @ J)
    _, s, vt = np.linalg.svd(J / np.linalg.norm(J, axis=0), full_matrices=False)
    u = Uncertainty(("ground.damping", "transmission.damping"), np.zeros(2), covariance, 1.0,
                    1.0, s, vt)
    lines = directions_in_words(u)
    assert len(lines) == 2 and "ground.damping" in lines[0]
    assert "transmission.damping" in lines[0] and "near-singular" in lines[1]
    pinned = Uncertainty(("ground.damping",), np.zeros(1), np.array([[1e-4]]), 1.0, 1.0,
                         np.array([1.0]), np.array([[1.0]]))
    assert directions_in_words(pinned) == []


@pytest.mark.slow
def test_cli_identifies_and_hopleg_drop_takes_the_overlay(tmp_path):
    out = tmp_path / "out"
    run = subprocess.run([sys.executable, "-m", "drake_hopleg.cli", "identify", str(DATA),
                          "--quick", "--no-predict", "--params",
                          "transmission.stiffness,ground.damping", "--workers", "1",
                          "--out", str(out)], capture_output=True, text=True, timeout=900)
    assert run.returncode == 0, run.stderr
    assert {p.name for p in out.iterdir()} >= {"identified.yaml", "identification.json",
                                               "report.md", "residuals.png",
                                               "overlay_drop_h20_reflex.png"}
    drop = subprocess.run([sys.executable, "-m", "drake_hopleg.cli", "drop", "--config",
                           str(out / "identified.yaml"), "--height", "0.1", "--no-plot", "--out",
                           str(tmp_path / "drop")], capture_output=True, text=True, timeout=600)
    assert drop.returncode == 0, drop.stderr
    record = json.loads((out / "identification.json").read_text())
    estimate = record["parameters"]["transmission.stiffness"]["estimate"]
    assert f"{estimate}" in (out / "identified.yaml").read_text()


def test_recordings_that_pull_a_parameter_apart_are_found():
    from types import SimpleNamespace

    from drake_hopleg.identify.pipeline import disagreements

    def recording(name):
        return SimpleNamespace(name=name, time=np.zeros(3))

    recordings = SimpleNamespace(recordings=(recording("a"), recording("b")))
    # one channel, 3 samples each; parameter 0: a wants it up (r = -J), b down (r = +J)
    J = np.array([[1.0, 0.0], [1.0, 0.0], [1.0, 0.0], [1.0, 1.0], [1.0, 1.0], [1.0, 1.0]])
    r = np.array([-1.0, -1.0, -1.0, 1.0, 1.0, 1.0])
    rows = disagreements(SimpleNamespace(fields=("p", "q"), jacobian=J, residuals=r),
                         recordings, ("c",))
    assert rows[0]["conflict"] and rows[0]["up"] == ["a"] and rows[0]["down"] == ["b"]
    assert rows[0]["recordings"]["a"]["step_log"] == pytest.approx(1.0)
    assert rows[0]["recordings"]["a"]["cost_share"] == pytest.approx(1.0)
    assert not rows[1]["conflict"]
