"""The settling boundary of the envelope: the lowest transmission stiffness Kh at which the leg
still comes to rest (`settles`), refined between two grid points by bisection.

The envelope's highest safe drops sit at the softest Kh whose leg settles: a softer torsion bar
passes less impact torque to the gearbox until, below some Kh, the impedance loop limit-cycles
(the leg "does not settle").  That Kh is a stability boundary, not an optimum of the landing,
and a coarse grid puts it at its first stable point.  `settling_boundaries` finds, for each
impedance (Kp, Kd), every pair of neighbouring grid stiffnesses where the leg does not settle
at the softer one and settles at the stiffer one, and bisects Kh between them with the one
bisection of the package (`drake_hopleg.envelope.search.max_safe_height`, the predicate "does
not settle at Kh" true below the boundary) to `BOUNDARY_TOL`.  The two grid verdicts are reused,
so each boundary costs about log2((Kh_b - Kh_a) / tol) settling drops of 1.5 s.

Assumes that settling is monotone in Kh between the two grid points (a stiffer bar with the
same gains does not limit-cycle where a softer one settles); the trace of every evaluated Kh
is kept, so a violation would show in it.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass
from typing import Any

from drake_hopleg.envelope.point import GridPoint, point_config, settles
from drake_hopleg.envelope.search import max_safe_height
from drake_hopleg.scenario import Scenario

__all__ = ["BOUNDARY_TOL", "SettlingBoundary", "settling_boundaries", "settling_boundary"]

BOUNDARY_TOL = 10.0  # N m/rad: width of the final Kh bracket
NOT_SETTLING = "does not settle"  # the one word for a limit-cycling point (figures and text)


@dataclass(frozen=True)
class SettlingBoundary:
    """Where the leg of one impedance starts to settle, between two grid stiffnesses.

    Attributes:
        kp: Kp [N m/rad]; kd: Kd [N m s/rad].
        unsettled_kh: the stiffest Kh found that does not settle [N m/rad].
        settled_kh: the softest Kh found that settles [N m/rad]; the boundary lies between.
        grid: the two grid stiffnesses bisected between [N m/rad].
        evaluations: settling drops simulated (the grid's two verdicts are not simulated again).
        trace: every (Kh [N m/rad], does not settle) evaluated, in order.
    """

    kp: float
    kd: float
    unsettled_kh: float
    settled_kh: float
    grid: tuple[float, float]
    evaluations: int
    trace: tuple[tuple[float, bool], ...] = ()

    @property
    def kh(self) -> float:
        """The boundary's estimate, the middle of the final bracket [N m/rad]."""
        return 0.5 * (self.unsettled_kh + self.settled_kh)

    def as_dict(self) -> dict[str, Any]:
        return {**asdict(self), "kh": self.kh, "trace": [list(t) for t in self.trace]}


def settling_boundary(base: Scenario, kp: float, kd: float, *, unsettled: float,
                      settled: float, tol: float = BOUNDARY_TOL) -> SettlingBoundary:
    """The settling boundary of the impedance (kp, kd) on `base` between the grid stiffnesses
    `unsettled` < `settled` [N m/rad] (the leg known not to settle at the first, to settle at
    the second), to `tol` [N m/rad]."""
    if not 0.0 < unsettled < settled:
        raise ValueError(f"settling_boundary: need 0 < unsettled < settled N m/rad, got "
                         f"{unsettled!r}, {settled!r}")
    known = {float(unsettled): True, float(settled): False}
    simulated = []

    def does_not_settle(kh: float) -> bool:
        if kh in known:
            return known[kh]
        simulated.append(kh)
        stable, _ = settles(point_config(GridPoint(kh, kp, kd, "none"), base))
        return not stable

    found = max_safe_height(does_not_settle, lo=float(unsettled), hi=float(settled), tol=tol)
    if found.unsafe_at_lo or found.safe_at_hi:  # the grid's verdicts are given: cannot happen
        raise RuntimeError("settling_boundary: the bracket's ends lost their verdicts")
    return SettlingBoundary(float(kp), float(kd), found.height, found.unsafe_height,
                            (float(unsettled), float(settled)), len(simulated), found.trace)


def settling_boundaries(rows: Sequence[Mapping[str, Any]], base: Scenario, *,
                        tol: float = BOUNDARY_TOL) -> list[SettlingBoundary]:
    """Every settling boundary of the grid of `rows` (`envelope_table` rows): for each
    impedance, each pair of neighbouring Kh where the leg does not settle at the softer one and
    settles at the stiffer one (points without a stability verdict are skipped)."""
    verdicts: dict[tuple[float, float], dict[float, bool]] = {}
    for row in rows:
        if row.get("stable") is None:
            continue
        verdicts.setdefault((row["kp"], row["kd"]), {})[row["kh"]] = bool(row["stable"])
    out = []
    for (kp, kd), by_kh in sorted(verdicts.items()):
        kh = sorted(by_kh)
        for a, b in zip(kh[:-1], kh[1:], strict=True):
            if not by_kh[a] and by_kh[b] and math.isfinite(a) and b - a > tol:
                out.append(settling_boundary(base, kp, kd, unsettled=a, settled=b, tol=tol))
    return out
