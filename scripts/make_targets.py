"""Regenerate the target-loop library ``envs/data/targets.json`` (seeded, deterministic).

``python -m softventricle.scripts.make_targets [--out FILE] [--seed S]``

Each target is the periodic P–V loop of the reduced-order model (through the physics
interface at a 0.1 s control step) at parameters drawn around the preset's (afterload R2 and
the preload) under an open-loop :class:`~softventricle.controllers.open_loop.Schedule` drawn
at random — feasible by construction, for the plant in its ``meta``. Train and held-out
targets are separate draws of one seeded generator.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
from pathlib import Path

import numpy as np

from softventricle.controllers.open_loop import Schedule
from softventricle.models.parameters import get_preset, with_overrides
from softventricle.models.physics import ReducedPhysics
from softventricle.models.rigid import run_cycle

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


def periodic_loop(preset: str, knobs: dict[str, float], plant: dict[str, float] | None = None,
                  cycles: int = 12) -> dict:
    """One target: the last of ``cycles`` cycles of the preset with ``plant``'s overrides under the schedule."""
    params = with_overrides(get_preset(preset), dict(plant or {}))
    sim = ReducedPhysics(params, control_dt=CONTROL_DT)
    schedule = Schedule(params, CONTROL_DT, **knobs)
    rows = None
    for _ in range(cycles):
        rows = run_cycle(sim, schedule, record=True)
    n = schedule.steps_per_cycle
    P = np.array([r["P"] for r in rows[:n]])
    V = np.array([r["V"] for r in rows[:n]])
    closure = float(max(abs(rows[n]["P"] - P[0]), abs(rows[n]["V"] - V[0])))
    return {"phase": (np.arange(n) / n).round(6).tolist(), "P": P.round(6).tolist(), "V": V.round(6).tolist(),
            "t_cycle": params.protocol.t_cycle, "closure": closure}


def build(seed: int = 0) -> dict:
    """The whole library as plain data."""
    rng = np.random.default_rng(seed)
    doc = {"generator": "python -m softventricle.scripts.make_targets", "seed": seed, "control_dt": CONTROL_DT,
           "presets": {}}
    for preset, ranges in SCHEDULE_RANGES.items():
        doc["presets"][preset] = {}
        for which, count in COUNTS.items():
            loops = []
            for i in range(count):
                knobs = {k: round(float(rng.uniform(lo, hi)), 2 if k == "level" else 1)
                         for k, (lo, hi) in ranges.items()}
                plant = {k: float(f"{rng.uniform(lo, hi):.4g}") for k, (lo, hi) in PARAM_RANGES[preset].items()}
                loop = periodic_loop(preset, knobs, plant)
                closure = loop.pop("closure")
                if closure > 1e-3:
                    raise RuntimeError(f"{preset} {which} {i}: not periodic after 12 cycles ({closure:.2g})")
                loops.append({"name": f"{preset}-{which.replace('_', '')}-{i:02d}", **loop,
                              "meta": {"preset": preset, "schedule": knobs, "params": plant}})
            doc["presets"][preset][which] = loops
    return doc


def main(argv: list[str] | None = None) -> int:
    """Write the library (atomically)."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=str(Path(__file__).resolve().parents[1] / "envs" / "data" / "targets.json"))
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)
    doc = build(args.seed)
    out = Path(args.out)
    fd, tmp = tempfile.mkstemp(prefix=f".{out.name}.", suffix=".part", dir=out.parent)
    with os.fdopen(fd, "w") as fh:
        json.dump(doc, fh, separators=(",", ":"))
    os.chmod(tmp, 0o644)
    os.replace(tmp, out)
    print(f"wrote {out}: " + ", ".join(f"{p} {len(s['train'])} train + {len(s['held_out'])} held-out"
                                      for p, s in doc["presets"].items()))
    return 0


if __name__ == "__main__":
    sys.exit(main())
