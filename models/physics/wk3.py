"""The conventional three-element Windkessel (WK3), Eq. 8, and the paper's Fig. 3c point.

Eq. 8 relates the pressure P and the outflow Q of a proximal resistance R1 in series with
a distal resistance R2 in parallel with a compliance C1 (the RCR block of svZeroDSolver with
Rp = R1, Rd = R2, C = C1, Pd = 0)::

    Q·(1 + R1/R2) + C1·R1·dQ/dt = P/R2 + C1·dP/dt

Two directions:

* :func:`wk3_flow` — pressure in, flow out, as the paper uses it. It needs dP/dt of the
  measured signal, which amplifies sensor noise, and it has no valve threshold and no end
  stop: fed with the AWK3's own pressure it mis-predicts the chamber's volume
  (:func:`compare_volume` measures both effects over a whole cycle, Fig. 3c).
* :func:`wk3_pressure` — flow in, pressure out (the usual afterload model):
  P = R1·Q + P_c with C1·dP_c/dt = Q − P_c/R2, integrated exactly for a piecewise-linear
  flow, and periodic on request. A test checks it against svZeroDSolver's RCR block.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from softventricle.models.physics.parameters import Hydraulics


def _check_rc(R1: float, R2: float, C1: float) -> None:
    for name, v in (("R1", R1), ("R2", R2), ("C1", C1)):
        if not (np.isfinite(v) and v > 0):
            raise ValueError(f"{name}={v} is out of range: must be > 0")


def _check_samples(t: np.ndarray, y: np.ndarray, name: str) -> None:
    if t.shape != y.shape or t.ndim != 1 or t.size < 2:
        raise ValueError(f"t and {name} must be 1-D arrays of the same length (at least 2 samples)")
    if not (np.all(np.isfinite(t)) and np.all(np.isfinite(y))):
        raise ValueError(f"t and {name} must be finite")
    if not np.all(np.diff(t) > 0):
        raise ValueError("t must increase strictly")


def _exact_linear_relaxation(t: np.ndarray, forcing: np.ndarray, tau: float, y0: float) -> np.ndarray:
    """y(t) of tau·dy/dt = f(t) − y for f linear between samples, exactly (y(t0) = y0)."""
    y = np.empty_like(forcing)
    y[0] = y0
    for k in range(forcing.size - 1):
        h = t[k + 1] - t[k]
        a = np.exp(-h / tau)
        f0, f1 = forcing[k], forcing[k + 1]
        slope = (f1 - f0) / h
        y[k + 1] = f1 - tau * slope + (y[k] - f0 + tau * slope) * a
    return y


def wk3_flow(t: np.ndarray, P: np.ndarray, R1: float, R2: float, C1: float, Q0: float = 0.0) -> np.ndarray:
    """Outflow Q (mL/s) of Eq. 8 for a sampled pressure P(t) (mmHg, s).

    dP/dt is taken by finite differences of the samples (as one does with measured data);
    the linear ODE for Q is then integrated exactly over each sample interval with the
    forcing held linear, so the only approximation is the derivative of the signal.

    Sampling: the central difference of dP/dt is second order, except where dP/dt jumps
    (the valve opening, the SEA end stop), where it smears the jump over two samples. The
    error therefore falls as h²: fed the SEA preset's systolic pressure, the largest error
    against 1 ms sampling is 0.004 % of the peak flow at 10 ms, 0.03 % at 30 ms and 0.3 % at
    100 ms, and it sits at the valve opening (``tests/test_wk3.py`` checks the h² law). With
    a sharper kink (a stiffer wall, a faster actuator) keep h below the pressure's rise time.
    """
    t = np.asarray(t, dtype=float)
    P = np.asarray(P, dtype=float)
    _check_samples(t, P, "P")
    _check_rc(R1, R2, C1)
    dPdt = np.gradient(P, t)
    tau = C1 * R1 / (1.0 + R1 / R2)  # relaxation time of Q (s)
    forcing = (P / R2 + C1 * dPdt) / (1.0 + R1 / R2)  # Q's equilibrium value at each sample (mL/s)
    return _exact_linear_relaxation(t, forcing, tau, Q0)


def wk3_pressure(
    t: np.ndarray, Q: np.ndarray, R1: float, R2: float, C1: float, P_distal: float = 0.0, periodic: bool = True
) -> np.ndarray:
    """Pressure P (mmHg) at the inlet of the WK3 for a sampled inflow Q(t) (mL/s, s).

    P = R1·Q + P_c with C1·dP_c/dt = Q − (P_c − P_distal)/R2, integrated exactly with Q
    linear between samples. With ``periodic`` the samples are one period (Q[−1] = Q[0]) and
    P_c starts at its periodic value (closed form, no cycles to iterate); otherwise at
    P_distal.

    Raises:
        ValueError: for malformed samples, non-positive elements, or a non-periodic flow.
    """
    t = np.asarray(t, dtype=float)
    Q = np.asarray(Q, dtype=float)
    _check_samples(t, Q, "Q")
    _check_rc(R1, R2, C1)
    if periodic and not np.isclose(Q[-1], Q[0], rtol=1e-9, atol=1e-12 * max(1.0, np.abs(Q).max())):
        raise ValueError(f"Q[-1]={Q[-1]} differs from Q[0]={Q[0]}: periodic=True needs one whole period")
    tau = R2 * C1
    forcing = P_distal + R2 * Q  # P_c's equilibrium value at each sample (mmHg)
    if periodic:
        # P_c(T) is affine in P_c(0): solve P_c(T) = P_c(0)
        zero = _exact_linear_relaxation(t, forcing, tau, 0.0)[-1]
        gain = np.exp(-(t[-1] - t[0]) / tau)
        P_c0 = zero / (1.0 - gain)
    else:
        P_c0 = P_distal
    return R1 * Q + _exact_linear_relaxation(t, forcing, tau, P_c0)


@dataclass
class VolumeComparison:
    """WK3 (pressure in) against AWK3 over one whole cycle (plain data; Fig. 3c).

    Volumes in mL, flows in mL/s, pressures in mmHg, dP/dt in mmHg/s, times in s. ``*_clean``
    is the WK3 fed the AWK3's pressure as sampled, ``*_noisy`` the same with sensor noise.
    """

    t: np.ndarray
    P: np.ndarray
    P_noisy: np.ndarray
    dPdt_clean: np.ndarray
    dPdt_noisy: np.ndarray
    Q_awk3: np.ndarray
    Q_wk3_clean: np.ndarray
    Q_wk3_noisy: np.ndarray
    V_awk3: np.ndarray
    V_wk3_clean: np.ndarray
    V_wk3_noisy: np.ndarray
    noise_mmHg: float
    sample_rate_Hz: float
    max_error_clean: float
    max_error_noisy: float
    sv_error_clean: float
    sv_error_noisy: float
    noise_volume_error: float
    dPdt_noise_rms: float
    flow_noise_rms: float


def compare_volume(trace, hydraulics: Hydraulics, noise_mmHg: float = 0.5, sample_rate_Hz: float = 100.0,
                   seed: int = 0) -> VolumeComparison:
    """Feed the AWK3's pressure to the WK3 over the whole cycle and compare (Fig. 3c).

    The AWK3 trace is resampled at ``sample_rate_Hz`` over the cycle, Gaussian sensor noise of
    ``noise_mmHg`` (RMS) is added with a seeded generator, and the WK3 outflow of Eq. 8 is
    integrated into a volume from the same start, once from the clean and once from the noisy
    signal. Two errors come apart:

    * structural — the WK3 has no valve threshold, no end stop and no filling path, so its
      volume leaves the AWK3's from the start of IVC and drifts through diastole
      (``max_error_clean``; ``sv_error_*`` the WK3's volume change over the AWK3's ejection, from
      its largest volume to its smallest, less the AWK3's SV);
    * noise — dP/dt of the samples amplifies the sensor noise by the sample rate
      (``dPdt_noise_rms``), but Eq. 8 integrated exactly relaxes the flow with
      C1·R1/(1 + R1/R2), which smooths most of it out again (``flow_noise_rms``) before the
      volume integrates it (``noise_volume_error``, the largest |V_noisy − V_clean|).

    Raises:
        ValueError: for a negative noise level or a non-positive sample rate.
    """
    if noise_mmHg < 0:
        raise ValueError(f"noise_mmHg={noise_mmHg} is out of range: must be ≥ 0")
    if not sample_rate_Hz > 0:
        raise ValueError(f"sample_rate_Hz={sample_rate_Hz} is out of range: must be > 0")
    ts, i = np.unique(trace.t, return_index=True)
    t_end = float(ts[-1])
    t = np.arange(0.0, t_end + 0.5 / sample_rate_Hz, 1.0 / sample_rate_Hz)
    t = t[t <= t_end]
    P, V, Q = (np.interp(t, ts, np.asarray(y)[i]) for y in (trace.P, trace.V, trace.Q))
    rng = np.random.default_rng(seed)
    P_noisy = P + rng.normal(0.0, noise_mmHg, size=P.shape)
    h = hydraulics

    def volume(q: np.ndarray) -> np.ndarray:
        return V[0] - np.concatenate([[0.0], np.cumsum(0.5 * (q[1:] + q[:-1]) * np.diff(t))])

    qc, qn = wk3_flow(t, P, h.R1, h.R2, h.C1, Q0=0.0), wk3_flow(t, P_noisy, h.R1, h.R2, h.C1, Q0=0.0)
    Vc, Vn = volume(qc), volume(qn)
    ed, es = int(np.argmax(V)), int(np.argmin(V))  # the AWK3's inlet and outlet closures
    sv = V[ed] - V[es]
    dc, dn = np.gradient(P, t), np.gradient(P_noisy, t)
    return VolumeComparison(
        t=t, P=P, P_noisy=P_noisy, dPdt_clean=dc, dPdt_noisy=dn, Q_awk3=Q, Q_wk3_clean=qc, Q_wk3_noisy=qn,
        V_awk3=V, V_wk3_clean=Vc, V_wk3_noisy=Vn, noise_mmHg=noise_mmHg, sample_rate_Hz=sample_rate_Hz,
        max_error_clean=float(np.max(np.abs(Vc - V))), max_error_noisy=float(np.max(np.abs(Vn - V))),
        sv_error_clean=float(Vc[ed] - Vc[es] - sv), sv_error_noisy=float(Vn[ed] - Vn[es] - sv),
        noise_volume_error=float(np.max(np.abs(Vn - Vc))), dPdt_noise_rms=float(np.std(dn - dc)),
        flow_noise_rms=float(np.std(qn - qc)),
    )
