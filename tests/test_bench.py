"""The benchmark runs and measures what it says (timing goals are checked by `ventricle bench`)."""

import pytest

from softventricle.scripts.bench import format_bench, run_reduced_bench


def test_reduced_bench_keys_and_accuracy():
    r = run_reduced_bench(n_sets=200, n_check=3, repeats=1)
    for key in ("batched_s_10000", "reference_s_per_cycle", "speedup", "max_rel_err_SV", "max_rel_err_P_max"):
        assert key in r and r[key] >= 0
    assert r["max_rel_err_SV"] < 1e-3 and r["max_rel_err_P_max"] < 1e-3
    assert r["speedup"] > 1
    assert "batched solver" in format_bench(r)


@pytest.mark.slow
def test_design_bench_measures_both_executors_side_by_side():
    from softventricle.scripts.design_cli import format_bench as format_design
    from softventricle.scripts.design_cli import run_design_bench

    r = run_design_bench(quick=True, repeats=1)
    assert r["design_evals_per_s_inprocess"] > 0 and r["design_evals_per_s_dask_local"] > 0
    assert r["design_dask_equals_inprocess"] is True
    assert "Dask LocalCluster" in format_design(r)
