"""The weighted least-squares fit: `scipy.optimize.least_squares` over the log parameters, its
Jacobian's columns simulated in parallel (forward differences, one task per column on the
executor), and the typed result.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from concurrent.futures import Executor
from dataclasses import dataclass, field

import numpy as np
import scipy.optimize

from drake_hopleg.identify.model import DropModel, evaluate, from_log, weighted_residuals
from drake_hopleg.identify.recordings import RecordingSet

__all__ = ["FD_STEP", "FitResult", "Problem", "fit"]

# Forward-difference step of the Jacobian, in log units (a 0.5 % change of each parameter):
# large against the simulation's own numerical roughness (the fine-step windows around the
# touchdown move with the parameters), small against the parameters' uncertainty.
FD_STEP = 5e-3


@dataclass
class Problem:
    """The recordings, the model and the channels fitted, with a cache of evaluations.

    `residuals(x)` and `jacobian(x)` take log parameters; every simulation goes through
    `evaluate` on `executor`.
    """

    recordings: RecordingSet
    model: DropModel
    channels: tuple[str, ...]
    executor: Executor | None = None
    simulations: int = 0
    _cache: dict = field(default_factory=dict, repr=False)

    def simulate(self, points: Sequence[np.ndarray]) -> list[list[dict | None]]:
        """The simulated drops at each log point (cached)."""
        keys = [tuple(np.round(np.asarray(p, dtype=float), 14)) for p in points]
        todo = [k for k in dict.fromkeys(keys) if k not in self._cache]
        if todo:
            results = evaluate(self.model, [from_log(k) for k in todo], executor=self.executor)
            self.simulations += len(todo) * len(self.model.drops)
            for key, result in zip(todo, results, strict=True):
                self._cache[key] = result
            while len(self._cache) > 64:
                self._cache.pop(next(iter(self._cache)))
        return [self._cache[k] for k in keys]

    def residuals(self, x: np.ndarray) -> np.ndarray:
        return weighted_residuals(self.recordings, self.simulate([x])[0], self.channels)

    def jacobian(self, x: np.ndarray, step: float = FD_STEP) -> np.ndarray:
        """d residuals / d log parameters by forward differences, the columns in parallel."""
        x = np.asarray(x, dtype=float)
        points = [x] + [x + step * np.eye(x.size)[j] for j in range(x.size)]
        sims = self.simulate(points)
        r0 = weighted_residuals(self.recordings, sims[0], self.channels)
        columns = [(weighted_residuals(self.recordings, s, self.channels) - r0) / step
                   for s in sims[1:]]
        return np.stack(columns, axis=1)


@dataclass(frozen=True)
class FitResult:
    """The outcome of `fit`.

    Attributes:
        fields: the fitted dotted fields.
        x: the estimate in log units; `values` in natural units.
        x0: the start (log).
        cost: 1/2 of the weighted sum of squares at the estimate.
        jacobian: the weighted residuals' Jacobian at the estimate (log units).
        residuals: the weighted residuals at the estimate.
        nfev, njev: residual and Jacobian evaluations of least_squares.
        simulations: drops simulated.
        elapsed_s: wall time [s].
        status, message: least_squares' own.
    """

    fields: tuple[str, ...]
    x: np.ndarray
    x0: np.ndarray
    cost: float
    jacobian: np.ndarray
    residuals: np.ndarray
    nfev: int
    njev: int
    simulations: int
    elapsed_s: float
    status: int
    message: str

    @property
    def values(self) -> np.ndarray:
        return from_log(self.x)


def fit(problem: Problem, x0: Sequence[float], *, max_nfev: int = 40,
        ftol: float = 1e-8, xtol: float = 1e-6) -> FitResult:
    """Weighted least squares from the log start `x0` (trust-region reflective, inside the
    fields' allowed ranges)."""
    start = time.perf_counter()
    before = problem.simulations
    lo, hi = problem.model.bounds()
    x0 = np.clip(np.asarray(x0, dtype=float), lo + 1e-6, hi - 1e-6)
    solution = scipy.optimize.least_squares(
        problem.residuals, x0, jac=lambda x: problem.jacobian(x), bounds=(lo, hi),
        method="trf", x_scale=1.0, max_nfev=max_nfev, ftol=ftol, xtol=xtol, gtol=1e-10)
    x = solution.x
    jacobian = problem.jacobian(x)
    residuals = problem.residuals(x)
    return FitResult(fields=problem.model.fields, x=x, x0=x0,
                     cost=0.5 * float(residuals @ residuals), jacobian=jacobian,
                     residuals=residuals, nfev=int(solution.nfev),
                     njev=int(solution.njev or 0), simulations=problem.simulations - before,
                     elapsed_s=time.perf_counter() - start, status=int(solution.status),
                     message=str(solution.message))
