"""The sensitivity wrapper against closed forms (Ishigami's Sobol' indices, a linear model's
Morris effects), its resumable per-chunk evaluation, and the leg's model function."""

import json
import math

import numpy as np
import pytest

from drake_hopleg.learning.parallel import make_executor
from drake_hopleg.robust.indices import (
    DesignCacheError,
    evaluate_design,
    morris_design,
    morris_indices,
    sobol_design,
    sobol_indices,
    top_parameters,
)
from drake_hopleg.robust.sensitivity import LegOutputs, SensitivitySettings, run_sensitivity
from drake_hopleg.robust.uncertainty import UncertainParameter, UncertaintyModel
from drake_hopleg.scenario import load_scenario

# Three fields whose allowed range is [-pi, pi]: the toy model only uses their values.
ISHIGAMI_FIELDS = ("controller.knee_reference", "drop.initial_knee_angle",
                   "leg.knee_upper_limit")
A, B = 7.0, 0.1


def ishigami(x: np.ndarray) -> dict[str, float]:
    """The Ishigami function sin x1 + a sin^2 x2 + b x3^4 sin x1 (a = 7, b = 0.1)."""
    return {"y": math.sin(x[0]) + A * math.sin(x[1]) ** 2 + B * x[2] ** 4 * math.sin(x[0])}


def ishigami_indices() -> tuple[list[float], list[float]]:
    """The closed-form first-order and total indices of `ishigami` for x ~ U(-pi, pi)^3."""
    pi = math.pi
    v1 = 0.5 * (1.0 + B * pi ** 4 / 5.0) ** 2
    v2 = A ** 2 / 8.0
    v13 = B ** 2 * pi ** 8 * (1.0 / 18.0 - 1.0 / 50.0)
    total = v1 + v2 + v13
    return [v1 / total, v2 / total, 0.0], [(v1 + v13) / total, v2 / total, v13 / total]


def ishigami_model() -> UncertaintyModel:
    return UncertaintyModel(tuple(UncertainParameter(f, "uniform", -math.pi, math.pi, False, "toy")
                                  for f in ISHIGAMI_FIELDS))


# A linear toy with parameters of different units and ranges: y = sum c_j v_j.
LINEAR = (("ground.stiffness", 1e4, 1e5, 2e-3), ("ground.friction", 0.5, 1.0, 30.0),
          ("leg.knee_damping", 0.5, 2.0, 1.0), ("leg.hip_damping", 0.025, 0.1, 0.0))


def linear(values: np.ndarray) -> dict[str, float]:
    return {"y": float(sum(c * v for (_, _, _, c), v in zip(LINEAR, values, strict=True)))}


def linear_model() -> UncertaintyModel:
    return UncertaintyModel(tuple(UncertainParameter(f, "uniform", lo, hi, False, "toy")
                                  for f, lo, hi, _ in LINEAR))


def test_ishigami_sobol_indices_are_recovered(tmp_path):
    model = ishigami_model()
    unit = sobol_design(model, n=2048, seed=3)
    run = evaluate_design(ishigami, model, unit, store=tmp_path, identity={"toy": "ishigami"},
                          chunk_size=1024, progress=False)
    assert run.computed == 2048 * 5 and run.loaded == 0
    rows = {r["parameter"]: r for r in sobol_indices(model, run.outputs["y"], seed=0)}
    s1, st = ishigami_indices()
    assert s1 == pytest.approx([0.3139, 0.4424, 0.0], abs=1e-4)  # the textbook values
    assert st == pytest.approx([0.5576, 0.4424, 0.2437], abs=1e-4)
    for j, name in enumerate(ISHIGAMI_FIELDS):
        assert rows[name]["S1"] == pytest.approx(s1[j], abs=0.04), name
        assert rows[name]["ST"] == pytest.approx(st[j], abs=0.04), name
        assert 0.0 < rows[name]["ST_conf"] < 0.1
    assert [r["parameter"] for r in sorted(rows.values(), key=lambda r: r["rank"])] == [
        ISHIGAMI_FIELDS[0], ISHIGAMI_FIELDS[1], ISHIGAMI_FIELDS[2]]


def test_morris_mu_star_of_a_linear_model_is_coefficient_times_range(tmp_path):
    model = linear_model()
    unit = morris_design(model, trajectories=10, levels=4, seed=0)
    assert unit.shape == (10 * (model.dimension + 1), model.dimension)
    run = evaluate_design(linear, model, unit, store=tmp_path, identity={"toy": "linear"},
                          progress=False)
    rows = morris_indices(model, unit, run.outputs["y"], levels=4)
    expected = {f: abs(c) * (hi - lo) for f, lo, hi, c in LINEAR}  # 180, 15, 1.5, 0
    for row in rows:
        assert row["mu_star"] == pytest.approx(expected[row["parameter"]], rel=1e-9, abs=1e-9)
        assert row["sigma"] == pytest.approx(0.0, abs=1e-9)  # no interaction, no curvature
    assert [r["parameter"] for r in rows] == [f for f, *_ in LINEAR]
    assert [r["rank"] for r in rows] == [1, 2, 3, 4]
    assert top_parameters([rows], 2) == ["ground.stiffness", "ground.friction"]


def test_a_design_resumes_from_its_chunks_and_refuses_foreign_ones(tmp_path):
    model = linear_model()
    unit = morris_design(model, trajectories=4, seed=1)  # 20 rows, 3 chunks of 8
    first = evaluate_design(linear, model, unit, store=tmp_path, identity={"v": 1},
                            chunk_size=8, progress=False)
    chunks = sorted(tmp_path.glob("chunk_*.json"))
    assert len(chunks) == 3
    again = evaluate_design(linear, model, unit, store=tmp_path, identity={"v": 1},
                            chunk_size=8, progress=False)
    assert (again.computed, again.loaded) == (0, 20)
    np.testing.assert_array_equal(again.outputs["y"], first.outputs["y"])
    # A killed run: one chunk missing is recomputed, the others are loaded.
    chunks[1].unlink()
    resumed = evaluate_design(linear, model, unit, store=tmp_path, identity={"v": 1},
                              chunk_size=8, progress=False)
    assert (resumed.computed, resumed.loaded) == (8, 12)
    np.testing.assert_array_equal(resumed.outputs["y"], first.outputs["y"])
    # Another model function (identity) or an edited file is refused, naming the file.
    with pytest.raises(DesignCacheError, match=r"chunk_00000\.json: holds other rows"):
        evaluate_design(linear, model, unit, store=tmp_path, identity={"v": 2},
                        chunk_size=8, progress=False)
    data = json.loads(chunks[0].read_text())
    data["outputs"][0]["y"] += 1.0
    chunks[0].write_text(json.dumps(data))
    with pytest.raises(DesignCacheError, match=r"chunk_00000\.json: corrupt or edited"):
        evaluate_design(linear, model, unit, store=tmp_path, identity={"v": 1},
                        chunk_size=8, progress=False)
    fresh = evaluate_design(linear, model, unit, store=tmp_path, identity={"v": 1},
                            chunk_size=8, progress=False, fresh=True)
    np.testing.assert_array_equal(fresh.outputs["y"], first.outputs["y"])


def test_process_workers_give_the_serial_outputs(tmp_path):
    model = ishigami_model()
    unit = sobol_design(model, n=16, seed=0)
    serial = evaluate_design(ishigami, model, unit, store=tmp_path / "a", identity={},
                             progress=False)
    with make_executor(2) as executor:
        pooled = evaluate_design(ishigami, model, unit, store=tmp_path / "b", identity={},
                                 executor=executor, progress=False)
    np.testing.assert_array_equal(pooled.outputs["y"], serial.outputs["y"])


def test_bad_designs_and_outputs_are_refused():
    model = linear_model()
    with pytest.raises(ValueError, match="power of 2"):
        sobol_design(model, n=12, seed=0)
    with pytest.raises(ValueError, match="levels must be even"):
        morris_design(model, trajectories=4, levels=3, seed=0)
    unit = morris_design(model, trajectories=2, seed=0)
    y = np.ones(len(unit))
    y[3] = np.nan
    with pytest.raises(ValueError, match=r"^tau: 1 of 10 outputs are not finite"):
        morris_indices(model, unit, y, name="tau")
    with pytest.raises(ValueError, match="sobol_n_height must be a power of 2"):
        SensitivitySettings(sobol_n_height=6)
    with pytest.raises(ValueError, match="strategies"):
        SensitivitySettings(strategies=("always",))


def _drop_model() -> UncertaintyModel:
    return UncertaintyModel((
        UncertainParameter("ground.stiffness", "loguniform", 1e4, 1e5, False, "test"),
        UncertainParameter("drop.drop_height", "uniform", -0.01, 0.01, True, "test")))


def test_the_leg_function_sees_a_higher_drop_and_a_stiffer_floor():
    settings = SensitivitySettings(height_hi=0.16, height_tol=0.0025)
    config = load_scenario("compliant")
    drop = LegOutputs(config, _drop_model(), None, math.inf, settings, measure="drop")
    nominal = drop([30e3, 0.0])
    higher = drop([30e3, 0.01])
    stiffer = drop([100e3, 0.0])
    assert nominal["drops"] == 1.0
    assert nominal["tau_max"] == pytest.approx(178.0, rel=0.02)  # the paper's compliant case
    assert higher["tau_max"] > nominal["tau_max"] + 1.0
    assert stiffer["peak_motor_torque"] > nominal["peak_motor_torque"]
    # The offset is an error of the height estimate: a robot that drops 1 cm further than it
    # believes finds its (believed) safe height 1 cm lower, the true boundary does not move.
    height = LegOutputs(config, _drop_model(), None, math.inf, settings, measure="height")
    low = height([30e3, 0.01])["max_safe_height"]
    high = height([30e3, -0.01])["max_safe_height"]
    assert high - low == pytest.approx(0.02, abs=2 * settings.height_tol)


@pytest.mark.slow
def test_the_stage_writes_indices_with_intervals_and_a_computed_summary(tmp_path):
    settings = SensitivitySettings(
        cases=("rigid",), strategies=("none",),
        parameters=("ground.stiffness", "transmission.damping"), morris_trajectories=2,
        sobol_top=2, sobol_n_drop=2, sobol_n_height=2, height_hi=0.12, height_tol=0.04)
    summary = run_sensitivity(tmp_path, settings=settings, progress=False)
    section = summary["sections"][0]
    assert section["trials"] == 2 * 3 + 2 * 4 + 2 * 4  # Morris r (d + 1), Sobol' N (k + 2)
    assert section["trials_computed"] == section["trials"] and summary["trials_per_s"] > 0
    # The floor's stiffness drives the rigid leg's torques far more than the gearbox damping.
    tau = {r["parameter"]: r for r in section["morris"]["tau_max"]}
    assert tau["ground.stiffness"]["mu_star"] > tau["transmission.damping"]["mu_star"]
    for name in ("morris.csv", "morris.md", "sobol.csv", "sobol.md", "sensitivity.png",
                 "sensitivity.svg", "summary.md", "summary.json"):
        assert (tmp_path / name).stat().st_size > 0, name
    header = (tmp_path / "sobol.csv").read_text().splitlines()[0]
    assert header == "case,strategy,output,rank,parameter,S1,S1_conf,ST,ST_conf"
    text = (tmp_path / "summary.md").read_text()
    first = section["sobol"]["tau_max"][0]
    assert f"`{first['parameter']}` matters most (total index ST = {first['ST']:.2f} ± " in text
    # A second call resumes every design from its chunks.
    again = run_sensitivity(tmp_path, settings=settings, progress=False)
    assert again["trials_computed"] == 0
    text = (tmp_path / "summary.md").read_text()  # says what was computed before and now
    assert f"all {section['trials']} loaded from an earlier run" in text and "nan" not in text
    assert again["sections"][0]["sobol"] == section["sobol"]
