"""The envelope sweep: every grid point through an executor, one atomic JSON record per point.

`run_sweep` stores each point in ``OUT/points/<key>.json`` as soon as it is done, with a
content hash.  Resume: a point whose file exists, parses, passes the checks of its result
(types, heights inside the search range [lo, hi], the hash) and was computed with the same
settings is loaded, not recomputed.  A file that is corrupt, edited, or was computed with other
settings, stops the sweep before anything is computed (`SweepCacheError`, naming the file and
the field); ``fresh=True`` recomputes every point.  Every file is written atomically, so a
killed sweep leaves no half-written files.  No wait is unbounded: a sweep in which no point has
finished for `point_timeout_s` stops its executor and reports the unfinished points.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import time
from collections.abc import Callable, Iterator, Mapping, Sequence
from concurrent.futures import Executor
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from drake_hopleg.envelope.point import (
    GridPoint,
    SweepSettings,
    evaluate_point,
    point_config,
    sweep_base_config,
)
from drake_hopleg.learning.parallel import StalledError, finished_batches, shutdown_now
from drake_hopleg.results import atomic_write_json, canonical_json, json_clean, read_json
from drake_hopleg.scenario import Scenario, config_to_yaml, validate

__all__ = ["POINT_FORMAT", "POINT_TIMEOUT_S", "SweepCacheError", "SweepError", "SweepResult",
           "point_digest", "run_sweep"]

POINT_FORMAT = "drake_hopleg.envelope.point/4"  # 2: two fidelities; 3: seeded learned layer;
# 4: the seeded re-run learns at its seed's edge
POINT_TIMEOUT_S = 4 * 3600.0  # s without any finished point (a full learned point: minutes)
_POINT_KEYS = ("format", "point", "settings", "result")

Evaluate = Callable[[GridPoint, SweepSettings, Scenario], Mapping[str, Any]]


class SweepError(RuntimeError):
    """Some grid points raised; the others were stored."""


class SweepCacheError(RuntimeError):
    """Stored point files are corrupt or were computed with other settings."""


@dataclass
class SweepResult:
    """What `run_sweep` returns.

    Attributes:
        records: one point record per grid point, in grid order (point, settings, result).
        computed: keys of the points computed by this call.
        loaded: keys of the points loaded from the output folder.
        elapsed_s: wall time of the call [s].
    """

    records: list[dict[str, Any]]
    computed: list[str] = field(default_factory=list)
    loaded: list[str] = field(default_factory=list)
    elapsed_s: float = 0.0


def _settings_record(settings: SweepSettings, base: Scenario) -> dict[str, Any]:
    yaml_text = config_to_yaml(base)
    return {"sweep": settings.as_dict(),
            "base_config_sha256": hashlib.sha256(yaml_text.encode("utf-8")).hexdigest()}


def _point_path(out_dir: Path, point: GridPoint) -> Path:
    return out_dir / "points" / f"{point.key}.json"


def point_digest(record: Mapping[str, Any]) -> str:
    """The sha256 of the canonical JSON of a point record (all but its "sha256")."""
    text = canonical_json({key: record.get(key) for key in _POINT_KEYS})
    return hashlib.sha256(text.encode("ascii")).hexdigest()


def _result_problem(result: Mapping[str, Any], settings: SweepSettings) -> str | None:
    """What is wrong with a stored result, or None: types and heights in [lo, hi] [m]."""
    def height(name: str) -> str | None:
        value = result.get(name)
        if value is None:
            return None
        if isinstance(value, bool) or not isinstance(value, int | float) or not (
                math.isfinite(value)):
            return f"result.{name}: must be a height in m or null, got {value!r}"
        if not settings.lo <= value <= settings.hi:
            return (f"result.{name}: {value!r} is outside the search range "
                    f"[{settings.lo!r}, {settings.hi!r}] m")
        return None

    for name in ("safe_height", "unsafe_height", "passive_safe_height", "learned_safe_height"):
        problem = height(name)
        if problem:
            return problem
    if "source" in result and result["source"] not in ("learned", "seed"):
        return f"result.source: must be 'learned' or 'seed', got {result['source']!r}"
    for name in ("safe_at_hi", "unsafe_at_lo"):
        if name in result and not isinstance(result[name], bool):
            return f"result.{name}: must be true or false, got {result[name]!r}"
    if "stable" in result and result["stable"] is not None and not isinstance(
            result["stable"], bool):
        return f"result.stable: must be true, false or null, got {result['stable']!r}"
    evaluations = result.get("evaluations", 0)
    if isinstance(evaluations, bool) or not isinstance(evaluations, int) or evaluations < 0:
        return f"result.evaluations: must be an integer >= 0, got {evaluations!r}"
    binding = result.get("binding", [])
    if not isinstance(binding, list) or not all(isinstance(b, str) for b in binding):
        return f"result.binding: must be a list of limit names, got {binding!r}"
    return _evidence_problem(result)


def _verdicts(trace: Any, name: str) -> dict[float, set[bool]] | str:
    """{height: verdicts} of a stored trace ([[height, safe], ...]), or what is wrong with it."""
    if not isinstance(trace, list):
        return f"result.{name}: must be a list of [height, safe], got {trace!r}"
    verdicts: dict[float, set[bool]] = {}
    for entry in trace:
        if (not isinstance(entry, list) or len(entry) != 2 or isinstance(entry[0], bool)
                or not isinstance(entry[0], int | float) or not isinstance(entry[1], bool)):
            return f"result.{name}: {entry!r} is not a [height, safe] pair"
        verdicts.setdefault(float(entry[0]), set()).add(entry[1])
    return verdicts


def _evidence_problem(result: Mapping[str, Any]) -> str | None:
    """The summary heights against the evidence in the same file: the reported safe height
    (and the passive one) must be a height the final search judged safe, the unsafe height one
    it judged unsafe (the verification's trace, or the bisection's when nothing was verified),
    and the bracket verdicts must name the same heights.  None when they agree or the file
    holds no trace."""
    evidence: dict[float, set[bool]] = {}
    for name in ("trace", "verify_trace"):
        verdicts = _verdicts(result.get(name, []), name)
        if isinstance(verdicts, str):
            return verdicts
        if name == "verify_trace" and verdicts:
            evidence = verdicts  # the verifying fidelity's verdicts are the reported ones
        elif name == "trace":
            evidence = verdicts
    if not evidence:
        return None
    for name, verdict in (("safe_height", True), ("unsafe_height", False),
                          ("passive_safe_height", True)):
        height = result.get(name)
        if height is not None and verdict not in evidence.get(float(height), set()):
            judged = sorted(h for h, v in evidence.items() if verdict in v)
            return (f"result.{name}: {height!r} m was never judged "
                    f"{'safe' if verdict else 'unsafe'} by the file's own trace (judged "
                    f"{'safe' if verdict else 'unsafe'}: {judged or 'none'})")
    brackets = result.get("bracket_verdicts")
    if isinstance(brackets, dict):
        for end, name in (("safe", "safe_height"), ("unsafe", "unsafe_height")):
            stated = brackets.get(end, {}).get("height") if isinstance(
                brackets.get(end), dict) else None
            if end in brackets and stated != result.get(name):
                return (f"result.{name}: {result.get(name)!r} m differs from the file's own "
                        f"bracket_verdicts.{end}.height {stated!r} m")
    return None


def _load_point(path: Path, point: GridPoint, settings: SweepSettings,
                settings_record: Mapping[str, Any]) -> dict | str:
    """The stored record, or a text saying why it cannot be used (naming the field)."""
    try:
        data = read_json(path)  # strict: a bare NaN is refused
    except (OSError, ValueError, RecursionError) as error:
        return f"corrupt (not readable JSON: {error})"
    if not isinstance(data, dict) or data.get("format") != POINT_FORMAT:
        return f"corrupt (not a point file of format {POINT_FORMAT!r})"
    if not isinstance(data.get("result"), dict) or "safe_height" not in data["result"]:
        return "corrupt (no result)"
    if data.get("point") != point.as_dict():
        return f"holds another grid point: {data.get('point')!r}"
    if data.get("settings") != json.loads(json.dumps(settings_record)):
        stored = data.get("settings")
        stored = stored if isinstance(stored, dict) else {}
        sweep = stored.get("sweep") if isinstance(stored.get("sweep"), dict) else {}
        differing = sorted(k for k in set(sweep) | set(settings_record["sweep"])
                           if sweep.get(k) != settings_record["sweep"].get(k))
        if stored.get("base_config_sha256") != settings_record["base_config_sha256"]:
            differing.append("base config")
        return f"computed with other settings (differing: {', '.join(differing) or '?'})"
    extra = sorted(set(data) - {*_POINT_KEYS, "sha256"})
    if extra:
        return f"corrupt or edited: unexpected entries {extra}"
    problem = _result_problem(data["result"], settings)
    if problem:
        return f"corrupt or edited: {problem}"
    if "sha256" not in data:
        return "corrupt or edited: missing sha256 (the content hash)"
    if data["sha256"] != point_digest(data):
        return ("corrupt or edited: sha256: the content hash does not match the content (a "
                "value was changed after the file was written)")
    return data


def _make_record(point: GridPoint, settings_record: Mapping[str, Any],
                 result: Mapping[str, Any]) -> dict[str, Any]:
    record = json_clean({
        "format": POINT_FORMAT, "point": point.as_dict(), "settings": settings_record,
        "result": dict(result)})
    record["sha256"] = point_digest(record)
    return record


def _check_grid(points: Sequence[GridPoint]) -> None:
    if not points:
        raise ValueError("envelope grid is empty: give at least one grid point")
    for point in points:
        if not isinstance(point, GridPoint):
            raise TypeError(f"run_sweep expects GridPoint objects, got {point!r}")
    keys = [p.key for p in points]
    duplicates = sorted({k for k in keys if keys.count(k) > 1})
    if duplicates:
        raise ValueError(f"envelope grid has duplicate points: {duplicates}")


def _finished(points: Sequence[GridPoint], evaluate: Evaluate, settings: SweepSettings,
              base: Scenario, executor: Executor | None, timeout_s: float | None
              ) -> Iterator[tuple[GridPoint, Mapping[str, Any] | None, str | None]]:
    """(point, result, None) or (point, None, error text) for each point, as each finishes:
    in order, in-process, without an executor; in completion order with one.  When no point
    has finished for `timeout_s`, the executor is stopped and every unfinished point is
    reported as timed out."""
    if executor is None:
        for point in points:
            try:
                yield point, evaluate(point, settings, base), None
            except Exception as error:  # noqa: BLE001 - reported, the others go on
                yield point, None, f"{type(error).__name__}: {error}"
        return
    futures = {executor.submit(evaluate, point, settings, base): point for point in points}
    try:
        for done in finished_batches(executor, futures, timeout_s=timeout_s):
            for future in sorted(done, key=lambda f: futures[f].key):
                try:
                    yield futures[future], future.result(), None
                except Exception as error:  # noqa: BLE001
                    yield futures[future], None, f"{type(error).__name__}: {error}"
    except StalledError as stall:
        shutdown_now(executor)
        for future in sorted(stall.pending, key=lambda f: futures[f].key):
            yield futures[future], None, (f"TimeoutError: no point finished for "
                                          f"{timeout_s:g} s; stopped")


def run_sweep(points: Sequence[GridPoint], *, out_dir: str | os.PathLike,
              settings: SweepSettings | None = None, base: Scenario | None = None,
              executor: Executor | None = None, fresh: bool = False, progress: bool = True,
              evaluate: Evaluate = evaluate_point,
              point_timeout_s: float | None = POINT_TIMEOUT_S) -> SweepResult:
    """Measures the safe height of every grid point, with per-point caching (module doc).

    The base scenario and each point's scenario are validated once, here, before anything
    runs; the workers receive the validated `Scenario` (a picklable dataclass).

    Args:
        points: the grid (`make_grid`); non-empty, no duplicates.
        out_dir: output folder; point files go to out_dir/points/<key>.json.
        settings: the measurement settings (default `SweepSettings()`).
        base: the base scenario (default: the compliant case), see `sweep_base_config`.
        executor: None (serial, in-process) or any `concurrent.futures.Executor`
            (`drake_hopleg.learning.make_executor`: local processes or Dask).
        fresh: recompute every point, ignoring (and replacing) stored files.
        progress: show a tqdm bar over grid points.
        evaluate: the per-point function (picklable for a process executor).
        point_timeout_s: with an executor, the longest wait for the next finished point [s]
            (None: no limit besides a Dask cluster's `no_worker_timeout_s`).

    Returns:
        A `SweepResult` with one record per point, in grid order.

    Raises:
        ValueError: an empty grid or duplicate points.
        ConfigError: an invalid base scenario or point (naming the field and allowed range).
        SweepCacheError: unusable stored files (and fresh=False); nothing is computed.
        SweepError: some points raised or timed out (all others are stored; rerun to retry
            them).
        ClusterError: the Dask cluster lost every worker (the finished points are stored).
    """
    start = time.perf_counter()
    points = list(points)
    _check_grid(points)
    settings = settings if settings is not None else SweepSettings()
    base = sweep_base_config(settings, base)
    for point in points:
        validate(point_config(point, base))  # ConfigError naming the field before anything runs
    settings_record = _settings_record(settings, base)
    out_dir = Path(out_dir)
    (out_dir / "points").mkdir(parents=True, exist_ok=True)

    records: dict[str, dict[str, Any]] = {}
    problems = []
    if not fresh:
        for point in points:
            path = _point_path(out_dir, point)
            if not path.exists():
                continue
            loaded = _load_point(path, point, settings, settings_record)
            if isinstance(loaded, str):
                problems.append(f"{path}: {loaded}")
            else:
                records[point.key] = loaded
    if problems:
        raise SweepCacheError(
            "stored envelope points cannot be reused: " + "; ".join(problems)
            + "; remove these files, or pass --fresh (fresh=True) to recompute every point")
    loaded_keys = list(records)
    pending = [p for p in points if p.key not in records]

    from tqdm.auto import tqdm

    computed: list[str] = []
    errors: list[str] = []
    with tqdm(total=len(points), initial=len(loaded_keys), unit="point", desc="envelope",
              disable=not progress, dynamic_ncols=True) as bar:
        for point, result, error in _finished(pending, evaluate, settings, base, executor,
                                              point_timeout_s):
            if error is not None:
                errors.append(f"{point.key}: {error}")
            else:
                record = _make_record(point, settings_record, json_clean(result))
                problem = _result_problem(record["result"], settings)
                if problem:  # never store what a resume would refuse
                    errors.append(f"{point.key}: invalid result: {problem}")
                    bar.update(1)
                    continue
                atomic_write_json(_point_path(out_dir, point), record)
                records[point.key] = record
                computed.append(point.key)
                bar.set_postfix_str(
                    f"{point.key}: {_height_text(record['result'].get('safe_height'))}",
                    refresh=False)
            bar.update(1)
    if errors:
        raise SweepError(f"{len(errors)} of {len(points)} envelope points failed (the other "
                         f"points are stored in {out_dir}; rerun to retry): "
                         + "; ".join(errors))
    return SweepResult(records=[records[p.key] for p in points], computed=computed,
                       loaded=loaded_keys, elapsed_s=time.perf_counter() - start)


def _height_text(height: Any) -> str:
    return "unsafe at lo" if height is None else f"{100.0 * float(height):.1f} cm"
