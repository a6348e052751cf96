"""The target-loop library's generator: seeded, deterministic draws of feasible loops.

Each target is the periodic P–V loop of the reduced-order model (through the physics
interface at a 0.1 s control step) at parameters drawn around the preset's (afterload R2 and
the preload) under an open-loop :class:`~softventricle.envs.schedules.Schedule` drawn at
random — feasible by construction, for the plant in its ``meta``. Each also holds the
rigid-body model's loop under the same schedule on the same plant (``backends["rigid"]``,
two-way, 1 ms physics), so that each backend is scored against what it can trace. Train and
held-out targets are separate draws of one seeded generator. :func:`build` makes the whole
library (``envs/data/targets.json``; ``python -m softventricle.scripts.make_targets`` writes
it), :func:`training_targets` more training draws of the same generator.
"""

from __future__ import annotations

import numpy as np

from softventricle.envs.schedules import BatchSchedule, Schedule
from softventricle.envs.targets import TargetLoop
from softventricle.models.physics import BatchReducedPhysics
from softventricle.models.physics.parameters import get_preset, with_overrides

CONTROL_DT = 0.1
"""Control step of the recorded loops (s): 300 samples per 30 s cycle."""

COUNTS = {"train": 16, "held_out": 8}
"""Targets per preset and set."""

SCHEDULE_RANGES = {
    "tcpa": {"level": (0.6, 1.0), "t_on": (6.0, 12.0)},
    "sea": {"level": (0.7, 1.0), "t_on": (1.0, 1.5), "t_hold": (2.5, 4.0)},
}
"""Uniform ranges of the schedule knobs (duty 1; s) the targets are drawn from."""

PARAM_RANGES = {
    "tcpa": {"R2": (1.44, 2.25), "F_ext": (4.0, 6.0)},
    "sea": {"R2": (1.92, 3.0), "x_ED": (0.0135, 0.0165)},
}
"""Uniform ranges of the plant's parameters (mmHg·s/mL; N; m): R2 ×0.8–1.25 of Table 2's,
the preload (the TCPA's dead weight F_ext, the SEA's end-diastolic compression x_ED) ±20 % / ±10 %."""


def periodic_loops(preset: str, knobs: list[dict[str, float]], plants: list[dict[str, float]],
                   cycles: int = 12) -> list[dict]:
    """Targets, batched: the last of ``cycles`` cycles of each plant under its schedule.

    Plant i is the preset with ``plants[i]``'s overrides, its schedule ``knobs[i]``; each loop
    comes with the closure error of that cycle.
    """
    params = [with_overrides(get_preset(preset), dict(p or {})) for p in plants]
    sim = BatchReducedPhysics(params, control_dt=CONTROL_DT)
    names = sorted({k for d in knobs for k in d})
    schedule = BatchSchedule(params, CONTROL_DT, **{k: np.array([d[k] for d in knobs]) for k in names})
    n = schedule.steps_per_cycle
    P, V = np.empty((len(params), n)), np.empty((len(params), n))
    for _ in range(cycles):
        for k in range(n):
            r = sim.readouts()
            P[:, k], V[:, k] = r["P"], r["V"]
            sim.step(schedule(r))
    r = sim.readouts()
    closure = np.maximum(np.abs(r["P"] - P[:, 0]), np.abs(r["V"] - V[:, 0]))
    return [{"phase": (np.arange(n) / n).round(6).tolist(), "P": P[i].round(6).tolist(), "V": V[i].round(6).tolist(),
             "t_cycle": params[i].protocol.t_cycle, "closure": float(closure[i])} for i in range(len(params))]


def rigid_loops(preset: str, knobs: list[dict[str, float]], plants: list[dict[str, float]],
                cycles: int = 12) -> list[dict]:
    """The rigid-body model's loops under the same schedules on the same plants (:func:`periodic_loops`'s form).

    The two-way model (every mechanical effect) at 1 ms physics and the targets' control step,
    the last of ``cycles`` cycles from rest, each with the closure error of that cycle.
    """
    from softventricle.models.physics.rigid import RigidVentricle

    out = []
    for knob, plant in zip(knobs, plants, strict=True):
        params = with_overrides(get_preset(preset), dict(plant or {}))
        sim = RigidVentricle(params, control_dt=CONTROL_DT)
        schedule = Schedule(params, CONTROL_DT, **knob)
        n = schedule.steps_per_cycle
        P, V = np.empty(n), np.empty(n)
        for _ in range(cycles):
            for k in range(n):
                r = sim.readouts()
                P[k], V[k] = r["P"], r["V"]
                sim.step(schedule(r))
        r = sim.readouts()
        out.append({"P": P.round(6).tolist(), "V": V.round(6).tolist(),
                    "closure": max(abs(r["P"] - P[0]), abs(r["V"] - V[0]))})
    return out


def periodic_loop(preset: str, knobs: dict[str, float], plant: dict[str, float] | None = None,
                  cycles: int = 12) -> dict:
    """One target: the last of ``cycles`` cycles of the preset with ``plant``'s overrides under the schedule."""
    return periodic_loops(preset, [knobs], [plant or {}], cycles)[0]


CLOSURE_TOL = 1e-3
"""A target loop's largest closure error, |P_end − P_start| (mmHg) or |V_end − V_start| (mL)."""

SLOW_CYCLES = 48
"""Cycles from rest for a plant whose loop has not closed after the usual 12."""


def _closed(loops_of, preset: str, knobs: list[dict], plants: list[dict]) -> list[dict]:
    """``loops_of``'s loops (12 cycles), those not closed to :data:`CLOSURE_TOL` replaced by :data:`SLOW_CYCLES`'."""
    loops = loops_of(preset, knobs, plants)
    slow = [i for i, loop in enumerate(loops) if loop["closure"] > CLOSURE_TOL]
    if slow:
        again = loops_of(preset, [knobs[i] for i in slow], [plants[i] for i in slow], cycles=SLOW_CYCLES)
        for i, loop in zip(slow, again, strict=True):
            loops[i] = loop
    return loops


def draw_plants(preset: str, count: int, rng: np.random.Generator) -> tuple[list[dict], list[dict]]:
    """``count`` (schedule knobs, plant overrides) pairs drawn from ``rng``, in :func:`draw_set`'s order."""
    knobs, plants = [], []
    for _ in range(count):
        knobs.append({k: round(float(rng.uniform(lo, hi)), 2 if k == "level" else 1)
                      for k, (lo, hi) in SCHEDULE_RANGES[preset].items()})
        plants.append({k: float(f"{rng.uniform(lo, hi):.4g}") for k, (lo, hi) in PARAM_RANGES[preset].items()})
    return knobs, plants


def draw_set(preset: str, which: str, count: int, rng: np.random.Generator, rigid: bool = True) -> list[dict]:
    """``count`` targets of one preset drawn from ``rng`` (schedule knobs, then plant, per target).

    With ``rigid`` each also holds the rigid-body model's loop (:func:`rigid_loops`). Each
    loop is the last of 12 cycles; a plant whose loop has not closed to 1e-3 by then (a slow
    refill: about one draw in 300 of the SEA's ranges) is run again for :data:`SLOW_CYCLES`,
    so every loop is periodic and every other draw is as before.

    Raises:
        RuntimeError: if a loop is not periodic after :data:`SLOW_CYCLES` cycles.
    """
    knobs, plants = draw_plants(preset, count, rng)
    loops = []
    reduced = _closed(periodic_loops, preset, knobs, plants)
    rigid_of = _closed(rigid_loops, preset, knobs, plants) if rigid else [None] * count
    for i, (loop, rig) in enumerate(zip(reduced, rigid_of, strict=True)):
        for backend, each in (("reduced", loop), ("rigid", rig)):
            closure = each.pop("closure") if each is not None else 0.0
            if closure > CLOSURE_TOL:
                raise RuntimeError(f"{preset} {which} {i} ({backend}): not periodic after {SLOW_CYCLES} cycles "
                                   f"({closure:.2g})")
        entry = {"name": f"{preset}-{which.replace('_', '')}-{i:02d}", **loop,
                 "meta": {"preset": preset, "schedule": knobs[i], "params": plants[i]}}
        if rig is not None:
            entry["backends"] = {"rigid": rig}
        loops.append(entry)
    return loops


def build(seed: int = 0, counts: dict[str, int] | None = None, presets: tuple[str, ...] | None = None) -> dict:
    """The whole library as plain data (``counts`` targets per set; default :data:`COUNTS`)."""
    rng = np.random.default_rng(seed)
    doc = {"generator": "python -m softventricle.scripts.make_targets", "seed": seed, "control_dt": CONTROL_DT,
           "presets": {}}
    for preset in presets or tuple(SCHEDULE_RANGES):
        doc["presets"][preset] = {which: draw_set(preset, which, count, rng)
                                  for which, count in (counts or COUNTS).items()}
    return doc


def training_targets(preset: str, count: int, seed: int) -> list[TargetLoop]:
    """``count`` extra training targets from the library's own distribution, drawn with ``seed``.

    The library's 16 training loops are few for a policy to generalise from; these are more
    draws of the same generator (same knob and plant ranges) from another seed, disjoint from
    the held-out set with probability one. They hold the reduced model's loop only (training
    runs on the reduced backend; on the rigid one they are scored against that loop).
    """
    loops = draw_set(preset, "train", count, np.random.default_rng(seed), rigid=False)
    return [TargetLoop(f"{preset}-extra{seed}-{i:04d}", np.array(d["phase"]), np.array(d["P"]), np.array(d["V"]),
                       float(d["t_cycle"]), d["meta"]) for i, d in enumerate(loops)]
