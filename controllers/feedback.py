"""A cycle-to-cycle feedback controller: iterative learning on the schedule's level and duration.

Within a cycle it is an open-loop :class:`~softventricle.controllers.open_loop.Schedule`.
At each cycle's end it measures the cycle's stroke volume SV, peak pressure P_max and the
time of that peak t_peak from the physics' read-outs and corrects the schedule's two knobs
u = (level, t_on) — heating duty and heating time for a TCPA, advance duty and advance time
for an SEA (its hold after the advance kept) — towards the target's SV*, P_max*, t_peak*:

    e_j = ((SV_j − SV*)/SV*, (P_max,j − P_max*)/P_max*, (t_peak,j − t_peak*)/10 s)
    u_{j+1} = u_j − g·(JᵀJ + λI)⁻¹Jᵀ e_j      (a damped Gauss–Newton step, clipped)

SV and P_max alone do not pin the schedule: a short strong heating and a long weak one give
the same SV and P_max with loops far apart (TCPA held-out target 07 on its plant: duty 1 for
4 s and duty 0.61 for 11.2 s give SV within 3 % and P_max within 1 % of each other, loop
errors above 0.5 and below 0.02; ``test_sv_and_peak_pressure_alone_do_not_pin_the_schedule``),
so the time of the peak is measured as well and the step is a least-squares one.

J = ∂e/∂u is the nominal reduced-order model's sensitivity at the starting schedule (finite
differences, one batched simulation), held fixed: a constant learning matrix, as classic
iterative learning control uses. (Refining it by Broyden's rank-one update from the measured
changes was tried and is less robust: the peak time is sampled at the control step, and one
noisy secant corrupted J for the following cycles — on the TCPA library targets it diverged
on some.) The knobs are scaled (duty as is, time in units of 10 s) before the step, and each
step is limited to a trust region (0.2 in duty, 3 s in time).
"""

from __future__ import annotations

import numpy as np

from softventricle.envs.cycle_env import TIME_SCALE_S, target_peak_time
from softventricle.envs.schedules import PaperProtocol, Schedule
from softventricle.envs.targets import TargetLoop
from softventricle.models.physics.parameters import VentricleParams

STEP_LIMIT = np.array([0.2, 3.0 / TIME_SCALE_S])
"""Largest change per cycle of (duty, time / TIME_SCALE_S)."""


class CycleFeedback:
    """Iterative learning control of a Schedule's (level, t_on) from each cycle's SV and P_max.

    A controller for the physics interface (called with the read-outs before each control
    step, returns the native action), like :class:`~softventricle.controllers.open_loop.Schedule`.

    Args:
        params: the nominal plant (its model gives the initial sensitivity J).
        control_dt: the physics' control step (s).
        target: the loop whose SV and P_max the controller drives to.
        start: initial knobs ``{"level", "t_on"[, "t_hold"]}``; None: the paper's protocol.
        gain: the fraction g of the Gauss–Newton step taken each cycle (0, 1].
        damping: λ, the Tikhonov damping of the step.
        tcpa_action: ``"duty"`` or ``"current"``.
        jacobian: J (3 × 2) if already known (:func:`fit_jacobians` finds many in one batch).

    Raises:
        ValueError: for a gain outside (0, 1] or a bad starting schedule.
    """

    def __init__(self, params: VentricleParams, control_dt: float, target: TargetLoop,
                 start: dict[str, float] | None = None, gain: float = 0.8, damping: float = 1e-3,
                 tcpa_action: str = "duty", jacobian: np.ndarray | None = None) -> None:
        if not 0.0 < gain <= 1.0:
            raise ValueError(f"gain={gain} is out of range: must be in (0, 1]")
        self.params, self.control_dt, self.target = params, float(control_dt), target
        self.gain, self.damping, self.tcpa_action = float(gain), float(damping), tcpa_action
        if start is None:
            p = PaperProtocol(params, control_dt, tcpa_action)
            start = {"level": p.level, "t_on": p.k_on * control_dt, "t_hold": p.k_sys * control_dt}
        self.t_extra = float(start.get("t_hold", start["t_on"])) - float(start["t_on"])  # SEA hold kept
        self.t_cycle = params.protocol.t_cycle
        self.level_max = 1.0 if (params.kind == "sea" or tcpa_action == "duty") else None
        self.u = np.array([float(start["level"]), float(start["t_on"]) / TIME_SCALE_S])
        self.goal = np.array([target.SV, target.P_max, target_peak_time(target)])
        self.J = jacobian if jacobian is not None else fit_jacobians([self])[0]
        self.history: list[dict[str, float]] = []
        self._schedule = self._make_schedule(self.u)
        self._reset_cycle()

    # ------------------------------------------------------------------ schedule

    def _bounds(self) -> tuple[np.ndarray, np.ndarray]:
        top = self.level_max if self.level_max is not None else 1e3
        t_max = self.t_cycle - self.t_extra - 2.0 * self.control_dt
        return np.array([0.05, 2.0 * self.control_dt / TIME_SCALE_S]), np.array([top, t_max / TIME_SCALE_S])

    def knobs(self, u: np.ndarray | None = None) -> dict[str, float]:
        """The Schedule knobs (level, t_on, t_hold in duty and s) of ``u`` (default: the current)."""
        u = self.u if u is None else u
        t_on = float(u[1]) * TIME_SCALE_S
        return {"level": float(u[0]), "t_on": t_on, "t_hold": t_on + self.t_extra}

    def _make_schedule(self, u: np.ndarray) -> Schedule:
        return Schedule(self.params, self.control_dt, tcpa_action=self.tcpa_action, **self.knobs(u))

    def probes(self) -> list[np.ndarray]:
        """The knob vectors u whose model responses give J: the start and a step in each knob."""
        h = np.array([0.02, 0.3 / TIME_SCALE_S])
        up = self._bounds()[1]
        return [self.u] + [self.u + np.eye(2)[j] * h[j] * (1 if self.u[j] + h[j] <= up[j] else -1) for j in range(2)]

    def _error(self, y: np.ndarray) -> np.ndarray:
        """Normalised errors of measured (SV, P_max, t_peak) (rows or one vector)."""
        return (y - self.goal) / np.array([self.goal[0], self.goal[1], TIME_SCALE_S])

    # ------------------------------------------------------------------ control

    def _reset_cycle(self) -> None:
        self._V_max, self._V_min, self._P_max, self._t_peak = -np.inf, np.inf, -np.inf, 0.0

    def _learn(self) -> None:
        """The end-of-cycle update from the measured SV and P_max."""
        y = np.array([self._V_max - self._V_min, self._P_max, self._t_peak])
        e = self._error(y)
        step = -self.gain * np.linalg.solve(self.J.T @ self.J + self.damping * np.eye(2), self.J.T @ e)
        step = np.clip(step, -STEP_LIMIT, STEP_LIMIT)
        lo, hi = self._bounds()
        self.history.append({"SV": float(y[0]), "P_max": float(y[1]), "t_peak": float(y[2]), **self.knobs()})
        self.u = np.clip(self.u + step, lo, hi)
        self._schedule = self._make_schedule(self.u)

    def __call__(self, readouts: dict[str, float]) -> float:
        """The action for the control step that starts now; learns at each cycle's start."""
        k = round(readouts["t"] / self.control_dt) % self._schedule.steps_per_cycle
        if k == 0 and readouts["t"] > 0.5 * self.control_dt:
            self._learn()
            self._reset_cycle()
        self._V_max = max(self._V_max, readouts["V"])
        self._V_min = min(self._V_min, readouts["V"])
        if readouts["P"] > self._P_max:
            self._P_max, self._t_peak = readouts["P"], k * self.control_dt
        return self._schedule(readouts)


def fit_jacobians(controllers: list[CycleFeedback], cycles: int = 3) -> list[np.ndarray]:
    """J = ∂e/∂u of each controller's nominal model at its starting knobs, in one batched run.

    Forward differences (0.02 in duty, 0.3 s in time) of the last of ``cycles`` periodic
    cycles of the reduced-order model.
    """
    from softventricle.controllers.optimise import simulate_schedules

    probes = [(c, u) for c in controllers for u in c.probes()]
    ks = [c.knobs(u) for c, u in probes]
    m = simulate_schedules([c.params for c, _ in probes], [c.target for c, _ in probes],
                           {k: np.array([d[k] for d in ks]) for k in ks[0]}, cycles=cycles,
                           control_dt=controllers[0].control_dt, tcpa_action=controllers[0].tcpa_action)
    y = np.stack([m["SV"], m["P_max"], m["t_peak"]], axis=1)
    out = []
    for i, c in enumerate(controllers):
        us = [u for _, u in probes[3 * i:3 * i + 3]]
        e = c._error(y[3 * i:3 * i + 3])
        out.append(np.stack([(e[j + 1] - e[0]) / (us[j + 1][j] - us[0][j]) for j in range(2)], axis=1))
    return out
