"""The phase-dependent actuator-driven Windkessel model (AWK3) as a right-hand side.

State ``y = (P, V, z)``: chamber pressure P (mmHg), chamber volume V (mL) and the actuator
state z — the SEA motor position x_act (m) or the TCPA thermal state θ (dimensionless).

Systole, Eqs. 6–7::

    Q_sys = max(0, (P − P_th)/R2)
    R1·C1·dP/dt = P_act − P − R1·Q_sys,          dV/dt = −Q_sys

Diastole, Eqs. 12–13; the inlet valve sees the wall's stress P_act on the chamber side
(see hydraulic_rates_diastole and docs/model.md, open point 1; with P_act = 0 this is Eq. 12)::

    Q_dia = max(0, (P_ref − P − P_act)/R4)
    dP/dt = dP_act/dt + (Q_dia − P/R3)/C2,      dV/dt = +Q_dia

Actuation pressure (Eqs. 19 and 24) with the plate's volume taken into account::

    P_act = (k_c/A_c)·(x_drive − x_p),   x_p = (V_rest − V)/A_c

x_drive is the compression the actuator imposes (Eq. 18 for the SEA, Δx·T(t) of Eqs. 23–24
for TCPAs) and x_p the plate's own displacement from its end-diastolic rest, fixed by
the fluid that has left. During IVC x_p = 0 and P_act is exactly the paper's; as fluid is
ejected the wall decompresses and P_act falls, which bounds the ejected volume by the
hardware; in diastole the actuator's retraction pulls P_act below zero and the inflow
refills the chamber to its rest volume. docs/model.md explains this choice (open point 1).

Everything here is plain numpy and works on floats (the reference solver) and on arrays
of N parameter sets (the batched solver) alike.
"""

from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np
from softventricle.models import actuation, units
from softventricle.models.parameters import SEAActuator, TCPAActuator, VentricleParams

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
    # SEA
    t_adv: float = 0.0
    k_s: np.ndarray | float = 0.0
    k_par: np.ndarray | float = 0.0
    F_ext: np.ndarray | float = 0.0
    x_stop: np.ndarray | float = 0.0
    v_free: np.ndarray | float = 0.0
    duty: np.ndarray | float = 0.0
    F_stall: np.ndarray | float = 1.0
    v_rel: np.ndarray | float = 0.0
    # TCPA
    thermal: bool = False
    dx: np.ndarray | float = 0.0  # template amplitude Δx(γ_I) (m)
    dx1: np.ndarray | float = 0.0  # thermal amplitude Δx(γ = 1) (m)
    tau_h: float = 1.0
    tau_c: float = 1.0
    u_on: np.ndarray | float = 0.0  # (I/I_ref)², the heating input
    theta_on: float = 0.0
    theta_full: float = 1.0

    @property
    def size(self) -> int | None:
        """Batch size, or None for a single parameter set."""
        r = np.asarray(self.R1)
        return None if r.ndim == 0 else int(r.shape[0])


def v_rest_ml(params: VentricleParams) -> float:
    """End-diastolic rest volume (mL) set by the preload.

    SEA: the pre-displacement x_ED moves the plate in with the circuit open (Eq. 15 text),
    V_rest = V_free − A_c·x_ED. TCPA: the dead weight elongates the assembly by δ_ED
    (Eq. 20), V_rest = V_free + A_c·δ_ED.
    """
    c, a = params.chamber, params.actuator
    if isinstance(a, SEAActuator):
        return c.V_free - units.displacement_to_ml(a.x_ED, c.A_c)
    m = a.muscle
    return c.V_free + units.displacement_to_ml(actuation.tcpa_delta_ED(a.F_ext, c.k_c, a.phi_M, m.k_p), c.A_c)


def coefficients(params: VentricleParams) -> Coefficients:
    """Flatten one parameter set into the numbers the right-hand side uses."""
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
    )
    if isinstance(a, SEAActuator):
        k_par = c.k_c + a.phi_M * a.k_p
        return Coefficients(
            **base,
            t_adv=a.t_advance,
            k_s=a.k_s,
            k_par=k_par,
            F_ext=a.F_ext,
            x_stop=a.x_stop,
            v_free=a.v_free,
            duty=a.duty,
            F_stall=a.F_stall,
            v_rel=actuation.sea_release_speed(a.S_release, c.A_c, c.k_c, a.k_s, k_par, units.PA_PER_MMHG),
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
    first = each[0]
    out = {}
    for f in fields(Coefficients):
        values = [getattr(c, f.name) for c in each]
        if f.name in _SHARED:
            if any(v != values[0] for v in values):
                raise ValueError(f"{f.name} differs across the batch ({values[0]!r} vs others); a batch shares it")
            out[f.name] = values[0]
        else:
            out[f.name] = np.asarray(values, dtype=float)
    del first
    return Coefficients(**out)


# --------------------------------------------------------------------------- drive


def drive_systole(tau: float, z, c: Coefficients, advancing: bool):
    """Actuator-imposed compression x_drive (m) and dz/dt in systole at cycle time tau.

    ``advancing`` says whether the SEA motor is in its advance (0 ≤ tau < t_adv); the
    caller decides it per integration segment so that no step straddles t_adv.
    """
    if c.kind == "sea":
        x_c = actuation.sea_compression_from_position(z, c.F_ext, c.k_s, c.k_par)
        if advancing:
            F_m = actuation.sea_motor_force(z, x_c, c.k_s)
            dz = np.where(z < c.x_stop, actuation.sea_motor_speed(F_m, c.duty, c.v_free, c.F_stall), 0.0)
        else:
            dz = 0.0 * z
        return x_c, dz
    if c.thermal:
        return c.dx1 * actuation.thermal_activation(z, c.theta_on, c.theta_full), (c.u_on - z) / c.tau_h
    return c.dx * actuation.thermal_heating(tau, c.t_sys, c.tau_h), 0.0 * z


def drive_diastole(tau: float, z, c: Coefficients):
    """x_drive (m), its rate (m/s) and dz/dt in diastole at cycle time tau."""
    if c.kind == "sea":
        moving = z > 0.0
        dz = np.where(moving, -c.v_rel, 0.0)
        x_c = actuation.sea_compression_from_position(z, c.F_ext, c.k_s, c.k_par)
        dx_c = np.where(c.k_s * z > c.F_ext, c.k_s / (c.k_s + c.k_par) * dz, 0.0)
        return x_c, dx_c, dz
    if c.thermal:
        dz = -z / c.tau_c
        on = z > c.theta_on
        scale = c.dx1 / (c.theta_full - c.theta_on)
        return c.dx1 * actuation.thermal_activation(z, c.theta_on, c.theta_full), np.where(on, scale * dz, 0.0), dz
    x = c.dx * actuation.thermal_cooling(tau, c.t_sys, c.t_cycle, c.tau_c)
    rate = c.dx * actuation.thermal_cooling_rate(tau, c.t_sys, c.t_cycle, c.tau_c)
    return x, rate, 0.0 * z


def actuation_pressure(x_drive, V, c: Coefficients):
    """P_act = (k_c/A_c)·(x_drive − x_p) (mmHg), x_p = (V_rest − V)/A_c the plate's displacement."""
    return c.K * (x_drive - (c.V_rest - V) / c.ml_per_m)


def hydraulic_rates_systole(P, V, x_drive, c: Coefficients, maximum=np.maximum):
    """(dP/dt, dV/dt, P_act, Q) in systole for a given actuator compression x_drive (m).

    Eqs. 6–7: ``Q = max(0, (P − P_th)/R2)``, ``R1·C1·dP/dt = P_act − P − R1·Q``, dV/dt = −Q.
    ``maximum`` is ``np.maximum`` for arrays; pass the builtin ``max`` for a fast scalar
    path (the rigid-body coupling calls this every physics step with plain floats).
    """
    P_act = c.K * (x_drive - (c.V_rest - V) / c.ml_per_m)
    Q = maximum(0.0, (P - c.P_th) / c.R2)
    return (P_act - P - c.R1 * Q) / (c.R1 * c.C1), -Q, P_act, Q


def hydraulic_rates_diastole(P, V, x_drive, dx_drive, c: Coefficients, maximum=np.maximum):
    """(dP/dt, dV/dt, P_act, Q) in diastole for a given x_drive (m) and its rate (m/s).

    Eqs. 12–13 with the wall's elastic stress on the chamber side of the inlet valve:
    ``Q = max(0, (P_ref − P − P_act)/R4)``, ``dP/dt = dP_act/dt + (Q − P/R3)/C2`` with
    ``dP_act/dt = (k_c/A_c)·dx_drive/dt + (k_c/A_c²)·Q`` (the plate moving back as fluid
    enters), dV/dt = +Q. While the actuator still compresses the chamber (P_act > 0) it
    holds the inlet shut (IVR); once it has retracted past the plate the stretched wall
    sucks fluid in (P_act < 0) until the plate is back at rest. With P_act = 0 this is the
    paper's Eq. 12 (see docs/model.md, open point 1).
    """
    P_act = c.K * (x_drive - (c.V_rest - V) / c.ml_per_m)
    Q = maximum(0.0, (c.P_ref - P - P_act) / c.R4)
    dP_act = c.K * (dx_drive + Q / c.ml_per_m)
    return dP_act + (Q - P / c.R3) / c.C2, Q, P_act, Q


def rhs_systole(tau: float, P, V, z, c: Coefficients, advancing: bool = False):
    """(dP/dt, dV/dt, dz/dt, P_act, Q) in systole (Eqs. 6–7)."""
    x_drive, dz = drive_systole(tau, z, c, advancing)
    dP, dV, P_act, Q = hydraulic_rates_systole(P, V, x_drive, c)
    return dP, dV, dz, P_act, Q


def rhs_diastole(tau: float, P, V, z, c: Coefficients):
    """(dP/dt, dV/dt, dz/dt, P_act, Q) in diastole (Eqs. 12–13)."""
    x_drive, dx_drive, dz = drive_diastole(tau, z, c)
    dP, dV, P_act, Q = hydraulic_rates_diastole(P, V, x_drive, dx_drive, c)
    return dP, dV, dz, P_act, Q


def initial_state(c: Coefficients):
    """A start close to the periodic state: rest volume, diastolic pressure, actuator at rest.

    P starts at the diastolic equilibrium P_ref·R3/(R3 + R4) of Eq. 14; the TCPA thermal
    state at its periodic end-diastolic value for a constant current (exact, since the
    thermal ODE does not depend on the hydraulics).
    """
    P = c.P_ref * c.R3 / (c.R3 + c.R4)
    V = c.V_rest + 0.0 * P
    if c.kind == "sea":
        z = 0.0 * P
    else:
        theta_ed, _ = actuation.thermal_periodic_bounds(c.t_sys, c.t_cycle, c.tau_h, c.tau_c)
        z = c.u_on * theta_ed + 0.0 * P
    return P, V, z


def label_phases(t, Q, t_sys: float):
    """Phase label of every sample of one cycle from its flow trace.

    Systole: IVC before the first outlet flow, ejection up to the last, then IVR (the outlet
    valve has closed and the pressure falls at constant volume). Diastole: IVR until the
    inlet valve first opens, filling after.
    """
    t = np.asarray(t)
    Q = np.asarray(Q)
    labels = np.empty(t.shape, dtype=object)
    sys = t < t_sys
    ej = np.flatnonzero(sys & (Q > 0))
    fill = np.flatnonzero(~sys & (Q > 0))
    labels[sys] = "IVC"
    if ej.size:
        labels[ej[0] : ej[-1] + 1] = "ejection"
        labels[ej[-1] + 1 : np.flatnonzero(sys)[-1] + 1] = "IVR"
    dia_idx = np.flatnonzero(~sys)
    labels[dia_idx] = "IVR"
    if fill.size:
        labels[fill[0] :] = "filling"
    return labels
