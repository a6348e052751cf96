"""P–V loop metrics of one periodic cycle (design.md §5).

All metrics come from a :class:`~softventricle.models.physics.solvers.CycleTrace`: pressures in mmHg, volumes
in mL, times in s, stroke work in mmHg·mL (``stroke_work_J`` in J).
"""

from __future__ import annotations

import numpy as np

from softventricle.models.physics.units import J_PER_MMHG_ML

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


def _closure(trace, phase: np.ndarray, name: str, threshold: float) -> tuple[int, int, float] | None:
    """Where the valve of phase ``name`` closes for the last time in the cycle: (a, b, fraction).

    The closure lies between the last sample of the phase's last run (the valve open) and the
    next sample (shut). With the valve's threshold pressure known, the fraction of that step at
    which the pressure crosses it is found linearly (a sampled trace rarely holds the closure
    itself; the reference solver's does, and there the fraction is 1). None if the phase is
    absent.
    """
    rows = np.flatnonzero(phase == name)
    if rows.size == 0:
        return None
    n = phase.size
    # the last run of the phase, read round the periodic cycle
    ends = rows[phase[(rows + 1) % n] != name]
    a = int(ends[-1]) if ends.size else int(rows[-1])
    b = (a + 1) % n
    Pa, Pb = float(trace.P[a]), float(trace.P[b])
    s = 1.0
    if np.isfinite(threshold) and Pa != Pb:
        s = min(1.0, max(0.0, (Pa - threshold) / (Pa - Pb)))
    return a, b, s


def _at(values: np.ndarray, where: tuple[int, int, float]) -> float:
    """``values`` at the fraction of the step from sample a to sample b."""
    a, b, s = where
    return float(values[a] + s * (values[b] - values[a]))


def compute_metrics(trace) -> dict[str, float]:
    """Metrics of one cycle, read where the valves say the phases change.

    End-diastole is the inlet's closure (the end of filling): EDV. End-systole is the outlet's
    closure (the end of ejection): ESV and ESP. SV = EDV − ESV, the volume ejected (no fluid
    enters between the two closures, :func:`~softventricle.models.physics.awk3.label_phases`); a cycle
    that ejects nothing has SV = 0. EDP is the pressure at the start of the cycle, the end of
    the protocol's diastole (the inlet may still be open then: a negative EDP is a chamber
    still under suction). Stroke work is the loop area −∮P dV, positive for a pumping
    (counter-clockwise in P–V) loop. The closure error is |V(t_cycle) − V(0)|.
    """
    t, P, V, phase = trace.t, trace.P, trace.V, np.asarray(trace.phase)
    P_th, P_ref = (float(getattr(trace, k, np.nan)) for k in ("P_th", "P_ref"))
    ed = _closure(trace, phase, "filling", P_ref)
    es = _closure(trace, phase, "ejection", P_th)
    EDV = _at(V, ed) if ed is not None else float(V[0])
    if es is None:
        sys_idx = np.flatnonzero(t < trace.t_sys)
        i_es = int(sys_idx[-1]) if sys_idx.size else 0
        ESV, ESP = EDV, float(P[i_es])
    else:
        ESV, ESP = _at(V, es), _at(P, es)
    SV = EDV - ESV
    work = -float(np.trapezoid(P, V))
    out = {
        "EDV": EDV,
        "ESV": ESV,
        "SV": SV,
        "EF": SV / EDV if EDV > 0 else float("nan"),
        "EDP": float(P[0]),
        "ESP": ESP,
        "P_max": float(P.max()),
        "stroke_work": work,
        "stroke_work_J": work * J_PER_MMHG_ML,
        "dPdt_max": float(np.max(trace.dPdt)),
        "dPdt_min": float(np.min(trace.dPdt)),
        **_durations(t, phase),
        "closure_error": float(abs(V[-1] - V[0])),
    }
    return out
