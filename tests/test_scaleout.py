"""Chunked batched solves: grouping, loop distance, and a Dask LocalCluster giving identical results."""

import numpy as np
import pytest

from softventricle.models.design.scaleout import EvalOptions, TargetLoop, evaluate_sets, loop_shape_error
from softventricle.models.physics.parameters import get_preset, with_overrides
from softventricle.models.physics.simulate import simulate


def _sets():
    tcpa, sea = get_preset("tcpa"), get_preset("sea")
    out = [with_overrides(tcpa, {"phi_M": n, "I": 0.4 + 0.01 * (n % 5)}) for n in range(2, 12)]
    out += [with_overrides(sea, {"x_ED": x}) for x in (0.015, 0.0175, 0.02)]
    out.insert(3, with_overrides(tcpa, {"t_cycle": 20.0}))  # a different timing: its own batch
    return out


@pytest.mark.slow  # starts a Dask LocalCluster (worker processes)
def test_dask_local_cluster_equals_in_process_exactly():
    distributed = pytest.importorskip("distributed")
    sets = _sets()
    tr = simulate(get_preset("tcpa")).trace
    opts = EvalOptions(target=TargetLoop.from_curve(tr.V, tr.P), grid=20)
    here = evaluate_sets(sets, opts, chunk_size=4)
    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=True, dashboard_address=None) as cl, \
            distributed.Client(cl) as client:
        there = evaluate_sets(sets, opts, scheduler=client, chunk_size=4)
    assert set(here) == set(there)
    for k in here:
        np.testing.assert_array_equal(here[k], there[k], err_msg=k)


@pytest.mark.slow  # 14 batched solves, four of them alone
def test_groups_and_chunks_do_not_change_a_set_s_result_beyond_the_step():
    sets = _sets()
    together = evaluate_sets(sets, EvalOptions(record=False), chunk_size=3)
    for i in (0, 3, 11, 13):
        alone = evaluate_sets([sets[i]], EvalOptions(record=False))
        # a batch shares its step, capped by its stiffest set: results agree to the solver's accuracy
        assert together["SV"][i] == pytest.approx(alone["SV"][0], rel=2e-3)
    short = with_overrides(get_preset("tcpa"), {"t_cycle": 20.0})
    assert together["EDV"][3] == pytest.approx(simulate(short).metrics["EDV"], rel=1e-3)


def test_loop_shape_error_is_a_distance_in_scaled_units():
    tr = simulate(get_preset("sea")).trace
    target = TargetLoop.from_curve(tr.V, tr.P)
    assert loop_shape_error(tr.V, tr.P, target) < 1e-3
    # the same loop moved by a tenth of the stroke volume: a distance of 0.1 (up to the corners)
    shifted = loop_shape_error(tr.V + 0.1 * target.V_scale, tr.P, target)
    assert 0.04 < shifted <= 0.1 + 1e-9
    assert loop_shape_error(tr.V, tr.P + 0.2 * target.P_scale, target) > shifted


@pytest.mark.slow  # two `ventricle design` runs, one on a Dask LocalCluster
def test_design_cli_on_a_scheduler_address_prints_the_in_process_ranking(capsys):
    import json

    distributed = pytest.importorskip("distributed")
    from softventricle.scripts.cli import main

    argv = ["design", "--preset", "sea", "--target-sv", "5", "--target-pmax", "48", "--json", "--quiet",
            "--axis", "k_s=2000,3000", "--axis", "phi_M=0,2", "--axis", "x_ED=0.015,0.02", "--axis", "duty=1",
            "--uncertain", "k_c=5%", "--samples", "100", "--uncertainty-top", "1", "--chunk-size", "25"]
    assert main(argv) == 0
    here = json.loads(capsys.readouterr().out)
    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=True, dashboard_address=None) as cl:
        assert main(argv + ["--scheduler", cl.scheduler_address]) == 0
    assert json.loads(capsys.readouterr().out) == here
