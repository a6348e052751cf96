"""The phase-dependent actuator-driven Windkessel model (AWK3) as a right-hand side.

State ``y = (P, V, z)``: chamber pressure P (mmHg), chamber volume V (mL) and the actuator
state z — the SEA motor position x_act (m) or the TCPA thermal state θ (dimensionless).

Both valves are passive check valves at all times, each with its paper resistance::

    Q_out = max(0, (P − P_th)/R2)      (Eq. 6: outflow only while P > P_th)
    Q_in  = max(0, (P_ref − P)/R4)     (Eq. 12: inflow only while P < P_ref)
    dV/dt = Q_in − Q_out

Wall stress (the actuation pressure of Eqs. 19 and 24, with the plate)::

    P_wall = (k_c/A_c)·(x_drive − x_p),   x_p = (V_rest − V)/A_c

x_drive is the compression the actuator imposes (Eq. 18 for the SEA, Δx·T(t) of Eqs. 23–24
for TCPAs) and x_p the plate's displacement from its end-diastolic rest, fixed by the fluid
that has left. While the actuator compresses the chamber (P_wall ≥ 0) this is the paper's
actuation pressure P_act, exactly so during IVC (x_p = 0); once the actuator has retracted
past the plate it is negative: the recoil of the stretched wall, which refills the chamber
to its rest volume. Traces report the two parts apart, ``P_act = max(0, P_wall)`` and
``P_recoil = min(0, P_wall)``.

Systole (the actuator drives), Eq. 7 with the node's valve flows::

    R1·C1·dP/dt = P_wall − P − R1·(Q_out − Q_in)

Diastole (the actuator releases), Eq. 13; R3 relaxes the compliance's own pressure
P − P_wall, which is Eq. 13's P exactly when the wall is at rest (P_wall = 0, Eq. 14)::

    dP/dt = dP_wall/dt + (Q_in − Q_out − (P − P_wall)/R3)/C2

(docs/model.md, open point 1, says why and what was rejected.)

Everything here is plain numpy and works on floats (the reference solver) and on arrays
of N parameter sets (the batched solver) alike.
"""

from __future__ import annotations

from dataclasses import dataclass, fields
from functools import cached_property

import numpy as np

from softventricle.models.physics import actuation, units
from softventricle.models.physics.parameters import SEAActuator, TCPAActuator, VentricleParams

PHASES: tuple[str, ...] = ("IVC", "ejection", "IVR", "filling")
"""Phase labels, in cycle order."""


@dataclass
class Coefficients:
    """Numbers the right-hand side needs, as floats or as arrays over a batch.

    Built by :func:`coefficients` from one :class:`VentricleParams` or by
    :func:`stack_coefficients` from several; timing (``t_sys``, ``t_cycle``, ``t_adv``) is
    shared by a batch.
    """

    kind: str
    t_sys: float
    t_cycle: float
    R1: np.ndarray
    R2: np.ndarray
    R3: np.ndarray
    R4: np.ndarray
    C1: np.ndarray
    C2: np.ndarray
    P_th: np.ndarray
    P_ref: np.ndarray
    K: np.ndarray  # k_c/A_c in mmHg per m of wall compression
    ml_per_m: np.ndarray  # A_c in mL per m of plate travel
    V_rest: np.ndarray  # end-diastolic rest volume (mL)
    V_free: np.ndarray | float = float("nan")  # volume at the free length (mL), for the messages of check_volume
    # SEA
    t_adv: float = 0.0
    k_s: np.ndarray | float = 0.0
    k_par: np.ndarray | float = 0.0
    F_ext: np.ndarray | float = 0.0
    x_stop: np.ndarray | float = 0.0
    v_free: np.ndarray | float = 0.0
    duty: np.ndarray | float = 0.0
    F_stall: np.ndarray | float = 1.0
    S_release: np.ndarray | float = 1.0  # Eq. E7 slope (mmHg/s)
    # TCPA
    thermal: bool = False
    dx: np.ndarray | float = 0.0  # Eq. 23's stroke Δx(γ_I) at the supply current, Eq. F9 (m)
    dx1: np.ndarray | float = 0.0  # Δx(γ = 1), at the reference current (m)
    tau_h: float = 1.0
    tau_c: float = 1.0
    u_on: np.ndarray | float = 0.0  # (I/I_ref)², the heating input of the supply current
    theta_on: float = 0.0  # periodic end-diastolic thermal state of the protocol at I_ref
    theta_full: float = 1.0  # and its end-systolic state

    # reciprocals the right-hand side multiplies by (a product is cheaper than a quotient on
    # the batched solver's arrays); computed once per instance, which is never mutated
    @cached_property
    def inv_R1C1(self):
        """1/(R1·C1) (1/s)."""
        return 1.0 / (self.R1 * self.C1)

    @cached_property
    def inv_C1(self):
        """1/C1 (mmHg/mL)."""
        return 1.0 / self.C1

    @cached_property
    def inv_C2(self):
        """1/C2 (mmHg/mL)."""
        return 1.0 / self.C2

    @cached_property
    def G2(self):
        """Outlet conductance 1/R2 (mL/(s·mmHg))."""
        return 1.0 / self.R2

    @cached_property
    def G3(self):
        """Wall conductance 1/R3 (mL/(s·mmHg))."""
        return 1.0 / self.R3

    @cached_property
    def G4(self):
        """Inlet conductance 1/R4 (mL/(s·mmHg))."""
        return 1.0 / self.R4

    @cached_property
    def E_wall(self):
        """k_c/A_c² (mmHg/mL): the wall pressure one mL of plate travel takes off."""
        return self.K * self.m_per_ml

    @cached_property
    def E_fill(self):
        """k_c/A_c² + 1/C2 (mmHg/mL): the stiffness inflow meets in diastole (wall and C2 in parallel)."""
        return self.E_wall + self.inv_C2

    @cached_property
    def P_ref_max(self) -> float:
        """The highest P_ref of a batch (mmHg): above it no set's inlet valve passes anything."""
        return float(np.max(self.P_ref))

    @cached_property
    def P_th_min(self) -> float:
        """The lowest P_th of a batch (mmHg): below it no set's outlet valve passes anything."""
        return float(np.min(self.P_th))

    @cached_property
    def inv_R3C2(self):
        """1/(R3·C2) (1/s): the rate at which the wall's pressure relaxes through R3 into C2."""
        return self.G3 * self.inv_C2

    @cached_property
    def theta_ed(self):
        """u_on·θ_on: the thermal state at end-diastole of the protocol at the supply current (1).

        The thermal state is linear in its heating input, so the protocol's periodic state at
        the supply current runs between u_on·θ_on and u_on·θ_full (:attr:`theta_es`).
        """
        return self.u_on * self.theta_on

    @cached_property
    def theta_es(self):
        """u_on·θ_full: the thermal state at end-systole of the protocol at the supply current (1)."""
        return self.u_on * self.theta_full

    @cached_property
    def m_per_ml(self):
        """1/A_c: plate travel per mL (m/mL)."""
        return 1.0 / self.ml_per_m

    @property
    def size(self) -> int | None:
        """Batch size, or None for a single parameter set."""
        r = np.asarray(self.R1)
        return None if r.ndim == 0 else int(r.shape[0])


def sea_preload_compression(params: VentricleParams) -> float:
    """Plate compression (m) from the free length that the SEA pre-displacement x_ED imposes.

    The pre-displacement reaches the plate through the same series spring as the stroke
    does (Eq. 17): x_pre = k_s·x_ED/(k_s + k_c + φ_M·k_p). The chamber then relaxes there
    with the circuit open (§3.2), so x_pre sets the rest volume, and at end-systole the plate
    sits at k_s·L_max/(k_s + k_c + φ_M·k_p) − F_ext/(…) from the free length whatever
    x_ED is: the loops converge at end-systole.
    """
    a = params.actuator
    return float(a.k_s * a.x_ED / (a.k_s + params.k_par))


def v_rest_ml(params: VentricleParams) -> float:
    """End-diastolic rest volume (mL) set by the preload, with the wall unloaded.

    SEA: V_rest = V_free − A_c·x_pre with x_pre of :func:`sea_preload_compression`.
    TCPA: the dead weight elongates the assembly by δ_ED (Eq. 20), V_rest = V_free + A_c·δ_ED.
    """
    c, a = params.chamber, params.actuator
    if isinstance(a, SEAActuator):
        return c.V_free - units.displacement_to_ml(sea_preload_compression(params), c.A_c)
    m = a.muscle
    return c.V_free + units.displacement_to_ml(actuation.tcpa_delta_ED(a.F_ext, c.k_c, a.phi_M, m.k_p), c.A_c)


def actuator_stroke(params: VentricleParams) -> tuple[float, float]:
    """(stroke in m, strain) of the actuator at the preset's drive.

    TCPA: Eq. 23's Δx = δ_ED + δ_ES (with γ_I of Eq. F9), and the muscles' shortening over a
    cycle as a fraction of their free length. SEA: the compression the arrested actuator
    imposes, Eq. 17's arrested branch with F_ext, and that as a fraction of the chamber's
    rest height V_rest/A_c.
    """
    c, a = params.chamber, params.actuator
    if isinstance(a, SEAActuator):
        x = float(actuation.sea_compression_from_position(a.x_stop, a.F_ext, a.k_s, params.k_par))
        return x, x / (units.ml_to_m3(v_rest_ml(params)) / c.A_c)
    m = a.muscle
    x = float(actuation.tcpa_stroke(a.F_ext, c.k_c, a.phi_M, m.k_p, m.k_t, m.F_M0_N, a.gamma_I))
    return x, x / m.length_m


def check_volume(V_min, c: Coefficients, where: str = "") -> None:
    """Refuse a chamber volume ``V_min`` (mL) ≤ 0: the chamber would have emptied.

    V_free shifts every volume of the cycle alike (nothing in the dynamics depends on it but
    through V − V_rest), so the message gives the V_free that keeps ``V_min`` above zero.

    Raises:
        ValueError: naming V_free, its value and its valid range.
    """
    if V_min > 0:
        return
    raise ValueError(f"{where}V_free={float(c.V_free):.4g} mL is out of range: the chamber would empty (its volume "
                     f"reaches {float(V_min):.4g} mL); with the other parameters as they are, V_free > "
                     f"{float(c.V_free) - float(V_min):.4g} mL")


def coefficients(params: VentricleParams) -> Coefficients:
    """Flatten one parameter set into the numbers the right-hand side uses.

    Raises:
        ValueError: if the chamber's rest volume is not positive (:func:`check_volume`).
    """
    h, c, pr, a = params.hydraulics, params.chamber, params.protocol, params.actuator
    base = dict(
        kind=params.kind,
        t_sys=pr.t_sys,
        t_cycle=pr.t_cycle,
        R1=h.R1,
        R2=h.R2,
        R3=h.R3,
        R4=h.R4,
        C1=h.C1,
        C2=h.C2,
        P_th=h.P_th,
        P_ref=h.P_ref,
        K=c.pressure_per_m,
        ml_per_m=units.displacement_to_ml(1.0, c.A_c),
        V_rest=v_rest_ml(params),
        V_free=c.V_free,
    )
    check_volume(base["V_rest"], Coefficients(**base))
    if isinstance(a, SEAActuator):
        return Coefficients(
            **base,
            t_adv=a.t_advance,
            k_s=a.k_s,
            k_par=params.k_par,
            F_ext=a.F_ext,
            x_stop=a.x_stop,
            v_free=a.v_free,
            duty=a.duty,
            F_stall=a.F_stall,
            S_release=a.S_release,
        )
    assert isinstance(a, TCPAActuator)
    m = a.muscle
    theta_on, theta_full = actuation.thermal_periodic_bounds(pr.t_sys, pr.t_cycle, a.tau_h, a.tau_c)
    stroke = actuation.tcpa_stroke
    return Coefficients(
        **base,
        thermal=a.drive == "thermal",
        dx=stroke(a.F_ext, c.k_c, a.phi_M, m.k_p, m.k_t, m.F_M0_N, a.gamma_I),
        dx1=stroke(a.F_ext, c.k_c, a.phi_M, m.k_p, m.k_t, m.F_M0_N, 1.0),
        tau_h=a.tau_h,
        tau_c=a.tau_c,
        u_on=a.gamma_I,
        theta_on=theta_on,
        theta_full=theta_full,
    )


_SHARED = ("kind", "t_sys", "t_cycle", "t_adv", "thermal", "tau_h", "tau_c", "theta_on", "theta_full")


def stack_coefficients(batch: list[VentricleParams]) -> Coefficients:
    """Coefficients of several parameter sets as arrays of shape (N,).

    Raises:
        ValueError: if the sets differ in kind, timing, drive or thermal time constants,
            which a batch shares.
    """
    if not batch:
        raise ValueError("batch is empty: need at least one parameter set")
    each = [coefficients(p) for p in batch]
    out = {}
    for f in fields(Coefficients):
        values = [getattr(c, f.name) for c in each]
        if f.name in _SHARED:
            if any(v != values[0] for v in values):
                raise ValueError(f"{f.name} differs across the batch ({values[0]!r} vs others); a batch shares it")
            out[f.name] = values[0]
        else:
            out[f.name] = np.asarray(values, dtype=float)
    return Coefficients(**out)


# --------------------------------------------------------------------------- drive


def drive_systole(tau: float, z, c: Coefficients, advancing: bool):
    """Actuator-imposed compression x_drive (m) and dz/dt in systole at cycle time tau.

    ``advancing`` says whether the SEA motor is in its advance (0 ≤ tau < t_adv); the
    caller decides it per integration segment so that no step straddles t_adv.
    """
    if c.kind == "sea":
        z = np.minimum(z, c.x_stop)  # an integrator's trial state past the end stop sits on it
        x_c = actuation.sea_compression_from_position(z, c.F_ext, c.k_s, c.k_par)
        if advancing:
            F_m = actuation.sea_motor_force(z, x_c, c.k_s)
            dz = np.where(z < c.x_stop, actuation.sea_motor_speed(F_m, c.duty, c.v_free, c.F_stall), 0.0)
        else:
            dz = 0.0 * z
        return x_c, dz
    if c.thermal:
        dz = (c.u_on - z) / c.tau_h
        return thermal_drive(z, dz, c)[0], dz
    return c.dx * actuation.thermal_heating(tau, c.t_sys, c.tau_h), 0.0  # z plays no part (Eq. F8)


def thermal_drive(theta, dtheta, c: Coefficients, maximum=np.maximum, where=np.where):
    """x_drive (m) and its rate (m/s) of the TCPAs at the thermal state θ changing at dθ/dt.

    Eqs. 24, F8 and F9 on a state: x_drive = Δx(γ_I)·a(θ), with the activation
    a(θ) = max(0, θ − θ_ED)/(θ_ES − θ_ED) between the periodic end-diastolic and end-systolic
    states of the protocol at the supply current (:attr:`Coefficients.theta_ed`,
    :attr:`~Coefficients.theta_es`). F8 is normalised to run from 0 at end-diastole to 1 at
    end-systole whatever the current, and F9 puts all of the current in Δx(γ_I); under the
    protocol θ(t) = u_on·θ_1(t), so a(θ(t)) is F8 exactly and the drive is the template's
    Δx(γ_I)·T(t) at every current. ``maximum`` and ``where`` are numpy's, or the scalar
    stand-ins of the physics interface.
    """
    x = c.dx * actuation.thermal_activation(theta, c.theta_ed, c.theta_es, maximum)
    return x, where(theta > c.theta_ed, c.dx * dtheta / (c.theta_es - c.theta_ed), 0.0)


def drive_diastole(tau: float, z, c: Coefficients, release=(0.0, 0.0, 1.0)):
    """x_drive (m), its rate (m/s) and dz/dt in diastole at cycle time tau.

    ``release`` is the SEA's ``(v_motor, x_offset, t_release)`` for this diastole, from
    :func:`sea_release` at the end of systole; TCPAs ignore it.
    """
    if c.kind == "sea":
        v_motor, x_offset, t_release = release
        dz = np.where(z > 0.0, -v_motor, 0.0)
        x_c = actuation.sea_compression_from_position(z, c.F_ext, c.k_s, c.k_par)
        dx_c = actuation.sea_compression_rate(z, dz, c.F_ext, c.k_s, c.k_par)
        off, doff = release_offset(x_offset, t_release, tau - c.t_sys)
        return x_c - off, dx_c + doff, dz
    if c.thermal:
        dz = -z / c.tau_c
        return (*thermal_drive(z, dz, c), dz)
    x = c.dx * actuation.thermal_cooling(tau, c.t_sys, c.t_cycle, c.tau_c)
    rate = c.dx * actuation.thermal_cooling_rate(tau, c.t_sys, c.t_cycle, c.tau_c)
    return x, rate, 0.0


def release_offset(x_offset, t_release, t_since, maximum=np.maximum, where=np.where):
    """The E7 release's drive offset (m) and its rate (m/s), ``t_since`` s into diastole.

    The offset falls linearly from ``x_offset`` to 0 over ``t_release``, the time the plate
    takes to come to rest (see :func:`sea_release`). Works on floats (returned as floats) and
    arrays; ``maximum`` and ``where`` are numpy's, or the physics interface's scalar stand-ins.
    """
    left = maximum(0.0, 1.0 - t_since / t_release)
    if np.ndim(left) == 0:
        return (x_offset * left, x_offset / t_release) if left > 0.0 else (0.0, 0.0)
    return x_offset * left, where(left > 0.0, x_offset / t_release, 0.0)


NO_RELEASE = (0.0, 0.0, 1.0)
"""The ``release`` argument for TCPAs (and for an SEA whose diastole has not started)."""


def sea_release(P_sys_es, V_es, z_es, c: Coefficients):
    """The SEA's Eq. E7 release for the end-systolic state: ``(v_motor, x_offset, t_rest)``.

    E7: the actuation pressure falls from the chamber pressure P_sys,ES at the constant rate S,
    P_act,dia = max(0, P_sys,ES − S·t), and reaches zero at t_release = P_sys,ES/S (App. E).
    With the plate held by the shut valves, P_act = P_drive − (k_c/A_c)·x_p, so the drive
    pressure P_drive = (k_c/A_c)·x_drive must start at P_D0 = P_sys,ES + (k_c/A_c)·x_p,ES and
    fall at S; it reaches zero, the plate at rest, at t_rest = P_D0/S. So:

    * the motor retracts at the constant ``v_motor`` that takes the plate to rest in t_rest:
      the plate moves while the series spring's force exceeds F_ext, over the motor travel
      x_act,ES − F_ext/k_s (:func:`~softventricle.models.physics.actuation.sea_release_speed`; capped
      at the no-load speed, when the plate then comes to rest later, at the rate the motor
      allows). It goes on home (x_act = 0) after.
    * the systolic drop across R1 (Eq. 7's actuator-side damping, P_wall − P at end-systole),
      as a drive compression ``x_offset`` (m), is taken off the spring's compression in
      proportion to it, vanishing as the plate comes to rest (:func:`release_offset`, a
      linear ramp over t_rest, the spring's compression being linear in time too). The drive
      is then (P_D0/(k_c/A_c))·(1 − t/t_rest) for t < t_rest and 0 after: it never rises, so
      with both valves shut the pressure never rises either.

    ``t_rest`` (s, at least 1 ms) is what the physics interfaces keep as ``t_release``. Works
    elementwise on arrays. For TCPAs it returns :data:`NO_RELEASE`.
    """
    if c.kind != "sea":
        return NO_RELEASE
    x_c = actuation.sea_compression_from_position(z_es, c.F_ext, c.k_s, c.k_par)
    x_p = (c.V_rest - V_es) / c.ml_per_m
    x_offset = x_c - x_p - P_sys_es / c.K
    travel = np.maximum(z_es - c.F_ext / c.k_s, 0.0)
    v_motor, t_rest = actuation.sea_release_speed(travel, P_sys_es + c.K * x_p, c.S_release, c.v_free)
    if np.ndim(t_rest) == 0:
        return float(v_motor), float(x_offset), float(t_rest)
    return v_motor, x_offset, t_rest


def wall_pressure(x_drive, V, c: Coefficients):
    """P_wall = (k_c/A_c)·(x_drive − x_p) (mmHg), x_p = (V_rest − V)/A_c the plate's displacement."""
    return wall_pressure_from_drive(c.K * x_drive, V, c)


def wall_pressure_from_drive(P_drive, V, c: Coefficients):
    """P_wall (mmHg) from the drive pressure P_drive = (k_c/A_c)·x_drive (mmHg).

    P_drive is the wall pressure the drive makes with the plate at its rest (x_p = 0); the
    plate's displacement takes (k_c/A_c²)·(V_rest − V) off it.
    """
    return P_drive - c.E_wall * (c.V_rest - V)


def inlet_flow(P, c: Coefficients, maximum=np.maximum):
    """Q_in (mL/s), the passive inlet valve of Eq. 12: max(0, (P_ref − P)/R4)."""
    return maximum(0.0, (c.P_ref - P) * c.G4)


def outlet_flow(P, c: Coefficients, maximum=np.maximum):
    """Q_out (mL/s), the passive outlet valve of Eq. 6: max(0, (P − P_th)/R2)."""
    return maximum(0.0, (P - c.P_th) * c.G2)


def valve_flows(P, c: Coefficients, maximum=np.maximum):
    """(Q_in, Q_out) in mL/s: the passive inlet (Eq. 12) and outlet (Eq. 6) check valves.

    ``maximum`` is ``np.maximum`` for arrays; pass the builtin ``max`` for a fast scalar path.
    """
    return inlet_flow(P, c, maximum), outlet_flow(P, c, maximum)


def node_flows(P, c: Coefficients, maximum=np.maximum):
    """(Q_in, Q_out, dV/dt = Q_in − Q_out) in mL/s at the chamber node."""
    Q_in, Q_out = valve_flows(P, c, maximum)
    return Q_in, Q_out, Q_in - Q_out


def node_flows_batched(P, c: Coefficients, maximum=np.maximum):
    """:func:`node_flows` for a batch, skipping a valve that is shut for every set.

    A valve shut for every set (P ≥ max P_ref: no inflow anywhere; P ≤ min P_th: no outflow)
    passes exactly nothing, reported as the scalar 0.0 instead of an array of zeros: the
    batched solver's hot path saves its three array operations (and the subtraction) for
    two reductions. The rates are bit for bit those of :func:`node_flows`.
    """
    inlet_shut = bool(P.min() >= c.P_ref_max)
    outlet_shut = bool(P.max() <= c.P_th_min)
    if inlet_shut and outlet_shut:
        return 0.0, 0.0, 0.0 * P
    if outlet_shut:
        Q_in = inlet_flow(P, c, maximum)
        return Q_in, 0.0, Q_in
    if inlet_shut:
        Q_out = outlet_flow(P, c, maximum)
        return 0.0, Q_out, -Q_out
    return node_flows(P, c, maximum)


def systole_rates_from_drive(P, V, P_drive, c: Coefficients, maximum=np.maximum, flows=node_flows):
    """(dP/dt, dV/dt, P_wall, Q_in, Q_out) in systole for the drive pressure P_drive (mmHg).

    Eq. 7 at the chamber node with both passive valves:
    ``R1·C1·dP/dt = P_wall − P − R1·(Q_out − Q_in)``, ``dV/dt = Q_in − Q_out``.
    ``flows`` is :func:`node_flows` or, for a batch, :func:`node_flows_batched`.
    """
    P_wall = wall_pressure_from_drive(P_drive, V, c)
    Q_in, Q_out, dV = flows(P, c, maximum)
    return (P_wall - P) * c.inv_R1C1 + dV * c.inv_C1, dV, P_wall, Q_in, Q_out


def diastole_rates_from_drive(P, V, P_drive, dP_drive, c: Coefficients, maximum=np.maximum, flows=node_flows):
    """(dP/dt, dV/dt, P_wall, Q_in, Q_out) in diastole for P_drive (mmHg) and its rate (mmHg/s).

    Eq. 13 with both passive valves: ``dP/dt = dP_wall/dt + (Q_in − Q_out − (P − P_wall)/R3)/C2``
    with ``dP_wall/dt = dP_drive/dt + (k_c/A_c²)·dV/dt`` (the plate moving back as fluid
    enters); the two dV terms are gathered in ``E_fill``. With the wall at rest (P_wall = 0)
    this is the paper's Eq. 14.
    """
    P_wall = wall_pressure_from_drive(P_drive, V, c)
    Q_in, Q_out, dV = flows(P, c, maximum)
    return dP_drive + dV * c.E_fill - (P - P_wall) * c.inv_R3C2, dV, P_wall, Q_in, Q_out


def hydraulic_rates_systole(P, V, x_drive, c: Coefficients, maximum=np.maximum, flows=node_flows):
    """(dP/dt, dV/dt, P_wall, Q_in, Q_out) in systole for an actuator compression x_drive (m).

    :func:`systole_rates_from_drive` with P_drive = (k_c/A_c)·x_drive.
    """
    return systole_rates_from_drive(P, V, c.K * x_drive, c, maximum, flows)


def hydraulic_rates_diastole(P, V, x_drive, dx_drive, c: Coefficients, maximum=np.maximum, flows=node_flows):
    """(dP/dt, dV/dt, P_wall, Q_in, Q_out) in diastole for x_drive (m) and its rate (m/s).

    :func:`diastole_rates_from_drive` with P_drive = (k_c/A_c)·x_drive.
    """
    return diastole_rates_from_drive(P, V, c.K * x_drive, c.K * dx_drive, c, maximum, flows)


def rhs_systole(tau: float, P, V, z, c: Coefficients, advancing: bool = False, flows=node_flows):
    """(dP/dt, dV/dt, dz/dt, P_wall, Q_in, Q_out) in systole (Eqs. 6–7)."""
    x_drive, dz = drive_systole(tau, z, c, advancing)
    dP, dV, P_wall, Q_in, Q_out = hydraulic_rates_systole(P, V, x_drive, c, flows=flows)
    return dP, dV, dz, P_wall, Q_in, Q_out


def rhs_diastole(tau: float, P, V, z, c: Coefficients, release=NO_RELEASE, flows=node_flows):
    """(dP/dt, dV/dt, dz/dt, P_wall, Q_in, Q_out) in diastole (Eqs. 12–13)."""
    x_drive, dx_drive, dz = drive_diastole(tau, z, c, release)
    dP, dV, P_wall, Q_in, Q_out = hydraulic_rates_diastole(P, V, x_drive, dx_drive, c, flows=flows)
    return dP, dV, dz, P_wall, Q_in, Q_out


def scalar_circuit(c: Coefficients):
    """The circuit's rates for one parameter set on plain floats: the hot loop of a coupled model.

    Returns ``rates(P, V, x_drive, dx_drive, systole) -> (dP/dt, dV/dt, P_wall)``, the rates of
    :func:`hydraulic_rates_systole` (``systole`` true) or :func:`hydraulic_rates_diastole`
    with every coefficient bound once as a float: the passive valves (Eqs. 6, 12), Eq. 7 or
    Eq. 13 at the node. A simulator that advances the circuit once per physics step (the
    rigid-body coupling, about 30,000 calls per cycle) calls this one function; the results
    equal the array functions' bit for bit (tested).
    """
    if c.size is not None:
        raise ValueError("scalar_circuit takes the coefficients of one parameter set, not a batch")
    P_th, G2, P_ref, G4 = float(c.P_th), float(c.G2), float(c.P_ref), float(c.G4)
    K, E_wall, V_rest = float(c.K), float(c.E_wall), float(c.V_rest)
    inv_R1C1, inv_C1, E_fill, inv_R3C2 = float(c.inv_R1C1), float(c.inv_C1), float(c.E_fill), float(c.inv_R3C2)

    def rates(P: float, V: float, x_drive: float, dx_drive: float, systole: bool) -> tuple[float, float, float]:
        P_wall = K * x_drive - E_wall * (V_rest - V)
        Q_in = (P_ref - P) * G4 if P < P_ref else 0.0
        Q_out = (P - P_th) * G2 if P > P_th else 0.0
        dV = Q_in - Q_out
        if systole:
            return (P_wall - P) * inv_R1C1 + dV * inv_C1, dV, P_wall
        return K * dx_drive + dV * E_fill - (P - P_wall) * inv_R3C2, dV, P_wall

    return rates


def rest_pressure(c: Coefficients):
    """Diastolic equilibrium pressure P_ref·R3/(R3 + R4) of Eq. 14 (mmHg)."""
    return c.P_ref * c.R3 / (c.R3 + c.R4)


def initial_state(c: Coefficients):
    """A start close to the periodic state: rest volume, diastolic pressure, actuator at rest.

    P starts at :func:`rest_pressure`; the TCPA thermal state at its periodic end-diastolic
    value for a constant current (exact, since the thermal ODE does not depend on the
    hydraulics).
    """
    P = rest_pressure(c)
    V = c.V_rest + 0.0 * P
    if c.kind == "sea":
        z = 0.0 * P
    else:
        theta_ed, _ = actuation.thermal_periodic_bounds(c.t_sys, c.t_cycle, c.tau_h, c.tau_c)
        z = c.u_on * theta_ed + 0.0 * P
    return P, V, z


NO_FLOW_ML_S = 1e-9
"""Valve flow (mL/s) below which :func:`label_phases` counts a valve as shut: a nanolitre per
second moves less in a 30 s cycle than the periodic-state tolerance (1e-6 mL), so an outlet of
enormous resistance that opens without passing anything does not make an ejection phase."""


def label_phases(t, Q_in, Q_out, t_sys: float):
    """Phase label of every sample of one cycle, the paper's four phases, from the valves.

    A valve is open where its flow exceeds :data:`NO_FLOW_ML_S`. Ejection while the outlet
    conducts, filling while the inlet conducts; a sample with both valves shut is IVC if the
    inlet was the last valve open and the outlet the next (the cycle read round, since it is
    periodic), IVR if the outlet was the last open and the inlet the next. A pause between two
    openings of the same valve belongs to that valve's phase: it moves nothing, and an
    ejection or a filling that stops and starts again is still one phase. So a trace that
    starts (at the protocol's t = 0) while the chamber is still filling begins in filling,
    and IVC starts where the inlet closes.

    A cycle in which only one valve opens is labelled in time order: IVC before the outlet
    first opens, ejection until it last closes, IVR after (outlet only); or IVC in systole and
    IVR in diastole around the filling (inlet only, or neither: nothing ejected).
    """
    t = np.asarray(t)
    outlet = np.asarray(Q_out) > NO_FLOW_ML_S
    inlet = np.asarray(Q_in) > NO_FLOW_ML_S
    n = t.size
    labels = np.where(outlet, "ejection", np.where(inlet, "filling", "IVR")).astype(object)
    shut = ~(outlet | inlet)
    if not shut.any():
        return labels
    if not (outlet.any() and inlet.any()):
        if outlet.any():
            opened = np.flatnonzero(outlet)
            before, after = np.arange(n) < opened[0], np.arange(n) > opened[-1]
            labels[shut] = np.where(before, "IVC", np.where(after, "IVR", "ejection"))[shut]
        else:
            labels[shut & (t < t_sys)] = "IVC"
        return labels
    # the valve open last before each sample and first after it, round the periodic cycle
    kind = np.where(outlet, 1, np.where(inlet, 2, 0))
    idx = np.arange(n)
    open_at = np.flatnonzero(kind)
    last = np.maximum.accumulate(np.where(kind > 0, idx, -1))
    last = np.where(last < 0, open_at[-1], last)
    following = np.minimum.accumulate(np.where(kind > 0, idx, n)[::-1])[::-1]
    following = np.where(following >= n, open_at[0], following)
    before, after = kind[last], kind[following]
    labels[shut & (before == 2) & (after == 1)] = "IVC"
    labels[shut & (before == 1) & (after == 1)] = "ejection"
    labels[shut & (before == 2) & (after == 2)] = "filling"
    return labels  # the rest of the shut samples, after ejection and before filling, stay IVR
