"""Measured-data files: one CSV reader with a one-line error per problem, JSON documents, atomic writes.

Every CSV file goes through :func:`read_csv` (:func:`read_csv_table` returns its columns):
it names the file, the line (1-based, the header is line 1) and the column of the first
problem it meets, from the bytes up: bytes that are not UTF-8 text (a binary file, a
spreadsheet saved in another encoding), a NUL byte, a missing column, a row with the wrong
number of fields, a field that is not a finite number, too few or too many rows, and the
first row a whole-table check (:func:`increasing`, :func:`at_least`, :func:`within`)
rejects. JSON documents go through :func:`read_json` the same way. Writers go through
:func:`atomic_write`, so a failed command never leaves a partial file behind.
"""

from __future__ import annotations

import contextlib
import csv
import json
import os
import stat
import tempfile
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

Check = Callable[[dict[str, np.ndarray]], tuple[int, str] | None]
"""A whole-table check: returns (row index, message) of the first bad row, or None."""

MAX_ROWS = 100_000
"""Most data rows a CSV file may hold unless the reader is told otherwise (one 30 s cycle
sampled at 3.3 kHz): counted before any field is parsed, so a huge file is refused at once."""


@dataclass(frozen=True)
class CsvTable:
    """The numeric columns of a CSV file and the file's line number of every row.

    Attributes:
        path: the file.
        columns: ``{name: values}`` for the required and the present optional columns.
        lines: the line (1-based) each row came from.
    """

    path: Path
    columns: dict[str, np.ndarray]
    lines: np.ndarray

    def where(self, row: int) -> str:
        """``"FILE: line N"`` of a row index, the prefix of every message about that row."""
        return f"{self.path}: line {int(self.lines[row])}"


def _text(path: Path) -> str:
    """The file as text; a byte that is not UTF-8 or a NUL byte is refused naming its line."""
    try:
        raw = path.read_bytes()
    except OSError as exc:
        raise ValueError(f"{path}: cannot read: {exc.strerror or exc}") from None
    try:
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        line = raw[: exc.start].count(b"\n") + 1
        raise ValueError(f"{path}: line {line}: byte 0x{raw[exc.start]:02x} is not UTF-8 text: expected a CSV "
                         "text file (save it as UTF-8 CSV)") from None
    nul = text.find("\0")
    if nul >= 0:
        raise ValueError(f"{path}: line {text.count(chr(10), 0, nul) + 1}: NUL byte: expected a CSV text file")
    return text


def read_csv(
    path: str | Path,
    required: Sequence[str],
    optional: Sequence[str] = (),
    checks: Sequence[Check] = (),
    min_rows: int = 2,
    max_rows: int = MAX_ROWS,
) -> CsvTable:
    """The numeric columns of a CSV file with a header line, with the line of every row.

    Columns other than ``required`` and ``optional`` are ignored; blank lines and lines
    starting with ``#`` are skipped (line numbers still count them).

    Raises:
        ValueError: ``"FILE: line N: ..."`` for the first problem: a missing file, bytes
            that are not UTF-8 text, a missing column, a row with the wrong number of
            fields, a field that is not a finite number, fewer than ``min_rows`` or more
            than ``max_rows`` data rows, or the first row a ``check`` rejects.
    """
    path = Path(path)
    text = _text(path)
    lines = text.splitlines()
    body = [n for n, line in enumerate(lines, start=1) if line.strip() and not line.lstrip().startswith("#")]
    if not body:
        raise ValueError(f"{path}: empty file: expected a header line with {','.join(required)}")
    if len(body) - 1 > max_rows:
        raise ValueError(f"{path}: {len(body) - 1} data rows: at most {max_rows} (resample or cut the file)")
    rows = list(zip(body, csv.reader(lines[n - 1] for n in body), strict=True))
    header_line, header = rows[0]
    header = [h.strip() for h in header]
    missing = [c for c in required if c not in header]
    if missing:
        raise ValueError(f"{path}: line {header_line}: missing column(s) {', '.join(missing)}; "
                         f"the header must name {','.join(required)}" + (f" (optional: {','.join(optional)})"
                                                                       if optional else ""))
    wanted = [c for c in (*required, *optional) if c in header]
    index = {c: header.index(c) for c in wanted}
    data = rows[1:]
    if len(data) < min_rows:
        raise ValueError(f"{path}: {len(data)} data row(s): need at least {min_rows}")
    line_numbers = np.array([n for n, _ in data])
    cols = {c: np.empty(len(data)) for c in wanted}
    for k, (n, fields) in enumerate(data):
        if len(fields) != len(header):
            raise ValueError(f"{path}: line {n}: {len(fields)} fields, the header has {len(header)}")
        for c, i in index.items():
            raw = fields[i].strip()
            try:
                value = float(raw)
            except ValueError:
                raise ValueError(f"{path}: line {n}: column {c}: {raw!r} is not a number") from None
            if not np.isfinite(value):
                raise ValueError(f"{path}: line {n}: column {c}: {raw} is not a finite number")
            cols[c][k] = value
    table = CsvTable(path, cols, line_numbers)
    for check in checks:
        bad = check(cols)
        if bad is not None:
            row, message = bad
            raise ValueError(f"{table.where(row)}: {message}")
    return table


def read_csv_table(
    path: str | Path,
    required: Sequence[str],
    optional: Sequence[str] = (),
    checks: Sequence[Check] = (),
    min_rows: int = 2,
    max_rows: int = MAX_ROWS,
) -> dict[str, np.ndarray]:
    """The columns of :func:`read_csv` (same arguments, same errors)."""
    return read_csv(path, required, optional, checks, min_rows, max_rows).columns


def increasing(name: str, unit: str) -> Check:
    """A check that column ``name`` (if present) strictly increases down the file."""

    def check(cols: dict[str, np.ndarray]) -> tuple[int, str] | None:
        if name not in cols:
            return None
        x = cols[name]
        bad = np.flatnonzero(np.diff(x) <= 0)
        if bad.size:
            k = int(bad[0]) + 1
            return k, (f"{name} = {x[k]:g} {unit} is not after the previous row's {x[k - 1]:g} {unit}: "
                       f"{name} must increase")
        return None

    return check


def at_least(name: str, floor: float | Callable[[np.ndarray], float], unit: str, why: str) -> Check:
    """A check that column ``name`` (if present) is ≥ ``floor``; ``why`` says why it must be.

    ``floor`` may be a function of the column (e.g. a noise floor relative to its range).
    """

    def check(cols: dict[str, np.ndarray]) -> tuple[int, str] | None:
        if name not in cols:
            return None
        x = cols[name]
        lo = float(floor(x)) if callable(floor) else float(floor)
        bad = np.flatnonzero(x < lo)
        if bad.size:
            k = int(bad[0])
            return k, f"column {name}: {x[k]:g} {unit} is below {lo:.4g} {unit} ({why})"
        return None

    return check


def non_negative(name: str, unit: str, why: str) -> Check:
    """A check that column ``name`` (if present) is ≥ 0; ``why`` says why it must be."""
    return at_least(name, 0.0, unit, why)


def within(name: str, lo: float, hi: float, unit: str, why: str) -> Check:
    """A check that column ``name`` (if present) lies in [lo, hi]; ``why`` says why it must."""

    def check(cols: dict[str, np.ndarray]) -> tuple[int, str] | None:
        if name not in cols:
            return None
        x = cols[name]
        bad = np.flatnonzero((x < lo) | (x > hi))
        if bad.size:
            k = int(bad[0])
            return k, f"column {name}: {x[k]:g} {unit} is out of range: must be in [{lo:g}, {hi:g}] {unit} ({why})"
        return None

    return check


def read_json(path: str | Path, what: str, keys: Sequence[str] = ()) -> dict[str, Any]:
    """A JSON object from ``path`` that has ``keys``; ``what`` names the document in messages.

    Raises:
        ValueError: ``"FILE: ..."`` for a file that cannot be read, is not UTF-8 text, is not
            JSON (with the line and column), is not an object, or lacks one of ``keys``.
    """
    path = Path(path)
    text = _text(path)
    try:
        doc = json.loads(text)
    except json.JSONDecodeError as exc:
        raise ValueError(f"{path}: line {exc.lineno}: column {exc.colno}: not JSON ({exc.msg}): expected "
                         f"{what}") from None
    if not isinstance(doc, dict):
        raise ValueError(f"{path}: not {what} (a JSON {type(doc).__name__}, expected an object)")
    missing = [k for k in keys if k not in doc]
    if missing:
        raise ValueError(f"{path}: not {what}: no key {', '.join(repr(k) for k in missing)}")
    return doc


def _writable(directory: Path, name: str, path: Path) -> None:
    """Refuse a directory in which no file can be created (read-only, no permission)."""
    try:
        fd, probe = tempfile.mkstemp(prefix=".softventricle-write-check-", dir=directory)
    except OSError as exc:
        raise ValueError(f"{name}={str(path)!r}: directory {str(directory)!r} is not writable "
                         f"({exc.strerror or exc})") from None
    os.close(fd)
    os.unlink(probe)


class MissingDirectoryError(ValueError):
    """An output's directory does not exist and may not be created (``mkdir`` false).

    ``base`` names the output and the directory; the message adds how a caller of the library
    allows the directory to be made (``mkdir=True``), and the CLI words it with its option.
    """

    def __init__(self, base: str) -> None:
        super().__init__(f"{base} (create it or pass mkdir=True)")
        self.base = base


def check_output_path(path: str | Path, suffixes: Sequence[str] | None, mkdir: bool = False,
                      name: str = "out") -> Path:
    """Check an output path before anything is computed; nothing is created.

    With ``suffixes`` the path is a file: its suffix must be one of them (any case), it must
    not be a directory nor an existing read-only file (no write permission for anyone: a
    file someone protected, which a rename would silently replace, even as root), and its
    directory must exist and be writable. Without, the path is an
    output directory that must exist and be writable. With ``mkdir`` a missing directory is
    allowed if its nearest existing ancestor is a writable directory (the caller creates it
    just before writing).

    Raises:
        MissingDirectoryError: a missing directory without ``mkdir``.
        ValueError: ``"NAME='PATH': ..."`` for the first problem.
    """
    path = Path(path)
    if suffixes is not None:
        if path.suffix.lower() not in suffixes:
            raise ValueError(f"{name}={str(path)!r} has an unsupported suffix: use {', '.join(suffixes)}")
        if path.is_dir():
            raise ValueError(f"{name}={str(path)!r} is a directory: give a file name ending in {suffixes[0]}")
        if path.exists() and (not os.access(path, os.W_OK) or not path.stat().st_mode & 0o222):
            raise ValueError(f"{name}={str(path)!r} is a read-only file: make it writable or choose another name")
        directory = path.parent
    else:
        directory = path
    if directory.is_dir():
        _writable(directory, name, path)
        return path
    if directory.exists():
        raise ValueError(f"{name}={str(path)!r}: {str(directory)!r} is not a directory")
    if not mkdir:
        raise MissingDirectoryError(f"{name}={str(path)!r}: directory {str(directory)!r} does not exist")
    ancestor = directory.parent
    while not ancestor.exists() and ancestor != ancestor.parent:
        ancestor = ancestor.parent
    if not ancestor.is_dir():
        raise ValueError(f"{name}={str(path)!r}: {str(ancestor)!r} is not a directory")
    _writable(ancestor, name, path)
    return path


@contextlib.contextmanager
def atomic_write(path: str | Path, mkdir: bool = False) -> Iterator[Path]:
    """Yield a temporary path beside ``path``; on success it replaces ``path`` in one step.

    The temporary file keeps the target's suffix (matplotlib picks the format from it). On
    an exception the temporary file is removed and ``path`` is left as it was. The directory
    must exist unless ``mkdir``. A file that replaces another keeps that file's permissions;
    a new one gets those a plain ``open`` would give it (0666 less the umask), not the
    temporary file's private 0600.
    """
    path = Path(path)
    if mkdir:
        path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=f".tmp{path.suffix}", dir=path.parent)
    os.close(fd)
    try:
        yield Path(tmp)
        try:
            mode = stat.S_IMODE(path.stat().st_mode)
        except FileNotFoundError:
            mode = 0o666 & ~_umask()
        os.chmod(tmp, mode)
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise


def _umask() -> int:
    """The process's umask (read by setting and restoring it)."""
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def write_text_atomic(path: str | Path, text: str, mkdir: bool = False) -> Path:
    """Write ``text`` to ``path`` atomically (see :func:`atomic_write`)."""
    with atomic_write(path, mkdir) as tmp:
        tmp.write_text(text, encoding="utf-8")
    return Path(path)


def write_csv_columns(path: str | Path, columns: dict[str, np.ndarray], fmt: str = "%.10g") -> Path:
    """Write equal-length numeric columns as a CSV with a header line, atomically."""
    names = list(columns)
    table = np.column_stack([np.asarray(columns[n], dtype=float) for n in names])
    with atomic_write(path) as tmp:
        np.savetxt(tmp, table, delimiter=",", header=",".join(names), comments="", fmt=fmt)
    return Path(path)
