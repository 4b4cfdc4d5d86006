"""The early stop (`drake_hopleg.trial.decided`): a trial stopped with its outcome decided has the
outcome of the trial run to its horizon.  A subset of the verification sets of
studies/bench_early_stop.py (which runs them in full: `python studies/bench_early_stop.py`)."""

from __future__ import annotations

import importlib.util
import math
import sys
from pathlib import Path

import numpy as np
import pytest

from drake_hopleg.scenario import load_scenario
from drake_hopleg.trial.metrics import compute_metrics, horizon_log_end
from drake_hopleg.trial.simulate import simulate_drop, with_fidelity

_SCRIPT = Path(__file__).resolve().parents[1] / "studies" / "bench_early_stop.py"


def _bench():
    spec = importlib.util.spec_from_file_location("bench_early_stop", _SCRIPT)
    module = importlib.util.module_from_spec(spec)
    sys.modules.setdefault("bench_early_stop", module)
    spec.loader.exec_module(module)
    return module


@pytest.mark.parametrize("fidelity", ["fast", "accurate"])
def test_reference_landings_identical_and_some_stop(fidelity):
    bench = _bench()
    rows = bench.run(bench.reference_trials(), [fidelity])
    assert [r["differ"] for r in rows] == [[], [], [], []]
    # The two landings without a reflex settle before the horizon (the compliant one after its
    # bounce), and stop there: the rule is not vacuous.
    stopped = [r["stopped_at"] for r in rows]
    assert stopped[0] is not None and 0.43 < stopped[0] < 0.5
    assert stopped[2] is not None and 0.37 < stopped[2] < 0.5


@pytest.mark.slow
@pytest.mark.parametrize("fidelity", ["fast", "accurate"])
def test_random_reflexes_and_envelope_points_identical(fidelity):
    bench = _bench()
    trials = bench.random_reflex_trials(4, seed=3) + bench.envelope_trials(
        kh=(930.0, 6000.0), impedances=((2500.0, 25.0),), heights=(0.05, 0.4))
    rows = bench.run(trials, [fidelity])
    assert all(not r["differ"] for r in rows), [r for r in rows if r["differ"]]
    assert any(r["stopped_at"] is not None for r in rows)


def test_stopped_series_ends_where_it_stopped_and_says_so():
    config = with_fidelity(load_scenario("rigid"), "fast")
    full, early = simulate_drop(config), simulate_drop(config, stop="decided")
    assert full.stopped_at is None and early.stopped_at is not None
    assert early.series.time[-1] == pytest.approx(early.stopped_at, abs=1e-12)
    n = early.series.time.size
    for name, values in early.series.as_dict().items():  # the same run up to the stop
        np.testing.assert_array_equal(values, getattr(full.series, name)[:n], err_msg=name)


def test_metrics_of_a_stopped_series_count_the_whole_horizon():
    """compute_metrics(stopped_at=...) on a truncated series: the energy budget and the
    saturation fraction are those of the horizon (the samples left out are unsaturated)."""
    config = with_fidelity(load_scenario("compliant"), "fast")
    config.drop.horizon = 0.4012  # not on the log grid: the last sample is at 0.401
    full = simulate_drop(config)
    assert full.series.time[-1] == horizon_log_end(config)
    series = full.series
    k = int(np.searchsorted(series.time, 0.35))
    unsaturated = series.voltage_saturated[k:] < 0.5
    assert unsaturated.all(), "pick a cut after the last saturated sample"
    cut = type(series)(**{name: v[:k + 1] for name, v in series.as_dict().items()})
    m = compute_metrics(cut, config, stopped_at=float(series.time[k]))
    assert m.energy_budget == full.metrics.energy_budget
    assert m.current_bound == full.metrics.current_bound
    assert m.voltage_saturation_fraction == full.metrics.voltage_saturation_fraction
    assert math.isnan(m.settle_rms_knee_velocity)


def test_long_horizon_runs_to_its_end():
    """The settling check needs the horizon's last 0.5 s: a 1.5 s run is never stopped."""
    config = with_fidelity(load_scenario("rigid"), "fast")
    config.drop.drop_height, config.drop.horizon = 0.02, 1.5
    result = simulate_drop(config, stop="decided")
    assert result.stopped_at is None
    assert math.isfinite(result.metrics.settle_rms_knee_velocity)


def test_unknown_stop_rule_is_one_line_error():
    with pytest.raises(ValueError, match="stop must be one of horizon, decided"):
        simulate_drop(load_scenario("rigid"), stop="soon")
