"""Tests of the safe-landing envelope: the search, the safety test, the sweep and its cache."""

from __future__ import annotations

import importlib
import json
import math
import subprocess
import sys
from pathlib import Path
from types import SimpleNamespace

import pytest

from drake_hopleg.cli.sweep import main
from drake_hopleg.envelope import (
    GridPoint,
    SweepCacheError,
    SweepError,
    SweepSettings,
    envelope_table,
    evaluate_point,
    layer_table,
    make_grid,
    max_safe_height,
    run_sweep,
    shifted_reflex,
    sweep_base_config,
)
from drake_hopleg.landing.reflex import Reflex
from drake_hopleg.scenario import ConfigError, load_scenario
from drake_hopleg.trial.safety import is_safe, safety_check

ROOT = Path(__file__).resolve().parents[1]


# ----------------------------------------------------------------------------------------------
# The search.


def _synthetic_torque(height: float) -> float:
    """A monotone peak link torque vs height [N m] (40 N m standing, stiffening)."""
    return 40.0 + 600.0 * height + 900.0 * height * height


@pytest.mark.parametrize("limit", [60.0, 123.0, 300.0])
def test_max_safe_height_matches_the_exact_answer(limit):
    exact = (-600.0 + math.sqrt(600.0**2 + 4 * 900.0 * (limit - 40.0))) / (2 * 900.0)
    tol = 1e-3
    found = max_safe_height(lambda h: _synthetic_torque(h) < limit, lo=0.0, hi=1.0, tol=tol)
    assert not found.safe_at_hi and not found.unsafe_at_lo
    assert found.height <= exact < found.unsafe_height
    assert found.unsafe_height - found.height <= tol
    assert exact - found.height <= tol
    assert found.evaluations == math.ceil(math.log2(1.0 / tol)) + 2
    assert found.trace[0] == (0.0, True) and found.trace[1] == (1.0, False)


def test_unsafe_at_lo_and_safe_at_hi():
    unsafe = max_safe_height(lambda h: False, lo=0.0, hi=1.0, tol=0.01)
    assert unsafe.unsafe_at_lo and not unsafe.safe_at_hi
    assert math.isnan(unsafe.height) and unsafe.unsafe_height == 0.0
    assert unsafe.evaluations == 1
    safe = max_safe_height(lambda h: True, lo=0.0, hi=1.0, tol=0.01)
    assert safe.safe_at_hi and not safe.unsafe_at_lo
    assert safe.height == 1.0 and math.isnan(safe.unsafe_height)
    assert safe.evaluations == 2


@pytest.mark.parametrize(("kwargs", "word"), [
    (dict(lo=0.0, hi=1.0, tol=0.0), "tol"),
    (dict(lo=0.0, hi=1.0, tol=-0.01), "tol"),
    (dict(lo=0.5, hi=0.5, tol=0.01), "lo < hi"),
    (dict(lo=0.0, hi=math.nan, tol=0.01), "hi"),
])
def test_max_safe_height_rejects_bad_brackets(kwargs, word):
    with pytest.raises(ValueError, match=word):
        max_safe_height(lambda h: True, **kwargs)


# ----------------------------------------------------------------------------------------------
# The safety test.


def _fake_result(**overrides):
    metrics = dict(peak_link_torque=100.0, peak_motor_torque_reflected=160 * 1.0,
                   peak_current=11.0, voltage_saturation_fraction=0.1, failed=False, reason="")
    metrics.update(overrides)
    return SimpleNamespace(metrics=SimpleNamespace(**metrics))


def test_is_safe_checks_every_limit():
    config = load_scenario("compliant")
    assert is_safe(_fake_result(), config)
    assert not is_safe(_fake_result(peak_link_torque=123.0), config)
    assert not is_safe(_fake_result(peak_motor_torque_reflected=160 * 2.0), config)
    assert not is_safe(_fake_result(peak_current=30.0), config)
    assert not is_safe(_fake_result(failed=True, reason="diverged"), config)
    # A current held at the clamp (17.9 A, 1.5305 N m) is within the limits.
    clamped = _fake_result(peak_current=17.9, peak_motor_torque_reflected=160 * 0.0855 * 17.9)
    assert is_safe(clamped, config)
    verdict = safety_check(_fake_result(peak_link_torque=150.0, peak_current=30.0), config)
    assert len(verdict.violations) == 2 and "link torque" in verdict.violations[0]
    assert verdict.voltage_saturation_fraction == 0.1


def test_peak_link_torque_grows_with_height_on_the_leg():
    from drake_hopleg.trial.flight import predicted_touchdown_time
    from drake_hopleg.trial.simulate import simulate_drop

    config = load_scenario("compliant")
    config.controller.current_limit_enabled = True
    peaks = []
    for height in (0.02, 0.06, 0.12, 0.2):
        config.drop.drop_height = height
        config.drop.horizon = predicted_touchdown_time(config) + 0.3
        metrics = simulate_drop(config).metrics
        assert not metrics.failed, metrics.reason
        peaks.append(metrics.peak_link_torque)
    assert all(b > a for a, b in zip(peaks, peaks[1:], strict=False)), peaks


# ----------------------------------------------------------------------------------------------
# The sweep on real drops: a local process pool and a Dask LocalCluster agree.

_TINY = SweepSettings(hi=0.3, tol=0.04, check_stability=False)


def _comparable(records):
    return [{k: v for k, v in row.items() if k != "wall_time_s"}
            for row in envelope_table(records)]


def test_dask_local_cluster_gives_the_process_pool_table(tmp_path):
    import distributed

    from drake_hopleg.learning import make_executor

    points = make_grid([930.0, 6000.0], [(1000.0, 10.0)], ["none"])
    pool = make_executor(2)
    try:
        local = run_sweep(points, out_dir=tmp_path / "pool", settings=_TINY, executor=pool,
                          progress=False)
    finally:
        pool.shutdown()
    cluster = distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                       dashboard_address=None)
    client = distributed.Client(cluster)
    try:
        dask = run_sweep(points, out_dir=tmp_path / "dask", settings=_TINY,
                         executor=client.get_executor(), progress=False)
    finally:
        client.close()
        cluster.close()
    assert sorted(local.computed) == sorted(dask.computed) == sorted(p.key for p in points)
    assert _comparable(local.records) == _comparable(dask.records)
    heights = [row["safe_height_m"] for row in envelope_table(local.records)]
    assert all(h is not None and 0.0 < h < 0.3 for h in heights), heights


# ----------------------------------------------------------------------------------------------
# Resume and cache handling, with a fake (Drake-free) point evaluation.

_CALLS: list[str] = []


def _fake_evaluate(point, settings, base):
    """A deterministic stand-in for evaluate_point: h* = 50 / Kh."""
    _CALLS.append(point.key)
    height = 50.0 / point.transmission_stiffness
    return {"safe_height": height, "unsafe_height": height + settings.tol,
            "safe_at_hi": False, "unsafe_at_lo": False, "evaluations": 1, "trace": [],
            "binding": ["link torque"], "stable": True, "reflex": None,
            "at_safe_height": None, "wall_time_s": 0.0}


class _InterruptError(RuntimeError):
    pass


def _evaluate_failing_after(k):
    def evaluate(point, settings, base):
        if len(_CALLS) >= k:
            raise _InterruptError(f"killed after {k} points")
        return _fake_evaluate(point, settings, base)
    return evaluate


@pytest.fixture
def grid():
    _CALLS.clear()
    return make_grid([200.0, 930.0, 6000.0], [(1000.0, 10.0), (2000.0, 10.0)], ["none"])


def test_resume_after_a_subset_recomputes_nothing(tmp_path, grid):
    first = run_sweep(grid[:2], out_dir=tmp_path, evaluate=_fake_evaluate, progress=False)
    assert first.computed == [p.key for p in grid[:2]] and _CALLS == first.computed
    stored = {p.key: (tmp_path / "points" / f"{p.key}.json").read_text() for p in grid[:2]}
    _CALLS.clear()
    second = run_sweep(grid, out_dir=tmp_path, evaluate=_fake_evaluate, progress=False)
    assert sorted(second.loaded) == sorted(p.key for p in grid[:2])
    assert _CALLS == second.computed == [p.key for p in grid[2:]]
    for key, text in stored.items():
        assert (tmp_path / "points" / f"{key}.json").read_text() == text
    assert [r["point"]["transmission_stiffness"] for r in second.records] == [
        p.transmission_stiffness for p in grid]
    _CALLS.clear()
    third = run_sweep(grid, out_dir=tmp_path, evaluate=_fake_evaluate, progress=False)
    assert _CALLS == [] and third.computed == [] and len(third.loaded) == len(grid)


def test_resume_after_an_interrupted_sweep(tmp_path, grid):
    with pytest.raises(SweepError, match="killed after 3 points"):
        run_sweep(grid, out_dir=tmp_path, evaluate=_evaluate_failing_after(3), progress=False)
    assert len(list((tmp_path / "points").glob("*.json"))) == 3
    done = list(_CALLS)
    _CALLS.clear()
    resumed = run_sweep(grid, out_dir=tmp_path, evaluate=_fake_evaluate, progress=False)
    assert sorted(resumed.loaded) == sorted(done)
    assert sorted(_CALLS) == sorted(p.key for p in grid if p.key not in done)
    assert len(_CALLS) == len(grid) - 3


def test_corrupt_or_mismatched_point_files_need_fresh(tmp_path, grid):
    run_sweep(grid, out_dir=tmp_path, evaluate=_fake_evaluate, progress=False)
    corrupt = tmp_path / "points" / f"{grid[1].key}.json"
    corrupt.write_text('{"format": "drake_hopleg.envelope.po')  # truncated by hand
    _CALLS.clear()
    with pytest.raises(SweepCacheError, match=grid[1].key) as error:
        run_sweep(grid, out_dir=tmp_path, evaluate=_fake_evaluate, progress=False)
    assert "corrupt" in str(error.value) and "--fresh" in str(error.value)
    assert _CALLS == []  # nothing computed before the error
    other = SweepSettings(tol=0.01)
    corrupt.unlink()
    with pytest.raises(SweepCacheError, match="tol"):
        run_sweep(grid, out_dir=tmp_path, settings=other, evaluate=_fake_evaluate,
                  progress=False)
    fresh = run_sweep(grid, out_dir=tmp_path, settings=other, evaluate=_fake_evaluate,
                      fresh=True, progress=False)
    assert fresh.computed == [p.key for p in grid] and fresh.loaded == []
    data = json.loads(corrupt.read_text())
    assert data["settings"]["sweep"]["tol"] == 0.01


def test_layer_table_adds_up(tmp_path):
    _CALLS.clear()
    points = make_grid([930.0], [(1000.0, 10.0), (2500.0, 25.0)], ["none", "detected"])

    def evaluate(point, settings, base):
        out = _fake_evaluate(point, settings, base)
        out["safe_height"] = {("none", 2500.0): 0.05, ("none", 1000.0): 0.08,
                              ("detected", 2500.0): 0.06, ("detected", 1000.0): 0.20}[
            (point.strategy, point.position_stiffness)]
        return out

    rows = envelope_table(run_sweep(points, out_dir=tmp_path, evaluate=evaluate,
                                    progress=False).records)
    (layer,) = layer_table(rows)
    assert layer["passive_only_m"] == 0.05 and layer["active_impedance_m"] == 0.08
    assert layer["reflex_m"] == 0.20
    assert layer["active_gain_cm"] == pytest.approx(3.0)
    assert layer["reflex_gain_cm"] == pytest.approx(12.0)


# ----------------------------------------------------------------------------------------------
# Bad input.


def test_bad_grids_are_rejected(tmp_path):
    with pytest.raises(ValueError, match="empty"):
        run_sweep([], out_dir=tmp_path, evaluate=_fake_evaluate)
    with pytest.raises(ValueError, match="kh is empty"):
        make_grid([], [(1000.0, 10.0)], ["none"])
    with pytest.raises(ValueError, match="strategies is empty"):
        make_grid([930.0], [(1000.0, 10.0)], [])
    with pytest.raises(ValueError, match="transmission_stiffness"):
        GridPoint(0.0, 1000.0, 10.0, "none")
    with pytest.raises(ValueError, match="transmission_stiffness"):
        GridPoint(-930.0, 1000.0, 10.0, "none")
    with pytest.raises(ValueError, match="position_stiffness"):
        GridPoint(930.0, -1.0, 10.0, "none")
    with pytest.raises(ValueError, match="strategy"):
        GridPoint(930.0, 1000.0, 10.0, "pray")
    with pytest.raises(ValueError, match="tol"):
        SweepSettings(tol=0.0)


@pytest.mark.parametrize(("section", "name"), [
    ("reflex", "contact_force_threshold"),
    ("safety", "link_torque_limit"),
    ("safety", "motor_torque_limit"),
])
def test_non_positive_thresholds_name_the_field(tmp_path, section, name):
    base = load_scenario("compliant")
    setattr(getattr(base, section), name, 0.0)
    with pytest.raises(ConfigError, match=f"{section}.{name}"):
        run_sweep(make_grid([930.0], [(1000.0, 10.0)], ["none"]), out_dir=tmp_path, base=base,
                  evaluate=_fake_evaluate)


def test_cli_reports_bad_input(tmp_path, capsys):
    assert main(["--kh=-930", "--out", str(tmp_path), "--no-progress"]) == 2
    assert "transmission_stiffness" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["--kp-kd", "1000", "--out", str(tmp_path)])
    with pytest.raises(SystemExit):
        main(["--strategies", "none,hope", "--out", str(tmp_path)])


def test_the_envelope_package_does_not_import_the_command_line():
    code = ("import sys, drake_hopleg.envelope; "
            "print(sorted(m for m in sys.modules if m.startswith('drake_hopleg.cli')))")
    out = subprocess.run([sys.executable, "-c", code], check=True, capture_output=True,
                         text=True).stdout
    assert out.strip() == "[]"


# ----------------------------------------------------------------------------------------------
# The study, in its short mode.


def _load_study():
    """The envelope study, as the installed package ships it."""
    return importlib.import_module("drake_hopleg.studies.safe_landing_envelope")


def test_study_quick_smoke(tmp_path):
    study = _load_study()
    out = tmp_path / "study"
    argv = ["--quick", "--kh", "930", "--strategies", "none,detected", "--tol", "0.1",
            "--workers", "1", "--no-progress", "--out", str(out)]
    assert study.main(argv) == 0
    for name in ("envelope.csv", "layers.csv", "envelope_heatmaps.png", "envelope_heatmaps.svg",
                 "envelope_vs_kh.png", "envelope_vs_kh.svg"):
        assert (out / name).stat().st_size > 0, name
    rows = study.read_table(out / "envelope.csv")
    none, detected = rows
    assert none["strategy"] == "none" and detected["strategy"] == "detected"
    assert 0.0 < none["safe_height_m"] <= detected["safe_height_m"]
    drive = json.loads((out / "drive.json").read_text())
    assert drive["drive"] == "current-limited" and drive["current_limit_enabled"] is True
    assert "drive: current-limited (|i| <= 17.9 A)" in (out / "summary.md").read_text()
    (out / "envelope_vs_kh.png").unlink()
    assert study.main(argv + ["--plot-only"]) == 0
    assert (out / "envelope_vs_kh.png").exists()


def test_learned_reflex_keeps_its_offset_from_the_closed_form_touchdown():
    from drake_hopleg.trial.flight import predicted_touchdown_time

    config = load_scenario("compliant")
    config.leg.slider_damping = 0.0  # the fall is then exactly z0 - g t^2 / 2
    g = config.drop.gravity
    relative = Reflex(-0.03, 0.05, 0.3)  # from 30 ms before to 50 ms after touchdown
    for height in (0.05, 0.2, 0.45):
        config.drop.drop_height = height
        touchdown = predicted_touchdown_time(config)
        assert touchdown == pytest.approx(math.sqrt(2.0 * height / g), rel=1e-12)
        reflex = shifted_reflex(relative, touchdown)
        assert reflex.t1 == pytest.approx(math.sqrt(2.0 * height / g) - 0.03, abs=1e-12)
        assert reflex.duration == pytest.approx(0.08, abs=1e-12)
        assert reflex.theta_r == 0.3
    # Onsets before release are clipped to release; the pulse still ends at touchdown + 50 ms.
    early = shifted_reflex(relative, 0.01)
    assert early.t1 == 0.0 and early.t2 == pytest.approx(0.06, abs=1e-12)


def test_point_result_is_the_safety_of_drops_at_the_reported_heights():
    """The passive point's safe and unsafe heights, redone as plain drops: safe below the
    gearbox limit at safe_height, the link torque over it at unsafe_height, tol apart."""
    from drake_hopleg.trial.flight import predicted_touchdown_time
    from drake_hopleg.trial.simulate import simulate_drop

    settings = SweepSettings(hi=0.3, tol=0.02, check_stability=False)
    base = sweep_base_config(settings)
    result = evaluate_point(GridPoint(930.0, 1000.0, 10.0, "none"), settings, base)
    low, high = result["safe_height"], result["unsafe_height"]
    assert 0.0 < low < high < 0.3 and high - low <= settings.tol
    assert result["evaluations"] == math.ceil(math.log2(0.3 / 0.02)) + 2
    peaks = {}
    for height in (low, high):
        config = load_scenario("compliant")
        config.controller.current_limit_enabled = True
        config.drop.drop_height = height
        config.drop.horizon = predicted_touchdown_time(config) + settings.post_impact_horizon
        drop = simulate_drop(config)
        peaks[height] = drop.metrics.peak_link_torque
        assert is_safe(drop, drop.config) == (height == low)
    limit = base.safety.link_torque_limit
    assert peaks[low] < limit <= peaks[high]
    assert result["at_safe_height"]["peak_link_torque"] == pytest.approx(peaks[low], rel=1e-9)
    assert result["binding"] and "link torque" in result["binding"][0]
