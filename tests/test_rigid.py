"""Rigid-body model: MJCF structure, coupling, analytic limits, long runs, CLI contract."""

from __future__ import annotations

import argparse
import json
import math
from dataclasses import replace

import mujoco
import numpy as np
import pytest

from softventricle.controllers.open_loop import PaperProtocol
from softventricle.models.physics import actuation, awk3, mjcf, units
from softventricle.models.physics.metrics import METRIC_UNITS
from softventricle.models.physics.parameters import get_preset, with_overrides
from softventricle.models.physics.rigid import (
    EFFECTS,
    ENERGY_TERMS,
    LOOPS,
    MODES,
    RigidVentricle,
    check_effects,
    plate_trace,
    run_cycle,
    simulate_rigid,
)
from softventricle.models.physics.simulate import simulate
from softventricle.models.physics.solvers import solve_reference

SEA = get_preset("sea")
TCPA = get_preset("tcpa")

# One-way, quasi-static limit vs the reduced-order model (stated in docs/rigid.md):
ONE_WAY_REL = {"EDV": 0.002, "ESV": 0.002, "SV": 0.015, "EF": 0.015, "P_max": 0.005, "stroke_work": 0.015}
# ESP is read where the outlet closes, as the pressure falls at ~100 mmHg/s: 10 ms samples
ONE_WAY_ABS = {"EDP": 0.05, "ESP": 1.0, "t_IVC": 0.03, "t_ejection": 0.03, "t_IVR": 0.06, "t_filling": 0.06,
               "closure_error": 1e-6}


# --------------------------------------------------------------------------- MJCF


@pytest.mark.parametrize(
    "params, counts",
    [
        (SEA, {"nq": 2, "ntendon": 1, "nu": 1, "neq": 1}),
        (with_overrides(SEA, {"phi_M": 3}), {"nq": 2, "ntendon": 4, "nu": 1, "neq": 1}),
        (TCPA, {"nq": 1, "ntendon": 4, "nu": 4, "neq": 0}),
        (with_overrides(TCPA, {"phi_M": 1}), {"nq": 1, "ntendon": 1, "nu": 1, "neq": 0}),
        (with_overrides(TCPA, {"phi_M": 8}), {"nq": 1, "ntendon": 8, "nu": 8, "neq": 0}),
    ],
)
def test_element_counts_pinned(params, counts):
    m = mjcf.build_model(params)
    got = mjcf.element_counts(m)
    assert {k: got[k] for k in counts} == counts
    assert got == mjcf.expected_counts(params)


@pytest.mark.parametrize("params", [SEA, TCPA])
def test_every_element_named(params):
    m = mjcf.build_model(params)
    for kind, n in [
        (mujoco.mjtObj.mjOBJ_JOINT, m.njnt),
        (mujoco.mjtObj.mjOBJ_TENDON, m.ntendon),
        (mujoco.mjtObj.mjOBJ_ACTUATOR, m.nu),
        (mujoco.mjtObj.mjOBJ_SENSOR, m.nsensor),
        (mujoco.mjtObj.mjOBJ_EQUALITY, m.neq),
        (mujoco.mjtObj.mjOBJ_GEOM, m.ngeom),
        (mujoco.mjtObj.mjOBJ_SITE, m.nsite),
    ]:
        names = [mujoco.mj_id2name(m, kind, i) for i in range(n)]
        assert all(names), (kind, names)
    for i in range(1, m.nbody):
        assert mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_BODY, i)


def test_mjcf_built_from_presets():
    m = mjcf.build_model(SEA)
    a = SEA.actuator
    assert m.jnt_stiffness[m.joint("plate").id] == pytest.approx(SEA.chamber.k_c)
    assert m.tendon_stiffness[m.tendon("series_spring").id] == pytest.approx(a.k_s)
    assert list(m.jnt_range[m.joint("motor").id]) == pytest.approx([0.0, a.L_max - a.x_ED])  # Eq. 15
    assert m.actuator_gainprm[0, 0] == pytest.approx(a.F_stall / a.v_free)
    t = mjcf.build_model(TCPA)
    mus = TCPA.actuator.muscle
    assert t.tendon_stiffness == pytest.approx([mus.k_p] * 4)
    assert t.actuator_gainprm[:, 1] == pytest.approx([-mus.k_t] * 4)
    assert mjcf.to_xml(TCPA).count("<spatial") == 4


def test_dead_weight_is_F_ext():
    m = mjcf.build_model(TCPA)
    w = m.body("dead_weight").id
    assert m.body_subtreemass[w] * mjcf.GRAVITY == pytest.approx(TCPA.actuator.F_ext)
    assert m.body_gravcomp[m.body("plate").id] == 1.0


# --------------------------------------------------------------------------- validation


@pytest.mark.parametrize(
    "overrides, name",
    [
        ({"k_c": -1}, "k_c"),
        ({"R2": 0}, "R2"),
        ({"x_ED": 0.03}, "x_ED"),
        ({"phi_M": 0}, "phi_M"),
        ({"F_ext": 1e3}, "F_ext"),
    ],
)
def test_invalid_params_rejected_before_compile(monkeypatch, overrides, name):
    def boom(*a, **k):
        raise AssertionError("MjSpec was created for invalid parameters")

    monkeypatch.setattr(mjcf.mujoco, "MjSpec", boom)
    base = TCPA if name in ("phi_M", "F_ext") else SEA
    with pytest.raises(ValueError, match=name):
        RigidVentricle(with_overrides(base, overrides))


def test_tampered_params_rejected_before_compile(monkeypatch):
    """A frozen dataclass mutated behind validation's back is still caught before MjSpec."""
    hyd = replace(TCPA.hydraulics)
    object.__setattr__(hyd, "C1", -1.0)
    params = replace(TCPA)
    object.__setattr__(params, "hydraulics", hyd)

    def boom(*a, **k):
        raise AssertionError("MjSpec was created for invalid parameters")

    monkeypatch.setattr(mjcf.mujoco, "MjSpec", boom)
    with pytest.raises(ValueError, match="C1"):
        mjcf.build_model(params)


@pytest.mark.parametrize(
    "kwargs, name",
    [
        ({"mode": "three-way"}, "mode"),
        ({"physics_dt": 0.0}, "physics_dt"),
        ({"physics_dt": 0.01}, "physics_dt"),
        ({"physics_dt": 7e-4}, "physics_dt"),
        ({"tcpa_force": "magic"}, "tcpa_force"),
        ({"config": mjcf.RigidConfig(plate_mass=0.0)}, "plate_mass"),
        ({"config": mjcf.RigidConfig(stop_timeconst_steps=1.0)}, "stop_timeconst_steps"),
    ],
)
def test_invalid_rigid_arguments(kwargs, name):
    with pytest.raises(ValueError, match=name):
        RigidVentricle(TCPA, **kwargs)


def test_invalid_cycles():
    with pytest.raises(ValueError, match="cycles"):
        simulate_rigid(TCPA, cycles=0)


# --------------------------------------------------------------------------- coupling


def _run(sim, protocol, steps):
    for _ in range(steps):
        sim.step(protocol(sim.readouts()))


@pytest.mark.parametrize("params", [SEA, TCPA])
def test_one_way_hydraulic_step_is_awk3(params):
    """One-way, each physics step advances (P, V) by dt times awk3's rates at the plate's state."""
    sim = RigidVentricle(params, mode="one-way", control_dt=1e-3)
    protocol = PaperProtocol(params, 1e-3)
    c = sim.c
    for start in (100, int(c.t_sys * 1000) - 60, int(c.t_sys * 1000) + 40, 2000):
        _run(sim, protocol, start - sim.n if start > sim.n else 0)
        for _ in range(40):
            r = sim.readouts()
            action = protocol(r)
            P, V = sim.P, sim.V
            sim._switch(action)  # the circuit and the release bookkeeping the step will use
            q, v = sim.plate_position, sim.plate_velocity
            if sim.systole:
                dP, dV = awk3.hydraulic_rates_systole(P, V, q, c, maximum=max)[:2]
            else:
                off, doff = awk3.release_offset(sim.x_offset, sim.t_release, sim.time - sim.t_switch)
                dP, dV = awk3.hydraulic_rates_diastole(P, V, q - off, v + doff, c, maximum=max)[:2]
            sim.step(action)
            assert sim.P == pytest.approx(P + sim.dt * dP, rel=1e-12, abs=1e-12)
            assert sim.V == pytest.approx(V + sim.dt * dV, rel=1e-12, abs=1e-12)


def test_push_back_load_is_k_c_times_the_fluids_face():
    """Two-way, the plate carries the applied k_c·x_p, x_p = (V_rest − V)/A_c: with the joint's
    k_c·q the chamber's force on the plate is k_c·(q − x_p) = A_c·P_wall (k_c counted once)."""
    sim = RigidVentricle(TCPA, mode="two-way", control_dt=1e-3)  # one physics step per control step
    protocol = PaperProtocol(TCPA, 1e-3)
    _run(sim, protocol, 11000)  # 11 s, into ejection: fluid has left
    V_prev = sim.V
    _run(sim, protocol, 1)
    x_p_prev = units.ml_to_m3(sim.c.V_rest - V_prev) / TCPA.chamber.A_c  # the load of the last physics step
    applied = sim.data.qfrc_applied[sim.plate_dadr]
    assert applied > 0.0
    assert applied == pytest.approx(TCPA.chamber.k_c * x_p_prev, rel=1e-12)
    q = sim.plate_position
    x_p = units.ml_to_m3(sim.c.V_rest - sim.V) / TCPA.chamber.A_c
    P_wall = sim.readouts()["P_act"] + sim.readouts()["P_recoil"]
    assert units.mmhg_to_pa(P_wall) * TCPA.chamber.A_c == pytest.approx(TCPA.chamber.k_c * (q - x_p), rel=1e-9)
    one = RigidVentricle(TCPA, mode="one-way", control_dt=1e-3)
    _run(one, PaperProtocol(TCPA, 1e-3), 11001)
    assert one.data.qfrc_applied[one.plate_dadr] == 0.0


@pytest.mark.parametrize("params", [SEA, TCPA])
def test_scalar_circuit_equals_the_array_rates(params):
    """The rigid model's per-step circuit is awk3's rates, bit for bit, in both circuits and every valve state."""
    c = awk3.coefficients(params)
    rates = awk3.scalar_circuit(c)
    h = params.hydraulics
    for P in (h.P_ref - 3.0, 0.5 * (h.P_ref + h.P_th), h.P_th + 7.0):
        for V in (float(c.V_rest) - 2.0, float(c.V_rest) + 0.3):
            x, dx = 0.004, -0.002
            sys_ = awk3.hydraulic_rates_systole(P, V, x, c, maximum=max)
            dia = awk3.hydraulic_rates_diastole(P, V, x, dx, c, maximum=max)
            assert rates(P, V, x, dx, True) == (sys_[0], sys_[1], sys_[2])
            assert rates(P, V, x, dx, False) == (dia[0], dia[1], dia[2])
    with pytest.raises(ValueError, match="batch"):
        awk3.scalar_circuit(awk3.stack_coefficients([params, params]))


@pytest.mark.parametrize(("params", "mode"), [(SEA, "two-way"), (TCPA, "two-way"), (SEA, "one-way")])
def test_compiled_loop_steps_as_the_python_loop(params, mode):
    """The compiled coupled loop (rigid_loop, mj_step called from compiled code) is the Python loop:
    the same plate, motor and circuit state after every control step of a whole cycle and a half
    (valves opening and shutting, the E7 release, the SEA's lock and retraction), bit for bit."""
    sims = [RigidVentricle(params, mode=mode, loop=loop) for loop in LOOPS]
    assert sims[0]._compiled is not None and sims[1]._compiled is None
    protocol = PaperProtocol(params, sims[0].control_dt)
    for k in range(protocol.steps_per_cycle * 3 // 2):
        rows = [s.readouts() for s in sims]
        assert rows[0] == rows[1], k
        action = protocol(rows[0])
        for s in sims:
            s.step(action)
    assert sims[0].get_state().mj.tobytes() == sims[1].get_state().mj.tobytes()
    assert sims[0].data.warning.number.sum() == 0


def test_compiled_loop_is_left_where_the_python_loop_is_needed(monkeypatch):
    """The work books and the ideal contacts run the Python loop (their per-step projection and
    bookkeeping), whatever ``loop`` says, and so does a MuJoCo install whose shared library is not
    found; an unknown loop is an error naming the valid ones."""
    from softventricle.models.physics import rigid_loop

    assert RigidVentricle(SEA, energy_books=True)._compiled is None
    assert RigidVentricle(SEA, effects=("inertia", "push_back"))._compiled is None
    with monkeypatch.context() as m:
        m.setattr(rigid_loop, "_MJ_STEP", None)
        assert not rigid_loop.available()
        sim = RigidVentricle(SEA)
        assert sim._compiled is None
        sim.step(1.0)
        assert sim.time > 0
    with pytest.raises(ValueError, match="loop='numba' is not valid; valid: compiled, python"):
        RigidVentricle(SEA, loop="numba")


# slow row: the TCPA (the SEA's, with its motor brake in the state, runs fast)
@pytest.mark.parametrize("params", [SEA, pytest.param(TCPA, marks=pytest.mark.slow)])
def test_reset_and_state_restore_are_exact(params):
    sim = RigidVentricle(params, mode="two-way")
    protocol = PaperProtocol(params)
    a = run_cycle(sim, protocol, record=True)
    sim.reset()
    b = run_cycle(sim, protocol, record=True)
    assert a == b
    sim.reset()
    _run(sim, protocol, 123)  # mid-advance (SEA) / heating (TCPA)
    state = sim.get_state()
    _run(sim, protocol, 900)
    first = sim.readouts()
    sim.set_state(state)
    _run(sim, protocol, 900)
    assert sim.readouts() == first


def test_instances_share_no_model_state():
    """Two SEA instances stepped interleaved give the rollouts each gives alone."""
    alone = RigidVentricle(SEA)
    ref = [r["motor_position"] for r in run_cycle(alone, PaperProtocol(SEA), record=True)]
    x, y = RigidVentricle(SEA), RigidVentricle(SEA)
    px, py = PaperProtocol(SEA), PaperProtocol(SEA)
    out = []
    for _ in range(px.steps_per_cycle):
        out.append(x.readouts()["motor_position"])
        x.step(px(x.readouts()))
        y.step(py(y.readouts()) if y.time < 5.0 else 0.0)  # y holds still after 5 s
    assert out == ref[:-1]


@pytest.mark.parametrize(("action", "preset"), [(float("nan"), SEA), (2.0, SEA), (-0.1, TCPA), (float("inf"), TCPA)])
def test_bad_actions_are_refused(action, preset):
    sim = RigidVentricle(preset)
    with pytest.raises(ValueError, match="action="):
        sim.step(action)


# --------------------------------------------------------------------------- analytic limits


def _end_systole(params, mode="one-way", **kw):
    """Result, simulator, rows and the index of the last sample before the end of systole."""
    res, sim, rows = simulate_rigid(params, mode=mode, cycles=2, return_sim=True, **kw)
    i = int(np.flatnonzero(res.trace.t < sim.c.t_sys)[-1])
    return res, sim, rows, i


# slow rows: the other preloads, loads and the motor stopping short at PWM 232 (the preset runs fast)
@pytest.mark.parametrize(
    "overrides",
    [{}, *(pytest.param(o, marks=pytest.mark.slow) for o in ({"x_ED": 0.0175}, {"x_ED": 0.02}, {"phi_M": 4},
                                                            {"phi_M": 4, "F_ext": 5.0}, {"PWM": 232}))],
)
def test_quasi_static_sea_end_systole_matches_eq18(overrides):
    """Closed outlet (no ejection): ES compression Eq. 18, end stop Eq. 15, P_act Eq. 19.

    At PWM 232 the motor stops short of the end stop in 1.5 s (Appendix E's law, in both
    models); then the ES compression is Eqs. 16-18 at the position it reached.
    """
    p = with_overrides(SEA, {**overrides, "P_th": 1e4})
    a, ch = p.actuator, p.chamber
    res, sim, rows, i = _end_systole(p)
    z_ref = float(solve_reference(awk3.coefficients(p)).z[i])  # the reduced model's motor at ES
    x_stop = a.L_max - a.x_ED  # Eq. 15
    mech = plate_trace(rows)
    assert mech["z"][i] == pytest.approx(z_ref, rel=0.01)
    if overrides.get("PWM") is None:
        assert z_ref == pytest.approx(x_stop, rel=1e-9)
        assert mech["z"][i] == pytest.approx(x_stop, rel=0.01)  # the end stop arrests the motor
        x_c = actuation.sea_compression_from_force(1e9, a.F_ext, a.k_s, ch.k_c, a.phi_M, a.k_p, x_stop)  # Eq. 18
    else:
        assert z_ref < x_stop
        x_c = actuation.sea_compression_from_position(z_ref, a.F_ext, a.k_s, ch.k_c + a.phi_M * a.k_p)
    assert mech["q"][i] == pytest.approx(x_c, rel=0.01)
    # with the outlet closed V (hence x_p) is constant through systole: the rise of P_act from
    # end-diastole is the wall compression term k_c·x_c/A_c of Eq. 19 alone
    P_act_eq19 = units.force_to_mmhg(ch.k_c * x_c, ch.A_c)
    assert res.trace.V[i] == pytest.approx(res.trace.V[0], rel=1e-4)
    assert res.trace.P_wall[i] - res.trace.P_wall[0] == pytest.approx(P_act_eq19, rel=0.01)
    assert res.metrics["SV"] == pytest.approx(0.0, abs=1e-9)


def test_sea_motor_advance_follows_force_velocity_law():
    """x_ED = 0: the stroke ends before the stop; the advance is Appendix E's linear law."""
    p = with_overrides(SEA, {"x_ED": 0.0, "P_th": 1e4})
    ref = solve_reference(awk3.coefficients(p))
    res, sim, rows, _ = _end_systole(p)
    mech = plate_trace(rows)
    k = int(round(p.actuator.t_advance / 0.01))  # the rigid rows are every 10 ms
    k_ref = int(np.searchsorted(ref.t, p.actuator.t_advance - 1e-9))  # the reference adds event times
    assert ref.t[k_ref] == pytest.approx(p.actuator.t_advance)
    assert mech["z"][k] < p.actuator.x_stop
    assert mech["z"][k] == pytest.approx(ref.z[k_ref], rel=0.01)


# slow rows: the other currents, module counts and loads (the preset runs fast, both forces)
@pytest.mark.parametrize("force", ["stroke", "force"])
@pytest.mark.parametrize("overrides", [{}, *(pytest.param(o, marks=pytest.mark.slow)
                                             for o in ({"I": 0.40}, {"I": 0.425}, {"phi_M": 8}, {"F_ext": 0.0}))])
def test_quasi_static_tcpa_end_systole_matches_eqs_20_24(overrides, force):
    """Closed outlet: ED elongation Eq. 20, ES compression Δx = δ_ED + δ_ES (Eqs. 22-23) with
    Eq. F9's γ_I, P_act Eq. 24 at T = 1 (the thermal state at end-systole of the protocol at the
    supply current); both activation models reach the same end-systolic state."""
    p = with_overrides(TCPA, {**overrides, "P_th": 1e4})
    a, ch, mus = p.actuator, p.chamber, p.actuator.muscle
    res, sim, rows, i = _end_systole(p, tcpa_force=force)
    d_ed = actuation.tcpa_delta_ED(a.F_ext, ch.k_c, a.phi_M, mus.k_p)
    dx = actuation.tcpa_stroke(a.F_ext, ch.k_c, a.phi_M, mus.k_p, mus.k_t, mus.F_M0_N, a.gamma_I)
    j = i + 1  # the thermal state reaches its end-systolic value at t = t_sys
    q = plate_trace(rows)["q"]
    rise = res.trace.P_wall[j] - res.trace.P_wall[0]  # V constant: the compression term of Eq. 24
    assert rise == pytest.approx(units.force_to_mmhg(ch.k_c * q[j], ch.A_c), rel=0.01)
    assert q[j] == pytest.approx(dx, rel=0.01)  # both models, every current: Eq. 23 with F9 at T = 1
    assert abs(q[0]) < 0.01 * dx  # ED: plate at rest, the muscles stretched by δ_ED (Eq. 20)
    sim.reset()
    if a.F_ext > 0:
        assert sim.data.ten_length[0] - mus.length_m == pytest.approx(d_ed, rel=1e-6)


# slow row: the SEA (the TCPA's limit runs fast)
@pytest.mark.parametrize("params", [pytest.param(SEA, marks=pytest.mark.slow), TCPA])
def test_one_way_matches_reduced_order(params):
    red = simulate(with_overrides(params, {"drive": "thermal"}) if params.kind == "tcpa" else params).metrics
    rig = simulate_rigid(params, mode="one-way").metrics
    for k, tol in ONE_WAY_REL.items():
        assert rig[k] == pytest.approx(red[k], rel=tol), k
    for k, tol in ONE_WAY_ABS.items():
        assert rig[k] == pytest.approx(red[k], abs=tol), k


@pytest.mark.parametrize("params", [SEA, TCPA])
def test_energy_books_close(params):
    """Two books, each an identity over the periodic cycle (Eq. 7 is not a passive port, so no
    single balance of actuator work against stroke work and R1/R3 can close):

    * mechanical: actuator work on the plate = work on the fluid's port + plate damping (+ the
      plate's stops and kinetic energy, which vanish over a cycle), within 0.5 %;
    * circuit: source + switch terms = stroke work + R1 + R3 dissipation (+ stored), within 0.1 %.
    """
    res, sim, rows = simulate_rigid(params, mode="two-way", return_sim=True, energy_books=True)
    e = sim.energy()
    assert set(e) == set(ENERGY_TERMS)
    assert e["stroke"] == pytest.approx(res.metrics["stroke_work_J"], rel=1e-3)
    assert abs(e["kinetic"]) < 1e-6 * e["actuator"] and abs(e["stored"]) < 1e-6 * e["source"]  # periodic
    assert e["actuator"] == pytest.approx(e["port"] + e["damper"], rel=0.005)
    assert e["actuator"] + e["stop"] == pytest.approx(e["port"] + e["damper"] + e["kinetic"], rel=0.005)
    assert e["source"] + e["switch"] == pytest.approx(e["stroke"] + e["R1"] + e["R3"] + e["stored"], rel=0.001)
    assert e["stroke"] > 0.0 and e["damper"] > 0.0 and e["R1"] > 0.0 and e["R3"] > 0.0
    # the circuit's source drives far more than the stroke work: R1 and R3 dissipate the rest
    assert e["source"] > 2.0 * e["stroke"]


def test_energy_books_are_refused_when_off():
    with pytest.raises(ValueError, match="energy_books"):
        RigidVentricle(TCPA).energy()


def test_two_way_closed_outlet_end_systole_counts_k_c_once():
    """Outlet shut: at end-systole the carriage sits on its stop (Eq. 15) and the plate at the static
    balance with k_c counted once, between the plate and the fluid's face x_p = (V_rest − V)/A_c:
    k_s·(x_stop − q) = (k_c + φ_M·k_p)·q − k_c·x_p + F_ext."""
    for overrides in ({}, {"phi_M": 2, "F_ext": 3.0}):
        p = with_overrides(SEA, {"P_th": 1e4, **overrides})
        res, sim, rows, i = _end_systole(p, mode="two-way")
        a, ch = p.actuator, p.chamber
        q = plate_trace(rows)["q"][i]
        x_p = units.ml_to_m3(sim.c.V_rest - res.trace.V[i]) / ch.A_c
        assert res.metrics["SV"] == pytest.approx(0.0, abs=1e-9)
        q_closed = (a.k_s * a.x_stop - a.F_ext + ch.k_c * x_p) / (a.k_s + ch.k_c + a.phi_M * a.k_p)
        assert q == pytest.approx(q_closed, rel=2e-3)
        q_twice = (a.k_s * a.x_stop - a.F_ext + ch.k_c * x_p) / (a.k_s + 2 * ch.k_c + a.phi_M * a.k_p)
        assert abs(q - q_twice) > 50 * abs(q - q_closed)  # the balance tells k_c once from twice
        # the circuit's wall stress is that compression against the fluid's face (Eq. 19)
        assert res.trace.P_act[i] == pytest.approx(units.force_to_mmhg(ch.k_c * (q - x_p), ch.A_c), rel=2e-3)


@pytest.mark.slow  # two-way cycles of both presets (the fast suite checks a shut outlet on the rigid body)
@pytest.mark.parametrize("params", [SEA, TCPA])
def test_rigid_valves_are_passive(params):
    for mode in MODES:
        tr = simulate_rigid(params, mode=mode).trace
        h = params.hydraulics
        assert np.all(tr.P[tr.Q_in > 0] <= h.P_ref + 0.1)
        assert np.all(tr.P[tr.Q_out > 0] >= h.P_th - 0.1)
        assert not np.any((tr.t >= tr.t_sys) & (tr.Q_in <= 0) & (tr.P < h.P_ref - 0.1))


@pytest.mark.slow
@pytest.mark.parametrize("params", [TCPA, SEA])
def test_hundred_cycles_finite_and_edv_drift(params):
    res, sim, _ = simulate_rigid(params, mode="two-way", return_sim=True)
    protocol = PaperProtocol(params)
    edv = []
    for _ in range(100):
        edv.append(sim.V)
        run_cycle(sim, protocol)
        assert math.isfinite(sim.P) and np.all(np.isfinite(sim.data.qpos)) and np.all(np.isfinite(sim.data.qvel))
    edv = np.array(edv)
    assert (edv.max() - edv.min()) / edv.mean() < 1e-3
    assert edv[0] == pytest.approx(res.trace.V[0], rel=1e-6)  # the reported cycle's start (EDV: inlet closure)


# --------------------------------------------------------------------------- result contract


@pytest.mark.slow  # the rigid result's JSON contract (test_cli checks it through the CLI, fast)
def test_result_contract():
    res = simulate_rigid(TCPA, mode="one-way")
    doc = res.to_json()
    assert doc["solver"] == "rigid-one-way"
    assert set(doc["metrics"]) == set(METRIC_UNITS)
    assert res.metrics["closure_error"] < 1e-6
    assert set(res.trace.phase) == {"IVC", "ejection", "IVR", "filling"}
    json.dumps(doc)


@pytest.mark.slow  # 14 rigid-body runs (two scenarios, damping and compliance spreads)
def test_compare_cli_json(capsys):
    from softventricle.scripts.rigid_cli import add_commands

    ap = argparse.ArgumentParser()
    add_commands(ap.add_subparsers(dest="cmd"))
    args = ap.parse_args(["compare", "--preset", "tcpa", "--param", "I", "--values", "0.45,0.4", "--json"])
    assert args.handler(args) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["preset"] == "tcpa"
    assert [s["value"] for s in doc["scenarios"]] == [0.45, 0.4]
    for s in doc["scenarios"]:
        assert s["param"] == "I"
        assert set(s["reduced"]) == set(METRIC_UNITS) == set(s["rigid"])
        # the damping the paper cannot pin down: its effect is reported as a spread
        assert set(s["damping_spread"]) >= {"SV", "EDV", "t_IVC", "t_ejection", "t_IVR", "t_filling"}
    # lower current: less stroke in both models
    assert doc["scenarios"][1]["rigid"]["SV"] < doc["scenarios"][0]["rigid"]["SV"]


def test_compare_rejects_param_without_values():
    from softventricle.scripts.rigid_cli import compare_scenarios

    with pytest.raises(ValueError, match="--values"):
        compare_scenarios(TCPA, "I", None)


# --------------------------------------------------------------------------- one pump, two fidelities

QS_REL = {"SV": 0.005, "EDV": 0.005, "ESV": 0.005, "P_max": 0.005}
"""The quasi-static limit (no mechanical effect) against the reduced model (issue 15)."""
PHASES = ("t_IVC", "t_ejection", "t_IVR", "t_filling")

# the Fig. 4 (SEA) and Fig. 6 / S6b (TCPA) sweeps, each point a change from the preset
SWEEPS = {
    "sea": {"x_ED": [0.015, 0.0175, 0.02], "R2_scale": [0.5, 1.0, 2.0, 4.0], "phi_M": [0, 2, 4],
            "F_ext": [0.0, 3.0, 6.0], "PWM": [255, 232]},
    "tcpa": {"R2_scale": [0.5, 1.0, 2.0, 4.0], "I": [0.45, 0.425, 0.40], "phi_M": [4, 8]},
}


def _reduced(params):
    """The reduced model as the physics interface drives it (TCPAs through the thermal state)."""
    return simulate(with_overrides(params, {"drive": "thermal"}) if params.kind == "tcpa" else params).metrics


def _assert_quasi_static(red, qs, where=""):
    for k, tol in QS_REL.items():
        assert qs[k] == pytest.approx(red[k], rel=tol), f"{where} {k}"
    for k in PHASES:  # within 2 %, or one 10 ms sample of a short phase
        assert abs(qs[k] - red[k]) <= max(0.02 * red[k], 0.0101), f"{where} {k}"


def test_effects_are_checked():
    assert check_effects(None, None) == ("two-way", EFFECTS)
    assert check_effects(None, "one-way") == ("one-way", ("inertia", "contact"))
    assert check_effects(("push_back", "inertia"), None) == ("two-way", ("inertia", "push_back"))
    assert check_effects((), None) == ("one-way", ())
    for effects, mode, match in (("inertia", None, "collection"), (("mass",), None, "mass"),
                                 (("push_back",), "one-way", "contradicts"), (None, "three-way", "mode")):
        with pytest.raises(ValueError, match=match):
            check_effects(effects, mode)
    with pytest.raises(ValueError, match="effects"):
        RigidVentricle(SEA, effects=("friction",))


@pytest.mark.parametrize("params", [SEA, TCPA])
def test_quasi_static_limit_equals_the_reduced_model(params):
    """With push-back, inertia and contact switched off the two-way model is the reduced model:
    SV, EDV, ESV, P_max within 0.5 %, phase durations within 2 %."""
    _assert_quasi_static(_reduced(params), simulate_rigid(params, effects=()).metrics, params.preset)


def test_inertia_off_keeps_F_ext_and_every_mode_resolved():
    """Inertia off: masses /16 with a 4x finer step; the weight's force and ω·dt are unchanged."""
    full, qs = RigidVentricle(TCPA), RigidVentricle(TCPA, effects=("contact", "push_back"))
    assert qs.dt == pytest.approx(full.dt / 4) and qs.n_sub == 4 * full.n_sub
    w_full, w_qs = full.model.body("dead_weight").id, qs.model.body("dead_weight").id
    assert qs.model.body_mass[w_qs] == pytest.approx(full.model.body_mass[w_full] / 16)
    weight = -qs.model.opt.gravity[2] * qs.model.body_mass[w_qs]
    assert weight == pytest.approx(TCPA.actuator.F_ext, rel=1e-12)


@pytest.mark.parametrize("params", [SEA, TCPA])
def test_full_model_differs_only_by_the_push_back(params):
    """The full model at the defaults differs from the reduced one within the bounds the push-back
    allows, and without the push-back every volume and the peak pressure agree within 0.5 %: the
    difference is that named effect.

    TCPA: SV 15 %, ESV and EDV 8 %, P_max 2 %, t_IVC and t_ejection 15 %; SEA: P_max 5 %, EDV 1 %,
    SV 25 %. The push-back lowers the ejection elastance to κ of the wall's (docs/rigid.md §2),
    so both presets eject more, the SEA (κ = 0.46) more than the TCPA (κ = 0.68). SV is the
    volume ejected, between the valves' closures (issue 16); the 5 % of issue 15 for the TCPA's
    SV was set on the earlier labels, which counted the rigid chamber's refill during early
    heating against it (SV −2.1 %): the volume it ejects is 9.7 % more. ESV is not a freedom of
    its own (ESV = EDV − SV) and moves with EDV, whose bound holds it.
    """
    red = _reduced(params)
    full = simulate_rigid(params).metrics
    bounds = ({"SV": 0.15, "ESV": 0.08, "P_max": 0.02, "EDV": 0.08, "t_IVC": 0.15, "t_ejection": 0.15}
              if params.kind == "tcpa" else {"P_max": 0.05, "EDV": 0.01, "SV": 0.25})
    for k, tol in bounds.items():
        assert full[k] == pytest.approx(red[k], rel=tol), k
    assert full["ESV"] == pytest.approx(full["EDV"] - full["SV"], rel=1e-9)
    no_push = simulate_rigid(params, effects=("inertia", "contact")).metrics
    for k in ("SV", "EDV", "ESV", "P_max"):
        assert no_push[k] == pytest.approx(red[k], rel=0.005), k
    assert full["SV"] > 1.01 * red["SV"]  # the push-back is not nothing, and it raises the stroke


def test_push_back_raises_the_stroke_less_where_the_actuator_is_stiffer():
    """κ = k_act/(k_act + k_c): 0.46 for the SEA preset, 0.68 for the TCPA (k_t at full activation):
    the SEA's stroke gains more from the push-back than the TCPA's."""
    gain = {}
    for p in (SEA, TCPA):
        gain[p.kind] = simulate_rigid(p).metrics["SV"] / _reduced(p)["SV"] - 1.0
    a, ch, m = TCPA.actuator, TCPA.chamber, TCPA.actuator.muscle
    kappa_tcpa = a.phi_M * (m.k_p + m.k_t) / (ch.k_c + a.phi_M * (m.k_p + m.k_t))
    k_act = SEA.actuator.k_s + SEA.actuator.phi_M * SEA.actuator.k_p
    kappa_sea = k_act / (k_act + SEA.chamber.k_c)
    assert kappa_sea < kappa_tcpa < 1.0
    assert 0.0 < gain["tcpa"] < gain["sea"], gain


def _sea_wall_bound_sv(p, metrics, push_back: bool) -> float:
    """The SEA's largest SV (mL) at its end stop: ejection until P_wall falls to P_th (quasi-static).

    The arrested compression x_c (Eq. 18) less the wall's share at P_th, A_c·P_th/k_c; with the
    push-back the plate follows the relaxing wall and the fluid's face must move 1/κ as far,
    κ = (k_s + φ_M·k_p)/(k_s + k_c + φ_M·k_p) (docs/rigid.md §3).
    """
    a, ch = p.actuator, p.chamber
    k_act = a.k_s + a.phi_M * a.k_p
    x_c = (a.k_s * a.x_stop - a.F_ext) / (k_act + ch.k_c)
    kappa = k_act / (k_act + ch.k_c) if push_back else 1.0
    headroom = (x_c - ch.A_c * units.mmhg_to_pa(p.hydraulics.P_th) / ch.k_c) / kappa
    return units.displacement_to_ml(headroom, ch.A_c) + metrics["EDV"] - awk3.v_rest_ml(p)


@pytest.mark.slow  # 18 sweep points, each reduced, quasi-static and full
@pytest.mark.parametrize("preset", ["sea", "tcpa"])
def test_sweeps_quasi_static_limit_and_trends_follow_the_reduced_model(preset):
    """Over the Fig. 4 (SEA) and Fig. 6 / S6b (TCPA) sweeps: the quasi-static limit equals the
    reduced model at every point; the full model's SV and P_max change with the same sign as
    the reduced model's, and each SV change is 0.7-1.6 times the reduced model's.

    One point cannot meet the band, and the test states the mechanism instead: the SEA at half
    the afterload (docs/rigid.md §3). The push-back lowers the SEA's ejection elastance to
    κ = 0.46 of the wall's, so its wall-bounded SV is 2.2 times the reduced model's (12.6
    against 5.9 mL at the preset), and its 3 s systole leaves it far from that bound (5.4 mL)
    where the reduced model nearly reaches its own (4.6 mL); halving R2, a time-limited
    ejection gains more (2.36 times the reduced model's change, measured). There the change
    keeps its sign, both SVs stay below their wall bounds, and the rigid model's gain within
    its headroom.
    """
    base = get_preset(preset)
    red0, rig0 = _reduced(base), simulate_rigid(base).metrics
    for name, values in SWEEPS[preset].items():
        for v in values:
            p = with_overrides(base, {name: v})
            if p == base:
                continue
            red, rig = _reduced(p), simulate_rigid(p).metrics
            _assert_quasi_static(red, simulate_rigid(p, effects=()).metrics, f"{name}={v}")
            for k in ("SV", "P_max"):
                d_red, d_rig = red[k] - red0[k], rig[k] - rig0[k]
                assert np.sign(d_red) == np.sign(d_rig), (name, v, k, d_red, d_rig)
            ratio = (rig["SV"] - rig0["SV"]) / (red["SV"] - red0["SV"])
            if preset == "sea" and name == "R2_scale" and v < 1:
                assert red["SV"] < _sea_wall_bound_sv(p, red, False) and rig["SV"] < _sea_wall_bound_sv(p, rig, True)
                assert rig["SV"] - rig0["SV"] < _sea_wall_bound_sv(base, rig0, True) - rig0["SV"]
            else:
                assert 0.7 <= ratio <= 1.6, (name, v, ratio)


def test_a_plate_too_light_for_the_explicit_coupling_is_named():
    with pytest.raises(ValueError, match=r"plate_mass=1e-05 kg .*valid: plate_mass ≥"):
        RigidVentricle(SEA, config=mjcf.RigidConfig(plate_mass=1e-5))
    with pytest.raises(ValueError, match=r"k_c=.* N/m .*valid: k_c ≤"):
        RigidVentricle(with_overrides(SEA, {"k_c": 1e6}))


def test_a_circuit_too_fast_for_the_physics_step_is_named():
    with pytest.raises(ValueError, match="physics_dt=0.001 s is out of range for the circuit"):
        RigidVentricle(with_overrides(SEA, {"R4": 1e-2}))


@pytest.mark.parametrize("params", [SEA, TCPA])
def test_pickle_and_deepcopy_step_identically(params):
    import copy
    import pickle

    protocol = PaperProtocol(params)
    sim = RigidVentricle(params)
    _run(sim, protocol, 157)
    clones = [pickle.loads(pickle.dumps(sim)), copy.deepcopy(sim)]
    _run(sim, protocol, 200)
    for clone in clones:
        _run(clone, protocol, 200)
        assert clone.readouts() == sim.readouts()


def test_compare_refuses_an_ill_posed_rigid_model_before_simulating(monkeypatch, capsys):
    """One line naming the setting, exit code 2, and nothing simulated first (not even the reduced model)."""
    from softventricle.scripts import rigid_cli
    from softventricle.scripts.cli import main

    def boom(*a, **k):
        raise AssertionError("simulated before the rigid model was checked")

    monkeypatch.setattr(rigid_cli, "simulate", boom)
    for argv, name in ((["compare", "--preset", "sea", "--rigid", "plate_mass=1e-5"], "plate_mass=1e-05"),
                       (["compare", "--preset", "sea", "--param", "R4", "--values", "0.8,0.01"], "physics_dt=0.001"),
                       (["compare", "--preset", "sea", "--rigid", "plate_mass=1", "--rigid", "plate_mass=2"], "twice"),
                       (["compare", "--preset", "sea", "--rigid", "chamber_compliance=0.03"], "chamber_compliance")):
        assert main(argv) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and name in err[0], err
