"""The compiled batched kernel: the numpy path's numbers, from the numpy path's formulas."""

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
