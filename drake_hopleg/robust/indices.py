"""Sensitivity indices of any model function over an `UncertaintyModel`, with SALib.

The designs live on the unit cube: SALib samples a problem of independent U(0, 1) variables
(`unit_problem`), `UncertaintyModel.from_unit` maps every row to parameter values by the
marginals' inverse CDFs, and the model function turns a row of values into named outputs.
Sobol' indices do not depend on that reparametrization; Morris's mu* is then per unit of
probability (a parameter's whole range is 1), so the unknowns of different units compare.

- `morris_design` / `morris_indices`: Morris screening (elementary effects; mu*, sigma and the
  bootstrap confidence interval of mu*);
- `sobol_design` / `sobol_indices`: Saltelli's (Sobol'-sequence) design and Sobol' first-order
  and total indices S1, ST with their bootstrap confidence intervals;
- `evaluate_design`: every row an independent task on an executor
  (`drake_hopleg.learning.make_executor`: local processes or Dask), finished rows stored per
  chunk of rows, atomically, so that a killed run resumes where it stopped.

This module knows nothing about the leg: `drake_hopleg.robust.sensitivity` gives it the leg's
model function, the tests an analytic one (the Ishigami function).
"""

from __future__ import annotations

import hashlib
import json
import math
import time
import warnings
from collections.abc import Callable, Mapping, Sequence
from concurrent.futures import Executor
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from drake_hopleg.learning.parallel import StalledError, finished_batches, shutdown_now
from drake_hopleg.results import atomic_write_json
from drake_hopleg.robust.uncertainty import UncertaintyModel

__all__ = ["CHUNK_FORMAT", "DesignCacheError", "DesignRun", "evaluate_design", "morris_design",
           "morris_indices", "sobol_design", "sobol_indices", "top_parameters", "unit_problem"]

CHUNK_FORMAT = "drake_hopleg.robust.chunk/1"
TRIAL_TIMEOUT_S = 1800.0  # s without any finished trial (one trial: about a second)

# A model function: parameter values (d,) in the fields' units -> {output name: value}.
ModelFunction = Callable[[np.ndarray], Mapping[str, float]]


class DesignCacheError(RuntimeError):
    """A stored chunk of a design is corrupt or belongs to another design or model function."""


def unit_problem(model: UncertaintyModel) -> dict:
    """The SALib problem of `model` on the unit cube: one U(0, 1) variable per parameter."""
    return {"num_vars": model.dimension, "names": list(model.names),
            "bounds": [[0.0, 1.0]] * model.dimension}


def morris_design(model: UncertaintyModel, *, trajectories: int, levels: int = 4,
                  seed: int) -> np.ndarray:
    """Morris's one-at-a-time design on the unit cube: trajectories x (d + 1) rows (n, d).

    Args:
        model: the uncertain parameters (d of them).
        trajectories: r, the number of trajectories [-] (>= 2).
        levels: p, the grid levels per parameter [-] (even, >= 2).
        seed: the design's seed.
    """
    from SALib.sample import morris

    if trajectories < 2:
        raise ValueError(f"morris_design: trajectories must be >= 2, got {trajectories}")
    if levels < 2 or levels % 2:
        raise ValueError(f"morris_design: levels must be even and >= 2, got {levels}")
    return morris.sample(unit_problem(model), trajectories, num_levels=levels, seed=seed)


def sobol_design(model: UncertaintyModel, *, n: int, seed: int) -> np.ndarray:
    """Saltelli's design for first-order and total Sobol' indices on the unit cube
    (scrambled Sobol' sequence): n x (d + 2) rows (n, d).

    Args:
        model: the uncertain parameters (d of them).
        n: the base sample size N [-], a power of 2.
        seed: the scrambling seed.
    """
    from SALib.sample import sobol

    if n < 2 or n & (n - 1):
        raise ValueError(f"sobol_design: n must be a power of 2 >= 2, got {n}")
    return sobol.sample(unit_problem(model), n, calc_second_order=False, seed=seed)


@dataclass
class DesignRun:
    """The outputs of a design.

    Attributes:
        unit: the design on the unit cube (n, d).
        values: its parameter values (n, d).
        outputs: {output name: (n,) array}.
        computed: rows computed by this call [-].
        loaded: rows loaded from stored chunks [-].
        elapsed_s: wall time of the call [s].
    """

    unit: np.ndarray
    values: np.ndarray
    outputs: dict[str, np.ndarray]
    computed: int
    loaded: int
    elapsed_s: float

    @property
    def rate(self) -> float:
        """Computed rows per second of wall time [1/s] (nan when nothing was computed)."""
        return self.computed / self.elapsed_s if self.computed and self.elapsed_s > 0 else \
            math.nan


def _digest(data: Any) -> str:
    text = json.dumps(data, sort_keys=True, separators=(",", ":"), ensure_ascii=True)
    return hashlib.sha256(text.encode("ascii")).hexdigest()


def _chunk_key(rows: np.ndarray, identity: Mapping[str, Any]) -> str:
    """What a chunk's results depend on: its rows (exact floats) and the model function."""
    return _digest({"rows": [[float(x).hex() for x in row] for row in rows],
                    "identity": json.loads(json.dumps(identity))})


def _load_chunk(path: Path, key: str, size: int) -> list[dict[str, float]] | str:
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as error:
        return f"corrupt (not readable JSON: {error})"
    if not isinstance(data, dict) or data.get("format") != CHUNK_FORMAT:
        return f"corrupt (not a chunk of format {CHUNK_FORMAT!r})"
    if data.get("key") != key:
        return "holds other rows or another model function (its key differs)"
    outputs = data.get("outputs")
    if not isinstance(outputs, list) or len(outputs) != size or not all(
            isinstance(o, dict) for o in outputs):
        return f"corrupt (expected {size} output records)"
    if data.get("sha256") != _digest({"key": key, "outputs": outputs}):
        return "corrupt or edited (the content hash does not match)"
    return [{k: (math.nan if v is None else float(v)) for k, v in o.items()} for o in outputs]


def _clean(outputs: Mapping[str, Any]) -> dict[str, float | None]:
    out = {}
    for name, value in outputs.items():
        value = float(value)
        out[str(name)] = value if math.isfinite(value) else None
    return out


def evaluate_design(function: ModelFunction, model: UncertaintyModel, unit: np.ndarray, *,
                    store: str | Path, identity: Mapping[str, Any], chunk_size: int = 32,
                    executor: Executor | None = None, progress: bool = True,
                    label: str = "design", fresh: bool = False,
                    timeout_s: float | None = TRIAL_TIMEOUT_S) -> DesignRun:
    """Evaluates `function` at every row of a unit-cube design, resumably.

    Every row is one task: ``function(values)`` with the row's parameter values
    (`UncertaintyModel.from_unit`), submitted to `executor` (None: in this process, in order).
    Rows are grouped in chunks of `chunk_size`; a chunk is stored in ``store/chunk_NNNNN.json``
    (atomically) as soon as all its rows are done, with a key of its rows and `identity`.  A
    stored chunk with the same key is loaded, not recomputed.

    Args:
        function: the model function (picklable for a process or Dask executor); returns a
            mapping of output name to a float (non-finite values are kept as nan).
        model: the uncertain parameters.
        unit: the design on the unit cube, (n, d).
        store: the folder of this design's chunks.
        identity: JSON data naming everything else the outputs depend on (the model function,
            its scenario and settings): a chunk computed with another identity is not reused.
        chunk_size: rows per stored chunk [-].
        executor: None or any `concurrent.futures.Executor`.
        progress: show a tqdm bar over rows.
        label: the bar's label.
        fresh: recompute every chunk, replacing stored ones.
        timeout_s: with an executor, the longest wait for the next finished trial [s] (None:
            no limit besides a Dask cluster's own).

    Returns:
        A `DesignRun` with every output as an (n,) array.

    Raises:
        DesignCacheError: a stored chunk is corrupt or belongs to another design (nothing is
            computed; remove the files or pass fresh=True).
        TimeoutError: no trial finished for `timeout_s` (the executor is stopped).
    """
    from tqdm.auto import tqdm

    start = time.perf_counter()
    unit = np.asarray(unit, dtype=float)
    values = model.from_unit(unit)
    store = Path(store)
    store.mkdir(parents=True, exist_ok=True)
    identity = {"names": list(model.names), **identity}
    chunks = [range(i, min(i + chunk_size, len(unit))) for i in range(0, len(unit), chunk_size)]
    keys = [_chunk_key(unit[c.start:c.stop], identity) for c in chunks]
    paths = [store / f"chunk_{k:05d}.json" for k in range(len(chunks))]
    results: list[dict[str, float] | None] = [None] * len(unit)
    problems = []
    loaded = 0
    if not fresh:
        for rows, key, path in zip(chunks, keys, paths, strict=True):
            if not path.exists():
                continue
            stored = _load_chunk(path, key, len(rows))
            if isinstance(stored, str):
                problems.append(f"{path}: {stored}")
                continue
            for i, out in zip(rows, stored, strict=True):
                results[i] = out
            loaded += len(rows)
    if problems:
        raise DesignCacheError("stored design chunks cannot be reused: " + "; ".join(problems)
                               + "; remove these files or run with --fresh (fresh=True)")
    todo = [i for i in range(len(unit)) if results[i] is None]
    remaining = {k: sum(results[i] is None for i in rows) for k, rows in enumerate(chunks)}

    def finish(i: int, out: Mapping[str, float]) -> None:
        results[i] = {k: (math.nan if v is None else v) for k, v in _clean(out).items()}
        k = i // chunk_size
        remaining[k] -= 1
        if remaining[k] == 0:
            outputs = [_clean(results[j]) for j in chunks[k]]
            atomic_write_json(paths[k], {"format": CHUNK_FORMAT, "key": keys[k],
                                         "outputs": outputs,
                                         "sha256": _digest({"key": keys[k], "outputs": outputs})})

    with tqdm(total=len(unit), initial=loaded, unit="trial", desc=label, disable=not progress,
              dynamic_ncols=True) as bar:
        if executor is None:
            for i in todo:
                finish(i, function(values[i]))
                bar.update(1)
        else:
            futures = {executor.submit(function, values[i]): i for i in todo}
            try:
                for done in finished_batches(executor, futures, timeout_s=timeout_s):
                    for future in done:
                        finish(futures[future], future.result())
                        bar.update(1)
            except StalledError as stall:
                shutdown_now(executor)
                raise TimeoutError(f"{label}: no trial finished for {timeout_s:g} s; stopped "
                                   f"({len(stall.pending)} unfinished, the finished chunks "
                                   f"are stored in {store})") from None
    names = sorted({name for out in results for name in out})
    outputs = {name: np.array([out.get(name, math.nan) for out in results]) for name in names}
    return DesignRun(unit=unit, values=values, outputs=outputs, computed=len(todo),
                     loaded=loaded, elapsed_s=time.perf_counter() - start)


def _usable(y: np.ndarray, name: str) -> np.ndarray:
    y = np.asarray(y, dtype=float)
    if not np.all(np.isfinite(y)):
        raise ValueError(f"{name}: {int(np.sum(~np.isfinite(y)))} of {y.size} outputs are not "
                         "finite; the indices need a value for every row")
    return y


def morris_indices(model: UncertaintyModel, unit: np.ndarray, y: np.ndarray, *,
                   levels: int = 4, seed: int = 0, name: str = "output",
                   conf_level: float = 0.95) -> list[dict[str, Any]]:
    """Morris screening of one output: a row per parameter, most influential first.

    Returns:
        rows of parameter, mu_star (mean |elementary effect| per unit range, in the output's
        unit), mu_star_conf (half-width of its bootstrap `conf_level` interval), mu, sigma,
        rank (1 = most influential).
    """
    from SALib.analyze import morris

    y = _usable(y, name)
    result = morris.analyze(unit_problem(model), np.asarray(unit, dtype=float), y,
                            num_levels=levels, conf_level=conf_level, seed=seed)
    rows = [dict(parameter=p, mu_star=float(result["mu_star"][j]),
                 mu_star_conf=float(result["mu_star_conf"][j]), mu=float(result["mu"][j]),
                 sigma=float(result["sigma"][j])) for j, p in enumerate(model.names)]
    rows.sort(key=lambda r: -r["mu_star"])
    for rank, row in enumerate(rows, start=1):
        row["rank"] = rank
    return rows


def sobol_indices(model: UncertaintyModel, y: np.ndarray, *, seed: int = 0,
                  name: str = "output", conf_level: float = 0.95) -> list[dict[str, Any]]:
    """First-order and total Sobol' indices of one output of a `sobol_design`: a row per
    parameter, largest total index first.

    Returns:
        rows of parameter, S1, S1_conf, ST, ST_conf (half-widths of the bootstrap `conf_level`
        intervals), rank (1 = largest ST).  A constant output has no variance to share:
        every index is 0 then.
    """
    from SALib.analyze import sobol

    y = _usable(y, name)
    if float(np.var(y)) == 0.0:
        rows = [dict(parameter=p, S1=0.0, S1_conf=0.0, ST=0.0, ST_conf=0.0)
                for p in model.names]
    else:
        with warnings.catch_warnings():  # a discrete output (a bisected height) may repeat
            warnings.filterwarnings("ignore", message="Constant values encountered")
            # SALib's Sobol' analysis ignores a seed of 0 (`if seed:`): offset it by one.
            result = sobol.analyze(unit_problem(model), y, calc_second_order=False,
                                   conf_level=conf_level, seed=seed + 1)
        rows = [dict(parameter=p, S1=float(result["S1"][j]), S1_conf=float(result["S1_conf"][j]),
                     ST=float(result["ST"][j]), ST_conf=float(result["ST_conf"][j]))
                for j, p in enumerate(model.names)]
    rows.sort(key=lambda r: -r["ST"])
    for rank, row in enumerate(rows, start=1):
        row["rank"] = rank
    return rows


def top_parameters(tables: Sequence[Sequence[Mapping[str, Any]]], count: int) -> list[str]:
    """The `count` parameters with the largest Morris mu* over several outputs, each output's
    mu* normalized by its largest (so outputs of different units weigh alike)."""
    score: dict[str, float] = {}
    for rows in tables:
        top = max((r["mu_star"] for r in rows), default=0.0)
        for r in rows:
            share = r["mu_star"] / top if top > 0 else 0.0
            score[r["parameter"]] = max(score.get(r["parameter"], 0.0), share)
    ranked = sorted(score, key=lambda p: -score[p])
    return ranked[:count]
