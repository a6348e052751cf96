"""Actuation: from actuator properties to the actuation pressure P_act.

SEA (§3.2, Eqs. 15–19, App. E) and TCPA (§3.4, Eqs. 20–24, App. F, Eqs. F8–F9). Functions
take and return SI mechanics (N, m, N/m) and work elementwise on numpy arrays as on floats.
"""

from __future__ import annotations

import numpy as np

ArrayLike = float | np.ndarray


# --------------------------------------------------------------------------- SEA


def sea_compression_from_force(
    F_motor: ArrayLike,
    F_ext: ArrayLike,
    k_s: ArrayLike,
    k_c: ArrayLike,
    phi_M: ArrayLike,
    k_p: ArrayLike,
    x_stop: ArrayLike,
    arrest_includes_F_ext: bool = True,
) -> ArrayLike:
    """Chamber compression x_c (m) from the motor force, Eq. 18.

    ``min(max(0, (F_motor − F_ext)/(k_c + φ_M k_p)), x_arrest)`` with the arrested
    compression ``x_arrest = (k_s·(L_max − x_ED) − F_ext)/(k_s + k_c + φ_M k_p)``. The paper's
    Eq. 17 omits F_ext in the arrested branch (``arrest_includes_F_ext=False`` gives the
    paper's literal form); force balance on the arrested chain includes it, and only then
    are the two branches continuous where they meet (see docs/model.md, open point 3).
    """
    k_par = k_c + phi_M * k_p
    free = np.maximum(0.0, (F_motor - F_ext) / k_par)
    arrest = (k_s * x_stop - (F_ext if arrest_includes_F_ext else 0.0)) / (k_s + k_par)
    return np.minimum(free, np.maximum(arrest, 0.0))


def sea_compression_from_position(x_act: ArrayLike, F_ext: ArrayLike, k_s: ArrayLike, k_par: ArrayLike,
                                  maximum=np.maximum) -> ArrayLike:
    """Chamber compression x_c (m) for a motor at position x_act (m), Eqs. 16–18.

    The motor compresses the series spring; the plate moves once the spring force exceeds
    F_ext: ``x_c = max(0, (k_s·x_act − F_ext)/(k_s + k_par))`` with ``k_par = k_c + φ_M k_p``.
    At the end stop (``x_act = L_max − x_ED``) this is the arrested branch of Eq. 17.
    ``maximum`` is ``np.maximum`` for arrays, the builtin ``max`` for a fast scalar path.
    """
    return maximum(0.0, (k_s * x_act - F_ext) / (k_s + k_par))


def sea_compression_rate(x_act: ArrayLike, dx_act: ArrayLike, F_ext: ArrayLike, k_s: ArrayLike, k_par: ArrayLike,
                         where=np.where) -> ArrayLike:
    """The rate of :func:`sea_compression_from_position` (m/s) for a motor moving at dx_act (m/s).

    ``k_s/(k_s + k_par)·dx_act`` once the series spring's force exceeds F_ext, else 0 (the plate
    rests). ``where`` is ``np.where`` for arrays or a scalar twin.
    """
    return where(k_s * x_act > F_ext, k_s / (k_s + k_par) * dx_act, 0.0)


def sea_motor_force(x_act: ArrayLike, x_c: ArrayLike, k_s: ArrayLike) -> ArrayLike:
    """Force in the series spring, F_motor = k_s·(x_act − x_c) (N)."""
    return k_s * (x_act - x_c)


def sea_motor_speed(F_motor: ArrayLike, duty: ArrayLike, v_free: ArrayLike, F_stall: ArrayLike,
                    maximum=np.maximum) -> ArrayLike:
    """Advance speed (m/s) of the linear motor under load F_motor (N), Appendix E.

    A linear force–velocity characteristic whose no-load speed and stall force both scale
    with the duty cycle: ``v = v_free·max(0, duty − F_motor/F_stall)``. Over the 1.5 s
    advance under a constant load this gives the linear force–stroke line of Fig. S5a,
    17.16 mm at zero load and full duty, shifted down in proportion to the duty. ``maximum``
    as :func:`sea_compression_from_position`.
    """
    return v_free * maximum(0.0, duty - F_motor / F_stall)


def sea_release_speed(travel: ArrayLike, P_drive_es: ArrayLike, S_release: ArrayLike,
                      v_max: ArrayLike) -> tuple[ArrayLike, ArrayLike]:
    """(motor retraction speed (m/s), time (s) to the plate's rest) of the release, Eq. E7.

    E7 lets the actuation pressure fall at the constant rate S (App. E: the release time
    scales with the end-systolic pressure and extrapolates through the origin). With the
    valves shut the actuation pressure is the drive pressure less the plate's term, so the
    drive pressure P_drive,ES (mmHg) must fall to zero at S: the plate comes to rest after
    t_rest = P_drive,ES/S (at least 1 ms). Over it the motor covers ``travel`` (m), the part of
    its travel over which the series spring moves the plate (x_act,ES − F_ext/k_s), at the
    constant speed travel/t_rest, capped at the motor's no-load speed ``v_max`` (and then the
    plate comes to rest later, at travel/v_max). With nothing to travel the motor returns at
    ``v_max``.
    """
    t_fall = np.maximum(P_drive_es / S_release, 1e-3)
    moves = travel > 0.0
    with np.errstate(divide="ignore", invalid="ignore"):
        v = np.where(moves, np.minimum(travel / t_fall, v_max), v_max)
        t_rest = np.where(moves, travel / v, t_fall)
    if np.ndim(v):
        return v, t_rest
    return float(v), float(t_rest)


# --------------------------------------------------------------------------- TCPA


def tcpa_delta_ED(F_ext: ArrayLike, k_c: ArrayLike, phi_M: ArrayLike, k_p: ArrayLike) -> ArrayLike:
    """End-diastolic elongation δ_ED = F_ext/(k_c + φ_M k_p) (m), Eq. 20."""
    return F_ext / (k_c + phi_M * k_p)


def tcpa_delta_ES(
    F_ext: ArrayLike,
    k_c: ArrayLike,
    phi_M: ArrayLike,
    k_p: ArrayLike,
    k_t: ArrayLike,
    F_M0: ArrayLike,
    gamma_I: ArrayLike = 1.0,
) -> ArrayLike:
    """End-systolic compression δ_ES (m), Eq. 22, with F_M0 and k_t scaled by γ_I (Eq. F9)."""
    return (phi_M * gamma_I * F_M0 - F_ext) / (k_c + phi_M * (k_p + gamma_I * k_t))


def tcpa_stroke(
    F_ext: ArrayLike,
    k_c: ArrayLike,
    phi_M: ArrayLike,
    k_p: ArrayLike,
    k_t: ArrayLike,
    F_M0: ArrayLike,
    gamma_I: ArrayLike = 1.0,
) -> ArrayLike:
    """Stroke Δx = δ_ED + δ_ES (m), Eq. 23."""
    return tcpa_delta_ED(F_ext, k_c, phi_M, k_p) + tcpa_delta_ES(F_ext, k_c, phi_M, k_p, k_t, F_M0, gamma_I)


# --------------------------------------------------------------------------- thermal response


def thermal_heating(t: ArrayLike, t_sys: float, tau_h: float) -> ArrayLike:
    """Systolic branch of Eq. F8: (1 − e^(−t/τ_h))/(1 − e^(−t_sys/τ_h)), 0 ≤ t ≤ t_sys."""
    return (1.0 - np.exp(-t / tau_h)) / (1.0 - np.exp(-t_sys / tau_h))


def thermal_heating_rate(t: ArrayLike, t_sys: float, tau_h: float) -> ArrayLike:
    """Time derivative of :func:`thermal_heating` (1/s)."""
    return np.exp(-t / tau_h) / (tau_h * (1.0 - np.exp(-t_sys / tau_h)))


def thermal_cooling(t: ArrayLike, t_sys: float, t_cycle: float, tau_c: float) -> ArrayLike:
    """Diastolic branch of Eq. F8, t_sys ≤ t ≤ t_cycle; 1 at t_sys and 0 at t_cycle."""
    residual = np.exp(-(t_cycle - t_sys) / tau_c)
    return (np.exp(-(t - t_sys) / tau_c) - residual) / (1.0 - residual)


def thermal_cooling_rate(t: ArrayLike, t_sys: float, t_cycle: float, tau_c: float) -> ArrayLike:
    """Time derivative of :func:`thermal_cooling` (1/s)."""
    return -np.exp(-(t - t_sys) / tau_c) / (tau_c * (1.0 - np.exp(-(t_cycle - t_sys) / tau_c)))


def thermal_template(t: ArrayLike, t_sys: float, t_cycle: float, tau_h: float, tau_c: float) -> ArrayLike:
    """Normalised thermal response T(t) of Eq. F8 (0 at end-diastole, 1 at end-systole).

    ``t`` is the time within the cycle (s), 0 ≤ t ≤ t_cycle.
    """
    t = np.asarray(t, dtype=float)
    out = np.where(t <= t_sys, thermal_heating(t, t_sys, tau_h), thermal_cooling(t, t_sys, t_cycle, tau_c))
    return out if out.ndim else float(out)


def thermal_periodic_bounds(t_sys: float, t_cycle: float, tau_h: float, tau_c: float) -> tuple[float, float]:
    """End-diastolic and end-systolic thermal state of the periodic reference protocol.

    The thermal state θ obeys dθ/dt = (u − θ)/τ_h with u = (I/I_ref)² while the current is
    on and dθ/dt = −θ/τ_c while it is off. Under the paper's protocol (u = 1 for t_sys, then
    off) its periodic solution runs between θ_ED and θ_ES returned here; the activation
    (θ − θ_ED)/(θ_ES − θ_ED) then equals Eq. F8 exactly (see docs/model.md, open point 6).
    """
    a = np.exp(-t_sys / tau_h)
    b = np.exp(-(t_cycle - t_sys) / tau_c)
    theta_es = (1.0 - a) / (1.0 - a * b)
    return float(theta_es * b), float(theta_es)


def thermal_activation(theta: ArrayLike, theta_on: ArrayLike, theta_full: ArrayLike, maximum=np.maximum) -> ArrayLike:
    """Activation a(θ) = max(0, θ − θ_on)/(θ_full − θ_on) (dimensionless).

    ``maximum`` is numpy's, or the builtin ``max`` for a fast scalar path.
    """
    return maximum(0.0, theta - theta_on) / (theta_full - theta_on)


def tcpa_muscle_activation(theta: float, theta_on: float, ds: float, d_ed: float, k1: float, F_ext: float,
                           n0: float, n1: float) -> float:
    """The rigid-body TCPA muscles' activation a(θ) (1) at the thermal state θ (1).

    ``a = max(0, (k1·s + F_ext)/(n0 − n1·s))`` with the shortening from free length
    s = (θ − θ_on)·ds − δ_ED above the activation onset θ_on, else −δ_ED (m): the activation
    whose stiff-actuator static equilibrium is the reduced model's compression (see
    :mod:`~softventricle.models.physics.rigid`); ``ds`` (m per unit θ), ``d_ed`` (m), ``k1`` (N/m),
    ``F_ext`` (N), ``n0`` (N), ``n1`` (N/m). The ``"force"`` model passes ds = 1/span,
    k1 = n0 = 1, n1 = d_ed = F_ext = 0. Plain floats (the coupled loop calls it every physics step).
    """
    s = (theta - theta_on) * ds - d_ed if theta > theta_on else -d_ed
    a = (k1 * s + F_ext) / (n0 - n1 * s)
    return a if a > 0.0 else 0.0
