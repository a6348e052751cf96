"""The residual action: the agent's command as a correction of a baseline schedule, every control step.

With ``baseline="schedule"`` an environment's action a ∈ [−1, 1] no longer sets the actuator
command itself; it corrects the command b_k of a baseline
:class:`~softventricle.envs.schedules.Schedule` at this control step k — by default the
schedule the episode's target was generated with (``target.meta["schedule"]``; what the
``optimised`` controller finds on the library's targets), or one given with
``reset(options={"baseline": {"level": ..., "t_on": ..., "t_hold": ...}})``:

    b_k active (heating on; SEA advancing or releasing):  u = clip(b_k + s·a, lo, hi)
    b_k neutral (heater off; SEA hold):                    u = s·z(a),  z(a) = sign(a)·max(0, 2|a| − 1)

with s = ``residual_scale`` in units of the command's full range (TCPA duty 1, or I_max with
``tcpa_action="current"``; SEA command 1) and [lo, hi] the command's range (a TCPA heater
cannot cool: a negative command is off). The dead zone z keeps the neutral command for
|a| ≤ 0.5: the circuit switches on the exact neutral command (the heater off fills the
chamber; the SEA's hold keeps the circuit it is in), which a Gaussian policy's exploration
would otherwise break at every step; beyond it the agent can still heat in the off phase
(extend the heating) or release the SEA early (end systole). So a = 0 at every step is the
baseline schedule, bit for bit as a :class:`~softventricle.envs.schedules.Schedule` drives the
plain environment (the baseline command goes through the same float32 action), and the
agent acts at every step.

The observation gains :data:`RESIDUAL_OBS`: b_k, and the baseline's knobs (level, t_on and
t_hold as fractions of the cycle; a TCPA's t_hold is its t_on).

With ``residual_law="integral"`` the action moves a correction c instead of being one: each
control step c ← clip(c + a·Δt/(m·t_cycle), −1, 1), m = :data:`INTEGRAL_CYCLES` (a full action
held for m cycles moves c by 1), and the command is

    b_k active:   u = clip(b_k + s·c, lo, hi)
    b_k neutral:  u = b_k (the heater off fills, the SEA's hold holds)

with c = 0 at each episode's start and observed (:data:`INTEGRAL_OBS`). So a = 0 holds the
correction reached, and a policy that reads the last cycle's errors integrates them, cycle to
cycle, as iterative learning control does: the per-plant correction is a state the policy can
hold, not an output it must recompute from observations its own correction changes
(docs/controllers.md §4.2b measures why that matters). The baseline schedule is still a = 0
from the start of an episode.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from softventricle.envs.schedules import BatchSchedule

BASELINES: tuple[str | None, ...] = (None, "schedule")
"""Values of the environments' ``baseline`` argument: none (the action is the command) or a schedule."""

RESIDUAL_OBS: tuple[str, ...] = ("baseline", "baseline_level", "baseline_t_on", "baseline_t_hold")
"""Observations appended with a baseline: b_k (native command), the knobs (duty 1, t/t_cycle)."""

RESIDUAL_LAWS: tuple[str, ...] = ("direct", "integral")
"""Values of the environments' ``residual_law``: the action is the correction, or moves it (module docstring)."""

INTEGRAL_CYCLES = 5
"""Cycles a full action of the integral law takes to move the correction by 1 (a policy's small
bias then moves the correction little over an episode; a correction is held for many cycles)."""

INTEGRAL_OBS: tuple[str, ...] = ("correction", "SV_error_last_pct", "P_max_error_last_pct")
"""The observations appended with ``residual_law="integral"``: the correction c in [−1, 1], and
the last completed cycle's signed relative SV and P_max errors in percent (0 before the first
cycle ends): the errors an integrating policy reads, at order one (a correction's worth is a
few hundredths of relative error; the fractions of :data:`~softventricle.envs.task.FEEDBACK_OBS`
are at that scale, which a network's first layer learns to amplify only slowly)."""

DEFAULT_SCALE = 0.1
"""The default ``residual_scale``: a full action moves the command by a tenth of its range."""


def residual_obs(baseline: str | None, residual_law: str = "direct") -> tuple[str, ...]:
    """The observation names a baseline appends (none without one)."""
    if baseline is None:
        return ()
    return RESIDUAL_OBS + (INTEGRAL_OBS if residual_law == "integral" else ())


def check_residual(baseline: Any, residual_scale: Any, residual_law: Any = "direct") -> None:
    """Check the residual arguments (before anything is built).

    Raises:
        ValueError: naming the argument, for a baseline not in :data:`BASELINES`, a scale
            outside (0, 1] or a law not in :data:`RESIDUAL_LAWS`.
    """
    if not isinstance(residual_law, str) or residual_law not in RESIDUAL_LAWS:
        raise ValueError(f"residual_law={residual_law!r} is not valid; valid: {', '.join(RESIDUAL_LAWS)}")
    if baseline not in BASELINES:
        raise ValueError(f"baseline={baseline!r} is not valid; valid: None, 'schedule'")
    if isinstance(residual_scale, bool) or not isinstance(residual_scale, int | float) or not (
            math.isfinite(residual_scale) and 0.0 < residual_scale <= 1.0):
        raise ValueError(f"residual_scale={residual_scale!r} is out of range: must be a number in (0, 1] "
                         "(a fraction of the command's range)")


def baseline_knobs(target, given: dict[str, float] | None, kind: str) -> dict[str, float]:
    """The baseline schedule's knobs: ``given`` (reset's option) or the target's generating schedule.

    Raises:
        ValueError: for a target without a recorded schedule and none given, or knobs that
            are not numbers.
    """
    knobs = given if given is not None else target.meta.get("schedule")
    if not isinstance(knobs, dict) or "level" not in knobs or "t_on" not in knobs:
        raise ValueError(f"target {target.name!r} carries no schedule (meta['schedule']), which baseline='schedule' "
                         "follows; pass reset(options={'baseline': {'level': L, 't_on': T"
                         + (", 't_hold': H" if kind == "sea" else "") + "}})")
    out = {}
    for k in ("level", "t_on", "t_hold"):
        v = knobs.get(k, knobs["t_on"] if k == "t_hold" else None)
        if isinstance(v, bool) or not isinstance(v, int | float | np.integer | np.floating) or not math.isfinite(v):
            raise ValueError(f"baseline[{k!r}]={v!r} is not a number")
        out[k] = float(v)
    if kind == "tcpa":
        out["t_hold"] = out["t_on"]
    return out


class ResidualAction:
    """The baseline schedules of N ventricles and the residual law of the module docstring.

    Args:
        n: ventricles.
        kind: ``"tcpa"`` or ``"sea"``.
        control_dt: the control step (s).
        scale: ``residual_scale``.
        tcpa_action: ``"duty"`` or ``"current"``.
        I_max: the largest current (A) with ``"current"``.
        to_native: the environment's map from its actions to commands (``native_command``).
        to_action: its inverse (``env_action``), for the float32 rounding of the baseline.
        law: ``"direct"`` or ``"integral"`` (:data:`RESIDUAL_LAWS`).
    """

    def __init__(self, n: int, kind: str, control_dt: float, scale: float, tcpa_action: str, I_max: float,
                 to_native, to_action, law: str = "direct") -> None:
        self.law = law
        self.correction = np.zeros(n)  # c of the integral law
        self.n, self.kind, self.control_dt, self.scale = n, kind, float(control_dt), float(scale)
        self.tcpa_action, self.I_max = tcpa_action, float(I_max)
        self._to_native, self._to_action = to_native, to_action
        span = (1.0 if tcpa_action == "duty" else self.I_max) if kind == "tcpa" else 1.0
        self.step_size = self.scale * span
        self.lo, self.hi = (0.0, span) if kind == "tcpa" else (-1.0, 1.0)
        self.params: list[Any] = [None] * n
        self.knobs = np.zeros((n, 3))  # level, t_on, t_hold
        self.t_cycle = np.ones(n)
        self.schedule: BatchSchedule | None = None
        self.command = np.zeros(n)  # the baseline's command of the step under way (float32-rounded)

    def set(self, mask: np.ndarray, params: list, knobs: list[dict[str, float]]) -> None:
        """New baseline schedules for the ventricles in ``mask`` (their plants and knobs, in mask order).

        Raises:
            ValueError: naming the knob, for a schedule out of range on its plant.
        """
        self.correction[mask] = 0.0
        for j, i in enumerate(np.flatnonzero(mask)):
            self.params[i] = params[j]
            self.knobs[i] = (knobs[j]["level"], knobs[j]["t_on"], knobs[j]["t_hold"])
            self.t_cycle[i] = params[j].protocol.t_cycle
        old = self.schedule
        self.schedule = BatchSchedule(self.params, self.control_dt, level=self.knobs[:, 0], t_on=self.knobs[:, 1],
                                      t_hold=self.knobs[:, 2] if self.kind == "sea" else None,
                                      tcpa_action=self.tcpa_action)
        if old is not None:  # the other ventricles keep their release under way
            self.schedule._release = np.where(mask, self.schedule._release, old._release)

    def baseline(self, readouts: dict[str, np.ndarray]) -> np.ndarray:
        """The baseline's commands for the control step that starts now (read-outs of the N ventricles)."""
        b = np.asarray(self.schedule(readouts), dtype=float)
        self.command = np.asarray(self._to_native(self.kind, self.tcpa_action, self.I_max,
                                                  self._to_action(self.kind, self.tcpa_action, self.I_max, b)
                                                  .astype(float)), dtype=float)
        return self.command

    def native(self, actions: np.ndarray) -> np.ndarray:
        """The commands of actions in [−1, 1] on the baseline of :meth:`baseline` (the module's law)."""
        a = np.asarray(actions, dtype=float)
        b = self.command
        if self.law == "integral":
            rate = self.control_dt / (INTEGRAL_CYCLES * self.t_cycle)
            self.correction = np.clip(self.correction + a * rate, -1.0, 1.0)
            return np.where(b == 0.0, b, np.clip(b + self.step_size * self.correction, self.lo, self.hi))
        active = np.clip(b + self.step_size * a, self.lo, self.hi)
        z = np.sign(a) * np.maximum(0.0, 2.0 * np.abs(a) - 1.0)
        idle = np.clip(self.step_size * z, self.lo, self.hi)
        return np.where(b == 0.0, idle, active)

    def observe(self, last: np.ndarray) -> np.ndarray:
        """The :data:`RESIDUAL_OBS` columns (and, integral law, :data:`INTEGRAL_OBS`), shape (n, 4 or 7).

        ``last``: the task's last-cycle signed SV and P_max errors (columns 0 and 1; 1).
        """
        cols = [self.command, self.knobs[:, 0], self.knobs[:, 1] / self.t_cycle, self.knobs[:, 2] / self.t_cycle]
        if self.law == "integral":
            cols += [self.correction, 100.0 * last[:, 0], 100.0 * last[:, 1]]
        return np.column_stack(cols)

    def get_state(self) -> dict[str, Any]:
        """What affects the future: the schedules (plants, knobs), the SEA release under way, the commands."""
        return {"params": list(self.params), "knobs": self.knobs.copy(),
                "release": None if self.schedule is None else self.schedule._release.copy(),
                "command": self.command.copy(), "correction": self.correction.copy()}

    def set_state(self, state: dict[str, Any]) -> None:
        """Restore :meth:`get_state`."""
        if state["release"] is not None:
            knobs = [dict(zip(("level", "t_on", "t_hold"), k, strict=True)) for k in state["knobs"]]
            self.schedule = None
            self.set(np.ones(self.n, dtype=bool), list(state["params"]), knobs)
            self.schedule._release = state["release"].copy()
        self.command = state["command"].copy()
        self.correction = state.get("correction", np.zeros(self.n)).copy()
