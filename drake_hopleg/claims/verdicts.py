"""A claim's row and its verdict words, and the one rule for a verdict that hinges on a threshold
this model chose (`graded`: its margin, its sensitivity and the MARGINAL verdict).

Verdicts (`VERDICTS`): PASS = this model reproduces the statement; FAIL = it contradicts it;
DIFFERS = the statement's direction holds or cannot be tested here, but its number does not (or
the statistical rule is inconclusive); MARGINAL = the verdict at the threshold flips when the
threshold moves within `MARGINAL_BAND` (+/- 50 %) of itself, so the threshold, not the model,
decides it.

A threshold-based row is graded by re-evaluating the claim with its threshold moved over
(0, `SCAN_SPAN` x threshold] and locating every change of verdict (`Margin.of`):

- the margin is the nearest flip's distance from the threshold as a fraction of it (+0.10: the
  verdict holds until the threshold is 10 % larger; -0.10: until it is 10 % smaller);
- the sensitivity is the verdict at 0.5x and 1.5x the threshold;
- a row whose nearest flip lies within the band is MARGINAL: its verdict at the threshold is
  kept in ``data["verdict_at_threshold"]`` and in the qualifier, and its reason says what the
  conclusion rests on instead (the `depends` sentence of `graded`).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

PASS, FAIL, DIFFERS, MARGINAL = "PASS", "FAIL", "DIFFERS", "MARGINAL"
VERDICTS = (PASS, FAIL, DIFFERS, MARGINAL)
CLAIM, FREE_FALL_CHECK = "claim", "free-fall check"
KINDS = (CLAIM, FREE_FALL_CHECK)  # a substantive claim of the paper / free-fall arithmetic
NOT_STATED = "not stated"  # the paper column of a check whose number the paper does not give
MARGINAL_BAND = 0.5  # a verdict that flips within +/- this fraction of its threshold is MARGINAL
SCAN_SPAN = 5.0  # the threshold is scanned over (0, SCAN_SPAN x threshold]
SCAN_POINTS = 1000  # thresholds on that scan (0.5 % of the threshold apart); flips bisected
BISECTIONS = 40  # bisection steps locating a flip between two scanned thresholds


@dataclass
class ClaimRow:
    """One statement of the paper checked against this model."""

    claim_id: str
    section: str
    claim: str  # the paper's words
    quantity: str  # what is measured here
    paper: str  # the paper's value or expectation
    value: str  # the value here (formatted)
    verdict: str  # one of VERDICTS
    reason: str
    data: dict[str, Any] = field(default_factory=dict)  # the numbers behind `value`
    kind: str = CLAIM  # one of KINDS
    margin: str = ""  # a threshold-based verdict's margin and sensitivity (`graded`)
    qualifier: str = ""  # what the verdict word alone does not say, e.g. "by construction"

    def __post_init__(self) -> None:
        if self.verdict not in VERDICTS:
            raise ValueError(f"verdict must be one of {VERDICTS}, got {self.verdict!r}")
        if self.kind not in KINDS:
            raise ValueError(f"kind must be one of {KINDS}, got {self.kind!r}")


@dataclass(frozen=True)
class Margin:
    """How a verdict depends on its threshold: the verdict at the threshold, every threshold
    in (0, SCAN_SPAN x threshold] where it changes, and the verdicts at 0.5x and 1.5x."""

    threshold: float
    verdict: str
    flips: tuple[tuple[float, str, str], ...]  # (threshold, verdict below, verdict above)
    low: str  # the verdict at (1 - band) x threshold
    high: str  # the verdict at (1 + band) x threshold
    band: float = MARGINAL_BAND

    @classmethod
    def of(cls, verdict_at: Callable[[float], str], threshold: float, *,
           band: float = MARGINAL_BAND, span: float = SCAN_SPAN,
           points: int = SCAN_POINTS) -> Margin:
        """The margin of `verdict_at` (threshold -> verdict) at `threshold` (> 0)."""
        if not (math.isfinite(threshold) and threshold > 0.0):
            raise ValueError(f"Margin.of: threshold must be a finite number > 0, got "
                             f"{threshold!r}")
        if not 0.0 < band < 1.0:
            raise ValueError(f"Margin.of: band must be in (0, 1), got {band!r}")
        grid = sorted({*(threshold * np.linspace(span / points, span, points)), threshold})
        verdicts = [verdict_at(float(t)) for t in grid]
        flips = []
        for a, b, va, vb in zip(grid[:-1], grid[1:], verdicts[:-1], verdicts[1:], strict=True):
            if va == vb:
                continue
            lo, hi = float(a), float(b)
            for _ in range(BISECTIONS):
                mid = 0.5 * (lo + hi)
                lo, hi = (mid, hi) if verdict_at(mid) == va else (lo, mid)
            flips.append((0.5 * (lo + hi), va, vb))
        return cls(threshold, verdict_at(threshold), tuple(flips),
                   verdict_at((1.0 - band) * threshold), verdict_at((1.0 + band) * threshold),
                   band)

    @property
    def nearest(self) -> tuple[float, str, str] | None:
        """The flip nearest the threshold (None: the verdict holds over the whole scan)."""
        return min(self.flips, key=lambda f: abs(f[0] - self.threshold), default=None)

    @property
    def margin(self) -> float:
        """The nearest flip's distance from the threshold, signed, as a fraction of it (NaN
        when nothing flips)."""
        near = self.nearest
        return math.nan if near is None else (near[0] - self.threshold) / self.threshold

    @property
    def marginal(self) -> bool:
        return math.isfinite(self.margin) and abs(self.margin) <= self.band

    @property
    def other(self) -> str:
        """The verdict on the far side of the nearest flip ("" when nothing flips)."""
        near = self.nearest
        if near is None:
            return ""
        return near[2] if near[0] > self.threshold else near[1]

    def text(self, name: str, fmt: Callable[[float], str]) -> str:
        """The margin and the sensitivity in words; `fmt` formats a threshold."""
        near = self.nearest
        if near is None:
            where = f"the verdict holds for every threshold up to {fmt(SCAN_SPAN * self.threshold)}"
        else:
            where = (f"it becomes {self.other} at {fmt(near[0])} (margin "
                     f"{100 * self.margin:+.0f} % of the threshold)")
        where = f"the {name} is {fmt(self.threshold)}; {where}"
        return (f"{where}; sensitivity: {self.low} at {fmt((1 - self.band) * self.threshold)}, "
                f"{self.verdict} at {fmt(self.threshold)}, {self.high} at "
                f"{fmt((1 + self.band) * self.threshold)}")

    def as_dict(self) -> dict[str, Any]:
        near = self.nearest
        return dict(threshold=self.threshold, verdict_at_threshold=self.verdict,
                    margin=self.margin, nearest_flip=None if near is None else near[0],
                    flips=[dict(at=t, below=a, above=b) for t, a, b in self.flips],
                    verdict_at_low=self.low, verdict_at_high=self.high, band=self.band,
                    marginal=self.marginal)


def percent(fraction: float) -> str:
    """A threshold that is a fraction, in per cent (one decimal when needed)."""
    text = f"{100 * fraction:.1f}"
    return (text.removesuffix(".0") if text.endswith(".0") else text) + " %"


def milliseconds(seconds: float) -> str:
    """A threshold that is a time, in milliseconds."""
    return f"{1e3 * seconds:.2g} ms" if seconds < 1e-3 else f"{1e3 * seconds:.1f} ms"


def graded(evaluate: Callable[[float], ClaimRow], threshold: float, *, name: str,
           fmt: Callable[[float], str] = percent, depends: str = "",
           band: float = MARGINAL_BAND) -> ClaimRow:
    """THE rule for a threshold-based row: `evaluate(threshold)` with its margin and
    sensitivity (`Margin`) in ``row.margin`` and ``row.data``; MARGINAL when it flips within
    `band` of the threshold, the reason then opening with that and with `depends` (what the
    conclusion rests on instead).

    Args:
        evaluate: the claim as a function of its threshold (pure: no simulation).
        threshold: the threshold the row is graded at (> 0).
        name: the threshold's name, e.g. "practical reduction".
        fmt: formats a threshold for the text (default: per cent).
        depends: a sentence saying what the verdict rests on apart from the threshold.
        band: the MARGINAL band (fraction of the threshold).
    """
    row = evaluate(threshold)
    margin = Margin.of(lambda t: evaluate(t).verdict, threshold, band=band)
    row.margin = margin.text(name, fmt)
    row.data = {**row.data, "threshold_name": name, **margin.as_dict()}
    if margin.marginal:
        at = f"{margin.verdict} at the {fmt(threshold)} {name}"
        row.qualifier = f"{at}, {margin.other} from {fmt(margin.nearest[0])}"
        row.reason = "; ".join(part for part in (
            f"marginal: {row.qualifier}", depends, f"at the threshold: {row.reason}") if part)
        row.verdict = MARGINAL
    elif depends:
        row.reason = f"{row.reason}; {depends}"
    return row
