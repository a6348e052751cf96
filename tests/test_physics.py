"""The physics interface: both backends driven by actions, the paper's protocol as a controller."""

import math

import numpy as np
import pytest

from softventricle.controllers.open_loop import PaperProtocol
from softventricle.models.physics import READOUT_UNITS, ReducedPhysics, check_control_step
from softventricle.models.physics.parameters import get_preset, with_overrides
from softventricle.models.physics.rigid import RigidVentricle, run_cycle
from softventricle.models.physics.simulate import simulate


def periodic_rows(sim, protocol, cycles=8):
    rows = None
    for _ in range(cycles):
        rows = run_cycle(sim, protocol, record=True)
    return rows


# slow row: the SEA (the TCPA's protocol runs fast)
@pytest.mark.parametrize("preset", [pytest.param("sea", marks=pytest.mark.slow), "tcpa"])
def test_paper_protocol_through_the_reduced_physics_reproduces_the_periodic_cycle(preset):
    # the reference is the event-located solver; the physics is fixed-step RK4 sampled every
    # 10 ms, whose error is first order here (valve kinks, the SEA's end stop): 6.7e-6 (TCPA,
    # 10 ms) and 3.8e-5 (SEA, 2 ms) in SV, falling with the step
    params = get_preset(preset)
    physics_dt = 0.01 if preset == "tcpa" else 0.002
    sim = ReducedPhysics(params, control_dt=0.01, physics_dt=physics_dt)
    rows = periodic_rows(sim, PaperProtocol(params, 0.01), cycles=10)
    V = np.array([r["V"] for r in rows])
    P = np.array([r["P"] for r in rows])
    ref = simulate(with_overrides(params, {"drive": "thermal"}) if preset == "tcpa" else params).metrics
    assert V.max() - V.min() == pytest.approx(ref["SV"], rel=1e-4)  # the inlet's closure to the outlet's
    assert P.max() == pytest.approx(ref["P_max"], rel=1e-4)
    assert V.max() == pytest.approx(ref["EDV"], rel=1e-5)
    # the circuit switched exactly where the paper's clock does: the read-out at t shows the
    # circuit of the control step that ended at t
    sys = np.array([r["systole"] for r in rows]).astype(bool)
    t = np.array([r["t"] for r in rows]) - rows[0]["t"]
    assert np.array_equal(sys[1:], t[1:] - 0.01 < params.protocol.t_sys - 1e-9)


@pytest.mark.parametrize("backend", [ReducedPhysics, RigidVentricle])
@pytest.mark.parametrize("preset", ["sea", "tcpa"])
def test_state_round_trip_and_determinism(backend, preset):
    params = get_preset(preset)
    sim = backend(params, control_dt=0.1) if backend is ReducedPhysics else backend(params)
    protocol = PaperProtocol(params, sim.control_dt)
    for _ in range(25):
        sim.step(protocol(sim.readouts()))
    state = sim.get_state()
    for _ in range(40):
        sim.step(protocol(sim.readouts()))
    after = sim.readouts()
    sim.set_state(state)
    for _ in range(40):
        sim.step(protocol(sim.readouts()))
    assert sim.readouts() == after
    sim.reset()
    assert sim.time == 0.0 and sim.readouts()["action"] == 0.0
    assert set(sim.readouts()) == set(READOUT_UNITS)


@pytest.mark.parametrize("preset", ["sea", "tcpa"])
def test_a_controller_can_end_systole_early(preset):
    """The circuit follows the actuator: releasing at 1 s switches to diastole at once."""
    params = get_preset(preset)
    sim = ReducedPhysics(params, control_dt=0.1)
    full = ReducedPhysics(params, control_dt=0.1)
    protocol = PaperProtocol(params, 0.1)
    for k in range(300):
        t = k * 0.1
        sim.step(1.0 if t < 1.0 else (-0.5 if preset == "sea" else 0.0))
        full.step(protocol(full.readouts()))
        if k == 10:
            assert sim.readouts()["systole"] == 0.0 and full.readouts()["systole"] == 1.0
    assert sim.readouts()["V"] > 0 and math.isfinite(sim.readouts()["P"])


@pytest.mark.parametrize("bad", [float("nan"), float("inf"), 1.5, -2.0, "x"])
def test_bad_actions_raise(bad):
    sim = ReducedPhysics(get_preset("sea"))
    with pytest.raises(ValueError, match="action="):
        sim.step(bad)
    tcpa = ReducedPhysics(get_preset("tcpa"))
    with pytest.raises(ValueError, match="action="):
        tcpa.step(-0.1)


def test_control_step_must_be_whole_physics_steps():
    assert check_control_step(0.1, 0.01) == 10
    with pytest.raises(ValueError, match="control_dt=0.105 is not a whole number"):
        ReducedPhysics(get_preset("sea"), control_dt=0.105, physics_dt=0.01)
    with pytest.raises(ValueError, match="physics_dt"):
        ReducedPhysics(get_preset("sea"), control_dt=0.1, physics_dt=0.0)
    with pytest.raises(ValueError, match="physics_dt=0.5 is out of range"):
        ReducedPhysics(get_preset("sea"), control_dt=0.5, physics_dt=0.5)


def test_more_current_heats_faster():
    p = get_preset("tcpa")
    lo = ReducedPhysics(p, tcpa_action="current")
    hi = ReducedPhysics(p, tcpa_action="current")
    for _ in range(20):
        lo.step(0.40)
        hi.step(0.45)
    assert hi.readouts()["thermal_state"] > lo.readouts()["thermal_state"] > 0
    with pytest.raises(ValueError, match="action=0.7"):
        hi.step(0.7)
