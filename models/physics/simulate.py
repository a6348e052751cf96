"""The public entry point: parameters in, one periodic cycle and its metrics out.

>>> from softventricle.models.physics.simulate import simulate
>>> from softventricle.models.physics.parameters import get_preset
>>> result = simulate(get_preset("tcpa"))
>>> round(result.metrics["closure_error"], 6)
0.0
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from softventricle.models.physics.awk3 import actuator_stroke, coefficients, stack_coefficients
from softventricle.models.physics.metrics import METRIC_UNITS, compute_metrics
from softventricle.models.physics.parameters import VentricleParams
from softventricle.models.physics.solvers import CycleTrace, solve_batched, solve_reference


@dataclass
class CycleResult:
    """One simulated periodic cycle (plain data)."""

    params: VentricleParams
    trace: CycleTrace
    metrics: dict[str, float]
    solver: str

    def to_json(self, with_trace: bool = False) -> dict[str, Any]:
        """The ``--json`` contract: ``{"preset", "params", "metrics"[, "trace"]}``."""
        stroke, strain = actuator_stroke(self.params)
        params = {k: {"value": v["value"], "unit": v["unit"]} for k, v in self.params.describe().items()}
        params["stroke"] = {"value": stroke, "unit": "m", "derived": True}
        params["stroke_strain"] = {"value": strain, "unit": "1", "derived": True}
        out: dict[str, Any] = {
            "preset": self.params.preset,
            "params": params,
            "metrics": self.metrics,
            "metric_units": METRIC_UNITS,
            "solver": self.solver,
        }
        if with_trace:
            tr = self.trace
            out["trace"] = {
                "t": tr.t.tolist(),
                "P": tr.P.tolist(),
                "V": tr.V.tolist(),
                "Q_in": tr.Q_in.tolist(),
                "Q_out": tr.Q_out.tolist(),
                "P_act": tr.P_act.tolist(),
                "P_recoil": tr.P_recoil.tolist(),
                "phase": [str(p) for p in tr.phase],
                "units": {"t": "s", "P": "mmHg", "V": "mL", "Q_in": "mL/s", "Q_out": "mL/s", "P_act": "mmHg",
                          "P_recoil": "mmHg"},
            }
        return out


SOLVERS = ("reference", "batched")


def simulate(params: VentricleParams, solver: str = "reference", samples: int = 3001) -> CycleResult:
    """Simulate the periodic cycle of one parameter set.

    Args:
        params: the ventricle.
        solver: ``"reference"`` (event-aware solve_ivp) or ``"batched"`` (fixed-step RK4).
        samples: trace samples per cycle for the reference solver.

    Raises:
        ValueError: for an unknown solver.
    """
    if solver == "reference":
        trace = solve_reference(coefficients(params), samples=samples)
    elif solver == "batched":
        trace = solve_batched(stack_coefficients([params]), record=True).traces[0]
    else:
        raise ValueError(f"solver={solver!r} is unknown; valid: {', '.join(SOLVERS)}")
    return CycleResult(params, trace, compute_metrics(trace), solver)


def simulate_batch(batch: list[VentricleParams], backend: str = "numba") -> list[CycleResult]:
    """The periodic cycles of many parameter sets in one batched solve, each with its trace and metrics.

    What :func:`simulate` with ``solver="batched"`` gives each set, from one
    :func:`~softventricle.models.physics.solvers.solve_batched` call for all of them (a batch
    shares its timing, drive and kind; see ``stack_coefficients``).
    """
    traces = solve_batched(stack_coefficients(batch), record=True, backend=backend).traces
    return [CycleResult(p, tr, compute_metrics(tr), "batched") for p, tr in zip(batch, traces, strict=True)]


def simulate_many(batch: list[VentricleParams], dt: float = 0.05) -> dict[str, np.ndarray]:
    """SV, P_max, EDV, ESV and EDP of many parameter sets at once (batched solver)."""
    r = solve_batched(stack_coefficients(batch), dt=dt)
    return {"SV": r.SV, "P_max": r.P_max, "EDV": r.EDV, "ESV": r.ESV, "EDP": r.EDP}
