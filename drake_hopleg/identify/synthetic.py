"""Recordings the project makes itself: drops of a known scenario with the stated sensor noise
and the encoders' quantization, in the format of `drake_hopleg.identify.recordings`.

Used to validate the identification (it must recover the parameters it was given, within its
intervals) and for held-out drops.  The noise is Gaussian with the stated standard deviations,
then encoder channels are rounded to whole steps (error uniform over one step, q^2 / 12).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import replace
from pathlib import Path

import numpy as np

from drake_hopleg.identify.model import DropModel
from drake_hopleg.identify.recordings import CHANNELS, RecordingSet

__all__ = ["noisy_copy", "simulated_recordings", "write_recordings"]


def simulated_recordings(template: RecordingSet, model: DropModel, values: Sequence[float],
                         *, seed: int | None, noise: bool = True) -> RecordingSet:
    """`template`'s drops simulated with `model` at `values` (natural units), with noise and
    quantization drawn from `seed` (none when `noise` is False: the exact simulation)."""
    exact = []
    for k, recording in enumerate(template.recordings):
        sim = model.simulate(values, k)
        if sim is None:
            raise RuntimeError(f"{recording.name}: the model's drop failed at {list(values)}")
        columns = {"t": recording.time.copy(), **{c: sim[c] for c in CHANNELS}}
        exact.append(replace(recording, columns=columns))
    clean = replace(template, recordings=tuple(exact))
    return noisy_copy(clean, seed=seed) if noise else clean


def noisy_copy(recordings: RecordingSet, *, seed: int | None) -> RecordingSet:
    """`recordings` with Gaussian sensor noise and quantization added (module doc)."""
    rng = np.random.Generator(np.random.PCG64(seed))
    out = []
    for recording in recordings.recordings:
        columns = dict(recording.columns)
        for column in CHANNELS:
            values = np.array(columns[column], dtype=float)
            std = float(recordings.noise.get(column, 0.0))
            if std > 0.0:
                values = values + rng.normal(0.0, std, values.size)
            q = float(recordings.quantization.get(column, 0.0))
            if q > 0.0:
                values = np.round(values / q) * q
            columns[column] = values
        out.append(replace(recording, columns=columns))
    return replace(recordings, recordings=tuple(out))


def write_recordings(recordings: RecordingSet, folder: str | Path, *,
                     extra: Mapping[str, object] | None = None) -> Path:
    """Writes `recordings` as a recordings folder (recordings.yaml and one CSV per drop)."""
    import yaml

    from drake_hopleg.results import atomic_write_text, csv_text

    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    names = ["t", *CHANNELS]
    entries = []
    for recording in recordings.recordings:
        rows = [{c: float(recording.columns[c][k]) for c in names}
                for k in range(recording.time.size)]
        atomic_write_text(folder / f"{recording.name}.csv", csv_text(rows, names))
        reflex = "none" if not recording.reflex.active else dict(
            zip(("t1", "t2", "theta_r"), recording.reflex.as_tuple(), strict=True))
        entries.append({"file": f"{recording.name}.csv", "drop_height": recording.drop_height,
                        "reflex": reflex})
    index = {"leg": recordings.case,
             "drive": "current-limited" if recordings.current_limit_enabled
             else "voltage-limited",
             "columns": {c: "encoder" if c in recordings.quantization else "" for c in CHANNELS},
             "sensor_noise_std": dict(recordings.noise),
             "quantization": dict(recordings.quantization),
             "recordings": entries, **(extra or {})}
    atomic_write_text(folder / "recordings.yaml", yaml.safe_dump(index, sort_keys=False))
    return folder
