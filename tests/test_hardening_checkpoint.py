"""Checkpoints and sweep point files are not trusted: every record is validated on load, a bad
file is refused before any work with one line naming the record and the field, and the file is
left untouched.  Property-based: any mutation of a valid file loads to the same result or is
refused with a CheckpointError."""

from __future__ import annotations

import copy
import json
import math
from pathlib import Path
from typing import Any

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from drake_hopleg.envelope import SweepCacheError, SweepSettings, make_grid, run_sweep
from drake_hopleg.learning import C1, RLPF, load_checkpoint, run_learning
from drake_hopleg.learning.checkpoint import CheckpointError, checkpoint_digest

SPACE = C1.space()
CALLS: list[float] = []


class CountingObjective:
    """C1 that counts its calls (to prove nothing ran before an error)."""

    def __repr__(self) -> str:
        return "CountingObjective()"

    def __call__(self, params: dict[str, float]) -> dict[str, Any]:
        CALLS.append(params["x"])
        return {"reward": float(C1(params["x"])), "failed": params["x"] > 0.9,
                "tau_max": 10.0 * params["x"]}


def _run(path: Path, trials: int = 8, **kwargs: Any):
    return run_learning(CountingObjective(), SPACE, RLPF(1, budget=16, seed=3, n_init=4),
                        trials=trials, batch=4, checkpoint_path=path, progress=False, **kwargs)


@pytest.fixture(scope="module")
def valid(tmp_path_factory) -> tuple[Path, str]:
    path = tmp_path_factory.mktemp("ckpt") / "checkpoint.json"
    _run(path)
    return path, path.read_text()


def _edited(tmp_path: Path, text: str, edit) -> Path:
    data = json.loads(text)
    edit(data)
    path = tmp_path / "checkpoint.json"
    path.write_text(json.dumps(data, indent=2, sort_keys=True))
    return path


def _rehash(data: dict[str, Any]) -> None:
    data["sha256"] = checkpoint_digest(data)


def _set(record: int, field: str, value: Any, *, in_state: bool = False, rehash: bool = False):
    def edit(data):
        data["records"][record][field] = value
        if in_state:
            column = {"reward": "rewards", "u": "u", "failed": "failed"}[field]
            data["optimizer_state"]["particles"][column][record] = value
        if rehash:
            _rehash(data)
    return edit


def _set_param(record: int, value: Any):
    def edit(data):
        data["records"][record]["params"]["x"] = value
        _rehash(data)
    return edit


@pytest.mark.parametrize(("edit", "match"), [
    # A hand-edited reward: the optimizer state disagrees.
    (_set(2, "reward", 0.999), r"record 2\.reward: 0\.999 differs from the optimizer state"),
    # ... edited consistently in both places: the content hash catches it.
    (_set(2, "reward", 0.999, in_state=True), "sha256: the content hash does not match"),
    # Malformed values, each named by record and field even with a recomputed hash.
    # A NaN: not strict JSON, refused when the file is read.
    (_set(1, "reward", math.nan, in_state=True, rehash=True), "NaN is not strict JSON"),
    (_set(1, "reward", -0.5, in_state=True, rehash=True), r"record 1\.reward"),
    (_set(1, "reward", "high", rehash=True), r"record 1\.reward"),
    (_set_param(3, 4.2), r"record 3\.params\.x: 4\.2 is outside the policy box"),
    (_set_param(3, 0.5), r"record 3\.params\.x: 0\.5 does not match its unit coordinate"),
    (_set(0, "u", [1.5], in_state=True, rehash=True), r"record 0\.u: must be 1 numbers in "
     r"\[0, 1\]"),
    (_set(5, "trial", -1, rehash=True), r"record 5\.trial: must be 5"),
    (_set(5, "round", 7, rehash=True), r"record 5\.round: must be 1"),
    (_set(4, "attempts", 0, rehash=True), r"record 4\.attempts: must be an integer >= 1"),
    (_set(4, "failed", "no", rehash=True), r"record 4\.failed"),
    (lambda d: (d["records"][6].pop("metrics"), _rehash(d)), r"record 6: missing fields"),
    (lambda d: (d["records"].pop(), _rehash(d)), "not a whole number of rounds"),
    (lambda d: (d["settings"].update(batch=0), _rehash(d)), "settings.batch"),
    (lambda d: (d["settings"].update(space=[{"name": "x", "lo": 1, "hi": 0}]), _rehash(d)),
     "settings.space"),
    (lambda d: d.pop("sha256"), "missing 'sha256'"),
    (lambda d: d["records"][0]["metrics"].update(tau_max=1.0), "content hash"),
])
def test_an_edited_checkpoint_is_refused_before_any_trial(valid, tmp_path, edit, match):
    path = _edited(tmp_path, valid[1], edit)
    before = path.read_bytes()
    CALLS.clear()
    with pytest.raises(CheckpointError, match=match) as error:
        _run(path, trials=16, resume=True)
    assert CALLS == []  # refused before any work
    assert "\n" not in str(error.value)
    assert path.read_bytes() == before


def test_a_checkpoint_folder_in_place_of_the_file_is_a_checkpoint_error(tmp_path):
    (tmp_path / "checkpoint.json").mkdir()
    with pytest.raises(CheckpointError, match="cannot be read"):
        load_checkpoint(tmp_path / "checkpoint.json")


def test_the_valid_file_resumes_bit_identically(valid, tmp_path):
    path = tmp_path / "checkpoint.json"
    path.write_text(valid[1])
    uninterrupted = _run(tmp_path / "whole.json", trials=16)
    assert _run(path, trials=16, resume=True).records == uninterrupted.records


# --- property-based: any mutation loads to the same data or is refused -------------------------


def _paths(obj: Any, prefix: tuple = ()) -> list[tuple]:
    out = [prefix]
    if isinstance(obj, dict):
        for key, value in obj.items():
            out += _paths(value, (*prefix, key))
    elif isinstance(obj, list):
        for index, value in enumerate(obj):
            out += _paths(value, (*prefix, index))
    return out


_VALUES = st.one_of(
    st.none(), st.booleans(), st.integers(-10**20, 10**20),
    st.floats(allow_nan=True, allow_infinity=True), st.text(max_size=8),
    st.lists(st.floats(0.0, 1.0), max_size=3), st.dictionaries(st.text(max_size=3),
                                                               st.integers(), max_size=2))


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow,
                                                                  HealthCheck.data_too_large])
@given(data=st.data())
def test_any_mutation_is_refused_or_changes_nothing(valid, tmp_path_factory, data):
    original = json.loads(valid[1])
    mutated = copy.deepcopy(original)
    paths = _paths(mutated)
    path = data.draw(st.sampled_from(paths[1:]))
    parent = mutated
    for key in path[:-1]:
        parent = parent[key]
    action = data.draw(st.sampled_from(["replace", "delete", "add"]))
    if action == "delete":
        del parent[path[-1]]
    elif action == "add" and isinstance(parent, dict):
        parent[data.draw(st.text(min_size=1, max_size=4))] = data.draw(_VALUES)
    else:
        parent[path[-1]] = data.draw(_VALUES)
    forged = data.draw(st.booleans())  # a forger who also recomputes the hash
    if forged:
        mutated["sha256"] = checkpoint_digest(mutated)
    file = tmp_path_factory.mktemp("mut") / "checkpoint.json"
    file.write_text(json.dumps(mutated, allow_nan=True))
    try:
        loaded = load_checkpoint(file)
    except CheckpointError as error:
        assert "\n" not in str(error) and str(file) in str(error)
        return
    if not forged:  # an accidental edit: accepted only if it changed nothing
        assert loaded == original
        return
    # A forged, self-consistent file: whatever was accepted, its records are valid records.
    for index, record in enumerate(loaded["records"]):
        assert record["trial"] == index and record["reward"] >= 0.0
        assert math.isfinite(record["reward"]) and (record["reward"] == 0.0 or
                                                    not record["failed"])
        assert SPACE.params_from_unit(record["u"]) == record["params"]
        assert loaded["optimizer_state"]["particles"]["rewards"][index] == record["reward"]


# --- sweep point files --------------------------------------------------------------------------


def _fake_evaluate(point, settings, base):
    height = 50.0 / point.transmission_stiffness
    return {"safe_height": height, "unsafe_height": height + settings.tol,
            "safe_at_hi": False, "unsafe_at_lo": False, "evaluations": 1, "trace": [],
            "binding": ["link torque"], "stable": True, "reflex": None,
            "at_safe_height": None, "wall_time_s": 0.0}


@pytest.mark.parametrize(("edit", "match"), [
    (lambda r: r["result"].update(safe_height=4.2), r"result\.safe_height: 4\.2 is outside the "
     r"search range \[0\.0, 0\.8\] m"),
    (lambda r: r["result"].update(safe_height=0.06), "content hash"),
    (lambda r: r["result"].update(safe_height="high"), r"result\.safe_height"),
    (lambda r: r["result"].update(evaluations=-1), r"result\.evaluations"),
    (lambda r: r["result"].update(safe_at_hi="yes"), r"result\.safe_at_hi"),
    (lambda r: r["result"].update(unsafe_height=-0.01), r"result\.unsafe_height"),
    (lambda r: r.pop("sha256"), "sha256"),
])
def test_an_edited_point_file_is_refused_before_any_point_runs(tmp_path, edit, match):
    from drake_hopleg.envelope.sweep import point_digest

    grid = make_grid([200.0, 930.0], [(1000.0, 10.0)], ["none"])
    run_sweep(grid, out_dir=tmp_path, evaluate=_fake_evaluate, progress=False)
    file = tmp_path / "points" / f"{grid[0].key}.json"
    record = json.loads(file.read_text())
    edit(record)
    if match != "content hash" and "sha256" in record:
        record["sha256"] = point_digest(record)
    file.write_text(json.dumps(record))
    before = file.read_bytes()
    (tmp_path / "points" / f"{grid[1].key}.json").unlink()
    calls = []

    def evaluate(point, settings, base):
        calls.append(point)
        return _fake_evaluate(point, settings, base)

    with pytest.raises(SweepCacheError, match=match) as error:
        run_sweep(grid, out_dir=tmp_path, evaluate=evaluate, progress=False,
                  settings=SweepSettings())
    assert calls == [] and "\n" not in str(error.value) and grid[0].key in str(error.value)
    assert file.read_bytes() == before


# --- the scenario YAML loader: any edit loads to a validated scenario or is a ConfigError ---------


@settings(max_examples=40, deadline=None)
@given(data=st.data())
def test_any_yaml_edit_is_a_valid_scenario_or_a_config_error(data):
    from drake_hopleg.scenario import (
        ConfigError,
        config_from_yaml_text,
        config_to_yaml,
        load_scenario,
        validate,
    )

    lines = config_to_yaml(load_scenario("compliant")).splitlines()
    index = data.draw(st.integers(0, len(lines) - 1))
    line = lines[index]
    value = data.draw(st.one_of(
        st.sampled_from(["", "1e6", "-1", ".nan", ".inf", "true", "null", "[1, 2]", "{a: 1}",
                         "'x'", "0x10", "1_000", "~", "!!binary aGk=", "&a 1", "*a"]),
        st.text(max_size=6)))
    if ":" in line:
        lines[index] = line.split(":", 1)[0] + ": " + value
    else:
        lines[index] = value
    try:
        scenario = config_from_yaml_text("\n".join(lines))
    except ConfigError as error:  # never another exception (a traceback)
        assert str(error)
        return
    validate(scenario)  # whatever loads is a valid scenario
