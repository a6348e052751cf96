"""Measured-data files: CSV tables read with a one-line error per problem, and atomic writes.

Every reader names the file, the line (1-based, the header is line 1) and the column of the
first problem it meets: a missing column, a field that is not a number, NaN or infinity, a
time that does not increase, a negative flow. Writers go through :func:`atomic_write`, so a
failed command never leaves a partial file behind.
"""

from __future__ import annotations

import contextlib
import csv
import os
import tempfile
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path

import numpy as np

Check = Callable[[dict[str, np.ndarray]], tuple[int, str] | None]
"""A whole-table check: returns (row index, message) of the first bad row, or None."""


def read_csv_table(
    path: str | Path,
    required: Sequence[str],
    optional: Sequence[str] = (),
    checks: Sequence[Check] = (),
    min_rows: int = 2,
) -> dict[str, np.ndarray]:
    """Numeric columns of a CSV file with a header line.

    Columns other than ``required`` and ``optional`` are ignored; blank lines and lines
    starting with ``#`` are skipped (line numbers still count them).

    Raises:
        ValueError: ``"FILE: line N: ..."`` for the first problem: a missing file or column,
            a row with the wrong number of fields, a field that is not a finite number,
            fewer than ``min_rows`` data rows, or the first row a ``check`` rejects.
    """
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8-sig")
    except OSError as exc:
        raise ValueError(f"{path}: cannot read: {exc.strerror or exc}") from None
    rows: list[tuple[int, list[str]]] = [
        (n, r) for n, r in enumerate(csv.reader(text.splitlines()), start=1) if r and not r[0].lstrip().startswith("#")
    ]
    if not rows:
        raise ValueError(f"{path}: empty file: expected a header line with {','.join(required)}")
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
    lines = np.array([n for n, _ in data])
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
    for check in checks:
        bad = check(cols)
        if bad is not None:
            row, message = bad
            raise ValueError(f"{path}: line {lines[row]}: {message}")
    return cols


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


def non_negative(name: str, unit: str, why: str) -> Check:
    """A check that column ``name`` (if present) is ≥ 0; ``why`` says why it must be."""

    def check(cols: dict[str, np.ndarray]) -> tuple[int, str] | None:
        if name not in cols:
            return None
        bad = np.flatnonzero(cols[name] < 0)
        if bad.size:
            k = int(bad[0])
            return k, f"column {name}: negative value {cols[name][k]:g} {unit} ({why})"
        return None

    return check


def _writable(directory: Path, name: str, path: Path) -> None:
    """Refuse a directory in which no file can be created (read-only, no permission)."""
    try:
        fd, probe = tempfile.mkstemp(prefix=".softventricle-write-check-", dir=directory)
    except OSError as exc:
        raise ValueError(f"{name}={str(path)!r}: directory {str(directory)!r} is not writable "
                         f"({exc.strerror or exc})") from None
    os.close(fd)
    os.unlink(probe)


def check_output_path(path: str | Path, suffixes: Sequence[str] | None, mkdir: bool = False,
                      name: str = "out") -> Path:
    """Check an output path before anything is computed; nothing is created.

    With ``suffixes`` the path is a file: its suffix must be one of them (any case), it must
    not be a directory, and its directory must exist and be writable. Without, the path is an
    output directory that must exist and be writable. With ``mkdir`` a missing directory is
    allowed if its nearest existing ancestor is a writable directory (the caller creates it
    just before writing).

    Raises:
        ValueError: ``"NAME='PATH': ..."`` for the first problem.
    """
    path = Path(path)
    if suffixes is not None:
        if path.suffix.lower() not in suffixes:
            raise ValueError(f"{name}={str(path)!r} has an unsupported suffix: use {', '.join(suffixes)}")
        if path.is_dir():
            raise ValueError(f"{name}={str(path)!r} is a directory: give a file name ending in {suffixes[0]}")
        directory = path.parent
    else:
        directory = path
    if directory.is_dir():
        _writable(directory, name, path)
        return path
    if directory.exists():
        raise ValueError(f"{name}={str(path)!r}: {str(directory)!r} is not a directory")
    if not mkdir:
        raise ValueError(f"{name}={str(path)!r}: directory {str(directory)!r} does not exist "
                         "(create it or pass --mkdir)")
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
    must exist unless ``mkdir``. The file gets the permissions a plain ``open`` would give it
    (0666 less the umask), not the temporary file's private 0600.
    """
    path = Path(path)
    if mkdir:
        path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=f".tmp{path.suffix}", dir=path.parent)
    os.close(fd)
    try:
        yield Path(tmp)
        os.chmod(tmp, 0o666 & ~_umask())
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
