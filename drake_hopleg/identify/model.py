"""The residual model: the recorded drops simulated with a set of parameter values, and their
weighted residuals against the recordings.

`DropModel` is a frozen, picklable value (the scenario as YAML, the fitted fields, the drops'
setups), so its simulations run on any executor of `drake_hopleg.learning.parallel`.  The fitted
numbers travel as their logarithms (`to_log`, `from_log`): every default parameter is a
positive physical constant, a step is a relative change, and a sampled covariance stays
positive.

The weighted residual of a channel c at sample k is (simulated - recorded) / sigma_c with
sigma_c^2 = noise_c^2 + q_c^2 / 12 (`RecordingSet.sigma`): at the true parameters and with the
stated noise, the sum of squares is about the number of samples.
"""

from __future__ import annotations

import copy
import math
from collections.abc import Sequence
from concurrent.futures import Executor
from dataclasses import dataclass

import numpy as np

from drake_hopleg.identify.recordings import CHANNELS, RecordingSet
from drake_hopleg.landing.reflex import Reflex
from drake_hopleg.scenario import (
    ConfigError,
    Scenario,
    config_from_yaml_text,
    config_to_yaml,
    parameter_table,
    validate,
)

__all__ = ["CANDIDATES", "DEFAULT_PARAMETERS", "DropModel", "RecordedDrop", "evaluate",
           "field_range", "weighted_residuals"]

# The uncertain numbers the recordings might inform (tags [A] or soft [P] values of the
# parameter table): the ground's stiffness, damping and friction, the transmission's stiffness,
# damping and rotor damping, and the joints' and slider's damping.  `DEFAULT_PARAMETERS` is
# the subset the sensitivity check keeps (docs in `drake_hopleg.identify`).
CANDIDATES = ("ground.stiffness", "ground.damping", "ground.friction", "transmission.stiffness",
              "transmission.damping", "transmission.rotor_damping", "leg.knee_damping",
              "leg.hip_damping", "leg.slider_damping")
DEFAULT_PARAMETERS = ("ground.stiffness", "ground.damping", "ground.friction",
                      "transmission.stiffness", "transmission.damping",
                      "transmission.rotor_damping", "leg.knee_damping", "leg.hip_damping")
# A failed or diverged simulation's samples count this many noise units off [-].
FAILED_RESIDUAL = 1e3


def field_range(name: str) -> tuple[float, float]:
    """The allowed (lo, hi) of a numeric Scenario field; ConfigError for another name."""
    for row in parameter_table():
        if row["name"] == name:
            if isinstance(row["value"], bool) or not isinstance(row["value"], int | float):
                break
            meta = row["meta"]
            lo = meta.get("lo")
            hi = meta.get("hi")
            return (-math.inf if lo is None else float(lo), math.inf if hi is None else float(hi))
    numeric = [r["name"] for r in parameter_table()
               if isinstance(r["value"], float) and not isinstance(r["value"], bool)]
    raise ConfigError(f"--params {name}: not a numeric scenario field (e.g. "
                      f"{', '.join(numeric[:4])}, ...)")


def _get(config: Scenario, name: str) -> float:
    group, attribute = name.split(".")
    return float(getattr(getattr(config, group), attribute))


def _set(config: Scenario, name: str, value: float) -> None:
    group, attribute = name.split(".")
    setattr(getattr(config, group), attribute, float(value))


@dataclass(frozen=True)
class RecordedDrop:
    """The setup of one recorded drop: what the model needs to simulate it."""

    name: str
    drop_height: float  # m
    reflex: tuple[float, float, float]  # (t1 [s], t2 [s], theta_r [rad]); zeros: none
    time: tuple[float, ...]  # the recording's sample times [s]


@dataclass(frozen=True)
class DropModel:
    """The recorded drops as the scenario simulates them, with `fields` set from values.

    Args:
        config_yaml: the base scenario (the leg's case, the recorded drive), `config_to_yaml`.
        fields: the fitted dotted fields, e.g. ("ground.stiffness", ...).
        drops: the recorded drops.
        fidelity: of every simulation ("accurate": the fit compares 1 kHz samples around the
            impact, which the fast 1 ms plant step shifts by up to 4 % in tau*).
    """

    config_yaml: str
    fields: tuple[str, ...]
    drops: tuple[RecordedDrop, ...]
    fidelity: str = "accurate"

    @classmethod
    def from_recordings(cls, recordings: RecordingSet, fields: Sequence[str], *,
                        base: Scenario | None = None, fidelity: str = "accurate") -> DropModel:
        """The model of `recordings` with `fields` fitted, over `base` (default: the
        recordings' own scenario)."""
        config = copy.deepcopy(base) if base is not None else recordings.scenario()
        config.simulation.fidelity = fidelity
        # The fall is simulated, not fast-forwarded: the closed-form fall leaves out the passive
        # hip's swing (slider drag), which the hip encoder records (flight-phase residual of
        # q_hip 75 -> 17 sigma on the shipped 0.2 m drop when the fall is simulated).
        config.simulation.fast_forward_flight = False
        fields = tuple(fields)
        if not fields:
            raise ConfigError("--params: give at least one field to fit")
        for name in fields:
            lo, _ = field_range(name)
            if not _get(config, name) > 0.0 or lo < 0.0:
                raise ConfigError(f"--params {name}: only positive constants can be fitted "
                                  f"(nominal {_get(config, name)!r})")
        if len(set(fields)) != len(fields):
            raise ConfigError("--params: a field is given twice")
        drops = tuple(RecordedDrop(r.name, r.drop_height, r.reflex.as_tuple(),
                                   tuple(float(t) for t in r.time))
                      for r in recordings.recordings)
        return cls(config_to_yaml(validate(config)), fields, drops, fidelity)

    def base(self) -> Scenario:
        return config_from_yaml_text(self.config_yaml)

    def nominal(self) -> np.ndarray:
        """The base scenario's values of the fields."""
        config = self.base()
        return np.array([_get(config, name) for name in self.fields])

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """The fields' allowed ranges, in log space (a zero lower end: 1e-9 of the nominal)."""
        nominal = self.nominal()
        lo, hi = [], []
        for name, value in zip(self.fields, nominal, strict=True):
            a, b = field_range(name)
            lo.append(math.log(max(a, 1e-9 * value)) + 1e-9)
            hi.append(math.log(b) - 1e-9 if math.isfinite(b) else math.inf)
        return np.array(lo), np.array(hi)

    def scenario(self, values: Sequence[float]) -> Scenario:
        """The base scenario with the fields set to `values` (natural units), validated."""
        config = self.base()
        for name, value in zip(self.fields, values, strict=True):
            _set(config, name, value)
        return validate(config)

    def drop_config(self, values: Sequence[float], index: int) -> Scenario:
        """The scenario of recorded drop `index` with the fields at `values`."""
        config = self.scenario(values)
        drop = self.drops[index]
        config.drop.drop_height = drop.drop_height
        config.drop.horizon = drop.time[-1] + 1e-9
        return validate(Reflex(*drop.reflex).applied_to(config))

    def simulate(self, values: Sequence[float], index: int) -> dict[str, np.ndarray] | None:
        """The channels of drop `index` simulated at `values`, on its recorded times (None
        when the simulation failed or diverged)."""
        from drake_hopleg.trial.simulate import simulate_drop

        config = self.drop_config(values, index)
        result = simulate_drop(config)
        series = result.series
        times = np.asarray(self.drops[index].time)
        out = {}
        period = config.controller.period
        for column, (attribute, factor) in CHANNELS.items():
            scale = config.transmission.gear_ratio if factor == "gear_ratio" else 1.0
            # The recorded voltage at t_k is the command held over the next period; the
            # series' voltage at t_k is the one held up to t_k.
            at = times + period if column == "voltage" else times
            values_k = np.interp(at, series.time, scale * getattr(series, attribute))
            if not np.all(np.isfinite(values_k)):
                return None
            out[column] = values_k
        out["peak_link_torque"] = np.array([float(result.metrics.peak_link_torque)])
        return out


def to_log(values: Sequence[float]) -> np.ndarray:
    return np.log(np.asarray(values, dtype=float))


def from_log(x: Sequence[float]) -> np.ndarray:
    return np.exp(np.asarray(x, dtype=float))


def _simulate_task(model: DropModel, values: tuple[float, ...], indices: tuple[int, ...]
                   ) -> list[dict[str, np.ndarray] | None]:
    return [model.simulate(values, k) for k in indices]


def evaluate(model: DropModel, points: Sequence[Sequence[float]], *,
             executor: Executor | None = None) -> list[list[dict[str, np.ndarray] | None]]:
    """The simulated drops of every point (natural values): [point][drop].

    One task per point (its drops share one built diagram in the worker: the ground's and the
    joints' numbers are structural); a single point is split into one task per drop so that
    every worker has work."""
    points = [tuple(float(v) for v in p) for p in points]
    n = len(model.drops)
    if executor is None:
        return [_simulate_task(model, p, tuple(range(n))) for p in points]
    workers = getattr(executor, "_max_workers", 2) or 2
    if len(points) < workers:
        futures = [[executor.submit(_simulate_task, model, p, (k,)) for k in range(n)]
                   for p in points]
        return [[f.result()[0] for f in row] for row in futures]
    futures = [executor.submit(_simulate_task, model, p, tuple(range(n))) for p in points]
    return [f.result() for f in futures]


def weighted_residuals(recordings: RecordingSet, simulated: Sequence[dict | None],
                       channels: Sequence[str]) -> np.ndarray:
    """(simulated - recorded) / sigma for every drop, channel and sample, one vector (drops
    outer, then channels, then samples); a failed drop counts FAILED_RESIDUAL per sample."""
    parts = []
    for recording, sim in zip(recordings.recordings, simulated, strict=True):
        for column in channels:
            recorded = recording.columns[column]
            if sim is None:
                parts.append(np.full(recorded.size, FAILED_RESIDUAL))
            else:
                parts.append((sim[column] - recorded) / recordings.sigma(column))
    return np.concatenate(parts)
