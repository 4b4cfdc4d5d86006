"""The uncertainty model: shipped defaults, reproducible sampling inside the ranges, the inverse
CDFs against closed forms, and one-line errors naming the field for bad distributions."""

import math
import tomllib
from pathlib import Path

import numpy as np
import pytest

from drake_hopleg.robust.uncertainty import (
    DISTRIBUTIONS,
    UNCERTAINTY_FILE,
    UncertainParameter,
    UncertaintyModel,
    load_uncertainty,
    uncertainty_names,
)
from drake_hopleg.scenario import ConfigError, load_scenario, parameter_table

ROOT = Path(__file__).resolve().parents[1]


def _model(entries: str) -> UncertaintyModel:
    return load_uncertainty("m", text="m:\n" + entries)


def test_default_model_covers_the_assumed_physics_and_the_ground():
    model = load_uncertainty()
    names = set(model.names)
    assert {"ground.stiffness", "ground.damping", "ground.friction", "drop.drop_height",
            "reflex.detection_latency", "reflex.filter_time_constant", "transmission.damping",
            "leg.knee_damping", "leg.thigh_inertia", "leg.shank_com"} <= names
    by_name = {p.field: p for p in model.parameters}
    assert (by_name["ground.stiffness"].lo, by_name["ground.stiffness"].hi) == (10e3, 100e3)
    assert (by_name["ground.damping"].lo, by_name["ground.damping"].hi) == (300.0, 3000.0)
    assert (by_name["ground.friction"].lo, by_name["ground.friction"].hi) == (0.5, 1.0)
    height = by_name["drop.drop_height"]
    assert height.relative and (height.lo, height.hi) == (-0.01, 0.01)
    latency = by_name["reflex.detection_latency"]
    assert (latency.lo, latency.hi) == (0.0, 0.005)
    assert all(p.source.strip() for p in model.parameters)
    # Every range contains the nominal value of both of the paper's cases.
    for case in ("compliant", "rigid"):
        nominal = model.nominal_values(load_scenario(case))
        lo = np.array([p.lo for p in model.parameters])
        hi = np.array([p.hi for p in model.parameters])
        assert np.all((lo <= nominal) & (nominal <= hi)), case
    # Every [A]-tagged damping, inertia and CoM of the leg and transmission is varied.
    tagged = {row["name"] for row in parameter_table() if row["tag"] == "[A]"
              and any(word in row["name"] for word in ("damping", "inertia", "_com"))}
    assert tagged <= names, tagged - names


def test_the_yaml_ships_as_package_data():
    config = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))
    setuptools = config["tool"]["setuptools"]
    assert "drake_hopleg.robust" in setuptools["packages"]
    assert UNCERTAINTY_FILE.name in setuptools["package-data"]["drake_hopleg.robust"]
    assert "default" in uncertainty_names()
    assert any(dep.lower().startswith("salib") for dep in config["project"]["dependencies"])


def test_sampling_is_reproducible_and_inside_the_ranges():
    model = load_uncertainty()
    a = model.sample(2000, seed=7)
    b = model.sample(2000, seed=7)
    c = model.sample(2000, seed=8)
    assert a.shape == (2000, model.dimension)
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)
    lo = np.array([p.lo for p in model.parameters])
    hi = np.array([p.hi for p in model.parameters])
    assert np.all((a >= lo) & (a <= hi))
    # The samples spread over the range (not stuck at a point).
    assert np.all(a.max(axis=0) - a.min(axis=0) > 0.9 * (hi - lo))
    # A subset samples its own columns, in the order asked for.
    sub = model.subset(["ground.damping", "ground.stiffness"])
    assert sub.names == ("ground.damping", "ground.stiffness")
    assert sub.sample(5, seed=1).shape == (5, 2)


def test_inverse_cdfs_match_closed_forms():
    model = _model("""
  ground.stiffness: {distribution: loguniform, lo: 1.0e4, hi: 1.0e5, source: s}
  ground.friction: {distribution: uniform, lo: 0.5, hi: 1.0, source: s}
  drop.drop_height: {distribution: normal, lo: -0.01, hi: 0.01, relative: true, source: s}
""")
    u = np.array([[0.0, 0.0, 0.5], [0.5, 0.25, 0.0], [1.0, 1.0, 1.0]])
    v = model.from_unit(u)
    # loguniform: 10^(4 + u); uniform: lo + u (hi - lo); truncated normal: median 0, ends lo, hi.
    np.testing.assert_allclose(v[:, 0], [1e4, 10 ** 4.5, 1e5], rtol=1e-12)
    np.testing.assert_allclose(v[:, 1], [0.5, 0.625, 1.0], rtol=1e-12)
    np.testing.assert_allclose(v[:, 2], [0.0, -0.01, 0.01], atol=1e-15)
    # The truncated normal has sigma = (hi - lo)/4 before truncation at +-2 sigma: the
    # variance of N(0, 1) truncated to [-2, 2] is 1 - 4 phi(2) / (2 Phi(2) - 1) = 0.7737.
    rng = np.random.Generator(np.random.PCG64(0))
    samples = model.from_unit(rng.random((200_000, 3)))[:, 2]
    phi2 = math.exp(-2.0) / math.sqrt(2.0 * math.pi)
    variance = 1.0 - 4.0 * phi2 / math.erf(2.0 / math.sqrt(2.0))
    assert samples.std() == pytest.approx(0.005 * math.sqrt(variance), rel=0.01)
    # The loguniform's log is uniform: mean of log10 is 4.5.
    logs = np.log10(model.from_unit(rng.random((200_000, 3)))[:, 0])
    assert logs.mean() == pytest.approx(4.5, abs=0.005)
    problem = model.salib_problem()
    assert problem["names"] == ["ground.stiffness", "ground.friction", "drop.drop_height"]
    assert problem["dists"] == ["logunif", "unif", "truncnorm"]
    assert problem["num_vars"] == 3


def test_apply_sets_absolute_values_and_adds_relative_offsets():
    model = _model("""
  ground.stiffness: {distribution: uniform, lo: 1.0e4, hi: 1.0e5, source: s}
  drop.drop_height: {distribution: uniform, lo: -0.01, hi: 0.01, relative: true, source: s}
""")
    base = load_scenario("rigid", overrides=["drop.drop_height=0.3"])
    out = model.apply(base, [2.5e4, -0.004])
    assert out.ground.stiffness == 2.5e4
    assert out.drop.drop_height == pytest.approx(0.296, abs=1e-15)
    assert base.ground.stiffness == 30e3 and base.drop.drop_height == 0.3  # a copy
    assert out.transmission.stiffness == 6000.0
    with pytest.raises(ValueError, match="expected 2 values"):
        model.apply(base, [1.0])
    # A relative offset that leaves the field's range is a ConfigError naming the field.
    with pytest.raises(ConfigError, match=r"^drop\.drop_height = .* out of range"):
        model.apply(load_scenario("compliant", overrides=["drop.drop_height=0.0"]),
                    [2e4, -0.01])


@pytest.mark.parametrize("entry, message", [
    ("ground.stiffness: {distribution: uniform, lo: 5.0e4, hi: 1.0e4, source: s}",
     r"^ground\.stiffness: lo = 50000.0 must be < hi = 10000.0 N/m"),
    ("ground.stiffness: {distribution: uniform, lo: -1000.0, hi: 1.0e4, source: s}",
     r"^ground\.stiffness: the range \[-1000.0, 10000.0\] N/m leaves the field's allowed "
     r"range \(0.0, 1000000000.0\] N/m$"),
    ("ground.stifness: {distribution: uniform, lo: 1.0, hi: 2.0, source: s}",
     r"^ground\.stifness: unknown uncertain parameter"),
    ("ground.damping: {distribution: gaussian, lo: 1.0, hi: 2.0, source: s}",
     r"^ground\.damping\.distribution: 'gaussian' is not one of uniform, loguniform, normal$"),
    ("ground.damping: {distribution: loguniform, lo: 0.0, hi: 2.0, source: s}",
     r"^ground\.damping: a loguniform range needs absolute bounds 0 < lo < hi"),
    ("ground.damping: {distribution: uniform, lo: 1.0, hi: 2.0}",
     r"^ground\.damping\.source: missing"),
    ("ground.damping: {distribution: uniform, lo: 1.0, hi: 2.0, source: s, sigma: 1}",
     r"^ground\.damping\.sigma: unknown key"),
    ("ground.damping: {distribution: uniform, lo: one, hi: 2.0, source: s}",
     r"^ground\.damping\.lo: expected a number"),
    ("reflex.trigger: {distribution: uniform, lo: 1.0, hi: 2.0, source: s}",
     r"^reflex\.trigger: unknown uncertain parameter"),
    ("ground.damping: {distribution: uniform, lo: 1.0, hi: 2.0, source: s}\n"
     "  ground.damping: {distribution: uniform, lo: 1.0, hi: 3.0, source: s}",
     r"ground\.damping: the key is given twice"),
])
def test_bad_distributions_name_the_field(entry, message):
    with pytest.raises(ConfigError, match=message) as info:
        _model("  " + entry + "\n")
    assert "\n" not in str(info.value)


def test_bad_model_names_and_files():
    with pytest.raises(ConfigError, match=r"no model named 'nope'; allowed: default"):
        load_uncertainty("nope")
    with pytest.raises(ConfigError, match="cannot read"):
        load_uncertainty(filename="/nonexistent/uncertainty.yaml")
    with pytest.raises(ConfigError, match=r"^leg\.knee_damping: not a parameter of this"):
        load_uncertainty().subset(["ground.stiffness"]).subset(["leg.knee_damping"])
    with pytest.raises(ValueError, match=r"shape \(n, 2\)"):
        _model("""
  ground.stiffness: {distribution: uniform, lo: 1.0e4, hi: 1.0e5, source: s}
  ground.damping: {distribution: uniform, lo: 1.0, hi: 2.0, source: s}
""").from_unit(np.zeros((3, 3)))


def test_parameters_are_typed_values():
    p = UncertainParameter("leg.knee_damping", "loguniform", 0.5, 2.0, False, "s")
    assert p.unit == "N m s/rad" and p.tag == "[A]"
    assert set(DISTRIBUTIONS) == {"uniform", "loguniform", "normal"}
    with pytest.raises(ConfigError, match=r"^leg\.knee_damping: the parameter is given twice"):
        UncertaintyModel((p, p))
