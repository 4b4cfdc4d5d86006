"""Uncertainty and identifiability of a fit: the Gauss-Newton covariance, its check by a
profile along each parameter, the correlation matrix and the directions the data cannot pin
down, said in words.

All in log units: sigma_log = 0.05 is a 5 % (one standard deviation) relative uncertainty.

- Covariance: C = s^2 (J^T J)^-1 (J of the weighted residuals at the estimate), with
  s^2 = max(1, chi^2 / (N - p)): with the stated noise a correct model has chi^2 / (N - p)
  near 1; a model-structure misfit above 1 inflates the interval rather than pretending the
  noise alone explains the residuals.  Intervals: x +- 1.96 sigma, exp'd (95 %).
- Profile check (`profile_check`): the cost at each interval's ends along the linearized
  profile path x + t C e_j / C_jj (the other parameters at their conditional optimum of the
  quadratic model).  There the quadratic model's cost rise is 1.96^2 s^2 / 2 in units of the
  cost; the ratio of the simulated rise to it is near 1 when the Gauss-Newton interval holds,
  below 1 when the true cost is flatter (the interval too narrow), above when steeper.
- Identifiability: singular directions of J scaled to unit columns; a direction whose
  relative uncertainty exceeds `POORLY_INFORMED` (or a condition number above
  `NEAR_SINGULAR`) is named with its leading parameters.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from drake_hopleg.identify.fit import FitResult, Problem

__all__ = ["NEAR_SINGULAR", "POORLY_INFORMED", "Uncertainty", "directions_in_words",
           "profile_check", "uncertainty_of"]

Z95 = 1.959963984540054
# A singular direction (unit-column scaling) this many times weaker than the strongest is
# near-singular [-].
NEAR_SINGULAR = 1e3
# A combination of the parameters known only to this relative standard deviation is poorly
# informed by the data [-].
POORLY_INFORMED = 0.3


@dataclass(frozen=True)
class Uncertainty:
    """The covariance of a fit and what follows from it (log units).

    Attributes:
        fields: the dotted fields.
        x: the estimate (log).
        covariance: C (log units, inflated by `scale`).
        scale: s^2 = max(1, chi^2 / (N - p)).
        chi2_per_dof: chi^2 / (N - p) [-].
        singular_values: of J with unit columns, descending.
        directions: their right singular vectors (rows), in the same order.
    """

    fields: tuple[str, ...]
    x: np.ndarray
    covariance: np.ndarray
    scale: float
    chi2_per_dof: float
    singular_values: np.ndarray
    directions: np.ndarray

    @property
    def sigma_log(self) -> np.ndarray:
        return np.sqrt(np.diag(self.covariance))

    @property
    def correlation(self) -> np.ndarray:
        s = self.sigma_log
        with np.errstate(invalid="ignore", divide="ignore"):
            return self.covariance / np.outer(s, s)

    def interval(self, z: float = Z95) -> tuple[np.ndarray, np.ndarray]:
        """(low, high) in natural units, exp(x -+ z sigma)."""
        return np.exp(self.x - z * self.sigma_log), np.exp(self.x + z * self.sigma_log)

    def sample(self, n: int, *, seed: int) -> np.ndarray:
        """n parameter sets (natural units) drawn from N(x, C) in log space."""
        rng = np.random.Generator(np.random.PCG64(seed))
        return np.exp(rng.multivariate_normal(self.x, self.covariance, size=n,
                                              method="eigh"))


def uncertainty_of(result: FitResult) -> Uncertainty:
    """The Gauss-Newton covariance of `result` and its singular directions (module doc)."""
    J = result.jacobian
    n, p = J.shape
    chi2 = float(result.residuals @ result.residuals)
    per_dof = chi2 / max(1, n - p)
    scale = max(1.0, per_dof)
    norms = np.linalg.norm(J, axis=0)
    norms[norms == 0.0] = 1.0
    _, s, vt = np.linalg.svd(J / norms, full_matrices=False)
    covariance = scale * np.linalg.pinv(J.T @ J, rcond=1e-12)
    return Uncertainty(tuple(result.fields), np.asarray(result.x, dtype=float), covariance,
                       scale, per_dof, s, vt)


def directions_in_words(u: Uncertainty) -> list[str]:
    """One sentence per poorly informed direction (empty when every direction is pinned): the
    covariance's principal axes (log units) whose standard deviation exceeds
    POORLY_INFORMED, and the near-singular directions of the Jacobian with unit columns
    (condition above NEAR_SINGULAR)."""
    lines = []
    eigenvalues, vectors = np.linalg.eigh(u.covariance)
    strongest = float(u.singular_values[0]) if u.singular_values.size else 0.0
    weakest = float(u.singular_values[-1]) if u.singular_values.size else 0.0
    condition = strongest / weakest if weakest > 0 else math.inf
    for value, w in sorted(zip(eigenvalues, vectors.T, strict=True), key=lambda e: -e[0]):
        spread = math.sqrt(max(0.0, float(value)))
        if spread <= POORLY_INFORMED:
            continue
        order = np.argsort(-np.abs(w))
        terms = [f"{w[j]:+.2f} log {u.fields[j]}" for j in order[:3] if abs(w[j]) >= 0.2]
        what = ("one parameter alone" if len(terms) == 1 else
                "a combination: changing these together in that ratio leaves the recorded "
                "channels almost as they are, so each is known only through the others")
        lines.append(f"The data barely constrain {' '.join(terms)} (one standard deviation "
                     f"{_percent(spread)} along it): {what}.")
    if condition > NEAR_SINGULAR:
        w = u.directions[-1]
        order = np.argsort(-np.abs(w))
        terms = [f"{w[j]:+.2f} {u.fields[j]}" for j in order[:3] if abs(w[j]) >= 0.2]
        lines.append(f"The Jacobian (unit columns) is near-singular (condition {condition:.3g}) "
                     f"along {' '.join(terms)}.")
    return lines


def _percent(spread: float) -> str:
    return "unbounded" if not math.isfinite(spread) else f"{100 * spread:.0f} %"


def profile_check(problem: Problem, result: FitResult, u: Uncertainty,
                  fields: Sequence[str] | None = None) -> list[dict]:
    """The simulated cost rise at both ends of each interval along the linearized profile
    path, against the quadratic model's 1.96^2 s^2 / 2 (module doc).  One row per field:
    {field, rise_low, rise_high, expected, ratio_low, ratio_high}."""
    names = list(u.fields if fields is None else fields)
    expected = 0.5 * Z95 ** 2 * u.scale
    points, rows = [], []
    for name in names:
        j = u.fields.index(name)
        step = u.covariance[:, j] / math.sqrt(u.covariance[j, j]) * Z95
        points += [u.x - step, u.x + step]
    sims = problem.simulate(points)
    from drake_hopleg.identify.model import weighted_residuals

    costs = [0.5 * float(r @ r) for r in (
        weighted_residuals(problem.recordings, s, problem.channels) for s in sims)]
    for k, name in enumerate(names):
        low, high = costs[2 * k] - result.cost, costs[2 * k + 1] - result.cost
        rows.append({"field": name, "rise_low": low, "rise_high": high, "expected": expected,
                     "ratio_low": low / expected, "ratio_high": high / expected})
    return rows
