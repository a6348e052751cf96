"""The step formulas every fixed-step integrator of the model shares, written once.

* :func:`rk4_step` — one classical Runge–Kutta step of the state (P, V, z). The physics
  interface (:mod:`~softventricle.models.physics.interface`), the batched solver's numpy path
  and its compiled kernel (:mod:`~softventricle.models.physics.kernel`, which compiles this
  very function) all take their steps with it.
* :func:`parabola_peak` — the vertex of the parabola through three equally spaced samples,
  with which the batched solvers refine the peak pressure between step points.

Plain arithmetic only, so the same source runs on floats, on numpy arrays and under numba.
"""

from __future__ import annotations


def rk4_combine(y, k1, k2, k3, k4, sixth):
    """The RK4 update y + (h/6)·(k1 + 2·(k2 + k3) + k4), with ``sixth`` = h/6 (s)."""
    return y + sixth * (k1 + 2.0 * (k2 + k3) + k4)


def rk4_step(rate, ctx, tau, P, V, z, h, tau_next):
    """One classical RK4 step of size ``h`` (s) from cycle time ``tau`` (s) for the state (P, V, z).

    ``rate(ctx, tau, P, V, z)`` returns a tuple whose first three entries are dP/dt (mmHg/s),
    dV/dt (mL/s) and dz/dt (actuator state per s); ``ctx`` is passed through untouched.
    ``tau_next`` is the time at the step's end, passed in so that a run of steps can compute it
    as t0 + k·h (no drift from repeated additions). Returns the new (P, V, z).
    """
    half = 0.5 * h
    mid = tau + half
    k1 = rate(ctx, tau, P, V, z)
    k2 = rate(ctx, mid, P + half * k1[0], V + half * k1[1], z + half * k1[2])
    k3 = rate(ctx, mid, P + half * k2[0], V + half * k2[1], z + half * k2[2])
    k4 = rate(ctx, tau_next, P + h * k3[0], V + h * k3[1], z + h * k3[2])
    sixth = h / 6.0
    return (rk4_combine(P, k1[0], k2[0], k3[0], k4[0], sixth),
            rk4_combine(V, k1[1], k2[1], k3[1], k4[1], sixth),
            rk4_combine(z, k1[2], k2[2], k3[2], k4[2], sixth))


def parabola_peak(p_before, p_mid, p_after):
    """Vertex value of the parabola through three equally spaced samples (mmHg).

    p_mid + (p_after − p_before)²/(8·(2·p_mid − p_before − p_after)); the caller ensures
    p_mid is a local maximum (the denominator then is positive).
    """
    return p_mid + (p_after - p_before) ** 2 / (8.0 * (2.0 * p_mid - p_before - p_after))
