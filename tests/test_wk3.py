"""The conventional WK3 (Eq. 8) and the Fig. 3c comparison."""

import numpy as np
import pytest

from softventricle.models.physics.parameters import get_preset
from softventricle.models.physics.simulate import simulate
from softventricle.models.physics.wk3 import compare_volume, wk3_flow, wk3_pressure


def test_steady_state_flow_is_pressure_over_total_resistance():
    t = np.linspace(0.0, 200.0, 4001)
    q = wk3_flow(t, np.full_like(t, 40.0), R1=11.0, R2=2.4, C1=0.25)
    assert q[-1] == pytest.approx(40.0 / (11.0 + 2.4), rel=1e-9)  # P = Q·(R1 + R2)


def test_ramp_response_is_exact():
    # P = a·t: Q(t) = a·(C1 + (t − τ_Q·(1 − e^(−t/τ_Q)))/R2 … ) — check against solve_ivp
    from scipy.integrate import solve_ivp
    R1, R2, C1, a = 11.0, 2.4, 0.25, 5.0
    t = np.linspace(0.0, 10.0, 1001)

    def rhs(tt, q):
        return [(a * tt / R2 + C1 * a - q[0] * (1 + R1 / R2)) / (C1 * R1)]
    ref = solve_ivp(rhs, (0, 10), [0.0], t_eval=t, rtol=1e-12, atol=1e-12).y[0]
    assert np.max(np.abs(wk3_flow(t, a * t, R1, R2, C1) - ref)) < 1e-9


def test_wk3_fed_the_awk3_pressure_overshoots_the_sea_stroke_volume():
    r = simulate(get_preset("sea"))
    c = compare_volume(r.trace, r.params.hydraulics, noise_mmHg=0.5, seed=1)
    # no valve threshold and no end stop: flow from the start of IVC, far beyond the plate
    assert c.sv_error_clean > 1.0
    assert c.max_error_noisy > 1.0
    # and no filling path: through diastole the WK3 drains at about P/(R1 + R2), so the volume it
    # reports leaves the AWK3's closed loop by that over the diastole
    h, t_dia = r.params.hydraulics, r.params.protocol.t_dia
    drain = h.P_ref / (h.R1 + h.R2) * t_dia
    assert c.V_awk3[-1] - c.V_wk3_clean[-1] > 0.5 * drain
    again = compare_volume(r.trace, r.params.hydraulics, noise_mmHg=0.5, seed=1)
    assert np.array_equal(c.V_wk3_noisy, again.V_wk3_noisy)  # seeded


def test_fig3c_noise_argument_the_derivative_amplifies_the_volume_does_not_accumulate():
    """dP/dt of samples amplifies white noise σ to σ/(√2·h) (central differences, h = 1/f);
    Eq. 8 integrated exactly relaxes the flow over C1·R1/(1 + R1/R2), which averages it out
    again, so the noise moves the WK3's volume far less than its missing valve, end stop and
    filling path do (the paper's Fig. 3c argument holds for the derivative, not the volume)."""
    r = simulate(get_preset("sea"))
    for sigma, rate in ((0.5, 100.0), (2.0, 1000.0)):
        c = compare_volume(r.trace, r.params.hydraulics, noise_mmHg=sigma, sample_rate_Hz=rate, seed=2)
        assert c.dPdt_noise_rms == pytest.approx(sigma * rate / np.sqrt(2.0), rel=0.1)
        assert c.noise_volume_error < 0.05 * c.max_error_clean


def test_bad_input():
    with pytest.raises(ValueError, match="R2=0 is out of range"):
        wk3_flow(np.arange(3.0), np.zeros(3), 1.0, 0, 1.0)
    r = simulate(get_preset("tcpa"))
    with pytest.raises(ValueError, match="noise_mmHg=-1 is out of range"):
        compare_volume(r.trace, r.params.hydraulics, noise_mmHg=-1)


def test_flow_from_pressure_converges_as_h_squared_at_the_valve_kink():
    r = simulate(get_preset("sea"))
    tr, h = r.trace, r.params.hydraulics
    t, i = np.unique(tr.t, return_index=True)

    def flow(dt):
        ts = np.arange(0.0, tr.t_sys + 1e-9, dt)
        return ts, wk3_flow(ts, np.interp(ts, t, tr.P[i]), h.R1, h.R2, h.C1)

    tf, qf = flow(0.001)
    err = []
    for dt in (0.01, 0.03):
        ts, qs = flow(dt)
        err.append(np.abs(qs - np.interp(ts, tf, qf)).max())
    assert err[1] / err[0] == pytest.approx(9.0, rel=0.25)  # (30/10)² — second order


# --------------------------------------------------------------------------- flow in, pressure out


def _pulse(T=30.0, t_sys=9.0, n=3001, amp=3.0):
    """A systolic half-sine outflow (mL/s) over one period, zero in diastole."""
    t = np.linspace(0.0, T, n)
    return t, np.where(t < t_sys, amp * np.sin(np.pi * t / t_sys), 0.0)


def test_forward_wk3_steady_state_and_inverse():
    t = np.linspace(0.0, 30.0, 3001)
    P = wk3_pressure(t, np.full_like(t, 2.0), R1=11.0, R2=2.4, C1=0.25)
    assert np.allclose(P, 2.0 * (11.0 + 2.4), rtol=1e-12)  # P = Q·(R1 + R2)
    # flow in, pressure out, pressure back in: the flow returns (the two are one circuit)
    t, Q = _pulse()
    P = wk3_pressure(t, Q, 22.0, 1.8, 0.55)
    assert P[-1] == pytest.approx(P[0], rel=1e-9)  # periodic
    back = wk3_flow(t, P, 22.0, 1.8, 0.55, Q0=Q[0])
    assert np.max(np.abs(back - Q)) < 0.01 * Q.max()


@pytest.mark.parametrize("preset", ["sea", "tcpa"])
def test_forward_wk3_matches_svzerodsolver_rcr(preset):
    """svZeroDSolver's RCR block (Rp = R1, Rd = R2, C = C1, Pd = 0) fed the same inflow."""
    svzerod = pytest.importorskip("svzerod")
    h = get_preset(preset).hydraulics
    t, Q = _pulse()
    config = {
        "boundary_conditions": [
            {"bc_name": "INFLOW", "bc_type": "FLOW", "bc_values": {"t": t.tolist(), "Q": Q.tolist()}},
            {"bc_name": "OUT", "bc_type": "RCR", "bc_values": {"Rp": h.R1, "C": h.C1, "Rd": h.R2, "Pd": 0.0}},
        ],
        "junctions": [],
        "simulation_parameters": {"number_of_cardiac_cycles": 30, "number_of_time_pts_per_cardiac_cycle": 3001,
                                  "output_all_cycles": False},
        "vessels": [{"boundary_conditions": {"inlet": "INFLOW", "outlet": "OUT"}, "vessel_id": 0,
                     "vessel_length": 1.0, "vessel_name": "chamber_outlet", "zero_d_element_type": "BloodVessel",
                     "zero_d_element_values": {"R_poiseuille": 0.0}}],
    }
    result = svzerod.simulate(config)
    P_sv = np.asarray(result["pressure_out"], dtype=float)
    t_sv = np.asarray(result["time"], dtype=float)
    t_sv = t_sv - t_sv[0]
    P = np.interp(t_sv, t, wk3_pressure(t, Q, h.R1, h.R2, h.C1))
    assert np.max(np.abs(P - P_sv)) <= 1e-4 * np.abs(P_sv).max()
