"""Actuation against the paper's closed forms: Eqs. 15-18, 20-24, F8, F9, Appendix D/E."""

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.optimize import brentq

from softventricle.models.physics import actuation
from softventricle.models.physics.parameters import get_preset, with_overrides
from softventricle.models.physics.tcpa_types import get_tcpa_type


def test_eq18_arrested_compression_sea():
    a, c = get_preset("sea").actuator, get_preset("sea").chamber
    k_par = c.k_c + a.phi_M * a.k_p
    arrest = a.k_s * (a.L_max - a.x_ED) / (a.k_s + k_par)
    # a motor force well beyond the arrest: Eq. 18 returns the arrested branch
    x = actuation.sea_compression_from_force(1e4, 0.0, a.k_s, c.k_c, a.phi_M, a.k_p, a.x_stop)
    assert x == pytest.approx(arrest, rel=1e-12)
    # the motor-position form at the end stop is the same number
    assert actuation.sea_compression_from_position(a.x_stop, 0.0, a.k_s, k_par) == pytest.approx(arrest, rel=1e-12)
    assert arrest == pytest.approx(2.5e3 * 0.015 / (2.5e3 + 2.9e3))  # 6.94 mm


def test_eq18_branches_meet_only_with_F_ext_in_the_arrested_branch():
    c = get_preset("sea").chamber
    k_s, k_p, phi, F_ext, x_stop = 2.5e3, 1.4e2, 2, 10.0, 0.015
    k_par = c.k_c + phi * k_p
    # the motor force at which the chain reaches the stop: F = k_s·(x_stop − x_c)
    x_c_stop = (k_s * x_stop - F_ext) / (k_s + k_par)
    F_stop = k_s * (x_stop - x_c_stop)
    below = actuation.sea_compression_from_force(F_stop * (1 - 1e-9), F_ext, k_s, c.k_c, phi, k_p, x_stop)
    above = actuation.sea_compression_from_force(F_stop * (1 + 1e-3), F_ext, k_s, c.k_c, phi, k_p, x_stop)
    assert below == pytest.approx(above, rel=1e-6)
    literal = actuation.sea_compression_from_force(F_stop * (1 + 1e-3), F_ext, k_s, c.k_c, phi, k_p, x_stop,
                                                   arrest_includes_F_ext=False)
    assert literal > above  # the paper's literal arrested branch ignores the load


def test_motor_reaches_17_16_mm_at_zero_load_and_scales_with_duty():
    a = get_preset("sea").actuator
    for duty in (1.0, 0.9):
        v = actuation.sea_motor_speed(0.0, duty, a.v_free, a.F_stall)
        assert v * a.t_advance == pytest.approx(17.16e-3 * duty, rel=1e-12)
    # a constant load shifts the stroke down linearly (Fig. S5a)
    strokes = [actuation.sea_motor_speed(F, 1.0, a.v_free, a.F_stall) * a.t_advance for F in (0.0, 50.0, 100.0)]
    assert np.diff(strokes) == pytest.approx([-50 / a.F_stall * 17.16e-3] * 2, rel=1e-12)


def test_every_fig4b_preload_reaches_the_end_stop():
    # Appendix E: the 1.5 s advance is limited by time, not force, and reaches the stop
    for x_ED in (0.015, 0.0175, 0.020):
        a = with_overrides(get_preset("sea"), {"x_ED": x_ED}).actuator
        k_par = get_preset("sea").chamber.k_c

        def rate(t, y, a=a, k_par=k_par):
            x_c = actuation.sea_compression_from_position(y[0], 0.0, a.k_s, k_par)
            return [actuation.sea_motor_speed(a.k_s * (y[0] - x_c), a.duty, a.v_free, a.F_stall)]
        x = solve_ivp(rate, (0, a.t_advance), [0.0], rtol=1e-10).y[0, -1]
        assert x > a.x_stop


def _tcpa(phi=4, F_ext=5.0, gamma=1.0):
    m = get_tcpa_type("S-0.47-0.75")
    return m, get_preset("tcpa").chamber.k_c, phi, F_ext, gamma


def test_eq23_stroke_is_the_equilibrium_of_eq21():
    m, k_c, phi, F_ext, g = _tcpa()
    d_es = actuation.tcpa_delta_ES(F_ext, k_c, phi, m.k_p, m.k_t, m.F_M0_N, g)

    def balance(d):  # Eq. 21: passive branch + load − active branch
        return (k_c + phi * m.k_p) * d + F_ext - (phi * g * m.F_M0_N - phi * g * m.k_t * d)
    assert brentq(balance, -1, 1) == pytest.approx(d_es, rel=1e-12)
    d_ed = actuation.tcpa_delta_ED(F_ext, k_c, phi, m.k_p)
    assert d_ed * (k_c + phi * m.k_p) == pytest.approx(F_ext)  # Eq. 20
    assert actuation.tcpa_stroke(F_ext, k_c, phi, m.k_p, m.k_t, m.F_M0_N, g) == pytest.approx(d_ed + d_es)


def test_gamma_scaling_of_eq_f9():
    m, k_c, phi, F_ext, _ = _tcpa()
    g = (0.40 / 0.45) ** 2
    scaled = actuation.tcpa_delta_ES(F_ext, k_c, phi, m.k_p, m.k_t, m.F_M0_N, g)
    manual = (phi * g * m.F_M0_N - F_ext) / (k_c + phi * (m.k_p + g * m.k_t))
    assert scaled == pytest.approx(manual, rel=1e-14)
    assert get_preset("tcpa").actuator.gamma_I == 1.0
    assert with_overrides(get_preset("tcpa"), {"I": 0.40}).actuator.gamma_I == pytest.approx(g)
    # γ_I sits in numerator and denominator: the stroke falls less than γ_I (App. F remark)
    full = actuation.tcpa_delta_ES(F_ext, k_c, phi, m.k_p, m.k_t, m.F_M0_N, 1.0)
    assert g < scaled / full < 1.0


def test_eq_f8_continuity_and_normalisation():
    ts, tc, th, tco = 9.0, 30.0, 5.19, 7.62
    T = actuation.thermal_template
    assert T(0.0, ts, tc, th, tco) == pytest.approx(0.0, abs=1e-15)
    assert T(ts, ts, tc, th, tco) == pytest.approx(1.0, rel=1e-15)
    assert actuation.thermal_cooling(ts, ts, tc, tco) == pytest.approx(1.0, rel=1e-15)
    assert T(tc, ts, tc, th, tco) == pytest.approx(0.0, abs=1e-15)
    t = np.linspace(0, tc, 3001)
    y = T(t, ts, tc, th, tco)
    assert np.all(np.diff(y[t <= ts]) > 0) and np.all(np.diff(y[t > ts]) < 0)
    # rates are the derivatives
    for tt in (2.0, 8.0):
        num = (T(tt + 1e-6, ts, tc, th, tco) - T(tt - 1e-6, ts, tc, th, tco)) / 2e-6
        assert actuation.thermal_heating_rate(tt, ts, th) == pytest.approx(num, rel=1e-6)
    for tt in (12.0, 25.0):
        num = (T(tt + 1e-6, ts, tc, th, tco) - T(tt - 1e-6, ts, tc, th, tco)) / 2e-6
        assert actuation.thermal_cooling_rate(tt, ts, tc, tco) == pytest.approx(num, rel=1e-6)


def test_first_order_thermal_state_reproduces_eq_f8_under_the_protocol():
    ts, tc, th, tco = 9.0, 30.0, 5.19, 7.62
    on, full = actuation.thermal_periodic_bounds(ts, tc, th, tco)

    def rate(t, y):
        heating = (t % tc) < ts
        return [(1.0 - y[0]) / th if heating else -y[0] / tco]
    # start cold and run many cycles: the state becomes periodic
    theta = [0.0]
    for k in range(30):
        theta = solve_ivp(rate, (k * tc, k * tc + ts), theta, rtol=1e-12, atol=1e-14).y[:, -1]
        theta = solve_ivp(rate, (k * tc + ts, (k + 1) * tc), theta, rtol=1e-12, atol=1e-14).y[:, -1]
    assert theta[0] == pytest.approx(on, rel=1e-9)
    t = np.linspace(0, tc, 301)
    s1 = solve_ivp(rate, (0, ts), [on], t_eval=t[t <= ts], rtol=1e-12, atol=1e-14)
    s2 = solve_ivp(rate, (ts, tc), s1.y[:, -1], t_eval=t[t > ts], rtol=1e-12, atol=1e-14)
    a = actuation.thermal_activation(np.concatenate([s1.y[0], s2.y[0]]), on, full)
    assert np.max(np.abs(a - actuation.thermal_template(t, ts, tc, th, tco))) < 1e-8


def test_antagonistic_stroke_appendix_d():
    m = get_tcpa_type("S-0.47-0.75")
    d = m.antagonistic_stroke_m()
    # the actuated muscle's total curve meets the idle muscle's passive curve
    assert m.F_M0_N - m.k_t * d == pytest.approx(m.k_p * d)


def test_tcpa_module_count_stroke_is_non_monotonic_only_above_a_load_threshold():
    """Fig. 6e: Eq. 23's stroke peaks in φ_M only if F_ext > k_p·k_c·F_M0/((k_p + k_t)·k_t)."""
    m, k_c, _, _, _ = _tcpa()
    threshold = m.k_p * k_c * m.F_M0_N / ((m.k_p + m.k_t) * m.k_t)
    phis = np.arange(1, 400)
    for F_ext, peaked in ((0.5 * threshold, False), (2.0 * threshold, True)):
        ok = phis * m.F_M0_N > F_ext
        dx = actuation.tcpa_stroke(F_ext, k_c, phis[ok], m.k_p, m.k_t, m.F_M0_N)
        interior = np.argmax(dx) < len(dx) - 1
        assert interior == peaked
