"""Isometric test analysis: fits against known lines, Appendix B formulas, the Appendix D stroke."""

import json
import math

import numpy as np
import pytest

from softventricle.models.design import isometric as iso
from softventricle.models.physics.tcpa_types import TCPA_TYPES, get_tcpa_type, load_user_types
from softventricle.scripts.cli import main

STRAINS = np.arange(0.0, 0.1001, 0.005)


def test_noise_free_lines_are_recovered_exactly():
    fit = iso.fit_isometric(iso.synthetic_isometric(15.66, 18.38, 1.92, STRAINS), length_m=0.1)
    assert fit.E_p == pytest.approx(15.66, rel=1e-10) and fit.E_t == pytest.approx(18.38, rel=1e-10)
    assert fit.F_M0 == pytest.approx(1.92, rel=1e-10)
    assert fit.k_p == pytest.approx(156.6) and fit.k_t == pytest.approx(183.8)


def test_noisy_fit_is_within_its_uncertainty():
    # 20 seeded tests of the same muscle: errors in units of the reported sd are about standard normal
    z = []
    for seed in range(20):
        fit = iso.fit_isometric(iso.synthetic_isometric(40.0, 44.0, 2.5, STRAINS, noise_N=0.05, seed=seed))
        z += [(fit.E_p - 40.0) / fit.E_p_sd, (fit.E_t - 44.0) / fit.E_t_sd, (fit.F_M0 - 2.5) / fit.F_M0_sd]
    z = np.array(z)
    assert np.max(np.abs(z)) < 4.0
    assert 0.6 < np.std(z) < 1.4


def test_antagonistic_stroke_meets_its_closed_form():
    data = iso.synthetic_isometric(15.66, 18.38, 1.92, STRAINS)
    fit = iso.fit_isometric(data, 0.1)
    for pre in (0.0, 0.03, 0.06):
        a = iso.antagonistic_stroke_m(fit, 0.1, prestrain=pre, data=data)
        assert a["stroke_m"] == pytest.approx(a["closed_form_m"], rel=1e-9)
        # balance: the idle muscle's passive force equals the heated one's total force
        assert fit.passive(pre + a["strain"]) == pytest.approx(fit.total(pre - a["strain"]), rel=1e-9)
    # identical linear muscles without pre-strain: F_M0/(k_p + k_t), the TCPAType method too
    s = iso.antagonistic_stroke_m(fit, 0.1)["stroke_m"]
    assert s == pytest.approx(1.92 / (156.6 + 183.8), rel=1e-9)
    t = get_tcpa_type("S-0.47-0.75")
    assert iso.antagonistic_stroke_closed_form_m(t.k_p_per_strain_N, t.k_t_per_strain_N, t.F_M0_N,
                                                 t.length_m) == pytest.approx(t.antagonistic_stroke_m())


def test_appendix_d_stroke_fixes_only_the_product_of_blocked_force_and_length():
    # S-0.47-0.75, App. C slopes; the 5.64 mm of App. D fixes F_M0·L0, any split of it gives 5.64 mm
    product = iso.implied_blocked_force_times_length(5.64e-3, 15.66, 18.38)
    assert product == pytest.approx(0.19199, rel=1e-4)
    for length in (0.05, 0.10, 0.20):
        data = iso.synthetic_isometric(15.66, 18.38, product / length, STRAINS)
        stroke = iso.antagonistic_stroke_m(iso.fit_isometric(data, length), length, data=data)["stroke_m"]
        assert stroke == pytest.approx(5.64e-3, rel=1e-9)


def test_stress_definitions_b1_to_b3():
    F, d = 2.0, 1.0e-3
    for S in (1.16, 1.63, 2.15, 3.33, 10.0):
        s = iso.stresses_pa(F, d, S * d)
        assert s["sigma_a_Pa"] == pytest.approx(4 * F / (math.pi * d**2))
        assert s["sigma_b_Pa"] == pytest.approx(s["sigma_a_Pa"] / S**2)
        # classical Wahl form: tau = 2·S·K_W·sigma_a, the upper bound the paper describes
        assert s["tau_c_Pa"] == pytest.approx(2 * S * s["wahl_factor"] * s["sigma_a_Pa"])
        assert s["sigma_b_Pa"] < s["sigma_a_Pa"] < s["tau_c_Pa"]
        assert s["tau_c_as_printed_Pa"] == pytest.approx(s["tau_c_Pa"] / S**4)
    # B3 as printed (d and D exchanged) falls below B2, the stated lower bound, for M-1-2.33
    s = iso.stresses_pa(F, d, 3.33 * d)
    assert s["tau_c_as_printed_Pa"] < s["sigma_b_Pa"]
    assert iso.wahl_factor(1e6) == pytest.approx(1.0, abs=1e-5)
    with pytest.raises(ValueError, match="S > 1"):
        iso.wahl_factor(1.0)


def test_coil_geometry_of_table1_monocoils_is_the_fiber():
    for t in TCPA_TYPES.values():
        d, D = iso.coil_geometry_m(t)
        assert D == pytest.approx(d + t.mandrel_mm * 1e-3)
        if t.structure == "Monocoil":
            assert d * 1e3 == pytest.approx(t.fiber_mm, rel=0.02)  # S is printed to 2 decimals


def test_equivalent_fibre_diameter_inverts_eq_b5():
    G, N, m = 1.0e9, 60.0, 1.15e-3
    for d in (0.5e-3, 1.0e-3, 2.0e-3):
        k = G * d**4 / (8 * N * (d + m) ** 3)
        assert iso.equivalent_fibre_diameter_m(k, m, N, G) == pytest.approx(d, rel=1e-9)


def test_isometric_cli_json_write_type_and_use_it(tmp_path, monkeypatch, capsys):
    types = tmp_path / "types.json"
    monkeypatch.setenv("SOFTVENTRICLE_TCPA_TYPES", str(types))
    csv = tmp_path / "iso.csv"
    data = iso.synthetic_isometric(15.66, 18.38, 16.0, STRAINS, noise_N=0.01, seed=3)
    iso.write_isometric_csv(csv, iso.IsometricData(data.strain, data.passive_force, data.total_force,
                                                   np.full(STRAINS.size, 150.0)))
    png = tmp_path / "iso.png"
    assert main(["isometric", str(csv), "--length", "0.1", "--type", "S-0.47-0.75", "--json", "--plot", str(png),
                 "--write-type", "lab-S1"]) == 0
    d = json.loads(capsys.readouterr().out)
    for key in ("k_p", "k_t", "F_M0", "k_p_sd", "k_t_sd", "F_M0_sd"):
        assert d[key] is not None and d[key] > 0
    assert abs(d["k_p"] - 156.6) < 4 * d["k_p_sd"] and abs(d["F_M0"] - 16.0) < 4 * d["F_M0_sd"]
    assert d["temperature_C"]["max"] == 150.0 and d["stresses"]["at_F_M0"]["tau_c_Pa"] > 0
    assert d["antagonistic"]["stroke_m"] > 0 and png.stat().st_size > 10_000
    saved = load_user_types(types)["lab-S1"]
    assert saved.k_p == pytest.approx(d["k_p"]) and saved.heating == "Joule heating"
    # the saved type drives the model by name
    assert main(["simulate", "--preset", "tcpa", "--set", "tcpa_type=lab-S1", "--json"]) == 0
    sim = json.loads(capsys.readouterr().out)
    assert sim["params"]["tcpa_type"]["value"] == "lab-S1" and sim["metrics"]["SV"] > 0
    # no silent overwrite, no Table 1 name; nothing written when refused
    before = types.read_text()
    for name in ("lab-S1", "S-0.47-0.75"):
        assert main(["isometric", str(csv), "--length", "0.1", "--write-type", name, "--plot",
                     str(tmp_path / "x.png")]) == 2
        assert "choose another name" in capsys.readouterr().err
    assert types.read_text() == before and not (tmp_path / "x.png").exists()


@pytest.mark.parametrize(("text", "fragment"), [
    ("strain,passive_force\n0,0\n0.1,1\n0.2,2\n", "line 1: missing column(s) total_force"),
    ("strain,passive_force,total_force\n0,0,1\n0.1,nan,2\n0.2,2,3\n", "line 3: column passive_force: nan is not"),
    ("strain,passive_force,total_force\n0,0,1\n0.1,x,2\n0.2,2,3\n", "line 3: column passive_force: 'x' is not a"),
    ("strain,passive_force,total_force\n0,0,1\n0.1,1\n0.2,2,3\n", "line 3: 2 fields, the header has 3"),
])
def test_malformed_isometric_csv_is_one_line(tmp_path, capsys, text, fragment):
    csv = tmp_path / "bad.csv"
    csv.write_text(text)
    png = tmp_path / "out.png"
    assert main(["isometric", str(csv), "--plot", str(png)]) == 2
    err = capsys.readouterr().err
    assert fragment in err and err.count("\n") == 1 and not png.exists()
