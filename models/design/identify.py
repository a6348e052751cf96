"""Identify the circulation (Table 2's R1, R2, C1, P_th, R3, R4, C2) from measured traces.

The mock loop measures the chamber pressure P(t) and, with two flow sensors, the outflow
Q_out(t) and the inflow Q_in(t), optionally the plate position x(t). Behind a shut check
valve the flow is zero, but a real sensor reads noise around zero there, small negative
values included: readings down to :data:`FLOW_NOISE_FLOOR` of the flow channels' range are
taken as that noise (they enter the fit as residuals like any other); lower ones are a
flow backwards through a check valve, which no sensor noise explains, and are refused. The fit is
an *output-error* fit: the periodic cycle the model predicts for a parameter vector is
compared with the measured channels at the measured times, and
:func:`scipy.optimize.least_squares` minimises the weighted residuals over the logarithms
of the parameters (so they stay positive and their errors are relative). Each residual
evaluation and its finite-difference Jacobian are one batched solve of 1 + n parameter sets.

Weights: each channel's residuals are divided by that channel's noise level, estimated from
the residuals of a first pass weighted by the channel's peak (where the model's channel is
non-zero). The covariance of the log-parameters is the heteroscedasticity-consistent
sandwich built on the weighted Jacobian (:func:`_covariance`). Directions in which the
data do not pin the parameters — singular values of the weighted Jacobian that are
numerically zero, or whose standard deviation exceeds ``FLAT_SD_LOG`` — are reported as not
identifiable, with the parameters they involve, instead of a confident number.

The model is reached only through its public entry points (``with_overrides``,
``stack_coefficients``, ``solve_batched``, ``simulate`` and the :class:`CycleTrace` fields);
:func:`trace_channels` is the one place that maps a trace onto the sensors.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from scipy.optimize import least_squares

from softventricle.models.datafiles import at_least, increasing, read_csv, within, write_csv_columns
from softventricle.models.design.uncertainty import DEFAULT_SAMPLES, Propagation, lognormal_draws, propagate
from softventricle.models.physics import units
from softventricle.models.physics.awk3 import stack_coefficients
from softventricle.models.physics.parameters import PARAMETERS, VentricleParams, with_overrides
from softventricle.models.physics.simulate import simulate
from softventricle.models.physics.solvers import CycleTrace, solve_batched

SYSTOLIC = ("R1", "R2", "C1", "P_th")
DIASTOLIC = ("R3", "R4", "C2")
FIT_NAMES = SYSTOLIC + DIASTOLIC
"""Table 2 names the fit identifies, systolic then diastolic."""

CHANNELS = ("P", "Q_out", "Q_in")
MEASURED_COLUMNS = ("t", "P", "Q_out", "Q_in")
"""Required CSV columns (s, mmHg, mL/s, mL/s); optional ``x`` (m)."""

FLAT_SD_LOG = 1.0
"""A direction whose standard deviation in log-parameter space exceeds this (a factor e) is
reported as not identifiable."""

PRIOR_WEIGHT = 1e-3
"""Weight of the start values in the fit's residuals, per unit of log-parameter (the data's
residuals are in units of their noise, thousands of them): negligible wherever the data
determine a direction, it only holds the directions they do not."""

NOISE_FLOOR = 1e-4
"""Smallest noise level a channel is weighted by (mmHg for P, mL/s for the flows): far below
what the mock loop's sensors resolve. A channel that reads next to nothing (a flow sensor
behind a valve that never opens: 1e-13 mL/s of the solver's round-off) would otherwise be
weighted by the inverse of that round-off, and its finite differences would make parameters
look identified that the data cannot see."""

FLAT_RTOL = 1e-8
"""Singular values below this fraction of the largest are numerically zero."""

FLOW_NOISE_FLOOR = 0.05
"""Lowest flow reading taken as sensor noise around zero flow, as a fraction of the flow
channels' range (the largest reading of either flow channel; both sensors measure the same
loop): −0.28 mL/s for a 5.5 mL/s peak. Gaussian noise of 1 % of the peak reads down to about
−3.5 % in a 3,000-sample cycle, so 5 % leaves a margin of 5 standard deviations; a reading
further below zero is a flow backwards through a check valve and is refused."""

MEASURED_RANGES: dict[str, tuple[float, float, str, str]] = {
    "P": (-760.0, 1500.0, "mmHg", "a gauge pressure above vacuum and below 2 bar, where a soft bellows bursts"),
    "Q_out": (-math.inf, 1000.0, "mL/s", "at most 60 L/min"),
    "Q_in": (-math.inf, 1000.0, "mL/s", "at most 60 L/min"),
    "x": (-1.0, 1.0, "m", "a plate travel within a metre"),
}
"""Physical range of each measured channel: (lo, hi, unit, why); a reading outside is not a
measurement of the mock loop (a unit slip, a corrupt file) and is refused."""

CYCLE_COVERAGE = 0.05
"""The samples must cover what a fit needs (:func:`check_coverage`): the first at most this
fraction of t_cycle after 0, the last at most this before the end of the phases fitted (the
cycle, or systole for the systolic parameters alone), no gap longer than this (1.5 s of a
30 s cycle)."""


@dataclass(frozen=True)
class MeasuredTraces:
    """Sensor channels over one cycle (t = 0 at the onset of systole).

    Attributes:
        t: time (s), increasing, within [0, t_cycle].
        P: chamber pressure (mmHg).
        Q_out: outlet flow (mL/s, ≥ 0).
        Q_in: inlet flow (mL/s, ≥ 0).
        x: plate position (m) or None.
    """

    t: np.ndarray
    P: np.ndarray
    Q_out: np.ndarray
    Q_in: np.ndarray
    x: np.ndarray | None = None

    def channel(self, name: str) -> np.ndarray:
        """One channel by name (``P``, ``Q_out``, ``Q_in``)."""
        return getattr(self, name)


def trace_channels(trace: CycleTrace) -> MeasuredTraces:
    """What the mock loop's sensors would read for a model cycle: P and the two valve flows."""
    return MeasuredTraces(np.asarray(trace.t), np.asarray(trace.P), np.asarray(trace.Q_out), np.asarray(trace.Q_in))


def _interp_split(t: np.ndarray, tm: np.ndarray, y: np.ndarray, t_sys: float) -> np.ndarray:
    """Interpolate y(tm) at t separately on each side of t_sys (the drive switches there)."""
    out = np.empty_like(t, dtype=float)
    for side_m, side in ((tm < t_sys, t < t_sys), (tm >= t_sys, t >= t_sys)):
        if side.any():
            out[side] = np.interp(t[side], tm[side_m], y[side_m]) if side_m.any() else 0.0
    return out


def predicted(trace: CycleTrace, t: np.ndarray) -> MeasuredTraces:
    """The sensor channels of a model cycle at the times ``t`` (s)."""
    ch = trace_channels(trace)
    vals = {c: _interp_split(t, ch.t, ch.channel(c), trace.t_sys) for c in CHANNELS}
    return MeasuredTraces(t, vals["P"], vals["Q_out"], vals["Q_in"])


def read_measured_csv(path: str | Path, t_cycle: float | None = None) -> MeasuredTraces:
    """Read ``t,P,Q_out,Q_in[,x]`` (s, mmHg, mL/s, mL/s, m).

    Raises:
        ValueError: one line naming the file, the line and the problem: what
            :func:`~softventricle.models.datafiles.read_csv` refuses (bytes that are not text, a
            missing column, a field that is not a finite number, more than
            :data:`~softventricle.models.datafiles.MAX_ROWS` rows), a time that does not
            increase, a reading outside :data:`MEASURED_RANGES`, a flow below the noise floor
            (:data:`FLOW_NOISE_FLOOR`), or (with ``t_cycle``) a time outside the cycle
            [0, t_cycle] or a gap between samples longer than :data:`CYCLE_COVERAGE` of it.
            Whether the samples cover what a fit needs is :func:`check_coverage`'s question.
    """
    def flow_floor(cols: dict[str, np.ndarray]) -> float:
        return -FLOW_NOISE_FLOOR * max(float(np.max(cols["Q_out"])), float(np.max(cols["Q_in"])), 0.0)

    def noise_floor(name: str):
        def check(cols):
            floor = flow_floor(cols)
            return at_least(name, floor, "mL/s", f"the noise floor: {100 * FLOW_NOISE_FLOOR:g} % of the flow "
                            f"channels' range {-floor / FLOW_NOISE_FLOOR:.4g} mL/s; a lower reading is a flow "
                            "backwards through a check valve, not sensor noise")(cols)
        return check

    checks = [increasing("t", "s"), *(within(c, lo, hi, unit, why) for c, (lo, hi, unit, why)
                                      in MEASURED_RANGES.items()),
              noise_floor("Q_out"), noise_floor("Q_in")]
    if t_cycle is not None:
        def in_cycle(cols):
            bad = np.flatnonzero((cols["t"] < 0) | (cols["t"] > t_cycle + 1e-9))
            if bad.size:
                k = int(bad[0])
                return k, (f"t = {cols['t'][k]:g} s is outside the cycle [0, {t_cycle:g}] s "
                           "(one cycle, t = 0 at the onset of systole)")
            return None

        def gaps(cols):
            gap = np.diff(cols["t"])
            k = int(np.argmax(gap))
            if gap[k] > CYCLE_COVERAGE * t_cycle:
                return k + 1, (f"t jumps from {cols['t'][k]:g} s to {cols['t'][k + 1]:g} s: samples at most "
                               f"{CYCLE_COVERAGE * t_cycle:g} s apart ({100 * CYCLE_COVERAGE:g} % of the cycle)")
            return None
        checks += [in_cycle, gaps]
    cols = read_csv(path, MEASURED_COLUMNS, ("x",), checks, min_rows=10).columns
    return MeasuredTraces(cols["t"], cols["P"], cols["Q_out"], cols["Q_in"], cols.get("x"))


def check_coverage(measured: MeasuredTraces, base: VentricleParams, names: Sequence[str] = FIT_NAMES) -> None:
    """Check that the samples cover the phases whose parameters ``names`` are (:data:`CYCLE_COVERAGE`).

    Systolic parameters need systole from its onset (t = 0) to its end (t_sys); a diastolic
    one needs the whole cycle. A record that cannot show a parameter is refused at once
    rather than fitted for minutes to report it unidentified.

    Raises:
        ValueError: for times outside [0, t_cycle], samples that start late or end early, or
            a gap between samples longer than the coverage margin.
    """
    t, t_cycle, t_sys = measured.t, base.protocol.t_cycle, base.protocol.t_sys
    margin = CYCLE_COVERAGE * t_cycle
    if t.min() < 0 or t.max() > t_cycle + 1e-9:
        raise ValueError(f"measured t spans [{t.min():g}, {t.max():g}] s: it must lie within one "
                         f"cycle [0, {t_cycle:g}] s of the preset")
    diastolic = [n for n in names if n in DIASTOLIC]
    end = t_cycle if diastolic else t_sys
    if t[0] > margin or t[-1] < end - margin:
        what = (f"the whole cycle (diastole for {', '.join(diastolic)})" if diastolic
                else f"systole, t = 0 to t_sys = {t_sys:g} s")
        hint = f"; to fit systole alone, fit only {','.join(SYSTOLIC)}" if diastolic and t[-1] >= t_sys - margin else ""
        raise ValueError(f"the samples span t = {t[0]:g} to {t[-1]:g} s of the {t_cycle:g} s cycle: fitting "
                         f"{', '.join(names)} needs {what} (first sample at ≤ {margin:g} s, last at ≥ "
                         f"{end - margin:g} s){hint}")
    gap = np.diff(t)
    if gap.size and gap.max() > margin:
        k = int(np.argmax(gap))
        raise ValueError(f"measured t jumps from {t[k]:g} s to {t[k + 1]:g} s: samples at most {margin:g} s apart "
                         f"({100 * CYCLE_COVERAGE:g} % of the cycle)")


def write_measured_csv(path: str | Path, m: MeasuredTraces) -> Path:
    """Write a measurement as ``t,P,Q_out,Q_in[,x]`` (the format :func:`read_measured_csv` reads)."""
    cols = {"t": m.t, "P": m.P, "Q_out": m.Q_out, "Q_in": m.Q_in}
    if m.x is not None:
        cols["x"] = m.x
    return write_csv_columns(path, cols)


def synthetic_measurement(params: VentricleParams, noise: float = 0.01, seed: int = 0, samples: int = 3001,
                          clip: bool = True) -> MeasuredTraces:
    """Sensor readings of the model's own periodic cycle (reference solver) with seeded noise.

    Each channel gets Gaussian noise of standard deviation ``noise`` times its peak. With
    ``clip`` the flows are then clipped at zero (a sensor that reads no negative flow);
    without, they keep the small negative readings a real sensor gives around zero flow
    (see :data:`FLOW_NOISE_FLOOR`). Samples are equally spaced over [0, t_cycle].
    """
    trace = simulate(params, samples=samples).trace
    t = np.linspace(0.0, params.protocol.t_cycle, samples)
    clean = predicted(trace, t)
    rng = np.random.default_rng(seed)
    noisy = {}
    for c in CHANNELS:
        y = clean.channel(c)
        y = y + noise * np.max(np.abs(y)) * rng.standard_normal(y.shape)
        noisy[c] = y if c == "P" or not clip else np.maximum(y, 0.0)
    return MeasuredTraces(t, noisy["P"], noisy["Q_out"], noisy["Q_in"])


def measured_volume(m: MeasuredTraces, edv_ml: float, A_c_m2: float | None = None) -> np.ndarray:
    """Chamber volume (mL) of a measurement, anchored at ``edv_ml`` at t = 0.

    From the plate position where measured (V = EDV − A_c·(x − x(0)), x positive inwards),
    else from the integrated net flow (∫ Q_in − Q_out, trapezoidal).
    """
    if m.x is not None and A_c_m2 is not None:
        return edv_ml - units.displacement_to_ml(m.x - m.x[0], A_c_m2)
    net = m.Q_in - m.Q_out
    inc = np.concatenate([[0.0], np.cumsum(0.5 * (net[1:] + net[:-1]) * np.diff(m.t))])
    return edv_ml + inc


# --------------------------------------------------------------------------- the fit


@dataclass
class FitResult:
    """A parameter identification.

    Attributes:
        names: fitted parameter names (Table 2).
        values: fitted values (units of ``PARAMETERS[name].unit``), None where not identifiable.
        sd: standard deviations (same units), None where not identifiable.
        identifiable: per name.
        log_values: natural logarithms of the fitted values (all names).
        log_cov: covariance of the log-parameters over the identified directions (the
            unidentified ones carry zero variance).
        flat_directions: each ``{"parameters": {name: weight}, "sd_log": float,
            "combination": str}`` — a product of powers of the parameters the data do not pin.
        params: the fitted :class:`VentricleParams` (unidentified ones at their start values).
        noise: estimated noise level per channel (channel units).
        residual_rms: RMS residual per channel (channel units).
        nfev: residual evaluations; success, message: from least_squares.
        start: the start values.
    """

    names: tuple[str, ...]
    values: dict[str, float | None]
    sd: dict[str, float | None]
    identifiable: dict[str, bool]
    log_values: np.ndarray
    log_cov: np.ndarray
    flat_directions: list[dict]
    params: VentricleParams
    noise: dict[str, float]
    residual_rms: dict[str, float]
    nfev: int
    success: bool
    message: str
    start: dict[str, float] = field(default_factory=dict)

    def to_json(self) -> dict:
        """``{"parameters": {name: {"value", "sd", "rel_sd", "unit", "identifiable"}}, ...}``."""
        pars = {}
        for n in self.names:
            v, s = self.values[n], self.sd[n]
            pars[n] = {"value": v, "sd": s, "rel_sd": (s / v if v and s is not None else None),
                       "unit": PARAMETERS[n].unit, "identifiable": self.identifiable[n],
                       "phase": "systole" if n in SYSTOLIC else "diastole"}
        return {
            "parameters": pars,
            "unidentifiable": self.flat_directions,
            "covariance_log": {"names": list(self.names), "matrix": self.log_cov.tolist(),
                               "log_values": self.log_values.tolist()},
            "noise": self.noise,
            "residual_rms": self.residual_rms,
            "nfev": self.nfev,
            "success": self.success,
            "message": self.message,
            "start": self.start,
        }


def _settings(names: Sequence[str], theta: np.ndarray) -> dict[str, float]:
    return {n: float(math.exp(v)) for n, v in zip(names, theta, strict=True)}


class _Model:
    """Weighted residuals of a parameter vector and their forward-difference Jacobian."""

    def __init__(self, base, names, measured: MeasuredTraces, solver: str, dt: float, tol: float, h: float, upper):
        self.base, self.names, self.m, self.solver = base, tuple(names), measured, solver
        self.dt, self.tol, self.h, self.upper = dt, tol, h, upper
        self.scale = {c: 1.0 for c in CHANNELS}
        self.last: tuple[np.ndarray, np.ndarray] | None = None
        self.nfev = 0

    def channels(self, theta_rows: np.ndarray) -> list[MeasuredTraces]:
        sets = [with_overrides(self.base, _settings(self.names, th)) for th in theta_rows]
        if self.solver == "reference":
            samples = max(3001, 2 * self.m.t.size + 1)
            traces = [simulate(p, samples=samples).trace for p in sets]
        else:
            traces = solve_batched(stack_coefficients(sets), dt=self.dt, tol=self.tol, record=True).traces
        return [predicted(tr, self.m.t) for tr in traces]

    def raw(self, pred: MeasuredTraces) -> dict[str, np.ndarray]:
        return {c: pred.channel(c) - self.m.channel(c) for c in CHANNELS}

    def weighted(self, pred: MeasuredTraces) -> np.ndarray:
        r = self.raw(pred)
        return np.concatenate([r[c] / self.scale[c] for c in CHANNELS])

    def noise_levels(self, theta: np.ndarray) -> dict[str, float]:
        """Each channel's noise level: RMS residual where the model's channel is non-zero.

        A flow sensor behind a shut valve reads (clipped) noise around zero, which says little
        about its noise while the valve is open; those samples are left out of the estimate.
        """
        pred = self.channels(theta[None, :])[0]
        raw = self.raw(pred)
        out = {}
        for c in CHANNELS:
            live = np.abs(pred.channel(c)) > 0
            res = raw[c][live] if live.sum() > len(self.names) else raw[c]
            out[c] = float(np.sqrt(np.mean(res**2)))
        return out

    def residuals(self, theta: np.ndarray) -> np.ndarray:
        """Weighted residuals at theta (one solve, cached)."""
        if self.last is not None and np.array_equal(self.last[0], theta):
            return self.last[1]
        r0 = self.weighted(self.channels(theta[None, :])[0])
        self.nfev += 1
        self.last = (theta.copy(), r0)
        return r0

    def jacobian(self, theta: np.ndarray) -> np.ndarray:
        """Forward differences in log-parameters.

        Batched: the base point and the columns in one batch, so they share the solver's
        step. Reference: the base point's residuals are reused when cached.
        """
        steps = np.where(theta + self.h > self.upper, -self.h, self.h)
        columns = theta + np.diag(steps)
        if self.solver == "reference" and self.last is not None and np.array_equal(self.last[0], theta):
            r0, preds = self.last[1], self.channels(columns)
        else:
            both = self.channels(np.vstack([theta, columns]))
            r0, preds = self.weighted(both[0]), both[1:]
        return np.column_stack([(self.weighted(p) - r0) / s for p, s in zip(preds, steps, strict=True)])


def _channel_rms(r: np.ndarray, scale: dict[str, float], n: int) -> dict[str, float]:
    """RMS of each channel's residual in its own units, from the stacked weighted residuals."""
    return {c: float(np.sqrt(np.mean((r[k * n:(k + 1) * n] * scale[c]) ** 2))) for k, c in enumerate(CHANNELS)}


def _covariance(names, J: np.ndarray, r: np.ndarray):
    """(covariance of the log-parameters over the identified directions, flat directions).

    The directions come from the SVD of the weighted Jacobian J = U·S·Vᵀ; a direction is
    flat when its singular value is numerically zero or its Gauss–Newton standard deviation
    s/S_i exceeds :data:`FLAT_SD_LOG`. Over the others the covariance is the
    heteroscedasticity-consistent (White) sandwich A·Jᵀ·diag(r²)·J·A with A = V·S⁻²·Vᵀ,
    which stays right where the noise is not uniform within a channel (a flow sensor
    clipped at zero while the valve is shut).
    """
    _, sv, Vt = np.linalg.svd(J, full_matrices=False)
    s2 = float(r @ r) / max(r.size - len(names), 1)
    sd_dir = np.sqrt(s2) / np.where(sv > 0, sv, np.nan)
    flat = (sv <= FLAT_RTOL * sv.max()) | ~np.isfinite(sd_dir) | (sd_dir > FLAT_SD_LOG)
    keep = ~flat
    A = (Vt[keep].T / sv[keep] ** 2) @ Vt[keep]
    B = (J * r[:, None]).T @ (J * r[:, None]) * r.size / max(r.size - len(names), 1)
    cov = A @ B @ A
    directions = []
    for i in np.flatnonzero(flat):
        v = Vt[i] * np.sign(Vt[i][np.argmax(np.abs(Vt[i]))])
        involved = {n: round(float(w), 3) for n, w in zip(names, v, strict=True) if abs(w) >= 0.2}
        combo = " · ".join(f"{n}^{w:+.2f}" for n, w in involved.items())
        directions.append({"parameters": involved, "sd_log": (None if not np.isfinite(sd_dir[i])
                                                              else float(sd_dir[i])),
                           "combination": combo})
    return cov, directions


def identify(
    measured: MeasuredTraces,
    base: VentricleParams,
    names: Sequence[str] = FIT_NAMES,
    solver: str = "reference",
    dt: float = 0.05,
    tol: float = 1e-9,
    fd_step: float = 1e-4,
    max_nfev: int = 60,
) -> FitResult:
    """Fit ``names`` (Table 2 hydraulics) of ``base`` to ``measured``; ``base`` gives the start.

    Two passes of :func:`scipy.optimize.least_squares` (trust-region reflective, log
    parameters bounded within a factor 10 of the start, P_th above P_ref): the first weights
    each channel by its peak, the second by its noise level estimated from the first pass's
    residuals. ``solver`` evaluates the model: ``"reference"`` (event-aware, the default:
    the SEA's fast filling needs it) or ``"batched"`` (one batched solve per Jacobian, step
    ``dt`` in s and periodic tolerance ``tol``). ``fd_step`` is the finite-difference step in
    log-parameters.

    Raises:
        ValueError: for an unknown solver, a name that is not a fittable hydraulic
            parameter, or samples that do not cover the phases fitted (:func:`check_coverage`).
    """
    if solver not in ("reference", "batched"):
        raise ValueError(f"solver={solver!r} is unknown; valid: reference, batched")
    names = tuple(names)
    bad = [n for n in names if n not in FIT_NAMES]
    if bad:
        raise ValueError(f"cannot fit {', '.join(bad)}: the fit identifies {', '.join(FIT_NAMES)}")
    check_coverage(measured, base, names)
    start = {n: float(base.get(n)) for n in names}
    theta0 = np.log([start[n] for n in names])
    lower, upper = theta0 - math.log(10.0), theta0 + math.log(10.0)
    if "P_th" in names:
        k = names.index("P_th")
        lower[k] = max(lower[k], math.log(base.get("P_ref") * 1.05 + 1e-9))
        theta0[k] = max(theta0[k], lower[k] + 1e-6)
    model = _Model(base, names, measured, solver, dt, tol, fd_step, upper - 1e-12)

    for c in CHANNELS:
        model.scale[c] = max(float(np.max(np.abs(measured.channel(c)))), NOISE_FLOOR)
    opts = dict(bounds=(lower, upper), method="trf", x_scale=1.0, ftol=1e-6, xtol=1e-6, gtol=1e-8)
    # a weak anchor to the start (PRIOR_WEIGHT per unit of log-parameter) keeps a direction the
    # data do not see where it began instead of letting it drift to a bound, where the model's
    # other sensitivities change; it is left out of the covariance below
    theta_start = theta0.copy()

    def fun(theta):
        return np.concatenate([model.residuals(theta), PRIOR_WEIGHT * (theta - theta_start)])

    def jac(theta):
        return np.vstack([model.jacobian(theta), PRIOR_WEIGHT * np.eye(theta.size)])

    sol = least_squares(fun, theta0, jac=jac, max_nfev=max_nfev, **opts)
    for c, sigma in model.noise_levels(sol.x).items():
        model.scale[c] = max(sigma, NOISE_FLOOR)
    model.last = None
    sol = least_squares(fun, sol.x, jac=jac, max_nfev=max(3, max_nfev // 4), **opts)
    # trf evaluates the Jacobian at every accepted point, so at sol.x; the data's rows only
    r, J = sol.fun[:-len(names)], sol.jac[:-len(names)]
    cov, flat = _covariance(names, J, r)
    involved = {n for d in flat for n in d["parameters"]}
    values, sd, ident = {}, {}, {}
    for i, n in enumerate(names):
        ok = n not in involved
        ident[n] = ok
        values[n] = float(math.exp(sol.x[i])) if ok else None
        sd[n] = float(math.exp(sol.x[i]) * math.sqrt(max(cov[i, i], 0.0))) if ok else None
    fitted = with_overrides(base, _settings(names, sol.x))
    return FitResult(
        names=names, values=values, sd=sd, identifiable=ident, log_values=sol.x.copy(), log_cov=cov,
        flat_directions=flat, params=fitted,
        noise={c: float(model.scale[c]) for c in CHANNELS},
        residual_rms=_channel_rms(r, model.scale, measured.t.size),
        nfev=model.nfev, success=bool(sol.success), message=str(sol.message), start=start,
    )


def propagate_fit(fit: FitResult, n_samples: int = DEFAULT_SAMPLES, seed: int = 0, grid: int = 0,
                  record: bool = True, scheduler=None, progress: bool = False) -> Propagation:
    """Sample the fit's log-normal posterior (``log_cov``) and solve every draw (batched).

    The directions the data do not identify carry no variance: the intervals are those of
    the measured protocol, which by definition does not depend on them.

    Raises:
        ValueError: for fewer than 1 sample.
    """
    if n_samples < 1:
        raise ValueError(f"samples={n_samples} is out of range: must be ≥ 1")
    rng = np.random.default_rng(seed)
    draws = lognormal_draws(fit.names, fit.log_values, fit.log_cov, n_samples, rng)
    sources = [f"{', '.join(fit.names)}: log-normal with the fit's covariance"]
    return propagate(fit.params, draws, seed, sources, grid=grid, record=record, scheduler=scheduler,
                     progress=progress)
