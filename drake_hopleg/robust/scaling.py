"""Throughput of the sampled-model trials: drops/s in-process, on a local process pool and on a
Dask LocalCluster, and the parallel efficiency (speed-up / workers).

The workload is that of a robust learning round: `models` sampled models, each a task of
`candidates` fast drops with random reflexes (the same for every executor).  Executor start-up
(and a warm-up round) is left out of the timing.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from drake_hopleg.robust.samples import LEARNING, gather, model_seed

__all__ = ["measure_scaling"]


def _round(trials: Any, values: np.ndarray, params: list[dict[str, float]],
           executor: Any) -> float:
    from drake_hopleg.robust.learn import _model_task

    start = time.perf_counter()
    gather(_model_task, [(trials, [float(x) for x in row], params) for row in values],
           executor=executor)
    return time.perf_counter() - start


def measure_scaling(*, case: str = "rigid", models: int = 16, candidates: int = 10,
                    workers: int = 2, seed: int = 0, dask: bool = True) -> list[dict[str, Any]]:
    """Drops/s and parallel efficiency of one workload per executor (module doc).

    Returns:
        One row per executor: executor, workers, drops, wall_s, drops_per_s, speedup,
        efficiency (speedup / workers; 1 for in-process).
    """
    from drake_hopleg.landing.learn import reflex_search_space
    from drake_hopleg.learning.parallel import make_executor
    from drake_hopleg.robust.drops import ModelDropTrials
    from drake_hopleg.robust.uncertainty import load_uncertainty
    from drake_hopleg.scenario import load_scenario

    config = load_scenario(case)
    uncertainty = load_uncertainty()
    trials = ModelDropTrials.from_config(config, uncertainty, case=case, fidelity="fast")
    space = reflex_search_space(config)
    rng = np.random.default_rng(seed)
    params = [space.params_from_unit(u) for u in rng.random((candidates, space.dim))]
    values = uncertainty.sample(models, seed=model_seed(seed, LEARNING, 10**6))
    drops = models * candidates
    _round(trials, values[:2], params, None)  # warm-up: imports, first build
    serial = _round(trials, values, params, None)
    rows = [{"executor": "in-process", "workers": 1, "drops": drops, "wall_s": serial,
             "drops_per_s": drops / serial, "speedup": 1.0, "efficiency": 1.0}]
    for name, scheduler in (("process pool", None), ("dask LocalCluster", "local")):
        if scheduler == "local" and not dask:
            continue
        executor = make_executor(workers, scheduler)
        try:
            _round(trials, values[:workers], params, executor)  # warm-up
            wall = _round(trials, values, params, executor)
        finally:
            executor.shutdown()
        rows.append({"executor": name, "workers": workers, "drops": drops, "wall_s": wall,
                     "drops_per_s": drops / wall, "speedup": serial / wall,
                     "efficiency": serial / wall / workers})
    return rows
