"""The step-wise API reproduces the whole-cycle solution under the paper's protocol."""

import numpy as np
import pytest
from softventricle.controllers.open_loop import PaperProtocol
from softventricle.models.awk3 import coefficients
from softventricle.models.parameters import get_preset, with_overrides
from softventricle.models.simulate import simulate
from softventricle.models.stepper import AWK3Stepper, State


def run_protocol(params, cycles=6, control_dt=0.05):
    stepper, protocol = AWK3Stepper(params), PaperProtocol(params)
    s = stepper.rest_state()
    if params.kind == "tcpa":  # start the thermal state at its periodic value
        c = coefficients(params)
        s = State(s.t, s.P, s.V, c.theta_on * params.actuator.gamma_I)
    n = int(round(params.protocol.t_cycle / control_dt))
    trace = []
    for _ in range(cycles):
        trace = []
        for _ in range(n):
            trace.append(s)
            s = stepper.step(s, protocol(s.t + 1e-9), control_dt)
    return trace


@pytest.mark.parametrize("preset", ["sea", "tcpa"])
def test_stepping_the_paper_protocol_matches_the_periodic_cycle(preset):
    params = with_overrides(get_preset(preset), {"drive": "thermal"} if preset == "tcpa" else {})
    trace = run_protocol(params)
    V = np.array([s.V for s in trace])
    P = np.array([s.P for s in trace])
    ref = simulate(params).metrics
    assert V[0] - V.min() == pytest.approx(ref["SV"], rel=5e-3)
    assert P.max() == pytest.approx(ref["P_max"], rel=5e-3)
    assert V[0] == pytest.approx(ref["EDV"], rel=1e-3)


def test_step_is_deterministic_and_validates():
    p = get_preset("tcpa")
    st = AWK3Stepper(p)
    s0 = st.rest_state()
    a = st.step(s0, 0.45, 0.1)
    b = st.step(s0, 0.45, 0.1)
    assert a == b and a.t == pytest.approx(0.1)
    with pytest.raises(ValueError, match="dt=0 is out of range"):
        st.step(s0, 0.45, 0)
    obs = st.observe(a, 0.45)
    assert set(obs) == {"P_act", "Q", "x_drive", "cycle_time", "systole"}


def test_more_current_heats_faster():
    st = AWK3Stepper(get_preset("tcpa"))
    s0 = st.rest_state()
    hot, warm = st.step(s0, 0.45, 2.0), st.step(s0, 0.30, 2.0)
    assert hot.z > warm.z > 0
