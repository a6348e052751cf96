"""Where Table 2 cannot give the paper's figures: each bound of docs/model.md as a test.

Each test states the derivation's limit (models/physics/limits.py) and checks the model against it;
none pins a number the model happens to give today.
"""

import math

import numpy as np
import pytest

from softventricle.models.physics import actuation, limits, units
from softventricle.models.physics.parameters import get_preset, with_overrides
from softventricle.models.physics.simulate import simulate
from softventricle.models.physics.tcpa_types import FREE_CONTRACTION_MAX, TCPA_TYPES
from softventricle.scripts.table2_limits import blocked_force

SEA9 = with_overrides(get_preset("sea"), {"systole_fraction": 0.3})  # the paper's 9 s systole
TCPA = get_preset("tcpa")


def _sv(params, **overrides):
    return simulate(with_overrides(params, overrides)).metrics["SV"]


# --------------------------------------------------------------------------- SEA afterload


def test_afterload_bound_is_the_root_of_the_first_order_ratio():
    h, a = SEA9.hydraulics, SEA9.actuator
    t_hold = SEA9.protocol.t_sys - a.t_advance
    E_star = limits.afterload_elastance_limit(h.R1, h.R2, t_hold)
    assert limits.afterload_sv_ratio(E_star, h.R1, h.R2, t_hold) == pytest.approx(0.85, abs=1e-9)
    E = np.geomspace(0.01, 100.0, 200)
    ratio = np.array([limits.afterload_sv_ratio(e, h.R1, h.R2, t_hold) for e in E])
    assert np.all(np.diff(ratio) > 0)  # a stiffer wall ejects faster: the ratio rises towards 1
    assert ratio[0] == pytest.approx((h.R1 + h.R2) / (h.R1 + 4 * h.R2), rel=1e-3)
    with pytest.raises(ValueError, match="fall="):
        limits.afterload_elastance_limit(h.R1, h.R2, t_hold, fall=0.5)  # beyond even E_es → 0


def test_no_table2_stiffness_lets_afterload_lower_sv_by_15_percent_in_a_9s_systole():
    """The first-order ratio bounds the model's: the model falls no more than it allows (the R1·C1
    lag delays each ejection by about as much at every afterload). Every stiffness Table 2 can
    make (k_s in series with k_c, k_c, k_s + k_c) lies above the bound's elastance, so no 15 %
    fall; a chamber scaled to an elastance below it can fall that much."""
    h, ch, a = SEA9.hydraulics, SEA9.chamber, SEA9.actuator
    t_hold = SEA9.protocol.t_sys - a.t_advance
    E_star = limits.afterload_elastance_limit(h.R1, h.R2, t_hold)
    for k in (a.k_s * ch.k_c / (a.k_s + ch.k_c), ch.k_c, a.k_s + ch.k_c):
        assert units.elastance_mmhg_per_ml(k, ch.A_c) > E_star
    for f in (1.0, 6.0):  # E_es = 15.1 and 2.5 mmHg/mL
        p = with_overrides(SEA9, {"A_c": ch.A_c * f, "k_c": ch.k_c * f, "k_s": a.k_s * f, "F_stall": a.F_stall * f,
                                  "V_free": ch.V_free * f})
        E = units.elastance_mmhg_per_ml(ch.k_c * f, ch.A_c * f)
        ratio = _sv(p, R2_scale=4.0) / _sv(p, R2_scale=1.0)
        assert ratio >= limits.afterload_sv_ratio(E, h.R1, h.R2, t_hold) - 0.005, f
        assert (ratio > 0.85) == (f == 1.0), (f, ratio)


# --------------------------------------------------------------------------- TCPA ejection timing


def test_systolic_fraction_stays_below_the_threshold_free_limit():
    """The circuit is piecewise linear and homogeneous in (P, V − V_rest, drive, P_th, P_ref), and
    the muscles reach it only through the drive's amplitude A: the systolic fraction at A is the
    one at amplitude 1 with thresholds P_th/A, P_ref/A. So as F_M0 grows it rises towards the
    fraction of the circuit without thresholds, and no F_M0, length or k_t gets past it; with
    R1·C1 = 12.1 s > t_sys the preset's ejection is almost all diastolic."""
    roomy = with_overrides(TCPA, {"V_free": 5000.0})
    f_inf = limits.systolic_fraction(simulate(with_overrides(roomy, {"P_th": 1e-3, "P_ref": 0.0})).trace)
    assert TCPA.hydraulics.R1 * TCPA.hydraulics.C1 > TCPA.protocol.t_sys
    fractions = []
    for f_m0 in (10.0, 20.0, 80.0):
        with blocked_force(roomy, f_m0) as p:
            fractions.append(limits.systolic_fraction(simulate(p).trace))
    assert np.all(np.diff(fractions) > 0) and fractions[-1] < f_inf
    assert limits.systolic_fraction(simulate(TCPA).trace) < 0.5 * f_inf


def test_a_physical_free_contraction_keeps_the_systolic_fraction_below_035():
    """F_M0/k_t ≤ 35 % of the length caps S-0.47-0.75's blocked force, hence the amplitude, hence
    (the fraction rising with the amplitude) the systolic fraction: below 0.35."""
    m = TCPA.actuator.muscle
    with blocked_force(TCPA, FREE_CONTRACTION_MAX * m.k_t * m.length_m) as p:
        assert limits.drive_amplitude_mmhg(p) == pytest.approx(
            limits.free_contraction_amplitude_mmhg(TCPA, FREE_CONTRACTION_MAX), rel=1e-12)
        assert limits.systolic_fraction(simulate(p).trace) < 0.35


def test_diastolic_elements_set_the_tcpa_stroke_volume():
    """Most of the stroke leaves in the diastolic circuit, so R3 and C2 change SV more than the
    systolic R1, C1 and R2 do."""
    h = TCPA.hydraulics
    sv0 = _sv(TCPA)
    change = {k: abs(_sv(TCPA, **{k: 2.0 * getattr(h, k)}) / sv0 - 1.0) for k in ("R1", "C1", "R2", "R3", "C2")}
    assert min(change["R3"], change["C2"]) > max(change["R1"], change["C1"], change["R2"])


# --------------------------------------------------------------------------- TCPA end-diastole


def test_negative_edp_is_the_refill_lagging_the_release():
    """Filling through R4 against the wall (τ_f = R4·A_c²/k_c) lags Eq. F8's release (τ_c), which
    still falls at the end of diastole: the suction left there is the first-order lag
    A·r·τ_f/((1 − r)(τ_c − τ_f)). At Table 2's R4 = 14 and τ_c = 7.62 s over a 21 s diastole it
    exceeds the reservoir head, so EDP < 0; a faster inlet or a longer diastole refills."""
    h = TCPA.hydraulics
    estimate = h.P_ref - limits.refill_suction_mmhg(TCPA)
    assert estimate < 0.0 and simulate(TCPA).metrics["EDP"] < 0.0
    for ov in ({"R4": 7.0}, {"R4": 3.0}, {"t_cycle": 40.0, "systole_fraction": 9.0 / 40.0}):
        p = with_overrides(TCPA, ov)
        edp = simulate(p).metrics["EDP"]
        assert edp == pytest.approx(h.P_ref - limits.refill_suction_mmhg(p), abs=1.0), ov
        assert edp > 0.0, ov
    with pytest.raises(ValueError, match="τ_f"):
        limits.refill_suction_mmhg(with_overrides(TCPA, {"R4": 40.0}))


# --------------------------------------------------------------------------- Figs. 6e and 6f


def test_stroke_rises_with_the_load_for_every_type_so_fig6f_cannot_peak():
    """dΔx/dF_ext = 1/(k_c + φ·k_p) − 1/(k_c + φ·(k_p + k_t)) > 0 for every k_t > 0: Eq. 23 gives a
    larger stroke under a larger load, and the stroke work follows it (Fig. 6f, φ_M = 8)."""
    k_c = TCPA.chamber.k_c
    for t in TCPA_TYPES.values():
        for phi in (1, 4, 8, 16):
            slope = limits.load_stroke_slope(k_c, phi, t.k_p, t.k_t)
            assert slope > 0.0
            lo, hi = (actuation.tcpa_stroke(F, k_c, phi, t.k_p, t.k_t, t.F_M0_N) for F in (0.5, 0.6))
            assert (hi - lo) / 0.1 == pytest.approx(slope, rel=1e-9)
    work = [simulate(with_overrides(TCPA, {"phi_M": 8, "F_ext": f})).metrics["stroke_work"] for f in (0.0, 10.0, 30.0)]
    assert np.all(np.diff(work) > 0)


def test_a_module_count_peak_needs_a_blocked_force_that_ejects_almost_nothing():
    """At 5 N the stroke peaks in φ_M only if F_M0·L < F_ext·(k_p + k_t)·k_t/(k_p·k_c) (slopes per
    unit strain): 1.08 N·m for S-0.47-0.75. Within 16 modules it peaks only for a blocked force
    so small that the best loop ejects almost nothing."""
    m, k_c, F_ext = TCPA.actuator.muscle, TCPA.chamber.k_c, TCPA.actuator.F_ext
    limit = limits.module_peak_force_length_limit(F_ext, k_c, m.k_p_per_strain_N, m.k_t_per_strain_N)
    phis = np.arange(1, 5001)
    for scale, peaks in ((1.02, False), (0.9, True)):
        f_m0 = scale * limit / m.length_m
        dx = actuation.tcpa_stroke(F_ext, k_c, phis, m.k_p, m.k_t, f_m0)
        assert (int(np.argmax(dx)) < phis.size - 1) == peaks
        assert math.isfinite(limits.module_count_peak(F_ext, k_c, m.k_p, m.k_t, f_m0)) == peaks
    f_m0 = 3.0  # the peak falls at φ_M ≈ 14
    peak = limits.module_count_peak(F_ext, k_c, m.k_p, m.k_t, f_m0)
    assert peak < 16 and f_m0 * m.length_m < 0.5 * limit
    with blocked_force(TCPA, f_m0) as p:
        assert _sv(p, phi_M=round(peak)) < 0.05 * _sv(TCPA)
