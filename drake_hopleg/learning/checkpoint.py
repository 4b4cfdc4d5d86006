"""The learning checkpoint: written atomically after every round, validated in full on load.

A checkpoint is one JSON object:

    {"format": CHECKPOINT_FORMAT,
     "settings": {objective, space, optimizer, optimizer_settings, seed, batch, trials},
     "optimizer_state": Optimizer.state_dict(),
     "records": [one record per trial, see runner.LearningResult],
     "sha256": hex digest of the canonical JSON of the four entries above}

Nothing in a checkpoint is trusted.  `load_checkpoint` checks every record against the file's
own settings (types, finite values, the trial and round counters, unit coordinates in [0, 1],
physical parameters inside the policy box and equal to the map of their unit coordinates,
rewards >= 0 and 0 for failed trials), the records against the optimizer's particles and its
ask counter, each reward against the reward of its recorded landing (the objective's own rule,
when it has one: a reward edited consistently everywhere and re-hashed is refused), and finally
the content hash, which catches what the field checks cannot (an edited metric).  A bad file
raises `CheckpointError` naming the record and the field, before any trial runs; the file is
only ever read.
"""

from __future__ import annotations

import hashlib
import math
import os
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

from drake_hopleg.learning.policy import PolicySpace
from drake_hopleg.results import atomic_write_text, canonical_json, read_json

__all__ = [
    "CHECKPOINT_FORMAT",
    "CheckpointError",
    "check_resume_settings",
    "checkpoint_digest",
    "load_checkpoint",
    "write_checkpoint",
]

CHECKPOINT_FORMAT = "drake_hopleg.learning.checkpoint/1"
RECORD_KEYS = ("trial", "round", "params", "u", "reward", "failed", "reason", "attempts",
               "metrics")
_SETTING_KEYS = ("objective", "space", "optimizer", "optimizer_settings", "seed", "batch",
                 "trials")
_CONTENT_KEYS = ("format", "settings", "optimizer_state", "records")


class CheckpointError(ValueError):
    """A checkpoint that cannot be used: unreadable, malformed, edited, or of another run."""


def _canonical(obj: Any) -> str:
    return canonical_json(obj)  # strict: a non-finite number is written (and hashed) as null


def checkpoint_digest(data: Mapping[str, Any]) -> str:
    """The sha256 of the canonical JSON of the checkpoint's content (everything but the
    digest itself)."""
    return hashlib.sha256(
        _canonical({key: data.get(key) for key in _CONTENT_KEYS}).encode("ascii")).hexdigest()


def write_checkpoint(path: str | os.PathLike, *, settings: Mapping[str, Any],
                     optimizer_state: Mapping[str, Any],
                     records: Sequence[Mapping[str, Any]]) -> None:
    """Writes a checkpoint atomically, with its content hash.

    The file is the canonical (compact, sorted) JSON the hash is taken of, plus the hash: one
    serialization per write, which matters because a run rewrites it after every round.
    """
    text = _canonical({"format": CHECKPOINT_FORMAT, "settings": settings,
                       "optimizer_state": optimizer_state, "records": records})
    digest = hashlib.sha256(text.encode("ascii")).hexdigest()
    # "sha256" sorts after every content key, so the file stays canonical.
    atomic_write_text(path, f'{text[:-1]},"sha256":"{digest}"}}\n')


# --- field checks ---------------------------------------------------------------------------


def _is_int(value: Any) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


def _is_number(value: Any) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool)


def _short(value: Any) -> str:
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


class _Checker:
    def __init__(self, path: Path) -> None:
        self.path = path

    def fail(self, where: str, message: str) -> CheckpointError:
        return CheckpointError(
            f"checkpoint {self.path} is corrupt or was edited: {where}: {message} (the file was "
            "not changed; restore it, or remove it to start a new run)")

    def int_at_least(self, where: str, value: Any, lowest: int) -> int:
        if not _is_int(value) or value < lowest:
            raise self.fail(where, f"must be an integer >= {lowest}, got {_short(value)}")
        return value

    def settings(self, data: Any) -> tuple[PolicySpace, int, int]:
        if not isinstance(data, dict):
            raise self.fail("settings", f"must be an object, got {_short(data)}")
        missing = [key for key in _SETTING_KEYS if key not in data]
        if missing:
            raise self.fail("settings", f"missing {', '.join(missing)}")
        for key in ("objective", "optimizer"):
            if not isinstance(data[key], str):
                raise self.fail(f"settings.{key}", f"must be a string, got {_short(data[key])}")
        if not isinstance(data["optimizer_settings"], dict):
            raise self.fail("settings.optimizer_settings", "must be an object")
        self.int_at_least("settings.seed", data["seed"], 0)
        batch = self.int_at_least("settings.batch", data["batch"], 1)
        trials = self.int_at_least("settings.trials", data["trials"], 1)
        try:
            if not isinstance(data["space"], list):
                raise TypeError("not a list")
            space = PolicySpace.from_dict(data["space"])
        except (KeyError, TypeError, ValueError, AttributeError) as error:
            raise self.fail("settings.space", f"not a valid policy space ({error})") from error
        return space, batch, trials

    def record(self, index: int, record: Any, space: PolicySpace, batch: int) -> None:
        where = f"record {index}"
        if not isinstance(record, dict):
            raise self.fail(where, f"must be an object, got {_short(record)}")
        missing = [key for key in RECORD_KEYS if key not in record]
        extra = sorted(set(record) - set(RECORD_KEYS))
        if missing or extra:
            raise self.fail(where, f"missing fields {missing}, unexpected fields {extra}")
        if record["trial"] != index or not _is_int(record["trial"]):
            raise self.fail(f"{where}.trial", f"must be {index}, got {_short(record['trial'])}")
        if record["round"] != index // batch or not _is_int(record["round"]):
            raise self.fail(f"{where}.round",
                            f"must be {index // batch} (batch {batch}), got "
                            f"{_short(record['round'])}")
        u = record["u"]
        if (not isinstance(u, list) or len(u) != space.dim
                or not all(_is_number(x) and 0.0 <= x <= 1.0 for x in u)):
            raise self.fail(f"{where}.u", f"must be {space.dim} numbers in [0, 1], got "
                            f"{_short(u)}")
        params = record["params"]
        if not isinstance(params, dict) or sorted(params) != sorted(space.names):
            raise self.fail(f"{where}.params", f"must hold exactly {list(space.names)}, got "
                            f"{_short(params)}")
        expected = space.params_from_unit(u)
        for parameter in space.parameters:
            value = params[parameter.name]
            field = f"{where}.params.{parameter.name}"
            if not _is_number(value) or not parameter.lo <= value <= parameter.hi:
                raise self.fail(field, f"{_short(value)} is outside the policy box "
                                f"[{parameter.lo!r}, {parameter.hi!r}] {parameter.unit}".rstrip())
            if value != expected[parameter.name]:
                raise self.fail(field, f"{value!r} does not match its unit coordinate "
                                f"(expected {expected[parameter.name]!r})")
        if not isinstance(record["failed"], bool):
            raise self.fail(f"{where}.failed", f"must be true or false, got "
                            f"{_short(record['failed'])}")
        reward = record["reward"]
        if not _is_number(reward) or not math.isfinite(reward) or reward < 0.0:
            raise self.fail(f"{where}.reward", f"must be a finite number >= 0, got "
                            f"{_short(reward)}")
        if record["failed"] and reward != 0.0:
            raise self.fail(f"{where}.reward", f"a failed trial scores 0, got {reward!r}")
        if not isinstance(record["reason"], str):
            raise self.fail(f"{where}.reason", f"must be a string, got {_short(record['reason'])}")
        self.int_at_least(f"{where}.attempts", record["attempts"], 1)
        metrics = record["metrics"]
        if not isinstance(metrics, dict) or not all(
                value is None or isinstance(value, bool | int | float | str)
                for value in metrics.values()):
            raise self.fail(f"{where}.metrics", "must be an object of scalars")

    def counters(self, state: Mapping[str, Any], records: list[dict[str, Any]]) -> None:
        """The optimizer's ask counter: a run saves whole rounds, each asked and told, so it
        equals the number of records."""
        asked = state.get("n_asked")
        if not _is_int(asked) or asked != len(records):
            raise self.fail("optimizer_state.n_asked", f"must be {len(records)} (one ask per "
                            f"record), got {_short(asked)}")

    def rewards(self, records: list[dict[str, Any]],
                reward_of: Callable[[Mapping[str, Any]], float | None]) -> None:
        """Each valid record's reward against the reward of its recorded landing (`reward_of`
        its metrics: the objective's own rule), so a reward edited consistently everywhere and
        re-hashed is still refused."""
        for index, record in enumerate(records):
            if record["failed"]:
                continue
            try:
                expected = reward_of(record["metrics"])
            except (KeyError, TypeError, ValueError) as error:
                raise self.fail(f"record {index}.metrics", f"cannot give the reward of the "
                                f"landing ({error!r})") from error
            if expected is None or not math.isclose(record["reward"], expected, rel_tol=1e-12,
                                                    abs_tol=1e-15):
                raise self.fail(f"record {index}.reward", f"{record['reward']!r} is not the "
                                f"reward of its recorded landing ({expected!r} by the "
                                "objective's reward rule from its metrics)")

    def particles(self, state: Any, records: list[dict[str, Any]]) -> None:
        try:
            particles = state["particles"]
            columns = {name: particles[name] for name in ("u", "rewards", "failed")}
        except (KeyError, TypeError) as error:
            raise self.fail("optimizer_state.particles", f"missing or malformed ({error!r})") \
                from error
        for name, column in columns.items():
            if not isinstance(column, list) or len(column) != len(records):
                raise self.fail(f"optimizer_state.particles.{name}",
                                f"must list one entry per record ({len(records)})")
        for index, record in enumerate(records):
            for name, key in (("u", "u"), ("rewards", "reward"), ("failed", "failed")):
                told = columns[name][index]
                if told != record[key] or type(told) is not type(record[key]):
                    raise self.fail(f"record {index}.{key}",
                                    f"{_short(record[key])} differs from the optimizer state's "
                                    f"{_short(told)}")


def load_checkpoint(path: str | os.PathLike, *,
                    reward_of: Callable[[Mapping[str, Any]], float | None] | None = None,
                    ) -> dict[str, Any]:
    """Reads a checkpoint and validates all of it (module doc) before any work.

    Args:
        path: the checkpoint file.
        reward_of: the objective's reward of a record's metrics (e.g.
            `DropObjective.reward_of`), None when it has none: each valid record's reward
            must equal it.

    Returns:
        The checkpoint's data (format, settings, optimizer_state, records, sha256).

    Raises:
        CheckpointError (a ValueError): unreadable, not a learning checkpoint, or a field that
            is malformed or was edited; the message names the record and the field.
    """
    path = Path(path)
    checker = _Checker(path)
    try:
        data = read_json(path)  # strict: a bare NaN or Infinity is refused
    except (OSError, UnicodeDecodeError) as error:
        raise CheckpointError(f"checkpoint {path} cannot be read: "
                              f"{getattr(error, 'strerror', None) or error}") from error
    except (ValueError, RecursionError) as error:
        raise CheckpointError(f"checkpoint {path} is corrupt (not valid JSON: {error})") \
            from error
    if not isinstance(data, dict) or data.get("format") != CHECKPOINT_FORMAT:
        found = data.get("format") if isinstance(data, dict) else None
        raise CheckpointError(f"checkpoint {path} is corrupt or not a learning checkpoint "
                              f"(format {_short(found)}, expected {CHECKPOINT_FORMAT!r})")
    for key in ("settings", "optimizer_state", "records", "sha256"):
        if key not in data:
            raise CheckpointError(f"checkpoint {path} is corrupt: missing {key!r}")
    extra = sorted(set(data) - {*_CONTENT_KEYS, "sha256"})
    if extra:
        raise checker.fail("top level", f"unexpected entries {extra}")
    space, batch, trials = checker.settings(data["settings"])
    records = data["records"]
    if not isinstance(records, list):
        raise CheckpointError(f"checkpoint {path} is corrupt: 'records' is not a list")
    if not isinstance(data["optimizer_state"], dict):
        raise checker.fail("optimizer_state", "must be an object")
    if len(records) > trials:
        raise checker.fail("records", f"{len(records)} records but settings.trials = {trials}")
    if len(records) % batch and len(records) != trials:
        raise checker.fail("records", f"{len(records)} records is not a whole number of rounds "
                           f"of {batch} (a run only ever saves whole rounds)")
    for index, record in enumerate(records):
        checker.record(index, record, space, batch)
    checker.particles(data["optimizer_state"], records)
    checker.counters(data["optimizer_state"], records)
    if reward_of is not None:
        checker.rewards(records, reward_of)
    if data["sha256"] != checkpoint_digest(data):
        raise checker.fail("sha256", "the content hash does not match the content (a value "
                           "was changed after the file was written)")
    return data


def check_resume_settings(path: str | os.PathLike, stored: Mapping[str, Any],
                          current: Mapping[str, Any], done: int) -> None:
    """Refuses to resume a checkpoint with other settings than this run (all but `trials`,
    which may be raised), or with more trials done than this run asks for.

    Raises:
        CheckpointError: naming the differing settings, on one line.
    """
    differences = [
        f"{key}: checkpoint has {stored.get(key)!r}, this run has {current.get(key)!r}"
        for key in sorted(set(stored) | set(current))
        if key != "trials" and stored.get(key) != current.get(key)
    ]
    if differences:
        raise CheckpointError(f"checkpoint {path} does not match this run; differing settings: "
                              + "; ".join(differences))
    if current["trials"] < done:
        raise CheckpointError(f"trials={current['trials']} is smaller than the {done} trials "
                              f"already in checkpoint {path}")
