"""Design evaluation in bulk: the array-built designs and the streamed search equal the per-design path."""

import dataclasses

import numpy as np
import pytest

from softventricle.models.design import design as D
from softventricle.models.design.scaleout import EvalOptions, TargetLoop, evaluate_sets
from softventricle.models.physics.awk3 import coefficients, stack_coefficients
from softventricle.models.physics.parameters import get_preset, with_overrides
from softventricle.models.physics.simulate import simulate

# in-range and out-of-range values alike: I = 0.7 A melts S-0.47-0.75, F_ext = 12 N defeats few
# muscles (Eq. 22), phi_M = 0 is no TCPA, R2 = -1 no resistance, x_ED = 0.03 m the SEA's whole travel
TCPA_AXES = {"tcpa_type": ["S-0.47-0.75", "S-0.47-1.5", "H-0.47-0.32"], "phi_M": [0, 1, 4, 8, 10],
             "I": [0.40, 0.425, 0.45, 0.7], "F_ext": [0.0, 2.5, 7.5, 12.0], "R2": [-1.0, 1.5, 2.5]}
SEA_AXES = {"k_s": [2000.0, 4000.0], "phi_M": [0, 3], "x_ED": [0.015, 0.02, 0.03], "duty": [0.8, 1.0, 1.2],
            "F_ext": [0.0, 5.0]}


def _per_design(base, axes):
    """Today's path: one ``with_overrides`` per design, the rejected ones counted."""
    grid = D.DesignGrid(base, axes)
    ok, sets = [], []
    for k in range(grid.size):
        try:
            p = with_overrides(base, grid.design(k))
            coefficients(p)
        except ValueError:
            continue
        ok.append(k)
        sets.append(p)
    return grid, np.array(ok), sets


@pytest.mark.parametrize(("preset", "axes"), [("tcpa", TCPA_AXES), ("sea", SEA_AXES)])
def test_bulk_designs_equal_the_per_design_path(preset, axes):
    """Feasibility and every coefficient of every design, built as arrays, equal ``with_overrides``'."""
    base = get_preset(preset)
    grid, ok, sets = _per_design(base, axes)
    assert 0 < ok.size < grid.size  # some designs are refused, some are not
    plan = D.bulk_plan(grid)
    flat = np.arange(grid.size)
    c, mask, energy = plan.build(flat)
    np.testing.assert_array_equal(np.flatnonzero(mask), ok)
    ref = stack_coefficients(sets)
    for f in dataclasses.fields(ref):
        a, b = getattr(c, f.name), getattr(ref, f.name)
        if isinstance(b, np.ndarray):
            np.testing.assert_allclose(a, b, rtol=1e-15, atol=0, err_msg=f.name)
        else:
            assert a == b, f.name
    if preset == "tcpa":
        np.testing.assert_allclose(energy, [D.energy_per_cycle_J(p) for p in sets], rtol=1e-15)


def _todays_search(base, target, axes):
    """The per-design search: every design traced, metrics and loop error per trace, stable ranking."""
    grid, ok, sets = _per_design(base, axes)
    values = evaluate_sets(sets, EvalOptions(record=True, target=target.loop))
    err = D.loop_errors(values, target)
    energy = np.array([D.energy_per_cycle_J(p, float(values["z_max"][i])) for i, p in enumerate(sets)])
    order = np.argsort(err, kind="stable")
    return [{"design": grid.design(ok[i]), "loop_error": float(err[i]), "energy": float(energy[i]),
             "metrics": {k: float(values[k][i]) for k in ("EDV", "ESV", "SV", "EF", "EDP", "ESP", "P_max",
                                                           "stroke_work")}} for i in order]


@pytest.mark.parametrize("loop", [False, True], ids=["sv-pmax", "loop"])
@pytest.mark.parametrize("bulk", [True, False], ids=["bulk", "per-design"])
def test_search_reports_the_designs_and_metrics_of_the_per_design_path(loop, bulk):
    """Same designs, same metrics: with a loop target every design is traced; without, only the best."""
    base = get_preset("tcpa")
    axes = {"tcpa_type": ["S-0.47-0.75", "S-0.47-1.5"], "phi_M": [1, 4, 8], "I": [0.40, 0.425, 0.7],
            "F_ext": [2.5, 7.5, 12.0]}
    known = with_overrides(base, {"tcpa_type": "S-0.47-1.5", "phi_M": 8, "I": 0.425, "F_ext": 7.5})
    tr = simulate(known).trace
    target = D.make_target(None, None, TargetLoop.from_curve(tr.V, tr.P)) if loop else D.make_target(9.0, 37.0, None)
    today = _todays_search(base, target, axes)
    result = D.search(base, target, axes, keep=8, bulk=bulk, chunk_size=32)
    assert result.traced == loop
    assert result.n_evaluated == len(today) and result.n_evaluated + result.n_infeasible == result.n_grid
    assert [r["design"] for r in result.rows] == [r["design"] for r in today[:8]]
    for got, want in zip(result.rows, today, strict=False):
        assert got["loop_error"] == pytest.approx(want["loop_error"], rel=1e-12, abs=1e-15)
        assert got["energy_per_cycle_J"] == pytest.approx(want["energy"], rel=1e-14)
        for k, v in want["metrics"].items():
            assert got["metrics"][k] == pytest.approx(v, rel=1e-12, abs=1e-12), k


def test_the_pareto_front_and_the_scatter_are_those_of_all_designs(monkeypatch):
    """Streamed in chunks of 7, the front is the front of every design, and the scatter is thinned."""
    monkeypatch.setattr(D, "PLOT_POINTS", 20)
    base = get_preset("tcpa")
    axes = {"phi_M": [1, 4, 6, 8, 10], "I": [0.40, 0.45], "F_ext": [0.0, 2.5, 7.5, 12.0]}
    target = D.make_target(9.0, 37.0, None)
    result = D.search(base, target, axes, keep=3, chunk_size=7)
    whole = D.search(base, target, axes, keep=1000)
    assert len(result.rows) == 3 and len(whole.rows) == whole.n_evaluated
    err = np.array([r["loop_error"] for r in whole.rows])
    energy = np.array([r["energy_per_cycle_J"] for r in whole.rows])
    front = D.pareto_front(err, energy)
    # the streamed front ranks on the batched solver's SV and P_max; the whole rows on the traces'
    assert result.front[0].size == front.sum()
    np.testing.assert_allclose(np.sort(result.front[1]), np.sort(energy[front]), rtol=1e-14)
    assert result.scatter[0].size <= 20


def test_a_large_budget_refines_the_default_grid_up_to_the_budget():
    coarse = D.default_axes("tcpa")
    assert D.design_axes("tcpa", 2000) == coarse
    fine = D.design_axes("tcpa", 1_000_000)
    size = int(np.prod([len(v) for v in fine.values()]))
    assert 900_000 < size <= 1_000_000
    for name in ("I", "F_ext"):
        assert set(coarse[name]) <= set(fine[name]) and fine[name][0] == coarse[name][0]
    assert D.design_axes("tcpa", 1_000_000, {"I": [0.45]})["I"] == [0.45]  # a given axis stays as given


@pytest.mark.parametrize(("kw", "fragment"), [
    ({"budget": 0}, "budget=0 is out of range: must be a whole number in [1, 10000000]"),
    ({"budget": 10_000_001}, "budget=10000001 is out of range"),
    ({"chunk_size": 0}, "chunk_size=0 is out of range: must be a whole number in [1, 20000]"),
    ({"chunk_size": 20_001}, "chunk_size=20001 is out of range"),
])
def test_search_refuses_a_budget_or_chunk_size_out_of_range(kw, fragment):
    with pytest.raises(ValueError) as err:
        D.search(get_preset("tcpa"), D.make_target(9.0, 37.0, None), **kw)
    assert fragment in str(err.value)
