"""The landing reflex (t1, t2, theta_r): one value type, its search box and its one YAML format.

A reflex retracts the knee reference by theta_r [rad, > 0 = retraction] from t1 to t2 [s since
release, or since the detected impact for a detected trigger] (Fig. 6).  Everything that reads,
writes, searches or applies a reflex goes through `Reflex`:

    reflex = Reflex.parse("0.19,0.40,0.12")          # the --reflex text
    reflex = Reflex.read("best_reflex.yaml")          # the one file format
    reflex.write("best_reflex.yaml", reward=0.83)     # (atomic)
    config = reflex.applied_to(config)                # a copy with config.reflex set
    space = reflex_space()                            # the search box (t1, duration, theta_r)
    reflex = Reflex.from_params(point)                # a point of that space back to a reflex
    write_reflex_modes_yaml("modes.yaml", result)     # the modes of a learning run

The file format (comments carry the provenance, the single data key is ``reflex``):

    # Landing reflex learned by drake_hopleg
    # reward: 0.8123 (trial 412)
    # units: t1, t2 [s since release]; theta_r [rad, > 0 = knee retraction]
    reflex: {t1: 0.1, t2: 0.25, theta_r: 0.3}
"""

from __future__ import annotations

import copy
import dataclasses
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from drake_hopleg.learning.files import modes_yaml
from drake_hopleg.learning.policy import Parameter, PolicySpace
from drake_hopleg.learning.runner import LearningResult
from drake_hopleg.results import atomic_write_text, yaml_float
from drake_hopleg.scenario import ConfigError, Scenario
from drake_hopleg.yaml_loader import expect_finite, load_yaml, read_yaml_text

# The reflex box searched by every learner on the leg: onset t1 [s since release], duration
# t2 - t1 [s] and height theta_r [rad].  Searching (t1, duration) instead of (t1, t2) makes every
# point of the box a feasible reflex (t1 <= t2 by construction).
T1_BOUNDS = (0.0, 0.4)  # s
DURATION_BOUNDS = (0.0, 0.25)  # s
THETA_R_BOUNDS = (0.0, 0.6)  # rad
PARAMETER_NAMES = ("t1", "duration", "theta_r")


@dataclass(frozen=True)
class Reflex:
    """A retraction pulse of height `theta_r` [rad] from `t1` to `t2` [s]."""

    t1: float = 0.0
    t2: float = 0.0
    theta_r: float = 0.0

    def __post_init__(self) -> None:
        for name in ("t1", "t2", "theta_r"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int | float):
                raise ConfigError(f"reflex.{name}: expected a number, got {value!r}")
            if not math.isfinite(value):
                raise ConfigError(f"reflex.{name}: must be finite, got {value!r}")
            object.__setattr__(self, name, float(value))
        if self.t2 < self.t1:
            raise ConfigError(f"reflex.t2 = {self.t2} must be >= reflex.t1 = {self.t1} "
                              "(t1 <= t2: a pulse ends after it starts)")

    @property
    def duration(self) -> float:
        """t2 - t1 [s]."""
        return self.t2 - self.t1

    @property
    def active(self) -> bool:
        """Whether the reflex moves the knee at all (theta_r != 0 over a non-empty interval)."""
        return self.theta_r != 0.0 and self.t2 > self.t1

    def as_tuple(self) -> tuple[float, float, float]:
        """(t1, t2, theta_r)."""
        return (self.t1, self.t2, self.theta_r)

    def params(self) -> dict[str, float]:
        """The point of `reflex_space` for this reflex: {t1, duration, theta_r}."""
        return {"t1": self.t1, "duration": self.duration, "theta_r": self.theta_r}

    @classmethod
    def from_params(cls, params: Mapping[str, float] | Sequence[float]) -> Reflex:
        """A reflex from a point of `reflex_space` ({t1, duration, theta_r}, or a mapping that
        has t2 instead of duration), or from a sequence (t1, t2, theta_r)."""
        if isinstance(params, Mapping):
            try:
                t1 = float(params["t1"])
                t2 = t1 + float(params["duration"]) if "duration" in params else float(params["t2"])
                theta_r = float(params["theta_r"])
            except KeyError as err:
                raise ConfigError(f"reflex: missing {err.args[0]!r} (need t1, t2 or duration, "
                                  f"theta_r), got keys {sorted(params)}") from err
            except (TypeError, ValueError) as err:
                raise ConfigError(f"reflex: t1, t2, theta_r must be numbers: {err}") from err
            return cls(t1, t2, theta_r)
        values = tuple(params)
        if len(values) != 3:
            raise ConfigError(f"reflex: expected (t1, t2, theta_r), got {values!r}")
        return cls(*(float(v) for v in values))

    @classmethod
    def of(cls, value: Reflex | Mapping[str, float] | Sequence[float] | None) -> Reflex | None:
        """`value` as a Reflex (None stays None): a Reflex, a mapping or (t1, t2, theta_r)."""
        if value is None or isinstance(value, Reflex):
            return value
        return cls.from_params(value)

    @classmethod
    def from_config(cls, config: Scenario) -> Reflex:
        """The reflex of a scenario."""
        r = config.reflex
        return cls(r.t1, r.t2, r.theta_r)

    @classmethod
    def parse(cls, text: str, *, field: str = "--reflex") -> Reflex:
        """Parses ``"t1,t2,theta_r"`` (s, s, rad)."""
        parts = [p for p in str(text).replace(" ", "").split(",") if p]
        if len(parts) != 3:
            raise ConfigError(f"{field}: expected three numbers t1,t2,theta_r, got {text!r}")
        try:
            values = [float(p) for p in parts]
        except ValueError as err:
            raise ConfigError(f"{field}: not a number in {text!r}") from err
        try:
            return cls(*values)
        except ConfigError as err:
            raise ConfigError(f"{field}: {err}") from err

    @classmethod
    def read(cls, path: str | Path, *, field: str = "--reflex-file") -> Reflex:
        """Reads a reflex file: ``reflex: {t1, t2, theta_r}`` (the format of `write`), or the
        three keys at the top level (``duration`` may stand for t2 - t1).

        The file goes through the project's one YAML loader (`drake_hopleg.yaml_loader`: its
        bounds and duplicate-key rule) and its type rules: each value a finite number (a bool
        is not one), no other key.

        Raises:
            ConfigError: naming the file and the key.
        """
        path = Path(path)
        source = f"{field} {path}"
        data = load_yaml(read_yaml_text(path, source=field), source=source)
        if isinstance(data, dict) and isinstance(data.get("reflex"), dict):
            extra = sorted(map(str, set(data) - {"reflex"}))
            if extra:
                raise ConfigError(f"{source}: unknown keys {extra} beside 'reflex:'")
            data, prefix = data["reflex"], "reflex."
        else:
            prefix = ""
        if not isinstance(data, dict) or not {"t1", "theta_r"} <= set(data) or not (
                {"t2", "duration"} & set(data)):
            raise ConfigError(f"{source}: has no t1, t2, theta_r (at the top level or under "
                              "'reflex:')")
        allowed = ("t1", "t2", "duration", "theta_r")
        extra = sorted(str(key) for key in data if key not in allowed)
        if extra or {"t2", "duration"} <= set(data):
            raise ConfigError(f"{source}: {prefix}{(extra or ['duration'])[0]}: not a key of a "
                              "reflex; allowed: t1, then t2 or duration, theta_r")
        values = {key: expect_finite(value, f"{source}: {prefix}{key}")
                  for key, value in data.items()}
        try:
            return cls.from_params(values)
        except ConfigError as err:
            raise ConfigError(f"{source}: {err}") from err

    def yaml_text(self, *, reward: float | None = None, trial: int | None = None,
                  source: str = "drake_hopleg") -> str:
        """The file text of this reflex (see the module docstring)."""
        lines = [f"# Landing reflex learned by {source}"]
        if reward is not None and math.isfinite(reward):
            lines.append(f"# reward: {yaml_float(reward)}"
                         + (f" (trial {trial})" if trial is not None and trial >= 0 else ""))
        lines.append("# units: t1, t2 [s since release]; theta_r [rad, > 0 = knee retraction]")
        lines.append(f"reflex: {self.flow()}")
        return "\n".join(lines) + "\n"

    def flow(self) -> str:
        """``{t1: .., t2: .., theta_r: ..}``, exact round-trip floats."""
        return (f"{{t1: {yaml_float(self.t1)}, t2: {yaml_float(self.t2)}, "
                f"theta_r: {yaml_float(self.theta_r)}}}")

    def write(self, path: str | Path, *, reward: float | None = None,
              trial: int | None = None) -> None:
        """Writes the reflex file atomically."""
        atomic_write_text(path, self.yaml_text(reward=reward, trial=trial))

    def applied_to(self, config: Scenario) -> Scenario:
        """A copy of `config` whose reflex pulse is this one (trigger, filter kept)."""
        config = copy.deepcopy(config)
        config.reflex.t1, config.reflex.t2, config.reflex.theta_r = self.as_tuple()
        return config

    def describe(self) -> str:
        """One line for people: ``t1 0.190 s, t2 0.400 s, theta_r 0.120 rad``, or "no reflex"."""
        if not self.active:
            return "no reflex"
        return f"t1 {self.t1:.3f} s, t2 {self.t2:.3f} s, theta_r {self.theta_r:.3f} rad"


NO_REFLEX = Reflex()


def reflex_space(
    t1_bounds: tuple[float, float] = T1_BOUNDS,
    duration_bounds: tuple[float, float] = DURATION_BOUNDS,
    theta_bounds: tuple[float, float] = THETA_R_BOUNDS,
) -> PolicySpace:
    """The search space of the reflex: (t1 [s], duration = t2 - t1 [s], theta_r [rad]).

    Every point of the box is a feasible reflex (duration >= 0 means t1 <= t2); convert a point
    back with `Reflex.from_params`.
    """
    if duration_bounds[0] < 0.0:
        raise ValueError(
            f"Parameter 'duration' (= t2 - t1): the lower bound must be >= 0 so that t1 <= t2, "
            f"got [{duration_bounds[0]!r}, {duration_bounds[1]!r}] s")
    return PolicySpace([
        Parameter("t1", *t1_bounds, unit="s"),
        Parameter("duration", *duration_bounds, unit="s"),
        Parameter("theta_r", *theta_bounds, unit="rad"),
    ])


def is_reflex_params(params: Mapping[str, Any]) -> bool:
    """Whether a parameter dict describes a reflex (t1, theta_r and duration or t2)."""
    return {"t1", "theta_r"} <= set(params) and bool({"duration", "t2"} & set(params))


MODES_UNITS = "t1, t2 [s since release]; theta_r [rad]"


def _mode_entry(params: Mapping[str, float]) -> tuple[str, str]:
    return "reflex", Reflex.from_params(params).flow()


def reflex_modes_yaml(result: LearningResult) -> str:
    """The modes of a reflex learning run as YAML, best first (`learning.modes_yaml` with one
    ``reflex: {t1, t2, theta_r}`` entry per mode):

        modes:
          - reflex: {t1: 0.1, t2: 0.25, theta_r: 0.3}
            reward: 0.8123
            trial: 412
            support: 37
    """
    return modes_yaml(result, entry=_mode_entry, units=MODES_UNITS)


def write_reflex_modes_yaml(path: str | Path, result: LearningResult) -> None:
    """Writes `reflex_modes_yaml(result)` atomically."""
    atomic_write_text(path, reflex_modes_yaml(result))


@dataclass
class LearnedReflex:
    """A best reflex and where it came from.  Times t1, t2 in s since release (or since the
    detected impact for a detected trigger), theta_r in rad (> 0 = retraction)."""

    t1: float
    t2: float
    theta_r: float
    reward: float = math.nan
    tau_max: float = math.nan
    trial: int = -1
    trials: int = 0
    seed: int = 0
    restrict: str | None = None
    trigger: str = "time"
    source: str = "learned"
    elapsed_s: float = 0.0

    @classmethod
    def from_reflex(cls, reflex: Reflex, **provenance: Any) -> LearnedReflex:
        """A learned reflex of the pulse `reflex` and the given provenance fields."""
        return cls(t1=reflex.t1, t2=reflex.t2, theta_r=reflex.theta_r, **provenance)

    @property
    def reflex(self) -> Reflex:
        """The pulse as a `Reflex`."""
        return Reflex(self.t1, self.t2, self.theta_r)

    def as_tuple(self) -> tuple[float, float, float]:
        return (self.t1, self.t2, self.theta_r)

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)
