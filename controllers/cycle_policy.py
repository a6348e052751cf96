"""A learnt cycle-to-cycle controller: a policy that sets the schedule's knobs once per cycle.

This one decides, at each cycle's start, the TCPA schedule's two knobs u = (level, t_on) —
the same knobs the feedback controller and the optimised schedules set — from what the last
cycle measured, as a correction of the nominal optimum u₀ (the ``optimised`` controller's
knobs). The task, its observation and its law are the cycle-level environment's
(:mod:`softventricle.envs.cycle_env`, ``SoftVentricle/TCPA-Cycle-v0``, and its batched
training twin :class:`~softventricle.envs.sb3.CycleVecEnv`). :class:`CyclePolicyController`
is the same policy as a per-step controller of either backend's step environment: it
measures the cycle from the read-outs, as the feedback controller does, and clocks a
Schedule at the knobs the policy chose.
"""

from __future__ import annotations

import numpy as np

from softventricle.envs.cycle_env import CycleMeter, cycle_errors, knobs_of, next_offset, observation, target_goal
from softventricle.envs.schedules import Schedule
from softventricle.envs.targets import TargetLoop
from softventricle.models.physics.parameters import VentricleParams


class CyclePolicyController:
    """A cycle-level policy as a per-step controller of the physics read-outs (either backend).

    Within a cycle a :class:`~softventricle.envs.schedules.Schedule` at the knobs the
    policy chose at the cycle's start; at each cycle's end it measures the cycle
    (:class:`CycleMeter`) and asks the policy for the next knobs.

    Args:
        model: the stable-baselines3 model (``predict``).
        params: the plant the schedule is clocked on.
        control_dt: the physics' control step (s).
        target: the target loop.
        u0: the nominal optimum ``{"level", "t_on"}``.
    """

    def __init__(self, model, params: VentricleParams, control_dt: float, target: TargetLoop,
                 u0: dict[str, float], incremental: bool = False) -> None:
        self.model, self.params, self.control_dt, self.incremental = model, params, control_dt, incremental
        self.offset = np.zeros((1, 2))
        self.u0 = np.array([u0["level"], u0["t_on"]], dtype=float)
        self.goal = target_goal(target)[None, :]
        self.steps_per_cycle = Schedule(params, control_dt, 0.5, 1.0).steps_per_cycle
        self.meter = CycleMeter(1, control_dt, self.steps_per_cycle)
        self.cycle = 0
        self.history: list[dict[str, float]] = []
        self._decide(np.zeros((1, 3)), first=True)

    def _decide(self, errors: np.ndarray, first: bool) -> None:
        obs = observation(errors, np.array([1.0 if first else 0.0]), self.offset, self.u0[None, :], self.goal,
                          np.array([self.cycle]))
        action, _ = self.model.predict(obs, deterministic=True)
        self.offset = next_offset(self.offset, np.asarray(action, dtype=np.float32).reshape(1, 2), self.incremental)
        u = knobs_of(self.u0, self.offset[0])
        self.history.append({"level": float(u[0]), "t_on": float(u[1])})
        self._schedule = Schedule(self.params, self.control_dt, level=float(u[0]), t_on=float(u[1]))
        self.meter.reset(1)

    def __call__(self, readouts: dict[str, float]) -> float:
        """The native action for the control step that starts now; decides at each cycle's start."""
        k = round(readouts["t"] / self.control_dt) % self.steps_per_cycle
        if k == 0 and readouts["t"] > 0.5 * self.control_dt:
            self.cycle += 1
            self._decide(cycle_errors(self.meter.measured(), self.goal), first=False)
        self.meter.add({key: np.array([readouts[key]]) for key in ("t", "P", "V")})
        return self._schedule(readouts)
