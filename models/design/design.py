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

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from scipy.integrate import quad

from softventricle.models.datafiles import increasing, read_csv_table
from softventricle.models.design.scaleout import SUMMARY, EvalOptions, TargetLoop, evaluate_sets
from softventricle.models.physics import actuation
from softventricle.models.physics.parameters import PARAMETERS, VentricleParams, parse_values, with_overrides
from softventricle.models.physics.tcpa_types import TCPA_TYPES, load_user_types

MAX_AXIS_VALUES = 10_000
"""Most values one ``--axis`` may hold (a LO:HI:STEP typo must not allocate billions)."""


def _steps(lo: float, hi: float, step: float) -> list[float]:
    n = int(round((hi - lo) / step))
    return [round(lo + k * step, 12) for k in range(n + 1)]


def default_axes(kind: str) -> dict[str, list]:
    """The default search grid for ``"tcpa"`` or ``"sea"``.

    TCPA: the Joule-heated Table 1 types and every saved type (heat-gun monocoils have no
    current to choose), φ_M 1–12, I 0.35–0.50 A in 25 mA steps, F_ext 0–10 N in 2.5 N steps.
    SEA: k_s 1000–5000 N/m in 500 N/m steps, φ_M 0–4, x_ED 10–20 mm in 2.5 mm steps, duty
    0.6–1.0 in 0.1 steps.
    """
    if kind == "tcpa":
        types = [n for n, t in TCPA_TYPES.items() if t.wire_mm is not None] + list(load_user_types())
        return {"tcpa_type": types, "phi_M": list(range(1, 13)), "I": _steps(0.35, 0.50, 0.025),
                "F_ext": _steps(0.0, 10.0, 2.5)}
    if kind == "sea":
        return {"k_s": _steps(1000.0, 5000.0, 500.0), "phi_M": list(range(0, 5)),
                "x_ED": _steps(0.010, 0.020, 0.0025), "duty": _steps(0.6, 1.0, 0.1)}
    raise ValueError(f"kind={kind!r} is unknown; valid: tcpa, sea")


def parse_axis(text: str) -> tuple[str, list]:
    """``NAME=v1,v2,...`` or ``NAME=LO:HI:STEP`` as (name, values).

    Raises:
        ValueError: for a malformed axis.
    """
    name, sep, spec = text.partition("=")
    name, spec = name.strip(), spec.strip()
    if not sep or not name or not spec:
        raise ValueError(f"--axis {text!r} is malformed: expected NAME=v1,v2 or NAME=LO:HI:STEP")
    if name not in PARAMETERS:
        raise ValueError(f"--axis {name!r} is not a parameter name; valid: {', '.join(PARAMETERS)}")
    kind = PARAMETERS[name].kind_of_value
    if kind is str:
        values = parse_values(spec, f"--axis {name}")
    elif ":" in spec:
        try:
            lo, hi, step = (float(v) for v in spec.split(":"))
        except ValueError:
            raise ValueError(f"--axis {text!r} is malformed: LO:HI:STEP must be three numbers") from None
        if not (all(math.isfinite(v) for v in (lo, hi, step)) and step > 0 and hi >= lo):
            raise ValueError(f"--axis {text!r} is out of range: need finite numbers, STEP > 0 and HI ≥ LO")
        if (hi - lo) / step > MAX_AXIS_VALUES:
            raise ValueError(f"--axis {text!r} is out of range: {(hi - lo) / step + 1:.3g} values, at most "
                             f"{MAX_AXIS_VALUES} per axis")
        values = _steps(lo, hi, step)
    else:
        items = parse_values(spec, f"--axis {name}")
        try:
            values = [float(v) for v in items]
        except ValueError:
            raise ValueError(f"--axis {text!r} is malformed: values must be numbers") from None
    if kind is int:
        if not all(float(v).is_integer() for v in values):
            raise ValueError(f"--axis {text!r} is malformed: {name} takes whole numbers")
        values = [int(v) for v in values]
    return name, values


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
        for name, v in (("target-sv", self.SV), ("target-pmax", self.P_max)):
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"--{name}={v} is out of range: must be > 0")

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
        raise ValueError("design needs --target-sv and --target-pmax, or --target-loop FILE.csv")
    return DesignTarget(float(sv), float(p_max), loop)


def loop_errors(values: dict[str, np.ndarray], target: DesignTarget) -> np.ndarray:
    """√(mean squared terms) of the relative SV and P_max errors and the shape error (if any)."""
    terms = [(values["SV"] - target.SV) / target.SV, (values["P_max"] - target.P_max) / target.P_max]
    if target.loop is not None:
        terms.append(values["shape_error"])
    return np.sqrt(np.mean(np.square(terms), axis=0))


# --------------------------------------------------------------------------- energy


def motor_work_J(params: VentricleParams, travel_m: float) -> float:
    """Work (J) of the SEA motor on the series spring advancing from 0 to ``travel_m``.

    F_motor(x) = k_s·(x − x_c(x)) with x_c of Eqs. 16–18; the motor holds still for the rest
    of systole and the spring's energy is not recovered in the release.
    """
    a, k_par = params.actuator, params.k_par

    def force(x: float) -> float:
        x_c = actuation.sea_compression_from_position(x, a.F_ext, a.k_s, k_par)
        return float(actuation.sea_motor_force(x, x_c, a.k_s))

    kink = a.F_ext / a.k_s
    points = [kink] if 0 < kink < travel_m else None
    return float(quad(force, 0.0, travel_m, points=points)[0]) if travel_m > 0 else 0.0


def energy_per_cycle_J(params: VentricleParams, travel_m: float = 0.0) -> float:
    """Energy per cycle (J): TCPA Joule heat φ_M·I²·R_heater·t_sys, SEA motor work (see module)."""
    if params.kind == "tcpa":
        a = params.actuator
        return a.phi_M * a.I**2 * a.R_heater * params.protocol.t_sys
    return motor_work_J(params, travel_m)


def pareto_front(error: np.ndarray, energy: np.ndarray) -> np.ndarray:
    """Boolean mask of the designs no other design beats in both loop error and energy."""
    order = np.lexsort((error, energy))
    mask = np.zeros(error.size, dtype=bool)
    best = np.inf
    for i in order:
        if error[i] < best:
            mask[i] = True
            best = error[i]
    return mask


# --------------------------------------------------------------------------- search


@dataclass
class DesignResult:
    """A finished search.

    Attributes:
        rows: every evaluated design, best (lowest loop error) first; each a dict with
            ``design``, ``metrics``, ``loop_error``, ``energy_per_cycle_J``, ``pareto``.
        axes: the grid searched.
        target: the target.
        n_grid: grid size; n_infeasible: grid points the parameters reject (e.g. F_ext ≥
            φ_M·γ_I·F_M0); n_evaluated: designs solved.
        budget: the budget.
        params: the :class:`VentricleParams` of each row, same order.
    """

    rows: list[dict[str, Any]]
    axes: dict[str, list]
    target: DesignTarget
    n_grid: int
    n_infeasible: int
    n_evaluated: int
    budget: int
    params: list[VentricleParams] = field(default_factory=list)


def _design_params(base: VentricleParams, names: Sequence[str], combo: Sequence) -> VentricleParams | None:
    try:
        return with_overrides(base, dict(zip(names, combo, strict=True)))
    except ValueError:
        return None


def search(
    base: VentricleParams,
    target: DesignTarget,
    axes: dict[str, list] | None = None,
    budget: int = 2000,
    seed: int = 0,
    scheduler=None,
    progress: bool = False,
    chunk_size: int = 250,
    dt: float = 0.05,
) -> DesignResult:
    """Search the grid ``axes`` (default :func:`default_axes`) for designs that hit ``target``.

    Raises:
        ValueError: for a budget below 1, an empty grid or one with no feasible design.
    """
    if budget < 1:
        raise ValueError(f"budget={budget} is out of range: must be ≥ 1")
    axes = dict(default_axes(base.kind) if axes is None else axes)
    names = list(axes)
    shape = tuple(len(v) for v in axes.values())
    n_grid = int(np.prod(shape)) if shape else 0
    if n_grid == 0:
        raise ValueError("the design grid is empty")
    opts = EvalOptions(dt=dt, record=True, target=target.loop)
    visited: set[int] = set()
    evaluated: list[tuple[int, VentricleParams]] = []
    results: list[dict[str, np.ndarray]] = []
    infeasible = 0

    def run(flat_indices) -> None:
        nonlocal infeasible
        batch = []
        for k in flat_indices:
            visited.add(k)
            combo = [axes[n][i] for n, i in zip(names, np.unravel_index(k, shape), strict=True)]
            p = _design_params(base, names, combo)
            if p is None:
                infeasible += 1
            else:
                batch.append((k, p))
        if batch:
            results.append(evaluate_sets([p for _, p in batch], opts, scheduler, chunk_size, progress,
                                         desc="design"))
            evaluated.extend(batch)

    if n_grid <= budget:
        run(range(n_grid))
    else:
        rng = np.random.default_rng(seed)
        run(rng.choice(n_grid, size=max(1, budget // 2), replace=False).tolist())
        while len(evaluated) < budget:
            err = loop_errors(_merge(results), target)
            limit = min(budget - len(evaluated), max(1, budget // 10))
            fresh: list[int] = []
            for i in np.argsort(err, kind="stable"):
                for k in _neighbours(evaluated[i][0], shape):
                    if k not in visited and k not in fresh:
                        fresh.append(k)
                if len(fresh) >= limit:
                    break
            if not fresh:
                break
            run(fresh[:limit])
    if not evaluated:
        raise ValueError(f"none of the {n_grid} grid designs is feasible (see the parameter ranges)")
    values = _merge(results)
    err = loop_errors(values, target)
    params = [p for _, p in evaluated]
    energy = np.array([energy_per_cycle_J(p, float(values["z_max"][i])) for i, p in enumerate(params)])
    pareto = pareto_front(err, energy)
    order = np.argsort(err, kind="stable")
    rows = []
    for rank, i in enumerate(order, start=1):
        row = {
            "rank": rank,
            "design": {n: params[i].get(n) for n in names},
            "metrics": {k: float(values[k][i]) for k in SUMMARY},
            "loop_error": float(err[i]),
            "energy_per_cycle_J": float(energy[i]),
            "pareto": bool(pareto[i]),
        }
        if target.loop is not None:
            row["shape_error"] = float(values["shape_error"][i])
        rows.append(row)
    return DesignResult(rows, axes, target, n_grid, infeasible, len(evaluated), budget, [params[i] for i in order])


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


def _merge(results: list[dict[str, np.ndarray]]) -> dict[str, np.ndarray]:
    return {k: np.concatenate([r[k] for r in results]) for k in results[0]}

