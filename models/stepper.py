"""Step-wise AWK3: state in, action in, state out — for controllers and environments.

The whole-cycle solvers drive the actuator with the paper's open-loop protocol. Here the
action is the actuator's command at each step:

* SEA: a motor command ``u`` in [−1, 1]. ``u > 0`` advances at duty ``u`` along the
  force–velocity law of Appendix E (v = v_free·max(0, u − F_motor/F_stall)) until the end
  stop; ``u < 0`` retracts at speed |u|·v_free until the motor is home; 0 holds.
* TCPA: the heating current ``I`` (A) driving the thermal state θ: dθ/dt = ((I/I_ref)² − θ)/τ_h
  while I > 0, −θ/τ_c while I = 0 (design.md open point 6; the actuation follows θ as in
  ``drive="thermal"``).

The hydraulic phase (systole, Eqs. 6–7, or diastole, Eqs. 12–13) follows the cycle clock as
in the paper. Everything is plain floats: :class:`State` is plain data, and a step costs a
few microseconds per sub-step.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

from softventricle.models.awk3 import Coefficients, coefficients, hydraulic_rates_diastole, hydraulic_rates_systole
from softventricle.models.parameters import VentricleParams
from softventricle.models.solvers import fastest_rate


@dataclass(frozen=True)
class State:
    """Plain-data state: time t (s), pressure P (mmHg), volume V (mL), actuator state z.

    z is the SEA motor position x_act (m) or the TCPA thermal state θ (1).
    """

    t: float
    P: float
    V: float
    z: float


class AWK3Stepper:
    """Advance the AWK3 model by one control step under a commanded action.

    Args:
        params: the ventricle (any TCPA ``drive``: the stepper always uses the thermal state).
        physics_dt: largest integration sub-step (s); capped by the model's stiffness.

    Raises:
        ValueError: for a non-positive ``physics_dt``.
    """

    def __init__(self, params: VentricleParams, physics_dt: float = 0.01) -> None:
        if not physics_dt > 0:
            raise ValueError(f"physics_dt={physics_dt} is out of range: must be > 0 s")
        c = coefficients(params)
        if c.kind == "tcpa":
            c = replace(c, thermal=True)
        self.params = params
        self.c: Coefficients = c
        self.physics_dt = min(physics_dt, 1.0 / fastest_rate(c))
        self._I_ref = params.actuator.I_ref if c.kind == "tcpa" else 1.0

    def rest_state(self) -> State:
        """The chamber at rest at the start of a cycle: V_rest, diastolic pressure, actuator off."""
        c = self.c
        return State(t=0.0, P=c.P_ref * c.R3 / (c.R3 + c.R4), V=c.V_rest, z=0.0)

    # ------------------------------------------------------------------ dynamics

    def _drive(self, z: float, action: float) -> tuple[float, float, float]:
        """(x_drive, dx_drive/dt, dz/dt) for the actuator state z under the action."""
        c = self.c
        if c.kind == "sea":
            x = max(0.0, (c.k_s * z - c.F_ext) / (c.k_s + c.k_par))
            if action > 0.0 and z < c.x_stop:
                F = c.k_s * (z - x)
                dz = c.v_free * max(0.0, min(action, 1.0) - F / c.F_stall)
            elif action < 0.0 and z > 0.0:
                dz = max(action, -1.0) * c.v_free
            else:
                dz = 0.0
            dx = c.k_s / (c.k_s + c.k_par) * dz if c.k_s * z > c.F_ext else 0.0
            return x, dx, dz
        u = (action / self._I_ref) ** 2
        dz = (u - z) / c.tau_h if action > 0.0 else -z / c.tau_c
        span = c.theta_full - c.theta_on
        x = c.dx1 * max(0.0, z - c.theta_on) / span
        dx = c.dx1 * dz / span if z > c.theta_on else 0.0
        return x, dx, dz

    def _rates(self, t: float, P: float, V: float, z: float, action: float) -> tuple[float, float, float, float, float]:
        c = self.c
        x, dx, dz = self._drive(z, action)
        if t % c.t_cycle < c.t_sys:
            dP, dV, P_act, Q = hydraulic_rates_systole(P, V, x, c, maximum=max)
        else:
            dP, dV, P_act, Q = hydraulic_rates_diastole(P, V, x, dx, c, maximum=max)
        return dP, dV, dz, P_act, Q

    def step(self, state: State, action: float, dt: float) -> State:
        """Advance by ``dt`` seconds holding ``action`` (RK4 sub-steps ≤ physics_dt).

        The sub-steps end on the systole/diastole switch so none straddles it.

        Raises:
            ValueError: for a non-positive dt.
        """
        if not dt > 0:
            raise ValueError(f"dt={dt} is out of range: must be > 0 s")
        c = self.c
        t, P, V, z = state.t, state.P, state.V, state.z
        t_end = t + dt
        while t < t_end - 1e-12:
            cycle_start = t - (t % c.t_cycle)
            boundaries = (cycle_start + c.t_sys, cycle_start + c.t_cycle)
            nxt = min([b for b in boundaries if b > t + 1e-12] + [t_end])
            h = min(self.physics_dt, nxt - t)
            mid = t + 0.5 * h
            k1 = self._rates(t + 1e-12, P, V, z, action)
            k2 = self._rates(mid, P + 0.5 * h * k1[0], V + 0.5 * h * k1[1], z + 0.5 * h * k1[2], action)
            k3 = self._rates(mid, P + 0.5 * h * k2[0], V + 0.5 * h * k2[1], z + 0.5 * h * k2[2], action)
            k4 = self._rates(t + h - 1e-12, P + h * k3[0], V + h * k3[1], z + h * k3[2], action)
            P += h / 6.0 * (k1[0] + 2.0 * (k2[0] + k3[0]) + k4[0])
            V += h / 6.0 * (k1[1] + 2.0 * (k2[1] + k3[1]) + k4[1])
            z += h / 6.0 * (k1[2] + 2.0 * (k2[2] + k3[2]) + k4[2])
            if c.kind == "sea":
                z = min(max(z, 0.0), c.x_stop)
            t += h
        return State(t=t, P=P, V=V, z=z)

    def observe(self, state: State, action: float) -> dict[str, float]:
        """Derived quantities at a state: P_act (mmHg), Q (mL/s), x_drive (m), phase clock."""
        x, _, _ = self._drive(state.z, action)
        _, _, _, P_act, Q = self._rates(state.t, state.P, state.V, state.z, action)
        c = self.c
        return {"P_act": P_act, "Q": Q, "x_drive": x, "cycle_time": state.t % c.t_cycle,
                "systole": float(state.t % c.t_cycle < c.t_sys)}
