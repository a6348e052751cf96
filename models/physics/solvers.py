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

import math
import warnings
from dataclasses import dataclass, replace

import numpy as np
from scipy.integrate import solve_ivp

from softventricle.models.physics import actuation, awk3, stepping, units
from softventricle.models.physics.awk3 import Coefficients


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
        P_th, P_ref: the outlet's and the inlet's threshold pressures (mmHg), where the
            metrics find the valves' closures between samples (NaN: at the samples).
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
    P_th: float = float("nan")
    P_ref: float = float("nan")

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


def _eval(tau: float, y, c: Coefficients, systole: bool, advancing: bool, release=awk3.NO_RELEASE,
          flows=awk3.node_flows):
    P, V, z = y
    if systole:
        return awk3.rhs_systole(tau, P, V, z, c, advancing, flows)
    return awk3.rhs_diastole(tau, P, V, z, c, release, flows)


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
        ev.append((lambda t, y: y[2] - c.theta_ed, None))
    return ev


class _BudgetSpent(Exception):
    """The reference solver's work budget is spent (raised inside the right-hand side)."""


class _Budget:
    """Right-hand-side evaluations left to one reference solve."""

    def __init__(self, evaluations: int) -> None:
        self.total = self.left = int(evaluations)

    def spend(self) -> None:
        self.left -= 1
        if self.left < 0:
            raise _BudgetSpent


def _integrate_segment(c, y0, t0, t1, systole, advancing, rtol, atol, t_eval, budget: _Budget | None = None):
    """Integrate one segment, restarting at every switch; returns (t, Y) samples and y1.

    Raises:
        _BudgetSpent: when ``budget`` runs out.
        ValueError: when the valves switch more than 10,000 times in the segment (chattering)
            or the integrator fails.
    """
    release = awk3.NO_RELEASE if systole else awk3.sea_release(y0[0], y0[1], y0[2], c)

    def f(t, y):
        if budget is not None:
            budget.spend()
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
            raise stiffness_error(c, "reference", f"the reference solver failed ({sol.message})")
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
    raise stiffness_error(c, "reference", "the valves switched more than 10,000 times in one segment (chattering)")


def _cycle_reference(c, y0, rtol, atol, t_eval, budget: _Budget | None = None):
    ts, ys = [], []
    y = np.asarray(y0, dtype=float)
    for t0, t1, systole, advancing in segments(c):
        t, Y, y = _integrate_segment(c, y, t0, t1, systole, advancing, rtol, atol, t_eval, budget)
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


FILL_SAMPLES = 601
"""Samples of a cycle in which :func:`fill_deficit` looks for the lowest pressure."""


def fill_deficit(t, P, Q_out, P_ref: float, tol: float) -> float:
    """P_ref minus the lowest pressure (mmHg) of a cycle that ejected nothing; 0 if it ejected.

    A cycle whose outlet passes (next to) nothing has a periodic state only once the inlet
    valve stops opening: nothing leaves, so the chamber keeps filling from the reservoir until
    its lowest pressure reaches P_ref. Plain iteration creeps there ever more slowly (the inflow
    vanishes with the deficit), so the periodic-state iterations of both backends instead add
    the missing volume at once (:func:`_fill_reference`, the rigid model's ``_Filler``): a
    Newton step on min P(V) = P_ref, whose slope is the chamber's elastance (both valves shut, a
    volume ΔV raises the whole pressure curve by the elastance times ΔV). A negative deficit
    (an Aitken extrapolation, or a step, overshot) takes volume back, down to the rest volume
    at most: with nothing leaving, the chamber never holds less than it started with, and
    every volume above the limit would be periodic as well (both valves shut), so the
    iteration must not stop there.

    Args:
        t: sample times of one cycle (s).
        P: pressure at those times (mmHg).
        Q_out: outflow at those times (mL/s).
        P_ref: the inlet's reference pressure (mmHg).
        tol: the periodicity tolerance (mL); an outflow of less than tol/1000 per cycle
            counts as none.
    """
    t, P, Q_out = (np.asarray(a, dtype=float) for a in (t, P, Q_out))
    if ejected(t, P, Q_out, tol):
        return 0.0
    return float(P_ref - np.min(P))


def ejected(t, P, Q_out, tol: float) -> bool:
    """Whether a cycle's samples show an outflow of more than tol/1000 (mL); see :func:`fill_deficit`."""
    return float(np.trapezoid(np.asarray(Q_out, dtype=float), np.asarray(t, dtype=float))) > 1e-3 * tol


def _outlet_quiet(c: Coefficients, P, tol: float) -> bool:
    """Whether pressures of a cycle that include its every valve switch show no outflow worth a volume.

    If the outlet opened, its opening is among the points (P = P_th); twice the outlet's flow at
    the highest pressure, for a whole cycle, bounds what it can have passed (:func:`outflow_bound`).
    """
    return 2.0 * float(outflow_bound(c, np.max(P))) <= 1e-3 * tol


def outflow_bound(c: Coefficients, P_peak):
    """The most the outlet can pass in a cycle (mL) whose pressure never exceeds P_peak (mmHg).

    The outlet valve's flow (:func:`~softventricle.models.physics.awk3.outlet_flow`, Eq. 6) at the
    peak pressure, for the whole cycle.
    """
    return awk3.outlet_flow(P_peak, c) * c.t_cycle


def closed_valves(c: Coefficients) -> Coefficients:
    """The same coefficients with both valves shut (R2 = R4 = ∞): no flow, so V stays constant."""
    inf = math.inf if c.size is None else np.full(c.size, math.inf)
    return replace(c, R2=inf, R4=inf)


CLOSED_MAX_CYCLES = 4
"""Most cycles :func:`_fill_reference` and the batched top-up spend on the shut-valve periodic pressure
(it contracts by 10⁻² or more a cycle; should it alternate between two cycles, their higher
lowest pressure is taken: the step falls short rather than beyond. The batched SEA did, until
its release's end was made one-sided, :func:`_release_parts`)."""


def _fill_reference(c: Coefficients, y, filled: float, t, Y, tol: float, rtol: float, atol: float,
                    budget: _Budget | None):
    """The start state topped up (or taken back) to the periodic volume of a cycle that ejected nothing.

    With both valves shut the model is linear in the volume: a volume ΔV raises the wall stress,
    P_wall = (k_c/A_c)·(x_drive − x_p), and with it the whole periodic pressure curve by E·ΔV,
    E = k_c/A_c² the wall elastance. So the shut-valve periodic cycle at the present volume
    (:func:`closed_valves`, iterated until its pressure repeats) gives the limit at once: its
    lowest pressure m must rise to P_ref, ΔV = (P_ref − m)/E, never below the rest volume where
    the iteration began (:func:`fill_deficit`), and never taking back what the cycle just drew
    in (``filled``, mL): a cycle that still fills is below the limit whatever the shut-valve
    estimate says. Returns None if no step is due (``|E·ΔV| ≤ tol``).
    """
    if ejected(t, Y[0], awk3.outlet_flow(Y[0], c), tol):
        return None
    shut = closed_valves(c)
    grid = np.linspace(0.0, c.t_cycle, FILL_SAMPLES)
    yc = np.asarray(y, dtype=float)
    for _ in range(CLOSED_MAX_CYCLES):
        _, Yc, y_next = _cycle_reference(shut, yc, rtol, atol, grid, budget)
        settled = abs(y_next[0] - yc[0]) <= 1e-3 * tol
        yc = y_next
        if settled:
            break
    E = float(c.K / c.ml_per_m)
    dV = max((float(c.P_ref) - float(np.min(Yc[0]))) / E, float(c.V_rest) - y[1], 0.0 if filled > tol else -math.inf)
    if abs(E * dV) <= tol:
        return None
    return np.array([yc[0] + E * dV, y[1] + dV, yc[2]])


def _check_iteration(tol: float, max_cycles: int) -> None:
    if not (isinstance(tol, int | float) and math.isfinite(tol) and tol > 0):
        raise ValueError(f"tol={tol!r} is out of range: must be a finite number > 0 (mmHg, mL)")
    if isinstance(max_cycles, bool) or not isinstance(max_cycles, int | np.integer) or not 1 <= max_cycles <= 10_000:
        raise ValueError(f"max_cycles={max_cycles!r} is out of range: must be a whole number in [1, 10000]")


REFERENCE_MAX_EVALUATIONS = 2_000_000
"""Work budget of one :func:`solve_reference` call: right-hand-side evaluations over all its
cycles (about 20 s; the presets need 10,000 to 25,000)."""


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
    volume (mL) at the end of a cycle match its start within ``tol``. A cycle that ejects
    nothing is topped up to its periodic volume at once (:func:`fill_deficit`).

    Raises:
        ValueError: if ``c`` is a batch; for a bad argument; before integrating, if the
            model is too stiff or the cycle too long for the solver (:func:`check_work`); and
            when the work budget (:data:`REFERENCE_MAX_EVALUATIONS`) is spent; if the chamber
            would empty (:func:`awk3.check_volume`). Each names the parameter responsible and
            its valid range.

    Warns:
        RuntimeWarning: if no periodic state is reached within ``max_cycles``.
    """
    if c.size is not None:
        raise ValueError("solve_reference takes one parameter set; use solve_batched for a batch")
    _check_iteration(tol, max_cycles)
    if isinstance(samples, bool) or not isinstance(samples, int | np.integer) or not 2 <= samples <= 1_000_000:
        raise ValueError(f"samples={samples!r} is out of range: must be a whole number in [2, 1000000]")
    for name, value in (("rtol", rtol), ("atol", atol)):
        if not (isinstance(value, int | float) and math.isfinite(value) and 0 < value < 1):
            raise ValueError(f"{name}={value!r} is out of range: must be in (0, 1)")
    check_work(c, "reference")
    budget = _Budget(REFERENCE_MAX_EVALUATIONS)
    try:
        return _solve_reference(c, samples, tol, max_cycles, rtol, atol, budget)
    except _BudgetSpent:
        raise stiffness_error(c, "reference", f"the reference solver spent its work budget of {budget.total:,} "
                              "right-hand-side evaluations") from None


def _solve_reference(c, samples, tol, max_cycles, rtol, atol, budget) -> CycleTrace:
    y = np.array([float(v) for v in awk3.initial_state(c)])
    t_eval = np.linspace(0.0, c.t_cycle, samples)
    fill_grid = np.linspace(0.0, c.t_cycle, FILL_SAMPLES)
    no_samples = np.array([])
    err = np.inf
    history = [y]
    sampled = topped = False
    n = 0
    for n in range(1, max_cycles + 1):  # noqa: B007 - n is reported after the loop
        t_s, Y_s, y_end = _cycle_reference(c, y, rtol, atol, fill_grid if sampled else no_samples, budget)
        _check_finite(c, y_end, n)
        err = _periodic_error(y, y_end)
        filled = y_end[1] - y[1]
        y = y_end
        step = _fill_reference(c, y, filled, t_s, Y_s, tol, rtol, atol, budget) if sampled else None
        if step is None and err < tol:
            break
        # a cycle that filled the chamber or ejected nothing (the points of a cycle include every
        # valve switch, so an opening outlet shows), or a top-up: the next cycle is sampled to look
        # for a fill deficit (or surplus)
        sampled = n >= 2 and (filled > tol or topped or _outlet_quiet(c, Y_s[0], tol) or step is not None)
        if step is not None:
            y, topped = step, True
            history = [y]
            continue
        history.append(y)
        if len(history) == 3:
            if err > 10.0 * tol:  # near the noise floor of the integration, plain iteration is safer
                y = aitken(*(h[:2] for h in history)).tolist() + [y[2]]
                y = np.array(y)
            history = [y]
    else:
        warnings.warn(f"no periodic state after {max_cycles} cycles (last change {err:.3g} mmHg/mL); "
                      "the cycle reported is the last one", RuntimeWarning, stacklevel=3)
    t, Y, _ = _cycle_reference(c, y, rtol, atol, t_eval, budget)
    order = np.argsort(t, kind="stable")
    t, Y = t[order], Y[:, order]
    awk3.check_volume(float(np.min(Y[1])), c)
    return _trace(c, t, Y, n, err)


def _check_finite(c: Coefficients, y, cycle: int) -> None:
    """Refuse a state that left the numbers (a guard: :func:`check_work` should prevent it)."""
    if not np.all(np.isfinite(y)):
        raise stiffness_error(c, "reference", f"the state became non-finite in cycle {cycle}")


def _trace(c: Coefficients, t, Y, cycles: int, err: float) -> CycleTrace:
    """A :class:`CycleTrace` from the samples (t, Y) of one set, the rates evaluated on arrays.

    The samples of each segment (motor advancing, systole, diastole) go through the right-hand
    side at once, as the batched solver's sets do.
    """
    P, V, z = Y
    at_es = (np.interp(c.t_sys, t, Y[k]) for k in range(3))
    release = awk3.sea_release(*at_es, c)
    out = np.empty((4, t.size))
    systole = t < c.t_sys
    advancing = systole & (t < c.t_adv) if c.kind == "sea" else np.zeros(t.size, dtype=bool)
    for mask, in_systole, adv in ((advancing, True, True), (systole & ~advancing, True, False),
                                  (~systole, False, False)):
        if mask.any():
            dP, _, _, P_wall, Q_in, Q_out = _eval(t[mask], (P[mask], V[mask], z[mask]), c, in_systole, adv, release)
            out[:, mask] = np.broadcast_arrays(dP, P_wall, Q_in, Q_out)
    dPdt, P_wall, Q_in, Q_out = out
    return trace_from_samples(c, t, P, V, z, dPdt, P_wall, Q_in, Q_out, cycles, err)


def trace_from_samples(c: Coefficients, t, P, V, z, dPdt, P_wall, Q_in, Q_out, cycles: int,
                       err: float) -> CycleTrace:
    """A :class:`CycleTrace` from sampled arrays, the phases labelled from the valve flows."""
    P_wall = np.asarray(P_wall, dtype=float)
    return CycleTrace(t=t, P=P, V=V, Q_in=np.asarray(Q_in, dtype=float), Q_out=np.asarray(Q_out, dtype=float),
                      P_act=np.maximum(P_wall, 0.0), P_recoil=np.minimum(P_wall, 0.0), z=z, dPdt=dPdt,
                      phase=awk3.label_phases(t, Q_in, Q_out, c.t_sys), t_sys=c.t_sys, cycles=cycles,
                      periodic_error=err, P_th=float(c.P_th), P_ref=float(c.P_ref))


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


def _rk4_segment(rate, state: tuple, t0, h, n: int, clamp, on_step) -> tuple:
    """``n`` steps of :func:`~softventricle.models.physics.stepping.rk4_step` of size h (s) from t0.

    ``rate(ctx, tau, P, V, z)`` gives the rates, ``clamp(P, V, z)`` projects a state back onto
    its bounds and ``on_step(t, P, V, z)`` sees every step point.
    """
    P, V, z = state
    tau = t0
    for k in range(n):
        tau_next = t0 + (k + 1) * h  # bit for bit the next step's tau
        P, V, z = clamp(*stepping.rk4_step(rate, None, tau, P, V, z, h, tau_next))
        tau = tau_next
        on_step(tau, P, V, z)
    return P, V, z


def _refine_peak(P_max: np.ndarray, last: list, P: np.ndarray) -> None:
    """Update the running peak pressure with the step's new sample ``P`` (in place).

    A sample that is a local maximum of its neighbours (equal steps, no kink between them) is
    replaced by the vertex of the parabola through the three
    (:func:`~softventricle.models.physics.stepping.parabola_peak`), so the peak between step
    points is found to O(h³) rather than O(h²). ``last`` holds the two previous samples and
    whether the pressure fell into the previous one (None at the start of a run of equal steps).
    """
    p1, p2, fell = last
    falling = p1 > P
    if fell is not None:
        peak = falling > fell  # rose (or held) into p1, falls after it
        if peak.any():
            with np.errstate(divide="ignore", invalid="ignore"):
                vertex = stepping.parabola_peak(p2, p1, P)
            np.maximum(P_max, np.where(peak, vertex, P_max), out=P_max)
    np.maximum(P_max, P, out=P_max)
    last[0], last[1], last[2] = P, p1, falling


def _template_drive(c: Coefficients, systole: bool):
    """The Eq. F8 template's drive pressure as a function of time alone, each time once.

    Returns ``drive(tau)``: P_drive (mmHg) in systole, (P_drive, dP_drive/dt) in diastole.
    The template does not depend on the state, and RK4's stages share times (k2 and k3 the
    midpoint, k4 the next step's k1), so each distinct time is evaluated once.
    """
    memo: dict[float, object] = {}

    def drive(tau: float):
        d = memo.get(tau)
        if d is None:
            if len(memo) > 2:
                memo.clear()
            if systole:
                d = c.K * awk3.drive_systole(tau, None, c, False)[0]
            else:
                x, dx, _ = awk3.drive_diastole(tau, None, c)
                d = (c.K * x, c.K * dx)
            memo[tau] = d
        return d

    return drive


def _template_table(c: Coefficients, systole: bool, t0: float, h: float, n: int) -> np.ndarray:
    """The Eq. F8 template at the step points and midpoints of n steps, rows (tau, T, dT/dt).

    Rows 2k, 2k + 1, 2k + 2 are step k's start, midpoint and end, at the times RK4 evaluates
    them (t0 + k·h, that plus h/2); the compiled kernel reads the drive there.
    """
    k = np.arange(n + 1)
    starts = t0 + k * h
    times = np.empty(2 * n + 1)
    times[0::2] = starts
    times[1::2] = starts[:-1] + 0.5 * h
    times[0] = t0
    if systole:
        T, dT = actuation.thermal_heating(times, c.t_sys, c.tau_h), np.zeros_like(times)
    else:
        T = actuation.thermal_cooling(times, c.t_sys, c.t_cycle, c.tau_c)
        dT = actuation.thermal_cooling_rate(times, c.t_sys, c.t_cycle, c.tau_c)
    return np.ascontiguousarray(np.stack([times, T, dT], axis=1))


BACKENDS = ("numba", "numpy")
"""The batched solver's backends: the compiled kernel (:mod:`~softventricle.models.physics.kernel`)
and the numpy array path it is tested against."""


def _check_backend(backend: str) -> None:
    if backend not in BACKENDS:
        raise ValueError(f"backend={backend!r} is not valid; valid: {', '.join(BACKENDS)}")


def _cycle_batched(c: Coefficients, P, V, z, dt: float, record: bool, stages: bool = False,
                   backend: str = "numpy"):
    """One cycle of RK4 for a batch; returns the end state, EDV, P_max, ESV, P_min and samples.

    EDV and ESV are the largest and the smallest volume at the step points, the volumes at the
    inlet's and the outlet's closure (the metrics of :func:`~softventricle.models.physics.metrics.
    compute_metrics`): the volume grows only while the inlet is open and falls only while the
    outlet is open, so it peaks where filling ends and is lowest where ejection ends. Filling
    ends in systole or runs on to the end of the cycle (whose volume is the start's), and
    ejection ends by the end of systole or in diastole: the largest volume is taken over
    systole and the smallest over diastole, one array operation per step as one extreme over
    the cycle would be. P_min is, with ``stages``, the lowest pressure at every RK4 stage and
    step point (where the inlet valve may open within a step); without, None (nothing is
    tracked: the hot path).

    ``backend`` integrates each segment with numpy array operations or the compiled kernel
    (the same steps; ``record`` always takes numpy's, which keeps the samples).
    """
    P_max = P.copy()
    V_max = V.copy()
    V_min = None
    P_min = P.copy() if stages else None
    rows = [(0.0, P.copy(), V.copy(), z.copy())] if record else None
    z_static = c.kind == "tcpa" and not c.thermal  # the Eq. F8 template: z plays no part
    compiled = backend == "numba" and not record
    if compiled:
        from softventricle.models.physics import kernel

        M = kernel.pack(c)
        mode = kernel.TEMPLATE if z_static else (kernel.SEA if c.kind == "sea" else kernel.THERMAL)
        P, V, z = P.copy(), V.copy(), z.copy()
        m = P.shape[0]
        no_release = np.zeros((3, m))
        no_table = np.zeros((1, 3))

    for t0, t1, systole, advancing in segments(c):
        release = awk3.NO_RELEASE if systole else awk3.sea_release(P, V, z, c)
        if not systole and V_min is None:
            V_min = V.copy()
        extreme, keep = (V_max, np.maximum) if systole else (V_min, np.minimum)
        # the SEA's E7 release ends (drive rate jumps) at t_sys + t_release, a time of its own
        # for each set: a segment boundary per set, with per-set steps on either side of it
        if c.kind == "sea" and not systole:
            parts = _release_parts(c, release, t0, t1)
        else:
            parts = [(t0, t1, release, None)]
        for a, b, release, snap in parts:
            if snap is not None:  # the release is over: the motor sits on the plate's side of the kink
                z = np.minimum(z, snap)
            n = _steps(0.0, float(np.max(b - a)), dt)
            h = (b - a) / n
            if compiled:
                rel = no_release if release is awk3.NO_RELEASE else np.ascontiguousarray(
                    np.stack([np.broadcast_to(np.asarray(r, dtype=float), (m,)) for r in release]))
                table = _template_table(c, systole, t0, h, n) if z_static else no_table
                kernel.segment(mode, systole, advancing, M, P, V, z,
                               np.ascontiguousarray(np.broadcast_to(np.asarray(a, dtype=float), (m,))),
                               np.ascontiguousarray(np.broadcast_to(np.asarray(h, dtype=float), (m,))), n, table,
                               P_max, extreme, systole, rel, P_min)
                continue
            P, V, z = _numpy_part(c, P, V, z, a, h, n, systole, advancing, release, z_static, P_max, extreme,
                                  keep, P_min, rows)
    return P, V, z, V_max, P_max, V_min, P_min, rows


RELEASE_SIDE = 1e-10
"""Relative margin by which :func:`_release_parts` keeps the release's last RK4 stage inside it."""


def _release_parts(c: Coefficients, release, t0: float, t1: float) -> list:
    """The SEA's diastole as two parts either side of the E7 release's end: (a, b, release, snap).

    The release ends at t_sys + t_release, a time of each set's own, where two rates jump: the
    drive offset's ramp stops and the plate comes to rest (the motor passes k_s·x_act = F_ext,
    :func:`~softventricle.models.physics.actuation.sea_compression_rate`). Both parts end or
    begin exactly there, so an RK4 stage sits on the switch (the last step's k4, the next
    part's k1), and which side of it the rounding of tau and x_act puts that stage on would
    change the step by h/6 times the jump: a jump of ~0.1 mmHg between starts 0.01 mmHg
    apart, which made the shut-valve cycle of a set that ejects nothing bistable (see
    :func:`_fill_batched`). So each part sees its own side of the switch: the release part a
    ramp longer and a motor slower by :data:`RELEASE_SIDE` (relative; its last stage then lies
    inside the ramp and the plate's travel, 1e-12 m of which is left), the rest no offset and,
    where the release has ended, the motor put on the resting plate's side of the kink
    (``snap``: the largest x_act with k_s·x_act ≤ F_ext; None for the release part). Both
    backends take these parts, so they stay equal; the reference solver stops at the switch.
    """
    v_motor, x_offset, t_release = (np.asarray(r, dtype=float) for r in release)
    t_split = t0 + np.clip(t_release, 0.0, t1 - t0)
    inside = (v_motor * (1.0 - RELEASE_SIDE), x_offset, t_release * (1.0 + RELEASE_SIDE))
    after = (v_motor, 0.0 * x_offset, t_release)
    kink = c.F_ext / c.k_s
    for _ in range(4):  # down to the last x_act with k_s·x_act ≤ F_ext (an ulp or two below kink)
        kink = np.where(c.k_s * kink > c.F_ext, np.nextafter(kink, -np.inf), kink)
    ended = t_release <= t1 - t0
    snap = np.where(ended, kink, np.inf)
    return [(t0 + 0.0 * t_split, t_split, inside, None), (t_split, t1 + 0.0 * t_split, after, snap)]


def _numpy_part(c: Coefficients, P, V, z, a, h, n: int, systole: bool, advancing: bool, release, z_static: bool,
                P_max, extreme, keep, P_min, rows):
    """``n`` RK4 steps of one segment part with numpy arrays; updates P_max, extreme, P_min, rows."""
    stages = P_min is not None
    if z_static:
        drive = _template_drive(c, systole)

        def rate(ctx, tau, P, V, z):
            if stages:
                np.minimum(P_min, P, out=P_min)
            if systole:
                r = awk3.systole_rates_from_drive(P, V, drive(tau), c, flows=awk3.node_flows_batched)
            else:
                r = awk3.diastole_rates_from_drive(P, V, *drive(tau), c, flows=awk3.node_flows_batched)
            return r[0], r[1], 0.0
    else:

        def rate(ctx, tau, P, V, z):
            if stages:
                np.minimum(P_min, P, out=P_min)
            r = _eval(tau, (P, V, z), c, systole, advancing, release, awk3.node_flows_batched)
            return r[0], r[1], r[2]

    if c.kind == "sea":

        def clamp(P, V, z):
            return P, V, awk3.sea_end_stop(z, c, systole)
    else:

        def clamp(P, V, z):
            return P, V, z

    last = [P, None, None]  # P one and two steps back, within one run of equal steps
    z_held = z

    def on_step(t, P, V, z):
        _refine_peak(P_max, last, P)
        keep(extreme, V, out=extreme)
        if stages:
            np.minimum(P_min, P, out=P_min)
        if rows is not None:
            rows.append((t, P.copy(), V.copy(), (z_held if z_static else z).copy()))

    P, V, z = _rk4_segment(rate, (P, V, 0.0 if z_static else z), a, h, n, clamp, on_step)
    return P, V, z_held if z_static else z


def set_rates(c: Coefficients) -> np.ndarray:
    """An upper bound of the model's fastest rate (1/s), per parameter set (shape () for one set).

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
    return np.maximum.reduce(rates)


def fastest_rate(c: Coefficients) -> float:
    """The largest of :func:`set_rates` over a batch (1/s)."""
    return float(np.max(set_rates(c)))


def batched_step(c: Coefficients, dt: float) -> float:
    """The RK4 step (s) :func:`solve_batched` takes for a requested ``dt``.

    RK4 is stable up to 2.78/rate; the valve kinks need ≤ 0.6/rate for 0.1 % accuracy, and the
    SEA's end stop, reached inside a step at a time of each set's own, ≤ 0.3/rate.
    """
    return min(dt, (0.3 if c.kind == "sea" else 0.6) / fastest_rate(c))


# --------------------------------------------------------------------------- work budget

MAX_WORK: dict[str, float] = {"reference": 1e6, "batched": 5e4}
"""Largest work per cycle each solver accepts: for the reference solver the cycle in units
of the model's fastest time scale, rate·t_cycle (an explicit integrator needs at least that
many steps wherever the fastest mode is active; the presets need 140 and 910), for the
batched solver its RK4 steps per cycle (the presets need 300 and 3,000). Beyond it a solve
would take minutes to hours: :func:`check_work` refuses it before integrating."""


def cycle_work(c: Coefficients, solver: str, dt: float = 0.1) -> float:
    """The work of one cycle as :data:`MAX_WORK` counts it (the largest over a batch)."""
    if solver == "reference":
        return fastest_rate(c) * float(c.t_cycle)
    return float(c.t_cycle) / batched_step(c, dt)


def _k_c(c: Coefficients) -> float:
    return float(c.K * units.PA_PER_MMHG * c.ml_per_m * units.M3_PER_ML)


def _candidates(c: Coefficients) -> dict[str, tuple[float, str, object]]:
    """The parameters the work depends on: ``{name: (value, unit, set(c, value) -> c)}``."""
    out: dict[str, tuple[float, str, object]] = {}
    for name, unit in (("R1", "mmHg·s/mL"), ("R2", "mmHg·s/mL"), ("R3", "mmHg·s/mL"), ("R4", "mmHg·s/mL"),
                       ("C1", "mL/mmHg"), ("C2", "mL/mmHg")):
        out[name] = (float(getattr(c, name)), unit, lambda cc, v, name=name: replace(cc, **{name: v}))
    A_c = float(c.ml_per_m * units.M3_PER_ML)
    out["k_c"] = (_k_c(c), "N/m", lambda cc, v: replace(cc, K=v / (A_c * units.PA_PER_MMHG)))
    out["A_c"] = (A_c, "m^2", lambda cc, v: replace(cc, K=_k_c(cc) / (v * units.PA_PER_MMHG),
                                                    ml_per_m=v / units.M3_PER_ML))
    out["t_cycle"] = (float(c.t_cycle), "s", lambda cc, v: replace(cc, t_cycle=v, t_sys=cc.t_sys * v / cc.t_cycle))
    return out


def _one(c: Coefficients, i: int) -> Coefficients:
    """Set ``i`` of a batch as single-set coefficients."""
    return Coefficients(**{name: (float(v[i]) if isinstance(v, np.ndarray) else v)
                          for name in Coefficients.__dataclass_fields__ for v in (getattr(c, name),)})


def stiffness_error(c: Coefficients, solver: str, lead: str | None = None, dt: float = 0.1,
                    limit: float | None = None) -> ValueError:
    """A ``ValueError`` naming the parameter that makes the work of a cycle too large, and its range.

    The parameter is the one whose Table 2 value (or the presets' 30 s cycle) would cut the
    work most; its valid range is where the work, all else fixed, stays within ``limit``
    (default :data:`MAX_WORK`; for a spent runtime budget a quarter of the present work).
    ``lead`` says what happened; by default that the work exceeds the budget.
    """
    from softventricle.models.physics.parameters import get_preset

    where = ""
    if c.size is not None:
        i = int(np.argmax(set_rates(c)))
        where, c = f"set {i}: ", _one(c, i)
    work = cycle_work(c, solver, dt)
    if limit is None:
        limit = MAX_WORK[solver] if lead is None else work / 4.0
    if lead is None:
        lead = (f"one cycle needs a work of {work:.3g} ({'rate·t_cycle' if solver == 'reference' else 'RK4 steps'}), "
                f"more than the {solver} solver's budget of {limit:.3g}")
    ref = awk3.coefficients(get_preset(c.kind))
    cands = _candidates(c)
    ref_values = {k: v[0] for k, v in _candidates(ref).items()}
    if solver == "batched" and dt < batched_step(c, math.inf):
        cands["dt"] = (float(dt), "s", None)
        ref_values["dt"] = 0.1

    def work_with(name: str, value: float) -> float:
        if name == "dt":
            return cycle_work(c, solver, value)
        return cycle_work(cands[name][2](c, value), solver, dt)

    best = min(cands, key=lambda k: work_with(k, ref_values[k]) / work)
    value, unit, _ = cands[best]
    target = ref_values[best]
    if work_with(best, target) > limit:
        valid = f"no value of {best} alone brings it within the budget"
    else:  # bisection in log(value) between the present value (too much work) and the reference (enough)
        lo, hi = math.log(value), math.log(target)
        for _ in range(60):
            mid = 0.5 * (lo + hi)
            if work_with(best, math.exp(mid)) > limit:
                lo = mid
            else:
                hi = mid
        bound = math.exp(hi)
        op = "≥" if target > value else "≤"
        valid = f"valid with the other parameters as they are: {best} {op} {bound:.3g} {unit}"
    return ValueError(f"{where}{best}={value:.4g} {unit} is out of range for the {solver} solver: {lead}; {valid}")


def check_work(c: Coefficients, solver: str, dt: float = 0.1) -> None:
    """Refuse, before integrating, a cycle whose work exceeds :data:`MAX_WORK` (see :func:`stiffness_error`)."""
    if cycle_work(c, solver, dt) > MAX_WORK[solver]:
        raise stiffness_error(c, solver, dt=dt)


def _fill_batched(c: Coefficients, quiet: np.ndarray, P, V, z, filled, dt: float, tol: float,
                  backend: str = "numpy") -> np.ndarray:
    """Top the sets ``quiet`` (that ejected nothing) up to their periodic volume, in place on P, V, z.

    ``filled`` is the volume (mL) each set of the batch drew in over its last cycle.

    As :func:`_fill_reference`, with the shut-valve cycle integrated by RK4 and its lowest
    pressure taken over every RK4 stage (a step may dip below P_ref between its ends, and the
    inlet then opens within it). Returns a mask over the batch of the sets it moved.
    """
    cq = closed_valves(_take(c, quiet))
    Pq, Vq, zq = P[quiet], V[quiet], z[quiet]
    lowest = np.full(quiet.size, -np.inf)
    for _ in range(CLOSED_MAX_CYCLES):
        Pn, _, zn, _, _, _, P_min, _ = _cycle_batched(cq, Pq.copy(), Vq.copy(), zq.copy(), dt, False, stages=True,
                                                         backend=backend)
        settled = np.max(np.abs(Pn - Pq)) <= 0.1 * tol
        Pq, zq, lowest, P_min = Pn, zn, P_min, np.maximum(P_min, lowest)
        if settled:
            break
    E = cq.K / cq.ml_per_m
    dV = np.maximum((cq.P_ref - P_min) / E, cq.V_rest - Vq)
    dV = np.where(filled[quiet] > tol, np.maximum(dV, 0.0), dV)
    moved = np.abs(E * dV) > tol
    idx = quiet[moved]
    P[idx] = Pq[moved] + (E * dV)[moved]
    V[idx] = Vq[moved] + dV[moved]
    z[idx] = zq[moved]
    mask = np.zeros(P.shape[0], dtype=bool)
    mask[idx] = True
    return mask


def _iterate_periodic(c: Coefficients, P, V, z, dt: float, tol: float, max_cycles: int, fill: bool = True,
                      backend: str = "numpy"):
    """Iterate whole cycles of a batch (in place on P, V, z) until each set is periodic.

    Converged sets drop out, and every two cycles the slow sets are extrapolated with
    :func:`aitken` (Steffensen's method); a set whose cycle ejected nothing is topped up to
    (or taken back to) its periodic volume at once (:func:`fill_deficit`, here with the
    step points' lowest pressure and the outflow bound (P_max − P_th)/R2·t_cycle; only with
    ``fill``: a coarse step's pressures are too rough to top up by, and a volume added beyond
    the limit would stay, since every larger volume is periodic too). P, V, z are
    left at the start of each set's last cycle. Returns the cycles each set used, the change
    over its last cycle, and that cycle's EDV, P_max, V_min (mL, mmHg, mL).
    """
    n_sets = P.shape[0]
    cycles = np.zeros(n_sets, dtype=int)
    last_err = np.zeros(n_sets)
    summary = np.zeros((3, n_sets))
    active = np.arange(n_sets)
    history: list[tuple[np.ndarray, np.ndarray]] = []
    fresh = np.zeros(n_sets, dtype=bool)  # topped up since the history window began: no Aitken step
    for _ in range(max_cycles):
        ca = _take(c, active)
        P0, V0 = P[active], V[active]
        P1, V1, z1, EDV, P_max, V_min, _, _ = _cycle_batched(ca, P0, V0, z[active], dt, False, backend=backend)
        err = np.maximum(np.abs(P1 - P0), np.abs(V1 - V0))
        keep = err >= tol
        # sets that ejected nothing: add (or, after a top-up, take back) the volume that brings
        # P_min to P_ref; such a set has not converged until that is done
        if fill:
            quiet = np.flatnonzero(outflow_bound(ca, P_max) <= 1e-3 * tol)
            if quiet.size:
                step = _fill_batched(ca, quiet, P1, V1, z1, V1 - V0, dt, tol, backend)
                fresh[active[step]] = True
                keep = keep | step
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
            free = ~fresh[active]
            P[active[free]], V[active[free]] = ext[0][free], ext[1][free]
            history = []
            fresh[:] = False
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
    backend: str = "numba",
) -> BatchResult:
    """Periodic cycles of a batch of parameter sets with fixed-step RK4 (step ``dt`` in s).

    Each set iterates whole cycles from :func:`awk3.initial_state` until its end-of-cycle
    pressure (mmHg) and volume (mL) match its start within ``tol`` (:func:`_iterate_periodic`);
    a first pass at the coarse step ``warm_dt`` brings every set close to its periodic
    state cheaply. Both steps are capped by each set's stiffness bound :func:`set_rates`.
    The reported metrics are those of the converged (last) cycle; with ``record`` that
    cycle is integrated once more and kept as one :class:`CycleTrace` per set, sampled at
    the step points.

    ``backend`` (:data:`BACKENDS`): ``"numba"`` integrates with the compiled kernel
    (:mod:`~softventricle.models.physics.kernel`), ``"numpy"`` with numpy array operations, the
    reference the kernel is tested against; both take the same steps and give the same results
    to rounding.

    Raises:
        ValueError: if ``c`` is a single parameter set; for a bad argument; before
            integrating, if the stiffest set needs more RK4 steps per cycle than
            :data:`MAX_WORK` allows, naming the parameter responsible and its valid range;
            and if a set's chamber would empty (:func:`awk3.check_volume`).

    Warns:
        RuntimeWarning: if some set has no periodic state after ``max_cycles``.
    """
    if c.size is None:
        raise ValueError("solve_batched takes a batch; build one with stack_coefficients")
    _check_iteration(tol, max_cycles)
    _check_backend(backend)
    if not (isinstance(dt, int | float) and math.isfinite(dt) and 0 < dt <= c.t_cycle):
        raise ValueError(f"dt={dt!r} is out of range: must be in (0, t_cycle = {c.t_cycle:g}] s")
    if not (isinstance(warm_dt, int | float) and math.isfinite(warm_dt) and 0 <= warm_dt <= c.t_cycle):
        raise ValueError(f"warm_dt={warm_dt!r} is out of range: must be in [0, t_cycle = {c.t_cycle:g}] s (0: none)")
    check_work(c, "batched", dt)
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
    for _level, idx in _step_groups(level, max(MIN_GROUP, n_sets // 8)):
        sub = c if idx.size == n_sets else _take(c, idx)
        sub_dt = float(np.min(set_dt[idx]))  # the largest step the group's stiffest set allows
        r = _solve_group(sub, sub_dt, min(warm_dt, 2.5 / float(np.max(rates[idx]))) if warm_dt else 0.0,
                         tol, max_cycles, record, backend)
        EDV[idx], ESV[idx], P_max[idx], EDP[idx], err[idx] = r.EDV, r.ESV, r.P_max, r.EDP, r.periodic_error
        cycles = max(cycles, r.cycles)
        for j, i in enumerate(idx):
            traces[i] = r.traces[j] if record else None
    i = int(np.argmin(ESV))
    awk3.check_volume(float(ESV[i]), _one(c, i), f"set {i}: " if n_sets > 1 else "")
    return BatchResult(EDV=EDV, ESV=ESV, SV=EDV - ESV, P_max=P_max, EDP=EDP, cycles=cycles,
                       periodic_error=err, traces=traces if record else None)


DT_LEVEL_RATIO = 1.25
"""Ratio between the steps of :func:`solve_batched`'s groups of parameter sets."""

MIN_GROUP = 256
"""Fewest sets in a group of its own: smaller groups cost more in numpy calls than they save."""


def _step_groups(level: np.ndarray, min_size: int) -> list[tuple[int, np.ndarray]]:
    """Groups of sets (their indices) and the step level each group takes.

    From the finest level up, sets gather until a group holds ``min_size``; a group takes its
    finest member's level and :func:`solve_batched` gives it that member's own step cap (a
    set may take a smaller step than it needs, never a larger one); a small remainder joins
    the last group.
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
                 record: bool, backend: str = "numpy") -> BatchResult:
    """:func:`solve_batched` for sets that share the step ``dt`` (s)."""
    P, V, z = (np.array(a, dtype=float) for a in awk3.initial_state(c))
    cycles = np.zeros(P.shape[0], dtype=int)
    if warm_dt and warm_dt > dt:
        cycles += _iterate_periodic(c, P, V, z, warm_dt, 100 * tol, max_cycles, fill=False, backend=backend)[0]
    fine, err, (EDV, P_max, V_min) = _iterate_periodic(c, P, V, z, dt, tol, max_cycles, backend=backend)
    cycles += fine
    if not (np.all(np.isfinite(P)) and np.all(np.isfinite(V))):
        raise stiffness_error(c, "batched", "the state became non-finite", dt=dt)
    traces = None
    if record:
        rows = _cycle_batched(c, P, V, z, dt, True)[-1]
        samples = _row_samples(rows, P.shape[0])
        traces = [_batched_trace(c, samples, i, int(cycles[i]), float(err[i])) for i in range(P.shape[0])]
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


def _row_samples(rows, n_sets: int) -> np.ndarray:
    """The recorded step points as one (4, samples, sets) array: t, P, V, z."""
    out = np.empty((4, len(rows), n_sets))
    for k, row in enumerate(rows):
        for q in range(4):
            out[q, k] = row[q]  # t is a float, or per set where the SEA's release splits the steps
    return out


def _batched_trace(c: Coefficients, samples: np.ndarray, i: int, cycles: int, err: float) -> CycleTrace:
    return _trace(_one(c, i), samples[0, :, i].copy(), samples[1:, :, i].copy(), cycles, err)
