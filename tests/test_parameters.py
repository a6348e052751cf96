"""Parameters: the paper's tables, validation with clear errors, the illustrative table."""

from pathlib import Path

import numpy as np
import pytest

from softventricle.models.physics.parameters import (
    ILLUSTRATIVE,
    PARAMETERS,
    get_preset,
    with_overrides,
)
from softventricle.models.physics.tcpa_types import TCPA_TYPES, get_tcpa_type
from softventricle.scripts.common import parse_assignments

DOCS = Path(__file__).resolve().parents[1] / "docs" / "parameters.md"


def test_table2_values():
    sea, tcpa = get_preset("sea"), get_preset("tcpa")
    assert (sea.hydraulics.R1, sea.hydraulics.R2, sea.hydraulics.R3, sea.hydraulics.R4) == (11, 2.4, 60, 0.8)
    assert (sea.hydraulics.C1, sea.hydraulics.C2, sea.hydraulics.P_th) == (0.25, 0.11, 40)
    assert (tcpa.hydraulics.R1, tcpa.hydraulics.R2, tcpa.hydraulics.R3, tcpa.hydraulics.R4) == (22, 1.8, 1.8, 14)
    assert (tcpa.hydraulics.C1, tcpa.hydraulics.C2, tcpa.hydraulics.P_th) == (0.55, 0.45, 30)
    assert (sea.actuator.k_s, sea.actuator.k_p, sea.chamber.k_c) == (2.5e3, 1.4e2, 2.9e3)
    assert tcpa.chamber.k_c == 7.1e2
    assert sea.chamber.A_c == tcpa.chamber.A_c == 1.2e-3


def test_protocol_numbers():
    for p in (get_preset("sea"), get_preset("tcpa")):
        assert p.protocol.t_cycle == 30.0
    assert get_preset("tcpa").protocol.t_sys == pytest.approx(9.0)  # §2.4: 30 % systole
    # the SEA: App. E's 1.5 s advance plus an equal hold (docs/model.md, open point 4)
    assert get_preset("sea").protocol.t_sys == pytest.approx(2 * get_preset("sea").actuator.t_advance)
    sea, tcpa = get_preset("sea").actuator, get_preset("tcpa").actuator
    assert (sea.L_max, sea.x_ED, sea.stroke_free, sea.t_advance) == (30e-3, 15e-3, 17.16e-3, 1.5)
    assert (tcpa.I_ref, tcpa.tau_h, tcpa.tau_c, tcpa.I) == (0.45, 5.19, 7.62, 0.45)


def test_table1_has_ten_types_and_appendix_c_slopes():
    assert len(TCPA_TYPES) == 10
    s = get_tcpa_type("S-0.47-0.75")
    # App. C: 15.66 and 18.38 N per unit strain at 80 °C; k_p is temperature-independent and
    # k_t is carried to the 150 °C operating temperature by App. F's temperature-rise rule
    assert s.k_p_per_strain_N == 15.66 and s.T_act_C == 150
    assert s.k_t_per_strain_N == pytest.approx(18.38 * (150 - 25) / (80 - 25))
    assert s.k_p == pytest.approx(15.66 / s.length_m)


def test_appendix_d_strokes_from_the_one_rule():
    """App. D's antagonistic strokes, 5.64 mm (S-0.47-0.75) and 2.02 mm (M-1-1.15), each within
    5 %, from the same rule: each type carried back to App. C's 80 °C, one rig's muscle length."""
    from softventricle.models.physics.tcpa_types import APPENDIX_D_STROKE_M, appendix_d_stroke_m
    for name, stroke in APPENDIX_D_STROKE_M.items():
        assert appendix_d_stroke_m(get_tcpa_type(name)) == pytest.approx(stroke, rel=0.05), name
    assert {t.structure for t in TCPA_TYPES.values()} == {"Monocoil", "Supercoil", "Hypercoil"}


def test_every_type_is_carried_to_its_operating_temperature_by_one_rule():
    """k_t and F_M0 at the Table 1 temperature are the 80 °C values × App. F's temperature-rise
    factor, k_p is not carried; one ventricle muscle length for all."""
    from softventricle.models.physics.tcpa_types import ISOMETRIC_80C, MUSCLE_LENGTH_M, thermal_factor
    for name, t in TCPA_TYPES.items():
        k_p, k_t, f_m0 = ISOMETRIC_80C[name]
        up = thermal_factor(t.T_act_C, 80.0)
        assert (t.k_p_per_strain_N, t.length_m) == (k_p, MUSCLE_LENGTH_M), name
        assert t.k_t_per_strain_N == pytest.approx(k_t * up, rel=1e-12), name
        assert t.F_M0_N == pytest.approx(f_m0 * up, rel=1e-12), name


def test_no_unloaded_contraction_beyond_35_percent():
    """F_M0/k_t, the free contraction, at most 35 % of the muscle's length for every type."""
    from softventricle.models.physics.tcpa_types import FREE_CONTRACTION_MAX
    assert FREE_CONTRACTION_MAX == 0.35
    for name, t in TCPA_TYPES.items():
        assert t.F_M0_N / t.k_t <= FREE_CONTRACTION_MAX * t.length_m, name
        assert t.free_contraction == pytest.approx(t.F_M0_N / t.k_t / t.length_m, rel=1e-12)


# slow: one cycle of each of the ten types
@pytest.mark.slow
def test_s047_075_gives_the_largest_stroke_volume_of_table1():
    """The paper rates S-0.47-0.75 the best: at the TCPA preset's conditions (φ_M = 4, 5 N,
    0.45 A) it ejects more than any other Table 1 type."""
    from softventricle.models.physics.simulate import simulate
    sv = {n: simulate(with_overrides(get_preset("tcpa"), {"tcpa_type": n})).metrics["SV"] for n in TCPA_TYPES}
    best = sv.pop("S-0.47-0.75")
    assert best > 1.0 and all(best > v for v in sv.values()), sv


STRAINS = (1e-3, 0.1)
"""The isometric comparisons hold at both ends of 0–10 % strain, so over all of it (forces are
linear in the strain, and so is each difference of two active-to-passive ratios in 1/strain)."""


def test_table1_trends_the_paper_states():
    t = TCPA_TYPES
    # passive force falls as the mandrel grows (Fig. 5d), monocoils and supercoils alike
    assert t["M-1-0.75"].k_p > t["M-1-1.15"].k_p > t["M-1-2.33"].k_p
    assert t["M-1.3-0.75"].k_p > t["M-1.3-1.15"].k_p > t["M-1.3-2.33"].k_p
    assert t["S-0.47-0.75"].k_p > t["S-0.47-1.5"].k_p
    for e in (0.0, *STRAINS):
        # S-0.47-0.75 has the highest active force (Fig. 5e), which falls as the mandrel grows
        assert max(t.values(), key=lambda m: m.active_force_N(e)).name == "S-0.47-0.75"
        for family in (("M-1-0.75", "M-1-1.15", "M-1-2.33"), ("M-1.3-0.75", "M-1.3-1.15", "M-1.3-2.33"),
                       ("S-0.47-0.75", "S-0.47-1.5")):
            assert np.all(np.diff([t[n].active_force_N(e) for n in family]) < 0), (family, e)
        # H-0.47-0.32 "generated the lowest absolute force" (Fig. S1f)
        assert min(t.values(), key=lambda m: m.total_force_N(e)).name == "H-0.47-0.32"
    # ... "but the highest active-to-passive force ratio" (Fig. S1f)
    for e in STRAINS:
        assert max(t.values(), key=lambda m: m.active_force_N(e) / m.passive_force_N(e)).name == "H-0.47-0.32"
    # monocoils and S-0.15-0.25 passive-dominated, S-0.47 and H active-dominated (App. B, Fig. S1g):
    # the active slope, total less passive, against the passive slope
    for m in t.values():
        active_slope = m.k_t_per_strain_N - m.k_p_per_strain_N
        dominated = m.structure == "Monocoil" or m.name == "S-0.15-0.25"
        assert (active_slope < m.k_p_per_strain_N) == dominated, m.name


@pytest.mark.parametrize(
    ("preset", "name", "value", "fragment"),
    [
        ("sea", "R1", "0", "R1=0.0 is out of range: must be > 0"),
        ("sea", "C2", "-1", "C2=-1.0 is out of range"),
        ("sea", "k_s", "0", "k_s=0.0 is out of range"),
        ("tcpa", "k_c", "-5", "k_c=-5.0 is out of range"),
        ("sea", "A_c", "0", "A_c=0.0 is out of range"),
        ("sea", "duty", "1.2", "duty=1.2 is out of range: must be in [0.0, 1.0]"),
        ("sea", "PWM", "300", "PWM=300 is out of range: must be in [0, 255]"),
        ("tcpa", "F_ext", "70", "F_ext=70.0 is out of range: the TCPAs contract only if F_ext <"),
        ("tcpa", "tcpa_type", "X-1", "tcpa_type='X-1' is not a Table 1 TCPA type; valid: M-1-0.75"),
        ("sea", "bogus", "1", "unknown parameter 'bogus' for a SEA preset; valid: R1"),
        ("tcpa", "x_ED", "0.01", "unknown parameter 'x_ED' for a TCPA preset"),
        ("sea", "x_ED", "0.03", "x_ED=0.03 is out of range"),
        ("sea", "phi_M", "2.5", "phi_M='2.5' must be a whole number"),
        ("sea", "R2", "abc", "R2='abc' is not a number"),
    ],
)
def test_bad_values_name_the_parameter_and_range(preset, name, value, fragment):
    with pytest.raises(ValueError) as err:
        with_overrides(get_preset(preset), {name: value})
    assert fragment in str(err.value)
    assert "\n" not in str(err.value)


def test_unknown_preset_and_malformed_assignment():
    with pytest.raises(ValueError, match="preset='heart' is unknown; valid: sea, tcpa"):
        get_preset("heart")
    with pytest.raises(ValueError, match="malformed: expected NAME=VALUE"):
        parse_assignments(["R2"])
    assert parse_assignments(["R2=3", " x_ED = 0.02 "]) == {"R2": "3", "x_ED": "0.02"}


def test_aliases():
    p = with_overrides(get_preset("sea"), {"R2_scale": "2", "PWM": "232"})
    assert p.hydraulics.R2 == pytest.approx(4.8)
    assert p.actuator.duty == pytest.approx(232 / 255)


def test_edv_alias_sets_the_preload():
    from softventricle.models.physics.awk3 import v_rest_ml
    sea = with_overrides(get_preset("sea"), {"EDV": 50.0})
    # the pre-displacement reaches the plate through the series spring: x_pre = k_s·x_ED/(k_s + k_c)
    assert sea.actuator.x_ED == pytest.approx((60.0 - 50.0) * 1e-6 / 1.2e-3 * (2.5e3 + 2.9e3) / 2.5e3)
    assert v_rest_ml(sea) == pytest.approx(50.0)
    tcpa = with_overrides(get_preset("tcpa"), {"EDV": 66.0})
    assert v_rest_ml(tcpa) == pytest.approx(66.0)
    with pytest.raises(ValueError, match="x_ED="):
        with_overrides(get_preset("sea"), {"EDV": 70.0})  # above the free volume: x_ED < 0
    with pytest.raises(ValueError, match="x_ED="):
        with_overrides(get_preset("sea"), {"EDV": 40.0})  # beyond the travel: x_ED > L_max


def test_describe_lists_every_parameter_with_a_unit():
    for preset in ("sea", "tcpa"):
        d = get_preset(preset).describe()
        assert d, preset
        for name, entry in d.items():
            assert set(entry) == {"value", "unit", "description"}
            assert name in PARAMETERS


def test_every_illustrative_value_is_documented():
    from softventricle.models.physics.tcpa_types import ILLUSTRATIVE_NOTES, ISOMETRIC_80C
    text = DOCS.read_text()
    for name in [*ILLUSTRATIVE, *ILLUSTRATIVE_NOTES]:
        assert name in text, f"{name} missing from docs/parameters.md"
    # every type's numbers, at 80 °C and at its actuation temperature, in its row of the table
    rows = {line.split("|")[1].strip(): line for line in text.splitlines() if line.startswith("| ")}
    for name, t in TCPA_TYPES.items():
        k_p, k_t, f_m0 = ISOMETRIC_80C[name]
        for value in (k_t, t.k_t_per_strain_N, f_m0, t.F_M0_N):
            assert f"{value:.3g}" in rows[name] or f"{value:.4g}" in rows[name], (name, value)


def test_round_trip_as_plain_data():
    import json

    from softventricle.models.physics.parameters import from_dict
    for preset in ("sea", "tcpa"):
        p = with_overrides(get_preset(preset), {"R2_scale": 1.5})
        assert from_dict(json.loads(json.dumps(p.to_dict()))) == p
