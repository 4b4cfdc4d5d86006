"""The one YAML loader of every file the project reads (``--config``, ``--reflex-file``, the
shipped ``scenarios.yaml`` and ``robust/uncertainty.yaml``), and the one set of type rules.

`load_yaml` is PyYAML's SafeLoader with three bounds and one rule, each refused at once with a
`ConfigError` that names the source, the bound and the line:

- the text is at most `MAX_BYTES` long (checked before parsing, so a 37 MB file is refused in
  microseconds);
- collections nest at most `MAX_DEPTH` deep (checked while composing, so 100 000 nested ``[``
  are refused after reading `MAX_DEPTH` of them, before Python's recursion limit);
- the document, with every alias expanded, has at most `MAX_NODES` nodes: the expanded size of
  each node is summed from its children's as they are composed, so a "billion laughs" document
  (aliases of aliases) is refused at the first level that exceeds the bound, without expanding
  anything; an alias to its own ancestor (a recursive document) is refused too;
- a key written twice in one mapping is refused (YAML would silently keep the last one).

The type rules (`expect_number`, `expect_integer`, `expect_bool`) are those of the scenario's
fields: a number is an int, a float or numeric text (YAML 1.1 reads ``1e6`` as text); a bool is
not a number (``t2: true`` is refused) and a number is not a bool.
"""

from __future__ import annotations

import math
import os
from pathlib import Path
from typing import Any

import yaml

__all__ = [
    "MAX_BYTES",
    "MAX_DEPTH",
    "MAX_NODES",
    "ConfigError",
    "expect_bool",
    "expect_integer",
    "expect_number",
    "load_yaml",
    "read_yaml_text",
]

MAX_BYTES = 1_000_000  # the longest YAML text accepted [bytes]; the project's are < 20 kB
MAX_DEPTH = 64  # the deepest nesting of mappings and sequences; the project's are <= 4
MAX_NODES = 100_000  # nodes of the document with every alias expanded


class ConfigError(ValueError):
    """A configuration value is missing, unknown, of the wrong type or out of range, or a YAML
    input is malformed or beyond the loader's bounds."""


def _where(node: yaml.Node | None) -> str:
    mark = getattr(node, "start_mark", None)
    return f" (line {mark.line + 1}, column {mark.column + 1})" if mark is not None else ""


# libyaml's parser (C) when PyYAML has it: the pure-Python scanner takes ~1 s to reach depth
# MAX_DEPTH in 100 000 nested "[" (it looks 1024 characters ahead for simple keys).
try:
    from yaml.cyaml import CParser as _Parser
except ImportError:  # PyYAML built without libyaml
    _Parser = None


class _PythonParser(yaml.reader.Reader, yaml.scanner.Scanner, yaml.parser.Parser):
    def __init__(self, stream: str) -> None:
        yaml.reader.Reader.__init__(self, stream)
        yaml.scanner.Scanner.__init__(self)
        yaml.parser.Parser.__init__(self)


class _BoundedLoader(yaml.composer.Composer, _Parser or _PythonParser,
                     yaml.constructor.SafeConstructor, yaml.resolver.Resolver):
    """PyYAML's Composer (Python, so that every node passes `compose_node`) over libyaml's
    events and the SafeConstructor, with the bounds and the unique keys of the module doc
    checked while composing."""

    def __init__(self, stream: str, source: str) -> None:
        (_Parser or _PythonParser).__init__(self, stream)
        yaml.composer.Composer.__init__(self)
        yaml.constructor.SafeConstructor.__init__(self)
        yaml.resolver.Resolver.__init__(self)
        self.source = source
        self._depth = 0
        self._sizes: dict[int, int] = {}  # id(node) -> size with every alias expanded
        self._path: list[str] = []  # the keys from the root to the node being composed

    def _refuse(self, message: str, node: Any = None) -> ConfigError:
        return ConfigError(f"{self.source}: {message}{_where(node)}")

    def compose_node(self, parent: Any, index: Any) -> Any:
        if self.check_event(yaml.AliasEvent):
            event = self.peek_event()
            node = super().compose_node(parent, index)
            if id(node) not in self._sizes:
                raise self._refuse(f"the alias *{event.anchor} refers to a collection that "
                                   "contains it (a recursive document): refused", event)
            return node
        self._depth += 1
        if self._depth > MAX_DEPTH:
            raise self._refuse(f"nested deeper than {MAX_DEPTH} levels (the loader's bound "
                               "MAX_DEPTH): refused", self.peek_event())
        # A mapping's value is composed with its key node as `index`: the dotted path.
        key = index.value if isinstance(index, yaml.ScalarNode) else None
        if key is not None:
            self._path.append(str(key))
        try:
            node = super().compose_node(parent, index)
            if isinstance(node, yaml.MappingNode):
                self._check_unique(node)
        finally:
            self._depth -= 1
            if key is not None:
                self._path.pop()
        if isinstance(node, yaml.MappingNode):
            size = 1 + sum(self._sizes[id(k)] + self._sizes[id(v)] for k, v in node.value)
        elif isinstance(node, yaml.SequenceNode):
            size = 1 + sum(self._sizes[id(item)] for item in node.value)
        else:
            size = 1
        if size > MAX_NODES:
            raise self._refuse(f"more than {MAX_NODES} nodes once its aliases are expanded "
                               "(the loader's bound MAX_NODES; a 'billion laughs' document?): "
                               "refused", node)
        self._sizes[id(node)] = size
        return node

    def _check_unique(self, node: yaml.MappingNode) -> None:
        """Refuses a scalar key written twice in one mapping, naming its dotted path."""
        seen: set[tuple[str, str]] = set()
        for key_node, _ in node.value:
            if not isinstance(key_node, yaml.ScalarNode) or key_node.tag.endswith(":merge"):
                continue  # `<<: *base` then a key of base: an override, not a duplicate
            key = (key_node.tag, key_node.value)
            if key in seen:
                name = ".".join([*self._path, str(key_node.value)])
                raise self._refuse(f"{name}: the key is given twice", key_node)
            seen.add(key)


def load_yaml(text: str, *, source: str) -> Any:
    """The data of a YAML text (SafeLoader types: dict, list, str, int, float, bool, None),
    within the bounds of the module doc.

    Args:
        text: the YAML text.
        source: what the text is, for the messages (``"config"``, ``"--reflex-file F"``).

    Raises:
        ConfigError: one line naming `source`, the bound or the YAML error, and the line.
    """
    if len(text) > MAX_BYTES:  # characters <= bytes: a text this long is too long anyway
        raise ConfigError(f"{source}: {len(text)} characters is more than the {MAX_BYTES} "
                          "bytes a YAML input may have (the loader's bound MAX_BYTES): refused")
    loader = _BoundedLoader(text, source)
    try:
        return loader.get_single_data()
    except yaml.YAMLError as err:
        mark = getattr(err, "problem_mark", None)
        line = f" (line {mark.line + 1}, column {mark.column + 1})" if mark else ""
        problem = getattr(err, "problem", None) or " ".join(str(err).split())
        if "nesting depth" in problem:  # libyaml's own bound (1000), met while it looks ahead
            raise ConfigError(f"{source}: nested deeper than {MAX_DEPTH} levels (the loader's "
                              f"bound MAX_DEPTH): refused{line}") from err
        raise ConfigError(f"{source}: not valid YAML{line}: {problem}") from err
    except RecursionError as err:  # a bound above should make this unreachable
        raise ConfigError(f"{source}: nested too deeply to be read: refused") from err
    finally:
        loader.dispose()


def read_yaml_text(path: str | os.PathLike, *, source: str) -> str:
    """The text of a YAML file, its size checked (`MAX_BYTES`) before it is read.

    Raises:
        ConfigError: the file cannot be read, is too large or is not UTF-8 text.
    """
    path = Path(path)
    try:
        size = path.stat().st_size
        if size > MAX_BYTES:
            raise ConfigError(f"{source}: {path} has {size} bytes, more than the {MAX_BYTES} a "
                              "YAML input may have (the loader's bound MAX_BYTES): refused")
        with path.open("rb") as handle:
            data = handle.read(MAX_BYTES + 1)
    except OSError as err:
        raise ConfigError(f"{source}: cannot read {path}: {err.strerror or err}") from err
    if len(data) > MAX_BYTES:  # a file that grew, or a device without a size
        raise ConfigError(f"{source}: {path} has more than the {MAX_BYTES} bytes a YAML input "
                          "may have (the loader's bound MAX_BYTES): refused")
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as err:
        raise ConfigError(f"{source}: {path} is not a UTF-8 text file ({err.reason})") from err


# --- the type rules -----------------------------------------------------------------------------


def expect_number(value: Any, where: str) -> float:
    """`value` as a float: an int, a float or numeric text (YAML 1.1 reads ``1e6`` as text).
    A bool is not a number.

    Raises:
        ConfigError: naming `where`.
    """
    if isinstance(value, str):
        try:
            return float(value)
        except ValueError:
            pass
    elif isinstance(value, int | float) and not isinstance(value, bool):
        return float(value)
    raise ConfigError(f"{where}: expected a number, got {value!r}")


def expect_finite(value: Any, where: str) -> float:
    """`expect_number`, and finite (not nan, not inf)."""
    number = expect_number(value, where)
    if not math.isfinite(number):
        raise ConfigError(f"{where}: expected a finite number, got {value!r}")
    return number


def expect_integer(value: Any, where: str) -> int:
    """`value` as an int (a bool is not one).

    Raises:
        ConfigError: naming `where`.
    """
    if isinstance(value, bool) or not isinstance(value, int):
        raise ConfigError(f"{where}: expected an integer, got {value!r}")
    return value


def expect_bool(value: Any, where: str) -> bool:
    """`value` as a bool (``true`` / ``false``; a number is not one).

    Raises:
        ConfigError: naming `where`.
    """
    if not isinstance(value, bool):
        raise ConfigError(f"{where}: expected true or false, got {value!r}")
    return value
