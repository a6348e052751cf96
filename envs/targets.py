"""Target pressure–volume loops: a closed curve (P, V) sampled over one cycle's phase.

A target is what a controller should make the pump trace. The library in
``envs/data/targets.json`` is generated from the model itself, on the nominal plant of each
preset, under open-loop schedules other than the paper's protocol (so every target is feasible
by construction); train and held-out sets are separate draws of one seeded generator
(``python -m softventricle.scripts.make_targets`` regenerates the file). Each library target
holds its loop on both backends, the same schedule on the same plant: the reduced model's
(``P``, ``V``) and the rigid-body model's (``backends["rigid"]``), because the rigid model's
mechanics move the loop (the push-back lowers the TCPA's EDV by about 6 %, most of the loop's
volume span); an environment scores against the loop of the backend it drives
(:meth:`TargetLoop.for_backend`).
Users bring their own loop as a CSV with the header ``phase,P,V`` (phase in [0, 1), P in
mmHg, V in mL), read by the project's one CSV reader
(:func:`~softventricle.models.datafiles.read_csv`) and validated row by row.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from softventricle.models.datafiles import read_csv, read_json

TARGET_SETS: tuple[str, ...] = ("train", "held_out")
"""The library's sets; controllers are trained on ``train`` and evaluated on ``held_out``."""

P_RANGE_MMHG: tuple[float, float] = (-50.0, 300.0)
"""Pressures a target may ask for (mmHg)."""

V_RANGE_ML: tuple[float, float] = (0.0, 1000.0)
"""Volumes a target may ask for (mL, exclusive bounds)."""

CLOSURE_TOLERANCE = 0.1
"""Largest gap between a loop's last and first sample, as a fraction of its P and V spans."""

LIBRARY_FILE = "targets.json"


@dataclass(frozen=True)
class TargetLoop:
    """A closed P–V curve over one cycle.

    Attributes:
        name: identifier (library name or file stem).
        phase: sample phases in [0, 1), strictly increasing (1).
        P: pressure at each phase (mmHg).
        V: volume at each phase (mL).
        t_cycle: the cycle period the phases refer to (s).
        meta: how it was made (preset, schedule knobs, plant parameters, backend), plain data.
        backends: the same target's loop on other backends, ``{backend: (P, V)}`` at the same
            phases (mmHg, mL); ``P`` and ``V`` are the reduced model's (or the user's).
    """

    name: str
    phase: np.ndarray
    P: np.ndarray
    V: np.ndarray
    t_cycle: float
    meta: dict[str, Any] = field(default_factory=dict)
    backends: dict[str, tuple[np.ndarray, np.ndarray]] = field(default_factory=dict)

    def for_backend(self, backend: str) -> TargetLoop:
        """The target as traced on ``backend``: its loop there if the library holds one, else itself.

        A user's loop (a CSV) is the same on every backend; a library target made on the reduced
        model carries the rigid model's loop under the same schedule and plant.
        """
        if backend not in self.backends:
            return self
        P, V = self.backends[backend]
        return TargetLoop(self.name, self.phase, P, V, self.t_cycle, {**self.meta, "backend": backend}, self.backends)

    def at(self, phase) -> tuple[np.ndarray, np.ndarray]:
        """(P, V) at ``phase`` (any real; periodic, linear between samples)."""
        ph = np.mod(np.asarray(phase, dtype=float), 1.0)
        xp = np.concatenate([self.phase, [self.phase[0] + 1.0]])
        return np.interp(ph, xp, np.append(self.P, self.P[0])), np.interp(ph, xp, np.append(self.V, self.V[0]))

    @property
    def SV(self) -> float:
        """Stroke volume max V − min V (mL)."""
        return float(self.V.max() - self.V.min())

    @property
    def P_max(self) -> float:
        """Peak pressure (mmHg)."""
        return float(self.P.max())

    @property
    def P_span(self) -> float:
        """Pressure range (mmHg), the scale of the tracking error (at least 1 mmHg)."""
        return max(float(np.ptp(self.P)), 1.0)

    @property
    def V_span(self) -> float:
        """Volume range (mL), the scale of the tracking error (at least 0.1 mL)."""
        return max(float(np.ptp(self.V)), 0.1)

    @property
    def V_mean(self) -> float:
        """Mean volume (mL)."""
        return float(np.mean(self.V))

    def to_dict(self) -> dict[str, Any]:
        """Plain data for JSON."""
        out = {"name": self.name, "t_cycle": self.t_cycle, "phase": self.phase.tolist(), "P": self.P.tolist(),
               "V": self.V.tolist(), "meta": self.meta}
        if self.backends:
            out["backends"] = {b: {"P": P.tolist(), "V": V.tolist()} for b, (P, V) in self.backends.items()}
        return out


def validate_loop(name: str, phase, P, V, t_cycle: float, rows: list[int] | None = None,
                  source: str | None = None) -> TargetLoop:
    """A :class:`TargetLoop` from arrays, checked: finite, in range, phases increasing, closed.

    ``rows`` maps samples to the line numbers of the file ``source`` for the messages.

    Raises:
        ValueError: one line naming the problem and the row (``"FILE: line N: ..."`` with a
            ``source``, else ``"target NAME row N: ..."``).
    """
    phase, P, V = (np.asarray(x, dtype=float) for x in (phase, P, V))
    rows = list(rows) if rows is not None else list(range(1, phase.size + 1))
    at = (lambda k: f"{source}: line {rows[k]}") if source else (lambda k: f"target {name!r} row {rows[k]}")
    if not (phase.size == P.size == V.size) or phase.size < 4:
        raise ValueError(f"{source or f'target {name!r}'}: need at least 4 samples of phase, P and V "
                         f"(got {phase.size})")
    for k in range(phase.size):
        for col, arr in (("phase", phase), ("P", P), ("V", V)):
            if not math.isfinite(arr[k]):
                raise ValueError(f"{at(k)}: {col}={arr[k]} is not finite")
        if not 0.0 <= phase[k] < 1.0:
            raise ValueError(f"{at(k)}: phase={phase[k]} is out of range: must be in [0, 1)")
        if not P_RANGE_MMHG[0] <= P[k] <= P_RANGE_MMHG[1]:
            raise ValueError(f"{at(k)}: P={P[k]} is out of range: must be in "
                             f"[{P_RANGE_MMHG[0]}, {P_RANGE_MMHG[1]}] mmHg")
        if not V_RANGE_ML[0] < V[k] < V_RANGE_ML[1]:
            raise ValueError(f"{at(k)}: V={V[k]} is out of range: must be in ({V_RANGE_ML[0]}, {V_RANGE_ML[1]}) mL")
        if k and phase[k] <= phase[k - 1]:
            raise ValueError(f"{at(k)}: phase={phase[k]} does not increase (previous {phase[k - 1]})")
    if not (math.isfinite(t_cycle) and t_cycle > 0):
        raise ValueError(f"t_cycle={t_cycle} is out of range: must be > 0 s")
    loop = TargetLoop(name, phase, P, V, float(t_cycle))
    gap = math.hypot((P[-1] - P[0]) / loop.P_span, (V[-1] - V[0]) / loop.V_span)
    if gap > CLOSURE_TOLERANCE:
        raise ValueError(f"{at(phase.size - 1)}: the loop is not closed: the last sample is "
                         f"{gap:.2f} spans from the first (at most {CLOSURE_TOLERANCE})")
    return loop


def read_target_csv(path: str | Path, t_cycle: float) -> TargetLoop:
    """Read a user's loop, CSV header ``phase,P,V`` (1, mmHg, mL), for a cycle of ``t_cycle`` s.

    Raises:
        ValueError: one line naming the file, the line and the problem (the CSV reader's, then
            :func:`validate_loop`'s).
    """
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"target={str(path)!r} is not a file")
    table = read_csv(path, ("phase", "P", "V"), min_rows=4)
    c = table.columns
    return validate_loop(path.stem, c["phase"], c["P"], c["V"], t_cycle, table.lines.tolist(), source=str(path))


def loop_from_dict(d: dict[str, Any]) -> TargetLoop:
    """A :class:`TargetLoop` from the plain data of :meth:`TargetLoop.to_dict` (the library's entries)."""
    backends = {b: (np.array(x["P"]), np.array(x["V"])) for b, x in d.get("backends", {}).items()}
    return TargetLoop(d["name"], np.array(d["phase"]), np.array(d["P"]), np.array(d["V"]), float(d["t_cycle"]),
                      d.get("meta", {}), backends)


def load_library(path: str | Path | None = None) -> dict[str, dict[str, list[TargetLoop]]]:
    """The target library: ``{preset: {"train": [...], "held_out": [...]}}``.

    Raises:
        ValueError: naming the file, for one that is not a target library (not JSON, a missing
            key, a loop that is not valid).
    """
    if path is None:
        doc = json.loads(resources.files("softventricle.envs").joinpath("data", LIBRARY_FILE).read_text())
    else:
        doc = read_json(path, "a target library", ("presets",))
    where = LIBRARY_FILE if path is None else str(path)
    out: dict[str, dict[str, list[TargetLoop]]] = {}
    try:
        for preset, sets in doc["presets"].items():
            out[preset] = {}
            for name, loops in sets.items():
                out[preset][name] = [loop_from_dict(d) for d in loops]
    except (AttributeError, KeyError, TypeError, ValueError) as exc:
        what = f"no key {exc}" if isinstance(exc, KeyError) else str(exc)
        raise ValueError(f"{where}: not a target library: {what}") from None
    return out


def library_targets(preset: str, which: str = "train", path: str | Path | None = None) -> list[TargetLoop]:
    """The library's targets of one preset and set.

    Raises:
        ValueError: for an unknown preset or set.
    """
    if which not in TARGET_SETS:
        raise ValueError(f"target_set={which!r} is not valid; valid: {', '.join(TARGET_SETS)}")
    lib = load_library(path)
    if preset not in lib:
        raise ValueError(f"preset={preset!r} has no target library; valid: {', '.join(lib)}")
    return lib[preset][which]


def find_target(preset: str, name: str, path: str | Path | None = None) -> TargetLoop:
    """A library target by name (either set).

    Raises:
        ValueError: for an unknown name, listing the valid ones.
    """
    lib = load_library(path)
    every = [t for which in TARGET_SETS for t in lib.get(preset, {}).get(which, [])]
    for t in every:
        if t.name == name:
            return t
    raise ValueError(f"target={name!r} is not in the {preset} library; valid: {', '.join(t.name for t in every)}")
