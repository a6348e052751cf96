"""Open-loop cycle controllers: the paper's protocol as a command for the physics interface."""

from __future__ import annotations

from softventricle.models.awk3 import coefficients, sea_release
from softventricle.models.parameters import TCPAActuator, VentricleParams
from softventricle.models.physics import check_control_step


class PaperProtocol:
    """The protocol of §2 and Appendix E as a controller, clocked on the physics' time.

    SEA: advance at the preset duty for t_advance (1.5 s), hold to the end of systole, then
    retract home in the Eq. E7 release time P_sys,ES/S (the command computed from the
    pressure and motor position read at the end of systole). TCPA: the heating supply on
    (duty 1 at the preset current, or the current itself) during systole, off in diastole.

    Args:
        params: the ventricle.
        control_dt: the physics' control step (s); it must divide t_advance, t_sys and t_cycle.
        tcpa_action: ``"duty"`` or ``"current"``, as the physics was built.

    Raises:
        ValueError: if the protocol's switching times are not whole control steps.

    >>> from softventricle.models.parameters import get_preset
    >>> p = PaperProtocol(get_preset("tcpa"), 0.1)
    >>> state = {"P": 5.0, "V": 60.0, "motor_position": 0.0}
    >>> p({"t": 1.0, **state}), p({"t": 20.0, **state})
    (1.0, 0.0)
    """

    def __init__(self, params: VentricleParams, control_dt: float = 0.01, tcpa_action: str = "duty") -> None:
        c = coefficients(params)
        self.c = c
        self.control_dt = control_dt
        self.steps_per_cycle = check_control_step(c.t_cycle, control_dt)
        self.k_sys = check_control_step(c.t_sys, control_dt)
        self.tcpa = isinstance(params.actuator, TCPAActuator)
        self.k_adv = 0 if self.tcpa else check_control_step(c.t_adv, control_dt)
        self.on = (1.0 if tcpa_action == "duty" else params.actuator.I) if self.tcpa else float(c.duty)
        self._release = 0.0

    def __call__(self, readouts: dict[str, float]) -> float:
        """The action for the control step that starts now (read-outs of the physics)."""
        k = round(readouts["t"] / self.control_dt) % self.steps_per_cycle
        if self.tcpa:
            return self.on if k < self.k_sys else 0.0
        if k < self.k_adv:
            return self.on
        if k < self.k_sys:
            return 0.0
        if k == self.k_sys or self._release == 0.0:
            v = sea_release(readouts["P"], readouts["V"], readouts["motor_position"], self.c)[0]
            self._release = -min(1.0, v / float(self.c.v_free))
        return self._release
