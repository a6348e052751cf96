"""The AWK3 model: closure, phases, analytic limits, Frank–Starling trends, solver agreement."""

import numpy as np
import pytest
from conftest import cyclic_order

from softventricle.models.physics import actuation, awk3
from softventricle.models.physics.awk3 import PHASES, coefficients, stack_coefficients
from softventricle.models.physics.metrics import compute_metrics
from softventricle.models.physics.parameters import get_preset, with_overrides
from softventricle.models.physics.simulate import simulate
from softventricle.models.physics.solvers import solve_batched, solve_reference


def run(preset, **overrides):
    return simulate(with_overrides(get_preset(preset), overrides))


@pytest.fixture(scope="module")
def sea():
    return run("sea")


@pytest.fixture(scope="module")
def tcpa():
    return run("tcpa")


@pytest.mark.parametrize("preset", ["sea", "tcpa"])
def test_default_presets_have_all_four_phases_and_close(preset, sea, tcpa):
    r = sea if preset == "sea" else tcpa
    m = r.metrics
    for phase in ("IVC", "ejection", "IVR", "filling"):
        assert m[f"t_{phase}"] > 0.2, phase
    assert m["t_IVC"] + m["t_ejection"] + m["t_IVR"] + m["t_filling"] == pytest.approx(30.0)
    assert m["closure_error"] < 1e-6
    assert r.trace.periodic_error < 1e-6
    assert m["SV"] > 1.0 and m["P_max"] > r.params.hydraulics.P_th
    # phases in cycle order, each once, read round the periodic cycle (the protocol's t = 0 may
    # fall in filling: the inlet closes, and IVC begins, once the pressure has risen to P_ref)
    assert cyclic_order(r.trace.phase) == list(PHASES)


# slow rows: the SEA's batched cycles (3,000 RK4 steps a cycle)
@pytest.mark.parametrize(("preset", "overrides", "solver"), [
    ("tcpa", {}, "reference"), ("tcpa", {}, "batched"), ("tcpa", {"F_ext": 25.0}, "reference"),
    ("sea", {}, "reference"), pytest.param("sea", {}, "batched", marks=pytest.mark.slow),
    ("sea", {"systole_fraction": 0.3}, "reference"), ("sea", {"F_ext": 10.0}, "reference")])
def test_phases_and_metrics_follow_the_valves(preset, overrides, solver, phases_follow_the_valves):
    """IVC and IVR only with both valves shut, ejection only while the outlet conducts, filling
    only while the inlet does; EDV at the inlet's closure and ESV, ESP at the outlet's, so SV is
    the volume ejected and ESP is the threshold the outlet closes at."""
    phases_follow_the_valves(simulate(with_overrides(get_preset(preset), overrides), solver=solver))


# slow rows: the SEA's extreme preloads, afterloads and loads (its default loop closes in the fast suite too)
@pytest.mark.parametrize(("preset", "param", "values"), [
    pytest.param("sea", "x_ED", (0.0, 0.01, 0.02, 0.025), marks=pytest.mark.slow),
    pytest.param("sea", "R2_scale", (0.25, 8.0), marks=pytest.mark.slow),
    pytest.param("sea", "F_ext", (0.0, 30.0), marks=pytest.mark.slow),
    ("tcpa", "phi_M", (2, 12)),
    ("tcpa", "I", (0.3, 0.6)),
    ("tcpa", "drive", ("thermal",)),
])
def test_every_loop_closes(preset, param, values):
    for v in values:
        r = run(preset, **{param: v})
        assert r.metrics["closure_error"] < 1e-6, (param, v)
        assert r.trace.periodic_error < 1e-6


def test_ejection_is_bounded_by_the_plate(sea, tcpa):
    # the fluid that leaves can never exceed the volume the actuator sweeps, and the chamber
    # refills to its rest volume, stretched at most by the reservoir head (P_ref/E)
    for r in (sea, tcpa):
        c = coefficients(r.params)
        swept = c.ml_per_m * (c.x_stop * c.k_s / (c.k_s + c.k_par) if c.kind == "sea" else c.dx)
        assert r.metrics["SV"] < swept
        assert np.all(r.trace.V <= c.V_rest + c.P_ref * c.ml_per_m / c.K + 1e-6)


@pytest.mark.parametrize("preset", ["sea", "tcpa"])
def test_valves_are_passive(preset, sea, tcpa):
    """Inflow only below P_ref, outflow only above P_th, and the inlet never shut below P_ref."""
    tr = (sea if preset == "sea" else tcpa).trace
    h = (sea if preset == "sea" else tcpa).params.hydraulics
    assert np.all(tr.P[tr.Q_in > 0] <= h.P_ref + 0.1)
    assert np.all(tr.P[tr.Q_out > 0] >= h.P_th - 0.1)
    diastole = tr.t >= tr.t_sys
    assert not np.any(diastole & (tr.Q_in <= 0) & (tr.P < h.P_ref - 0.1))
    # and the flows are what the volume does: V(t) − V(0) = −∫(Q_out − Q_in) dt
    t, i = np.unique(tr.t, return_index=True)
    ejected = np.concatenate([[0.0], np.cumsum(0.5 * (tr.Q[i][1:] + tr.Q[i][:-1]) * np.diff(t))])
    assert np.max(np.abs(tr.V[i] - tr.V[0] + ejected)) < 0.01 * (tr.V.max() - tr.V.min())


@pytest.mark.parametrize("F_ext", [0.0, 5.0, 10.0])
def test_sea_release_falls_at_S_and_never_raises_the_pressure(F_ext, sea):
    """Eq. E7: from P_sys,ES the actuation pressure falls at S while both valves are shut,
    reaching zero at P_sys,ES/S unless the plate comes to rest first; with both valves shut in
    diastole the pressure never rises (the release's drive only ever falls)."""
    r = sea if F_ext == 0.0 else run("sea", F_ext=F_ext)
    tr, a = r.trace, r.params.actuator
    t, i = np.unique(tr.t, return_index=True)
    P, P_act, phase = tr.P[i], tr.P_act[i], tr.phase[i]
    _, _, t_rest = awk3.sea_release(*(np.interp(tr.t_sys, t, y[i]) for y in (tr.P, tr.V, tr.z)),
                                    coefficients(r.params))
    first = np.flatnonzero(t >= tr.t_sys)[0]
    assert P_act[first] == pytest.approx(np.interp(tr.t_sys, t, P), rel=1e-6)  # E7 starts from P_sys,ES
    falling = (phase == "IVR") & (P_act > 0.0) & (t < tr.t_sys + t_rest)
    steps = falling[:-1] & falling[1:]
    assert steps.sum() > 10
    slope = np.diff(P_act)[steps] / np.diff(t)[steps]
    assert np.all(np.abs(slope + a.S_release) <= 0.05 * a.S_release)
    assert np.all(tr.P_act >= 0.0) and np.all(tr.P_recoil <= 0.0)
    # both valves shut in diastole: P never climbs above where it was in the same stretch
    shut = (t >= tr.t_sys) & (tr.Q_in[i] <= awk3.NO_FLOW_ML_S) & (tr.Q_out[i] <= awk3.NO_FLOW_ML_S)
    rise, lowest = 0.0, None
    for k in range(t.size):
        lowest = None if not shut[k] else P[k] if lowest is None else min(lowest, P[k])
        if lowest is not None:
            rise = max(rise, P[k] - lowest)
    assert rise <= 0.1


def test_isovolumic_rc_relaxation_matches_the_exponential():
    """With the valve never opening, Eq. 7 during the SEA hold is P_act − (P_act − P0)·e^(−t/R1C1)."""
    r = run("sea", P_th=1000.0, P_ref=5.0)
    tr, h = r.trace, r.params.hydraulics
    a = r.params.actuator
    hold = (tr.t > a.t_advance + 0.01) & (tr.t < r.params.protocol.t_sys)
    t0 = tr.t[hold][0]
    P_act = tr.P_act[hold][0]
    assert np.ptp(tr.P_act[hold]) < 1e-9  # motor at the end stop, volume constant
    expected = P_act - (P_act - tr.P[hold][0]) * np.exp(-(tr.t[hold] - t0) / (h.R1 * h.C1))
    assert np.max(np.abs(tr.P[hold] - expected)) < 1e-6
    assert r.metrics["SV"] == pytest.approx(0.0, abs=1e-9)


def test_quasi_static_ejection_stops_where_the_wall_falls_to_the_threshold():
    """A very slow outlet on a long systole: ejection ends where P_act = P_th.

    With R2/E ≫ R1·C1 the chamber pressure follows the wall, P ≈ P_act = (k_c/A_c)(x_c − x_p),
    and the outflow stops at P = P_th, so ESV = V_rest − A_c·(x_c − P_th·A_c/k_c).
    """
    r = run("sea", R2=400.0, systole_fraction=0.9, t_cycle=300.0)
    c = coefficients(r.params)
    x_c = actuation.sea_compression_from_position(c.x_stop, c.F_ext, c.k_s, c.k_par)
    esv_static = c.V_rest - c.ml_per_m * (x_c - c.P_th / c.K)
    assert r.metrics["ESV"] == pytest.approx(esv_static, abs=0.01 * r.metrics["SV"])


def test_end_systolic_actuation_pressure_is_eq19_during_ivc(sea):
    c = coefficients(sea.params)
    i = np.flatnonzero(sea.trace.phase == "IVC")[-1]
    x_c = actuation.sea_compression_from_position(sea.trace.z[i], c.F_ext, c.k_s, c.k_par)
    assert sea.trace.P_act[i] == pytest.approx(c.K * x_c + (sea.trace.V[i] - c.V_rest) * c.K / c.ml_per_m)


# ------------------------------------------------------------------ Frank–Starling (Figs. 4, 6, S5c, S6b)


def sweep(preset, param, values, **base):
    return [run(preset, **{**base, param: v}).metrics for v in values]


def _series(m, key):
    return np.array([x[key] for x in m])


def test_sea_preload_fig4b():
    """x_ED up (less filled): SV and P_max fall, the loops converge at end-systole, EDP stays."""
    m = sweep("sea", "x_ED", (0.015, 0.0175, 0.020))
    assert np.all(np.diff(_series(m, "SV")) < 0) and np.all(np.diff(_series(m, "P_max")) < 0)
    assert np.ptp(_series(m, "ESV")) <= 0.25 * np.ptp(_series(m, "EDV"))
    assert np.ptp(_series(m, "EDP")) <= 0.5


def test_sea_afterload_fig4c():
    """R2 up: the peak pressure rises and SV falls, by at least 15 % from × 1 to × 4."""
    m = sweep("sea", "R2_scale", (0.5, 1.0, 2.0, 4.0))
    sv = _series(m, "SV")
    assert np.all(np.diff(_series(m, "P_max")) > 0)
    assert np.all(np.diff(sv) < 0)
    assert sv[3] <= 0.85 * sv[1]


# slow: Figs. 4d-e's inotropy trends, three SEA sweeps (Fig. 4b's preload and 4c's afterload run fast)
@pytest.mark.parametrize(("param", "values"), [pytest.param("phi_M", (0, 2, 4), marks=pytest.mark.slow),
                                               pytest.param("F_ext", (0.0, 5.0, 10.0), marks=pytest.mark.slow),
                                               pytest.param("duty", (0.8, 0.7, 0.6), marks=pytest.mark.slow)])
def test_sea_inotropy_fig4d_4e(param, values):
    m = sweep("sea", param, values)
    assert np.all(np.diff(_series(m, "P_max")) < 0), param
    assert np.all(np.diff(_series(m, "SV")) < 0), param


@pytest.mark.slow  # Fig. S5c's duty trend (Fig. 4d's trend, the same monotonic check, runs fast)
def test_sea_duty_fig_s5c():
    """PWM 255 → 232: SV falls and the peak pressure does not rise (Eq. 19 remark)."""
    full, reduced = sweep("sea", "PWM", (255, 232))
    assert reduced["SV"] < full["SV"]
    assert reduced["P_max"] <= full["P_max"]


@pytest.mark.slow  # three SEA duties reaching the end stop
def test_sea_peak_actuation_pressure_independent_of_duty_at_the_end_stop():
    """Eq. 19 remark: once arrested, the compression is set by geometry, not by the duty."""
    r = [run("sea", x_ED=0.02, duty=d) for d in (1.0, 0.9)]
    for x in r:
        c = coefficients(x.params)
        assert x.trace.z.max() == pytest.approx(c.x_stop, rel=1e-12)  # both reach the stop
    c = coefficients(r[0].params)
    peak = [actuation.sea_compression_from_position(x.trace.z.max(), c.F_ext, c.k_s, c.k_par) for x in r]
    assert peak[0] == peak[1]


def test_tcpa_afterload_fig6d():
    m = sweep("tcpa", "R2_scale", (0.5, 1.0, 2.0, 4.0))
    assert np.all(np.diff(_series(m, "P_max")) > 0)
    assert np.all(np.diff(_series(m, "SV")) < 0)


@pytest.mark.parametrize("drive", ["template", "thermal"])
def test_tcpa_lower_current_fig_s6b(drive):
    m = sweep("tcpa", "I", (0.45, 0.425, 0.40), drive=drive)
    assert np.all(np.diff(_series(m, "P_max")) < 0)
    assert np.all(np.diff(_series(m, "SV")) < 0)


def test_tcpa_module_count_stroke_work_is_non_monotonic_under_a_large_load_fig6e():
    """Fig. 6e: too few modules under-use the load, too many add passive resistance.

    With the linear isometric model this appears once F_ext exceeds the load threshold of
    Eq. 23 (docs/model.md); at 25 N the stroke work peaks at an intermediate φ_M.
    """
    phis = (3, 9, 19)
    work = _series(sweep("tcpa", "phi_M", phis, F_ext=25.0), "stroke_work")
    assert work[1] > work[0] and work[1] > work[2]


@pytest.mark.parametrize("I", [0.45, 0.425, 0.40])
def test_thermal_drive_is_the_eq_f9_template_at_every_current(I):
    """The thermal state, normalised between the protocol's periodic states at the supply
    current, reproduces Eq. F8 × F9 exactly: the same SV and peak actuation pressure (the
    issue's bar is 1 %; the drive is the template's to the integrator's tolerance)."""
    template, thermal = (run("tcpa", I=I, drive=d) for d in ("template", "thermal"))
    for k in ("SV", "P_max", "EDV", "ESV", "stroke_work"):
        assert thermal.metrics[k] == pytest.approx(template.metrics[k], rel=1e-6), k
    assert thermal.trace.P_act.max() == pytest.approx(template.trace.P_act.max(), rel=1e-6)
    # phase durations are resolved to the trace's sampling (10 ms)
    assert thermal.metrics["t_ejection"] == pytest.approx(template.metrics["t_ejection"], abs=0.02)


# ------------------------------------------------------------------ solvers agree


# slow row: the SEA (3,000 RK4 steps a cycle, its end stop inside a step); TCPA runs fast
@pytest.mark.parametrize("preset", [pytest.param("sea", marks=pytest.mark.slow), "tcpa"])
def test_batched_solver_agrees_with_the_reference(preset):
    base = get_preset(preset)
    if preset == "sea":
        batch = [with_overrides(base, {"x_ED": x, "R2_scale": s}) for x in (0.015, 0.02) for s in (1.0, 2.0)]
    else:
        batch = [with_overrides(base, {"phi_M": p, "I": i}) for p in (3, 6) for i in (0.42, 0.45)]
    res = solve_batched(stack_coefficients(batch))
    for k, p in enumerate(batch):
        tr = solve_reference(coefficients(p))
        sv = compute_metrics(tr)["SV"]
        assert res.SV[k] == pytest.approx(sv, rel=1e-3)  # the bench's goal, both presets
        assert res.P_max[k] == pytest.approx(tr.P.max(), rel=1e-3)
        assert res.periodic_error[k] < 1e-4


@pytest.mark.parametrize("P_range", [(12.0, 30.0), (-5.0, 4.0), (-5.0, 30.0), (5.5, 6.0)],
                         ids=["inlet shut", "outlet shut", "both open somewhere", "both shut"])
def test_batched_node_flows_skip_only_valves_that_pass_nothing(P_range):
    """The batched solver's valve shortcut: a valve shut for every set of the batch is skipped,
    and the node's rates are exactly those of both valves computed in full."""
    from softventricle.models.physics import awk3

    rng = np.random.default_rng(3)
    base = get_preset("tcpa")  # P_ref 5, P_th 10 mmHg; vary both across the batch
    batch = [with_overrides(base, {"P_ref": rng.uniform(4.5, 5.5), "P_th": rng.uniform(10.0, 11.0),
                                   "R2": rng.uniform(0.5, 2.0), "R4": rng.uniform(0.1, 0.3)}) for _ in range(64)]
    c = stack_coefficients(batch)
    P = rng.uniform(*P_range, size=64)
    full = awk3.node_flows(P, c)
    fast = awk3.node_flows_batched(P, c)
    for a, b in zip(full, fast, strict=True):
        assert np.array_equal(np.broadcast_to(b, a.shape), a)
    inlet_shut, outlet_shut = P.min() >= c.P_ref.max(), P.max() <= c.P_th.min()
    assert (np.ndim(fast[0]) == 0) == inlet_shut and (np.ndim(fast[1]) == 0) == outlet_shut


def test_batched_solver_is_deterministic_and_batch_order_independent():
    base = get_preset("tcpa")
    batch = [with_overrides(base, {"F_ext": f}) for f in (0.0, 5.0, 10.0)]
    a = solve_batched(stack_coefficients(batch))
    b = solve_batched(stack_coefficients(batch[::-1]))
    assert np.array_equal(a.SV, b.SV[::-1])


def test_batch_must_share_timing():
    with pytest.raises(ValueError, match="t_sys differs across the batch"):
        stack_coefficients([get_preset("tcpa"), with_overrides(get_preset("tcpa"), {"systole_fraction": 0.4})])


def test_simulate_many_matches_simulate():
    from softventricle.models.physics.simulate import simulate_many
    batch = [with_overrides(get_preset("tcpa"), {"phi_M": n}) for n in (3, 5)]
    many = simulate_many(batch)
    for k, p in enumerate(batch):
        assert many["SV"][k] == pytest.approx(simulate(p).metrics["SV"], rel=1e-3)
