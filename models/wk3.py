"""The conventional three-element Windkessel (WK3), Eq. 8, and the paper's Fig. 3c point.

The WK3 takes a pressure waveform and returns the outflow::

    Q·(1 + R1/R2) + C1·R1·dQ/dt = P/R2 + C1·dP/dt

It needs dP/dt of the measured signal, which amplifies sensor noise, and it has no valve
threshold and no end stop: fed with the AWK3's own systolic pressure it mis-predicts the
ejected volume. :func:`compare_volume` measures both effects.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from softventricle.models.parameters import Hydraulics


def wk3_flow(t: np.ndarray, P: np.ndarray, R1: float, R2: float, C1: float, Q0: float = 0.0) -> np.ndarray:
    """Outflow Q (mL/s) of Eq. 8 for a sampled pressure P(t) (mmHg, s).

    dP/dt is taken by finite differences of the samples (as one does with measured data);
    the linear ODE for Q is then integrated exactly over each sample interval with the
    forcing held linear, so the only approximation is the derivative of the signal.
    """
    t = np.asarray(t, dtype=float)
    P = np.asarray(P, dtype=float)
    if t.shape != P.shape or t.ndim != 1 or t.size < 2:
        raise ValueError("t and P must be 1-D arrays of the same length (at least 2 samples)")
    for name, v in (("R1", R1), ("R2", R2), ("C1", C1)):
        if not v > 0:
            raise ValueError(f"{name}={v} is out of range: must be > 0")
    dPdt = np.gradient(P, t)
    tau = C1 * R1 / (1.0 + R1 / R2)  # relaxation time of Q (s)
    gain = 1.0 / (1.0 + R1 / R2)
    forcing = gain * (P / R2 + C1 * dPdt)  # Q's equilibrium value at each sample (mL/s)
    Q = np.empty_like(P)
    Q[0] = Q0
    for k in range(P.size - 1):
        h = t[k + 1] - t[k]
        a = np.exp(-h / tau)
        f0, f1 = forcing[k], forcing[k + 1]
        slope = (f1 - f0) / h
        # exact solution of tau·dQ/dt = f(t) − Q with f linear on the interval
        Q[k + 1] = f1 - tau * slope + (Q[k] - f0 + tau * slope) * a
    return Q


@dataclass
class VolumeComparison:
    """WK3 versus AWK3 systolic volume (plain data; volumes in mL, times in s)."""

    t: np.ndarray
    V_awk3: np.ndarray
    V_wk3_clean: np.ndarray
    V_wk3_noisy: np.ndarray
    P_noisy: np.ndarray
    noise_mmHg: float
    sample_rate_Hz: float
    max_error_clean: float
    max_error_noisy: float
    sv_error_clean: float
    sv_error_noisy: float


def compare_volume(trace, hydraulics: Hydraulics, noise_mmHg: float = 0.5, sample_rate_Hz: float = 100.0,
                   seed: int = 0) -> VolumeComparison:
    """Feed the AWK3's systolic pressure to the WK3 and compare the volumes (Fig. 3c).

    The AWK3 trace is resampled at ``sample_rate_Hz`` over systole, Gaussian sensor noise of
    ``noise_mmHg`` (RMS) is added with a seeded generator, and the WK3 outflow is integrated
    into a volume from the same EDV, once from the clean and once from the noisy signal.

    Raises:
        ValueError: for a negative noise level or a non-positive sample rate.
    """
    if noise_mmHg < 0:
        raise ValueError(f"noise_mmHg={noise_mmHg} is out of range: must be ≥ 0")
    if not sample_rate_Hz > 0:
        raise ValueError(f"sample_rate_Hz={sample_rate_Hz} is out of range: must be > 0")
    t = np.arange(0.0, trace.t_sys, 1.0 / sample_rate_Hz)
    P = np.interp(t, trace.t, trace.P)
    V = np.interp(t, trace.t, trace.V)
    rng = np.random.default_rng(seed)
    P_noisy = P + rng.normal(0.0, noise_mmHg, size=P.shape)
    h = hydraulics

    def volume(p: np.ndarray) -> np.ndarray:
        q = wk3_flow(t, p, h.R1, h.R2, h.C1, Q0=0.0)
        return V[0] - np.concatenate([[0.0], np.cumsum(0.5 * (q[1:] + q[:-1]) * np.diff(t))])

    Vc, Vn = volume(P), volume(P_noisy)
    sv = V[0] - V.min()
    return VolumeComparison(
        t=t, V_awk3=V, V_wk3_clean=Vc, V_wk3_noisy=Vn, P_noisy=P_noisy, noise_mmHg=noise_mmHg,
        sample_rate_Hz=sample_rate_Hz, max_error_clean=float(np.max(np.abs(Vc - V))),
        max_error_noisy=float(np.max(np.abs(Vn - V))), sv_error_clean=float((V[0] - Vc.min()) - sv),
        sv_error_noisy=float((V[0] - Vn.min()) - sv),
    )
