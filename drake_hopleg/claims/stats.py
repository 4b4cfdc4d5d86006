"""The one statistical rule the claims are graded by, over the seeds of the learning.

A quantity learned with several RLPF seeds (tau* of a reflex, the fraction by which it lowers
tau*, the onset of a reflex relative to the impact) is summarised by `Spread.of`: its median,
its interquartile range and a `CONFIDENCE` (90 %) bootstrap interval of the median
(`scipy.stats.bootstrap`, percentile method, `BOOTSTRAP_RESAMPLES` resamples, a fixed random
seed, so the same samples always give the same interval).

`compare(spread, threshold)` is the rule, stated once here:

- ``ABOVE`` when the lower end of the interval exceeds the threshold,
- ``BELOW`` when the upper end of the interval is below it,
- ``INCONCLUSIVE`` otherwise (the interval straddles the threshold).

A reduction of tau* "helps" when it is ``ABOVE`` `PRACTICAL_REDUCTION` (10 %, the smallest
reduction this model calls practical: it is ours, not the paper's, which says only
"significantly"), "does not help" when it is ``BELOW``, and is undecided otherwise
(`helps`).  A single sample (``--seeds 1`` or one fixed reflex) has a zero-width interval:
the rule then reduces to a single run against the threshold.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Iterable
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np
from scipy.stats import bootstrap

CONFIDENCE = 0.90  # two-sided level of the bootstrap interval of the median [-]
BOOTSTRAP_RESAMPLES = 2000  # bootstrap resamples [-]
BOOTSTRAP_SEED = 0  # random seed of the bootstrap (reproducible intervals)
PRACTICAL_REDUCTION = 0.10  # a reduction of tau* by less than this fraction is not practical
ABOVE, BELOW, INCONCLUSIVE = "above", "below", "inconclusive"
GRADES = (ABOVE, BELOW, INCONCLUSIVE)


@dataclass(frozen=True)
class Spread:
    """Median, quartiles and bootstrap interval of the median of the samples of a quantity
    (over the learning seeds); all in the quantity's unit."""

    n: int
    median: float
    q25: float
    q75: float
    lo: float  # lower end of the CONFIDENCE bootstrap interval of the median
    hi: float  # upper end
    confidence: float = CONFIDENCE

    @classmethod
    def of(cls, values: Iterable[float], *, confidence: float = CONFIDENCE) -> Spread:
        """The spread of the finite `values` (NaN fields when there are none)."""
        if not 0.0 < confidence < 1.0:
            raise ValueError(f"confidence must be in (0, 1), got {confidence!r}")
        x = np.asarray([v for v in values if math.isfinite(v)], dtype=float)
        if x.size == 0:
            nan = math.nan
            return cls(0, nan, nan, nan, nan, nan, confidence)
        median = float(np.median(x))
        q25, q75 = (float(q) for q in np.percentile(x, [25.0, 75.0]))
        if x.size < 2 or np.ptp(x) == 0.0:  # nothing to resample: a zero-width interval
            lo = hi = median
        else:
            lo, hi = _interval(tuple(float(v) for v in x), confidence)
        return cls(int(x.size), median, q25, q75, lo, hi, confidence)

    def text(self, scale: float = 1.0, fmt: str = ".1f", unit: str = "") -> str:
        """``median [lo, hi] (IQR q25-q75, n = N)``, each value times `scale`."""
        def f(v: float) -> str:
            return format(scale * v, fmt)

        if self.n == 0:
            return "no samples"
        if self.n == 1:
            return f"{f(self.median)}{unit} (n = 1)"
        return (f"{f(self.median)}{unit} [{f(self.lo)}, {f(self.hi)}] "
                f"(IQR {f(self.q25)}-{f(self.q75)}, n = {self.n})")

    def as_dict(self) -> dict[str, Any]:
        return asdict(self)


@functools.lru_cache(maxsize=256)
def _interval(samples: tuple[float, ...], confidence: float) -> tuple[float, float]:
    """The bootstrap interval of the median of `samples` (memoized: a threshold scan,
    `drake_hopleg.claims.verdicts.Margin`, grades the same samples hundreds of times)."""
    interval = bootstrap((np.asarray(samples),), np.median, confidence_level=confidence,
                         n_resamples=BOOTSTRAP_RESAMPLES, method="percentile",
                         random_state=np.random.default_rng(BOOTSTRAP_SEED)).confidence_interval
    return float(interval.low), float(interval.high)


def compare(spread: Spread, threshold: float) -> str:
    """THE rule: `ABOVE` when the interval's lower end exceeds `threshold`, `BELOW` when its
    upper end is below it, `INCONCLUSIVE` otherwise (also without samples)."""
    if spread.n == 0 or not math.isfinite(threshold):
        return INCONCLUSIVE
    if spread.lo > threshold:
        return ABOVE
    if spread.hi < threshold:
        return BELOW
    return INCONCLUSIVE


def helps(reduction: Spread, *, threshold: float = PRACTICAL_REDUCTION) -> str:
    """Whether a reflex's reduction of tau* (fractions over seeds) is practical: `compare`
    against `threshold` (default `PRACTICAL_REDUCTION`)."""
    return compare(reduction, threshold)


def rule_text(threshold: float = PRACTICAL_REDUCTION) -> str:
    """The rule in words, for the tables."""
    pct = f"{100 * CONFIDENCE:.0f}%"
    return (f"median over seeds with its {pct} bootstrap interval; a reduction helps when the "
            f"interval's lower end exceeds {100 * threshold:.0f}%, does not help when its upper "
            "end is below it, else inconclusive")
