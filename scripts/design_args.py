"""The ``design`` command's option text: axes from ``--axis``, library errors in option words, progress.

The library (models/design) names its parameters (``axis``, ``target_sv``, ``budget``,
``chunk_size``, ``n_workers``, ``scheduler``) and never an option; this module parses the
option text and words a library refusal with the option the user typed (issue 17: CLI
wording lives in scripts/).
"""

from __future__ import annotations

import math
import sys
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager

from softventricle.models.design.design import MAX_AXIS_VALUES, check_axis
from softventricle.models.physics.parameters import PARAMETERS
from softventricle.scripts.common import parse_values

OPTIONS: dict[str, str] = {
    "target_sv": "--target-sv",
    "target_pmax": "--target-pmax",
    "budget": "--budget",
    "chunk_size": "--chunk-size",
    "n_workers": "--workers",
    "scheduler": "--scheduler",
    "axis": "--axis",
}
"""Library parameter -> the ``design`` option that sets it."""


def _steps(lo: float, hi: float, step: float) -> list[float]:
    n = int(round((hi - lo) / step))
    return [round(lo + k * step, 12) for k in range(n + 1)]


def parse_axis(text: str) -> tuple[str, list]:
    """``NAME=v1,v2,...`` or ``NAME=LO:HI:STEP`` (an ``--axis``) as (name, values).

    Raises:
        ValueError: ``--axis ...`` for a malformed axis.
    """
    name, sep, spec = text.partition("=")
    name, spec = name.strip(), spec.strip()
    if not sep or not name or not spec:
        raise ValueError(f"--axis {text!r} is malformed: expected NAME=v1,v2 or NAME=LO:HI:STEP")
    if name not in PARAMETERS:
        raise ValueError(f"--axis {name!r} is not a parameter name; valid: {', '.join(PARAMETERS)}")
    kind = PARAMETERS[name].kind_of_value
    if kind is str:
        values = parse_values(spec, f"--axis {name}")
    elif ":" in spec:
        try:
            lo, hi, step = (float(v) for v in spec.split(":"))
        except ValueError:
            raise ValueError(f"--axis {text!r} is malformed: LO:HI:STEP must be three numbers") from None
        if not (all(math.isfinite(v) for v in (lo, hi, step)) and step > 0 and hi >= lo):
            raise ValueError(f"--axis {text!r} is out of range: need finite numbers, STEP > 0 and HI ≥ LO")
        if (hi - lo) / step > MAX_AXIS_VALUES:
            raise ValueError(f"--axis {text!r} is out of range: {(hi - lo) / step + 1:.3g} values, at most "
                             f"{MAX_AXIS_VALUES} per axis")
        values = _steps(lo, hi, step)
    else:
        items = parse_values(spec, f"--axis {name}")
        try:
            values = [float(v) for v in items]
        except ValueError:
            raise ValueError(f"--axis {text!r} is malformed: values must be numbers") from None
    if kind is int:
        if not all(float(v).is_integer() for v in values):
            raise ValueError(f"--axis {text!r} is malformed: {name} takes whole numbers")
        values = [int(v) for v in values]
    try:
        check_axis(name, values)
    except ValueError as exc:
        raise ValueError(f"--axis {text!r}: {exc}") from None
    return name, values


def as_option(exc: ValueError) -> ValueError:
    """The library's refusal worded with the option: ``target_sv=-1 ...`` -> ``--target-sv=-1 ...``."""
    text = str(exc)
    for param, option in OPTIONS.items():
        for sep in ("=", " "):
            if text.startswith(param + sep):
                return ValueError(option + sep + text[len(param) + 1:])
    return exc


@contextmanager
def options_worded() -> Iterator[None]:
    """Re-raise a library ``ValueError`` that names a parameter with the option's name instead."""
    try:
        yield
    except ValueError as exc:
        raise as_option(exc) from None


LOG_EVERY_S = 30.0
"""Seconds between progress lines when stderr is not a terminal."""


class Progress:
    """Progress of a search on stderr: a tqdm bar on a terminal, else a line every :data:`LOG_EVERY_S`.

    Call it as ``progress(done, total)`` (designs); :meth:`close` ends the bar. Nothing is
    printed when ``enabled`` is False (``--quiet``).
    """

    def __init__(self, desc: str, enabled: bool = True, tty: bool | None = None,
                 clock: Callable[[], float] = time.monotonic) -> None:
        self.desc, self.enabled, self.clock = desc, enabled, clock
        self.tty = sys.stderr.isatty() if tty is None else tty
        self.bar = None
        self.t0 = self.last = clock()

    def __call__(self, done: int, total: int) -> None:
        """Report ``done`` of ``total`` designs."""
        if not self.enabled:
            return
        if self.tty:
            if self.bar is None:
                from tqdm import tqdm

                self.bar = tqdm(total=total, desc=self.desc, unit="design", unit_scale=True, leave=False)
            self.bar.total = total
            self.bar.update(done - self.bar.n)
            return
        now = self.clock()
        if now - self.last >= LOG_EVERY_S or done >= total:
            self.last = now
            rate = done / max(now - self.t0, 1e-9)
            eta = (total - done) / rate if rate > 0 else math.inf
            print(f"{self.desc}: {done:,} of {total:,} designs ({100.0 * done / max(total, 1):.0f} %), "
                  f"{rate:,.0f} designs/s, {now - self.t0:,.0f} s elapsed, about {eta:,.0f} s left",
                  file=sys.stderr, flush=True)

    def close(self) -> None:
        """End the bar (if any)."""
        if self.bar is not None:
            self.bar.close()
            self.bar = None
