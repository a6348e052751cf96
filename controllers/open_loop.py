"""Open-loop cycle controllers: the paper's protocol as a command for the step-wise model."""

from __future__ import annotations

from softventricle.models.awk3 import coefficients
from softventricle.models.parameters import TCPAActuator, VentricleParams


class PaperProtocol:
    """The protocol of §2 and Appendix E as a function of time.

    SEA: advance at the preset duty for t_advance (1.5 s), hold to the end of systole, then
    retract at the speed of the Eq. E7 release (a negative motor command). TCPA: the preset
    heating current during systole, none in diastole.

    >>> from softventricle.models.parameters import get_preset
    >>> PaperProtocol(get_preset("tcpa"))(1.0), PaperProtocol(get_preset("tcpa"))(20.0)
    (0.45, 0.0)
    """

    def __init__(self, params: VentricleParams) -> None:
        c = coefficients(params)
        self.t_cycle, self.t_sys, self.t_adv = c.t_cycle, c.t_sys, c.t_adv
        if isinstance(params.actuator, TCPAActuator):
            self.on, self.hold, self.release = params.actuator.I, params.actuator.I, 0.0
        else:
            self.on, self.hold, self.release = float(c.duty), 0.0, -float(c.v_rel) / float(c.v_free)

    def __call__(self, t: float) -> float:
        """The command at time t (s): motor command (SEA, −1..1) or current (TCPA, A)."""
        tau = t % self.t_cycle
        if tau < self.t_adv:
            return self.on
        if tau < self.t_sys:
            return self.hold
        return self.release
