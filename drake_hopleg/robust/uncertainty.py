"""What we do not know about the robot: a distribution over the uncertain numbers of a `Scenario`.

An `UncertaintyModel` is a tuple of `UncertainParameter`s, each a dotted numeric field of
`drake_hopleg.scenario.Scenario` (``ground.stiffness``), its distribution over a range [lo, hi]
and the source of (or the reason for) that range.  The parameters are independent, so a point of
the unit cube maps to parameter values through each marginal's inverse CDF (`from_unit`); that
is also how the Morris and Sobol' designs of `drake_hopleg.robust.sensitivity` become trials.

Distributions (`DISTRIBUTIONS`):

- ``uniform``: uniform on [lo, hi];
- ``loguniform``: log-uniform on [lo, hi] (0 < lo): for a number known only to a factor;
- ``normal``: a normal of mean (lo + hi) / 2 and standard deviation (hi - lo) / 4, truncated
  to [lo, hi] (the range is +-2 sigma).

With ``relative: true`` lo and hi are offsets added to the scenario's own value (the drop
height +- 1 cm of whatever height a study drops from); the sampled values are then offsets too.

The named models live in ``uncertainty.yaml`` beside this module (``load_uncertainty("default")``),
one mapping per model from dotted field to ``{distribution, lo, hi, relative, source}``.
"""

from __future__ import annotations

import copy
import dataclasses
import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import scipy.stats

from drake_hopleg.scenario import ConfigError, Scenario, validate
from drake_hopleg.yaml_loader import expect_number, load_yaml, read_yaml_text

DISTRIBUTIONS = ("uniform", "loguniform", "normal")

UNCERTAINTY_FILE = Path(__file__).resolve().parent / "uncertainty.yaml"

_KEYS = ("distribution", "lo", "hi", "relative", "source")


def _scenario_fields() -> dict[str, dataclasses.Field]:
    """Every numeric (float) leaf field of `Scenario`, by dotted name."""
    out = {}
    for group in dataclasses.fields(Scenario):
        default = Scenario()
        value = getattr(default, group.name)
        if not dataclasses.is_dataclass(value):
            continue
        for f in dataclasses.fields(value):
            if f.type in ("float", float):
                out[f"{group.name}.{f.name}"] = f
    return out


_FIELDS = _scenario_fields()


def _allowed_text(meta: dict) -> str:
    left = "(" if meta.get("lo_open") else "["
    right = ")" if meta.get("hi_open") else "]"
    unit = meta.get("unit", "")
    return f"{left}{meta.get('lo')}, {meta.get('hi')}{right} {unit}".rstrip()


def _inside(value: float, meta: dict) -> bool:
    lo, hi = meta.get("lo"), meta.get("hi")
    if lo is not None and (value <= lo if meta.get("lo_open") else value < lo):
        return False
    return not (hi is not None and (value >= hi if meta.get("hi_open") else value > hi))


@dataclass(frozen=True)
class UncertainParameter:
    """One uncertain number of the model.

    Attributes:
        field: the dotted numeric `Scenario` field, e.g. ``"ground.stiffness"``.
        distribution: one of `DISTRIBUTIONS`.
        lo: the low end of the range, in the field's unit (an offset when `relative`).
        hi: the high end of the range (> lo), in the field's unit (an offset when `relative`).
        relative: True when lo, hi are offsets from the scenario's value.
        source: where the range comes from, or why it is what it is.
    """

    field: str
    distribution: str
    lo: float
    hi: float
    relative: bool = False
    source: str = ""

    def __post_init__(self):
        name = self.field
        if name not in _FIELDS:
            raise ConfigError(f"{name}: unknown uncertain parameter; it must be a numeric "
                              "Scenario field such as ground.stiffness or drop.drop_height")
        if self.distribution not in DISTRIBUTIONS:
            raise ConfigError(f"{name}.distribution: {self.distribution!r} is not one of "
                              f"{', '.join(DISTRIBUTIONS)}")
        for key in ("lo", "hi"):
            value = getattr(self, key)
            if isinstance(value, bool) or not isinstance(value, int | float) or \
                    not math.isfinite(value):
                raise ConfigError(f"{name}.{key}: expected a finite number, got {value!r}")
        if not isinstance(self.relative, bool):
            raise ConfigError(f"{name}.relative: expected true or false, got {self.relative!r}")
        if not isinstance(self.source, str) or not self.source.strip():
            raise ConfigError(f"{name}.source: give the source of the range or the reason "
                              "for it (a non-empty text)")
        meta = _FIELDS[name].metadata
        unit = meta.get("unit", "")
        if not self.lo < self.hi:
            raise ConfigError(f"{name}: lo = {self.lo} must be < hi = {self.hi} {unit} "
                              "(a range runs from its minimum to its maximum)".replace("  ", " "))
        if self.distribution == "loguniform" and (self.relative or self.lo <= 0.0):
            raise ConfigError(f"{name}: a loguniform range needs absolute bounds 0 < lo < hi, "
                              f"got [{self.lo}, {self.hi}]"
                              + (" relative" if self.relative else ""))
        if not self.relative:
            for key in ("lo", "hi"):
                if not _inside(getattr(self, key), meta):
                    raise ConfigError(f"{name}: the range [{self.lo}, {self.hi}] {unit} leaves "
                                      f"the field's allowed range {_allowed_text(meta)}"
                                      .replace("  ", " "))

    @property
    def unit(self) -> str:
        """The unit of the field (and of lo, hi)."""
        return _FIELDS[self.field].metadata.get("unit", "")

    @property
    def tag(self) -> str:
        """The source tag of the field's nominal value ([P], [S], [A])."""
        return _FIELDS[self.field].metadata.get("tag", "")

    def marginal(self):
        """The frozen scipy.stats distribution of the values (offsets when `relative`)."""
        lo, hi = float(self.lo), float(self.hi)
        if self.distribution == "uniform":
            return scipy.stats.uniform(loc=lo, scale=hi - lo)
        if self.distribution == "loguniform":
            return scipy.stats.loguniform(lo, hi)
        return scipy.stats.truncnorm(-2.0, 2.0, loc=0.5 * (lo + hi), scale=0.25 * (hi - lo))

    def salib_entry(self) -> tuple[list[float], str]:
        """(bounds, dist) in SALib's notation for this marginal."""
        lo, hi = float(self.lo), float(self.hi)
        if self.distribution == "uniform":
            return [lo, hi], "unif"
        if self.distribution == "loguniform":
            return [lo, hi], "logunif"
        return [lo, hi, 0.5 * (lo + hi), 0.25 * (hi - lo)], "truncnorm"


@dataclass(frozen=True)
class UncertaintyModel:
    """Independent uncertain parameters; a row of values is one model of the robot."""

    parameters: tuple[UncertainParameter, ...]

    def __post_init__(self):
        object.__setattr__(self, "parameters", tuple(self.parameters))
        if not self.parameters:
            raise ConfigError("uncertainty: the model has no parameters")
        seen = set()
        for p in self.parameters:
            if not isinstance(p, UncertainParameter):
                raise ConfigError(f"uncertainty: expected UncertainParameter, got {p!r}")
            if p.field in seen:
                raise ConfigError(f"{p.field}: the parameter is given twice")
            seen.add(p.field)

    @property
    def names(self) -> tuple[str, ...]:
        """The dotted fields, in order."""
        return tuple(p.field for p in self.parameters)

    @property
    def dimension(self) -> int:
        """The number of parameters."""
        return len(self.parameters)

    def salib_problem(self) -> dict:
        """The model as a SALib problem: ``num_vars``, ``names``, ``bounds``, ``dists``
        (``unif``, ``logunif``, ``truncnorm``; offsets for the relative parameters).

        The sensitivity stage samples SALib's designs on the unit cube instead and maps them
        with `from_unit` (the same marginals); this dict documents them for SALib users.
        """
        entries = [p.salib_entry() for p in self.parameters]
        return {"num_vars": self.dimension, "names": list(self.names),
                "bounds": [bounds for bounds, _ in entries],
                "dists": [dist for _, dist in entries]}

    def from_unit(self, u: np.ndarray) -> np.ndarray:
        """Points of the unit cube (n, d) -> parameter values (n, d) by each marginal's inverse
        CDF (offsets for the relative parameters), in the fields' units.

        Raises:
            ValueError: `u` is not (n, d) with every entry in [0, 1].
        """
        u = np.asarray(u, dtype=float)
        if u.ndim == 1 and u.size == self.dimension:
            u = u[np.newaxis, :]
        if u.ndim != 2 or u.shape[1] != self.dimension:
            raise ValueError(f"from_unit: expected an array of shape (n, {self.dimension}), "
                             f"got {u.shape}")
        if not np.all((u >= 0.0) & (u <= 1.0)):
            raise ValueError("from_unit: every entry must lie in [0, 1]")
        values = np.empty_like(u)
        for j, p in enumerate(self.parameters):
            values[:, j] = np.clip(p.marginal().ppf(u[:, j]), p.lo, p.hi)
        return values

    def sample(self, n: int, *, seed: int) -> np.ndarray:
        """`n` independent models (n, d), reproducible: the same seed gives the same array.

        Uniform points of numpy's ``Generator(PCG64(seed))`` mapped by `from_unit`.
        """
        if isinstance(n, bool) or not isinstance(n, int | np.integer) or n < 0:
            raise ValueError(f"sample: n must be an integer >= 0, got {n!r}")
        rng = np.random.Generator(np.random.PCG64(seed))
        return self.from_unit(rng.random((int(n), self.dimension)))

    def nominal_values(self, scenario: Scenario) -> np.ndarray:
        """The values of `scenario` itself (0 for the relative parameters), shape (d,)."""
        return np.array([0.0 if p.relative else float(_get(scenario, p.field))
                         for p in self.parameters])

    def apply(self, scenario: Scenario, values: Sequence[float]) -> Scenario:
        """A validated copy of `scenario` with the values set (relative ones added).

        Raises:
            ValueError: `values` does not have one entry per parameter.
            ConfigError: the resulting scenario is invalid, naming the field and its range.
        """
        values = np.asarray(values, dtype=float).reshape(-1)
        if values.size != self.dimension:
            raise ValueError(f"apply: expected {self.dimension} values ({', '.join(self.names)})"
                             f", got {values.size}")
        out = copy.deepcopy(scenario)
        for p, value in zip(self.parameters, values, strict=True):
            group, name = p.field.split(".")
            base = float(getattr(getattr(out, group), name)) if p.relative else 0.0
            setattr(getattr(out, group), name, base + float(value))
        return validate(out)

    def subset(self, names: Sequence[str]) -> UncertaintyModel:
        """The model of the named parameters only, in the order given.

        Raises:
            ConfigError: a name that is not a parameter of this model.
        """
        by_name = {p.field: p for p in self.parameters}
        missing = [name for name in names if name not in by_name]
        if missing:
            raise ConfigError(f"{missing[0]}: not a parameter of this uncertainty model; "
                              f"allowed: {', '.join(self.names)}")
        return UncertaintyModel(tuple(by_name[name] for name in names))

    def table_rows(self) -> list[dict[str, Any]]:
        """One row per parameter for reports: field, distribution, lo, hi, relative, unit, tag
        (of the nominal value) and source."""
        return [dict(field=p.field, distribution=p.distribution, lo=p.lo, hi=p.hi,
                     relative=p.relative, unit=p.unit, tag=p.tag, source=p.source)
                for p in self.parameters]


def _get(scenario: Scenario, dotted: str) -> Any:
    group, name = dotted.split(".")
    return getattr(getattr(scenario, group), name)


def _parameter(name: Any, entry: Any) -> UncertainParameter:
    if not isinstance(name, str):
        raise ConfigError(f"uncertainty: {name!r}: a parameter is named by its dotted field")
    if not isinstance(entry, dict):
        raise ConfigError(f"{name}: expected a mapping of {', '.join(_KEYS)}, got {entry!r}")
    for key in entry:
        if key not in _KEYS:
            raise ConfigError(f"{name}.{key}: unknown key; allowed: {', '.join(_KEYS)}")
    for key in ("distribution", "lo", "hi", "source"):
        if key not in entry:
            raise ConfigError(f"{name}.{key}: missing (each parameter needs "
                              "distribution, lo, hi and source)")
    return UncertainParameter(
        field=name, distribution=entry["distribution"], lo=expect_number(entry["lo"], f"{name}.lo"),
        hi=expect_number(entry["hi"], f"{name}.hi"), relative=entry.get("relative", False),
        source=entry["source"])


def uncertainty_names(*, filename: str | Path | None = None) -> tuple[str, ...]:
    """The named models of an uncertainty file (default: the shipped ``uncertainty.yaml``)."""
    path = Path(filename) if filename is not None else UNCERTAINTY_FILE
    document = load_yaml(read_yaml_text(path, source="uncertainty"), source="uncertainty")
    return tuple(document or ())


def load_uncertainty(name: str = "default", *, filename: str | Path | None = None,
                     text: str | None = None) -> UncertaintyModel:
    """The uncertainty model `name` of a YAML file or text.

    Args:
        name: the entry of the document (``default`` in the shipped file).
        filename: a YAML file (default: the shipped ``robust/uncertainty.yaml``).
        text: YAML text instead of a file.

    Raises:
        ConfigError: one line naming the field: unknown model, field, key or distribution,
            lo >= hi, a range outside the field's allowed range (e.g. a negative stiffness).
    """
    if text is None:
        path = Path(filename) if filename is not None else UNCERTAINTY_FILE
        text = read_yaml_text(path, source="uncertainty")
    document = load_yaml(text, source="uncertainty")  # the one bounded loader
    if not isinstance(document, dict) or name not in document:
        names = ", ".join(map(str, document)) if isinstance(document, dict) else ""
        raise ConfigError(f"uncertainty: no model named {name!r}; allowed: {names}")
    entries = document[name]
    if not isinstance(entries, dict) or not entries:
        raise ConfigError(f"uncertainty.{name}: expected a mapping from dotted field to "
                          "{distribution, lo, hi, relative, source}")
    return UncertaintyModel(tuple(_parameter(key, value) for key, value in entries.items()))
