"""The rigid-body model: MuJoCo mechanics coupled each physics step to the AWK3 circuit.

:class:`RigidVentricle` implements the physics interface of :mod:`softventricle.models.physics`
(``reset``, ``step(action)``, ``get_state``/``set_state``, ``readouts``) on a MuJoCo model
built from the same parameters (:mod:`softventricle.models.physics.mjcf`).

**One pump, two fidelities.** The fluid *is* the reduced model's AWK3 circuit: Eq. 7 in
systole, Eq. 13 in diastole, the same passive valves (Eqs. 6, 12), the same Eq. E7 release and
the same switch that follows the actuator (:func:`~softventricle.models.physics.awk3.scalar_circuit`),
driven by the plate's compression q in place of the reduced model's x_drive. The rigid model
adds mechanics, each a named effect that can be switched off (:data:`EFFECTS`):

``"push_back"`` — the fluid's load on the plate. The chamber spring k_c sits between the plate
and the fluid's face x_p = (V_rest − V)/A_c (the joint spring k_c·q plus an applied k_c·x_p),
so the plate feels k_c·(q − x_p) = A_c·P_wall: k_c is counted once, and as fluid leaves, the
wall relaxes and the actuator's own compliance (k_s, k_t) lets the plate follow. The E7
release's offset stays in the circuit, out of the load. Off, the plate feels k_c·q alone and
q is the actuator's free compression (the reduced model's x_drive): the stiff-actuator limit.

``"inertia"`` — the plate's, the dead weight's and the SEA carriage's masses (and the plate's
structural damping, a fixed ratio of critical). Off, every mass is divided by
:data:`QUASI_STATIC_REFINE`² and the physics step by :data:`QUASI_STATIC_REFINE` (the weight's
gravity scaled to keep F_ext), so every mechanical ω·dt and contact penetration is unchanged
and the inertial forces are 1/16 of the full model's.

``"contact"`` — the soft contacts of the SEA: the carriage meeting its end stop (a joint
limit the servo pushes into), the lead-screw lock (a joint equality) and the plate's rest
(x_c ≥ 0 of Eq. 18). Off, each is ideal: the carriage and the plate are projected back onto
the limit after every step they would pass it, and the lock holds the carriage exactly.

``mode`` is shorthand: ``"two-way"`` is every effect, ``"one-way"`` every effect but the
push-back (the reduced model's quasi-static limit, tested).

One physics step (explicit coupling, first order): read q, v; the circuit's rates at (P, V)
with x_drive = q (systole) or q minus the E7 offset (diastole); the push-back load; the
controls (SEA motor or brake, TCPA muscle activation from the thermal state); ``mj_step``;
P, V advanced by dt times the rates. The hot loop runs on plain floats read through
memoryviews (no numpy per step, no ``mjcb_control``, which is a process-global). Each
instance owns its MjModel: the SEA brake target (``eq_data``) is per instance and part of the
saved state.

Actions as in :mod:`softventricle.models.physics`. The SEA motor: u > 0 is the velocity servo
of Appendix E's law (kv = F_stall/v_free, so v = v_free·(u − F/F_stall)) up to the end stop
(the joint range); u = 0 locks the lead screw where it is (a joint equality); u < 0 moves that
lock home at |u|·v_free (the screw is position-controlled, as in the reduced model).

TCPA activation (``tcpa_force``): each muscle's force is ``a·(F_M0 − k_t·s)`` (s its
shortening from free length). ``"stroke"`` (default) chooses a each step so that the
stiff-actuator static equilibrium is the reduced model's compression Δx·T (the paper's
assumption that the stroke follows the thermal response); ``"force"`` takes a = T (the force
follows it).

Energy (:meth:`RigidVentricle.energy`, with ``energy_books=True``) is kept in two books,
because Eq. 7 is not a passive port (its source drives Q + C1·dP/dt through R1 while the wall
moves with Q): the *mechanical* books (actuator work = work on the fluid's port + plate
damping + stop work + kinetic energy) and the *circuit's* own (source + switch terms = stroke
work + R1 and R3 dissipation + stored energy), each closing as an identity.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass

import mujoco
import numpy as np

from softventricle.models.physics import actuation, awk3, mjcf, units
from softventricle.models.physics.interface import (
    P_LIMIT_MMHG,
    TCPA_ACTIONS,
    PhysicalRangeError,
    check_action,
    check_control_step,
)
from softventricle.models.physics.metrics import compute_metrics
from softventricle.models.physics.parameters import TCPAActuator, VentricleParams
from softventricle.models.physics.protocols import PaperProtocol
from softventricle.models.physics.simulate import CycleResult
from softventricle.models.physics.solvers import CycleTrace, fill_deficit, trace_from_samples

MODES: tuple[str, ...] = ("two-way", "one-way")
"""Couplings: every mechanical effect (the fluid loads the plate), or all but the push-back."""

LOOPS: tuple[str, ...] = ("compiled", "python")
"""How the coupled physics steps run: compiled with ``mj_step`` called from compiled code
(:mod:`~softventricle.models.physics.rigid_loop`, the default) or the Python loop, the reference
(and the path of the work books and the ideal contacts, whatever ``loop`` says)."""

EFFECTS: tuple[str, ...] = ("inertia", "contact", "push_back")
"""The mechanical effects the rigid model adds to the reduced one, each switchable (module docstring)."""

MODE_EFFECTS: dict[str, tuple[str, ...]] = {"two-way": EFFECTS, "one-way": ("inertia", "contact")}
"""The effects each ``mode`` stands for."""

QUASI_STATIC_REFINE = 4
"""With inertia off: the physics step is divided by this and every mass by its square."""

TCPA_FORCE_MODELS: tuple[str, ...] = ("stroke", "force")
"""How the TCPA activation follows the thermal state (see the module docstring)."""

MECHANICAL_TERMS: tuple[str, ...] = ("actuator", "port", "damper", "stop", "kinetic")
"""The mechanical books (J): the actuator's work on the plate, the plate's work on the fluid's port
(through the chamber spring, k_c·(q − x_p)), the plate's structural damping, the work of the plate's
contact limits, and the change of the plate's (and dead weight's) kinetic energy."""

CIRCUIT_TERMS: tuple[str, ...] = ("source", "switch", "stroke", "R1", "R3", "stored")
"""The circuit's books (J): its source (Eq. 7: P_wall·(Q + C1·dP/dt); Eq. 13: P_wall·Q), the energy
the systole/diastole switches put into the storage, the stroke work −∫P dV, the dissipation in R1
(systole) and R3 (diastole), and the change of the stored energy (C1·P²/2 in systole,
C2·(P − P_wall)²/2 in diastole)."""

ENERGY_TERMS: tuple[str, ...] = MECHANICAL_TERMS + CIRCUIT_TERMS
"""Every term of :meth:`RigidVentricle.energy`."""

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


def check_effects(effects: Iterable[str] | None, mode: str | None) -> tuple[str, tuple[str, ...]]:
    """``(mode, effects)`` from either: ``effects`` (a subset of :data:`EFFECTS`) or ``mode``.

    With neither, two-way. With ``effects``, the mode is ``"two-way"`` when the push-back is
    among them, else ``"one-way"``.

    Raises:
        ValueError: naming an unknown mode or effect, or a mode that contradicts the effects.
    """
    if mode is not None and mode not in MODES:
        raise ValueError(f"mode={mode!r} is not valid; valid: {', '.join(MODES)}")
    if effects is None:
        mode = mode or "two-way"
        return mode, MODE_EFFECTS[mode]
    if isinstance(effects, str):
        raise ValueError(f"effects={effects!r} must be a collection of names (e.g. ('push_back',)); valid names: "
                         f"{', '.join(EFFECTS)}")
    chosen = tuple(effects)
    for name in chosen:
        if name not in EFFECTS:
            raise ValueError(f"effects: {name!r} is not a mechanical effect; valid: {', '.join(EFFECTS)}")
    chosen = tuple(e for e in EFFECTS if e in chosen)
    implied = "two-way" if "push_back" in chosen else "one-way"
    if mode is not None and mode != implied:
        raise ValueError(f"mode={mode!r} contradicts effects={chosen!r}: the push-back is what makes the coupling "
                         "two-way; give one of mode and effects")
    return implied, chosen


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
        mode: ``"two-way"`` (every mechanical effect) or ``"one-way"`` (all but the push-back);
            shorthand for ``effects`` (default two-way).
        control_dt: control step (s), a whole number of physics steps.
        physics_dt: physics step (s); with inertia off the model steps :data:`QUASI_STATIC_REFINE`
            times finer.
        config: rigid-body numbers the paper does not give (masses, damping, contact).
        tcpa_force: ``"stroke"`` or ``"force"`` (TCPA only; see the module docstring).
        tcpa_action: ``"duty"`` or ``"current"`` (as :class:`~softventricle.models.physics.ReducedPhysics`).
        I_max: largest current (A) with ``tcpa_action="current"``.
        energy_books: keep the work books of :meth:`energy` (off by default: they cost about
            1 µs per physics step).
        effects: the mechanical effects to include, a subset of :data:`EFFECTS` (instead of
            ``mode``); ``()`` is the quasi-static limit, which equals the reduced model.
        loop: ``"compiled"`` (default) or ``"python"``, one of :data:`LOOPS`: how the physics
            steps of a control step run. The two give the same state bit for bit; the compiled loop takes
            about a third of the Python loop's cost off a cycle. With the work books, without
            the contact effect, or where MuJoCo's shared library is not found beside its
            bindings (:func:`~softventricle.models.physics.rigid_loop.available`) the Python loop
            runs either way.

    Raises:
        ValueError: naming the argument or parameter, before the model compiles.
    """

    backend = "rigid"

    def __init__(
        self,
        params: VentricleParams,
        mode: str | None = None,
        control_dt: float = SAMPLE_DT,
        physics_dt: float = 1e-3,
        config: mjcf.RigidConfig | None = None,
        tcpa_force: str = "stroke",
        tcpa_action: str = "duty",
        I_max: float = 0.6,
        energy_books: bool = False,
        effects: Iterable[str] | None = None,
        loop: str = "compiled",
    ) -> None:
        self._init_args = dict(params=params, mode=mode, control_dt=control_dt, physics_dt=physics_dt, config=config,
                               tcpa_force=tcpa_force, tcpa_action=tcpa_action, I_max=I_max,
                               energy_books=energy_books, effects=None if effects is None else tuple(effects),
                               loop=loop)
        self.mode, self.effects = check_effects(effects, mode)
        if loop not in LOOPS:
            raise ValueError(f"loop={loop!r} is not valid; valid: {', '.join(LOOPS)}")
        self.loop = loop
        if tcpa_force not in TCPA_FORCE_MODELS:
            raise ValueError(f"tcpa_force={tcpa_force!r} is not valid; valid: {', '.join(TCPA_FORCE_MODELS)}")
        if tcpa_action not in TCPA_ACTIONS:
            raise ValueError(f"tcpa_action={tcpa_action!r} is not valid; valid: {', '.join(TCPA_ACTIONS)}")
        if not (math.isfinite(I_max) and I_max > 0):
            raise ValueError(f"I_max={I_max} is out of range: must be > 0 A")
        mjcf.check_physics_dt(physics_dt)
        check_control_step(control_dt, physics_dt)
        self.push_back = "push_back" in self.effects
        self.ideal_contact = "contact" not in self.effects
        refine = 1 if "inertia" in self.effects else QUASI_STATIC_REFINE
        self.mass_scale = 1.0 / refine**2
        self.n_sub = check_control_step(control_dt, physics_dt / refine)
        self.params, self.tcpa_force, self.tcpa_action = params, tcpa_force, tcpa_action
        self.control_dt, self.dt = float(control_dt), float(physics_dt) / refine
        self.config = config or mjcf.RigidConfig()
        c = awk3.coefficients(params)
        self.c = c
        self.kind = params.kind
        self.energy_books = bool(energy_books)
        self._law: tuple[float, ...] | None = None  # the TCPA muscles' activation law (_check_tcpa)
        if isinstance(params.actuator, TCPAActuator):
            a = params.actuator
            self.I_supply, self.I_ref, self.I_max = a.I, a.I_ref, float(I_max)
            self.action_range = (0.0, 1.0) if tcpa_action == "duty" else (0.0, float(I_max))
            self.R_heater = a.phi_M * a.R_heater
            self._check_tcpa()
        else:
            self.action_range = (-1.0, 1.0)
        self.model = mjcf.build_model(params, self.config, self.dt, mass_scale=self.mass_scale,
                                      ideal_contact=self.ideal_contact)
        self.data = mujoco.MjData(self.model)
        self._rates = awk3.scalar_circuit(c)
        self._bind()
        self.reset()

    def _bind(self) -> None:
        """Addresses and live views into this instance's MjModel and MjData."""
        m, d = self.model, self.data
        self._warning_numbers = memoryview(d.warning.number)  # MuJoCo's counters, one live buffer
        self.plate_qadr = int(m.jnt_qposadr[m.joint(mjcf.PLATE_JOINT).id])
        self.plate_dadr = int(m.jnt_dofadr[m.joint(mjcf.PLATE_JOINT).id])
        self.plate_range = tuple(float(x) for x in mjcf.plate_range(self.params, self.config))
        self.k_c = self.params.chamber.k_c
        self.k_ref = float(m.qpos_spring[self.plate_qadr])
        self.c_plate = float(m.dof_damping[self.plate_dadr])
        self.plate_moving_mass = float(m.body_subtreemass[m.body(mjcf.PLATE_BODY).id])
        if self.kind == "sea":
            self.motor_qadr = int(m.jnt_qposadr[m.joint(mjcf.MOTOR_JOINT).id])
            self.motor_dadr = int(m.jnt_dofadr[m.joint(mjcf.MOTOR_JOINT).id])
            self.motor_act = int(m.actuator(mjcf.MOTOR_ACTUATOR).id)
            self.brake_id = int(m.equality(mjcf.BRAKE).id)
            self._brake_q = memoryview(m.eq_data[self.brake_id])  # the lock's target position (m)
            self.muscle_acts: list[int] = []
        else:
            self.motor_qadr = -1
            self.muscle_acts = [int(m.actuator(mjcf.TCPA_ACTUATOR.format(i)).id)
                                for i in range(self.params.actuator.phi_M)]
        self._qpos, self._qvel = memoryview(d.qpos), memoryview(d.qvel)
        self._qfrc, self._ctrl = memoryview(d.qfrc_applied), memoryview(d.ctrl)
        self._f_act, self._f_spring = memoryview(d.qfrc_actuator), memoryview(d.qfrc_spring)
        self._f_bias, self._f_grav = memoryview(d.qfrc_bias), memoryview(d.qfrc_gravcomp)
        self._f_cons = memoryview(d.qfrc_constraint)
        self._compiled = None
        from softventricle.models.physics import rigid_loop

        # the Python loop for the work books, the ideal contacts, or no MuJoCo shared library found
        if self.loop == "compiled" and not (self.energy_books or self.ideal_contact) and rigid_loop.available():
            brake = m.eq_data[self.brake_id] if self.kind == "sea" else None
            self._compiled = rigid_loop.CoupledLoop(m, d, self.c, (self.plate_qadr, self.plate_dadr),
                                                    self.muscle_acts, brake, self._law)

    # ------------------------------------------------------------------ pickling

    def __getstate__(self) -> dict:
        """Plain data (the arguments and a full :class:`RigidState`): MuJoCo's buffers are rebuilt."""
        return {"args": self._init_args, "state": self.get_state()}

    def __setstate__(self, state: dict) -> None:
        """Rebuild from :meth:`__getstate__`'s data; the restored instance steps as the original would."""
        self.__init__(**state["args"])
        self.set_state(state["state"])

    # ------------------------------------------------------------------ set-up

    def _check_tcpa(self) -> None:
        a = self.params.actuator
        m = a.muscle
        self.k1 = self.params.k_par
        self.d_ed = float(actuation.tcpa_delta_ED(a.F_ext, self.params.chamber.k_c, a.phi_M, m.k_p))
        c = self.c
        theta_on, span = float(c.theta_ed), float(c.theta_es - c.theta_ed)
        if self.tcpa_force == "force":
            law = (theta_on, float(c.u_on) / span, 0.0, 1.0, 0.0, 1.0, 0.0)
        else:
            law = (theta_on, float(c.dx) / span, self.d_ed, float(self.k1), float(a.F_ext),
                   float(a.phi_M) * float(m.F_M0_N), float(a.phi_M) * float(m.k_t))
        self._law = law
        self._activation = lambda theta: actuation.tcpa_muscle_activation(theta, *law)  # a(θ), the Python loop's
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
        if self.kind == "sea":
            self._lock(0.0)
        else:
            self._set_muscles()
        mujoco.mj_forward(m, d)
        self.reset_energy()

    def reset_energy(self) -> None:
        """Start the work books of :meth:`energy` afresh from the present state (with ``energy_books``)."""
        if not self.energy_books:
            self._energy = None
            return
        self._energy = dict.fromkeys(ENERGY_TERMS, 0.0)
        self._energy["stored"] = -self._stored()  # mmHg·mL, the storage when the books start
        self._energy["kinetic"] = -self._kinetic()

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
        if self.kind == "sea":
            self.model.eq_data[self.brake_id, 0] = state.brake_q
        mujoco.mj_forward(self.model, self.data)
        if self.energy_books:
            if state.energy is None:
                self.reset_energy()
            else:
                self._energy = dict(state.energy)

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

    # ------------------------------------------------------------------ energy

    def _drive_offset(self) -> tuple[float, float]:
        """The E7 release's drive offset (m) and its rate (m/s) now (0 in systole)."""
        if self.systole or not self.x_offset:
            return 0.0, 0.0
        return awk3.release_offset(self.x_offset, self.t_release, self.time - self.t_switch)

    def _wall_pressure(self) -> float:
        """The circuit's P_wall (mmHg) now: Eq. 19/24's wall stress at the plate's compression."""
        off = self._drive_offset()[0]
        return self._rates(self.P, self.V, self.plate_position - off, 0.0, self.systole)[2]

    def _stored(self) -> float:
        """The circuit's stored energy now (mmHg·mL): C1·P²/2 in systole, C2·(P − P_wall)²/2 in diastole."""
        if self.systole:
            return 0.5 * float(self.c.C1) * self.P**2
        return 0.5 * float(self.c.C2) * (self.P - self._wall_pressure()) ** 2

    def _kinetic(self) -> float:
        """Kinetic energy of the plate and what it carries (J)."""
        return 0.5 * self.plate_moving_mass * self.plate_velocity**2

    def energy(self) -> dict[str, float]:
        """Work accumulated since the books started (J), with ``energy_books=True``.

        The mechanical books (:data:`MECHANICAL_TERMS`) close as
        ``actuator + stop = port + damper + kinetic`` and the circuit's (:data:`CIRCUIT_TERMS`)
        as ``source + switch = stroke + R1 + R3 + stored``, each to the explicit coupling's
        first-order error; over a periodic cycle ``kinetic`` and ``stored`` vanish.

        Raises:
            ValueError: when the books are off (the default; like MuJoCo's energy flag, they cost
                time on every step).
        """
        if self._energy is None:
            raise ValueError(f"energy_books={self.energy_books}: the energy books are kept only with energy_books=True")
        out = dict(self._energy)
        out["stored"] += self._stored()
        out["kinetic"] += self._kinetic()
        for k in CIRCUIT_TERMS:
            out[k] *= units.J_PER_MMHG_ML
        return out

    # ------------------------------------------------------------------ actuator

    def _lock(self, q: float) -> None:
        """Lock the SEA motor at q (m): PWM off, lead screw self-locking."""
        self.model.eq_data[self.brake_id, 0] = q
        self.data.eq_active[self.brake_id] = 0 if self.ideal_contact else 1
        self.data.ctrl[self.motor_act] = 0.0
        if self.ideal_contact:
            self._qpos[self.motor_qadr], self._qvel[self.motor_dadr] = q, 0.0

    def _locked(self) -> bool:
        """Whether the SEA's lead screw holds the carriage (the servo is off)."""
        return self.kind == "sea" and self.action <= 0.0

    def _heating_input(self) -> float:
        if self.tcpa_action == "duty":
            return self.action * (self.I_supply / self.I_ref) ** 2
        return (self.action / self.I_ref) ** 2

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
            elif action != self.action or self.action > 0.0:
                self._lock(min(max(self.motor_position, 0.0), float(self.c.x_stop)))
        else:
            systole = action > 0.0
        if systole != self.systole:
            books = self._energy is not None
            before = self._stored() if books else 0.0
            t = self.time
            if systole:
                self.cycle_start = t
            elif self.kind == "sea":
                _, self.x_offset, self.t_release = awk3.sea_release(self.P, self.V, self.motor_position, self.c)
                self.t_switch = t
            self.systole = systole
            if books:
                self._energy["switch"] += self._stored() - before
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
        self._run(self.n_sub)
        self.n += self.n_sub
        now = self._warning_numbers.tobytes()
        raised = now != counters and self._warning_count(now) > self._warning_count(counters)
        new = self._new_warnings() if raised else []
        P, V = self.P, self.V
        if new or not (math.isfinite(P) and math.isfinite(V) and V >= 0.0 and abs(P) <= P_LIMIT_MMHG
                       and all(math.isfinite(x) for x in self._qpos)):
            said = f", MuJoCo: {', '.join(new)}" if new else ""
            raise PhysicalRangeError(f"rigid-body state left its physical range at t={self.time:.4g} s "
                                     f"(P={P:.4g} mmHg, V={V:.4g} mL{said}): check the stiffnesses, masses and "
                                     "physics_dt")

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

    def _step_setup(self):
        """What every physics step of this control step shares (plain floats and bound functions)."""
        c = self.c
        tcpa = self.kind == "tcpa"
        u, f = self._thermal_factors() if tcpa else (0.0, 1.0)
        retract = self.kind == "sea" and self.action < 0.0
        speed = -self.action * float(c.v_free) * self.dt if retract else 0.0
        push = self.k_c * float(c.m_per_ml) if self.push_back else 0.0  # N per mL of fluid gone
        return tcpa, u, f, retract, speed, push

    def _run(self, n: int) -> None:
        """N coupled physics steps: the AWK3 circuit at the plate's compression, the push-back load.

        With the work books or the ideal contacts each step ends in :meth:`_after_step` (the
        slower path, about 1 µs more per step); otherwise the loop runs on plain floats alone.
        """
        m, d, dt = self.model, self.data, self.dt
        qpos, qvel, qfrc, iq, iv = self._qpos, self._qvel, self._qfrc, self.plate_qadr, self.plate_dadr
        tcpa, u, f, retract, speed, push = self._step_setup()
        if self._compiled is not None:
            self.P, self.V, self.theta = self._compiled.run(
                n, self.P, self.V, self.theta, self.time, dt, self.systole, self.x_offset, self.t_release,
                self.t_switch, tcpa, u, f, retract, speed, push)
            return
        rates, activation, offset = self._rates, self._activation if tcpa else None, awk3.release_offset
        extra = self._after_step if self._energy is not None or self.ideal_contact else None
        V_rest = float(self.c.V_rest)
        ctrl, acts = self._ctrl, self.muscle_acts
        a_held = ctrl[acts[0]] if tcpa else 0.0
        systole, x_off, t_rel, t_sw = self.systole, self.x_offset, self.t_release, self.t_switch
        P, V, theta, t = self.P, self.V, self.theta, self.time
        for _ in range(n):
            q = qpos[iq]
            if systole:
                dP, dV, P_wall = rates(P, V, q, 0.0, True)
            elif x_off and t - t_sw < t_rel:  # inside the E7 release
                off, doff = offset(x_off, t_rel, t - t_sw)
                dP, dV, P_wall = rates(P, V, q - off, qvel[iv] + doff, False)
            else:
                dP, dV, P_wall = rates(P, V, q, qvel[iv], False)
            if push:
                qfrc[iv] = push * (V_rest - V)  # k_c·x_p: the wall relaxed by the fluid that has left
            if tcpa:
                a = activation(theta)
                if a != a_held:
                    for j in acts:
                        ctrl[j] = a
                    a_held = a
                theta = u + (theta - u) * f
            elif retract:
                self._retract(speed)
            mujoco.mj_step(m, d)
            if extra is not None:
                extra(q, P, dP, dV, P_wall, push * (V_rest - V), systole, retract, speed)
            P += dt * dP
            V += dt * dV
            t += dt
        self.P, self.V, self.theta = P, V, theta

    def _after_step(self, q: float, P: float, dP: float, dV: float, P_wall: float, load: float, systole: bool,
                    retract: bool, speed: float) -> None:
        """The ideal contacts' projection and the work books, after one ``mj_step`` from plate position q (m).

        ``P`` (mmHg), ``dP``, ``dV`` and ``P_wall`` are the circuit's state and rates of the step,
        ``load`` the push-back applied over it (N).
        """
        qpos, qvel, iq, iv, dt = self._qpos, self._qvel, self.plate_qadr, self.plate_dadr, self.dt
        if self.ideal_contact:  # project onto the limits: no penetration, an inelastic stop
            lo, hi = self.plate_range
            if qpos[iq] < lo or qpos[iq] > hi:
                qpos[iq] = lo if qpos[iq] < lo else hi
                qvel[iv] = 0.0
            if self.kind == "sea":
                iqm, ivm = self.motor_qadr, self.motor_dadr
                if self._locked():
                    lock = self._brake_q[0]
                    qpos[iqm], qvel[ivm] = lock, (-speed / dt if retract and lock else 0.0)
                elif qpos[iqm] > float(self.c.x_stop):
                    qpos[iqm] = float(self.c.x_stop)
                    if qvel[ivm] > 0.0:
                        qvel[ivm] = 0.0
        books = self._energy
        if books is None:
            return
        dq, k_c, k_ref = qpos[iq] - q, self.k_c, self.k_ref
        # forces over the step, computed by mj_step at its start: the actuator's is everything on the
        # plate but the chamber spring (the joint's), its damping, the load and the limits
        books["actuator"] += (self._f_act[iv] + self._f_spring[iv] + k_c * (q - k_ref) - self._f_bias[iv]
                              + self._f_grav[iv]) * dq
        books["port"] += (k_c * (q - k_ref) - load) * dq
        books["damper"] += self.c_plate * qvel[iv] * dq
        books["stop"] += self._f_cons[iv] * dq
        Q = -dV
        books["stroke"] += P * Q * dt
        if systole:
            i = Q + float(self.c.C1) * dP  # the current through R1
            books["source"] += P_wall * i * dt
            books["R1"] += float(self.c.R1) * i * i * dt
        else:
            books["source"] += P_wall * Q * dt
            books["R3"] += (P - P_wall) ** 2 * float(self.c.G3) * dt

    def _retract(self, speed: float) -> None:
        """Move the SEA lead-screw lock towards home by ``speed`` (m per physics step)."""
        lock = self._brake_q[0] - speed
        self._brake_q[0] = lock if lock > 0.0 else 0.0

    # ------------------------------------------------------------------ read-outs

    def readouts(self) -> dict[str, float]:
        """Named quantities at the current state (units in physics.READOUT_UNITS)."""
        c = self.c
        q, v = self.plate_position, self.plate_velocity
        Q_in, Q_out = awk3.valve_flows(self.P, c, maximum=max)
        P_wall = self._wall_pressure()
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


def _effects_tag(effects: tuple[str, ...]) -> str:
    """The solver name's suffix for effects other than a mode's: ``""`` or ``"[inertia,contact]"``."""
    return "" if effects in MODE_EFFECTS.values() else f"[{','.join(effects)}]"


MAX_STEPS_PER_CYCLE = 300_000
"""Work budget of :func:`simulate_rigid`: physics steps per cycle (a 300 s cycle at 1 ms, about
1.5 s of wall time per cycle; the paper's 30 s cycle takes 30,000)."""


class _FillSteps:
    """The damping of the rigid model's fill steps (:func:`~softventricle.models.physics.solvers.fill_deficit`).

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

    The deficit of the lowest pressure below P_ref becomes a volume through the wall's
    elastance k_c/A_c² (the pressure moves with it; with the push-back the plate yields a little,
    so the step undershoots and the next one completes it). Unlike the reduced solvers, which
    solve the shut-valve cycle for the limit in one step, the steps here are damped
    (:class:`_FillSteps`).
    """

    def __init__(self, sim: RigidVentricle, tol: float) -> None:
        self.sim, self.tol = sim, tol
        self.topped = False
        self.steps = _FillSteps()
        self.blind, self.creep = False, []  # see __call__: a refill the samples do not show
        self.E = float(sim.c.E_wall)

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
        sim.P += self.E * dV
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
    mode: str | None = None,
    cycles: int | None = None,
    physics_dt: float = 1e-3,
    tol: float = 1e-6,
    max_cycles: int = 100,
    config: mjcf.RigidConfig | None = None,
    tcpa_force: str = "stroke",
    return_sim: bool = False,
    energy_books: bool = False,
    effects: Iterable[str] | None = None,
    protocol=None,
):
    """Periodic cycle of the rigid-body model under a protocol (the paper's by default), like ``simulate``.

    The protocol (:class:`~softventricle.models.physics.protocols.PaperProtocol` unless given)
    drives the physics interface at a 10 ms control step.

    Args:
        params: the ventricle.
        mode: ``"two-way"`` (default) or ``"one-way"``; shorthand for ``effects``.
        cycles: cycles to run (the last is reported); None iterates until P (mmHg) and V (mL)
            repeat over a cycle within ``tol`` (at most ``max_cycles``), then reports one more.
        physics_dt: physics step (s).
        tol: periodicity tolerance for ``cycles=None``.
        max_cycles: cap for ``cycles=None``.
        config: rigid-body numbers (masses, damping, contact, compliance); illustrative defaults.
        tcpa_force: ``"stroke"`` or ``"force"`` (TCPA).
        return_sim: also return the simulator (at the end of the reported cycle) and the rows.
        energy_books: keep the simulator's work books for the reported cycle.
        effects: the mechanical effects (a subset of :data:`EFFECTS`) instead of ``mode``.
        protocol: the controller that drives every cycle (a callable of the read-outs with
            ``steps_per_cycle``, e.g. a :class:`~softventricle.models.physics.protocols.Schedule`
            at the 10 ms control step); None: the paper's protocol.

    Returns:
        A :class:`~softventricle.models.physics.simulate.CycleResult` with ``solver="rigid-<mode>"`` (and
        with ``return_sim`` a tuple ``(result, sim, rows)``).

    Raises:
        ValueError: naming the argument or parameter, before the model compiles; or when no
            periodic state is reached within ``max_cycles`` or the state leaves its range.
    """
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
                         tcpa_force=tcpa_force, energy_books=energy_books, effects=effects)
    protocol = PaperProtocol(params, SAMPLE_DT) if protocol is None else protocol
    if getattr(protocol, "control_dt", SAMPLE_DT) != SAMPLE_DT:
        raise ValueError(f"protocol's control_dt={protocol.control_dt} is not valid: the rigid cycle runs at "
                         f"{SAMPLE_DT} s control steps")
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
    sim.reset_energy()  # the books of the reported cycle alone
    rows = run_cycle(sim, protocol, record=True)
    n += 1
    err = max(abs(sim.P - P0), abs(sim.V - V0))
    trace = trace_from_readouts(rows, sim.c, n, err)
    result = CycleResult(params, trace, compute_metrics(trace), f"rigid-{sim.mode}" + _effects_tag(sim.effects))
    return (result, sim, rows) if return_sim else result
