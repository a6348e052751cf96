"""Inverse design: a known design is found again; energy, Pareto front and loop error are right."""

import json

import numpy as np
import pytest

from softventricle.models.datafiles import write_csv_columns
from softventricle.models.design import design as D
from softventricle.models.design.scaleout import TargetLoop
from softventricle.models.physics.parameters import get_preset, with_overrides
from softventricle.models.physics.simulate import simulate
from softventricle.scripts.cli import main
from softventricle.scripts.design_args import parse_axis

TCPA_AXES = {"tcpa_type": ["S-0.47-0.75", "S-0.47-1.5", "H-0.47-0.32"], "phi_M": [4, 6, 8, 10],
             "I": [0.40, 0.425, 0.45], "F_ext": [2.5, 5.0, 7.5]}
TCPA_KNOWN = {"tcpa_type": "S-0.47-1.5", "phi_M": 8, "I": 0.425, "F_ext": 5.0}
SEA_AXES = {"k_s": [2000.0, 3000.0, 4000.0], "phi_M": [0, 2, 4], "x_ED": [0.015, 0.0175, 0.02], "duty": [0.8, 1.0]}
SEA_KNOWN = {"k_s": 3000.0, "phi_M": 2, "x_ED": 0.0175, "duty": 0.8}


def _found_in_top3(result, known):
    top = [r["design"] for r in result.rows[:3]]
    if known in top:
        return True
    # or one that matches the target at least as well as the known design does
    known_err = next(r["loop_error"] for r in result.rows if r["design"] == known)
    return result.rows[0]["loop_error"] <= known_err


# slow row: the SEA search (batched SEA cycles are 10x the TCPA's steps); the TCPA search runs fast
@pytest.mark.parametrize(("preset", "axes", "known"), [("tcpa", TCPA_AXES, TCPA_KNOWN),
                                                      pytest.param("sea", SEA_AXES, SEA_KNOWN, marks=pytest.mark.slow)])
def test_target_made_by_a_known_design_is_found(preset, axes, known):
    base = get_preset(preset)
    tr = simulate(with_overrides(base, known)).trace  # the reference solver makes the target
    loop = TargetLoop.from_curve(tr.V, tr.P)
    for target in (D.make_target(None, None, loop), D.make_target(float(tr.V.max() - tr.V.min()),
                                                                   float(tr.P.max()), None)):
        result = D.search(base, target, axes)
        assert result.n_evaluated + result.n_infeasible == result.n_grid
        assert _found_in_top3(result, known)
    assert result.rows[0]["loop_error"] < 0.01


@pytest.mark.slow  # a second search, with a budget below the grid
def test_budget_below_the_grid_searches_neighbours_of_the_best():
    base = get_preset("tcpa")
    tr = simulate(with_overrides(base, TCPA_KNOWN)).trace
    target = D.make_target(None, None, TargetLoop.from_curve(tr.V, tr.P))
    result = D.search(base, target, TCPA_AXES, budget=60, seed=1)
    assert result.n_evaluated == 60 < result.n_grid
    full = D.search(base, target, TCPA_AXES)
    assert result.rows[0]["loop_error"] <= full.rows[2]["loop_error"]


def test_loop_error_is_zero_on_target_and_grows_with_the_miss():
    v = {"SV": np.array([5.0, 5.5, 5.0]), "P_max": np.array([40.0, 40.0, 44.0])}
    err = D.loop_errors(v, D.DesignTarget(5.0, 40.0))
    np.testing.assert_allclose(err, [0.0, np.sqrt(0.1**2 / 2), np.sqrt(0.1**2 / 2)])


def test_pareto_front_keeps_only_undominated_designs():
    err = np.array([0.5, 0.1, 0.3, 0.1, 0.05, 0.4])
    energy = np.array([1.0, 5.0, 2.0, 6.0, 9.0, 3.0])
    np.testing.assert_array_equal(D.pareto_front(err, energy), [True, True, True, False, True, False])


def test_energy_per_cycle():
    tcpa = with_overrides(get_preset("tcpa"), {"phi_M": 6, "I": 0.4, "R_heater": 12.0})
    assert D.energy_per_cycle_J(tcpa) == pytest.approx(6 * 0.4**2 * 12.0 * 9.0)
    # SEA, no load: the chain is k_s in series with k_par, W = ½·k_s·k_par/(k_s + k_par)·x²
    sea = with_overrides(get_preset("sea"), {"phi_M": 2})
    k_s, k_par = 2.5e3, 2.9e3 + 2 * 1.4e2
    assert D.motor_work_J(sea, 0.01) == pytest.approx(0.5 * k_s * k_par / (k_s + k_par) * 0.01**2, rel=1e-9)
    # with a load, below F_ext/k_s the spring alone takes the motor's travel
    loaded = with_overrides(sea, {"F_ext": 10.0})
    assert D.motor_work_J(loaded, 0.004) == pytest.approx(0.5 * k_s * 0.004**2, rel=1e-9)


@pytest.mark.parametrize(("text", "name", "values"), [
    ("I=0.4:0.5:0.05", "I", [0.4, 0.45, 0.5]),
    ("phi_M=2,4,6", "phi_M", [2, 4, 6]),
    ("tcpa_type=S-0.47-0.75,H-0.47-0.32", "tcpa_type", ["S-0.47-0.75", "H-0.47-0.32"]),
])
def test_parse_axis(text, name, values):
    assert parse_axis(text) == (name, values)


@pytest.mark.slow  # the whole `ventricle design` path with uncertainty intervals and a plot
def test_design_cli_json_is_a_ranked_list_with_intervals(tmp_path, capsys):
    base = get_preset("tcpa")
    tr = simulate(with_overrides(base, TCPA_KNOWN)).trace
    loop_csv = tmp_path / "target.csv"
    new = np.r_[True, np.diff(tr.t) > 0]  # event times appear twice in a reference trace
    write_csv_columns(loop_csv, {"t": tr.t[new], "V": tr.V[new], "P": tr.P[new]})
    png = tmp_path / "design.png"
    axes = [f"{k}={','.join(str(v) for v in vals)}" for k, vals in TCPA_AXES.items()]
    argv = ["design", "--preset", "tcpa", "--target-loop", str(loop_csv), "--json", "--plot", str(png), "--quiet",
            "--uncertain", "R2=10%", "--uncertainty-top", "1", "--top", "5"]
    assert main(argv + sum((["--axis", a] for a in axes), [])) == 0
    rows = json.loads(capsys.readouterr().out)
    assert len(rows) == 5 and [r["rank"] for r in rows] == [1, 2, 3, 4, 5]
    assert all(a["loop_error"] <= b["loop_error"] for a, b in zip(rows, rows[1:], strict=False))
    assert TCPA_KNOWN in [r["design"] for r in rows[:3]]
    best = rows[0]
    assert set(best["metrics"]) >= {"SV", "P_max", "EF", "stroke_work"} and best["energy_per_cycle_J"] > 0
    assert best["uncertainty"]["n_samples"] == 1000 and "SV_interval" not in rows[1]
    lo, hi = best["SV_interval"]
    assert lo < best["metrics"]["SV"] < hi
    assert png.stat().st_size > 20_000


@pytest.mark.parametrize(("argv", "fragment"), [
    (["design", "--preset", "tcpa"], "design needs --target-sv and --target-pmax, or --target-loop"),
    (["design", "--preset", "tcpa", "--target-sv", "5", "--target-pmax", "-1"], "--target-pmax=-1.0 is out of range"),
    (["design", "--preset", "tcpa", "--target-sv", "5", "--target-pmax", "40", "--axis", "I=abc"],
     "--axis 'I=abc' is malformed"),
    (["design", "--preset", "tcpa", "--target-sv", "5", "--target-pmax", "40", "--budget", "0"],
     "budget=0 is out of range"),
])
def test_design_bad_input_is_one_line(capsys, argv, fragment):
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert fragment in err and err.count("\n") == 1


def test_target_loop_csv_errors_name_the_line(tmp_path, capsys):
    bad = tmp_path / "loop.csv"
    bad.write_text("V,P\n" + "".join(f"{50 + k},{k}\n" for k in range(5)) + "55,inf\n" + "56,1\n" * 6)
    assert main(["design", "--preset", "tcpa", "--target-loop", str(bad)]) == 2
    assert "line 7: column P: inf is not a finite number" in capsys.readouterr().err
