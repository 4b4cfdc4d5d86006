"""Sampled models as independent tasks: seed streams, task gathering, resumable chunk records.

Seed streams.  Every set of sampled models of this package is drawn from its own stream,
``model_seed(seed, stream, index)`` (a `numpy.random.SeedSequence` of (seed, stream, index)):
LEARNING (one set per learning round), RECHECK (the models of the accurate re-check), HELDOUT
(the comparison, never used in learning) and ENVELOPE.  Streams differ in their entropy, so no
two streams share a model.

Tasks.  `gather` submits independent tasks to any executor of `learning.make_executor` (None:
in-process), waits for each with a bound (watching a Dask cluster), retries a failed task once
in-process, and returns the results in submission order.

Chunks.  `run_chunks` spreads the models of a run over chunk tasks and stores every finished
chunk in ``OUT/<name>-<settings digest>-<index>.json`` atomically, with its settings, its model
values and a content hash: a resumed run loads every stored chunk of its settings, and computes
the others (a run with other settings, e.g. another reflex, writes files of its own).  A chunk
file that is corrupt, edited, or holds other settings or models than its name says stops the
run before anything is computed (`ChunkCacheError`, naming the file).
"""

from __future__ import annotations

import hashlib
import json
import time
from collections.abc import Callable, Mapping, Sequence
from concurrent.futures import Executor, Future
from pathlib import Path
from typing import Any

import numpy as np

from drake_hopleg.learning.parallel import StalledError, finished_batches
from drake_hopleg.results import atomic_write_json, json_clean

__all__ = [
    "CHUNK_FORMAT",
    "ENVELOPE",
    "HELDOUT",
    "LEARNING",
    "RECHECK",
    "STREAMS",
    "TASK_TIMEOUT_S",
    "ChunkCacheError",
    "gather",
    "model_seed",
    "run_chunks",
]

# The seed streams (module doc).
LEARNING, RECHECK, HELDOUT, ENVELOPE = 0, 1, 2, 3
STREAMS = {"learning": LEARNING, "recheck": RECHECK, "heldout": HELDOUT, "envelope": ENVELOPE}
CHUNK_FORMAT = "drake_hopleg.robust.chunk/1"
TASK_TIMEOUT_S = 3600.0  # s; the longest wait for one task (a chunk of models: about a minute)


class ChunkCacheError(RuntimeError):
    """A stored chunk file is corrupt or was computed with other settings."""


def model_seed(seed: int, stream: int, index: int = 0) -> int:
    """The sampling seed of set `index` of `stream` for the run seed `seed` [-]."""
    for name, value in (("seed", seed), ("stream", stream), ("index", index)):
        if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < 0:
            raise ValueError(f"model_seed: {name} must be an integer >= 0, got {value!r}")
    state = np.random.SeedSequence([int(seed), int(stream), int(index)]).generate_state(2)
    return int(state[0]) << 32 | int(state[1])


def gather(fn: Callable[..., Any], tasks: Sequence[tuple[Any, ...]], *,
           executor: Executor | None, timeout_s: float = TASK_TIMEOUT_S,
           on_result: Callable[[int, Any], None] | None = None) -> list[Any]:
    """``[fn(*task) for task in tasks]``, spread over `executor`.

    Args:
        fn: a picklable top-level callable.
        tasks: the argument tuples.
        executor: None (in-process) or an executor (`learning.make_executor`).
        timeout_s: the longest wait for any one result [s]; a task that has not answered, or
            that raised, is run again in-process (an error there propagates).
        on_result: called as on_result(index, result) as each result arrives (any order).

    Returns:
        The results, in the order of `tasks`.
    """
    results: list[Any] = [None] * len(tasks)
    if executor is None:
        for index, task in enumerate(tasks):
            results[index] = fn(*task)
            if on_result is not None:
                on_result(index, results[index])
        return results
    futures: dict[Future, int] = {}
    for index, task in enumerate(tasks):
        futures[executor.submit(fn, *task)] = index
    retry: list[int] = []
    try:
        for done in finished_batches(executor, futures, timeout_s=timeout_s):
            for future in done:
                index = futures[future]
                try:
                    results[index] = future.result()
                except Exception:  # noqa: BLE001 - a lost worker or a broken pool: again, here
                    retry.append(index)
                    continue
                if on_result is not None:
                    on_result(index, results[index])
    except StalledError as stall:  # nothing answered within timeout_s: the rest runs here
        retry.extend(futures[f] for f in stall.pending)
        for future in stall.pending:
            future.cancel()
    for index in sorted(retry):
        results[index] = fn(*tasks[index])
        if on_result is not None:
            on_result(index, results[index])
    return results


def _digest(data: Any) -> str:
    text = json.dumps(data, sort_keys=True, separators=(",", ":"), ensure_ascii=True)
    return hashlib.sha256(text.encode("ascii")).hexdigest()


def _load_chunk(path: Path, settings: Mapping[str, Any], values: list[list[float]]
                ) -> list[Any] | None:
    """The stored results of a chunk, None if its file does not exist."""
    if not path.exists():
        return None
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
        content = {key: data[key] for key in ("format", "settings", "values", "results")}
        stored_digest = data["sha256"]
    except (OSError, ValueError, KeyError, TypeError) as error:
        raise ChunkCacheError(f"chunk file {path} is corrupt ({error}); remove it, or run "
                              "with --fresh") from error
    if stored_digest != _digest(content) or content["format"] != CHUNK_FORMAT:
        raise ChunkCacheError(f"chunk file {path} is corrupt or was edited (content hash); "
                              "remove it, or run with --fresh")
    if content["settings"] != json_clean(dict(settings)) or content["values"] != values:
        raise ChunkCacheError(f"chunk file {path} was computed with other settings or models; "
                              "use another --out, or run with --fresh")
    results = content["results"]
    if not isinstance(results, list) or len(results) != len(values):
        raise ChunkCacheError(f"chunk file {path}: {len(values)} results expected")
    return results


def run_chunks(name: str, fn: Callable[[list[list[float]]], list[Any]], values: np.ndarray, *,
               out_dir: str | Path | None, settings: Mapping[str, Any], chunk: int,
               executor: Executor | None, fresh: bool = False, progress: bool = True,
               ) -> tuple[list[Any], dict[str, Any]]:
    """Evaluates `fn` on the rows of `values`, `chunk` rows per task, storing every chunk.

    Args:
        name: the stem of the chunk files (``<name>-<settings digest>-00000.json``).
        fn: a picklable callable: a list of model value rows -> one JSON-able result per row.
        values: the sampled models, (n, d).
        out_dir: where the chunk files go (None: nothing is stored, nothing resumed).
        settings: JSON data naming everything the results depend on (a chunk computed with
            other settings is an error, not a cache hit).
        chunk: rows per task (>= 1).
        executor: None (in-process) or an executor.
        fresh: recompute (and overwrite) every chunk.
        progress: a tqdm bar over the models.

    Returns:
        (one result per row, in order; {"models", "chunks", "loaded", "computed",
        "computed_models", "elapsed_s"}).

    Raises:
        ChunkCacheError: a stored chunk is corrupt or of other settings (before any work).
    """
    from tqdm.auto import tqdm

    if isinstance(chunk, bool) or not isinstance(chunk, int) or chunk < 1:
        raise ValueError(f"run_chunks: chunk must be an integer >= 1, got {chunk!r}")
    start = time.perf_counter()
    rows = [[float(x) for x in row] for row in np.atleast_2d(np.asarray(values, dtype=float))]
    if not len(values):
        rows = []
    slices = [rows[i:i + chunk] for i in range(0, len(rows), chunk)]
    folder = None if out_dir is None else Path(out_dir)
    clean_settings = json_clean(dict(settings))
    stem = f"{name}-{_digest(clean_settings)[:12]}"
    paths = [None if folder is None else folder / f"{stem}-{i:05d}.json"
             for i in range(len(slices))]
    stored: dict[int, list[Any]] = {}
    if not fresh:
        for index, (path, part) in enumerate(zip(paths, slices, strict=True)):
            if path is not None:
                loaded = _load_chunk(path, clean_settings, part)
                if loaded is not None:
                    stored[index] = loaded
    todo = [i for i in range(len(slices)) if i not in stored]
    results: dict[int, list[Any]] = dict(stored)
    with tqdm(total=len(rows), initial=sum(len(slices[i]) for i in stored), unit="model",
              desc=name, disable=not progress, dynamic_ncols=True) as bar:
        def finished(position: int, result: list[Any]) -> None:
            index = todo[position]
            result = json_clean(list(result))
            results[index] = result
            if paths[index] is not None:
                content = {"format": CHUNK_FORMAT, "settings": clean_settings,
                           "values": slices[index], "results": result}
                atomic_write_json(paths[index], {**content, "sha256": _digest(content)})
            bar.update(len(slices[index]))

        gather(fn, [(slices[i],) for i in todo], executor=executor, on_result=finished)
    flat = [result for index in range(len(slices)) for result in results[index]]
    return flat, {"models": len(rows), "chunks": len(slices), "loaded": len(stored),
                  "computed": len(todo),
                  "computed_models": sum(len(slices[i]) for i in todo),
                  "elapsed_s": time.perf_counter() - start}
