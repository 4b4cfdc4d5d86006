"""Strict JSON: no result file holds a bare NaN or Infinity (browsers and jq reject them).  A
missing number is written as null and read back as None; every JSON the package writes goes
through the one writer (`results.atomic_write_json`, `results.canonical_json`)."""

from __future__ import annotations

import ast
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hopleg_test_support import strict_files

from drake_hopleg.learning import C1, RLPF, load_checkpoint, run_learning
from drake_hopleg.results import atomic_write_json, canonical_json, read_json

ROOT = Path(__file__).resolve().parents[1]


def test_non_finite_numbers_are_written_as_null_and_read_back(tmp_path):
    data = {"nan": math.nan, "inf": math.inf, "minus_inf": -math.inf, "np": np.float64("nan"),
            "list": [1.0, math.nan, (2, math.inf)], "ok": 0.1}
    atomic_write_json(tmp_path / "a.json", data)
    assert read_json(tmp_path / "a.json") == {"nan": None, "inf": None, "minus_inf": None,
                                              "np": None, "list": [1.0, None, [2, None]],
                                              "ok": 0.1}
    assert canonical_json({"x": math.nan}) == canonical_json({"x": None})  # hashes agree


@pytest.mark.parametrize("token", ["NaN", "Infinity", "-Infinity"])
def test_a_bare_nan_is_refused_on_reading(tmp_path, token):
    (tmp_path / "b.json").write_text(f'{{"x": {token}}}')
    with pytest.raises(ValueError, match="not strict JSON"):
        read_json(tmp_path / "b.json")


def _json_writes(path: Path) -> list[str]:
    """The JSON-writing calls of a module that bypass the strict writer: json.dump(...), and
    json.dumps(...) passed straight to a write (write_text, atomic_write_text, write)."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    found = []
    for node in ast.walk(tree):
        if not isinstance(node, ast.Call):
            continue
        func = node.func
        name = func.attr if isinstance(func, ast.Attribute) else getattr(func, "id", "")
        if name == "dump" and isinstance(func, ast.Attribute) and getattr(
                func.value, "id", "") == "json":
            found.append(f"{path.relative_to(ROOT)}:{node.lineno} json.dump")
        if name in ("write_text", "atomic_write_text", "write"):
            for arg in ast.walk(node):
                if (isinstance(arg, ast.Call) and isinstance(arg.func, ast.Attribute)
                        and arg.func.attr == "dumps"
                        and getattr(arg.func.value, "id", "") == "json"):
                    found.append(f"{path.relative_to(ROOT)}:{node.lineno} {name}(json.dumps)")
    return found


def test_every_json_file_is_written_by_the_strict_writer():
    modules = [p for folder in ("drake_hopleg", "studies") for p in (ROOT / folder).rglob("*.py")
               if p.name != "results.py"]
    assert len(modules) > 50
    offenders = [hit for path in modules for hit in _json_writes(path)]
    assert offenders == []


def test_metrics_json_of_a_drop_is_strict(tmp_path):
    from drake_hopleg.cli.drop import main as drop_main

    # a horizon too short to judge settling: settle_rms_knee_velocity is NaN in memory
    assert drop_main(["--case", "rigid", "--no-plot", "--set", "drop.horizon=0.3", "--out",
                      str(tmp_path)]) in (0, 1)
    (path,) = strict_files(tmp_path)
    assert path.name == "metrics.json"
    assert read_json(path)["settle_rms_knee_velocity"] is None


class OddMetrics:
    """C1 with metrics that are NaN or infinite."""

    def __repr__(self) -> str:
        return "OddMetrics()"

    def __call__(self, params: dict[str, float]) -> dict[str, Any]:
        return {"reward": float(C1(params["x"])), "failed": False, "tau_max": math.nan,
                "violation": math.inf, "peak": np.float64(params["x"])}


def test_checkpoint_json_is_strict_and_resumes_to_the_same_records(tmp_path):
    space = C1.space()

    def run(path: Path, trials: int, resume: bool = False):
        return run_learning(OddMetrics(), space, RLPF(1, budget=12, seed=2, n_init=4),
                            trials=trials, batch=4, checkpoint_path=path, progress=False,
                            resume=resume)

    whole = run(tmp_path / "whole" / "checkpoint.json", trials=12)
    (tmp_path / "part").mkdir()
    run(tmp_path / "part" / "checkpoint.json", trials=8)
    resumed = run(tmp_path / "part" / "checkpoint.json", trials=12, resume=True)
    assert resumed.records == whole.records  # NaN in memory is None, as in the file
    assert whole.records[0]["metrics"]["tau_max"] is None
    assert whole.records[0]["metrics"]["violation"] is None
    for folder in ("whole", "part"):
        (path,) = strict_files(tmp_path / folder)
        assert load_checkpoint(path)["records"][0]["metrics"]["tau_max"] is None
