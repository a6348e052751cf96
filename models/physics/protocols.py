"""The paper's protocol and clocked open-loop schedules, as commands for the physics interface.

They are inputs of the model (the rigid-body cycle runs under the paper's protocol by default,
the renderer draws it, the target library is made with schedules), so they live here, below
the environments and the controllers; :mod:`softventricle.controllers.open_loop` offers them
as the open-loop controllers they also are.
"""

from __future__ import annotations

import numpy as np

from softventricle.models.physics.awk3 import coefficients, sea_release, stack_coefficients
from softventricle.models.physics.interface import check_control_step
from softventricle.models.physics.parameters import TCPAActuator, VentricleParams


class Schedule:
    """A clocked open-loop schedule: the paper's protocol with its levels and times as knobs.

    TCPA: the heating ``level`` (duty, or current in A with ``tcpa_action="current"``) from
    the start of each cycle for ``t_on`` seconds, off after. SEA: advance at duty ``level``
    for ``t_on`` seconds, hold until ``t_hold`` s, then retract home at ``release`` (a motor
    command in [−1, 0); None: Eq. E7's release, as :class:`PaperProtocol`).

    Args:
        params: the ventricle (its t_cycle is the schedule's period).
        control_dt: the physics' control step (s); the times are rounded to it.
        level, t_on, t_hold, release: as above.
        tcpa_action: ``"duty"`` or ``"current"``.

    Raises:
        ValueError: naming the knob, for levels or times out of range.
    """

    def __init__(
        self,
        params: VentricleParams,
        control_dt: float,
        level: float,
        t_on: float,
        t_hold: float | None = None,
        release: float | None = None,
        tcpa_action: str = "duty",
    ) -> None:
        c = coefficients(params)
        self.c, self.control_dt = c, control_dt
        self.steps_per_cycle = check_control_step(c.t_cycle, control_dt)
        self.tcpa = isinstance(params.actuator, TCPAActuator)
        hi = (1.0 if tcpa_action == "duty" else 1e3) if self.tcpa else 1.0
        if not (0.0 <= level <= hi):
            raise ValueError(f"level={level} is out of range: must be in [0, {hi:g}]")
        if not (0.0 < t_on < c.t_cycle):
            raise ValueError(f"t_on={t_on} is out of range: must be in (0, t_cycle = {c.t_cycle}) s")
        t_hold = t_on if t_hold is None else t_hold
        if not (t_on <= t_hold < c.t_cycle):
            raise ValueError(f"t_hold={t_hold} is out of range: must be in [t_on = {t_on}, t_cycle = {c.t_cycle}) s")
        if release is not None and not (-1.0 <= release < 0.0):
            raise ValueError(f"release={release} is out of range: must be in [-1, 0)")
        self.level, self.release = float(level), release
        self.k_on = max(1, round(t_on / control_dt))
        self.k_sys = max(self.k_on, round(t_hold / control_dt))
        self._release = 0.0

    def __call__(self, readouts: dict[str, float]) -> float:
        """The action for the control step that starts now (read-outs of the physics)."""
        k = round(readouts["t"] / self.control_dt) % self.steps_per_cycle
        if k < self.k_on:
            return self.level
        if self.tcpa:
            return 0.0
        if k < self.k_sys:
            return 0.0
        if self.release is not None:
            return self.release
        if k == self.k_sys or self._release == 0.0:
            v = sea_release(readouts["P"], readouts["V"], readouts["motor_position"], self.c)[0]
            self._release = -min(1.0, max(v / float(self.c.v_free), 1e-3))
        return self._release


class PaperProtocol(Schedule):
    """The protocol of §2 and Appendix E as a controller, clocked on the physics' time.

    SEA: advance at the preset duty for t_advance (1.5 s), hold to the end of systole, then
    retract home in the Eq. E7 release time P_sys,ES/S (the command computed from the
    pressure and motor position read at the end of systole). TCPA: the heating supply on
    (duty 1 at the preset current, or the current itself) during systole, off in diastole.
    It is the :class:`Schedule` at the paper's values.

    Args:
        params: the ventricle.
        control_dt: the physics' control step (s); it must divide t_advance, t_sys and t_cycle.
        tcpa_action: ``"duty"`` or ``"current"``, as the physics was built.

    Raises:
        ValueError: if the protocol's switching times are not whole control steps.

    >>> from softventricle.models.physics.parameters import get_preset
    >>> p = PaperProtocol(get_preset("tcpa"), 0.1)
    >>> state = {"P": 5.0, "V": 60.0, "motor_position": 0.0}
    >>> p({"t": 1.0, **state}), p({"t": 20.0, **state})
    (1.0, 0.0)
    """

    def __init__(self, params: VentricleParams, control_dt: float = 0.01, tcpa_action: str = "duty") -> None:
        c = coefficients(params)
        check_control_step(c.t_sys, control_dt)
        if isinstance(params.actuator, TCPAActuator):
            level = 1.0 if tcpa_action == "duty" else params.actuator.I
            super().__init__(params, control_dt, level, c.t_sys, tcpa_action=tcpa_action)
        else:
            check_control_step(c.t_adv, control_dt)
            super().__init__(params, control_dt, float(c.duty), c.t_adv, c.t_sys)


class BatchSchedule:
    """N :class:`Schedule` s at once, for the batched physics (arrays in, arrays out).

    Ventricle i follows ``Schedule(params[i], control_dt, level[i], t_on[i], t_hold[i])``
    (release by Eq. E7) step for step, bit for bit; every schedule is validated by
    :class:`Schedule`.

    Args:
        params: one parameter set per ventricle (one kind, one cycle period).
        control_dt: the physics' control step (s).
        level, t_on, t_hold: arrays (or scalars) of the knobs, as :class:`Schedule`.
        tcpa_action: ``"duty"`` or ``"current"``.

    Raises:
        ValueError: naming the knob and the ventricle, as :class:`Schedule`.
    """

    def __init__(self, params: list[VentricleParams], control_dt: float, level, t_on, t_hold=None,
                 tcpa_action: str = "duty") -> None:
        n = len(params)
        level = np.broadcast_to(np.asarray(level, dtype=float), (n,))
        t_on = np.broadcast_to(np.asarray(t_on, dtype=float), (n,))
        t_hold = t_on if t_hold is None else np.broadcast_to(np.asarray(t_hold, dtype=float), (n,))
        each = []
        for i, p in enumerate(params):
            try:
                each.append(Schedule(p, control_dt, float(level[i]), float(t_on[i]), float(t_hold[i]),
                                     tcpa_action=tcpa_action))
            except ValueError as exc:
                raise ValueError(f"schedule {i}: {exc}") from None
        self.control_dt, self.steps_per_cycle, self.tcpa = control_dt, each[0].steps_per_cycle, each[0].tcpa
        self.level = np.array([s.level for s in each])
        self.k_on = np.array([s.k_on for s in each])
        self.k_sys = np.array([s.k_sys for s in each])
        self.c = None if self.tcpa else stack_coefficients(params)
        self._release = np.zeros(n)

    def __call__(self, readouts: dict[str, np.ndarray]) -> np.ndarray:
        """The actions for the control step that starts now (batched read-outs)."""
        k = np.mod(np.round(readouts["t"] / self.control_dt).astype(int), self.steps_per_cycle)
        if self.tcpa:
            return np.where(k < self.k_on, self.level, 0.0)
        v = sea_release(readouts["P"], readouts["V"], readouts["motor_position"], self.c)[0]
        fresh = -np.minimum(1.0, np.maximum(v / self.c.v_free, 1e-3))
        renew = (k >= self.k_sys) & ((k == self.k_sys) | (self._release == 0.0))
        self._release = np.where(renew, fresh, self._release)
        return np.where(k < self.k_on, self.level, np.where(k < self.k_sys, 0.0, self._release))
