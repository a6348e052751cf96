"""One physics interface for both backends, driven by actions, in the spirit of dm_control.

A *physics* holds the whole state of one ventricle and advances it by control steps under an
action; controllers, environments and tests drive it without knowing the backend:

* ``reset(seed=None)`` — back to the rest state (end-diastole, actuator off), exactly;
* ``step(action)`` — hold ``action`` for one control step of ``control_dt`` seconds, a whole
  number of physics steps of ``physics_dt`` (else a ``ValueError`` at construction);
* ``get_state()`` / ``set_state(state)`` — plain-data snapshots that include the held action,
  the circuit phase and everything else that affects the future;
* ``readouts()`` — named quantities (:data:`READOUTS`, units in :data:`READOUT_UNITS`).

:class:`ReducedPhysics` is the AWK3 model (:mod:`softventricle.models.physics.awk3`); the MuJoCo
rigid-body model, :class:`softventricle.models.physics.rigid.RigidPhysics`, implements the same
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
(:func:`softventricle.models.physics.awk3.sea_release`). The paper's clocked protocol is one
controller among others (:class:`softventricle.models.physics.protocols.PaperProtocol`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from softventricle.models.physics import actuation, awk3
from softventricle.models.physics.awk3 import Coefficients
from softventricle.models.physics.parameters import TCPAActuator, VentricleParams
from softventricle.models.physics.solvers import fastest_rate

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

class PhysicalRangeError(ValueError):
    """A step left the state's physical range: a physical failure of the plant, not a bad argument.

    Non-finite, V < 0, |P| > :data:`P_LIMIT_MMHG`, or the rigid model's physics warnings. Both
    backends raise it from ``step``; an environment ends the episode on it (``terminated``) and
    lets every other ``ValueError`` (a bad action) through.
    """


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


class _ScalarOps:
    """The few array operations the kernel uses, for plain floats (numpy is the array twin)."""

    @staticmethod
    def where(cond, a, b):
        return a if cond else b

    maximum = staticmethod(max)
    minimum = staticmethod(min)

    @staticmethod
    def logical_and(a, b):
        return bool(a and b)

    @staticmethod
    def logical_not(a):
        return not a


def _drive(c: Coefficients, kind: str, xp, action, u, z):
    """(x_drive (m), its rate (m/s), dz/dt) of the actuator under the held action."""
    where, maximum = xp.where, xp.maximum
    if kind == "sea":
        x = actuation.sea_compression_from_position(z, c.F_ext, c.k_s, c.k_par, maximum)
        F_motor = actuation.sea_motor_force(z, x, c.k_s)
        advance = actuation.sea_motor_speed(F_motor, action, c.v_free, c.F_stall, maximum)
        dz = where(action > 0.0, where(z < c.x_stop, advance, 0.0),
                   where(action < 0.0, where(z > 0.0, action * c.v_free, 0.0), 0.0))
        return x, actuation.sea_compression_rate(z, dz, c.F_ext, c.k_s, c.k_par, where), dz
    dz = where(action > 0.0, (u - z) / c.tau_h, -z / c.tau_c)
    x, dx = awk3.thermal_drive(z, dz, c, maximum, where)
    return x, dx, dz


def _rates(c: Coefficients, kind: str, xp, st: dict, P, V, z, t):
    """(dP/dt, dV/dt, dz/dt, P_wall, Q_in, Q_out): one kernel for floats and arrays alike."""
    where, maximum = xp.where, xp.maximum
    x, dx, dz = _drive(c, kind, xp, st["action"], st["u"], z)
    off, doff = awk3.release_offset(st["x_offset"], st["t_release"], t - st["t_switch"], maximum, where)
    sys_ = awk3.hydraulic_rates_systole(P, V, x, c, maximum=maximum)
    dia_ = awk3.hydraulic_rates_diastole(P, V, x - off, dx + doff, c, maximum=maximum)
    dP, dV, P_wall, Q_in, Q_out = (where(st["systole"], a, b) for a, b in zip(sys_, dia_, strict=True))
    return dP, dV, dz, P_wall, Q_in, Q_out


def _rk4(c: Coefficients, kind: str, xp, st: dict, n: int, h: float) -> dict:
    """``n`` RK4 steps of size h with the action held; returns the new (t, P, V, z)."""
    P, V, z, t = st["P"], st["V"], st["z"], st["t"]
    for _ in range(n):
        k1 = _rates(c, kind, xp, st, P, V, z, t)
        k2 = _rates(c, kind, xp, st, P + 0.5 * h * k1[0], V + 0.5 * h * k1[1], z + 0.5 * h * k1[2], t + 0.5 * h)
        k3 = _rates(c, kind, xp, st, P + 0.5 * h * k2[0], V + 0.5 * h * k2[1], z + 0.5 * h * k2[2], t + 0.5 * h)
        k4 = _rates(c, kind, xp, st, P + h * k3[0], V + h * k3[1], z + h * k3[2], t + h)
        P = P + h / 6.0 * (k1[0] + 2.0 * (k2[0] + k3[0]) + k4[0])
        V = V + h / 6.0 * (k1[1] + 2.0 * (k2[1] + k3[1]) + k4[1])
        z = z + h / 6.0 * (k1[2] + 2.0 * (k2[2] + k3[2]) + k4[2])
        if kind == "sea":
            z = xp.minimum(xp.maximum(z, 0.0), c.x_stop)
        t = t + h
    return {"t": t, "P": P, "V": V, "z": z}


def _switch(c: Coefficients, kind: str, xp, st: dict, action) -> dict:
    """The state with the new action held, switching the circuit where the actuator says so.

    Systole begins when the actuator is driven; at the switch to diastole the SEA's E7
    release is taken from the state (:func:`~softventricle.models.physics.awk3.sea_release`).
    """
    where = xp.where
    old = st["systole"]
    if kind == "sea":
        systole = where(action > 0.0, True, where(action < 0.0, False, old))
    else:
        systole = action > 0.0
    started = xp.logical_and(systole, xp.logical_not(old))
    released = xp.logical_and(old, xp.logical_not(systole))
    new = dict(st, action=action, systole=systole, cycle_start=where(started, st["t"], st["cycle_start"]))
    if kind == "sea":
        _, x_offset, t_release = awk3.sea_release(st["P"], st["V"], st["z"], c)
        new.update(x_offset=where(released, x_offset, st["x_offset"]),
                   t_release=where(released, t_release, st["t_release"]),
                   t_switch=where(released, st["t"], st["t_switch"]))
    return new


def _readouts(c: Coefficients, kind: str, xp, st: dict, duty, current, R_heater) -> dict:
    """Named quantities at a state (:data:`READOUT_UNITS`)."""
    maximum, minimum = xp.maximum, xp.minimum
    dP, dV, dz, P_wall, Q_in, Q_out = _rates(c, kind, xp, st, st["P"], st["V"], st["z"], st["t"])
    z = st["z"]
    if kind == "sea":
        spring = actuation.sea_motor_force(z, actuation.sea_compression_from_position(z, c.F_ext, c.k_s, c.k_par,
                                                                                       maximum), c.k_s)
        power = maximum(0.0, spring * dz)
    else:
        power = duty * current**2 * R_heater
    zero = 0.0 * z
    return {
        "t": st["t"],
        "P": st["P"],
        "V": st["V"],
        "Q_in": Q_in,
        "Q_out": Q_out,
        "P_act": maximum(P_wall, 0.0),
        "P_recoil": minimum(P_wall, 0.0),
        "plate_position": (c.V_rest - st["V"]) / c.ml_per_m,
        "plate_velocity": -dV / c.ml_per_m,
        "motor_position": z if kind == "sea" else zero,
        "thermal_state": zero if kind == "sea" else z,
        "systole": 1.0 * st["systole"],
        "cycle_time": st["t"] - st["cycle_start"],
        "action": st["action"],
        "power": power,
    }


def _reduced_coefficients(params: VentricleParams) -> Coefficients:
    c = awk3.coefficients(params)
    return replace(c, thermal=True) if c.kind == "tcpa" else c


def _check_rate(c: Coefficients, physics_dt: float) -> None:
    rate = fastest_rate(c)
    if rate * physics_dt > 1.0:
        raise ValueError(f"physics_dt={physics_dt} is out of range: must be ≤ {1.0 / rate:.3g} s for these "
                         f"parameters (fastest rate {rate:.3g} 1/s)")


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


_STATE_FIELDS = ("t", "P", "V", "z", "systole", "action", "x_offset", "t_release", "t_switch", "cycle_start")


class _ReducedBase:
    """What the scalar and the batched reduced physics share: arguments, actions, heating."""

    backend = "reduced"

    def _setup(self, params: VentricleParams, control_dt: float, physics_dt: float, tcpa_action: str,
               I_max: float) -> None:
        self.n_sub = check_control_step(control_dt, physics_dt)
        if tcpa_action not in TCPA_ACTIONS:
            raise ValueError(f"tcpa_action={tcpa_action!r} is not valid; valid: {', '.join(TCPA_ACTIONS)}")
        if not (math.isfinite(I_max) and I_max > 0):
            raise ValueError(f"I_max={I_max} is out of range: must be > 0 A")
        self.params = params
        self.control_dt, self.physics_dt = float(control_dt), float(physics_dt)
        self.kind = params.kind
        self.tcpa_action = tcpa_action
        if isinstance(params.actuator, TCPAActuator):
            self.I_max = float(I_max)
            self.action_range = (0.0, 1.0) if tcpa_action == "duty" else (0.0, float(I_max))
        else:
            self.action_range = (-1.0, 1.0)

    def _heating(self, c: Coefficients, action, I_supply, I_ref):
        """(heating input u of the thermal state, duty, current (A)) for an action (TCPA)."""
        if self.kind != "tcpa":
            return 0.0 * action, 0.0 * action, 0.0 * action
        if self.tcpa_action == "duty":
            return action * (I_supply / I_ref) ** 2, action, I_supply + 0.0 * action
        return (action / I_ref) ** 2, 1.0 * (action > 0.0), action


class ReducedPhysics(_ReducedBase):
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

    def __init__(
        self,
        params: VentricleParams,
        control_dt: float = 0.1,
        physics_dt: float = 0.01,
        tcpa_action: str = "duty",
        I_max: float = 0.6,
    ) -> None:
        self._setup(params, control_dt, physics_dt, tcpa_action, I_max)
        self.c = _reduced_coefficients(params)
        _check_rate(self.c, physics_dt)
        if self.kind == "tcpa":
            a = params.actuator
            self._supply = (a.I, a.I_ref, a.phi_M * a.R_heater)
        else:
            self._supply = (0.0, 1.0, 0.0)
        self.reset()

    # ------------------------------------------------------------------ state

    def reset(self, seed: int | None = None) -> None:
        """Back to the rest state: V_rest, the diastolic rest pressure, the actuator off.

        The model is deterministic; ``seed`` is accepted for the common interface.
        """
        c = self.c
        z = float(c.theta_on * c.u_on) if self.kind == "tcpa" else 0.0  # the protocol's periodic ED state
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

    def _kernel_state(self, s: ReducedState) -> dict:
        st = {f: getattr(s, f) for f in _STATE_FIELDS}
        st["u"] = self._heating(self.c, s.action, self._supply[0], self._supply[1])[0]
        return st

    # ------------------------------------------------------------------ dynamics

    def step(self, action: float) -> None:
        """Hold ``action`` for one control step (RK4 sub-steps of physics_dt).

        Raises:
            ValueError: for a non-finite or out-of-range action, or if the state leaves its
                physical range (non-finite, V < 0, |P| > P_LIMIT_MMHG); the state is then left
                as it was before the step.
        """
        lo, hi = self.action_range
        action = check_action(action, lo, hi)
        st = _switch(self.c, self.kind, _ScalarOps, self._kernel_state(self._s), action)
        st["u"] = self._heating(self.c, action, self._supply[0], self._supply[1])[0]
        new = _rk4(self.c, self.kind, _ScalarOps, st, self.n_sub, self.physics_dt)
        P, V, z, t = new["P"], new["V"], new["z"], new["t"]
        if not (math.isfinite(P) and math.isfinite(V) and math.isfinite(z) and V >= 0.0 and abs(P) <= P_LIMIT_MMHG):
            raise PhysicalRangeError(f"state left its physical range at t={t:.4g} s (P={P:.4g} mmHg, V={V:.4g} mL): "
                             "check the parameters (|P| ≤ 1e4 mmHg, V ≥ 0 mL)")
        st.update(new)
        self._s = ReducedState(**{f: st[f] for f in _STATE_FIELDS})

    # ------------------------------------------------------------------ read-outs

    def readouts(self) -> dict[str, float]:
        """Named quantities at the current state (units in :data:`READOUT_UNITS`)."""
        st = self._kernel_state(self._s)
        _, duty, current = self._heating(self.c, st["action"], self._supply[0], self._supply[1])
        out = _readouts(self.c, self.kind, _ScalarOps, st, duty, current, self._supply[2])
        return {k: float(v) for k, v in out.items()}


class BatchReducedPhysics(_ReducedBase):
    """N reduced-order ventricles stepped in one numpy call (the vectorised environments' engine).

    Every operation is the one :class:`ReducedPhysics` applies to a float, on arrays, so
    ventricle k of a batch follows a single ventricle with the same parameters and actions bit
    for bit.

    Args:
        params: one parameter set per ventricle (they must share the timing and the kind).
        control_dt, physics_dt, tcpa_action, I_max: as :class:`ReducedPhysics`.

    Raises:
        ValueError: naming the argument, as :class:`ReducedPhysics`, or for mixed batches.
    """

    def __init__(
        self,
        params: list[VentricleParams],
        control_dt: float = 0.1,
        physics_dt: float = 0.01,
        tcpa_action: str = "duty",
        I_max: float = 0.6,
    ) -> None:
        if not params:
            raise ValueError("params is empty: need at least one parameter set")
        self._setup(params[0], control_dt, physics_dt, tcpa_action, I_max)
        self.n = len(params)
        self.set_params(list(params))
        self._st = {}
        self.reset()

    def set_params(self, params: list[VentricleParams], mask: np.ndarray | None = None) -> None:
        """Replace the parameters of the ventricles in ``mask`` (all by default) by ``params``."""
        if mask is None:
            self.plist = list(params)
        else:
            idx = np.flatnonzero(mask)
            if len(params) != idx.size:
                raise ValueError(f"params has {len(params)} sets for {idx.size} masked ventricles")
            for i, p in zip(idx, params, strict=True):
                self.plist[i] = p
        c = awk3.stack_coefficients(self.plist)
        self.c = replace(c, thermal=True) if c.kind == "tcpa" else c
        _check_rate(self.c, self.physics_dt)
        if self.kind == "tcpa":
            a = [p.actuator for p in self.plist]
            self._supply = (np.array([x.I for x in a]), np.array([x.I_ref for x in a]),
                            np.array([x.phi_M * x.R_heater for x in a]))
        else:
            self._supply = (np.zeros(self.n), np.ones(self.n), np.zeros(self.n))

    def reset(self, mask: np.ndarray | None = None) -> None:
        """Back to the rest state, for the ventricles in ``mask`` (all by default)."""
        c, n = self.c, self.n
        rest = {
            "t": np.zeros(n), "P": np.asarray(awk3.rest_pressure(c), dtype=float) + np.zeros(n),
            "V": np.asarray(c.V_rest, dtype=float) + np.zeros(n),
            "z": (c.theta_on * c.u_on + np.zeros(n)) if self.kind == "tcpa" else np.zeros(n),
            "systole": np.zeros(n, dtype=bool), "action": np.zeros(n), "x_offset": np.zeros(n),
            "t_release": np.ones(n), "t_switch": np.zeros(n), "cycle_start": np.zeros(n),
        }
        if mask is None or not self._st:
            self._st = rest
        else:
            for k in _STATE_FIELDS:
                self._st[k] = np.where(mask, rest[k], self._st[k])

    def get_state(self) -> dict:
        """A snapshot (copies of the state arrays) that :meth:`set_state` restores exactly."""
        return {k: v.copy() for k, v in self._st.items()}

    def set_state(self, state: dict) -> None:
        """Restore a snapshot from :meth:`get_state`."""
        self._st = {k: v.copy() for k, v in state.items()}

    @property
    def time(self):
        """Simulated time of each ventricle (s)."""
        return self._st["t"]

    def step(self, actions) -> np.ndarray:
        """Hold ``actions`` (one per ventricle) for one control step.

        Returns:
            A boolean mask of the ventricles whose state left its physical range in this step
            (non-finite, V < 0, |P| > P_LIMIT_MMHG); their state is kept as it was before the
            step, the others advance.

        Raises:
            ValueError: for non-finite or out-of-range actions.
        """
        a = np.asarray(actions, dtype=float).reshape(self.n)
        lo, hi = self.action_range
        bad = ~np.isfinite(a) | (a < lo) | (a > hi)
        if bad.any():
            i = int(np.flatnonzero(bad)[0])
            check_action(a[i], lo, hi, name=f"actions[{i}]")
        st = _switch(self.c, self.kind, np, {**self._st, "u": 0.0}, a)
        st["u"] = self._heating(self.c, a, self._supply[0], self._supply[1])[0]
        new = _rk4(self.c, self.kind, np, st, self.n_sub, self.physics_dt)
        failed = ~(np.isfinite(new["P"]) & np.isfinite(new["V"]) & np.isfinite(new["z"]) & (new["V"] >= 0.0)
                   & (np.abs(new["P"]) <= P_LIMIT_MMHG))
        for k in ("t", "P", "V", "z"):
            st[k] = np.where(failed, self._st[k], new[k])
        self._st = {k: st[k] for k in _STATE_FIELDS}
        return failed

    def readouts(self) -> dict[str, np.ndarray]:
        """Named quantities of every ventricle (arrays; units in :data:`READOUT_UNITS`)."""
        st = dict(self._st)
        st["u"], duty, current = self._heating(self.c, st["action"], self._supply[0], self._supply[1])
        out = _readouts(self.c, self.kind, np, st, duty, current, self._supply[2])
        return {k: np.asarray(v, dtype=float) + np.zeros(self.n) for k, v in out.items()}
