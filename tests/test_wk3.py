"""The conventional WK3 (Eq. 8) and the Fig. 3c comparison."""

import numpy as np
import pytest

from softventricle.models.parameters import get_preset
from softventricle.models.simulate import simulate
from softventricle.models.wk3 import compare_volume, wk3_flow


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
    again = compare_volume(r.trace, r.params.hydraulics, noise_mmHg=0.5, seed=1)
    assert np.array_equal(c.V_wk3_noisy, again.V_wk3_noisy)  # seeded


def test_bad_input():
    with pytest.raises(ValueError, match="R2=0 is out of range"):
        wk3_flow(np.arange(3.0), np.zeros(3), 1.0, 0, 1.0)
    r = simulate(get_preset("tcpa"))
    with pytest.raises(ValueError, match="noise_mmHg=-1 is out of range"):
        compare_volume(r.trace, r.params.hydraulics, noise_mmHg=-1)
