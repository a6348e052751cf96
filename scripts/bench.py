"""``ventricle bench``: speed and accuracy of the solvers, measured side by side in one run.

Every timing is the median of several repeats in this process; ratios compare runs made
here and now, never numbers from elsewhere.
"""

from __future__ import annotations

import statistics
import time
from typing import Any

import numpy as np

from softventricle.models.physics.awk3 import coefficients, initial_state, stack_coefficients
from softventricle.models.physics.metrics import compute_metrics
from softventricle.models.physics.parameters import VentricleParams, get_preset, with_overrides
from softventricle.models.physics.solvers import _cycle_batched, solve_batched, solve_reference


def random_tcpa_sets(n: int, seed: int = 0) -> list[VentricleParams]:
    """``n`` random TCPA parameter sets around the preset (seeded).

    Varied: R1, R2, R3, R4, C1, C2 (±30–50 %), φ_M in 3..8, F_ext in 0–10 N, I in
    0.40–0.47 A. Timing and thermal constants stay shared, as a batch requires.
    """
    rng = np.random.default_rng(seed)
    base = get_preset("tcpa")
    h = base.hydraulics
    out = []
    for _ in range(n):
        out.append(with_overrides(base, {
            "R1": h.R1 * rng.uniform(0.7, 1.3), "R2": h.R2 * rng.uniform(0.5, 2.0),
            "R3": h.R3 * rng.uniform(0.7, 1.3), "R4": h.R4 * rng.uniform(0.7, 1.3),
            "C1": h.C1 * rng.uniform(0.7, 1.3), "C2": h.C2 * rng.uniform(0.7, 1.3),
            "phi_M": int(rng.integers(3, 9)), "F_ext": rng.uniform(0.0, 10.0), "I": rng.uniform(0.40, 0.47),
        }))
    return out


def random_sea_sets(n: int, seed: int = 0) -> list[VentricleParams]:
    """``n`` random SEA parameter sets around the preset (seeded).

    Varied: R1, R3, R4, C1, C2 (±30 %), R2 (× 0.5–2), φ_M in 0..4, F_ext in 0–10 N, x_ED in
    15–20 mm (Fig. 4b's range), duty 0.9–1 (PWM 232–255, Fig. S5c). Timing stays shared.
    """
    rng = np.random.default_rng(seed)
    base = get_preset("sea")
    h = base.hydraulics
    out = []
    for _ in range(n):
        out.append(with_overrides(base, {
            "R1": h.R1 * rng.uniform(0.7, 1.3), "R2": h.R2 * rng.uniform(0.5, 2.0),
            "R3": h.R3 * rng.uniform(0.7, 1.3), "R4": h.R4 * rng.uniform(0.7, 1.3),
            "C1": h.C1 * rng.uniform(0.7, 1.3), "C2": h.C2 * rng.uniform(0.7, 1.3),
            "phi_M": int(rng.integers(0, 5)), "F_ext": rng.uniform(0.0, 10.0), "x_ED": rng.uniform(0.015, 0.02),
            "duty": rng.uniform(0.9, 1.0),
        }))
    return out


def _median_time(fn, repeats: int) -> tuple[float, Any]:
    times, out = [], None
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times), out


def run_reduced_bench(n_sets: int = 10_000, n_check: int = 20, repeats: int = 3, seed: int = 0) -> dict[str, Any]:
    """Batched vs reference solver on random TCPA sets; see the module docstring."""
    batch = random_tcpa_sets(n_sets, seed)
    coeffs = stack_coefficients(batch)
    batched_s, result = _median_time(lambda: solve_batched(coeffs), repeats)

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
    return {
        "n_sets": n_sets,
        "batched_s_10000": batched_s * 10_000 / n_sets,
        "batched_cycles_max": int(result.cycles),
        "plain_rk4_one_cycle_s": plain_s,
        "batched_vs_plain_one_cycle": batched_s / plain_s,
        "reference_s_per_cycle": statistics.median(ref_cycle_times),
        "reference_s_per_periodic_set": ref_set,
        "speedup": ref_set * n_sets / batched_s,
        "max_rel_err_SV": float(max(err_sv)),
        "max_rel_err_P_max": float(max(err_p)),
        "n_checked": int(len(idx)),
        "goal_batched_s_10000": 0.5,
        "goal_max_rel_err": 1e-3,
    }


def run_bench(quick: bool = False) -> dict[str, Any]:
    """All benchmarks: reduced-order solvers, design search throughput, and the rigid-body model."""
    out: dict[str, Any] = run_reduced_bench(n_sets=1000 if quick else 10_000, n_check=5 if quick else 50,
                                            repeats=1 if quick else 3)
    from softventricle.scripts.design_cli import run_design_bench
    from softventricle.scripts.rigid_cli import run_rigid_bench

    out.update(run_design_bench(quick=quick))
    out.update(run_rigid_bench())
    from softventricle.scripts.env_bench import run_env_bench

    out.update(run_env_bench(steps=300 if quick else 600))
    return out


def format_bench(r: dict[str, Any]) -> str:
    """Human-readable table of :func:`run_bench` results."""
    lines = [
        "reduced-order AWK3 (TCPA, random parameter sets, one core)",
        f"  batched solver, 10,000 periodic cycles  {r['batched_s_10000']:.3f} s   "
        f"(goal ≤ {r['goal_batched_s_10000']} s)"
        + ("" if r["n_sets"] == 10_000 else f"  [scaled from {r['n_sets']} sets: small batches cost more per set]"),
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
