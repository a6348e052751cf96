"""The compiled batched kernel: the numpy path's numbers, from the numpy path's formulas."""

import warnings

import numpy as np
import pytest

from softventricle.models.physics import actuation, awk3, kernel, solvers, stepping
from softventricle.models.physics.awk3 import stack_coefficients
from softventricle.models.physics.parameters import with_overrides
from softventricle.scripts.bench import random_sea_sets, random_tcpa_sets

KEYS = ("SV", "P_max", "EDV", "ESV", "EDP")


def _assert_equal_results(sets, rel=1e-12):
    c = stack_coefficients(sets)
    fast = solvers.solve_batched(c, backend="numba")
    ref = solvers.solve_batched(c, backend="numpy")
    for key in KEYS:
        a, b = getattr(fast, key), getattr(ref, key)
        scale = np.maximum(np.abs(b), 1e-9)  # SV is 0 where a set ejects nothing
        assert np.all(np.abs(a - b) <= rel * scale), (key, float(np.max(np.abs(a - b) / scale)))
    np.testing.assert_array_equal(fast.periodic_error <= 1e-4, ref.periodic_error <= 1e-4)
    assert fast.cycles == ref.cycles
    return fast


def test_kernel_equals_numpy_on_the_tcpa_bench_sets():
    r = _assert_equal_results(random_tcpa_sets(2000, seed=0))
    assert np.all(r.SV > 0)  # the comparison covers ejecting loops, all four phases


def test_kernel_equals_numpy_on_the_tcpa_thermal_drive():
    _assert_equal_results([with_overrides(p, {"drive": "thermal"}) for p in random_tcpa_sets(200, seed=3)])


def test_kernel_equals_numpy_on_sea_bench_sets():
    # the SEA's numpy path is slow (a 6 ms step for ~30 cycles); a few of the bench sets, with
    # the sets that eject nothing (the top-up path) and the release split among them
    _assert_equal_results(random_sea_sets(12, seed=0))


@pytest.mark.slow
def test_kernel_equals_numpy_on_more_sea_bench_sets():
    _assert_equal_results(random_sea_sets(150, seed=1))


def test_kernel_equals_numpy_when_recording_traces():
    c = stack_coefficients(random_tcpa_sets(20, seed=5))
    fast = solvers.solve_batched(c, backend="numba", record=True)
    ref = solvers.solve_batched(c, backend="numpy", record=True)
    for a, b in zip(fast.traces, ref.traces, strict=True):
        np.testing.assert_allclose(a.P, b.P, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(a.V, b.V, rtol=1e-12, atol=1e-12)


def test_the_kernel_on_one_thread_gives_what_it_gives_on_every_thread():
    """The sets are independent within a segment: the chunking over threads changes nothing, bit
    for bit (thread_limit is the bench's one-core baseline)."""
    c = stack_coefficients(random_tcpa_sets(3000, seed=7))
    every = solvers.solve_batched(c)
    with kernel.thread_limit(1):
        assert kernel.threads() == 1
        one = solvers.solve_batched(c)
    assert kernel.threads() >= 1
    for key in KEYS:
        np.testing.assert_array_equal(getattr(one, key), getattr(every, key))
    with pytest.raises(ValueError, match="n=0 is out of range"):
        with kernel.thread_limit(0):
            pass


def test_a_bad_backend_is_refused_naming_it_and_the_valid_ones():
    c = stack_coefficients(random_tcpa_sets(2))
    with pytest.raises(ValueError, match=r"backend='cuda' is not valid; valid: numba, numpy"):
        solvers.solve_batched(c, backend="cuda")


def test_the_kernel_compiles_the_formula_functions_own_source():
    # each formula once: the kernel's right-hand side is awk3's and actuation's bytecode
    for func in (awk3.hydraulic_rates_systole, awk3.hydraulic_rates_diastole, awk3.sea_drive_systole,
                 awk3.sea_drive_diastole, awk3.thermal_drive_systole, awk3.thermal_drive_diastole,
                 awk3.template_compression, awk3.sea_end_stop, stepping.rk4_step, stepping.parabola_peak,
                 actuation.sea_compression_from_position):
        assert kernel.jit_formula(func).py_func.__code__ is func.__code__
    # and a compiled formula gives the python one's numbers
    c = awk3.coefficients(random_sea_sets(1)[0])
    col = kernel.pack(awk3.stack_coefficients(random_sea_sets(1)))[:, 0]
    sc = kernel.SetCoefficients(*col)
    for z in (0.0, 0.004, 0.5):
        assert kernel.jit_formula(awk3.sea_drive_systole)(z, sc, True) == pytest.approx(
            tuple(float(v) for v in awk3.sea_drive_systole(z, c, True)), rel=1e-15)


def test_the_cache_folder_falls_back_when_one_is_not_writable(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("")
    env = {"NUMBA_CACHE_DIR": str(blocker / "cache"), "HOME": str(tmp_path / "home")}
    assert kernel.cache_root(env) == tmp_path / "home" / ".cache" / "softventricle"
    env = {"NUMBA_CACHE_DIR": str(blocker / "cache"), "XDG_CACHE_HOME": str(blocker / "xdg")}
    root = kernel.cache_root(env)
    assert root is not None and root.name.startswith("softventricle-")  # the temporary folder


def test_the_cache_is_keyed_by_the_formula_sources():
    assert kernel.CACHE_DIR is None or kernel.CACHE_DIR.name == f"kernel-{kernel.formula_hash()}"


def test_simulate_batch_gives_each_set_what_simulate_gives_it():
    from softventricle.models.physics.simulate import simulate, simulate_batch

    sets = random_tcpa_sets(3, seed=9)
    together = simulate_batch(sets)  # one solve; the batch's step is its stiffest set's
    for p, many in zip(sets, together, strict=True):
        one, alone = simulate(p, solver="batched"), simulate_batch([p])[0]
        for key in ("SV", "P_max", "EDV", "ESV", "EDP"):
            assert alone.metrics[key] == one.metrics[key], key
            assert many.metrics[key] == pytest.approx(one.metrics[key], rel=1e-3, abs=1e-3), key


def _shut_valve_cycles(backend):
    """One shut-valve cycle of bench set 91 of random_sea_sets(500) from 41 start pressures."""
    n = 41
    c = stack_coefficients([random_sea_sets(92, seed=0)[91]] * n)
    P0 = np.linspace(5.16, 5.45, n)
    P1, _, _, _, _, _, P_min, _ = solvers._cycle_batched(
        solvers.closed_valves(c), P0.copy(), np.full(n, 52.0), np.zeros(n), solvers.batched_step(c, 0.1), False,
        stages=True, backend=backend)
    return P0, P1, P_min


@pytest.mark.parametrize("backend", solvers.BACKENDS)
def test_the_sea_shut_valve_cycle_is_smooth_in_its_start_pressure(backend):
    # issue 18: an RK4 stage on the E7 release's end took the switch's one side or the other by
    # the rounding of tau and x_act, so the shut-valve cycle's lowest pressure (the top-up's
    # estimate) jumped by 0.29 mmHg between starts 0.008 mmHg apart; each part now sees its side
    P0, P1, P_min = _shut_valve_cycles(backend)
    dP0 = np.diff(P0)
    assert np.all(np.abs(np.diff(P_min)) <= 1.01 * dP0)
    assert np.all(np.abs(np.diff(P1)) <= dP0)  # the shut-valve cycle contracts


def test_the_sea_bench_sets_reach_their_periodic_state_within_a_few_cycles():
    # with the release's end one-sided the top-up no longer cycles between two volumes: the sets
    # that eject nothing converge as fast as the others (before: 110 cycles, a set at the cap)
    c = stack_coefficients(random_sea_sets(500, seed=0))
    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)
        r = solvers.solve_batched(c)
    assert r.cycles <= 8
    assert np.all(r.periodic_error < 1e-4)
