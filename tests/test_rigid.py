"""Rigid-body model: MJCF structure, coupling, analytic limits, long runs, CLI contract."""

from __future__ import annotations

import argparse
import json
import math
from dataclasses import replace

import mujoco
import numpy as np
import pytest
from softventricle.models import actuation, awk3, mjcf, units
from softventricle.models.metrics import METRIC_UNITS
from softventricle.models.parameters import get_preset, with_overrides
from softventricle.models.rigid import RigidVentricle, plate_trace, simulate_rigid
from softventricle.models.simulate import simulate
from softventricle.models.solvers import solve_reference

SEA = get_preset("sea")
TCPA = get_preset("tcpa")

# One-way, quasi-static limit vs the reduced-order model (stated in docs/rigid.md):
ONE_WAY_REL = {"EDV": 0.002, "ESV": 0.002, "SV": 0.015, "EF": 0.015, "ESP": 0.005, "P_max": 0.005, "stroke_work": 0.015}
ONE_WAY_ABS = {"EDP": 0.05, "t_IVC": 0.03, "t_ejection": 0.03, "t_IVR": 0.06, "t_filling": 0.06, "closure_error": 1e-6}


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


@pytest.mark.parametrize("params", [SEA, TCPA])
def test_hydraulic_step_is_awk3(params):
    """Each coupled step advances (P, V) by dt times awk3's rates at the plate's state."""
    sim = RigidVentricle(params, mode="two-way")
    c = sim.c
    for start in (0, sim.n_sys - 50, sim.n_sys + 400, sim.n_cycle - 60):
        sim.step(
            start - sim.n % sim.n_cycle if start >= sim.n % sim.n_cycle else start + sim.n_cycle - sim.n % sim.n_cycle
        )
        for _ in range(40):
            k = sim.n % sim.n_cycle
            P, V, q, v = sim.P, sim.V, sim.plate_position, sim.plate_velocity
            if k < sim.n_sys:
                dP, dV, _, _ = awk3.hydraulic_rates_systole(P, V, q, c, maximum=max)
            else:
                dP, dV, _, _ = awk3.hydraulic_rates_diastole(P, V, q, v, c, maximum=max)
            sim.step()
            assert sim.P == pytest.approx(P + sim.dt * dP, rel=1e-12, abs=1e-12)
            assert sim.V == pytest.approx(V + sim.dt * dV, rel=1e-12, abs=1e-12)


def test_two_way_applies_fluid_load():
    sim = RigidVentricle(TCPA, mode="two-way")
    sim.step(100)
    assert sim.data.qfrc_applied[sim.plate_dadr] == pytest.approx(-units.mmhg_to_pa(sim.P) * TCPA.chamber.A_c, rel=1e-2)
    one = RigidVentricle(TCPA, mode="one-way")
    one.step(100)
    assert one.data.qfrc_applied[one.plate_dadr] == 0.0


def test_reset_and_state_restore_are_exact():
    sim = RigidVentricle(SEA, mode="two-way")
    a = sim.trace(sim.run_cycle(record=True), 1, 0.0)
    sim.reset()
    b = sim.trace(sim.run_cycle(record=True), 1, 0.0)
    assert np.array_equal(a.P, b.P) and np.array_equal(a.V, b.V)
    sim.step(1234)  # mid-advance
    state = sim.get_state()
    sim.step(9000)
    first = (sim.P, sim.V, sim.plate_position, sim.motor_position)
    sim.set_state(state)
    sim.step(9000)
    assert (sim.P, sim.V, sim.plate_position, sim.motor_position) == first


# --------------------------------------------------------------------------- analytic limits


def _end_systole(params, mode="one-way", **kw):
    """Plate, motor and P_act at the last sample before the end of systole."""
    res, sim, rows = simulate_rigid(params, mode=mode, cycles=2, return_sim=True, **kw)
    i = int(np.flatnonzero(res.trace.t < sim.c.t_sys)[-1])
    return res, sim, rows, i


@pytest.mark.parametrize(
    "overrides",
    [{}, {"x_ED": 0.0175}, {"x_ED": 0.02}, {"phi_M": 4}, {"phi_M": 4, "F_ext": 5.0}, {"PWM": 232}],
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
    mech = plate_trace(rows, sim.dt)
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
    assert res.trace.V[i] == pytest.approx(res.trace.V[0], abs=1e-12)
    assert res.trace.P_act[i] - res.trace.P_act[0] == pytest.approx(P_act_eq19, rel=0.01)
    assert res.metrics["SV"] == pytest.approx(0.0, abs=1e-9)


def test_sea_motor_advance_follows_force_velocity_law():
    """x_ED = 0: the stroke ends before the stop; the advance is Appendix E's linear law."""
    p = with_overrides(SEA, {"x_ED": 0.0, "P_th": 1e4})
    ref = solve_reference(awk3.coefficients(p))
    res, sim, rows, _ = _end_systole(p)
    mech = plate_trace(rows, sim.dt)
    k = int(round(p.actuator.t_advance / 0.01))
    assert ref.t[k] == pytest.approx(p.actuator.t_advance)
    assert mech["z"][k] < p.actuator.x_stop
    assert mech["z"][k] == pytest.approx(ref.z[k], rel=0.01)


@pytest.mark.parametrize("force", ["stroke", "force"])
@pytest.mark.parametrize(
    "overrides", [{}, {"I": 0.40}, {"I": 0.425}, {"phi_M": 8}, {"F_ext": 0.0}, {"drive": "thermal"}]
)
def test_quasi_static_tcpa_end_systole_matches_eqs_20_24(overrides, force):
    """Closed outlet: ED elongation Eq. 20, ES compression Δx = δ_ED + δ_ES (Eqs. 22-23),
    P_act Eq. 24 at T = 1; both activation models reach the same end states."""
    p = with_overrides(TCPA, {**overrides, "P_th": 1e4})
    a, ch, mus = p.actuator, p.chamber, p.actuator.muscle
    res, sim, rows, i = _end_systole(p, tcpa_force=force)
    gamma = 1.0 if a.drive == "thermal" else a.gamma_I
    d_ed = actuation.tcpa_delta_ED(a.F_ext, ch.k_c, a.phi_M, mus.k_p)
    dx = actuation.tcpa_stroke(a.F_ext, ch.k_c, a.phi_M, mus.k_p, mus.k_t, mus.F_M0_N, gamma)
    # the thermal state reaches T = 1 at t_sys: evaluate one sample later (t = t_sys)
    j = i + 1
    q = plate_trace(rows, sim.dt)["q"]
    assert q[j] == pytest.approx(dx, rel=0.01)
    rise = res.trace.P_act[j] - res.trace.P_act[0]  # V constant: the compression term of Eq. 24
    assert rise == pytest.approx(units.force_to_mmhg(ch.k_c * dx, ch.A_c), rel=0.01)
    # ED: the muscles are stretched by δ_ED beyond their free length (Eq. 20)
    assert abs(q[0]) < 0.01 * dx
    sim.reset()
    if a.F_ext > 0:
        assert sim.data.ten_length[0] - mus.length_m == pytest.approx(d_ed, rel=1e-6)


@pytest.mark.parametrize("params", [SEA, TCPA])
def test_one_way_matches_reduced_order(params):
    red = simulate(params).metrics
    rig = simulate_rigid(params, mode="one-way").metrics
    for k, tol in ONE_WAY_REL.items():
        assert rig[k] == pytest.approx(red[k], rel=tol), k
    for k, tol in ONE_WAY_ABS.items():
        assert rig[k] == pytest.approx(red[k], abs=tol), k


@pytest.mark.parametrize("params", [SEA, TCPA])
def test_two_way_back_load_measured(params):
    """Two-way: the fluid's P·A_c pushes the plate back by P·A_c/k (k the stiffness behind
    the plate at ES), and SV and stroke work fall."""
    one, sim1, rows1, i = _end_systole(params, "one-way")
    two, sim2, rows2, _ = _end_systole(params, "two-way")
    q1, q2 = plate_trace(rows1, sim1.dt)["q"][i], plate_trace(rows2, sim2.dt)["q"][i]
    a, ch = params.actuator, params.chamber
    if params.kind == "sea":
        k = a.k_s + ch.k_c + a.phi_M * a.k_p
    else:
        k = ch.k_c + a.phi_M * (a.muscle.k_p + a.gamma_I * a.muscle.k_t)
    push = units.mmhg_to_pa(two.trace.P[i]) * ch.A_c / k
    assert q1 - q2 == pytest.approx(push, rel=0.05)
    assert two.metrics["SV"] < 0.9 * one.metrics["SV"]
    assert two.metrics["stroke_work"] < one.metrics["stroke_work"]


@pytest.mark.parametrize("params", [TCPA, SEA])
def test_hundred_cycles_finite_and_edv_drift(params):
    res, sim, _ = simulate_rigid(params, mode="two-way", return_sim=True)
    edv = []
    for _ in range(100):
        edv.append(sim.V)
        sim.run_cycle()
        assert math.isfinite(sim.P) and np.all(np.isfinite(sim.data.qpos)) and np.all(np.isfinite(sim.data.qvel))
    edv = np.array(edv)
    assert (edv.max() - edv.min()) / edv.mean() < 1e-3
    assert edv[0] == pytest.approx(res.metrics["EDV"], rel=1e-6)


# --------------------------------------------------------------------------- result contract


def test_result_contract():
    res = simulate_rigid(TCPA, mode="one-way")
    doc = res.to_json()
    assert doc["solver"] == "rigid-one-way"
    assert set(doc["metrics"]) == set(METRIC_UNITS)
    assert res.metrics["closure_error"] < 1e-6
    assert set(res.trace.phase) == {"IVC", "ejection", "IVR", "filling"}
    json.dumps(doc)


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
    # lower current: less stroke in both models
    assert doc["scenarios"][1]["rigid"]["SV"] < doc["scenarios"][0]["rigid"]["SV"]


def test_compare_rejects_param_without_values():
    from softventricle.scripts.rigid_cli import compare_scenarios

    with pytest.raises(ValueError, match="--values"):
        compare_scenarios(TCPA, "I", None)
