"""Inverse design: choose the actuator and protocol that give a target P–V loop.

The search runs over a grid of actuator settings — for TCPAs the muscle type (Table 1 and
saved types) × φ_M × heating current I × external load F_ext; for the SEA the series
stiffness k_s × φ_M parallel springs × pre-displacement x_ED × PWM duty — and solves every
candidate with the batched solver (:func:`~softventricle.models.design.scaleout.evaluate_sets`,
in-process or on Dask). If the grid is larger than the budget, a seeded random half of the
budget is solved first and the rest, in rounds of a tenth of the budget, goes to the unsolved
grid neighbours (one step along any axis) of the best designs so far.

Each design gets a *loop error* against the target and an *energy per cycle*:

* loop error = √(mean of the squared terms) over the relative SV error, the relative P_max
  error and, with a target loop, the loop-shape distance of
  :func:`~softventricle.models.design.scaleout.loop_shape_error` (0 for a perfect match);
* energy per cycle (J): TCPA Joule heat φ_M·I²·R_heater·t_sys with R_heater the heating
  wire's resistance per muscle (a parameter, illustrative); SEA the motor's
  mechanical work on the series spring over its advance, ∫F_motor dx_act from 0 to the
  travel it reached (Eqs. 16–18).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from scipy.integrate import quad

from softventricle.models.datafiles import increasing, read_csv_table
from softventricle.models.design.scaleout import (
    SUMMARY,
    EvalOptions,
    TargetLoop,
    batch_key,
    check_chunk_size,
    evaluate_chunk,
    stream_chunks,
)
from softventricle.models.physics import actuation, units
from softventricle.models.physics.awk3 import Coefficients, coefficients, stack_coefficients
from softventricle.models.physics.metrics import compute_metrics
from softventricle.models.physics.parameters import PARAMETERS, VentricleParams, max_current, with_overrides
from softventricle.models.physics.solvers import solve_batched
from softventricle.models.physics.tcpa_types import TCPA_TYPES, get_tcpa_type, load_user_types

MAX_AXIS_VALUES = 10_000
"""Most values one search axis may hold (a LO:HI:STEP typo must not allocate billions)."""

MAX_BUDGET = 10_000_000
"""Most designs one search may solve (at the batched solver's rate, hours of work)."""

MAX_GRID = 2**62
"""Most points a search grid may hold (its flat indices are 64-bit integers)."""


def _steps(lo: float, hi: float, step: float) -> list[float]:
    n = int(round((hi - lo) / step))
    return [round(lo + k * step, 12) for k in range(n + 1)]


_DEFAULT_GRID: dict[str, dict[str, tuple[float, float, float]]] = {
    "tcpa": {"I": (0.35, 0.50, 0.025), "F_ext": (0.0, 10.0, 2.5)},
    "sea": {"k_s": (1000.0, 5000.0, 500.0), "x_ED": (0.010, 0.020, 0.0025), "duty": (0.6, 1.0, 0.1)},
}
"""The continuous axes of the default grids: (LO, HI, STEP) in the parameter's unit."""


def default_axes(kind: str, refine: int = 1) -> dict[str, list]:
    """The default search grid for ``"tcpa"`` or ``"sea"``.

    TCPA: the Joule-heated Table 1 types and every saved type (heat-gun monocoils have no
    current to choose), φ_M 1–12, I 0.35–0.50 A in 25 mA steps, F_ext 0–10 N in 2.5 N steps.
    SEA: k_s 1000–5000 N/m in 500 N/m steps, φ_M 0–4, x_ED 10–20 mm in 2.5 mm steps, duty
    0.6–1.0 in 0.1 steps. With ``refine`` = s > 1 every step of the continuous axes (I and
    F_ext; k_s, x_ED and duty) is cut into s equal parts: the same ranges, the coarse grid's
    points among the fine grid's.

    Raises:
        ValueError: for an unknown kind or a refinement below 1.
    """
    if kind not in _DEFAULT_GRID:
        raise ValueError(f"kind={kind!r} is unknown; valid: tcpa, sea")
    if not (isinstance(refine, int) and refine >= 1):
        raise ValueError(f"refine={refine!r} is out of range: must be a whole number ≥ 1")
    cont = {k: _steps(lo, hi, step / refine) for k, (lo, hi, step) in _DEFAULT_GRID[kind].items()}
    if kind == "tcpa":
        types = [n for n, t in TCPA_TYPES.items() if t.wire_mm is not None] + list(load_user_types())
        return {"tcpa_type": types, "phi_M": list(range(1, 13)), **cont}
    return {"k_s": cont["k_s"], "phi_M": list(range(0, 5)), "x_ED": cont["x_ED"], "duty": cont["duty"]}


def _grid_size(axes: dict[str, list]) -> int:
    return math.prod(len(v) for v in axes.values())


def design_axes(kind: str, budget: int, axes: dict[str, list] | None = None) -> dict[str, list]:
    """The grid a search with ``budget`` runs on: the default grid with ``axes`` replacing or adding axes.

    When the budget holds more designs than the coarse grid, the default continuous axes
    (those ``axes`` does not replace) are refined (:func:`default_axes`, ``refine``) to the
    finest grid that the budget still holds whole: a budget of 10⁶ gives the TCPA 982,800
    designs (I in 0.86 mA steps, F_ext in 0.086 N steps, 48 types × φ_M).
    """
    axes = dict(axes or {})
    refined = {k: int(round((hi - lo) / step)) for k, (lo, hi, step) in _DEFAULT_GRID[kind].items() if k not in axes}
    fixed = _grid_size({**{k: v for k, v in default_axes(kind).items() if k not in refined}, **axes})

    def size(s: int) -> int:  # the grid's size at refinement s, without building it
        return fixed * math.prod(n * s + 1 for n in refined.values())

    refine = 1
    if refined:
        most = min((MAX_AXIS_VALUES - 1) // n for n in refined.values())  # no axis above MAX_AXIS_VALUES
        hi = 1
        while hi < most and size(hi * 2) <= budget:
            hi *= 2
        lo, hi = hi, min(2 * hi, most)
        while lo < hi:  # the largest s in [lo, hi] with size(s) ≤ budget
            mid = (lo + hi + 1) // 2
            lo, hi = (mid, hi) if size(mid) <= budget else (lo, mid - 1)
        refine = lo
    return {**default_axes(kind, refine), **axes}


def check_axis(name: str, values: Sequence) -> None:
    """Refuse an axis that is no parameter, holds no value or more than :data:`MAX_AXIS_VALUES`.

    Raises:
        ValueError: naming ``axis``, the name and what is wrong.
    """
    if name not in PARAMETERS:
        raise ValueError(f"axis={name!r} is not a parameter name; valid: {', '.join(PARAMETERS)}")
    if not 1 <= len(values) <= MAX_AXIS_VALUES:
        raise ValueError(f"axis {name} has {len(values):.3g} values: out of range, must be 1 to {MAX_AXIS_VALUES}")


# --------------------------------------------------------------------------- target


@dataclass(frozen=True)
class DesignTarget:
    """What the design must achieve.

    Attributes:
        SV: target stroke volume (mL).
        P_max: target peak pressure (mmHg).
        loop: a target loop (shape term), or None.
    """

    SV: float
    P_max: float
    loop: TargetLoop | None = None

    def __post_init__(self) -> None:
        for name, v, unit in (("target_sv", self.SV, "mL"), ("target_pmax", self.P_max, "mmHg")):
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"{name}={v} is out of range: must be > 0 {unit}")

    def to_json(self) -> dict[str, Any]:
        """Plain data (the loop's scales, not its points)."""
        out: dict[str, Any] = {"SV": self.SV, "P_max": self.P_max, "loop": self.loop is not None}
        if self.loop is not None:
            out["loop_scales"] = {"V_scale_mL": self.loop.V_scale, "P_scale_mmHg": self.loop.P_scale}
        return out


def read_target_loop(path: str | Path) -> TargetLoop:
    """A target loop from a CSV with header ``V,P`` (mL, mmHg), optional ``t`` (s, increasing).

    Raises:
        ValueError: one line naming the file, line and problem.
    """
    cols = read_csv_table(path, ("V", "P"), ("t",), [increasing("t", "s")], min_rows=10)
    return TargetLoop.from_curve(cols["V"], cols["P"])


def make_target(sv: float | None, p_max: float | None, loop: TargetLoop | None) -> DesignTarget:
    """A target from the given numbers; SV and P_max default to the loop's.

    Raises:
        ValueError: if neither the numbers nor a loop are given.
    """
    if loop is not None:
        sv = loop.V_scale if sv is None else sv
        p_max = loop.P_scale if p_max is None else p_max
    if sv is None or p_max is None:
        raise ValueError("target_sv and target_pmax, or a target loop, are needed: a design needs a target")
    return DesignTarget(float(sv), float(p_max), loop)


def loop_errors(values: dict[str, np.ndarray], target: DesignTarget) -> np.ndarray:
    """√(mean squared terms) of the relative SV and P_max errors and the shape error (if any)."""
    terms = [(values["SV"] - target.SV) / target.SV, (values["P_max"] - target.P_max) / target.P_max]
    if target.loop is not None:
        terms.append(values["shape_error"])
    return np.sqrt(np.mean(np.square(terms), axis=0))


# --------------------------------------------------------------------------- energy


def motor_work_from_J(F_ext: float, k_s: float, k_par: float, travel_m: float) -> float:
    """Work (J) of the SEA motor on the series spring advancing from 0 to ``travel_m`` (m).

    F_motor(x) = k_s·(x − x_c(x)) with x_c of Eqs. 16–18 (load F_ext in N, stiffnesses in
    N/m); the motor holds still for the rest of systole and the spring's energy is not
    recovered in the release.
    """

    def force(x: float) -> float:
        x_c = actuation.sea_compression_from_position(x, F_ext, k_s, k_par)
        return float(actuation.sea_motor_force(x, x_c, k_s))

    kink = F_ext / k_s
    points = [kink] if 0 < kink < travel_m else None
    return float(quad(force, 0.0, travel_m, points=points)[0]) if travel_m > 0 else 0.0


def motor_work_J(params: VentricleParams, travel_m: float) -> float:
    """Work (J) of the SEA motor of ``params`` advancing from 0 to ``travel_m`` (:func:`motor_work_from_J`)."""
    a = params.actuator
    return motor_work_from_J(a.F_ext, a.k_s, params.k_par, travel_m)


def energy_per_cycle_J(params: VentricleParams, travel_m: float = 0.0) -> float:
    """Energy per cycle (J): TCPA Joule heat φ_M·I²·R_heater·t_sys, SEA motor work (see module)."""
    if params.kind == "tcpa":
        a = params.actuator
        return a.phi_M * a.I**2 * a.R_heater * params.protocol.t_sys
    return motor_work_J(params, travel_m)


def pareto_front(error: np.ndarray, energy: np.ndarray) -> np.ndarray:
    """Boolean mask of the designs no other design beats in both loop error and energy.

    Of designs equal in both, the first one is on the front.
    """
    order = np.lexsort((error, energy))
    mask = np.zeros(error.size, dtype=bool)
    best = np.inf
    for i in order:
        if error[i] < best:
            mask[i] = True
            best = error[i]
    return mask


# --------------------------------------------------------------------------- the grid, in bulk


@dataclass(frozen=True)
class DesignGrid:
    """A search grid: the base parameters and the axes, each design a flat index into their product.

    Attributes:
        base: the parameters every design starts from.
        axes: ``{name: values}``; a design sets each named parameter to one of its values.
    """

    base: VentricleParams
    axes: dict[str, list]

    @property
    def names(self) -> list[str]:
        """The axis names, in order."""
        return list(self.axes)

    @property
    def shape(self) -> tuple[int, ...]:
        """Values per axis."""
        return tuple(len(v) for v in self.axes.values())

    @property
    def size(self) -> int:
        """Designs in the grid."""
        return _grid_size(self.axes)

    def design(self, flat: int) -> dict[str, Any]:
        """``{name: value}`` of the design at flat index ``flat``."""
        idx = np.unravel_index(int(flat), self.shape)
        return {n: self.axes[n][int(i)] for n, i in zip(self.names, idx, strict=True)}

    def params(self, flat: int) -> VentricleParams:
        """The parameters of the design at ``flat`` (``with_overrides``: every check of the model)."""
        return with_overrides(self.base, self.design(flat))


_HYDRAULIC_AXES = ("R1", "R2", "R3", "R4", "C1", "C2")
_BULK_AXES = {"tcpa": {"tcpa_type", "phi_M", "I", "F_ext", "R_heater", *_HYDRAULIC_AXES},
              "sea": {"k_s", "phi_M", "x_ED", "duty", "F_ext", *_HYDRAULIC_AXES}}
"""Axes whose designs :class:`BulkPlan` builds as arrays; a grid with any other axis is built one
design at a time (``with_overrides``), exactly as before."""


def _valid_number(v) -> bool:
    return isinstance(v, int | float | np.integer | np.floating) and not isinstance(v, bool)


@dataclass(frozen=True)
class BulkPlan:
    """What a worker needs to build any design of a grid as arrays: plain numbers, no names.

    Made by :func:`bulk_plan` in the client; the muscle types are looked up there, so a worker
    needs neither the Table 1 registry nor the saved types. :meth:`build` gives the
    coefficients of a chunk of flat indices, the mask of the feasible designs (what
    ``with_overrides`` and the chamber's volume check accept) and the energy per cycle where
    it does not need the cycle (TCPA).
    """

    kind: str
    shape: tuple[int, ...]
    names: tuple[str, ...]
    values: dict[str, np.ndarray]
    """per axis, its values as numbers (``tcpa_type``: the index into ``types``)"""
    base_numbers: dict[str, float]
    coeffs: Coefficients
    """the base set's, stacked as a batch of one"""
    types: dict[str, np.ndarray]
    """per muscle property (k_p, k_t, F_M0, I_max, valid), an array over the type axis"""

    def numbers(self, flat: np.ndarray) -> dict[str, np.ndarray]:
        """Each axis's value for each design of ``flat`` (numbers; the type as its index)."""
        idx = np.unravel_index(np.asarray(flat, dtype=np.int64), self.shape)
        return {n: self.values[n][i] for n, i in zip(self.names, idx, strict=True)}

    def _get(self, x: dict[str, np.ndarray], name: str, n: int) -> np.ndarray:
        return x[name] if name in x else np.full(n, self.base_numbers[name])

    def build(self, flat: np.ndarray) -> tuple[Coefficients | None, np.ndarray, np.ndarray | None]:
        """(coefficients of the feasible designs, feasible mask over ``flat``, TCPA energy per cycle in J).

        The arithmetic is that of :func:`~softventricle.models.physics.awk3.coefficients`
        with the formulas of :mod:`~softventricle.models.physics.actuation` on arrays, and the
        checks are those ``with_overrides`` makes for these parameters
        (``test_bulk_designs_equal_the_per_design_path`` holds the two equal).
        """
        flat = np.asarray(flat, dtype=np.int64)
        n = flat.size
        x = self.numbers(flat)
        g = self._get
        ok = np.ones(n, dtype=bool)
        with np.errstate(all="ignore"):
            for name in _HYDRAULIC_AXES:
                if name in x:
                    ok &= np.isfinite(x[name]) & (x[name] > 0)
            phi = g(x, "phi_M", n)
            ok &= phi == np.floor(phi)  # a whole number of muscles or springs
            F_ext = g(x, "F_ext", n)
            ok &= np.isfinite(F_ext) & (F_ext >= 0)
            k_c, A_c, V_free = (self.base_numbers[k] for k in ("k_c", "A_c", "V_free"))
            if self.kind == "tcpa":
                t = x["tcpa_type"] if "tcpa_type" in x else np.full(n, int(self.base_numbers["tcpa_type"]))
                k_p, k_t, F_M0 = (self.types[k][t] for k in ("k_p", "k_t", "F_M0"))
                I = g(x, "I", n)
                R_heater = g(x, "R_heater", n)
                ok &= self.types["valid"][t] & (phi >= 1) & (phi <= 1000)
                ok &= np.isfinite(I) & (I > 0) & (I <= self.types["I_max"][t])
                ok &= np.isfinite(R_heater) & (R_heater > 0)
                gamma = (I / self.base_numbers["I_ref"]) ** 2
                ok &= F_ext < phi * gamma * F_M0
                V_rest = V_free + units.displacement_to_ml(actuation.tcpa_delta_ED(F_ext, k_c, phi, k_p), A_c)
            else:
                k_s, x_ED, duty = g(x, "k_s", n), g(x, "x_ED", n), g(x, "duty", n)
                L_max = self.base_numbers["L_max"]
                ok &= np.isfinite(k_s) & (k_s > 0) & (duty >= 0) & (duty <= 1)
                ok &= np.isfinite(x_ED) & (x_ED >= 0) & (x_ED < L_max) & (phi >= 0) & (phi <= 1000)
                k_par = k_c + phi * self.base_numbers["k_p"]
                V_rest = V_free - units.displacement_to_ml(k_s * x_ED / (k_s + k_par), A_c)
            ok &= V_rest > 0  # coefficients' check_volume: a chamber that is empty at rest
        m = int(ok.sum())
        if m == 0:
            return None, ok, None
        fields_ = {}
        for f in dataclasses.fields(Coefficients):  # the base set's, per set where a batch holds one per set
            v = getattr(self.coeffs, f.name)
            fields_[f.name] = np.full(m, v[0], dtype=float) if isinstance(v, np.ndarray) else v
        for name in _HYDRAULIC_AXES:
            if name in x:
                fields_[name] = np.asarray(x[name][ok], dtype=float)
        fields_["V_rest"] = V_rest[ok]
        energy = None
        if self.kind == "tcpa":
            k_p, k_t, F_M0, phi, gamma, F = k_p[ok], k_t[ok], F_M0[ok], phi[ok], gamma[ok], F_ext[ok]
            stroke = actuation.tcpa_stroke
            fields_["dx"] = stroke(F, k_c, phi, k_p, k_t, F_M0, gamma)
            fields_["dx1"] = stroke(F, k_c, phi, k_p, k_t, F_M0, 1.0)
            fields_["u_on"] = gamma
            energy = phi * I[ok] ** 2 * R_heater[ok] * self.base_numbers["t_sys"]
        else:
            fields_["F_ext"] = np.asarray(F_ext[ok], dtype=float)
            fields_["k_s"] = np.asarray(k_s[ok], dtype=float)
            fields_["k_par"] = k_par[ok]
            fields_["x_stop"] = L_max - x_ED[ok]
            fields_["duty"] = np.asarray(duty[ok], dtype=float)
        return Coefficients(**fields_), ok, energy


def bulk_plan(grid: DesignGrid) -> BulkPlan | None:
    """The :class:`BulkPlan` of ``grid``, or None if an axis is one it does not build in bulk.

    Raises:
        ValueError: if the base parameters themselves fail (the chamber's volume check).
    """
    base, kind = grid.base, grid.base.kind
    if not set(grid.names) <= _BULK_AXES[kind]:
        return None
    if any(not _valid_number(v) for n, vals in grid.axes.items() if n != "tcpa_type" for v in vals):
        return None
    a, ch = base.actuator, base.chamber
    numbers: dict[str, float] = {"k_c": ch.k_c, "A_c": ch.A_c, "V_free": ch.V_free, "phi_M": a.phi_M,
                                 "F_ext": a.F_ext, "t_sys": base.protocol.t_sys}
    numbers.update({k: base.get(k) for k in _HYDRAULIC_AXES})
    values = {n: np.asarray(v, dtype=float) for n, v in grid.axes.items() if n != "tcpa_type"}
    types: dict[str, np.ndarray] = {}
    if kind == "tcpa":
        names = list(grid.axes.get("tcpa_type", [a.tcpa_type]))
        numbers.update(I=a.I, I_ref=a.I_ref, R_heater=a.R_heater, tcpa_type=0)
        props = []
        for name in names:
            try:
                m = get_tcpa_type(str(name))
                props.append((m.k_p, m.k_t, m.F_M0_N, max_current(dataclasses.replace(a, tcpa_type=str(name))), True))
            except (ValueError, TypeError):
                props.append((np.nan, np.nan, np.nan, -np.inf, False))
        types = {k: np.array([p[j] for p in props], dtype=float if k != "valid" else bool)
                 for j, k in enumerate(("k_p", "k_t", "F_M0", "I_max", "valid"))}
        if "tcpa_type" in grid.axes:
            values["tcpa_type"] = np.arange(len(names))
    else:
        numbers.update(k_s=a.k_s, x_ED=a.x_ED, duty=a.duty, L_max=a.L_max, k_p=a.k_p)
    return BulkPlan(kind, grid.shape, tuple(grid.names), values, numbers, stack_coefficients([base]), types)


# --------------------------------------------------------------------------- chunks of designs


@dataclass(frozen=True)
class DesignChunk:
    """One task of a search: designs by flat index, their order in the search, and how to build them.

    Attributes:
        flat: flat grid indices (int64).
        seq: each design's position in the order the search submitted them (ties go to the first).
        coeffs: the designs' stacked coefficients, built in the client (None: build them from the plan).
        energy: their energy per cycle (J) where known without the cycle, else None.
    """

    flat: np.ndarray
    seq: np.ndarray
    coeffs: Coefficients | None = None
    energy: np.ndarray | None = None


@dataclass(frozen=True)
class SearchContext:
    """What every chunk of one search shares (it travels to each Dask worker once)."""

    plan: BulkPlan | None
    options: EvalOptions
    target: DesignTarget


def evaluate_design_chunk(ctx: SearchContext, chunk: DesignChunk) -> dict[str, np.ndarray]:
    """Solve one chunk of designs; plain arrays out, one entry per feasible design.

    Keys: ``flat``, ``seq``, ``loop_error``, ``energy_per_cycle_J``, the :data:`SUMMARY`
    metrics (ESP and stroke_work NaN without traces), ``shape_error`` (with a target loop) and
    ``n_infeasible``, the designs of the chunk the parameters reject.
    """
    if chunk.coeffs is not None:
        coeffs, ok, energy = chunk.coeffs, np.ones(chunk.flat.size, dtype=bool), chunk.energy
    else:
        coeffs, ok, energy = ctx.plan.build(chunk.flat)
    out: dict[str, np.ndarray] = {"flat": chunk.flat[ok], "seq": chunk.seq[ok],
                                  "n_infeasible": np.array(int(chunk.flat.size - ok.sum()))}
    if coeffs is None:
        empty = np.empty(0)
        return {**out, "loop_error": empty, "energy_per_cycle_J": empty, **{k: empty for k in SUMMARY},
                **({"shape_error": empty} if ctx.target.loop is not None else {})}
    values = evaluate_chunk((coeffs, ctx.options))
    if energy is None:  # the SEA: the motor's work up to the travel the cycle reached
        k_s, k_par, F_ext = (np.broadcast_to(getattr(coeffs, k), ok.sum()) for k in ("k_s", "k_par", "F_ext"))
        energy = np.array([motor_work_from_J(float(F_ext[i]), float(k_s[i]), float(k_par[i]), float(z))
                           for i, z in enumerate(values["z_max"])])
    out["loop_error"] = loop_errors(values, ctx.target)
    out["energy_per_cycle_J"] = np.asarray(energy, dtype=float)
    for k in SUMMARY:
        out[k] = values[k]
    if ctx.target.loop is not None:
        out["shape_error"] = values["shape_error"]
    return out


# --------------------------------------------------------------------------- search

SUMMARY_CHUNK = 4096
"""Designs per chunk without traces: the batched solver's cost per set falls with the batch
(about 1 ms a set at 256 sets, 0.15 ms at 4,096, numpy, TCPA), and a Dask task of that size
takes seconds against the milliseconds a task costs the scheduler."""

TRACE_CHUNK = 256
"""Designs per chunk with traces (a loop target, the SEA's motor work): a trace keeps about 50 kB."""

PLOT_POINTS = 20_000
"""Most (loop error, energy) points a search keeps for the plot (every k-th design in search order)."""


def needs_traces(kind: str, target: DesignTarget) -> bool:
    """Whether ranking a search needs every design's cycle trace.

    It does for a target loop (the shape error) and for the SEA (the motor's work runs to the
    travel the cycle reached); a TCPA search for SV and P_max ranks on the batched solver's
    own metrics, and only the reported designs are traced (ESP, stroke work).
    """
    return target.loop is not None or kind == "sea"


@dataclass
class DesignResult:
    """A finished search.

    Attributes:
        rows: the best designs (lowest loop error first), at most ``keep`` of them; each a dict
            with ``rank``, ``design``, ``metrics``, ``loop_error``, ``energy_per_cycle_J``,
            ``pareto`` (and ``shape_error`` with a target loop).
        axes: the grid searched.
        target: the target.
        n_grid: grid size; n_infeasible: designs the parameters reject (e.g. F_ext ≥
            φ_M·γ_I·F_M0); n_evaluated: designs solved.
        budget: the budget.
        params: the :class:`VentricleParams` of each row, same order.
        scatter: (loop error, energy per cycle in J) of at most :data:`PLOT_POINTS` solved
            designs, every k-th in search order, for the plot.
        front: (loop error, energy per cycle in J) of the Pareto front, by energy.
        traced: whether every design was solved with its trace. Else the designs were ranked
            on the batched solver's own SV and P_max, and the best of them re-ranked on their
            traces (the rows' metrics are those of
            :func:`~softventricle.models.physics.metrics.compute_metrics` either way).
    """

    rows: list[dict[str, Any]]
    axes: dict[str, list]
    target: DesignTarget
    n_grid: int
    n_infeasible: int
    n_evaluated: int
    budget: int
    params: list[VentricleParams] = field(default_factory=list)
    scatter: tuple[np.ndarray, np.ndarray] = (np.empty(0), np.empty(0))
    front: tuple[np.ndarray, np.ndarray] = (np.empty(0), np.empty(0))
    traced: bool = True


def _concat(a: dict[str, np.ndarray] | None, b: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    return dict(b) if a is None else {k: np.concatenate([a[k], b[k]]) for k in a}


def _take(d: dict[str, np.ndarray], idx) -> dict[str, np.ndarray]:
    return {k: v[idx] for k, v in d.items()}


class _Stream:
    """Running results of a search: the best ``keep`` designs, the Pareto front, a thinned scatter.

    Memory stays bounded by ``keep``, the front and :data:`PLOT_POINTS`, whatever the number of
    designs; with ``history`` (the neighbour rounds of a budget below the grid) it also keeps
    each design's flat index and loop error (16 bytes a design). Merges are independent of the
    order chunks arrive in: every tie goes to the design submitted first (``seq``).
    """

    def __init__(self, keep: int, stride: int, history: bool) -> None:
        self.keep, self.stride = keep, stride
        self.best: dict[str, np.ndarray] | None = None
        self.front: dict[str, np.ndarray] | None = None
        self.scatter: dict[str, np.ndarray] | None = None
        self.history: list[tuple[np.ndarray, np.ndarray, np.ndarray]] | None = [] if history else None
        self.n_evaluated = self.n_infeasible = 0

    def add(self, r: dict[str, np.ndarray]) -> None:
        self.n_infeasible += int(r["n_infeasible"])
        r = {k: v for k, v in r.items() if k != "n_infeasible"}
        n = r["flat"].size
        if n == 0:
            return
        self.n_evaluated += n
        both = _concat(self.best, r)
        self.best = _take(both, np.lexsort((both["seq"], both["loop_error"]))[: self.keep])
        both = _concat(self.front, r)
        both = _take(both, np.argsort(both["seq"], kind="stable"))
        self.front = _take(both, pareto_front(both["loop_error"], both["energy_per_cycle_J"]))
        pick = r["seq"] % self.stride == 0
        self.scatter = _concat(self.scatter, {k: r[k][pick] for k in ("seq", "loop_error", "energy_per_cycle_J")})
        if self.history is not None:
            self.history.append((r["seq"], r["flat"], r["loop_error"]))

    def ranked_history(self) -> np.ndarray:
        """Flat indices of every design solved so far, best first."""
        seq, flat, err = (np.concatenate([h[k] for h in self.history]) for k in range(3))
        order = np.argsort(seq, kind="stable")
        return flat[order][np.argsort(err[order], kind="stable")]


def check_search(budget: int, chunk_size: int | None) -> None:
    """Refuse a budget outside [1, :data:`MAX_BUDGET`] or a chunk size outside [1, ``MAX_CHUNK``].

    Raises:
        ValueError: naming ``budget`` or ``chunk_size``, its value and the valid range.
    """
    if isinstance(budget, bool) or not isinstance(budget, int | np.integer) or not 1 <= budget <= MAX_BUDGET:
        raise ValueError(f"budget={budget!r} is out of range: must be a whole number in [1, {MAX_BUDGET}] (designs)")
    if chunk_size is not None:
        check_chunk_size(chunk_size)


def _chunks(flat: np.ndarray, seq0: int, size: int) -> Iterator[tuple[np.ndarray, np.ndarray]]:
    for k in range(0, flat.size, size):
        part = flat[k:k + size]
        yield part, np.arange(seq0 + k, seq0 + k + part.size, dtype=np.int64)


def _client_chunks(grid: DesignGrid, flat: np.ndarray, seq: np.ndarray, stream: _Stream) -> Iterator[DesignChunk]:
    """One design at a time (``with_overrides``, ``stack_coefficients``): the path for any axis.

    The designs the parameters reject are counted on ``stream`` here; the rest are grouped by
    what a batch must share (:func:`~softventricle.models.design.scaleout.batch_key`).
    """
    feasible: dict[tuple, list[tuple[int, int, VentricleParams]]] = {}
    for k, q in zip(flat.tolist(), seq.tolist(), strict=True):
        try:
            p = grid.params(k)
            coefficients(p)  # the chamber's volume check
        except ValueError:
            stream.n_infeasible += 1
            continue
        feasible.setdefault(batch_key(p), []).append((k, q, p))
    for items in feasible.values():
        sets = [p for _, _, p in items]
        energy = np.array([energy_per_cycle_J(p) for p in sets]) if sets[0].kind == "tcpa" else None
        yield DesignChunk(np.array([k for k, _, _ in items], dtype=np.int64),
                          np.array([q for _, q, _ in items], dtype=np.int64), stack_coefficients(sets), energy)


def search(
    base: VentricleParams,
    target: DesignTarget,
    axes: dict[str, list] | None = None,
    budget: int = 2000,
    seed: int = 0,
    scheduler=None,
    progress: Callable[[int, int], None] | None = None,
    chunk_size: int | None = None,
    dt: float = 0.05,
    keep: int = 10,
    bulk: bool = True,
) -> DesignResult:
    """Search the grid ``axes`` (default :func:`design_axes`) for designs that hit ``target``.

    Designs are solved chunk by chunk (in this process, or on the Dask cluster of
    ``scheduler``) and streamed: only the best ``keep``, the Pareto front and a thinned
    scatter are kept, so memory does not grow with the budget.

    Args:
        base: the parameters every design starts from.
        target: what the designs must achieve.
        axes: ``{name: values}``; None for the default grid at this budget (:func:`design_axes`).
        budget: designs to solve at most, in [1, :data:`MAX_BUDGET`].
        seed: seed of the random half of a budget below the grid.
        scheduler: None (in-process), a Dask scheduler address or a ``distributed.Client``.
        progress: called as ``progress(done, total)`` (designs) after every chunk.
        chunk_size: designs per chunk (a batched solve, a Dask task), in [1, ``MAX_CHUNK``];
            None: :data:`SUMMARY_CHUNK` or, with traces, :data:`TRACE_CHUNK`.
        dt: batched solver step (s).
        keep: rows to keep (and report).
        bulk: build the designs as arrays (:class:`BulkPlan`) where the axes allow; False
            builds each with ``with_overrides`` (the reference the bulk path is tested against).

    Raises:
        ValueError: for a budget or chunk size out of range, an empty grid or one with no
            feasible design.
    """
    check_search(budget, chunk_size)
    if not (isinstance(keep, int) and keep >= 1):
        raise ValueError(f"keep={keep!r} is out of range: must be a whole number ≥ 1")
    axes = design_axes(base.kind, budget) if axes is None else dict(axes)
    for name, values in axes.items():
        check_axis(name, values)
    grid = DesignGrid(base, axes)
    n_grid = grid.size
    if n_grid == 0:
        raise ValueError("the design grid is empty")
    if n_grid > MAX_GRID:
        raise ValueError(f"the design grid holds {n_grid:.3g} designs: out of range, at most {MAX_GRID:.3g}")
    traced = needs_traces(base.kind, target)
    size = chunk_size or (TRACE_CHUNK if traced else SUMMARY_CHUNK)
    plan = bulk_plan(grid) if bulk else None
    ctx = SearchContext(plan, EvalOptions(dt=dt, record=traced, target=target.loop), target)
    total = min(n_grid, budget)
    pool = keep if traced else max(2 * keep, keep + 20)  # without traces: re-ranked on the traces (_finish)
    stream = _Stream(pool, max(1, -(-total // PLOT_POINTS)), history=n_grid > budget)
    visited: set[int] = set()
    submitted = 0

    def tasks(flat: np.ndarray) -> Iterator[DesignChunk]:
        for part, seq in _chunks(flat, submitted, size):
            if plan is not None:
                yield DesignChunk(part, seq)
            else:
                yield from _client_chunks(grid, part, seq, stream)

    def run(flat: np.ndarray) -> None:
        nonlocal submitted
        for r in stream_chunks(evaluate_design_chunk, tasks(flat), scheduler, shared=ctx):
            stream.add(r)
            if progress is not None:
                progress(stream.n_evaluated + stream.n_infeasible, total)
        submitted += flat.size

    if n_grid <= budget:
        run(np.arange(n_grid, dtype=np.int64))
    else:
        rng = np.random.default_rng(seed)
        first = rng.choice(n_grid, size=max(1, budget // 2), replace=False).astype(np.int64)
        visited.update(first.tolist())
        run(first)
        shape = grid.shape
        while stream.n_evaluated < budget:
            limit = min(budget - stream.n_evaluated, max(1, budget // 10))
            fresh: dict[int, None] = {}
            for k in stream.ranked_history().tolist():
                for j in _neighbours(k, shape):
                    if j not in visited and j not in fresh:
                        fresh[j] = None
                if len(fresh) >= limit:
                    break
            if not fresh:
                break
            batch = np.array(list(fresh)[:limit], dtype=np.int64)
            visited.update(batch.tolist())
            run(batch)
    if stream.best is None:
        raise ValueError(f"none of the {n_grid} grid designs is feasible (see the parameter ranges)")
    return _finish(grid, stream, target, budget, traced, dt, keep)


def _finish(grid: DesignGrid, stream: _Stream, target: DesignTarget, budget: int, traced: bool,
            dt: float, keep: int) -> DesignResult:
    """The rows of the kept designs, with their parameters.

    Without traces the kept designs (a pool of more than ``keep``, ranked by the batched
    solver's own SV and P_max) are solved once more with their traces, in one batch: their
    metrics become those of :func:`~softventricle.models.physics.metrics.compute_metrics`,
    as a traced search reports them (ESP and stroke work included), their loop errors are
    recomputed from them, and the best ``keep`` of the pool are reported in that order.
    """
    best, front = stream.best, stream.front
    params = [grid.params(int(k)) for k in best["flat"]]
    if not traced:
        groups: dict[tuple, list[int]] = {}
        for i, p in enumerate(params):
            groups.setdefault(batch_key(p), []).append(i)
        for idx in groups.values():
            r = solve_batched(stack_coefficients([params[i] for i in idx]), dt=dt, record=True)
            for i, tr in zip(idx, r.traces, strict=True):
                m = compute_metrics(tr)
                for k in SUMMARY:
                    best[k][i] = m[k]
        best["loop_error"] = loop_errors(best, target)
        order = np.lexsort((best["seq"], best["loop_error"]))[:keep]
        best = _take(best, order)
        params = [params[i] for i in order]
    on_front = set(front["seq"].tolist())
    rows = []
    for i in range(best["flat"].size):
        row = {
            "rank": i + 1,
            "design": {n: params[i].get(n) for n in grid.names},
            "metrics": {k: float(best[k][i]) for k in SUMMARY},
            "loop_error": float(best["loop_error"][i]),
            "energy_per_cycle_J": float(best["energy_per_cycle_J"][i]),
            "pareto": int(best["seq"][i]) in on_front,
        }
        if target.loop is not None:
            row["shape_error"] = float(best["shape_error"][i])
        rows.append(row)
    order = np.argsort(front["energy_per_cycle_J"], kind="stable")
    sc = stream.scatter
    return DesignResult(rows, grid.axes, target, grid.size, stream.n_infeasible, stream.n_evaluated, budget, params,
                        scatter=(sc["loop_error"], sc["energy_per_cycle_J"]),
                        front=(front["loop_error"][order], front["energy_per_cycle_J"][order]), traced=traced)


def _neighbours(flat: int, shape: tuple[int, ...]) -> list[int]:
    """Grid points one step away from ``flat`` along each axis."""
    idx = np.array(np.unravel_index(flat, shape))
    out = []
    for ax in range(len(shape)):
        for step in (-1, 1):
            j = idx.copy()
            j[ax] += step
            if 0 <= j[ax] < shape[ax]:
                out.append(int(np.ravel_multi_index(tuple(j), shape)))
    return out
