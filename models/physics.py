"""One physics interface for both backends, driven by actions, in the spirit of dm_control.

A *physics* holds the whole state of one ventricle and advances it by control steps under an
action; controllers, environments and tests drive it without knowing the backend:

* ``reset(seed=None)`` — back to the rest state (end-diastole, actuator off), exactly;
* ``step(action)`` — hold ``action`` for one control step of ``control_dt`` seconds, a whole
  number of physics steps of ``physics_dt`` (else a ``ValueError`` at construction);
* ``get_state()`` / ``set_state(state)`` — plain-data snapshots that include the held action,
  the circuit phase and everything else that affects the future;
* ``readouts()`` — named quantities (:data:`READOUTS`, units in :data:`READOUT_UNITS`).

:class:`ReducedPhysics` is the AWK3 model (:mod:`softventricle.models.awk3`); the MuJoCo
rigid-body model, :class:`softventricle.models.rigid.RigidPhysics`, implements the same
interface.

Actions (one float, native units; environments scale theirs from [−1, 1]):

* SEA — the motor's signed PWM command u ∈ [−1, 1]. u > 0 advances at duty u along
  Appendix E's force–velocity law, v = v_free·max(0, u − F_motor/F_stall), up to the end stop;
  u < 0 retracts at the speed |u|·v_free down to the motor's home (x_act = 0); u = 0 holds
  (the self-locking lead screw).
* TCPA — the heating supply's PWM duty d ∈ [0, 1] at the supply current I (the preset's I;
  mean Joule power d·I²·R per muscle) or, with ``tcpa_action="current"``, the current itself
  in [0, I_max] A. The thermal state θ follows dθ/dt = (u − θ)/τ_h while heating, with
  u = d·(I/I_ref)² (or (I/I_ref)²), and dθ/dt = −θ/τ_c with the supply off (fans on).

The switch between the systolic (Eq. 7) and diastolic (Eq. 13) circuits follows the actuator,
not a clock: systole begins when the actuator is driven (u > 0; heating on) and diastole when
it releases (u < 0; heating off). A zero SEA command holds the circuit it is in (hysteresis:
the hold at the end stop belongs to systole, the rest at home to diastole). At the switch to
diastole the SEA's Eq. E7 release bookkeeping is taken from the state
(:func:`softventricle.models.awk3.sea_release`). The paper's clocked protocol is one
controller among others (:class:`softventricle.controllers.open_loop.PaperProtocol`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Any

from softventricle.models import awk3
from softventricle.models.parameters import TCPAActuator, VentricleParams
from softventricle.models.solvers import fastest_rate

READOUT_UNITS: dict[str, str] = {
    "t": "s",
    "P": "mmHg",
    "V": "mL",
    "Q_in": "mL/s",
    "Q_out": "mL/s",
    "P_act": "mmHg",
    "P_recoil": "mmHg",
    "plate_position": "m",
    "plate_velocity": "m/s",
    "motor_position": "m",
    "thermal_state": "1",
    "systole": "1",
    "cycle_time": "s",
    "action": "native",
    "power": "W",
}
"""Every named read-out with its unit (``action`` is in the backend's native unit)."""

READOUTS: tuple[str, ...] = tuple(READOUT_UNITS)

P_LIMIT_MMHG = 1.0e4
"""Largest |pressure| (mmHg) a state may reach before a step is refused as unphysical."""

TCPA_ACTIONS = ("duty", "current")
"""Action conventions for TCPAs: PWM duty of the supply, or the current itself."""


def check_control_step(control_dt: float, physics_dt: float) -> int:
    """Physics steps per control step; a ``ValueError`` unless it is a whole number ≥ 1."""
    for name, value in (("control_dt", control_dt), ("physics_dt", physics_dt)):
        if not (isinstance(value, int | float) and math.isfinite(value) and value > 0):
            raise ValueError(f"{name}={value} is out of range: must be a finite number > 0 s")
    n = round(control_dt / physics_dt)
    if n < 1 or abs(n * physics_dt - control_dt) > 1e-9 * control_dt:
        raise ValueError(f"control_dt={control_dt} is not a whole number of physics steps of physics_dt={physics_dt} s")
    return int(n)


def check_action(action: Any, lo: float, hi: float, name: str = "action") -> float:
    """The action as a float; a ``ValueError`` if it is not finite or outside [lo, hi]."""
    try:
        a = float(action)
    except (TypeError, ValueError):
        raise ValueError(f"{name}={action!r} is not a number") from None
    if not math.isfinite(a):
        raise ValueError(f"{name}={a} is not finite: must be in [{lo}, {hi}]")
    if not lo <= a <= hi:
        raise ValueError(f"{name}={a} is out of range: must be in [{lo}, {hi}]")
    return a


@dataclass(frozen=True)
class ReducedState:
    """Everything that affects the future of a :class:`ReducedPhysics` (plain data).

    Attributes:
        t: time (s). P: pressure (mmHg). V: volume (mL). z: motor position (m, SEA) or thermal
        state θ (1, TCPA). systole: the circuit in use. action: the held action (native).
        x_offset, t_release, t_switch: the SEA's E7 release of this diastole (m, s, s).
        cycle_start: time the current cycle (systole) began (s).
    """

    t: float
    P: float
    V: float
    z: float
    systole: bool
    action: float
    x_offset: float = 0.0
    t_release: float = 1.0
    t_switch: float = 0.0
    cycle_start: float = 0.0


class ReducedPhysics:
    """The AWK3 reduced-order model behind the physics interface.

    Args:
        params: the ventricle; TCPAs are always driven through the thermal state.
        control_dt: control step (s), a whole number of physics steps.
        physics_dt: RK4 step (s); must resolve the model's fastest rate (rate·dt ≤ 1).
        tcpa_action: ``"duty"`` (PWM duty in [0, 1] at the preset current) or ``"current"``.
        I_max: largest current (A) accepted with ``tcpa_action="current"``.

    Raises:
        ValueError: naming the argument, for a bad step, action convention or stiffness.
    """

    backend = "reduced"

    def __init__(
        self,
        params: VentricleParams,
        control_dt: float = 0.1,
        physics_dt: float = 0.01,
        tcpa_action: str = "duty",
        I_max: float = 0.6,
    ) -> None:
        self.n_sub = check_control_step(control_dt, physics_dt)
        if tcpa_action not in TCPA_ACTIONS:
            raise ValueError(f"tcpa_action={tcpa_action!r} is not valid; valid: {', '.join(TCPA_ACTIONS)}")
        if not (math.isfinite(I_max) and I_max > 0):
            raise ValueError(f"I_max={I_max} is out of range: must be > 0 A")
        c = awk3.coefficients(params)
        if c.kind == "tcpa":
            c = replace(c, thermal=True)
        rate = fastest_rate(c)
        if rate * physics_dt > 1.0:
            raise ValueError(f"physics_dt={physics_dt} is out of range: must be ≤ {1.0 / rate:.3g} s for these "
                             f"parameters (fastest rate {rate:.3g} 1/s)")
        self.params, self.c = params, c
        self.control_dt, self.physics_dt = float(control_dt), float(physics_dt)
        self.kind = c.kind
        self.tcpa_action = tcpa_action
        if isinstance(params.actuator, TCPAActuator):
            a = params.actuator
            self.I_supply, self.I_ref, self.I_max = a.I, a.I_ref, float(I_max)
            self.action_range = (0.0, 1.0) if tcpa_action == "duty" else (0.0, float(I_max))
            self.R_heater = a.phi_M * a.R_heater
        else:
            self.action_range = (-1.0, 1.0)
        self.reset()

    # ------------------------------------------------------------------ state

    def reset(self, seed: int | None = None) -> None:
        """Back to the rest state: V_rest, the diastolic rest pressure, the actuator off.

        The model is deterministic; ``seed`` is accepted for the common interface.
        """
        c = self.c
        z = 0.0
        if self.kind == "tcpa":  # the periodic end-diastolic thermal state of the paper's protocol
            z = float(c.theta_on * c.u_on)
        self._s = ReducedState(t=0.0, P=float(awk3.rest_pressure(c)), V=float(c.V_rest), z=z, systole=False,
                               action=0.0)

    def get_state(self) -> ReducedState:
        """A snapshot that :meth:`set_state` restores exactly."""
        return self._s

    def set_state(self, state: ReducedState) -> None:
        """Restore a snapshot from :meth:`get_state`."""
        if not isinstance(state, ReducedState):
            raise ValueError(f"state={state!r} is not a ReducedState")
        self._s = state

    @property
    def time(self) -> float:
        """Simulated time (s)."""
        return self._s.t

    # ------------------------------------------------------------------ dynamics

    def _input(self, action: float) -> float:
        """Heating input u of the thermal state (TCPA) for an action."""
        if self.tcpa_action == "duty":
            return action * (self.I_supply / self.I_ref) ** 2
        return (action / self.I_ref) ** 2

    def _rates(self, s: ReducedState, P: float, V: float, z: float, t: float):
        """(dP/dt, dV/dt, dz/dt, P_wall, Q_in, Q_out) at a state under the held action."""
        c, a = self.c, s.action
        if self.kind == "sea":
            x = max(0.0, (c.k_s * z - c.F_ext) / (c.k_s + c.k_par))
            if a > 0.0:
                dz = c.v_free * max(0.0, a - c.k_s * (z - x) / c.F_stall) if z < c.x_stop else 0.0
            elif a < 0.0:
                dz = a * c.v_free if z > 0.0 else 0.0
            else:
                dz = 0.0
            dx = c.k_s / (c.k_s + c.k_par) * dz if c.k_s * z > c.F_ext else 0.0
        else:
            dz = (self._input(a) - z) / c.tau_h if a > 0.0 else -z / c.tau_c
            span = c.theta_full - c.theta_on
            x = c.dx1 * max(0.0, z - c.theta_on) / span
            dx = c.dx1 * dz / span if z > c.theta_on else 0.0
        if s.systole:
            dP, dV, P_wall, Q_in, Q_out = awk3.hydraulic_rates_systole(P, V, x, c, maximum=max)
        else:
            off, doff = awk3.release_offset(s.x_offset, s.t_release, t - s.t_switch)
            dP, dV, P_wall, Q_in, Q_out = awk3.hydraulic_rates_diastole(P, V, x - off, dx + doff, c, maximum=max)
        return dP, dV, dz, P_wall, Q_in, Q_out

    def _switch(self, s: ReducedState, action: float) -> ReducedState:
        """The state with the new action held and the circuit switched if the actuator says so."""
        if self.kind == "sea":
            systole = True if action > 0.0 else False if action < 0.0 else s.systole
        else:
            systole = action > 0.0
        s = replace(s, action=action)
        if systole == s.systole:
            return s
        if systole:
            return replace(s, systole=True, cycle_start=s.t)
        _, x_offset, t_release = awk3.sea_release(s.P, s.V, s.z, self.c) if self.kind == "sea" else awk3.NO_RELEASE
        return replace(s, systole=False, x_offset=x_offset, t_release=t_release, t_switch=s.t)

    def step(self, action: float) -> None:
        """Hold ``action`` for one control step (RK4 sub-steps of physics_dt).

        Raises:
            ValueError: for a non-finite or out-of-range action, or if the state leaves its
                physical range (non-finite, V < 0, |P| > P_LIMIT_MMHG); the state is then left
                as it was before the step.
        """
        lo, hi = self.action_range
        action = check_action(action, lo, hi)
        s = self._switch(self._s, action)
        c = self.c
        h = self.physics_dt
        P, V, z, t = s.P, s.V, s.z, s.t
        for _ in range(self.n_sub):
            k1 = self._rates(s, P, V, z, t)
            k2 = self._rates(s, P + 0.5 * h * k1[0], V + 0.5 * h * k1[1], z + 0.5 * h * k1[2], t + 0.5 * h)
            k3 = self._rates(s, P + 0.5 * h * k2[0], V + 0.5 * h * k2[1], z + 0.5 * h * k2[2], t + 0.5 * h)
            k4 = self._rates(s, P + h * k3[0], V + h * k3[1], z + h * k3[2], t + h)
            P += h / 6.0 * (k1[0] + 2.0 * (k2[0] + k3[0]) + k4[0])
            V += h / 6.0 * (k1[1] + 2.0 * (k2[1] + k3[1]) + k4[1])
            z += h / 6.0 * (k1[2] + 2.0 * (k2[2] + k3[2]) + k4[2])
            if self.kind == "sea":
                z = min(max(z, 0.0), float(c.x_stop))
            t += h
        if not (math.isfinite(P) and math.isfinite(V) and math.isfinite(z) and V >= 0.0 and abs(P) <= P_LIMIT_MMHG):
            raise ValueError(f"state left its physical range at t={t:.4g} s (P={P:.4g} mmHg, V={V:.4g} mL): "
                             "check the parameters (|P| ≤ 1e4 mmHg, V ≥ 0 mL)")
        self._s = replace(s, t=t, P=P, V=V, z=z)

    # ------------------------------------------------------------------ read-outs

    def readouts(self) -> dict[str, float]:
        """Named quantities at the current state (units in :data:`READOUT_UNITS`)."""
        s, c = self._s, self.c
        dP, dV, dz, P_wall, Q_in, Q_out = self._rates(s, s.P, s.V, s.z, s.t)
        sea = self.kind == "sea"
        if sea:
            power = max(0.0, c.k_s * (s.z - max(0.0, (c.k_s * s.z - c.F_ext) / (c.k_s + c.k_par))) * dz)
        else:
            current = self.I_supply if self.tcpa_action == "duty" else s.action
            duty = s.action if self.tcpa_action == "duty" else float(s.action > 0.0)
            power = duty * current**2 * self.R_heater
        return {
            "t": s.t,
            "P": s.P,
            "V": s.V,
            "Q_in": Q_in,
            "Q_out": Q_out,
            "P_act": max(P_wall, 0.0),
            "P_recoil": min(P_wall, 0.0),
            "plate_position": float((c.V_rest - s.V) / c.ml_per_m),
            "plate_velocity": float(-dV / c.ml_per_m),
            "motor_position": s.z if sea else 0.0,
            "thermal_state": 0.0 if sea else s.z,
            "systole": float(s.systole),
            "cycle_time": s.t - s.cycle_start,
            "action": s.action,
            "power": power,
        }
