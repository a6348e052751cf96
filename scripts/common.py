"""What every ``ventricle`` subcommand shares: one option name per concept, checked before computing.

* the model: ``--preset NAME`` (required wherever a preset applies) and ``--set NAME=VALUE``
  (each name once);
* the rigid-body coupling: ``--coupling two-way|one-way`` (``simulate``/``sweep`` with
  ``--backend rigid``, ``compare``, ``render``);
* output: ``--json`` (one JSON document on stdout), ``--plot FILE.png`` (or .svg, .pdf),
  ``--mkdir`` (create a missing output directory; without it a missing one is an error),
  ``--quiet`` (no progress bar);
* sweeps: ``--param NAME --values V1,V2,...`` (no empty items; every value is applied and
  checked before the first simulation; a parameter that ``--set`` also sets is an error).

Every check raises ``ValueError`` (:class:`UsageError` for usage), which the ``ventricle``
entry point prints as one line with exit code 2; output paths are checked before anything
is computed and files are written atomically. The directories ``--mkdir`` creates and the
files a command adds to an output directory are recorded on its arguments
(:func:`make_parent`); :func:`undo_outputs` removes them again when the command fails or is
interrupted, so a failed command leaves nothing behind.
"""

from __future__ import annotations

import argparse
import contextlib
import math
import os
from pathlib import Path
from typing import Any

from softventricle.models.datafiles import MissingDirectoryError, check_output_path
from softventricle.models.physics.metrics import METRIC_UNITS
from softventricle.models.physics.parameters import (
    PARAMETERS,
    VentricleParams,
    get_preset,
    parameter_set_by,
    with_overrides,
)

COUPLINGS: tuple[str, ...] = ("two-way", "one-way")
"""Rigid-body couplings (the same as :data:`softventricle.models.physics.rigid.MODES`, without importing MuJoCo)."""

PLOT_SUFFIXES: tuple[str, ...] = (".png", ".svg", ".pdf")
"""File types ``--plot`` writes (matplotlib picks the format from the suffix)."""

TABLE_KEYS: tuple[str, ...] = ("EDV", "ESV", "SV", "EF", "EDP", "ESP", "P_max", "stroke_work", "dPdt_max",
                               "dPdt_min", "t_IVC", "t_ejection", "t_IVR", "t_filling", "closure_error")
"""The metrics every text table prints, in this order (units in :data:`METRIC_UNITS`)."""


class UsageError(ValueError):
    """Bad command-line usage (reported like a ValueError: one line, exit code 2)."""


# --------------------------------------------------------------------------- options


def add_model_options(p: argparse.ArgumentParser, preset_required: bool = True) -> None:
    """``--preset`` and ``--set`` (dest ``set``, a list)."""
    p.add_argument("--preset", required=preset_required, default=None, help="sea or tcpa")
    names = ", ".join([*PARAMETERS, "R2_scale", "PWM", "EDV"])
    p.add_argument("--set", action="append", default=[], metavar="NAME=VALUE",
                   help=f"override a parameter, each name once (SI mechanics, mmHg/mL/s hydraulics); names: {names}")


def add_coupling_option(p: argparse.ArgumentParser) -> None:
    """``--coupling`` (default None: two-way where it applies; see :func:`resolve_backend`)."""
    p.add_argument("--coupling", default=None, choices=COUPLINGS,
                   help="rigid-body coupling: fluid load on the plate (two-way, default) or not (one-way)")


def add_output_options(p: argparse.ArgumentParser, json: bool = True, plot: bool = True, quiet: bool = False,
                       mkdir: bool = True) -> None:
    """``--json``, ``--plot``, ``--mkdir`` and ``--quiet`` as a command needs them."""
    if json:
        p.add_argument("--json", action="store_true", help="print one JSON document on stdout")
    if plot:
        p.add_argument("--plot", metavar="FILE.png", help=f"write a plot ({', '.join(PLOT_SUFFIXES)})")
    if mkdir:
        p.add_argument("--mkdir", action="store_true", help="create the output directory if it does not exist")
    if quiet:
        p.add_argument("--quiet", action="store_true", help="no progress bar")


def add_sweep_options(p: argparse.ArgumentParser, required: bool = True) -> None:
    """``--param`` and ``--values``."""
    p.add_argument("--param", required=required, help="parameter to vary (e.g. x_ED, R2_scale, phi_M, F_ext, PWM, I)")
    p.add_argument("--values", required=required, help="comma-separated values of --param, e.g. 1,2,4")


# --------------------------------------------------------------------------- checks


def parse_assignments(items: list[str], option: str = "--set") -> dict[str, str]:
    """``["R2=3", "x_ED=0.02"]`` -> ``{"R2": "3", "x_ED": "0.02"}`` (``option`` names the flag in messages).

    Raises:
        UsageError: for an item that is not ``NAME=VALUE``, or a name given twice.
    """
    out: dict[str, str] = {}
    for item in items:
        name, sep, value = item.partition("=")
        if not sep or not name.strip() or not value.strip():
            raise UsageError(f"{option} {item!r} is malformed: expected NAME=VALUE, e.g. R2=3.0")
        name = name.strip()
        if name in out:
            raise UsageError(f"{option} {name} is given twice ({name}={out[name]}, {name}={value.strip()}): give "
                             "each name once")
        out[name] = value.strip()
    return out


def parse_values(text: str, option: str = "--values") -> list[str]:
    """``"1, 2,4"`` -> ``["1", "2", "4"]``: a comma-separated list with no empty item.

    Raises:
        ValueError: naming ``option`` for an empty list or an empty item (``1,,2``).
    """
    items = [v.strip() for v in str(text).split(",")]
    if not any(items):
        raise ValueError(f"{option} {text!r} is malformed: expected a comma-separated list, e.g. 1,2,4")
    if not all(items):
        raise ValueError(f"{option} {text!r} is malformed: item {items.index('') + 1} is empty (expected e.g. 1,2,4)")
    return items


def parse_range(name: str, text: str, centre: float) -> tuple[float, float]:
    """``"LO:HI"`` (absolute) or ``"P%"`` (± P per cent around ``centre``) as (lo, hi).

    Raises:
        ValueError: naming the parameter for a malformed or empty range.
    """
    t = text.strip()
    try:
        if t.endswith("%"):
            frac = float(t[:-1]) / 100.0
            lo, hi = sorted((centre * (1 - frac), centre * (1 + frac)))
        else:
            lo_s, sep, hi_s = t.partition(":")
            if not sep:
                raise ValueError
            lo, hi = float(lo_s), float(hi_s)
    except ValueError:
        raise ValueError(f"--uncertain {name}={text!r} is malformed: expected LO:HI or P% (e.g. R2=1.5:2.5, "
                         "k_c=10%)") from None
    if not (math.isfinite(lo) and math.isfinite(hi) and hi > lo):
        raise ValueError(f"--uncertain {name}={text!r} is out of range: need LO < HI")
    return lo, hi


def params_from_args(args: argparse.Namespace) -> VentricleParams:
    """The preset with the ``--set`` overrides applied (each checked; repeated names are an error).

    Aliases resolve first (``R2_scale`` sets R2, ``PWM`` duty, ``EDV`` the preload), so a
    parameter set twice under two names is refused too, and so is a ``--param`` that a
    ``--set`` also sets (the sweep would override it silently).
    """
    if getattr(args, "preset", None) is None:
        raise UsageError(f"{_prog(args)}: --preset is required here (sea or tcpa)")
    base = get_preset(args.preset)
    settings = parse_assignments(args.set or [])
    params = with_overrides(base, settings)
    param = getattr(args, "param", None)
    if param is not None:
        target = parameter_set_by(param, base.kind)
        clash = [n for n in settings if parameter_set_by(n, base.kind) == target]
        if clash:
            raise UsageError(f"{_prog(args)}: --param {param} and --set {clash[0]}={settings[clash[0]]} both set "
                             f"{target}: give it in one place")
    return params


def sweep_points(base: VentricleParams, param: str, text: str) -> list[tuple[str, VentricleParams]]:
    """``(value, parameters)`` for every value of ``--values``, all built (so checked) before any solve."""
    return [(v, with_overrides(base, {param: v})) for v in parse_values(text)]


@contextlib.contextmanager
def mkdir_worded():
    """A missing output directory refused with the CLI's way to allow it (``--mkdir``)."""
    try:
        yield
    except MissingDirectoryError as exc:
        raise ValueError(f"{exc.base} (create it or pass --mkdir)") from None


def check_output_option(path: str | Path, suffixes: tuple[str, ...] | None, mkdir: bool, option: str) -> Path:
    """:func:`~softventricle.models.datafiles.check_output_path` for a command-line ``option``."""
    with mkdir_worded():
        return check_output_path(path, suffixes, mkdir, option)


def check_plot(args: argparse.Namespace, attr: str = "plot") -> Path | None:
    """The checked ``--plot`` path (suffix, directory, writable), or None; nothing is created."""
    path = getattr(args, attr, None)
    if path is None:
        return None
    return check_output_option(path, PLOT_SUFFIXES, getattr(args, "mkdir", False), f"--{attr}")


def check_out_dir(args: argparse.Namespace, attr: str = "out") -> Path:
    """The checked output directory of ``--out`` (it must exist unless ``--mkdir``); nothing is created."""
    return check_output_option(getattr(args, attr), None, getattr(args, "mkdir", False), f"--{attr}")


def make_parent(path: Path | None, args: argparse.Namespace, is_dir: bool = False) -> None:
    """Create the checked output's directory when ``--mkdir`` asked for it (just before writing).

    What this creates is recorded on ``args`` for :func:`undo_outputs`; so is, for an output
    directory (``is_dir``), what it holds now, so that the files the command adds to it can be
    removed again.
    """
    if path is None:
        return
    directory = Path(path) if is_dir else Path(path).parent
    record = args.__dict__.setdefault("_outputs", {"dirs": [], "contents": []})
    if is_dir:
        record["contents"].append((directory, set(os.listdir(directory)) if directory.is_dir() else set()))
    if getattr(args, "mkdir", False):
        missing = [d for d in (directory, *directory.parents) if not d.exists()]  # deepest first
        directory.mkdir(parents=True, exist_ok=True)
        record["dirs"].extend(missing)


def undo_outputs(args: argparse.Namespace | None) -> None:
    """Remove what a failed or interrupted command wrote (see :func:`make_parent`).

    That is the files it added to its output directories and the directories it created
    (once empty). Files written elsewhere need nothing: every writer is atomic, so an interrupted one
    leaves the old file or none.
    """
    record = getattr(args, "_outputs", None) if args is not None else None
    if not record:
        return
    for directory, before in record["contents"]:
        with contextlib.suppress(OSError):
            for name in set(os.listdir(directory)) - before:
                entry = directory / name
                if entry.is_file() and not entry.is_symlink():
                    entry.unlink(missing_ok=True)
    for directory in record["dirs"]:
        with contextlib.suppress(OSError):
            directory.rmdir()  # only if empty
    record["dirs"].clear()
    record["contents"].clear()


def resolve_backend(args: argparse.Namespace) -> None:
    """Fill in ``--solver``/``--coupling`` defaults; an option the chosen backend ignores is an error."""
    backend = getattr(args, "backend", "rigid")
    if backend == "rigid":
        if getattr(args, "solver", None) is not None:
            raise UsageError(f"{_prog(args)}: --solver applies to --backend reduced only (the rigid-body model has "
                             "its own integrator)")
        args.coupling = args.coupling or "two-way"
    else:
        if getattr(args, "coupling", None) is not None:
            raise UsageError(f"{_prog(args)}: --coupling applies to --backend rigid only")
        args.solver = args.solver or "reference"


def not_with(args: argparse.Namespace, option: str, names: dict[str, Any]) -> None:
    """Refuse the options in ``names`` (attribute: value when not given) that ``option`` makes meaningless."""
    given = [f"--{k.replace('_', '-')}" for k, unset in names.items() if getattr(args, k, unset) != unset]
    if given:
        verb = "does" if len(given) == 1 else "do"
        raise UsageError(f"{_prog(args)}: {', '.join(given)} {verb} not apply with {option}")


def _prog(args: argparse.Namespace) -> str:
    return f"ventricle {getattr(args, 'command', None) or getattr(args, 'cmd', None) or ''}".rstrip()


# --------------------------------------------------------------------------- text


def number(v: str) -> Any:
    """A ``--values`` item as it reads: an int if written as one, else a float, else the text."""
    try:
        f = float(v)
    except ValueError:
        return v
    return int(f) if f.is_integer() and "." not in v and "e" not in v.lower() else f


def metrics_table(rows: list[tuple[str, dict[str, float]]], keys: tuple[str, ...] = TABLE_KEYS) -> str:
    """A fixed-width table: one row per (label, metrics), a header of names and one of units."""
    width = max([14, *(len(label) + 2 for label, _ in rows)])
    head = f"{'':>{width}}" + "".join(f"{k:>14}" for k in keys)
    units = f"{'':>{width}}" + "".join(f"{METRIC_UNITS[k]:>14}" for k in keys)
    lines = [head, units]
    for label, m in rows:
        lines.append(f"{label:>{width}}" + "".join(f"{m[k]:>14.4g}" for k in keys))
    return "\n".join(lines)
