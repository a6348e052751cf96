"""P–V loop metrics of one periodic cycle (design.md §5).

All metrics come from a :class:`~softventricle.models.solvers.CycleTrace`: pressures in mmHg, volumes
in mL, times in s, stroke work in mmHg·mL (``stroke_work_J`` in J).
"""

from __future__ import annotations

import numpy as np

from softventricle.models.units import J_PER_MMHG_ML

METRIC_UNITS: dict[str, str] = {
    "EDV": "mL",
    "ESV": "mL",
    "SV": "mL",
    "EF": "1",
    "EDP": "mmHg",
    "ESP": "mmHg",
    "P_max": "mmHg",
    "stroke_work": "mmHg·mL",
    "stroke_work_J": "J",
    "dPdt_max": "mmHg/s",
    "dPdt_min": "mmHg/s",
    "t_IVC": "s",
    "t_ejection": "s",
    "t_IVR": "s",
    "t_filling": "s",
    "closure_error": "mL",
}
"""Every metric name with its unit; the names are a stable contract (``--json``)."""


def _durations(t: np.ndarray, phase: np.ndarray) -> dict[str, float]:
    # each sample owns the interval to the next one
    dt = np.diff(t)
    lab = phase[:-1]
    return {f"t_{name}": float(dt[lab == name].sum()) for name in ("IVC", "ejection", "IVR", "filling")}


def compute_metrics(trace) -> dict[str, float]:
    """Metrics of one cycle.

    End-diastole is the start of the cycle (t = 0, onset of IVC): EDV, EDP. End-systole is
    the closure of the outlet valve, the end of ejection: ESV is the smallest volume and ESP
    the pressure there (the end of systole where nothing was ejected). Stroke work is the
    loop area −∮P dV, positive for a pumping (counter-clockwise in P–V) loop. The closure
    error is |V(t_cycle) − V(0)|.
    """
    t, P, V, phase = trace.t, trace.P, trace.V, np.asarray(trace.phase)
    EDV, EDP = float(V[0]), float(P[0])
    ej = np.flatnonzero(phase == "ejection")
    if ej.size:
        i_es = ej[-1]
    else:
        sys_idx = np.flatnonzero(t < trace.t_sys)
        i_es = int(sys_idx[-1]) if sys_idx.size else 0
    ESV = float(V.min())
    SV = EDV - ESV
    work = -float(np.trapezoid(P, V))
    out = {
        "EDV": EDV,
        "ESV": ESV,
        "SV": SV,
        "EF": SV / EDV if EDV > 0 else float("nan"),
        "EDP": EDP,
        "ESP": float(P[i_es]),
        "P_max": float(P.max()),
        "stroke_work": work,
        "stroke_work_J": work * J_PER_MMHG_ML,
        "dPdt_max": float(np.max(trace.dPdt)),
        "dPdt_min": float(np.min(trace.dPdt)),
        **_durations(t, phase),
        "closure_error": float(abs(V[-1] - V[0])),
    }
    return out
