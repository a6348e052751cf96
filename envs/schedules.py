"""Open-loop schedules for the environments: their knobs' ranges, and the schedules themselves.

A :class:`Schedule` is a clocked command (TCPA: heat at a level for a time; SEA: advance, hold,
release by Eq. E7), :class:`BatchSchedule` N of them for the batched physics, bit for bit, and
:class:`PaperProtocol` the schedule at the paper's values. They are model inputs (the rigid
cycle runs under the paper's protocol), so they are defined in
:mod:`softventricle.models.physics.protocols` and offered here, where the environments and the
target library build on them: a library target is the periodic loop of a drawn schedule
(:mod:`softventricle.envs.target_library`), the cycle-level environment's action moves a
schedule's knobs (:mod:`softventricle.envs.cycle_env`), and the step environments can act as a
residual on a target's schedule. :data:`KNOBS` are the knobs' ranges (those the optimiser
searches, :mod:`softventricle.controllers.optimise`).
"""

from __future__ import annotations

from dataclasses import dataclass

from softventricle.models.physics.protocols import BatchSchedule, PaperProtocol, Schedule

__all__ = ["KNOBS", "BatchSchedule", "Knob", "PaperProtocol", "Schedule"]


@dataclass(frozen=True)
class Knob:
    """One schedule knob: its range and the optimiser's grid steps of its stages (s or 1)."""

    name: str
    lo: float
    hi: float
    steps: tuple[float, ...]


KNOBS: dict[str, tuple[Knob, ...]] = {
    "tcpa": (Knob("level", 0.1, 1.0, (0.1, 0.02, 0.004, 0.001)), Knob("t_on", 0.5, 24.5, (1.5, 0.3, 0.1, 0.1))),
    "sea": (Knob("level", 0.3, 1.0, (0.1, 0.03, 0.01, 0.002)), Knob("t_on", 0.2, 3.0, (0.4, 0.2, 0.1, 0.1)),
            Knob("hold", 0.0, 8.0, (1.0, 0.3, 0.1, 0.1))),
}
"""The knobs per actuator (duty 1, s, s) and their ranges. SEA ``hold`` is t_hold − t_on."""
