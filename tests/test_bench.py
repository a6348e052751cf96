"""The benchmark runs and measures what it says (timing goals are checked by `ventricle bench`, not here)."""

import math

import numpy as np
import pytest

from softventricle.models.physics.parameters import get_preset
from softventricle.scripts.bench import format_bench, random_tcpa_sets, run_reduced_bench


def test_random_sets_are_seeded_and_span_the_documented_ranges():
    a, b, c = random_tcpa_sets(300, seed=0), random_tcpa_sets(300, seed=0), random_tcpa_sets(300, seed=1)
    assert a == b and a != c
    base = get_preset("tcpa")
    r2 = np.array([p.get("R2") / base.get("R2") for p in a])
    assert 0.5 <= r2.min() < 0.6 and 1.9 < r2.max() <= 2.0  # R2 × 0.5–2
    assert {p.get("phi_M") for p in a} == set(range(3, 9))
    current = np.array([p.get("I") for p in a])
    assert 0.40 <= current.min() and current.max() <= 0.47
    # a batch shares its timing: only the circuit and the actuator vary
    assert {(p.protocol, p.get("tau_h"), p.get("tau_c")) for p in a} == {(base.protocol, base.get("tau_h"),
                                                                         base.get("tau_c"))}


def test_reduced_bench_measures_every_key_and_its_accuracy_holds():
    r = run_reduced_bench(n_sets=200, n_check=3, repeats=1, n_sea=16)
    for key in ("batched_s_10000", "plain_rk4_one_cycle_s", "reference_s_per_cycle", "reference_s_per_periodic_set",
                "batched_numpy_s_10000", "batched_speedup_vs_numpy", "batched_s_10000_sea"):
        assert math.isfinite(r[key]) and r[key] > 0, key  # a skipped measurement would read 0 or nan
    # the kernel and the numpy path on the same sets: the same results
    assert r["kernel_vs_numpy_max_rel_diff"] <= 1e-12 and r["n_sea"] == 16
    assert r["n_checked"] == 3 and r["batched_cycles_max"] >= 2
    # the batched solver against the reference on the checked sets: the accuracy the bench reports
    assert 0 < r["max_rel_err_SV"] < r["goal_max_rel_err"] and 0 < r["max_rel_err_P_max"] < r["goal_max_rel_err"]
    text = format_bench(r)
    assert f"{r['speedup']:.0f}x" in text and f"{r['max_rel_err_SV']:.2e}" in text
    assert "[scaled from 200 sets" in text and "[scaled from 16 sets]" in text


def test_million_chunks_are_distinct_seeded_batches_of_bounded_size():
    from softventricle.scripts.bench import million_chunks

    a = list(million_chunks(250, 100, seed=0))
    b = list(million_chunks(250, 100, seed=0))
    assert [c.size for c in a] == [100, 100, 50]
    assert all(np.array_equal(x.R2, y.R2) for x, y in zip(a, b, strict=True))
    r2 = np.concatenate([c.R2 for c in a])
    assert np.unique(r2).size == 250  # every set differs


@pytest.mark.slow
def test_design_bench_measures_both_executors_side_by_side():
    from softventricle.scripts.design_cli import format_bench as format_design
    from softventricle.scripts.design_cli import run_design_bench

    r = run_design_bench(quick=True, repeats=1)
    assert r["design_evals_per_s_inprocess"] > 0 and r["design_evals_per_s_dask_local"] > 0
    assert r["design_evals_per_s_inprocess_one_thread"] > 0
    # the scaling is against one core; the other ratio against the default in-process run
    assert r["design_dask_local_speedup"] == pytest.approx(r["design_evals_per_s_dask_local"]
                                                           / r["design_evals_per_s_inprocess_one_thread"])
    assert r["design_dask_vs_inprocess_threaded"] == pytest.approx(r["design_evals_per_s_dask_local"]
                                                                   / r["design_evals_per_s_inprocess"])
    assert r["design_dask_equals_inprocess"] is True
    assert "Dask LocalCluster" in format_design(r)
