"""Extraction of several alternative near-optimal policies (modes) from a particle set.

Particles of RLPF pile up in every high-return basin.  `extract_modes` (rlpf.md, "Multiple
optima") keeps the particles whose return is at least `keep_fraction` times the best return,
visits them in order of decreasing return, and keeps a particle as a new mode only if it lies
farther than `radius` (Euclidean, unit coordinates) from every mode kept so far.  Each kept
particle is assigned to its nearest mode, which gives a mode's support (how many near-optimal
particles lie in its basin).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

__all__ = ["Mode", "extract_modes"]


@dataclass(frozen=True)
class Mode:
    """One extracted mode.

    Attributes:
        u: the mode's policy in unit coordinates, shape (d,).
        reward: its return R.
        index: index of the particle (trial) that is the mode.
        support: number of near-optimal particles whose nearest mode is this one.
    """

    u: np.ndarray
    reward: float
    index: int
    support: int


def extract_modes(
    u: np.ndarray | Sequence[Sequence[float]],
    rewards: np.ndarray | Sequence[float],
    *,
    keep_fraction: float = 0.9,
    radius: float = 0.1,
    failed: np.ndarray | Sequence[bool] | None = None,
) -> list[Mode]:
    """Extracts distinct near-optimal policies from a set of evaluated particles.

    Args:
        u: particles in unit coordinates, shape (n, d) (shape (n,) is read as d = 1).
        rewards: their returns R >= 0, shape (n,).
        keep_fraction: keep particles with R >= keep_fraction * max R [-], in (0, 1].
        radius: minimum distance between two modes [unit coordinates].
        failed: optional flags; failed particles are never modes.

    Returns:
        The modes, sorted by decreasing return (ties: lower particle index first).
    """
    u = np.asarray(u, dtype=float)
    if u.ndim == 1:
        u = u[:, None]
    rewards = np.asarray(rewards, dtype=float).reshape(-1)
    if u.ndim != 2 or u.shape[0] != rewards.shape[0]:
        raise ValueError(f"u must have shape (n, d) with n = {rewards.shape[0]}, got {u.shape}")
    if not 0.0 < keep_fraction <= 1.0:
        raise ValueError(f"keep_fraction must lie in (0, 1], got {keep_fraction!r}")
    if not radius >= 0.0:
        raise ValueError(f"radius must be >= 0, got {radius!r}")
    usable = np.isfinite(rewards)
    if failed is not None:
        usable &= ~np.asarray(failed, dtype=bool).reshape(-1)
    if not np.any(usable) or rewards[usable].max() <= 0.0:
        return []
    threshold = keep_fraction * rewards[usable].max()
    kept = np.nonzero(usable & (rewards >= threshold))[0]
    order = kept[np.argsort(-rewards[kept], kind="stable")]
    mode_indices: list[int] = []
    for index in order:
        if all(np.linalg.norm(u[index] - u[m]) > radius for m in mode_indices):
            mode_indices.append(int(index))
    centres = u[mode_indices]
    nearest = np.argmin(np.linalg.norm(u[kept][:, None, :] - centres[None], axis=-1), axis=1)
    support = np.bincount(nearest, minlength=len(mode_indices))
    return [
        Mode(u=u[m].copy(), reward=float(rewards[m]), index=m, support=int(support[j]))
        for j, m in enumerate(mode_indices)
    ]
