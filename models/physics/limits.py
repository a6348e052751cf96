"""Where Table 2 cannot give the paper's figures: the bounds of docs/model.md as functions.

Each function is one derivation of the section "Where Table 2 cannot give the paper's
figures" in ``docs/model.md``; ``python -m softventricle.scripts.table2_limits`` runs the
sweeps that check them against the model, and ``tests/test_table2_limits.py`` states each
limit. Hydraulic units as everywhere (mmHg, mL, s), mechanics in SI.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.optimize import brentq

from softventricle.models.physics.awk3 import coefficients
from softventricle.models.physics.parameters import TCPAActuator, VentricleParams

# --------------------------------------------------------------------------- SEA afterload


def afterload_sv_ratio(E_es: float, R1: float, R2: float, t_hold: float, scale: float = 4.0) -> float:
    """SV(R2·scale)/SV(R2) of a held stroke that ejects with the time constant (R1 + R2)/E_es.

    With the actuator held (the SEA at its end stop) the wall's pressure falls as the chamber
    empties, P_wall − P_th = E_es·(V − V_ES), and with Eq. 7's R1·C1 lag neglected the chamber
    pressure divides P_wall between R1 and R2: the outflow is (P_wall − P_th)/(R1 + R2). The
    ejected volume relaxes to its end-stop limit as 1 − exp(−t·E_es/(R1 + R2)); after a hold of
    ``t_hold`` s the ratio of two afterloads is that of the two relaxations (the limit cancels).
    """
    if not all(v > 0 for v in (E_es, R1, R2, t_hold, scale)):
        raise ValueError("E_es, R1, R2, t_hold and scale must all be > 0")
    slow, fast = t_hold * E_es / (R1 + scale * R2), t_hold * E_es / (R1 + R2)
    return -math.expm1(-slow) / -math.expm1(-fast)


def afterload_elastance_limit(R1: float, R2: float, t_hold: float, fall: float = 0.15, scale: float = 4.0) -> float:
    """The largest end-systolic elastance E_es (mmHg/mL) at which SV falls by ``fall`` from R2 to R2·scale.

    :func:`afterload_sv_ratio` rises with E_es from (R1 + R2)/(R1 + scale·R2) (E_es → 0) to 1, so
    a fall of ``fall`` needs E_es at most the root of ratio = 1 − fall.

    Raises:
        ValueError: if no elastance gives that fall (1 − fall below the E_es → 0 ratio).
    """
    floor = (R1 + R2) / (R1 + scale * R2)
    if not floor < 1.0 - fall < 1.0:
        raise ValueError(f"fall={fall} is out of range: must be in (0, {1.0 - floor:.3g}) for these resistances")
    return brentq(lambda E: afterload_sv_ratio(E, R1, R2, t_hold, scale) - (1.0 - fall), 1e-9, 1e6, xtol=1e-12)


# --------------------------------------------------------------------------- TCPA ejection timing


def systolic_fraction(trace) -> float:
    """The fraction of the cycle's ejected volume that leaves before the end of systole (1)."""
    t, i = np.unique(trace.t, return_index=True)
    q = np.asarray(trace.Q_out)[i]
    total = float(np.trapezoid(q, t))
    if total <= 0.0:
        return float("nan")
    sys_ = t <= trace.t_sys
    return float(np.trapezoid(q[sys_], t[sys_])) / total


def drive_amplitude_mmhg(params: VentricleParams) -> float:
    """The TCPAs' peak drive pressure (k_c/A_c)·Δx(γ_I) (mmHg), Eq. 24 at T = 1.

    The muscles' F_M0, k_t, k_p, length, count and F_ext reach the circuit only through it (and
    through the rest volume, which every volume of the cycle shifts with): the cycle is a
    function of it alone.
    """
    if not isinstance(params.actuator, TCPAActuator):
        raise ValueError(f"preset={params.preset!r}: the drive amplitude is the TCPAs'")
    c = coefficients(params)
    return float(c.K * c.dx)


def free_contraction_amplitude_mmhg(params: VentricleParams, free: float) -> float:
    """The drive amplitude (mmHg) with F_M0 raised until the free contraction F_M0/k_t is ``free``·L.

    Eq. 23 with F_M0 = free·k_t·L, the other numbers of ``params`` as they are.
    """
    a, ch = params.actuator, params.chamber
    m = a.muscle
    k_par = ch.k_c + a.phi_M * m.k_p
    f_m0 = free * m.k_t * m.length_m * a.gamma_I
    dx = a.F_ext / k_par + (a.phi_M * f_m0 - a.F_ext) / (k_par + a.phi_M * a.gamma_I * m.k_t)
    return float(coefficients(params).K * dx)


# --------------------------------------------------------------------------- TCPA end-diastole


def refill_suction_mmhg(params: VentricleParams) -> float:
    """First-order estimate of the suction P_ref − P (mmHg) left at the end of the TCPA's diastole.

    The F8 release P_d(s) = A·(e^(−s/τ_c) − r)/(1 − r), r = e^(−t_dia/τ_c), still falls at the end of
    diastole (its normalisation makes it reach zero exactly at t_cycle). The chamber fills
    through R4 against the wall's elastance E = k_c/A_c², so its suction w = P_ref − P obeys
    dw/dt = −w/τ_f − dP_d/dt with τ_f = R4/E: it lags the release. Once the start has decayed,
    w = A·r·τ_f/((1 − r)(τ_c − τ_f)) at the end of diastole, and EDP = P_ref − w (τ_f < τ_c; near
    τ_f = τ_c the start does not decay and the estimate is not defined).

    Raises:
        ValueError: for an SEA, or τ_f ≥ τ_c.
    """
    if not isinstance(params.actuator, TCPAActuator):
        raise ValueError(f"preset={params.preset!r}: the refill estimate is the TCPAs' (Eq. F8's release)")
    c = coefficients(params)
    tau_f, tau_c = float(params.hydraulics.R4 / c.E_wall), params.actuator.tau_c
    if not tau_f < tau_c:
        raise ValueError(f"R4={params.hydraulics.R4} gives τ_f = R4·A_c²/k_c = {tau_f:.3g} s ≥ τ_c = {tau_c} s: "
                         "the estimate needs the filling to be faster than the release")
    r = math.exp(-params.protocol.t_dia / tau_c)
    return drive_amplitude_mmhg(params) * r * tau_f / ((1.0 - r) * (tau_c - tau_f))


# --------------------------------------------------------------------------- Figs. 6e, 6f


def load_stroke_slope(k_c: float, phi_M: float, k_p: float, k_t: float) -> float:
    """dΔx/dF_ext of Eq. 23 (m/N): 1/(k_c + φ_M·k_p) − 1/(k_c + φ_M·(k_p + k_t)), > 0 for every k_t > 0."""
    return 1.0 / (k_c + phi_M * k_p) - 1.0 / (k_c + phi_M * (k_p + k_t))


def module_count_peak(F_ext: float, k_c: float, k_p: float, k_t: float, F_M0: float) -> float:
    """The module count φ_M at which Eq. 23's stroke peaks (inf if it rises for every φ_M).

    dΔx/dφ_M = 0 where (k_c + φK)/(k_c + φk_p) = q, q = √((F_M0·k_c + F_ext·K)/(F_ext·k_p)) and
    K = k_p + k_t: φ* = k_c·(q − 1)/(K − q·k_p), finite exactly when F_ext > k_p·k_c·F_M0/(K·k_t).
    """
    K = k_p + k_t
    if F_ext <= 0.0:
        return math.inf
    q = math.sqrt((F_M0 * k_c + F_ext * K) / (F_ext * k_p))
    return k_c * (q - 1.0) / (K - q * k_p) if K > q * k_p else math.inf


def module_peak_force_length_limit(F_ext: float, k_c: float, k_p_per_strain: float, k_t_per_strain: float) -> float:
    """The largest F_M0·L (N·m) with which Eq. 23's stroke peaks in φ_M at all, under ``F_ext``.

    The peak needs F_ext > k_p·k_c·F_M0/((k_p + k_t)·k_t) (:func:`module_count_peak`); with k = slope/L
    that is F_M0·L < F_ext·(k_p + k_t)·k_t/(k_p·k_c) in the slopes per unit strain.
    """
    return F_ext * (k_p_per_strain + k_t_per_strain) * k_t_per_strain / (k_p_per_strain * k_c)
