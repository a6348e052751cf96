"""The rigid-body model: MuJoCo mechanics coupled each physics step to the hydraulics.

:class:`RigidVentricle` implements the physics interface of :mod:`softventricle.models.physics`
(``reset``, ``step(action)``, ``get_state``/``set_state``, ``readouts``) on a MuJoCo model
built from the same parameters (:mod:`softventricle.models.mjcf`). Two couplings:

``"one-way"`` — no fluid load on the plate. The plate's compression q is the reduced model's
actuator compression x_drive, and the hydraulics are the AWK3 equations
(:func:`~softventricle.models.awk3.hydraulic_rates_systole` / ``_diastole``) with q in its
place. In the quasi-static limit this *is* the reduced-order model (tested).

``"two-way"`` — the physical circuit. The plate is the chamber's moving wall: it carries the
chamber's stiffness k_c once (the joint spring), the paper's dashpot c1 = R1·A_c² (Eq. 1),
and the fluid load −P·A_c. The fluid is one node of compliance C (``RigidConfig.
chamber_compliance``) fed by the plate and drained by the two passive valves::

    C·dP/dt = A_c·dq/dt + Q_in − Q_out,     dV/dt = Q_in − Q_out
    Q_out = max(0, (P − P_th)/R2),          Q_in = max(0, (P_ref − P)/R4)

so with both valves shut the plate sweeps exactly the volume the compliance stores, and per
cycle the actuator's work on the plate equals the stroke work −∮P dV plus what the plate's
dashpot dissipates (:meth:`RigidVentricle.energy`, tested to 1 %).

One physics step (explicit coupling, first order): read q, v; set the controls (SEA motor or
brake, TCPA muscle activation from the thermal state); two-way: apply −P·A_c; ``mj_step``;
advance the hydraulics with the plate's displacement over the step. The hot loop runs on
plain floats read through memoryviews (no numpy per step, no ``mjcb_control``, which is a
process-global). Each instance owns its MjModel: the SEA brake target (``eq_data``) is
per instance and part of the saved state.

Actions as in :mod:`softventricle.models.physics`. The SEA motor: u > 0 is the velocity servo
of Appendix E's law (kv = F_stall/v_free, so v = v_free·(u − F/F_stall)) up to the end stop
(the joint range); u = 0 locks the lead screw where it is (a joint equality); u < 0 moves that
lock home at |u|·v_free (the screw is position-controlled, as in the reduced model).

TCPA activation (``tcpa_force``): each muscle's force is ``a·(F_M0 − k_t·s)`` (s its
shortening from free length). ``"stroke"`` (default) chooses a each step so that the one-way
static equilibrium is the reduced model's compression Δx·T (the paper's assumption that the
stroke follows the thermal response); ``"force"`` takes a = T (the force follows it).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco
import numpy as np

from softventricle.models import actuation, awk3, mjcf, units
from softventricle.models.metrics import compute_metrics
from softventricle.models.parameters import TCPAActuator, VentricleParams
from softventricle.models.physics import P_LIMIT_MMHG, TCPA_ACTIONS, check_action, check_control_step
from softventricle.models.simulate import CycleResult
from softventricle.models.solvers import CycleTrace, fill_deficit, trace_from_samples

MODES: tuple[str, ...] = ("two-way", "one-way")
"""Couplings: the physical circuit with the fluid load on the plate, or none (reduced limit)."""

TCPA_FORCE_MODELS: tuple[str, ...] = ("stroke", "force")
"""How the TCPA activation follows the thermal state (see the module docstring)."""

ENERGY_TERMS: tuple[str, ...] = ("actuator", "damper", "stroke")
"""The two-way work books (J): actuator on the plate, plate dashpot, stroke work on the fluid."""
PHYSICS_WARNINGS: dict = {
    mujoco.mjtWarning.mjWARN_INERTIA: "bad inertia",
    mujoco.mjtWarning.mjWARN_CONTACTFULL: "contact buffer full",
    mujoco.mjtWarning.mjWARN_CNSTRFULL: "constraint buffer full",
    mujoco.mjtWarning.mjWARN_BADQPOS: "bad position",
    mujoco.mjtWarning.mjWARN_BADQVEL: "bad velocity",
    mujoco.mjtWarning.mjWARN_BADQACC: "bad acceleration",
    mujoco.mjtWarning.mjWARN_BADCTRL: "bad control",
}
"""MuJoCo's warnings about the physics (not the renderer's buffers): each is a ``ValueError`` from
:meth:`RigidVentricle.step`, so the ``ventricle`` CLI silences MuJoCo's own printing of them."""

SAMPLE_DT = 0.01
"""Control step of the whole-cycle runs (s): 3001 samples per 30 s cycle, as the reference solver."""


@dataclass
class RigidState:
    """A full snapshot: MuJoCo's integration state, the hydraulics, the actuator and clocks."""

    mj: np.ndarray
    P: float
    V: float
    theta: float
    systole: bool
    action: float
    x_offset: float
    t_release: float
    t_switch: float
    cycle_start: float
    n: int
    brake_q: float
    energy: dict | None = None


class RigidVentricle:
    """The coupled rigid-body simulator of one set-up, behind the physics interface.

    Args:
        params: the ventricle (the MJCF is built from it).
        mode: ``"two-way"`` (physical circuit, fluid load) or ``"one-way"``.
        control_dt: control step (s), a whole number of physics steps.
        physics_dt: physics step (s).
        config: rigid-body numbers the paper does not give (masses, damping, compliance).
        tcpa_force: ``"stroke"`` or ``"force"`` (TCPA only; see the module docstring).
        tcpa_action: ``"duty"`` or ``"current"`` (as :class:`~softventricle.models.physics.ReducedPhysics`).
        I_max: largest current (A) with ``tcpa_action="current"``.
        energy_books: keep the two-way work books of :meth:`energy` (off by default: they cost
            about 0.2 µs per physics step).

    Raises:
        ValueError: naming the argument or parameter, before the model compiles.
    """

    backend = "rigid"

    def __init__(
        self,
        params: VentricleParams,
        mode: str = "two-way",
        control_dt: float = SAMPLE_DT,
        physics_dt: float = 1e-3,
        config: mjcf.RigidConfig | None = None,
        tcpa_force: str = "stroke",
        tcpa_action: str = "duty",
        I_max: float = 0.6,
        energy_books: bool = False,
    ) -> None:
        if mode not in MODES:
            raise ValueError(f"mode={mode!r} is not valid; valid: {', '.join(MODES)}")
        if tcpa_force not in TCPA_FORCE_MODELS:
            raise ValueError(f"tcpa_force={tcpa_force!r} is not valid; valid: {', '.join(TCPA_FORCE_MODELS)}")
        if tcpa_action not in TCPA_ACTIONS:
            raise ValueError(f"tcpa_action={tcpa_action!r} is not valid; valid: {', '.join(TCPA_ACTIONS)}")
        if not (math.isfinite(I_max) and I_max > 0):
            raise ValueError(f"I_max={I_max} is out of range: must be > 0 A")
        mjcf.check_physics_dt(physics_dt)
        self.n_sub = check_control_step(control_dt, physics_dt)
        self.params, self.mode, self.tcpa_force, self.tcpa_action = params, mode, tcpa_force, tcpa_action
        self.control_dt, self.dt = float(control_dt), float(physics_dt)
        self.config = config or mjcf.RigidConfig()
        c = awk3.coefficients(params)
        self.c = c
        self.kind = params.kind
        self.two_way = mode == "two-way"
        self.energy_books = bool(energy_books) and self.two_way
        if isinstance(params.actuator, TCPAActuator):
            a = params.actuator
            self.I_supply, self.I_ref, self.I_max = a.I, a.I_ref, float(I_max)
            self.action_range = (0.0, 1.0) if tcpa_action == "duty" else (0.0, float(I_max))
            self.R_heater = a.phi_M * a.R_heater
            self._check_tcpa()
        else:
            self.action_range = (-1.0, 1.0)
        self.model = mjcf.build_model(params, self.config, physics_dt, two_way=self.two_way)
        self.data = mujoco.MjData(self.model)
        self._warning_numbers = memoryview(self.data.warning.number)  # MuJoCo's counters, one live buffer
        m = self.model
        self.plate_qadr = int(m.jnt_qposadr[m.joint(mjcf.PLATE_JOINT).id])
        self.plate_dadr = int(m.jnt_dofadr[m.joint(mjcf.PLATE_JOINT).id])
        self.k_c = params.chamber.k_c
        self.k_ref = float(m.qpos_spring[self.plate_qadr])
        self.c_plate = float(m.dof_damping[self.plate_dadr])
        self.compliance = self.config.chamber_compliance
        if self.kind == "sea":
            self.motor_qadr = int(m.jnt_qposadr[m.joint(mjcf.MOTOR_JOINT).id])
            self.motor_dadr = int(m.jnt_dofadr[m.joint(mjcf.MOTOR_JOINT).id])
            self.motor_act = int(m.actuator(mjcf.MOTOR_ACTUATOR).id)
            self.brake_id = int(m.equality(mjcf.BRAKE).id)
            self._brake_q = memoryview(m.eq_data[self.brake_id])  # the lock's target position (m)
            self.muscle_acts: list[int] = []
        else:
            self.motor_qadr = -1
            self.muscle_acts = [int(m.actuator(mjcf.TCPA_ACTUATOR.format(i)).id) for i in range(params.actuator.phi_M)]
        self.fluid_area = params.chamber.A_c * units.PA_PER_MMHG  # N per mmHg on the plate
        d = self.data
        self._qpos, self._qvel = memoryview(d.qpos), memoryview(d.qvel)
        self._qfrc, self._ctrl = memoryview(d.qfrc_applied), memoryview(d.ctrl)
        self._f_act, self._f_spring = memoryview(d.qfrc_actuator), memoryview(d.qfrc_spring)
        self._f_bias, self._f_grav = memoryview(d.qfrc_bias), memoryview(d.qfrc_gravcomp)
        self.reset()

    # ------------------------------------------------------------------ set-up

    def _check_tcpa(self) -> None:
        a = self.params.actuator
        m = a.muscle
        self.k1 = self.params.k_par
        self.d_ed = float(actuation.tcpa_delta_ED(a.F_ext, self.params.chamber.k_c, a.phi_M, m.k_p))
        c = self.c
        # the activation law a(θ) of the module docstring as a = max(0, (k1·s + F_ext)/(n0 − n1·s)),
        # s = (θ − θ_on)·ds − d_ed for θ > θ_on, else −d_ed; the "force" model is a = (θ − θ_on)/span
        theta_on, span = float(c.theta_ed), float(c.theta_es - c.theta_ed)
        if self.tcpa_force == "force":
            self._muscle_law = (theta_on, float(c.u_on) / span, 0.0, 1.0, 0.0, 1.0, 0.0)
        else:
            self._muscle_law = (theta_on, float(c.dx) / span, self.d_ed, float(self.k1), float(a.F_ext),
                                float(a.phi_M) * float(m.F_M0_N), float(a.phi_M) * float(m.k_t))
        i_max = self.I_supply if self.tcpa_action == "duty" else self.I_max
        s_max = float(self.c.dx1) * max(1.0, (i_max / a.I_ref) ** 2) - self.d_ed
        if not m.F_M0_N - m.k_t * s_max > 0:
            raise ValueError(
                f"F_M0={m.F_M0_N} N is too small for k_t={m.k_t:.4g} N/m: the muscle force vanishes before "
                f"end-systole (k_t·δ_ES ≥ F_M0)"
            )

    # ------------------------------------------------------------------ state

    def reset(self, seed: int | None = None) -> None:
        """Back to the rest state, exactly: plate at ED rest, motor home and locked, actuator off.

        Every MuJoCo buffer (warm start included) is cleared so a reset run repeats bit for
        bit. The model is deterministic; ``seed`` is accepted for the common interface.
        """
        m, d = self.model, self.data
        mujoco.mj_resetData(m, d)
        c = self.c
        self.P, self.V = float(awk3.rest_pressure(c)), float(c.V_rest)
        self.theta = float(c.theta_on * c.u_on) if self.kind == "tcpa" else 0.0
        self.systole, self.action = False, 0.0
        self.x_offset, self.t_release, self.t_switch, self.cycle_start = 0.0, 1.0, 0.0, 0.0
        self.n = 0
        self._energy = dict.fromkeys(ENERGY_TERMS, 0.0) if self.energy_books else None
        if self.kind == "sea":
            self._lock(0.0)
        else:
            self._set_muscles()
        mujoco.mj_forward(m, d)

    def get_state(self) -> RigidState:
        """A snapshot that :meth:`set_state` restores exactly."""
        spec = mujoco.mjtState.mjSTATE_INTEGRATION
        buf = np.empty(mujoco.mj_stateSize(self.model, spec))
        mujoco.mj_getState(self.model, self.data, buf, spec)
        brake = float(self.model.eq_data[self.brake_id, 0]) if self.kind == "sea" else 0.0
        return RigidState(buf, self.P, self.V, self.theta, self.systole, self.action, self.x_offset, self.t_release,
                          self.t_switch, self.cycle_start, self.n, brake,
                          None if self._energy is None else dict(self._energy))

    def set_state(self, state: RigidState) -> None:
        """Restore a snapshot from :meth:`get_state` (MuJoCo, hydraulics, actuator and clocks)."""
        if not isinstance(state, RigidState):
            raise ValueError(f"state={state!r} is not a RigidState")
        mujoco.mj_setState(self.model, self.data, state.mj, mujoco.mjtState.mjSTATE_INTEGRATION)
        self.P, self.V, self.theta = state.P, state.V, state.theta
        self.systole, self.action = state.systole, state.action
        self.x_offset, self.t_release, self.t_switch = state.x_offset, state.t_release, state.t_switch
        self.cycle_start, self.n = state.cycle_start, state.n
        if self.energy_books:
            self._energy = dict(state.energy) if state.energy is not None else dict.fromkeys(ENERGY_TERMS, 0.0)
        if self.kind == "sea":
            self.model.eq_data[self.brake_id, 0] = state.brake_q
        mujoco.mj_forward(self.model, self.data)

    @property
    def time(self) -> float:
        """Simulated time (s)."""
        return self.n * self.dt

    @property
    def plate_position(self) -> float:
        """Plate compression from its end-diastolic rest (m)."""
        return self._qpos[self.plate_qadr]

    @property
    def plate_velocity(self) -> float:
        """Plate compression rate (m/s)."""
        return self._qvel[self.plate_dadr]

    @property
    def motor_position(self) -> float:
        """SEA motor position x_act from its ED position (m); 0 for TCPAs."""
        return self._qpos[self.motor_qadr] if self.kind == "sea" else 0.0

    @property
    def thermal_state(self) -> float:
        """TCPA thermal state θ (1); 0 for the SEA."""
        return self.theta

    @property
    def activation(self) -> float:
        """TCPA muscle activation a (1) now; 0 for the SEA."""
        return float(self.data.ctrl[self.muscle_acts[0]]) if self.muscle_acts else 0.0

    def energy(self) -> dict[str, float]:
        """Work accumulated since the last reset (J), two-way, with ``energy_books=True``.

        ``actuator``: done on the plate by the actuator; ``damper``: dissipated by the plate's
        dashpot; ``stroke``: delivered to the fluid, −∫P dV.

        Raises:
            ValueError: when the books are off (the default; like MuJoCo's energy flag, they cost
                time on every step) or the coupling is one-way.
        """
        if self._energy is None:
            raise ValueError(f"energy_books={self.energy_books} with mode={self.mode!r}: the energy books are kept "
                             "only two-way with energy_books=True")
        return dict(self._energy)

    # ------------------------------------------------------------------ actuator

    def _lock(self, q: float) -> None:
        """Lock the SEA motor at q (m): PWM off, lead screw self-locking."""
        self.model.eq_data[self.brake_id, 0] = q
        self.data.eq_active[self.brake_id] = 1
        self.data.ctrl[self.motor_act] = 0.0

    def _heating_input(self) -> float:
        if self.tcpa_action == "duty":
            return self.action * (self.I_supply / self.I_ref) ** 2
        return (self.action / self.I_ref) ** 2

    def _activation(self, theta: float) -> float:
        """TCPA muscle activation a (1) at the thermal state θ (the hot loops inline this)."""
        theta_on, ds, d_ed, k1, F_ext, n0, n1 = self._muscle_law
        s = (theta - theta_on) * ds - d_ed if theta > theta_on else -d_ed  # shortening from free length (m)
        a = (k1 * s + F_ext) / (n0 - n1 * s)
        return a if a > 0.0 else 0.0

    def _set_muscles(self) -> None:
        a = self._activation(self.theta)
        ctrl = self._ctrl
        for j in self.muscle_acts:
            ctrl[j] = a

    def _switch(self, action: float) -> None:
        """Hold the new action; switch the circuit and the SEA motor mode as the actuator says."""
        if self.kind == "sea":
            systole = True if action > 0.0 else False if action < 0.0 else self.systole
            d = self.data
            if action > 0.0:
                d.eq_active[self.brake_id] = 0
                d.ctrl[self.motor_act] = action * float(self.c.v_free)
            elif action != self.action or d.eq_active[self.brake_id] == 0:
                self._lock(min(max(self.motor_position, 0.0), float(self.c.x_stop)))
        else:
            systole = action > 0.0
        if systole != self.systole:
            t = self.time
            if systole:
                self.cycle_start = t
            elif self.kind == "sea":
                _, self.x_offset, self.t_release = awk3.sea_release(self.P, self.V, self.motor_position, self.c)
                self.t_switch = t
            self.systole = systole
        self.action = action

    # ------------------------------------------------------------------ stepping

    def step(self, action: float) -> None:
        """Hold ``action`` for one control step (``n_sub`` coupled physics steps).

        Raises:
            ValueError: for a non-finite or out-of-range action, or when the state leaves its
                physical range (non-finite, V < 0, |P| > 1e4 mmHg, any of MuJoCo's
                :data:`PHYSICS_WARNINGS`); the simulator must then be reset.
        """
        lo, hi = self.action_range
        action = check_action(action, lo, hi)
        self._switch(action)
        counters = self._warning_numbers.tobytes()  # a cheap snapshot; counted only if it changes
        if self.two_way:
            self._run_two_way(self.n_sub)
        else:
            self._run_one_way(self.n_sub)
        self.n += self.n_sub
        now = self._warning_numbers.tobytes()
        raised = now != counters and self._warning_count(now) > self._warning_count(counters)
        new = self._new_warnings() if raised else []
        P, V = self.P, self.V
        if new or not (math.isfinite(P) and math.isfinite(V) and V >= 0.0 and abs(P) <= P_LIMIT_MMHG
                       and all(math.isfinite(x) for x in self._qpos)):
            said = f", MuJoCo: {', '.join(new)}" if new else ""
            raise ValueError(f"rigid-body state left its physical range at t={self.time:.4g} s (P={P:.4g} mmHg, "
                             f"V={V:.4g} mL{said}): check the stiffnesses, masses and physics_dt")

    def _warning_count(self, counters: bytes) -> int:
        """The sum of the :data:`PHYSICS_WARNINGS` counters in a snapshot of MuJoCo's counter buffer."""
        numbers = np.frombuffer(counters, dtype=np.dtype(self._warning_numbers.format))
        return int(sum(numbers[int(w)] for w in PHYSICS_WARNINGS))

    def _new_warnings(self) -> list[str]:
        """The names of the :data:`PHYSICS_WARNINGS` MuJoCo has raised since the last reset (on failure)."""
        return [name for w, name in PHYSICS_WARNINGS.items() if self._warning_numbers[int(w)] > 0]

    def _thermal_factors(self) -> tuple[float, float]:
        """Exact per-step update θ ← u + (θ − u)·f of the thermal state (TCPA)."""
        c = self.c
        if self.action > 0.0:
            return self._heating_input(), math.exp(-self.dt / float(c.tau_h))
        return 0.0, math.exp(-self.dt / float(c.tau_c))

    def _run_one_way(self, n: int) -> None:
        """N physics steps without fluid load: the AWK3 hydraulics with x_drive = q."""
        c, m, d, dt = self.c, self.model, self.data, self.dt
        qpos, qvel, iq, iv = self._qpos, self._qvel, self.plate_qadr, self.plate_dadr
        sea, tcpa = self.kind == "sea", self.kind == "tcpa"
        retract = sea and self.action < 0.0
        speed = -self.action * float(c.v_free) * dt
        u, f = self._thermal_factors() if tcpa else (0.0, 1.0)
        th_on, ds, d_ed, k1, F_ext, n0, n1 = self._muscle_law if tcpa else (0.0,) * 7
        ctrl, acts = self._ctrl, self.muscle_acts
        a_held = ctrl[acts[0]] if tcpa else 0.0
        rates_sys, rates_dia, offset = awk3.hydraulic_rates_systole, awk3.hydraulic_rates_diastole, awk3.release_offset
        P, V, theta, t = self.P, self.V, self.theta, self.time
        for _ in range(n):
            q, v = qpos[iq], qvel[iv]
            if self.systole:
                dP, dV = rates_sys(P, V, q, c, maximum=max)[:2]
            else:
                off, doff = offset(self.x_offset, self.t_release, t - self.t_switch)
                dP, dV = rates_dia(P, V, q - off, v + doff, c, maximum=max)[:2]
            if tcpa:  # self._activation(theta), inlined
                sh = (theta - th_on) * ds - d_ed if theta > th_on else -d_ed
                a = (k1 * sh + F_ext) / (n0 - n1 * sh)
                if a < 0.0:
                    a = 0.0
                if a != a_held:
                    for j in acts:
                        ctrl[j] = a
                    a_held = a
                theta = u + (theta - u) * f
            elif retract:
                self._retract(speed)
            mujoco.mj_step(m, d)
            P += dt * dP
            V += dt * dV
            t += dt
        self.P, self.V, self.theta = P, V, theta

    def _retract(self, speed: float) -> None:
        """Move the SEA lead-screw lock towards home by ``speed`` (m per physics step)."""
        lock = self._brake_q[0] - speed
        self._brake_q[0] = lock if lock > 0.0 else 0.0

    def _run_two_way(self, n: int) -> None:
        """N physics steps of the physical circuit (fluid load on the plate)."""
        c, m, d, dt = self.c, self.model, self.data, self.dt
        qpos, qvel, qfrc, iq, iv = self._qpos, self._qvel, self._qfrc, self.plate_qadr, self.plate_dadr
        f_act, f_spring, f_bias, f_grav = self._f_act, self._f_spring, self._f_bias, self._f_grav
        sea, tcpa = self.kind == "sea", self.kind == "tcpa"
        retract = sea and self.action < 0.0
        speed = -self.action * float(c.v_free) * dt
        u, f = self._thermal_factors() if tcpa else (0.0, 1.0)
        P_th, inv_R2, P_ref, inv_R4 = float(c.P_th), 1.0 / float(c.R2), float(c.P_ref), 1.0 / float(c.R4)
        mlpm, inv_C = float(c.ml_per_m), 1.0 / self.compliance
        area, k_c, k_ref, c_plate = self.fluid_area, self.k_c, self.k_ref, self.c_plate
        j_per, books = units.J_PER_MMHG_ML, self._energy is not None
        w_act, w_damp, w_stroke = (self._energy[k] for k in ENERGY_TERMS) if books else (0.0, 0.0, 0.0)
        th_on, ds, d_ed, k1, F_ext, n0, n1 = self._muscle_law if tcpa else (0.0,) * 7
        ctrl, acts = self._ctrl, self.muscle_acts
        a_held = ctrl[acts[0]] if tcpa else 0.0
        P, V, theta = self.P, self.V, self.theta
        for _ in range(n):
            q = qpos[iq]
            Q = (P - P_th) * inv_R2 if P > P_th else (P - P_ref) * inv_R4 if P < P_ref else 0.0  # Q_out − Q_in
            qfrc[iv] = -area * P
            if tcpa:  # self._activation(theta), inlined
                sh = (theta - th_on) * ds - d_ed if theta > th_on else -d_ed
                a = (k1 * sh + F_ext) / (n0 - n1 * sh)
                if a < 0.0:
                    a = 0.0
                if a != a_held:
                    for j in acts:
                        ctrl[j] = a
                    a_held = a
                theta = u + (theta - u) * f
            elif retract:
                self._retract(speed)
            mujoco.mj_step(m, d)
            dq = qpos[iq] - q
            if books:
                # the actuator's force on the plate at the start of the step: everything but the
                # joint's own spring (the chamber), its dashpot and the fluid
                F = f_act[iv] + f_spring[iv] + k_c * (q - k_ref) - f_bias[iv] + f_grav[iv]
                w_act += F * dq
                w_damp += c_plate * qvel[iv] * dq
                w_stroke += P * Q * dt * j_per
            P += (mlpm * dq - dt * Q) * inv_C
            V -= dt * Q
        self.P, self.V, self.theta = P, V, theta
        if books:
            self._energy = dict(zip(ENERGY_TERMS, (w_act, w_damp, w_stroke), strict=True))

    # ------------------------------------------------------------------ read-outs

    def readouts(self) -> dict[str, float]:
        """Named quantities at the current state (units in physics.READOUT_UNITS)."""
        c = self.c
        q, v = self.plate_position, self.plate_velocity
        Q_in, Q_out = awk3.valve_flows(self.P, c, maximum=max)
        if self.two_way:
            iv = self.plate_dadr
            F = self._f_act[iv] + self._f_spring[iv] + self.k_c * (q - self.k_ref) - self._f_bias[iv] \
                + self._f_grav[iv]
            P_wall = units.force_to_mmhg(F - self.k_c * q, self.params.chamber.A_c)
        else:
            off = 0.0 if self.systole else awk3.release_offset(self.x_offset, self.t_release,
                                                               self.time - self.t_switch)[0]
            P_wall = float(awk3.wall_pressure(q - off, self.V, c))
        if self.kind == "sea":
            z, dz = self.motor_position, float(self.data.qvel[self.motor_dadr])
            power = max(0.0, float(self.data.actuator_force[self.motor_act]) * dz)
        else:
            current = self.I_supply if self.tcpa_action == "duty" else self.action
            duty = self.action if self.tcpa_action == "duty" else float(self.action > 0.0)
            power = duty * current**2 * self.R_heater
            z = 0.0
        return {
            "t": self.time,
            "P": self.P,
            "V": self.V,
            "Q_in": Q_in,
            "Q_out": Q_out,
            "P_act": max(P_wall, 0.0),
            "P_recoil": min(P_wall, 0.0),
            "plate_position": q,
            "plate_velocity": v,
            "motor_position": z,
            "thermal_state": self.theta,
            "systole": float(self.systole),
            "cycle_time": self.time - self.cycle_start,
            "action": self.action,
            "power": power,
        }


# --------------------------------------------------------------------------- whole cycles


def run_cycle(sim, protocol, record: bool = False) -> list[dict[str, float]] | None:
    """One cycle of ``protocol`` (a controller with ``n_cycle`` control steps) on any physics.

    With ``record`` returns the read-outs before every control step and after the last.
    """
    rows: list[dict[str, float]] | None = [] if record else None
    for _ in range(protocol.steps_per_cycle):
        r = sim.readouts()
        if rows is not None:
            rows.append(r)
        sim.step(protocol(r))
    if rows is not None:
        rows.append(sim.readouts())
    return rows


def trace_from_readouts(rows: list[dict[str, float]], c: awk3.Coefficients, cycles: int, err: float) -> CycleTrace:
    """A :class:`CycleTrace` of one recorded cycle; dP/dt by finite differences of the samples.

    ``z`` holds the motor position (SEA, m) or the thermal state θ (TCPA, 1).
    """
    def col(k: str) -> np.ndarray:
        return np.array([r[k] for r in rows], dtype=float)

    t = col("t") - rows[0]["t"]
    P = col("P")
    z = col("motor_position") if c.kind == "sea" else col("thermal_state")
    return trace_from_samples(c, t, P, col("V"), z, np.gradient(P, t), col("P_act") + col("P_recoil"),
                              col("Q_in"), col("Q_out"), cycles, err)


def plate_trace(rows: list[dict[str, float]]) -> dict[str, np.ndarray]:
    """Mechanical channels of recorded read-outs: t (s), plate q (m), v (m/s), z (motor m or θ)."""
    t0 = rows[0]["t"]
    z = "motor_position" if any(r["motor_position"] for r in rows) else "thermal_state"
    return {"t": np.array([r["t"] - t0 for r in rows]), "q": np.array([r["plate_position"] for r in rows]),
            "v": np.array([r["plate_velocity"] for r in rows]), "z": np.array([r[z] for r in rows])}


MAX_STEPS_PER_CYCLE = 300_000
"""Work budget of :func:`simulate_rigid`: physics steps per cycle (a 300 s cycle at 1 ms, about
1.5 s of wall time per cycle; the paper's 30 s cycle takes 30,000)."""


class _FillSteps:
    """The damping of the rigid model's fill steps (:func:`~softventricle.models.solvers.fill_deficit`).

    A step is taken only from a cycle whose pressure has settled to within half the deficit
    (a transient still in the lowest pressure would misplace it), and its size halves each time
    the deficit changes sign: the plate's dashpot delays the pressure's response to volume and
    its limits make the lowest pressure jump a little, and a full Newton step would swing about
    the limit for ever.
    """

    def __init__(self) -> None:
        self.last, self.factor = 0.0, 1.0

    def volume(self, deficit: float, dP: float, E: float, V: float, V_rest: float, tol: float) -> float:
        """The volume (mL) to add for a deficit (mmHg), a cycle's pressure change dP and elastance E; 0 for none."""
        if abs(deficit) <= tol or abs(dP) > 0.5 * abs(deficit):
            return 0.0
        if self.last * deficit < 0.0:
            self.factor *= 0.5
        self.last = deficit
        dV = max(self.factor * deficit / E, min(0.0, V_rest - V))  # never below the rest volume
        return dV if abs(E * dV) > tol else 0.0


class _Filler:
    """Tops a cycle that ejected nothing up to its periodic volume (:func:`.solvers.fill_deficit`).

    The deficit of the lowest pressure below P_ref becomes a volume through the chamber's
    elastance: one-way the wall's, k_c/A_c² (the pressure moves with it); two-way the fluid
    node's compliance C in series with the plate on its stiffest springs, C + A_c²/k (the
    volume enters the node, raising P by ΔV/C, and the plate then yields). Unlike the reduced
    solvers, which solve the shut-valve cycle for the limit in one step, the steps here are
    damped (:class:`_FillSteps`).
    """

    def __init__(self, sim: RigidVentricle, tol: float) -> None:
        self.sim, self.tol = sim, tol
        self.topped = False
        self.steps = _FillSteps()
        self.blind, self.creep = False, []  # see __call__: a refill the samples do not show
        c = sim.c
        self.E_wall = float(c.K / c.ml_per_m)
        if sim.two_way:
            k = sum(mjcf.plate_stiffnesses(sim.params).values())
            self.E = 1.0 / (sim.compliance + float(c.ml_per_m) * sim.params.chamber.A_c * units.PA_PER_MMHG / k)
        else:
            self.E = self.E_wall

    def __call__(self, rows: list[dict[str, float]], P0: float) -> bool:
        """Take a step from one recorded cycle that began at pressure P0; returns whether it did."""
        sim, tol = self.sim, self.tol
        t = np.array([r["t"] for r in rows])
        P = np.array([r["P"] for r in rows])
        deficit = fill_deficit(t, P, np.array([r["Q_out"] for r in rows]), float(sim.c.P_ref), tol)
        dV = self.steps.volume(deficit, sim.P - P0, self.E, sim.V, float(sim.c.V_rest), tol)
        if dV < 0.0 and (self.blind or (self.steps.last <= 0.0 and sim.V - rows[0]["V"] > 1e-3 * tol)):
            # overfull by the samples, yet the cycle drew fluid in: the pressure dipped below P_ref
            # between two samples. Take nothing back from then on (every fuller volume is periodic
            # too); the refill creeps up to its limit, extrapolated along its geometric approach
            self.blind, dV = True, self._extrapolated(sim.V)
        if dV == 0.0:
            return False
        sim.V += dV
        sim.P += dV / sim.compliance if sim.two_way else self.E_wall * dV
        self.topped = True
        return True

    def _extrapolated(self, V: float) -> float:
        """The volume (mL) left of a creeping refill, Aitken's Δ² on three cycles' end volumes; 0 before."""
        self.creep.append(V)
        if len(self.creep) < 3:
            return 0.0
        v0, v1, v2 = self.creep
        self.creep = []
        r = (v2 - v1) / (v1 - v0) if v1 > v0 else 0.0
        return (v2 - v1) * r / (1.0 - r) if 0.0 < r < 0.995 else 0.0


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
    energy_books: bool = False,
):
    """Periodic cycle of the rigid-body model under the paper's protocol, like ``simulate``.

    The protocol (:class:`~softventricle.controllers.open_loop.PaperProtocol`) drives the
    physics interface at a 10 ms control step.

    Args:
        params: the ventricle.
        mode: ``"two-way"`` or ``"one-way"``.
        cycles: cycles to run (the last is reported); None iterates until P (mmHg) and V (mL)
            repeat over a cycle within ``tol`` (at most ``max_cycles``), then reports one more.
        physics_dt: physics step (s).
        tol: periodicity tolerance for ``cycles=None``.
        max_cycles: cap for ``cycles=None``.
        config: rigid-body numbers (masses, damping, contact, compliance); illustrative defaults.
        tcpa_force: ``"stroke"`` or ``"force"`` (TCPA).
        return_sim: also return the simulator (at the end of the reported cycle) and the rows.
        energy_books: keep the simulator's two-way work books for the reported cycle.

    Returns:
        A :class:`~softventricle.models.simulate.CycleResult` with ``solver="rigid-<mode>"`` (and
        with ``return_sim`` a tuple ``(result, sim, rows)``).

    Raises:
        ValueError: naming the argument or parameter, before the model compiles; or when no
            periodic state is reached within ``max_cycles`` or the state leaves its range.
    """
    from softventricle.controllers.open_loop import PaperProtocol

    if cycles is not None and (isinstance(cycles, bool) or not isinstance(cycles, int) or not 1 <= cycles <= 10_000):
        raise ValueError(f"cycles={cycles!r} is out of range: must be a whole number in [1, 10000] (or None)")
    if isinstance(max_cycles, bool) or not (isinstance(max_cycles, int) and 1 <= max_cycles <= 10_000):
        raise ValueError(f"max_cycles={max_cycles!r} is out of range: must be a whole number in [1, 10000]")
    if not (isinstance(tol, int | float) and math.isfinite(tol) and tol > 0):
        raise ValueError(f"tol={tol!r} is out of range: must be a finite number > 0")
    mjcf.check_physics_dt(physics_dt)
    steps = params.protocol.t_cycle / physics_dt
    if steps > MAX_STEPS_PER_CYCLE:
        raise ValueError(f"t_cycle={params.protocol.t_cycle:g} s is out of range for the rigid-body model at "
                         f"physics_dt={physics_dt:g} s: a cycle would take {steps:.3g} physics steps, more than its "
                         f"budget of {MAX_STEPS_PER_CYCLE:.0e}; valid: t_cycle ≤ "
                         f"{MAX_STEPS_PER_CYCLE * physics_dt:g} s")
    sim = RigidVentricle(params, mode=mode, control_dt=SAMPLE_DT, physics_dt=physics_dt, config=config,
                         tcpa_force=tcpa_force, energy_books=energy_books)
    protocol = PaperProtocol(params, SAMPLE_DT)
    n = 0
    if cycles is None:
        err = math.inf
        fill, sampled = _Filler(sim, tol), False
        while n < max_cycles:
            P0, V0 = sim.P, sim.V
            rows = run_cycle(sim, protocol, record=sampled)
            n += 1
            err = max(abs(sim.P - P0), abs(sim.V - V0))
            step = fill(rows, P0) if sampled else False
            if not step and err < tol:
                break
            # as the reduced solvers: after a cycle that filled the chamber, or a top-up, the next
            # cycle is recorded to look for a fill deficit (or surplus)
            sampled = n >= 2 and (sim.V - V0 > tol or fill.topped)
        else:
            raise ValueError(f"max_cycles={max_cycles} is too few: no periodic state (last change {err:.3g} mmHg/mL)")
    else:
        for _ in range(cycles - 1):
            run_cycle(sim, protocol)
            n += 1
    P0, V0 = sim.P, sim.V
    if sim.energy_books:  # the books of the reported cycle alone
        sim._energy = dict.fromkeys(ENERGY_TERMS, 0.0)
    rows = run_cycle(sim, protocol, record=True)
    n += 1
    err = max(abs(sim.P - P0), abs(sim.V - V0))
    trace = trace_from_readouts(rows, sim.c, n, err)
    result = CycleResult(params, trace, compute_metrics(trace), f"rigid-{mode}")
    return (result, sim, rows) if return_sim else result
