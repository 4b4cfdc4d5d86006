"""Recorded drop tests: the folder format, its reader and its validation.

A folder holds ``recordings.yaml`` and one CSV file per drop.  The YAML names the leg (a scenario
of ``scenarios.yaml``), the drive, the columns with their units, the sensors' noise (standard
deviations, keyed by column or by a column's first word: ``torque`` is ``torque_sensor``) and the
recordings (file, drop height, reflex ``none`` or ``{t1, t2, theta_r}``).  Encoders (a column
whose description says "encoder") are quantized: their step is read from an optional
``quantization:`` mapping, else estimated from the data (`quantization_step`).

Every problem is one line naming the file, the column or row and what was expected
(`RecordingError`); nothing is simulated before the whole folder has been read.
"""

from __future__ import annotations

import csv
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from drake_hopleg.landing.reflex import NO_REFLEX, Reflex
from drake_hopleg.scenario import ConfigError, Scenario, load_scenario

__all__ = ["CHANNELS", "FIT_CHANNELS", "INDEX_FILE", "Recording", "RecordingError",
           "RecordingSet", "quantization_step", "read_recordings", "shipped_data_dir"]

INDEX_FILE = "recordings.yaml"

# Recorded column -> the simulated series it is compared with (`DropTimeSeries` field, factor:
# theta_m is motor side, the series is in knee units).
CHANNELS: dict[str, tuple[str, str]] = {
    "z": ("slider_height", "1"),
    "q_hip": ("hip_angle", "1"),
    "q_knee": ("knee_angle", "1"),
    "theta_m": ("motor_angle", "gear_ratio"),
    "current": ("current", "1"),
    "voltage": ("voltage", "1"),
    "torque_sensor": ("deflection_torque", "1"),
    "grf_n": ("grf_normal", "1"),
    "grf_t": ("grf_tangential", "1"),
}
# The channels the fit weighs: every measured one.  The voltage is the controller's command
# (no sensor, no stated noise): it is compared, not fitted.
FIT_CHANNELS = ("z", "q_hip", "q_knee", "theta_m", "current", "torque_sensor", "grf_n", "grf_t")
REQUIRED_COLUMNS = ("t", *CHANNELS)
# A recording must go on at least this long after its predicted impact [s].
MIN_AFTER_IMPACT = 0.05
DRIVES = {"voltage-limited": False, "current-limited": True}


class RecordingError(ValueError):
    """A recording folder, file, column or value that cannot be used (one line)."""


def shipped_data_dir() -> Path:
    """The recorded drops shipped with the project: ``data/measured-drops`` of a source
    checkout, or ``drake_hopleg/data/measured-drops`` of an installed wheel (its package data
    ``drake_hopleg.data``)."""
    checkout = Path(__file__).resolve().parents[2] / "data" / "measured-drops"
    if (checkout / INDEX_FILE).is_file():
        return checkout
    return Path(__file__).resolve().parents[1] / "data" / "measured-drops"


def quantization_step(values: np.ndarray) -> float:
    """The quantization step of an encoder's readings [its unit]; 0 when they never change.

    The one-step changes between neighbouring distinct readings give a first estimate (their
    median: the CSV's printed digits blur each a little); the step is then the one within 2 %
    of it that puts every reading closest to a whole number of steps from the first (a wrong
    step leaves the readings spread evenly, about 0.29 steps RMS)."""
    values = np.asarray(values, dtype=float)
    changes = np.diff(np.unique(values))
    changes = changes[changes > 0.0]
    if changes.size == 0:
        return 0.0
    first = float(np.median(changes[changes < 1.5 * changes.min()]))
    offsets = values - values[0]
    candidates = first * np.linspace(0.98, 1.02, 4001)
    spread = [float(np.mean((offsets / q - np.round(offsets / q)) ** 2)) for q in candidates]
    best = int(np.argmin(spread))
    return float(candidates[best]) if math.sqrt(spread[best]) < 0.15 else first


@dataclass(frozen=True)
class Recording:
    """One recorded drop: its setup and its columns (SI units, 1 row per control sample)."""

    name: str  # the file's stem
    drop_height: float  # m, foot's lowest point above the plate at release
    reflex: Reflex  # the pulse it ran (NO_REFLEX: none)
    columns: Mapping[str, np.ndarray] = field(repr=False)

    @property
    def time(self) -> np.ndarray:
        return self.columns["t"]

    @property
    def duration(self) -> float:
        return float(self.time[-1])


@dataclass(frozen=True)
class RecordingSet:
    """The recordings of one leg and the noise of its sensors.

    Attributes:
        folder: where they were read.
        case: the scenario the leg is (``leg:`` of recordings.yaml).
        current_limit_enabled: the drive (``drive:``): voltage-limited (False) or
            current-limited (True).
        noise: {column: sensor noise standard deviation}.
        quantization: {column: encoder step} (0: not quantized).
        recordings: in the order of recordings.yaml.
    """

    folder: Path
    case: str
    current_limit_enabled: bool
    noise: Mapping[str, float]
    quantization: Mapping[str, float]
    recordings: tuple[Recording, ...]

    def sigma(self, column: str) -> float:
        """The standard deviation of a reading's error: sqrt(noise^2 + q^2 / 12) (the
        quantization error is uniform over one step)."""
        noise = float(self.noise.get(column, 0.0))
        q = float(self.quantization.get(column, 0.0))
        return math.sqrt(noise ** 2 + q ** 2 / 12.0)

    def fit_channels(self) -> tuple[str, ...]:
        """The channels the fit weighs: those of FIT_CHANNELS with a known error (> 0)."""
        return tuple(c for c in FIT_CHANNELS if self.sigma(c) > 0.0)

    def scenario(self) -> Scenario:
        """The leg's nominal scenario with the recorded drive."""
        return load_scenario(self.case, overrides=[
            f"controller.current_limit_enabled={str(self.current_limit_enabled).lower()}"])


def _fail(where: str, text: str) -> RecordingError:
    return RecordingError(f"{where}: {text}")


def _noise_column(key: str, columns: Sequence[str], where: str) -> str:
    if key in columns:
        return key
    matches = [c for c in columns if c.startswith(f"{key}_")]
    if len(matches) != 1:
        raise _fail(where, f"sensor_noise_std.{key}: names no column (columns: "
                           f"{', '.join(columns)})")
    return matches[0]


def _positive(value: Any, where: str, *, allow_zero: bool = True) -> float:
    try:
        number = float(value)
    except (TypeError, ValueError):
        raise _fail(where, f"expected a number, got {value!r}") from None
    if not math.isfinite(number) or number < 0.0 or (number == 0.0 and not allow_zero):
        raise _fail(where, f"expected a finite number {'>=' if allow_zero else '>'} 0, "
                           f"got {value!r}")
    return number


def _reflex(value: Any, where: str) -> Reflex:
    if value in (None, "none", "None"):
        return NO_REFLEX
    if not isinstance(value, Mapping) or set(value) != {"t1", "t2", "theta_r"}:
        raise _fail(where, f"reflex: expected none or {{t1, t2, theta_r}}, got {value!r}")
    try:
        return Reflex(*(float(value[k]) for k in ("t1", "t2", "theta_r")))
    except (TypeError, ValueError, ConfigError) as error:
        raise _fail(where, f"reflex: {error}") from None


def _read_csv(path: Path, period: float) -> dict[str, np.ndarray]:
    """The columns of one recording, checked: every required column, numbers only, no NaN,
    t from 0 on the control period."""
    where = path.name
    try:
        with path.open(newline="", encoding="utf-8") as handle:
            rows = list(csv.reader(handle))
    except OSError as error:
        raise _fail(where, f"cannot read the file ({error.strerror})") from None
    except UnicodeDecodeError:
        raise _fail(where, "not a UTF-8 text (CSV) file") from None
    if not rows:
        raise _fail(where, "empty file (expected a header line and one row per sample)")
    header = [name.strip() for name in rows[0]]
    missing = [c for c in REQUIRED_COLUMNS if c not in header]
    if missing:
        raise _fail(where, f"missing column {missing[0]!r} (required: "
                           f"{', '.join(REQUIRED_COLUMNS)})")
    index = {name: header.index(name) for name in REQUIRED_COLUMNS}
    data = np.empty((len(rows) - 1, len(REQUIRED_COLUMNS)))
    for k, row in enumerate(rows[1:]):
        line = k + 2
        if len(row) != len(header):
            raise _fail(where, f"line {line}: {len(row)} fields, the header has {len(header)}")
        for j, name in enumerate(REQUIRED_COLUMNS):
            text = row[index[name]].strip()
            try:
                value = float(text)
            except ValueError:
                raise _fail(where, f"line {line}: {name} = {text!r} is not a number") from None
            if not math.isfinite(value):
                raise _fail(where, f"line {line}: {name} is {text or 'empty'} (NaN rows are "
                                   "not allowed: cut the recording or fill the gap)")
            data[k, j] = value
    if data.shape[0] < 2:
        raise _fail(where, "fewer than two samples")
    columns = {name: data[:, j].copy() for j, name in enumerate(REQUIRED_COLUMNS)}
    t = columns["t"]
    steps = np.diff(t)
    if abs(t[0]) > 1e-9 or np.any(np.abs(steps - period) > 1e-6 * period + 1e-9):
        bad = int(np.argmax(np.abs(steps - period) > 1e-6 * period + 1e-9)) \
            if abs(t[0]) <= 1e-9 else -1
        got = f"t[0] = {t[0]:g} s" if bad < 0 else (
            f"a step of {1e3 * steps[bad]:g} ms at line {bad + 3}")
        raise _fail(where, f"t: wrong sampling; expected t = 0, {period:g}, {2 * period:g} ... "
                           f"s ({1 / period:g} Hz, the controller's sample instants), got {got}")
    return columns


def read_recordings(folder: str | Path) -> RecordingSet:
    """Reads and checks a folder of recorded drops (module doc).

    Raises:
        RecordingError: one line naming the file and the problem: a missing index or column, a
            wrong sampling rate, a NaN row, a recording that ends before its impact, a bad
            height, reflex, drive or noise.
    """
    folder = Path(folder)
    index_path = folder / INDEX_FILE
    if not index_path.is_file():
        raise _fail(str(folder), f"no {INDEX_FILE} (the index of the recordings) in the folder")
    try:
        index = yaml.safe_load(index_path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, yaml.YAMLError) as error:
        raise _fail(INDEX_FILE, f"cannot be read as YAML ({' '.join(str(error).split())[:120]})"
                    ) from None
    if not isinstance(index, Mapping):
        raise _fail(INDEX_FILE, "expected a mapping with leg, drive, sensor_noise_std, "
                                "recordings")
    for key in ("leg", "drive", "sensor_noise_std", "recordings"):
        if key not in index:
            raise _fail(INDEX_FILE, f"missing key {key!r}")
    case = str(index["leg"])
    try:
        base = load_scenario(case)
    except ConfigError as error:
        raise _fail(INDEX_FILE, f"leg: {error}") from None
    drive = str(index["drive"])
    if drive not in DRIVES:
        raise _fail(INDEX_FILE, f"drive: {drive!r} is not one of {', '.join(DRIVES)}")
    columns = list(CHANNELS)
    noise_map = index["sensor_noise_std"]
    if not isinstance(noise_map, Mapping):
        raise _fail(INDEX_FILE, "sensor_noise_std: expected a mapping {column: std}")
    noise = {_noise_column(str(k), columns, INDEX_FILE): _positive(
        v, f"{INDEX_FILE}: sensor_noise_std.{k}") for k, v in noise_map.items()}
    given_q = index.get("quantization") or {}
    if not isinstance(given_q, Mapping):
        raise _fail(INDEX_FILE, "quantization: expected a mapping {column: step}")
    described = index.get("columns") or {}
    encoders = [c for c in columns if "encoder" in str(described.get(c, "")).lower()]
    entries = index["recordings"]
    if not isinstance(entries, Sequence) or isinstance(entries, str) or not entries:
        raise _fail(INDEX_FILE, "recordings: expected a non-empty list of {file, drop_height, "
                                "reflex}")
    period = base.controller.period
    recordings = []
    for k, entry in enumerate(entries):
        where = f"{INDEX_FILE}: recordings[{k}]"
        if not isinstance(entry, Mapping) or "file" not in entry or "drop_height" not in entry:
            raise _fail(where, "expected {file, drop_height, reflex}")
        path = folder / str(entry["file"])
        height = _positive(entry["drop_height"], f"{where}.drop_height")
        if height > 5.0:
            raise _fail(where, f"drop_height = {height} m is out of range; allowed [0, 5] m")
        reflex = _reflex(entry.get("reflex"), where)
        data = _read_csv(path, period)
        recording = Recording(path.stem, height, reflex, data)
        _check_impact(recording, base, path.name)
        recordings.append(recording)
    quantization = {}
    for column in encoders:
        if column in given_q:
            quantization[column] = _positive(given_q[column], f"{INDEX_FILE}: quantization."
                                                              f"{column}")
        else:
            quantization[column] = min(quantization_step(r.columns[column]) or math.inf
                                       for r in recordings)
            if not math.isfinite(quantization[column]):
                quantization[column] = 0.0
    return RecordingSet(folder, case, DRIVES[drive], noise, quantization, tuple(recordings))


def _check_impact(recording: Recording, base: Scenario, where: str) -> None:
    import copy

    from drake_hopleg.trial.flight import predicted_touchdown_time

    config = copy.deepcopy(base)
    config.drop.drop_height = recording.drop_height
    impact = predicted_touchdown_time(config)
    if recording.duration < impact + MIN_AFTER_IMPACT:
        raise _fail(where, f"{recording.duration:.3f} s long, shorter than its impact: a drop "
                           f"from {recording.drop_height:g} m lands at {impact:.3f} s and the "
                           f"recording must go on at least {1e3 * MIN_AFTER_IMPACT:g} ms after")
