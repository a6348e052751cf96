"""Two solvers for one model: an event-aware reference and a fast batched integrator.

* :func:`solve_reference` integrates one parameter set with scipy's ``solve_ivp``
  (DOP853), stopping at every switch of the piecewise right-hand side — valve opening and
  closing, the SEA end stop, the end of the SEA release, the plate starting to move against
  F_ext, the TCPA activation onset — so that no step straddles a kink, and iterates whole
  cycles to the periodic steady state.
* :func:`solve_batched` advances N parameter sets at once with a fixed-step classical
  Runge–Kutta (RK4) scheme on numpy arrays, segment by segment (advance, hold, diastole),
  and iterates to the periodic steady state by the same criterion.

Both return :class:`CycleTrace` objects over one periodic cycle (0 ≤ t ≤ t_cycle).
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np
from scipy.integrate import solve_ivp

from softventricle.models import awk3
from softventricle.models.awk3 import Coefficients


@dataclass
class CycleTrace:
    """One periodic cycle as arrays (plain data).

    Attributes:
        t: time within the cycle (s).
        P: chamber pressure (mmHg).
        V: chamber volume (mL).
        Q_in: inflow through the inlet valve (mL/s, ≥ 0).
        Q_out: outflow through the outlet valve (mL/s, ≥ 0).
        P_act: actuation pressure, the compressive stress the actuator transmits to the
            chamber, max(0, P_wall) (mmHg, ≥ 0).
        P_recoil: recoil of the stretched wall once the actuator has retracted past the
            plate, min(0, P_wall) (mmHg, ≤ 0).
        z: actuator state, SEA motor position (m) or TCPA thermal state (1).
        dPdt: dP/dt from the model's right-hand side (mmHg/s).
        phase: label per sample, one of IVC, ejection, IVR, filling.
        t_sys: systole duration (s).
        cycles: cycles integrated to reach the periodic state.
        periodic_error: largest change of (P mmHg, V mL) over the last cycle.
    """

    t: np.ndarray
    P: np.ndarray
    V: np.ndarray
    Q_in: np.ndarray
    Q_out: np.ndarray
    P_act: np.ndarray
    P_recoil: np.ndarray
    z: np.ndarray
    dPdt: np.ndarray
    phase: np.ndarray
    t_sys: float
    cycles: int
    periodic_error: float

    @property
    def Q(self) -> np.ndarray:
        """Net flow out of the chamber, Q_out − Q_in (mL/s): −dV/dt."""
        return self.Q_out - self.Q_in

    @property
    def P_wall(self) -> np.ndarray:
        """Wall stress P_act + P_recoil (mmHg), the term that drives the circuit."""
        return self.P_act + self.P_recoil


def segments(c: Coefficients) -> list[tuple[float, float, bool, bool]]:
    """Integration segments of one cycle: (t0, t1, systole, motor advancing)."""
    if c.kind == "sea" and 0 < c.t_adv < c.t_sys:
        return [(0.0, c.t_adv, True, True), (c.t_adv, c.t_sys, True, False), (c.t_sys, c.t_cycle, False, False)]
    advancing = c.kind == "sea"
    return [(0.0, c.t_sys, True, advancing), (c.t_sys, c.t_cycle, False, False)]


def _eval(tau: float, y, c: Coefficients, systole: bool, advancing: bool, release=awk3.NO_RELEASE):
    P, V, z = y
    if systole:
        return awk3.rhs_systole(tau, P, V, z, c, advancing)
    return awk3.rhs_diastole(tau, P, V, z, c, release)


# --------------------------------------------------------------------------- reference


def _switches(c: Coefficients, systole: bool, advancing: bool, release=awk3.NO_RELEASE):
    """Event functions g(t, y) whose zero marks a kink of the right-hand side.

    Each comes with the state component to clamp onto the switching surface, or None.
    Both valves open and close in either phase.
    """
    ev = [(lambda t, y: y[0] - c.P_th, None), (lambda t, y: c.P_ref - y[0], None)]
    if c.kind == "sea":
        ev.append((lambda t, y: c.k_s * y[2] - c.F_ext, None))
        if systole and advancing:
            ev.append((lambda t, y: y[2] - c.x_stop, ("z", float(c.x_stop))))

            def stall(t, y):
                x_c = max(0.0, (c.k_s * y[2] - c.F_ext) / (c.k_s + c.k_par))
                return c.duty - c.k_s * (y[2] - x_c) / c.F_stall

            ev.append((stall, None))
        if not systole:
            ev.append((lambda t, y: y[2], ("z", 0.0)))
            t_end = c.t_sys + release[2]
            ev.append((lambda t, y: t - t_end, None))
    elif c.thermal:
        ev.append((lambda t, y: y[2] - c.theta_on, None))
    return ev


def _integrate_segment(c, y0, t0, t1, systole, advancing, rtol, atol, t_eval):
    """Integrate one segment, restarting at every switch; returns (t, Y) samples and y1."""
    release = awk3.NO_RELEASE if systole else awk3.sea_release(y0[0], y0[1], y0[2], c)

    def f(t, y):
        dP, dV, dz = _eval(t, y, c, systole, advancing, release)[:3]
        return [float(dP), float(dV), float(dz)]

    switches = _switches(c, systole, advancing, release)
    ts, ys = [np.array([t0])], [np.asarray(y0, dtype=float)[:, None]]
    t, y = t0, np.asarray(y0, dtype=float)
    last = None  # (index, direction) of the switch we stand on
    held: set[int] = set()  # clamped switches (end stop, end of release): final in this segment
    skip: int | None = None  # a switch that just fired again without progress: the state slides along it
    for _ in range(10_000):
        events, index = [], []
        for i, (g, _clamp) in enumerate(switches):
            if i in held or i == skip:
                continue
            g0 = g(t, y)
            if last is not None and last[0] == i:
                direction = -last[1]
            elif abs(g0) < 1e-12:
                # standing on this switch: arm it only for coming back across it
                delta = 1e-9 * max(1.0, t1 - t0)
                ahead = g(t + delta, y + delta * np.asarray(f(t, y)))
                if abs(ahead) < 1e-15:
                    continue  # not moving off it: it cannot fire from here
                direction = -1.0 if ahead > 0 else 1.0
            else:
                direction = 0.0

            def ev(tt, yy, g=g):
                return g(tt, yy)

            ev.terminal = True
            ev.direction = direction
            events.append(ev)
            index.append(i)
        sol = solve_ivp(
            f, (t, t1), y, method="DOP853", rtol=rtol, atol=atol, events=events, dense_output=t_eval.size > 0
        )
        if sol.status == -1:
            raise RuntimeError(f"reference solver failed: {sol.message}")
        t_end = float(sol.t[-1])
        if t_eval.size:
            grid = t_eval[(t_eval > t) & (t_eval < t_end)]
            if grid.size:
                ts.append(grid)
                ys.append(sol.sol(grid))
        if sol.status == 0:
            y = sol.y[:, -1]
            ts.append(np.array([t1]))
            ys.append(np.asarray(y)[:, None])
            return np.concatenate(ts), np.concatenate(ys, axis=1), np.asarray(y)
        # a switch fired
        k = next(j for j, te in enumerate(sol.t_events) if te.size)
        hit = index[k]
        t_hit, y_hit = float(sol.t_events[k][0]), np.array(sol.y_events[k][0], dtype=float)
        g = switches[hit][0]
        direction = 1.0 if g(t, y) < 0 else -1.0
        clamp = switches[hit][1]
        if clamp is not None:
            y_hit[2] = clamp[1]
            held.add(hit)
        ts.append(np.array([t_hit]))
        ys.append(y_hit[:, None])
        # an equilibrium on a valve's switching surface (P → P_ref at the end of filling) makes
        # the same switch fire again and again without progress: the flow is continuous there,
        # so integrate through it once without that event
        skip = hit if last is not None and last[0] == hit and t_hit - t < 1e-9 * max(1.0, t1 - t0) else None
        t, y, last = t_hit, y_hit, (hit, direction)
        if t1 - t < 1e-12:
            return np.concatenate(ts), np.concatenate(ys, axis=1), y
    raise RuntimeError("reference solver: too many switches in one segment (chattering)")


def _cycle_reference(c, y0, rtol, atol, t_eval):
    ts, ys = [], []
    y = np.asarray(y0, dtype=float)
    for t0, t1, systole, advancing in segments(c):
        t, Y, y = _integrate_segment(c, y, t0, t1, systole, advancing, rtol, atol, t_eval)
        ts.append(t)
        ys.append(Y)
    return np.concatenate(ts), np.concatenate(ys, axis=1), y


def aitken(y0, y1, y2, axis: int = 0):
    """Vector Aitken Δ² extrapolation of a linearly converging sequence y0, y1, y2.

    The periodic-state iteration converges linearly, at a rate r set by the slowest mode of
    the cycle map (it may alternate, r < 0, or creep, r → 1, near the valve-opening
    threshold). r is estimated along that mode as ⟨Δy2, Δy1⟩/⟨Δy1, Δy1⟩ over ``axis`` (the
    state components), and the limit is y2 + r/(1 − r)·Δy2. Where |r| ≥ 0.95 or the two steps
    are not aligned (the map has no single dominant mode yet) y2 is returned unchanged.
    """
    d1, d2 = y1 - y0, y2 - y1
    n11 = np.sum(d1 * d1, axis=axis)
    n22 = np.sum(d2 * d2, axis=axis)
    n12 = np.sum(d1 * d2, axis=axis)
    with np.errstate(divide="ignore", invalid="ignore"):
        r = np.where(n11 > 0, n12 / n11, 0.0)
        aligned = n12 * n12 >= 0.98 * n11 * n22
    ok = aligned & (np.abs(r) < 0.95) & (n11 > 0)
    gain = np.where(ok, r / (1.0 - np.where(ok, r, 0.0)), 0.0)
    return y2 + np.expand_dims(gain, axis) * d2


def _periodic_error(y0, y1) -> float:
    return float(max(abs(y1[0] - y0[0]), abs(y1[1] - y0[1])))


def solve_reference(
    c: Coefficients,
    samples: int = 3001,
    tol: float = 1e-6,
    max_cycles: int = 200,
    rtol: float = 1e-10,
    atol: float = 1e-10,
) -> CycleTrace:
    """Periodic cycle of one parameter set with the event-aware reference solver.

    Cycles are integrated from :func:`awk3.initial_state` until pressure (mmHg) and
    volume (mL) at the end of a cycle match its start within ``tol``.

    Raises:
        ValueError: if ``c`` is a batch.

    Warns:
        RuntimeWarning: if no periodic state is reached within ``max_cycles``.
    """
    if c.size is not None:
        raise ValueError("solve_reference takes one parameter set; use solve_batched for a batch")
    y = np.array([float(v) for v in awk3.initial_state(c)])
    t_eval = np.linspace(0.0, c.t_cycle, samples)
    err = np.inf
    history = [y]
    n = 0
    for n in range(1, max_cycles + 1):  # noqa: B007 - n is reported after the loop
        y_end = _cycle_reference(c, y, rtol, atol, np.array([]))[2]
        err = _periodic_error(y, y_end)
        y = y_end
        if err < tol:
            break
        history.append(y)
        if len(history) == 3:
            if err > 10.0 * tol:  # near the noise floor of the integration, plain iteration is safer
                y = aitken(*(h[:2] for h in history)).tolist() + [y[2]]
                y = np.array(y)
            history = [y]
    else:
        warnings.warn(f"no periodic state after {max_cycles} cycles (last change {err:.3g} mmHg/mL); "
                      "the cycle reported is the last one", RuntimeWarning, stacklevel=2)
    t, Y, _ = _cycle_reference(c, y, rtol, atol, t_eval)
    order = np.argsort(t, kind="stable")
    t, Y = t[order], Y[:, order]
    return _trace(c, t, Y, n, err)


def _trace(c: Coefficients, t, Y, cycles: int, err: float) -> CycleTrace:
    P, V, z = Y
    at_es = (np.interp(c.t_sys, t, Y[k]) for k in range(3))
    release = awk3.sea_release(*at_es, c)
    out = np.empty((4, t.size))
    for k, tk in enumerate(t):
        systole = tk < c.t_sys
        advancing = c.kind == "sea" and tk < c.t_adv
        dP, _, _, P_wall, Q_in, Q_out = _eval(tk, (P[k], V[k], z[k]), c, systole, advancing, release)
        out[:, k] = dP, P_wall, Q_in, Q_out
    dPdt, P_wall, Q_in, Q_out = out
    return trace_from_samples(c, t, P, V, z, dPdt, P_wall, Q_in, Q_out, cycles, err)


def trace_from_samples(c: Coefficients, t, P, V, z, dPdt, P_wall, Q_in, Q_out, cycles: int,
                       err: float) -> CycleTrace:
    """A :class:`CycleTrace` from sampled arrays, the phases labelled from the valve flows."""
    P_wall = np.asarray(P_wall, dtype=float)
    return CycleTrace(t=t, P=P, V=V, Q_in=np.asarray(Q_in, dtype=float), Q_out=np.asarray(Q_out, dtype=float),
                      P_act=np.maximum(P_wall, 0.0), P_recoil=np.minimum(P_wall, 0.0), z=z, dPdt=dPdt,
                      phase=awk3.label_phases(t, Q_in, Q_out, c.t_sys), t_sys=c.t_sys, cycles=cycles,
                      periodic_error=err)


# --------------------------------------------------------------------------- batched


@dataclass
class BatchResult:
    """Per-set results of :func:`solve_batched` (arrays of shape (N,))."""

    EDV: np.ndarray
    ESV: np.ndarray
    SV: np.ndarray
    P_max: np.ndarray
    EDP: np.ndarray
    cycles: int
    periodic_error: np.ndarray
    traces: list[CycleTrace] | None = None


def _steps(t0: float, t1: float, dt: float) -> int:
    return max(1, int(np.ceil((t1 - t0) / dt - 1e-9)))


def _take(c: Coefficients, idx: np.ndarray) -> Coefficients:
    """The sub-batch ``idx`` of a batch of coefficients."""
    out = {}
    for name in Coefficients.__dataclass_fields__:
        v = getattr(c, name)
        out[name] = v[idx] if isinstance(v, np.ndarray) else v
    return Coefficients(**out)


def _rk4_combine(y, k1, k2, k3, k4, sixth):
    """The RK4 update y + sixth·(k1 + 2·(k2 + k3) + k4), in place on a temporary for arrays."""
    if isinstance(k2, np.ndarray) and k2.ndim and isinstance(y, np.ndarray):
        acc = k2 + k3
        acc *= 2.0
        acc += k1
        acc += k4
        acc *= sixth
        acc += y
        return acc
    return y + sixth * (k1 + 2.0 * (k2 + k3) + k4)


def _rk4_segment(rate, state: list, t0: float, h: float, n: int, clamp, on_step) -> list:
    """``n`` classical RK4 steps of size h for a list of state arrays.

    ``rate(tau, state)`` returns the list of their rates, ``clamp`` projects a state back
    onto its bounds and ``on_step(t, state)`` sees every step.
    """
    half, sixth = 0.5 * h, h / 6.0
    for k in range(n):
        tau = t0 + k * h
        k1 = rate(tau, state)
        k2 = rate(tau + half, [y + half * d for y, d in zip(state, k1, strict=True)])
        k3 = rate(tau + half, [y + half * d for y, d in zip(state, k2, strict=True)])
        k4 = rate(tau + h, [y + h * d for y, d in zip(state, k3, strict=True)])
        state = [_rk4_combine(y, a, b, cc, d, sixth) for y, a, b, cc, d in zip(state, k1, k2, k3, k4, strict=True)]
        state = clamp(state)
        on_step(tau + h, state)
    return state


def _refine_peak(P_max: np.ndarray, last: list, P: np.ndarray) -> None:
    """Update the running peak pressure with the step's new sample ``P`` (in place).

    A sample that is a local maximum of its neighbours (equal steps, no kink between them) is
    replaced by the vertex of the parabola through the three, so the peak between step points
    is found to O(h³) rather than O(h²). ``last`` holds the two previous samples.
    """
    p1, p2 = last
    if p2 is not None:
        peak = (p1 >= p2) & (p1 > P)
        if peak.any():
            curv = np.where(peak, 2.0 * p1 - p2 - P, 1.0)
            np.maximum(P_max, np.where(peak, p1 + (P - p2) ** 2 / (8.0 * curv), P_max), out=P_max)
    np.maximum(P_max, P, out=P_max)
    last[0], last[1] = P, p1


def _cycle_batched(c: Coefficients, P, V, z, dt: float, record: bool):
    """One cycle of RK4 for a batch; returns the end state, EDV, P_max, V_min and samples."""
    V0 = V.copy()
    P_max = P.copy()
    V_min = V.copy()
    rows = [(0.0, P.copy(), V.copy(), z.copy())] if record else None
    z_static = c.kind == "tcpa" and not c.thermal  # the Eq. F8 template: z plays no part

    for t0, t1, systole, advancing in segments(c):
        release = awk3.NO_RELEASE if systole else awk3.sea_release(P, V, z, c)

        if z_static:

            def rate(tau, y, systole=systole, advancing=advancing, z=z):
                r = _eval(tau, (y[0], y[1], z), c, systole, advancing)
                return [r[0], r[1]]

            state = [P, V]
        else:

            def rate(tau, y, systole=systole, advancing=advancing, release=release):
                r = _eval(tau, y, c, systole, advancing, release)
                return [r[0], r[1], r[2]]

            state = [P, V, z]

        if c.kind == "sea":

            def clamp(y, systole=systole):
                y[2] = np.minimum(y[2], c.x_stop) if systole else np.maximum(y[2], 0.0)
                return y
        else:

            def clamp(y):
                return y

        last = [P, None]  # P one and two steps back, within one run of equal steps

        def on_step(t, y, z=z, last=last):
            _refine_peak(P_max, last, y[0])
            np.minimum(V_min, y[1], out=V_min)
            if record:
                rows.append((t, y[0].copy(), y[1].copy(), (y[2] if len(y) > 2 else z).copy()))

        # the SEA's E7 release ends (drive rate jumps) at t_sys + t_release, a time of its own
        # for each set: a segment boundary per set, with per-set steps on either side of it
        if c.kind == "sea" and not systole:
            t_split = t0 + np.clip(release[2], 0.0, t1 - t0)
            parts = [(t0 + 0.0 * t_split, t_split), (t_split, t1 + 0.0 * t_split)]
        else:
            parts = [(t0, t1)]
        for a, b in parts:
            last[0], last[1] = state[0], None
            n = _steps(0.0, float(np.max(b - a)), dt)
            state = _rk4_segment(rate, state, a, (b - a) / n, n, clamp, on_step)
        P, V = state[0], state[1]
        if not z_static:
            z = state[2]
    return P, V, z, V0, P_max, V_min, rows


def fastest_rate(c: Coefficients) -> float:
    """An upper bound of the model's fastest rate (1/s) over the batch (see :func:`set_rates`)."""
    return float(np.max(set_rates(c)))


def set_rates(c: Coefficients) -> np.ndarray:
    """An upper bound of the model's fastest rate (1/s), per parameter set.

    The pressure–volume dynamics are linear between switches, with 2×2 Jacobians whose
    eigenvalues are bounded by max(|trace|, √det); E = k_c/A_c² and R_v is the resistance of
    the open valve (R2 outlet, R4 inlet; at most one is open). Systole: trace =
    −(1 + R1/R_v)/(R1·C1), det = E/(R1·C1·R_v). Diastole: trace = −((E + 1/C2)/R_v + 1/(R3·C2)),
    det = E/(R_v·R3·C2). RK4 is stable for rate·dt < 2.78.
    """
    E = c.K / c.ml_per_m
    rates = []
    for R_v in (c.R2, c.R4):
        rates.append(np.maximum((1.0 + c.R1 / R_v) / (c.R1 * c.C1), np.sqrt(E / (c.R1 * c.C1 * R_v))))
        rates.append(np.maximum((E + 1.0 / c.C2) / R_v + 1.0 / (c.R3 * c.C2), np.sqrt(E / (R_v * c.R3 * c.C2))))
    return np.atleast_1d(np.maximum.reduce(rates))


def _iterate_periodic(c: Coefficients, P, V, z, dt: float, tol: float, max_cycles: int):
    """Iterate whole cycles of a batch (in place on P, V, z) until each set is periodic.

    Converged sets drop out, and every two cycles the slow sets are extrapolated with
    :func:`aitken` (Steffensen's method). P, V, z are left at the start of each set's last
    cycle. Returns the cycles each set used, the change over its last cycle, and that
    cycle's EDV, P_max, V_min (mL, mmHg, mL).
    """
    n_sets = P.shape[0]
    cycles = np.zeros(n_sets, dtype=int)
    last_err = np.zeros(n_sets)
    summary = np.zeros((3, n_sets))
    active = np.arange(n_sets)
    history: list[tuple[np.ndarray, np.ndarray]] = []
    for _ in range(max_cycles):
        ca = _take(c, active)
        P0, V0 = P[active], V[active]
        P1, V1, z1, EDV, P_max, V_min, _ = _cycle_batched(ca, P0, V0, z[active], dt, False)
        err = np.maximum(np.abs(P1 - P0), np.abs(V1 - V0))
        keep = err >= tol
        done = active[~keep]
        summary[:, done] = np.array([EDV, P_max, V_min])[:, ~keep]
        last_err[active] = err
        if not history:
            history.append((P0, V0))
        history = [(hp[keep], hv[keep]) for hp, hv in history]
        history.append((P1[keep], V1[keep]))
        # converged sets keep the start of their last cycle; the others move on
        idx = active[keep]
        P[idx], V[idx], z[idx] = P1[keep], V1[keep], z1[keep]
        cycles[active] += 1
        active = idx
        if active.size == 0:
            return cycles, last_err, summary
        if len(history) == 3:
            ext = aitken(*(np.stack(h) for h in history))
            P[active], V[active] = ext[0], ext[1]
            history = []
    warnings.warn(f"{active.size} parameter sets have no periodic state after {max_cycles} cycles; "
                  "their periodic_error says by how much", RuntimeWarning, stacklevel=5)
    summary[:, active] = np.array([EDV, P_max, V_min])[:, keep]
    return cycles, last_err, summary


def solve_batched(
    c: Coefficients,
    dt: float = 0.1,
    tol: float = 1e-4,
    max_cycles: int = 100,
    record: bool = False,
    warm_dt: float = 0.5,
) -> BatchResult:
    """Periodic cycles of a batch of parameter sets with fixed-step RK4 (step ``dt`` in s).

    Each set iterates whole cycles from :func:`awk3.initial_state` until its end-of-cycle
    pressure (mmHg) and volume (mL) match its start within ``tol`` (:func:`_iterate_periodic`);
    a first pass at the coarse step ``warm_dt`` brings every set close to its periodic
    state cheaply. Both steps are capped by each set's stiffness bound :func:`set_rates`.
    The reported metrics are those of the converged (last) cycle; with ``record`` that
    cycle is integrated once more and kept as one :class:`CycleTrace` per set, sampled at
    the step points.

    Raises:
        ValueError: if ``c`` is a single parameter set.

    Warns:
        RuntimeWarning: if some set has no periodic state after ``max_cycles``.
    """
    if c.size is None:
        raise ValueError("solve_batched takes a batch; build one with stack_coefficients")
    # RK4 is stable up to 2.78/rate; the valve kinks need ≤ 0.6/rate for 0.1 % accuracy, and the
    # SEA's end stop, reached inside a step at a time of each set's own, ≤ 0.3/rate. The steps
    # run in lockstep, so the sets are grouped by their own bound (steps 1.25× apart) and each
    # group takes the largest step it allows.
    rates = set_rates(c) * np.ones(c.size)
    set_dt = np.minimum(dt, (0.3 if c.kind == "sea" else 0.6) / rates)
    level = np.ceil(np.log(dt / set_dt) / np.log(DT_LEVEL_RATIO) - 1e-9).astype(int)
    n_sets = c.size
    EDV, ESV, P_max, EDP, err = (np.empty(n_sets) for _ in range(5))
    traces: list = [None] * n_sets
    cycles = 0
    for lv, idx in _step_groups(level, max(MIN_GROUP, n_sets // 8)):
        sub = c if idx.size == n_sets else _take(c, idx)
        sub_dt = dt / DT_LEVEL_RATIO**lv
        r = _solve_group(sub, sub_dt, min(warm_dt, 2.5 / float(np.max(rates[idx]))) if warm_dt else 0.0,
                         tol, max_cycles, record)
        EDV[idx], ESV[idx], P_max[idx], EDP[idx], err[idx] = r.EDV, r.ESV, r.P_max, r.EDP, r.periodic_error
        cycles = max(cycles, r.cycles)
        for j, i in enumerate(idx):
            traces[i] = r.traces[j] if record else None
    return BatchResult(EDV=EDV, ESV=ESV, SV=EDV - ESV, P_max=P_max, EDP=EDP, cycles=cycles,
                       periodic_error=err, traces=traces if record else None)


DT_LEVEL_RATIO = 1.25
"""Ratio between the steps of :func:`solve_batched`'s groups of parameter sets."""

MIN_GROUP = 256
"""Fewest sets in a group of its own: smaller groups cost more in numpy calls than they save."""


def _step_groups(level: np.ndarray, min_size: int) -> list[tuple[int, np.ndarray]]:
    """Groups of sets (their indices) and the step level each group takes.

    From the finest level up, sets gather until a group holds ``min_size``; a group takes its
    finest member's level (a set may take a smaller step than it needs, never a larger one),
    and a small remainder joins the last group.
    """
    groups: list[tuple[int, np.ndarray]] = []
    pending: list[np.ndarray] = []
    pending_level = None
    for lv in np.unique(level)[::-1]:
        pending.append(np.flatnonzero(level == lv))
        pending_level = lv if pending_level is None else pending_level
        if sum(p.size for p in pending) >= min_size:
            groups.append((int(pending_level), np.sort(np.concatenate(pending))))
            pending, pending_level = [], None
    if pending:
        rest = np.concatenate(pending)
        if groups:
            lv, idx = groups.pop()
            groups.append((lv, np.sort(np.concatenate([idx, rest]))))
        else:
            groups.append((int(pending_level), np.sort(rest)))
    return groups


def _solve_group(c: Coefficients, dt: float, warm_dt: float, tol: float, max_cycles: int,
                 record: bool) -> BatchResult:
    """:func:`solve_batched` for sets that share the step ``dt`` (s)."""
    P, V, z = (np.array(a, dtype=float) for a in awk3.initial_state(c))
    cycles = np.zeros(P.shape[0], dtype=int)
    if warm_dt and warm_dt > dt:
        cycles += _iterate_periodic(c, P, V, z, warm_dt, 100 * tol, max_cycles)[0]
    fine, err, (EDV, P_max, V_min) = _iterate_periodic(c, P, V, z, dt, tol, max_cycles)
    cycles += fine
    traces = None
    if record:
        rows = _cycle_batched(c, P, V, z, dt, True)[-1]
        traces = [_batched_trace(c, rows, i, int(cycles[i]), float(err[i])) for i in range(P.shape[0])]
    return BatchResult(
        EDV=EDV,
        ESV=V_min,
        SV=EDV - V_min,
        P_max=P_max,
        EDP=P.copy(),
        cycles=int(cycles.max()),
        periodic_error=err,
        traces=traces,
    )


def _batched_trace(c: Coefficients, rows, i: int, cycles: int, err: float) -> CycleTrace:
    one = Coefficients(**{name: (float(v[i]) if isinstance(v, np.ndarray) else v)
                          for name in Coefficients.__dataclass_fields__ for v in (getattr(c, name),)})
    t = np.array([r[0][i] if np.ndim(r[0]) else r[0] for r in rows])
    Y = np.array([[r[1][i], r[2][i], r[3][i]] for r in rows]).T
    return _trace(one, t, Y, cycles, err)
