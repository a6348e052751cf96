"""The rigid-body model: MuJoCo mechanics coupled each physics step to the AWK3 hydraulics.

Coupling scheme (one physics step of length dt, explicit and first order)::

    q, v   = plate compression and its rate            (read from MuJoCo)
    P_act  = (k_c/A_c)·(q − x_p(V))                     (the reduced model with x_drive = q)
    Q, dP  = hydraulic_rates_systole/diastole(P, V, q[, v])      (models.awk3, inlined)
    two-way: qfrc_applied[plate] = −P·A_c                (the fluid pushes the plate back)
    TCPA:    ctrl[muscles] = activation a(t)             (from the thermal state)
    mj_step                                             (mechanics to t + dt)
    P += dt·dP,  V ∓= dt·Q                              (hydraulics to t + dt)

The hot loop runs on plain floats read through memoryviews of MuJoCo's arrays (no numpy
per step, no callbacks: ``mjcb_control`` is a process-global and is not used). The inlined
formulas are those of :func:`softventricle.models.awk3.hydraulic_rates_systole` and
:func:`~softventricle.models.awk3.hydraulic_rates_diastole`; a test checks that they agree to rounding.

Modes: ``"two-way"`` applies the fluid load; ``"one-way"`` does not, and in the
quasi-static limit reduces to the reduced-order model (docs/rigid.md).

TCPA activation (``tcpa_force``): the muscles' force is ``a·(F_M0 − k_t·s)`` per muscle
(s its shortening from free length). ``"stroke"`` (default) chooses a(t) each step so that
the static equilibrium is the reduced model's compression Δx·T(t) exactly (the paper's
assumption that the stroke follows the thermal response); ``"force"`` takes a = γ_I·T(t)
(the force follows the thermal state): same end-diastolic and end-systolic states
(Eqs. 20-22) but a stroke that is not linear in T in between.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco
import numpy as np

from softventricle.models import actuation, awk3, mjcf, units
from softventricle.models.metrics import compute_metrics
from softventricle.models.parameters import SEAActuator, VentricleParams
from softventricle.models.simulate import CycleResult
from softventricle.models.solvers import CycleTrace, trace_from_samples

MODES: tuple[str, ...] = ("two-way", "one-way")
"""Coupling modes: with or without the fluid load on the plate."""

TCPA_FORCE_MODELS: tuple[str, ...] = ("stroke", "force")
"""How the TCPA activation follows the thermal state (see the module docstring)."""

SAMPLE_DT = 0.01
"""Trace sampling interval (s): 3001 samples per 30 s cycle, as the reference solver."""


def _whole(name: str, value: float, dt: float) -> int:
    n = round(value / dt)
    if n < 1 or abs(n * dt - value) > 1e-9 * max(1.0, value):
        raise ValueError(f"physics_dt={dt} does not divide {name}={value} s into a whole number of steps")
    return n


@dataclass
class RigidState:
    """A full snapshot: MuJoCo's integration state plus the hydraulics and the clocks."""

    mj: np.ndarray
    P: float
    V: float
    theta: float
    step: int
    brake_q: float
    homed: bool


class RigidVentricle:
    """The coupled rigid-body simulator of one set-up.

    Args:
        params: the ventricle (the MJCF is built from it).
        mode: ``"two-way"`` (fluid load on the plate) or ``"one-way"``.
        physics_dt: physics step (s); must divide the cycle, systole and (SEA) advance.
        config: rigid-body numbers the paper does not give (masses, damping, contact).
        tcpa_force: ``"stroke"`` or ``"force"`` (TCPA only; see the module docstring).

    Raises:
        ValueError: naming the argument or parameter, before the model compiles.
    """

    def __init__(
        self,
        params: VentricleParams,
        mode: str = "two-way",
        physics_dt: float = 1e-3,
        config: mjcf.RigidConfig | None = None,
        tcpa_force: str = "stroke",
    ) -> None:
        if mode not in MODES:
            raise ValueError(f"mode={mode!r} is not valid; valid: {', '.join(MODES)}")
        if tcpa_force not in TCPA_FORCE_MODELS:
            raise ValueError(f"tcpa_force={tcpa_force!r} is not valid; valid: {', '.join(TCPA_FORCE_MODELS)}")
        mjcf.check_physics_dt(physics_dt)
        self.params = params
        self.mode = mode
        self.tcpa_force = tcpa_force
        self.dt = float(physics_dt)
        c = awk3.coefficients(params)
        self.c = c
        self.n_cycle = _whole("t_cycle", c.t_cycle, self.dt)
        self.n_sys = _whole("t_sys", c.t_sys, self.dt)
        self.n_adv = _whole("t_advance", c.t_adv, self.dt) if params.kind == "sea" else 0
        self.rec_every = max(1, round(SAMPLE_DT / self.dt))
        if self.n_cycle % self.rec_every or self.n_sys % self.rec_every:
            self.rec_every = 1
        if params.kind == "tcpa":
            self._check_tcpa()
        self.model = mjcf.build_model(params, config, physics_dt)
        self.data = mujoco.MjData(self.model)
        m = self.model
        self.plate_qadr = int(m.jnt_qposadr[m.joint(mjcf.PLATE_JOINT).id])
        self.plate_dadr = int(m.jnt_dofadr[m.joint(mjcf.PLATE_JOINT).id])
        if params.kind == "sea":
            self.motor_qadr = int(m.jnt_qposadr[m.joint(mjcf.MOTOR_JOINT).id])
            self.motor_act = int(m.actuator(mjcf.MOTOR_ACTUATOR).id)
            self.brake_id = int(m.equality(mjcf.BRAKE).id)
            self.muscle_acts: list[int] = []
        else:
            self.muscle_acts = [int(m.actuator(mjcf.TCPA_ACTUATOR.format(i)).id) for i in range(params.actuator.phi_M)]
        self.fluid_area = params.chamber.A_c * units.PA_PER_MMHG  # N per mmHg on the plate
        self._views()
        self.heating_input = c.u_on  # (I/I_ref)² while heating, TCPA thermal drive
        self.duty = c.duty  # SEA PWM duty of the next advance
        self.reset()

    # ------------------------------------------------------------------ set-up

    def _check_tcpa(self) -> None:
        a = self.params.actuator
        m = a.muscle
        c = self.c
        self.k1 = self.params.chamber.k_c + a.phi_M * m.k_p
        self.d_ed = float(actuation.tcpa_delta_ED(a.F_ext, self.params.chamber.k_c, a.phi_M, m.k_p))
        amp = float(c.dx1 if c.thermal else c.dx)
        s_max = amp * (max(1.0, a.gamma_I) if c.thermal else 1.0) - self.d_ed
        if not m.F_M0_N - m.k_t * s_max > 0:
            raise ValueError(
                f"F_M0={m.F_M0_N} N is too small for k_t={m.k_t:.4g} N/m: the muscle force vanishes before "
                f"end-systole (k_t·δ_ES ≥ F_M0)"
            )

    def _views(self) -> None:
        d = self.data
        self._qpos = memoryview(d.qpos)
        self._qvel = memoryview(d.qvel)
        self._qfrc = memoryview(d.qfrc_applied)
        self._ctrl = memoryview(d.ctrl)

    # ------------------------------------------------------------------ state

    def reset(self) -> None:
        """Back to the initial state, exactly.

        Plate at ED rest, motor home, hydraulics at the diastolic equilibrium of
        awk3.initial_state; every MuJoCo buffer (warm start included) is cleared, so that a
        reset run repeats exactly.
        """
        m, d = self.model, self.data
        mujoco.mj_resetData(m, d)
        P, V, z = awk3.initial_state(self.c)
        self.P, self.V = float(P), float(V)
        self.theta = float(z) if self.params.kind == "tcpa" else 0.0
        self.n = 0
        self._homed = True
        if self.params.kind == "sea":
            m.eq_data[self.brake_id, 0] = 0.0
        mujoco.mj_forward(m, d)

    def get_state(self) -> RigidState:
        """A snapshot that :meth:`set_state` restores exactly."""
        spec = mujoco.mjtState.mjSTATE_INTEGRATION
        buf = np.empty(mujoco.mj_stateSize(self.model, spec))
        mujoco.mj_getState(self.model, self.data, buf, spec)
        brake = float(self.model.eq_data[self.brake_id, 0]) if self.params.kind == "sea" else 0.0
        return RigidState(buf, self.P, self.V, self.theta, self.n, brake, self._homed)

    def set_state(self, state: RigidState) -> None:
        """Restore a snapshot from :meth:`get_state` (MuJoCo, hydraulics and clocks)."""
        mujoco.mj_setState(self.model, self.data, state.mj, mujoco.mjtState.mjSTATE_INTEGRATION)
        self.P, self.V, self.theta, self.n, self._homed = state.P, state.V, state.theta, state.step, state.homed
        if self.params.kind == "sea":
            self.model.eq_data[self.brake_id, 0] = state.brake_q
        mujoco.mj_forward(self.model, self.data)

    @property
    def time(self) -> float:
        """Simulated time (s)."""
        return self.n * self.dt

    @property
    def cycle_time(self) -> float:
        """Time within the current cycle (s)."""
        return (self.n % self.n_cycle) * self.dt

    @property
    def plate_position(self) -> float:
        """Plate compression from its end-diastolic rest, x_drive (m)."""
        return float(self.data.qpos[self.plate_qadr])

    @property
    def plate_velocity(self) -> float:
        """Plate compression rate (m/s)."""
        return float(self.data.qvel[self.plate_dadr])

    @property
    def motor_position(self) -> float:
        """SEA motor position x_act from its ED position (m)."""
        return float(self.data.qpos[self.motor_qadr])

    @property
    def actuation_pressure(self) -> float:
        """P_act = (k_c/A_c)·(x_drive − x_p) (mmHg) at the current state."""
        return float(awk3.actuation_pressure(self.plate_position, self.V, self.c))

    @property
    def thermal_state(self) -> float:
        """TCPA thermal state for rendering: T(t) of Eq. F8 (template) or θ (thermal); 0–~1."""
        if self.params.kind != "tcpa":
            return 0.0
        if self.c.thermal:
            return self.theta
        return float(
            actuation.thermal_template(self.cycle_time, self.c.t_sys, self.c.t_cycle, self.c.tau_h, self.c.tau_c)
        )

    @property
    def z(self) -> float:
        """Actuator state as in CycleTrace.z: motor position (SEA) or thermal state (TCPA)."""
        return self.motor_position if self.params.kind == "sea" else self.thermal_state

    # ------------------------------------------------------------------ drive

    def _activation(self, T):
        """TCPA muscle activation for a normalised stroke T (array or float)."""
        c, a = self.c, self.params.actuator
        if self.tcpa_force == "force":
            return (a.gamma_I if not c.thermal else 1.0) * T
        m = a.muscle
        amp = c.dx1 if c.thermal else c.dx
        s = amp * T - self.d_ed  # shortening from free length at equilibrium
        return (self.k1 * s + a.F_ext) / (a.phi_M * (m.F_M0_N - m.k_t * s))

    def _schedule(self, k0: int, k1: int) -> list[float]:
        """Muscle activation at the start of each step k0..k1-1 of one phase segment.

        Also advances the thermal state to the end of the segment (it is open loop).
        """
        c = self.c
        k = np.arange(k0, k1, dtype=float)
        systole = k0 < self.n_sys
        if c.thermal:
            if systole:
                f = math.exp(-self.dt / c.tau_h)
                u = self.heating_input
                th = u + (self.theta - u) * f ** (k - k0)
                self.theta = u + (self.theta - u) * f ** (k1 - k0)
            else:
                f = math.exp(-self.dt / c.tau_c)
                th = self.theta * f ** (k - k0)
                self.theta = self.theta * f ** (k1 - k0)
            T = actuation.thermal_activation(th, c.theta_on, c.theta_full)
        else:
            tau = k * self.dt
            T = actuation.thermal_template(np.minimum(tau, c.t_cycle), c.t_sys, c.t_cycle, c.tau_h, c.tau_c)
            T = np.atleast_1d(T)
        return np.maximum(self._activation(T), 0.0).tolist()

    def _phase_event(self, k: int) -> None:
        """SEA motor commands at the phase boundaries (advance, hold, retract)."""
        if self.params.kind != "sea":
            return
        d = self.data
        if k == 0:
            d.eq_active[self.brake_id] = 0
            d.ctrl[self.motor_act] = self.duty * self.c.v_free
            self._homed = False
        elif k == self.n_adv and self.n_adv < self.n_sys:
            # the self-locking lead screw holds the motor where it is (at most at the end stop)
            self._brake(min(float(d.qpos[self.motor_qadr]), float(self.c.x_stop)))
        elif k == self.n_sys:
            d.eq_active[self.brake_id] = 0
            d.ctrl[self.motor_act] = -float(self.c.v_rel)
            self._homed = False

    def _brake(self, q: float) -> None:
        """Stop the SEA motor and lock it at q (m): PWM off, lead screw self-locking."""
        self.model.eq_data[self.brake_id, 0] = q
        self.data.eq_active[self.brake_id] = 1
        self.data.ctrl[self.motor_act] = 0.0

    def _boundaries(self) -> list[int]:
        if self.params.kind == "sea" and 0 < self.n_adv < self.n_sys:
            return [0, self.n_adv, self.n_sys, self.n_cycle]
        return [0, self.n_sys, self.n_cycle]

    # ------------------------------------------------------------------ stepping

    def step(self, n: int = 1, record: list | None = None) -> None:
        """Advance ``n`` coupled physics steps.

        With ``record`` (a list), every sample point (cycle step a multiple of
        ``rec_every``) passed appends ``(k, P, V, q, v, z)`` with k the step within the cycle.

        Raises:
            RuntimeError: if the state is no longer finite (the step is then unusable).
        """
        if n < 0:
            raise ValueError(f"n={n} is out of range: must be ≥ 0")
        bounds = self._boundaries()
        while n > 0:
            k = self.n % self.n_cycle
            if k in bounds:
                self._phase_event(k)
            k1 = next(b for b in bounds if b > k)
            todo = min(n, k1 - k)
            done = self._segment(k, k + todo, record)
            self.n += done
            n -= done
            if done < todo:  # the SEA motor reached home during its retraction (Eq. E7 ends)
                self._homed = True
                self._brake(0.0)
        if not (math.isfinite(self.P) and math.isfinite(self.V) and np.all(np.isfinite(self.data.qpos))):
            raise RuntimeError(f"rigid-body simulation diverged (non-finite state) at t={self.time:.4f} s")

    def _segment(self, k0: int, k1: int, record: list | None) -> int:
        """Run steps k0..k1-1 of one phase segment (the hot loop; plain floats only).

        Returns the number of steps run: fewer than k1 - k0 only when the retracting SEA
        motor reaches home (the caller then stops it, as the reduced model's release ends).
        """
        c = self.c
        systole = k0 < self.n_sys
        sched = self._schedule(k0, k1) if self.params.kind == "tcpa" else None
        acts = self.muscle_acts
        qpos, qvel, qfrc, ctrl = self._qpos, self._qvel, self._qfrc, self._ctrl
        iq, iv = self.plate_qadr, self.plate_dadr
        two_way = self.mode == "two-way"
        area = self.fluid_area
        m, d = self.model, self.data
        step = mujoco.mj_step
        dt = self.dt
        K = float(c.K)
        inv_mlpm = 1.0 / float(c.ml_per_m)
        V_rest = float(c.V_rest)
        P, V = self.P, self.V
        rec = self.rec_every
        nxt = -1
        if record is not None:
            nxt = k0 + (-k0) % rec
        zq = self.motor_qadr if self.params.kind == "sea" else -1
        if systole:
            R1, inv_R2, P_th = float(c.R1), 1.0 / float(c.R2), float(c.P_th)
            inv_RC = 1.0 / (float(c.R1) * float(c.C1))
            for k in range(k0, k1):
                q = qpos[iq]
                if k == nxt:
                    record.append((k, P, V, q, qvel[iv], qpos[zq] if zq >= 0 else sched[k - k0]))
                    nxt += rec
                P_act = K * (q - (V_rest - V) * inv_mlpm)
                Q = (P - P_th) * inv_R2
                if Q < 0.0:
                    Q = 0.0
                dP = (P_act - P - R1 * Q) * inv_RC
                if two_way:
                    qfrc[iv] = -area * P
                if sched is not None:
                    a = sched[k - k0]
                    for j in acts:
                        ctrl[j] = a
                step(m, d)
                P += dt * dP
                V -= dt * Q
        else:
            P_ref, inv_R4 = float(c.P_ref), 1.0 / float(c.R4)
            inv_R3, inv_C2 = 1.0 / float(c.R3), 1.0 / float(c.C2)
            homing = zq >= 0 and not self._homed
            for k in range(k0, k1):
                q = qpos[iq]
                v = qvel[iv]
                if homing and qpos[zq] <= 0.0:
                    self.P, self.V = P, V
                    return k - k0
                if k == nxt:
                    record.append((k, P, V, q, v, qpos[zq] if zq >= 0 else sched[k - k0]))
                    nxt += rec
                P_act = K * (q - (V_rest - V) * inv_mlpm)
                Q = (P_ref - P - P_act) * inv_R4
                if Q < 0.0:
                    Q = 0.0
                dP = K * (v + Q * inv_mlpm) + (Q - P * inv_R3) * inv_C2
                if two_way:
                    qfrc[iv] = -area * P
                if sched is not None:
                    a = sched[k - k0]
                    for j in acts:
                        ctrl[j] = a
                step(m, d)
                P += dt * dP
                V += dt * Q
        self.P, self.V = P, V
        return k1 - k0

    # ------------------------------------------------------------------ cycles

    def run_cycle(self, record: bool = False) -> list | None:
        """One whole cycle from a cycle boundary.

        With ``record`` returns the samples (see :meth:`step`), closed by the end state at
        k = n_cycle.

        Raises:
            RuntimeError: if the simulator is not at a cycle boundary or diverges.
        """
        if self.n % self.n_cycle:
            raise RuntimeError(f"run_cycle needs a cycle boundary; at t={self.time} s")
        rows: list | None = [] if record else None
        self.step(self.n_cycle, rows)
        if rows is not None:
            rows.append((self.n_cycle, self.P, self.V, self.plate_position, self.plate_velocity, self._z_at_end()))
        return rows

    def _z_at_end(self) -> float:
        if self.params.kind == "sea":
            return self.motor_position
        return float(self._schedule(0, 1)[0]) if not self.c.thermal else self._activation_now()

    def _activation_now(self) -> float:
        T = actuation.thermal_activation(self.theta, self.c.theta_on, self.c.theta_full)
        return float(max(self._activation(T), 0.0))

    def trace(self, rows: list, cycles: int, periodic_error: float) -> CycleTrace:
        """A :class:`CycleTrace` from recorded rows; Q, P_act and dP/dt from softventricle.models.awk3.

        ``z`` holds the motor position (SEA, m) or the muscle activation (TCPA, 1).
        """
        arr = np.array([r[:6] for r in rows], dtype=float)
        k, P, V, q, v, z = arr.T
        t = k * self.dt
        c = self.c
        sys = t < c.t_sys
        dP_s, _, Pa_s, Q_s = awk3.hydraulic_rates_systole(P, V, q, c)
        dP_d, _, Pa_d, Q_d = awk3.hydraulic_rates_diastole(P, V, q, v, c)
        dPdt = np.where(sys, dP_s, dP_d)
        P_act = np.where(sys, Pa_s, Pa_d)
        Q = np.where(sys, Q_s, Q_d)
        return trace_from_samples(c, t, P, V, z, dPdt, P_act, Q, cycles, periodic_error)


def plate_trace(rows: list, dt: float) -> dict[str, np.ndarray]:
    """Mechanical channels of recorded rows: t (s), plate compression q (m), rate v (m/s)."""
    arr = np.array([r[:6] for r in rows], dtype=float)
    return {"t": arr[:, 0] * dt, "q": arr[:, 3], "v": arr[:, 4], "z": arr[:, 5]}


def simulate_rigid(
    params: VentricleParams,
    mode: str = "two-way",
    cycles: int | None = None,
    physics_dt: float = 1e-3,
    tol: float = 1e-6,
    max_cycles: int = 100,
    config: mjcf.RigidConfig | None = None,
    tcpa_force: str = "stroke",
    return_sim: bool = False,
):
    """Periodic cycle of the rigid-body model, in the format of :func:`softventricle.models.simulate.simulate`.

    Args:
        params: the ventricle.
        mode: ``"two-way"`` or ``"one-way"``.
        cycles: cycles to run (the last is reported); None iterates until P (mmHg) and V (mL)
            repeat over a cycle within ``tol`` (at most ``max_cycles``), then reports one more.
        physics_dt: physics step (s).
        tol: periodicity tolerance for ``cycles=None``.
        max_cycles: cap for ``cycles=None``.
        config: rigid-body numbers (masses, damping, contact); illustrative defaults.
        tcpa_force: ``"stroke"`` or ``"force"`` (TCPA).
        return_sim: also return the simulator (at the end of the reported cycle) and the
            recorded rows.

    Returns:
        A :class:`~softventricle.models.simulate.CycleResult` with ``solver="rigid-<mode>"`` (and with
        ``return_sim`` a tuple ``(result, sim, rows)``).

    Raises:
        ValueError: naming the argument or parameter, before the model compiles.
        RuntimeError: if the simulation diverges or no periodic state is reached.
    """
    if cycles is not None and (isinstance(cycles, bool) or not isinstance(cycles, int) or cycles < 1):
        raise ValueError(f"cycles={cycles!r} is out of range: must be a whole number ≥ 1 (or None)")
    if not (isinstance(max_cycles, int) and max_cycles >= 1):
        raise ValueError(f"max_cycles={max_cycles!r} is out of range: must be a whole number ≥ 1")
    if not (math.isfinite(tol) and tol > 0):
        raise ValueError(f"tol={tol} is out of range: must be > 0")
    sim = RigidVentricle(params, mode=mode, physics_dt=physics_dt, config=config, tcpa_force=tcpa_force)
    n = 0
    if cycles is None:
        err = math.inf
        while n < max_cycles:
            P0, V0 = sim.P, sim.V
            sim.run_cycle()
            n += 1
            err = max(abs(sim.P - P0), abs(sim.V - V0))
            if err < tol:
                break
        else:
            raise RuntimeError(f"no periodic state after {max_cycles} cycles (last change {err:.3g})")
    else:
        for _ in range(cycles - 1):
            sim.run_cycle()
            n += 1
    P0, V0 = sim.P, sim.V
    rows = sim.run_cycle(record=True)
    n += 1
    err = max(abs(sim.P - P0), abs(sim.V - V0))
    trace = sim.trace(rows, n, err)
    result = CycleResult(params, trace, compute_metrics(trace), f"rigid-{mode}")
    return (result, sim, rows) if return_sim else result


def is_sea(params: VentricleParams) -> bool:
    """True for the SEA set-up."""
    return isinstance(params.actuator, SEAActuator)
