"""The one YAML loader (`drake_hopleg.yaml_loader`): every YAML the project reads (--config,
--reflex-file, scenarios.yaml, uncertainty.yaml) is bounded in size, nesting and alias expansion
(refused in well under a second, naming the bound), refuses a duplicate key, and follows one set
of type rules (a bool is not a number)."""

from __future__ import annotations

import dataclasses
import re
import time
import typing
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from drake_hopleg.landing.reflex import Reflex
from drake_hopleg.robust.uncertainty import load_uncertainty
from drake_hopleg.scenario import Scenario, load_scenario, read_config_text
from drake_hopleg.yaml_loader import MAX_BYTES, MAX_DEPTH, MAX_NODES, ConfigError, load_yaml

FAST = 5.0  # s: a hang guard (the unbounded loader ran > 120 s); ~0.01 s measured alone
HYPOTHESIS = settings(max_examples=25, deadline=None,
                      suppress_health_check=[HealthCheck.function_scoped_fixture])


def _refused_fast(text: str, match: str, *, load=None) -> ConfigError:
    load = load or (lambda t: load_yaml(t, source="config"))
    start = time.perf_counter()
    with pytest.raises(ConfigError, match=match) as error:
        load(text)
    assert time.perf_counter() - start < FAST
    assert "\n" not in str(error.value)
    return error.value


def _nested(kind: str, depth: int) -> str:
    if kind == "flow sequence":
        return "[" * depth + "]" * depth
    if kind == "flow mapping":
        return "{a: " * depth + "1" + "}" * depth
    return "".join(" " * i + "a:\n" for i in range(depth)) + " " * depth + "1\n"


@HYPOTHESIS
@given(kind=st.sampled_from(["flow sequence", "flow mapping", "block mapping"]),
       depth=st.integers(MAX_DEPTH + 1, 3000))
def test_nesting_beyond_the_bound_is_refused_fast(kind, depth):
    if kind == "block mapping":  # its indentation grows as depth^2 (beyond MAX_BYTES at 1400)
        depth = min(depth, 1000)
    error = _refused_fast(_nested(kind, depth), "nested deeper than 64 levels")
    assert "MAX_DEPTH" in str(error)


@HYPOTHESIS
@given(kind=st.sampled_from(["flow sequence", "flow mapping", "block mapping"]),
       depth=st.integers(1, MAX_DEPTH - 1))
def test_nesting_within_the_bound_loads(kind, depth):
    data = load_yaml(_nested(kind, depth), source="config")
    for _ in range(depth - 1):
        data = data[0] if isinstance(data, list) else data["a"]
    assert data in ([], {"a": 1})


def test_100k_nested_brackets_in_a_config_and_a_reflex_file(tmp_path):
    text = "[" * 100_000
    _refused_fast(text, "config: nested deeper than 64 levels",
                  load=lambda t: load_scenario("compliant", text=t))
    path = tmp_path / "reflex.yaml"
    path.write_text(text)
    _refused_fast(text, "--reflex-file .*nested deeper than 64 levels",
                  load=lambda t: Reflex.read(path))


def _laughs(levels: int, fanout: int) -> str:
    lines = ["l0: &l0 [" + ", ".join(["lol"] * fanout) + "]"]
    for k in range(1, levels + 1):
        lines.append(f"l{k}: &l{k} [" + ", ".join([f"*l{k - 1}"] * fanout) + "]")
    return "\n".join(lines) + "\n"


def _expanded(levels: int, fanout: int) -> int:
    """Nodes of `_laughs` with every alias expanded."""
    size, total = 1 + fanout, 0  # l0: the sequence and its scalars
    total += 1 + size  # its key and itself
    for _ in range(levels):
        size = 1 + fanout * size
        total += 1 + size
    return 1 + total


@HYPOTHESIS
@given(levels=st.integers(2, 12), fanout=st.integers(2, 12))
def test_alias_expansion_is_bounded(levels, fanout):
    text = _laughs(levels, fanout)
    if _expanded(levels, fanout) > MAX_NODES:
        error = _refused_fast(text, "aliases are expanded")
        assert "MAX_NODES" in str(error) and "billion laughs" in str(error)
    else:
        data = load_yaml(text, source="config")
        assert data[f"l{levels}"][0] == data[f"l{levels - 1}"]


def test_billion_laughs_in_a_config_is_refused_fast():
    text = _laughs(9, 10)
    _refused_fast(text, "config: more than 100000 nodes",
                  load=lambda t: load_scenario("compliant", text=t))
    # ... also under an unknown key (which was refused only after 66 s)
    _refused_fast("unknown:\n" + "".join("  " + line + "\n" for line in text.splitlines()),
                  "more than 100000 nodes", load=lambda t: load_scenario("compliant", text=t))


def test_a_recursive_alias_is_refused():
    _refused_fast("a: &x [1, *x]\n", "recursive")


def test_a_huge_config_file_is_refused_before_it_is_read(tmp_path):
    path = tmp_path / "huge.yaml"
    with path.open("w") as handle:  # unknown keys, then padded (sparse) to 37 MB
        handle.write("".join(f"k{k}: 1\n" for k in range(100_000)))
        handle.truncate(37_000_000)
    assert path.stat().st_size > 30 * MAX_BYTES
    _refused_fast(str(path), "MAX_BYTES", load=read_config_text)


_KEY = st.from_regex(r"[a-z][a-z0-9_]{0,8}", fullmatch=True)


@HYPOTHESIS
@given(path=st.lists(_KEY, min_size=0, max_size=4), keys=st.lists(_KEY, min_size=1,
                                                                   max_size=6, unique=True),
       duplicate=st.data(), flow=st.booleans())
def test_a_duplicate_key_is_refused_with_its_dotted_path(path, keys, duplicate, flow):
    twice = duplicate.draw(st.sampled_from(keys))
    items = [*keys, twice]
    if flow:
        inner = "{" + ", ".join(f"{k}: 1" for k in items) + "}"
        for part in reversed(path):
            inner = f"{{{part}: {inner}}}"
        text = inner
    else:
        lines = [" " * (2 * i) + f"{part}:" for i, part in enumerate(path)]
        lines += [" " * (2 * len(path)) + f"{k}: 1" for k in items]
        text = "\n".join(lines) + "\n"
    _refused_fast(text, f"config: {'.'.join([*path, twice])}: the key is given twice")


def test_a_merge_key_override_is_not_a_duplicate():
    data = load_yaml("base: &b {x: 1, y: 2}\nc:\n  <<: *b\n  x: 3\n", source="config")
    assert data["c"] == {"x": 3, "y": 2}


def _fields(schema: type, prefix: str = "") -> typing.Iterator[tuple[str, type]]:
    hints = typing.get_type_hints(schema)
    for f in dataclasses.fields(schema):
        kind = hints[f.name]
        if dataclasses.is_dataclass(kind):
            yield from _fields(kind, f"{prefix}{f.name}.")
        else:
            yield f"{prefix}{f.name}", kind


FIELDS = list(_fields(Scenario))
WRONG = {float: ["true", "false", "[1]", "{a: 1}", "text"], int: ["true", "1.5", "text"],
         bool: ["1", "0.0", "yes_please", "[true]"], str: ["1", "true", "[a]"]}


@HYPOTHESIS
@given(data=st.data())
def test_every_field_refuses_a_value_of_the_wrong_type(data):
    name, kind = data.draw(st.sampled_from([f for f in FIELDS if f[1] in WRONG]))
    value = data.draw(st.sampled_from(WRONG[kind]))
    text = value
    for part in reversed(name.split(".")):
        text = f"{{{part}: {text}}}"
    with pytest.raises(ConfigError, match=rf"{re.escape(name)}: expected"):
        load_scenario("compliant", text=text)


@pytest.mark.parametrize("text,where", [
    ("reflex: {t1: 0.1, t2: true, theta_r: 0.3}", "reflex.t2: expected a number"),
    ("t1: true\nt2: 0.2\ntheta_r: 0.3", "t1: expected a number"),
    ("t1: 0.1\nt2: 0.2\nt2: 0.3\ntheta_r: 0.3", "t2: the key is given twice"),
    ("reflex: {t1: 0.1, t2: 0.2, theta_r: .nan}", "reflex.theta_r: expected a finite number"),
    ("reflex: {t1: 0.1, t2: 0.2, theta_r: 0.3, gain: 2}", "reflex.gain: not a key"),
])
def test_the_reflex_file_follows_the_same_rules(tmp_path: Path, text, where):
    path = tmp_path / "reflex.yaml"
    path.write_text(text + "\n")
    with pytest.raises(ConfigError, match=where):
        Reflex.read(path)


def test_a_written_reflex_file_reads_back(tmp_path: Path):
    reflex = Reflex(0.1, 0.25, 0.3)
    reflex.write(tmp_path / "best_reflex.yaml", reward=0.8, trial=3)
    assert Reflex.read(tmp_path / "best_reflex.yaml") == reflex


def test_the_uncertainty_file_uses_the_same_loader():
    with pytest.raises(ConfigError, match="uncertainty: default.ground.stiffness: the key is "
                                          "given twice"):
        load_uncertainty(text="default:\n  ground.stiffness: {distribution: uniform, lo: 1, "
                              "hi: 2, source: x}\n  ground.stiffness: {distribution: uniform, "
                              "lo: 1, hi: 2, source: x}\n")
    with pytest.raises(ConfigError, match=r"ground\.stiffness\.lo: expected a number, got True"):
        load_uncertainty(text="default:\n  ground.stiffness: {distribution: uniform, lo: true, "
                              "hi: 2, source: x}\n")
    _refused_fast(_laughs(9, 10), "uncertainty: more than 100000 nodes",
                  load=lambda t: load_uncertainty(text=t))
