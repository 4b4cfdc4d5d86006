"""Writing results: atomic files (text, JSON, npz, figures), JSON-clean values, and the output
folder of a run (checked before any work, locked against a second run).

Every file is written to a temporary name beside it (``.NAME.XXXXXXXX.tmp``) and renamed into
place, so an interrupted run never leaves a half-written result; a run stalled or killed inside
a write may leave the temporary file, which `remove_stale_temporaries` deletes on the next start.
"""

from __future__ import annotations

import contextlib
import csv
import io
import json
import math
import os
import re
import tempfile
from collections.abc import Iterable, Iterator, Mapping, Sequence
from pathlib import Path
from typing import IO, Any

import numpy as np


def _default_file_mode() -> int:
    umask = os.umask(0)
    os.umask(umask)
    return 0o666 & ~umask


_FILE_MODE = _default_file_mode()


@contextlib.contextmanager
def atomic_open(path: str | os.PathLike, mode: str = "w", **kwargs: Any) -> Iterator[IO]:
    """Opens a temporary file beside `path`; on a clean exit it replaces `path` atomically.

    Args:
        path: the destination file.  Its folder must exist (it is created if missing).
        mode: "w" (text) or "wb" (binary).
    """
    if mode not in ("w", "wb"):
        raise ValueError(f"atomic_open: mode must be 'w' or 'wb', got {mode!r}")
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp_name = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        os.chmod(tmp_name, _FILE_MODE)  # mkstemp makes 0600; results are meant to be shared
        with os.fdopen(fd, mode, **kwargs) as handle:
            yield handle
            handle.flush()
            os.fsync(handle.fileno())
        os.replace(tmp_name, path)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp_name)
        raise


# The temporary names of `atomic_open`: "." + the file's name + "." + mkstemp's 8 random
# characters + ".tmp".
_TEMPORARY_NAME = re.compile(r"^\.(?P<name>.+)\.[a-z0-9_]{8}\.tmp$")
LOCK_NAME = ".hopleg.lock"


class OutputFolderError(ValueError):
    """An output folder that cannot be used (not a folder, not writable, busy)."""


def remove_stale_temporaries(folder: str | os.PathLike) -> list[Path]:
    """Deletes the temporary files `atomic_open` left in `folder` when a run was killed or
    stalled inside a write.  Call it only while holding the folder's lock (`locked_folder`), so
    that no live writer owns them.  Returns the files removed."""
    removed = []
    folder = Path(folder)
    if not folder.is_dir():
        return removed
    for path in sorted(folder.glob(".*.tmp")):
        if _TEMPORARY_NAME.match(path.name) and path.is_file() and not path.is_symlink():
            with contextlib.suppress(FileNotFoundError):
                path.unlink()
                removed.append(path)
    return removed


def prepare_output_folder(folder: str | os.PathLike, *, files: Iterable[str] = (),
                          flag: str = "--out") -> Path:
    """Creates `folder` if needed and checks, before any work, that the run can write there.

    Args:
        folder: the output folder.
        files: names (relative to `folder`) of files the run will write: none may be a folder.
        flag: the command-line option named in the error.

    Returns:
        The folder.

    Raises:
        OutputFolderError: `folder` is a file (or under one), cannot be created or written, or
            one of `files` is a folder.
    """
    folder = Path(folder)
    if folder.exists() and not folder.is_dir():
        raise OutputFolderError(f"{flag} {folder}: exists and is not a folder")
    try:
        folder.mkdir(parents=True, exist_ok=True)
        fd, probe = tempfile.mkstemp(prefix=".write-test-", dir=folder)
        os.close(fd)
        os.unlink(probe)
    except OSError as error:
        raise OutputFolderError(
            f"{flag} {folder}: not a writable folder ({error.strerror or error})") from error
    for name in files:
        if (folder / name).is_dir():
            raise OutputFolderError(
                f"{flag} {folder}: {name} is a folder where the run writes a file; move it "
                "away or choose another folder")
    return folder


@contextlib.contextmanager
def locked_folder(folder: str | os.PathLike, *, flag: str = "--out") -> Iterator[Path]:
    """Holds an exclusive lock on an output folder (the file ``FOLDER/.hopleg.lock``, with the
    `filelock` library) for the duration of a run; removes stale temporaries once it holds it.

    Raises:
        OutputFolderError: another run holds the lock (the caller has done no work yet).
    """
    from filelock import FileLock, Timeout

    folder = Path(folder)
    lock = FileLock(folder / LOCK_NAME, timeout=0)
    try:
        lock.acquire()
    except Timeout as error:
        raise OutputFolderError(
            f"{flag} {folder}: another run is using this folder (it holds {LOCK_NAME}); wait "
            "for it to finish or choose another folder") from error
    except OSError as error:
        raise OutputFolderError(
            f"{flag} {folder}: cannot lock the folder ({error.strerror or error})") from error
    try:
        remove_stale_temporaries(folder)
        yield folder
    finally:
        lock.release()


def atomic_write_text(path: str | os.PathLike, text: str) -> None:
    """Writes `text` (UTF-8) to `path` atomically."""
    with atomic_open(path, "w", encoding="utf-8") as handle:
        handle.write(text)


def atomic_write_bytes(path: str | os.PathLike, data: bytes) -> None:
    """Writes `data` to `path` atomically."""
    with atomic_open(path, "wb") as handle:
        handle.write(data)


def atomic_write_json(path: str | os.PathLike, obj: Any) -> None:
    """Writes `obj` as indented, strict JSON to `path` atomically (`json_clean`: NaN and
    infinities become null, so browsers and jq read every result file)."""
    atomic_write_text(path, strict_json(obj, indent=2, sort_keys=True) + "\n")


def strict_json(obj: Any, **kwargs: Any) -> str:
    """`json.dumps` of `json_clean(obj)` with allow_nan=False: never a bare NaN or Infinity."""
    return json.dumps(json_clean(obj), allow_nan=False, **kwargs)


def canonical_json(obj: Any) -> str:
    """The canonical text content hashes are taken of: strict JSON (`strict_json`), sorted
    keys, compact, ASCII.  A value and its copy read back from a file (NaN as null) hash the
    same."""
    return strict_json(obj, sort_keys=True, separators=(",", ":"), ensure_ascii=True)


def _no_constant(name: str) -> Any:
    raise ValueError(f"{name} is not strict JSON (a missing number is written as null)")


def read_json(path: str | os.PathLike) -> Any:
    """The data of a strict JSON file (`atomic_write_json`'s); null stays None.

    Raises:
        ValueError: not valid strict JSON (a bare NaN or Infinity included), or not UTF-8.
        OSError: the file cannot be read.
    """
    return json.loads(Path(path).read_text(encoding="utf-8"), parse_constant=_no_constant)


def atomic_save_npz(path: str | os.PathLike, **arrays: Any) -> None:
    """Saves numpy arrays to an .npz file atomically (`numpy.savez_compressed`)."""

    with atomic_open(path, "wb") as handle:
        np.savez_compressed(handle, **arrays)


def atomic_savefig(fig: Any, path: str | os.PathLike, **kwargs: Any) -> None:
    """Saves a matplotlib figure atomically; the format is taken from the suffix of `path`."""
    path = Path(path)
    with atomic_open(path, "wb") as handle:
        fig.savefig(handle, format=path.suffix.lstrip("."), **kwargs)


def save_figure(fig: Any, folder: str | os.PathLike, stem: str, *, dpi: int = 150,
                formats: tuple[str, ...] = ("png", "svg")) -> list[Path]:
    """Saves `fig` as folder/stem.<format> for every format (PNG and SVG), atomically.

    Returns the paths written, in the order of `formats`.
    """
    paths = [Path(folder) / f"{stem}.{fmt}" for fmt in formats]
    for path in paths:
        atomic_savefig(fig, path, dpi=dpi)
    return paths


def yaml_float(value: float) -> str:
    """A YAML float literal that YAML 1.1 (PyYAML) and 1.2 (yaml-cpp, Drake) both read back
    exactly: repr() with a '.' guaranteed in the mantissa."""
    value = float(value)
    if math.isnan(value):
        return ".nan"
    if math.isinf(value):
        return ".inf" if value > 0 else "-.inf"
    text = repr(value)
    if "e" in text and "." not in text.split("e")[0]:
        mantissa, exponent = text.split("e")
        text = f"{mantissa}.0e{exponent}"
    return text


def json_clean(obj: Any) -> Any:
    """NaN -> None (strict JSON), numpy scalars -> Python, tuples -> lists."""
    if isinstance(obj, Mapping):
        return {str(k): json_clean(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [json_clean(v) for v in obj]
    if hasattr(obj, "item") and not isinstance(obj, str):
        obj = obj.item()
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    return obj


def csv_text(rows: Sequence[Mapping[str, Any]], columns: Sequence[str]) -> str:
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    writer.writerow(columns)
    for row in rows:
        cells = []
        for name in columns:
            value = row.get(name)
            if value is None:
                cells.append("")
            elif isinstance(value, bool):
                cells.append("true" if value else "false")
            elif isinstance(value, float):
                cells.append(repr(value))
            else:
                cells.append(str(value))
        writer.writerow(cells)
    return buffer.getvalue()


def write_table_csv(path: str | os.PathLike, rows: Sequence[Mapping[str, Any]],
                    columns: Sequence[str] | None = None) -> None:
    """Writes table rows as CSV, atomically (None as empty cells, floats at full precision)."""
    columns = list(columns) if columns is not None else list(rows[0]) if rows else []
    atomic_write_text(path, csv_text(rows, columns))


def format_table(rows: Sequence[Mapping[str, Any]], columns: Sequence[str]) -> str:
    """A plain-text table (heights as given; floats with 4 significant digits)."""
    def cell(value: Any) -> str:
        if value is None:
            return "-"
        if isinstance(value, float):
            return f"{value:.4g}"
        return str(value)

    body = [[cell(row.get(c)) for c in columns] for row in rows]
    widths = [max(len(c), *(len(b[i]) for b in body)) if body else len(c)
              for i, c in enumerate(columns)]
    lines = ["  ".join(c.ljust(w) for c, w in zip(columns, widths, strict=True))]
    lines += ["  ".join(v.ljust(w) for v, w in zip(b, widths, strict=True)) for b in body]
    return "\n".join(lines)
