"""Tests of robust reflex learning, the held-out comparison and the envelope under uncertainty.

The loop is tested on a Drake-free toy built to need robustness (a reward that grows up to a
cliff whose position is the uncertain model parameter); the leg's pieces against the nominal
drop they must reproduce and against closed-form statistics.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import pytest

from drake_hopleg.learning import Parameter, PolicySpace, make_optimizer, run_learning
from drake_hopleg.robust.learn import (
    RiskMeasure,
    RobustSettings,
    cvar,
    recheck_robust,
    run_robust_learning,
)
from drake_hopleg.robust.samples import (
    HELDOUT,
    LEARNING,
    RECHECK,
    ChunkCacheError,
    model_seed,
    run_chunks,
)

SPACE = PolicySpace([Parameter("x", 0.0, 1.0)])
CLIFF = 0.85  # the nominal model's cliff: reward x up to it, 0 beyond
SHIFT = 0.2  # the cliff moves by m ~ U(-SHIFT, SHIFT)


@dataclass(frozen=True)
class CliffModel:
    """The toy's uncertainty: the cliff offset m ~ U(-SHIFT, SHIFT)."""

    @property
    def names(self) -> tuple[str, ...]:
        return ("m",)

    def sample(self, n: int, *, seed: int) -> np.ndarray:
        return np.random.default_rng(seed).uniform(-SHIFT, SHIFT, size=(n, 1))


def cliff_reward(x: float, m: float) -> float:
    return x if x + m < CLIFF else 0.0


@dataclass(frozen=True)
class CliffTrials:
    """r(x; m) = x if x < CLIFF - m else 0: on the nominal model (m = 0) the best x is just
    below 0.85, which falls off the cliff for about half of the models."""

    def __call__(self, values: Sequence[float], params: Sequence[Mapping[str, float]]
                 ) -> list[dict[str, Any]]:
        return [{"reward": cliff_reward(p["x"], values[0]), "failed": False,
                 "tau_max": None} for p in params]

    def at(self, fidelity: str) -> CliffTrials:
        return self  # one fidelity: the re-check only re-scores on common models


@dataclass(frozen=True)
class ModelOnlyTrials:
    """A reward that depends on the model only: 0.5 + m, the same for every candidate."""

    def __call__(self, values, params):
        return [{"reward": 0.5 + float(values[0]), "failed": False} for _ in params]


def _nominal_objective(params: Mapping[str, float]) -> dict[str, Any]:
    return {"reward": cliff_reward(params["x"], 0.0), "failed": False}


def _rlpf(trials: int, seed: int = 0):
    return make_optimizer("rlpf", 1, seed=seed, budget=trials, weighting="sharpened",
                          beta=20.0)


def _heldout_mean(x: float, n: int = 2000, seed: int = 0) -> float:
    models = CliffModel().sample(n, seed=model_seed(seed, HELDOUT))
    return float(np.mean([cliff_reward(x, m) for m in models[:, 0]]))


# --- risk measures ------------------------------------------------------------------------


def test_cvar_closed_form():
    r = np.arange(10.0)  # 0, 1, ..., 9
    assert cvar(r, 0.1) == 0.0  # the worst tenth: one reward
    assert cvar(r, 0.25) == pytest.approx((0 + 1 + 0.5 * 2) / 2.5)
    assert cvar(r, 1.0) == pytest.approx(4.5)
    assert cvar(r[::-1], 0.2) == pytest.approx(0.5)  # order does not matter
    assert cvar([3.0, 7.0], 0.1) == 3.0  # alpha K < 1: the worst
    assert RiskMeasure("mean")(r) == pytest.approx(4.5)
    assert RiskMeasure("cvar", 0.3)(r) == pytest.approx(1.0)


@pytest.mark.parametrize("kwargs, message", [
    (dict(cvar_alpha=1.5), r"robust cvar_alpha must be in \(0, 1\], got 1.5"),
    (dict(cvar_alpha=0.0), r"robust cvar_alpha must be in \(0, 1\], got 0.0"),
    (dict(risk="worst"), r"robust risk must be one of mean, cvar, got 'worst'"),
    (dict(models_per_round=0), r"robust models_per_round must be an integer >= 1, got 0"),
    (dict(trials=10, batch=20), r"robust batch must be <= trials \(10\), got 20"),
    (dict(seed=-1), r"robust seed must be an integer >= 0, got -1"),
])
def test_bad_robust_settings_name_the_option(kwargs, message):
    with pytest.raises(ValueError, match=message) as error:
        RobustSettings(**kwargs)
    assert "\n" not in str(error.value)


# --- the loop on the toy ------------------------------------------------------------------


@pytest.mark.parametrize("risk", ["cvar", "mean"])
def test_robust_learning_beats_nominal_learning_on_the_cliff(risk):
    trials = 60
    nominal = run_learning(_nominal_objective, SPACE, _rlpf(trials), trials=trials, batch=10,
                           progress=False)
    x_nominal = nominal.best_params["x"]
    settings = RobustSettings(trials=trials, batch=10, models_per_round=8, risk=risk,
                              cvar_alpha=0.1, recheck_top=5, recheck_models=64)
    robust = run_robust_learning(CliffTrials(), CliffModel(), SPACE, _rlpf(trials),
                                 settings=settings, progress=False)
    # The reported reflex: the best of the top candidates on 64 common re-check models
    # (the best explored score is partly a lucky round's).
    checked = recheck_robust(robust, CliffTrials(), CliffModel(), settings=settings)
    x_robust = checked.best_params["x"]
    assert checked.models == 64 and checked.rows
    # The nominal learner walks up to the cliff; the robust one keeps a margin.
    assert 0.75 < x_nominal < CLIFF
    assert x_robust < x_nominal - 0.05
    # On held-out models: expected reward of x just below the cliff is about
    # 0.84 * P(m < 0.01) = 0.44; the robust x keeps >= 0.55.
    assert _heldout_mean(x_nominal) < 0.5
    assert _heldout_mean(x_robust) > _heldout_mean(x_nominal) + 0.1
    assert robust.simulations == trials * 8


def test_common_random_numbers_within_a_round_fresh_models_across_rounds():
    settings = RobustSettings(trials=30, batch=10, models_per_round=5, risk="mean",
                              recheck_top=0, seed=7)
    run = run_robust_learning(ModelOnlyTrials(), CliffModel(), SPACE, _rlpf(30),
                              settings=settings, progress=False)
    by_round: dict[int, set[float]] = {}
    for record in run.records:
        by_round.setdefault(record["round"], set()).add(record["reward"])
    # Every candidate of a round saw the same 5 models ...
    assert all(len(scores) == 1 for scores in by_round.values())
    # ... exactly those of the round's LEARNING seed, and every round drew new ones.
    for r, scores in by_round.items():
        models = CliffModel().sample(5, seed=model_seed(7, LEARNING, r))
        assert scores.pop() == pytest.approx(0.5 + float(np.mean(models)))
    assert len({run.records[i]["reward"] for i in (0, 10, 20)}) == 3
    assert run.round_seeds == [model_seed(7, LEARNING, r) for r in range(3)]


def test_advantage_within_the_round():
    from drake_hopleg.robust.learn import within_round_advantage

    records = [{"round": r, "reward": x} for r, x in ((0, 0.1), (0, 0.3), (1, 0.8), (1, 0.9))]
    assert within_round_advantage(records) == pytest.approx([-0.1, 0.1, -0.05, 0.05])


def test_heldout_stream_is_disjoint_from_learning_and_recheck():
    for seed in (0, 1, 12345):
        learning = {model_seed(seed, LEARNING, r) for r in range(2000)}
        assert model_seed(seed, HELDOUT) not in learning
        assert model_seed(seed, RECHECK) not in learning
        assert len({model_seed(seed, HELDOUT), model_seed(seed, RECHECK)}) == 2
        rows = np.vstack([CliffModel().sample(16, seed=s) for s in learning])
        held = CliffModel().sample(200, seed=model_seed(seed, HELDOUT))
        assert not np.isin(held, rows).any()
    assert model_seed(0, HELDOUT) == model_seed(0, HELDOUT)  # reproducible
    with pytest.raises(ValueError, match="model_seed: stream must be an integer >= 0"):
        model_seed(0, -1)


def test_resume_gives_identical_records(tmp_path):
    settings = RobustSettings(trials=40, batch=10, models_per_round=4, recheck_top=0, seed=3)
    full = run_robust_learning(CliffTrials(), CliffModel(), SPACE, _rlpf(40),
                               settings=settings, progress=False)
    path = tmp_path / "robust.checkpoint.json"
    short = RobustSettings(trials=20, batch=10, models_per_round=4, recheck_top=0, seed=3)
    run_robust_learning(CliffTrials(), CliffModel(), SPACE, _rlpf(40), settings=short,
                        checkpoint_path=path, progress=False)
    resumed = run_robust_learning(CliffTrials(), CliffModel(), SPACE, _rlpf(40),
                                  settings=settings, checkpoint_path=path, resume=True,
                                  progress=False)
    assert resumed.resumed_trials == 20
    assert resumed.simulations == 20 * 4
    assert json.dumps(resumed.records, sort_keys=True) == json.dumps(full.records, sort_keys=True)
    assert resumed.best_params == full.best_params
    other = RobustSettings(trials=40, batch=10, models_per_round=8, recheck_top=0, seed=3)
    with pytest.raises(ValueError, match="models_per_round=8"):
        run_robust_learning(CliffTrials(), CliffModel(), SPACE, _rlpf(40), settings=other,
                            checkpoint_path=path, resume=True, progress=False)


# --- chunk records ------------------------------------------------------------------------


@dataclass(frozen=True)
class SquareTask:
    def __call__(self, rows):
        return [{"square": float(row[0]) ** 2} for row in rows]


def test_chunks_resume_and_refuse_edited_or_foreign_files(tmp_path):
    values = np.arange(7.0).reshape(-1, 1)
    first, run = run_chunks("sq", SquareTask(), values, out_dir=tmp_path, settings={"a": 1},
                            chunk=3, executor=None, progress=False)
    assert [r["square"] for r in first] == [x * x for x in range(7)]
    assert (run["chunks"], run["computed"], run["loaded"]) == (3, 3, 0)
    again, run = run_chunks("sq", SquareTask(), values, out_dir=tmp_path, settings={"a": 1},
                            chunk=3, executor=None, progress=False)
    assert again == first and (run["computed"], run["loaded"]) == (0, 3)
    # Other settings: files of their own, the first ones are left alone.
    _, run = run_chunks("sq", SquareTask(), values, out_dir=tmp_path, settings={"a": 2},
                        chunk=3, executor=None, progress=False)
    assert (run["computed"], run["loaded"]) == (3, 0)
    assert len(list(tmp_path.glob("sq-*.json"))) == 6
    path = sorted(tmp_path.glob("sq-*-00001.json"))[0]
    data = json.loads(path.read_text())
    settings_of_path = data["settings"]
    data["results"][0]["square"] = 0.0
    path.write_text(json.dumps(data))
    with pytest.raises(ChunkCacheError, match=f"{path.name} is corrupt or was edited"):
        run_chunks("sq", SquareTask(), values, out_dir=tmp_path, settings=settings_of_path,
                   chunk=3, executor=None, progress=False)
    fresh, run = run_chunks("sq", SquareTask(), values, out_dir=tmp_path,
                            settings=settings_of_path, chunk=3, executor=None, fresh=True,
                            progress=False)
    assert fresh == first and run["computed"] == 3


def test_chunks_on_a_process_pool_match_in_process(tmp_path):
    from drake_hopleg.learning.parallel import make_executor

    values = np.linspace(0.0, 1.0, 9).reshape(-1, 1)
    serial, _ = run_chunks("sq", SquareTask(), values, out_dir=None, settings={}, chunk=2,
                           executor=None, progress=False)
    with make_executor(2) as pool:
        pooled, _ = run_chunks("sq", SquareTask(), values, out_dir=tmp_path, settings={},
                               chunk=2, executor=pool, progress=False)
    assert pooled == serial


def test_robust_rounds_on_a_dask_cluster_match_in_process():
    from drake_hopleg.learning.parallel import make_executor

    settings = RobustSettings(trials=20, batch=10, models_per_round=3, recheck_top=0, seed=5)
    serial = run_robust_learning(CliffTrials(), CliffModel(), SPACE, _rlpf(20),
                                 settings=settings, progress=False)
    with make_executor(1, "local") as dask:
        clustered = run_robust_learning(CliffTrials(), CliffModel(), SPACE, _rlpf(20),
                                        settings=settings, executor=dask, progress=False)
    assert clustered.records == serial.records


def test_safe_height_with_95_percent_probability():
    from drake_hopleg.robust.envelope import summarize_heights

    heights = [h / 100 for h in range(1, 101)]  # 1 ... 100 cm
    summary = summarize_heights(heights)
    assert summary["safe_95"] == pytest.approx(0.05)  # 96 of 100 models safe at 5 cm
    assert np.mean(np.array(heights) >= summary["safe_95"]) >= 0.95
    assert summary["median"] == pytest.approx(0.505)
    assert summarize_heights([None, 0.2])["min"] == 0.0  # no safe height counts as 0 m


# --- the leg ------------------------------------------------------------------------------


def test_model_trials_on_the_nominal_model_reproduce_the_nominal_drop():
    from drake_hopleg.landing.objective import DropObjective
    from drake_hopleg.robust.drops import ModelDropTrials
    from drake_hopleg.robust.uncertainty import load_uncertainty
    from drake_hopleg.scenario import load_scenario

    config = load_scenario("rigid")
    config.drop.horizon = 0.35
    uncertainty = load_uncertainty()
    trials = ModelDropTrials.from_config(config, uncertainty, case="rigid")
    reflexes = [{"t1": 0.18, "duration": 0.05, "theta_r": 0.3},
                {"t1": 0.0, "t2": 0.0, "theta_r": 0.0}]
    nominal = trials(uncertainty.nominal_values(trials.config()), reflexes)
    objective = DropObjective.from_config(config, case="rigid")
    for outcome, params in zip(nominal, reflexes, strict=True):
        expected = objective(params)
        assert outcome["tau_max"] == pytest.approx(expected["tau_max"], rel=1e-12)
        assert outcome["reward"] == pytest.approx(expected["reward"], rel=1e-12)
        # The paper's 0.2 m drop takes the drive over its 123 N m gearbox limit.
        assert outcome["over_link_torque"] and not outcome["safe"]
    # A stiffer floor raises tau* (same reflex, same everything else).
    values = uncertainty.nominal_values(trials.config())
    values[uncertainty.names.index("ground.stiffness")] = 100e3
    stiff = trials(values, reflexes[1:])[0]
    assert stiff["tau_max"] > nominal[1]["tau_max"] + 5.0


def test_run_robust_tiny_plan_writes_the_report_and_resumes(tmp_path):
    from drake_hopleg.robust.envelope import EnvelopeSearch
    from drake_hopleg.robust.stage import RobustPlan, run_robust

    plan = RobustPlan(nominal_trials=4, nominal_recheck_top=1,
                      robust=RobustSettings(trials=4, batch=4, models_per_round=2,
                                            recheck_top=1, recheck_models=2),
                      heldout_models=2, envelope_models=1,
                      envelope=EnvelopeSearch(hi=0.3, tol=0.1, post_impact_horizon=0.15))
    first = run_robust(tmp_path, plan=plan, workers=1, progress=False, cases=("compliant",))
    summary = (tmp_path / "summary.md").read_text()
    assert "## Held-out comparison" in summary and "**compliant_contact**" in summary
    assert "safe with 95 % probability" in summary
    for name in ("heldout.csv", "envelope.csv", "reflexes.csv", "robust.json",
                 "robust_heldout.png"):
        assert (tmp_path / name).exists(), name
    held = first["heldout"]["compliant"]["strategies"]
    assert set(held) == {"none", "nominal", "robust"}
    assert all(s["models"] == 2 for s in held.values())
    assert math.isfinite(held["none"]["tau_median"]) and held["none"]["tau_median"] > 100.0
    envelope = first["envelope"]["compliant"]["strategies"]
    assert set(envelope) == {"none", "nominal", "robust", "contact", "contact_robust"}
    # A reflex layered on the passive envelope never lowers it.
    assert all(s["median"] >= envelope["none"]["median"] for s in envelope.values())
    again = run_robust(tmp_path, plan=plan, workers=1, progress=False, cases=("compliant",))
    assert again["heldout"] == first["heldout"]
    assert again["envelope"] == first["envelope"]
    pulses = [(r["case"], r["trigger"], r["reflex"], r["t1"], r["t2"], r["theta_r"])
              for r in first["reflexes"]]
    assert pulses == [(r["case"], r["trigger"], r["reflex"], r["t1"], r["t2"], r["theta_r"])
                      for r in again["reflexes"]]
    # The study redraws the figure and the summary from robust.json alone.
    summary = (tmp_path / "summary.md").read_text()
    (tmp_path / "summary.md").unlink()
    (tmp_path / "robust_heldout.png").unlink()
    assert _robust_study().main(["--plot-only", "--out", str(tmp_path)]) == 0
    assert (tmp_path / "summary.md").read_text() == summary
    assert (tmp_path / "robust_heldout.png").exists()


def _robust_study():
    from hopleg_test_support import load_study

    return load_study("robust_reflex")


def test_cli_rejects_a_negative_seed(capsys):
    from drake_hopleg.cli import main

    assert main(["robust", "--seed", "-1", "--out", "unused"]) == 2
    assert "--seed must be >= 0" in capsys.readouterr().err


def test_the_robust_loop_loads_no_pydrake():
    import os
    import subprocess
    import sys
    from pathlib import Path

    code = ("import sys\nimport drake_hopleg.robust.learn, drake_hopleg.robust.samples\n"
            "print(sum(m == 'pydrake' or m.startswith('pydrake.') for m in sys.modules))\n")
    root = Path(__file__).resolve().parents[1]
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(
        [str(root), *filter(None, [os.environ.get("PYTHONPATH")])]))
    run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True, timeout=120, env=env, cwd=root)
    assert run.stdout.strip() == "0"
