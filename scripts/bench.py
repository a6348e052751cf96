"""``ventricle bench``: speed and accuracy of the solvers, measured side by side in one run.

Every timing is the median of several repeats in this process; ratios compare runs made
here and now, never numbers from elsewhere.
"""

from __future__ import annotations

import statistics
import time
from dataclasses import replace
from typing import Any

import numpy as np

from softventricle.models.physics import kernel
from softventricle.models.physics.awk3 import coefficients, initial_state, stack_coefficients
from softventricle.models.physics.metrics import compute_metrics
from softventricle.models.physics.parameters import VentricleParams, get_preset, with_overrides
from softventricle.models.physics.solvers import _cycle_batched, _one, _take, solve_batched, solve_reference


def _random_sets(preset: str, n: int, seed: int, actuator) -> list[VentricleParams]:
    """``n`` seeded sets around a preset: R1, R3, R4, C1, C2 × 0.7–1.3, R2 × 0.5–2, then ``actuator(rng)``."""
    rng = np.random.default_rng(seed)
    base = get_preset(preset)
    h = base.hydraulics
    out = []
    for _ in range(n):
        circuit = {"R1": h.R1 * rng.uniform(0.7, 1.3), "R2": h.R2 * rng.uniform(0.5, 2.0),
                   "R3": h.R3 * rng.uniform(0.7, 1.3), "R4": h.R4 * rng.uniform(0.7, 1.3),
                   "C1": h.C1 * rng.uniform(0.7, 1.3), "C2": h.C2 * rng.uniform(0.7, 1.3)}
        out.append(with_overrides(base, {**circuit, **actuator(rng)}))
    return out


def random_tcpa_sets(n: int, seed: int = 0) -> list[VentricleParams]:
    """``n`` random TCPA parameter sets around the preset (seeded).

    Varied: R1, R2, R3, R4, C1, C2 (±30–50 %), φ_M in 3..8, F_ext in 0–10 N, I in
    0.40–0.47 A. Timing and thermal constants stay shared, as a batch requires.
    """
    return _random_sets("tcpa", n, seed, lambda rng: {
        "phi_M": int(rng.integers(3, 9)), "F_ext": rng.uniform(0.0, 10.0), "I": rng.uniform(0.40, 0.47)})


def random_sea_sets(n: int, seed: int = 0) -> list[VentricleParams]:
    """``n`` random SEA parameter sets around the preset (seeded).

    Varied: R1, R3, R4, C1, C2 (±30 %), R2 (× 0.5–2), φ_M in 0..4, F_ext in 0–10 N, x_ED in
    15–20 mm (Fig. 4b's range), duty 0.9–1 (PWM 232–255, Fig. S5c). Timing stays shared.
    """
    return _random_sets("sea", n, seed, lambda rng: {
        "phi_M": int(rng.integers(0, 5)), "F_ext": rng.uniform(0.0, 10.0), "x_ED": rng.uniform(0.015, 0.02),
        "duty": rng.uniform(0.9, 1.0)})


def _median_time(fn, repeats: int) -> tuple[float, Any]:
    times, out = [], None
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times), out


def run_reduced_bench(n_sets: int = 10_000, n_check: int = 20, repeats: int = 3, seed: int = 0,
                      n_sea: int | None = None) -> dict[str, Any]:
    """Batched (compiled kernel and numpy path) vs reference solver on random TCPA sets, and the SEA.

    The kernel and the numpy path solve the same sets in the same run (medians of ``repeats``;
    the kernel compiled, or loaded from its disk cache, before timing). ``n_sea`` SEA sets
    (default ``n_sets``) are solved once by the kernel.
    """
    batch = random_tcpa_sets(n_sets, seed)
    coeffs = stack_coefficients(batch)
    solve_batched(stack_coefficients(batch[:64]))  # compile (or load) the kernel first
    batched_s, result = _median_time(lambda: solve_batched(coeffs), repeats)
    numpy_s, result_np = _median_time(lambda: solve_batched(coeffs, backend="numpy"), repeats)
    kernel_vs_numpy = max(float(np.max(np.abs(getattr(result, k) - getattr(result_np, k))
                                       / np.maximum(np.abs(getattr(result_np, k)), 1e-9))) for k in KERNEL_KEYS)

    # baseline: one plain RK4 cycle of the whole batch at a 50 ms step, no steady state
    P, V, z = (np.array(a, dtype=float) for a in initial_state(coeffs))
    plain_s, _ = _median_time(lambda: _cycle_batched(coeffs, P, V, z, 0.05, False), repeats)

    rng = np.random.default_rng(seed + 1)
    idx = rng.choice(n_sets, size=min(n_check, n_sets), replace=False)
    ref_times, ref_cycle_times, err_sv, err_p = [], [], [], []
    for i in idx:
        c = coefficients(batch[i])
        t0 = time.perf_counter()
        tr = solve_reference(c)
        dt = time.perf_counter() - t0
        ref_times.append(dt)
        ref_cycle_times.append(dt / (tr.cycles + 1))
        sv, pm = compute_metrics(tr)["SV"], tr.P.max()  # SV where the valves close, as the batch
        err_sv.append(abs(result.SV[i] - sv) / sv)
        err_p.append(abs(result.P_max[i] - pm) / pm)
    ref_set = statistics.median(ref_times)

    n_sea = n_sets if n_sea is None else n_sea
    sea = stack_coefficients(random_sea_sets(n_sea, seed))
    solve_batched(stack_coefficients(random_sea_sets(16, seed)))  # compile (or load) the SEA's kernel
    sea_s, sea_result = _median_time(lambda: solve_batched(sea), 1)
    return {
        "n_sets": n_sets,
        "batched_s_10000": batched_s * 10_000 / n_sets,
        "batched_numpy_s_10000": numpy_s * 10_000 / n_sets,
        "batched_speedup_vs_numpy": numpy_s / batched_s,
        "kernel_vs_numpy_max_rel_diff": kernel_vs_numpy,
        "kernel_threads": kernel.threads(),
        "batched_cycles_max": int(result.cycles),
        "plain_rk4_one_cycle_s": plain_s,
        "batched_vs_plain_one_cycle": batched_s / plain_s,
        "reference_s_per_cycle": statistics.median(ref_cycle_times),
        "reference_s_per_periodic_set": ref_set,
        "speedup": ref_set * n_sets / batched_s,
        "max_rel_err_SV": float(max(err_sv)),
        "max_rel_err_P_max": float(max(err_p)),
        "n_checked": int(len(idx)),
        "n_sea": n_sea,
        "batched_s_10000_sea": sea_s * 10_000 / n_sea,
        "batched_cycles_max_sea": int(sea_result.cycles),
        "goal_batched_s_10000": 0.1,
        "goal_batched_speedup_vs_numpy": 5.0,
        "goal_batched_s_10000_sea": 2.0,
        "goal_max_rel_err": 1e-3,
    }


KERNEL_KEYS = ("SV", "P_max", "EDV", "ESV", "EDP")
"""The batched results the bench compares between the kernel and the numpy path."""


def million_chunks(n_sets: int, chunk: int, seed: int = 0):
    """Batches of TCPA coefficients, ``chunk`` sets each, ``n_sets`` in all (seeded; built as arrays).

    The 10,000 bench sets (:func:`random_tcpa_sets`: actuator and circuit varied) are repeated
    with each copy's R1–R4, C1, C2 scaled again by independent factors (× 0.9–1.1), so every
    set differs; only one chunk is held at a time.
    """
    base = stack_coefficients(random_tcpa_sets(min(n_sets, 10_000), seed))
    rng = np.random.default_rng(seed + 7)
    for lo in range(0, n_sets, chunk):
        m = min(chunk, n_sets - lo)
        idx = (lo + np.arange(m)) % base.size
        c = _take(base, idx)
        yield replace(c, **{k: getattr(c, k) * rng.uniform(0.9, 1.1, m) for k in ("R1", "R2", "R3", "R4", "C1", "C2")})


def run_million(n_sets: int = 1_000_000, chunk: int = 20_000, seed: int = 0, n_check: int = 10) -> dict[str, Any]:
    """``n_sets`` periodic TCPA sets in chunks (bounded memory): wall time, peak memory, accuracy.

    The accuracy is the batched SV and P_max against the reference solver on ``n_check`` sets
    of the first chunk. ``ventricle bench --million`` prints it.
    """
    import resource

    solve_batched(stack_coefficients(random_tcpa_sets(64, seed)))  # compile (or load) the kernel first
    t0 = time.perf_counter()
    sv_sum, worst_err, cycles, first = 0.0, 0.0, 0, None
    for c in million_chunks(n_sets, chunk, seed):
        r = solve_batched(c)
        sv_sum += float(np.sum(r.SV))
        worst_err = max(worst_err, float(np.max(r.periodic_error)))
        cycles = max(cycles, r.cycles)
        if first is None:
            first = (c, r)
    wall = time.perf_counter() - t0
    c, r = first
    err_sv, err_p = [], []
    for i in np.linspace(0, c.size - 1, n_check).astype(int):
        tr = solve_reference(_one(c, int(i)))
        err_sv.append(abs(r.SV[i] - compute_metrics(tr)["SV"]) / compute_metrics(tr)["SV"])
        err_p.append(abs(r.P_max[i] - tr.P.max()) / tr.P.max())
    return {
        "million_n_sets": n_sets,
        "million_chunk": chunk,
        "million_wall_s": wall,
        "million_sets_per_s": n_sets / wall,
        "million_peak_rss_MiB": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0,
        "million_mean_SV_mL": sv_sum / n_sets,
        "million_cycles_max": cycles,
        "million_periodic_error_max": worst_err,
        "million_max_rel_err_SV": float(max(err_sv)),
        "million_max_rel_err_P_max": float(max(err_p)),
        "kernel_threads": kernel.threads(),
        "goal_million_wall_s": 60.0,
    }


def format_million(r: dict[str, Any]) -> str:
    """Human-readable lines of :func:`run_million`."""
    return (f"{r['million_n_sets']:,} periodic TCPA sets in chunks of {r['million_chunk']:,}: "
            f"{r['million_wall_s']:.1f} s ({r['million_sets_per_s']:,.0f} sets/s, "
            f"goal ≤ {r['goal_million_wall_s']:g} s), "
            f"peak RSS {r['million_peak_rss_MiB']:.0f} MiB, {r['kernel_threads']} thread(s)\n"
            f"  max rel. error SV / P_max against the reference: {r['million_max_rel_err_SV']:.2e} / "
            f"{r['million_max_rel_err_P_max']:.2e}")


def run_bench(quick: bool = False) -> dict[str, Any]:
    """All benchmarks, each part measured on its own.

    The reduced-order solvers, the rigid-body model, the environments, and last the design
    search: its Dask cluster's processes (shut down and waited for before it returns) would
    otherwise load the parts after it as they exit.
    """
    out: dict[str, Any] = run_reduced_bench(n_sets=1000 if quick else 10_000, n_check=5 if quick else 50,
                                            repeats=1 if quick else 3)
    from softventricle.scripts.design_cli import run_design_bench
    from softventricle.scripts.env_bench import run_env_bench
    from softventricle.scripts.rigid_cli import run_rigid_bench

    out.update(run_rigid_bench())
    out.update(run_env_bench(steps=300 if quick else 600))
    # last: the design part starts a Dask cluster (worker processes); nothing is measured after it
    out.update(run_design_bench(quick=quick))
    return out


def format_bench(r: dict[str, Any]) -> str:
    """Human-readable table of :func:`run_bench` results."""
    lines = [
        f"reduced-order AWK3 (TCPA, random parameter sets, kernel on {r['kernel_threads']} thread(s))",
        f"  batched solver, 10,000 periodic cycles  {r['batched_s_10000']:.3f} s   "
        f"(goal ≤ {r['goal_batched_s_10000']} s)"
        + ("" if r["n_sets"] == 10_000 else f"  [scaled from {r['n_sets']} sets: small batches cost more per set]"),
        f"  numpy path, same sets, same run         {r['batched_numpy_s_10000']:.3f} s   "
        f"(kernel {r['batched_speedup_vs_numpy']:.1f}x faster, goal ≥ {r['goal_batched_speedup_vs_numpy']:g}; "
        f"results differ by ≤ {r['kernel_vs_numpy_max_rel_diff']:.1e} relative)",
        f"  SEA, 10,000 periodic cycles             {r['batched_s_10000_sea']:.3f} s   "
        f"(goal ≤ {r['goal_batched_s_10000_sea']} s; {r['batched_cycles_max_sea']} cycles at most)"
        + ("" if r["n_sea"] == 10_000 else f"  [scaled from {r['n_sea']} sets]"),
        f"  plain RK4, one cycle of the batch, 50 ms {r['plain_rk4_one_cycle_s']:.3f} s   "
        f"(batched/plain {r['batched_vs_plain_one_cycle']:.2f}x)",
        f"  reference solver per cycle              {r['reference_s_per_cycle'] * 1e3:.1f} ms",
        f"  reference solver per periodic set       {r['reference_s_per_periodic_set'] * 1e3:.1f} ms",
        f"  speedup batched vs reference            {r['speedup']:.0f}x",
        f"  max rel. error SV / P_max ({r['n_checked']} sets)   "
        f"{r['max_rel_err_SV']:.2e} / {r['max_rel_err_P_max']:.2e}"
        f"   (goal ≤ {r['goal_max_rel_err']:g})",
    ]
    if "design_evals_per_s_inprocess" in r:
        from softventricle.scripts.design_cli import format_bench as format_design

        lines.append(format_design(r))
    if "rigid_realtime_factor" in r:
        from softventricle.scripts.rigid_cli import format_bench as format_rigid

        lines.append(format_rigid(r))
    if "env_overhead_rigid" in r:
        from softventricle.scripts.env_bench import format_env_bench

        lines.append(format_env_bench(r))
    return "\n".join(lines)
