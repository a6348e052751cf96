"""The environments' part of ``ventricle bench``: env steps per second, side by side in one run."""

from __future__ import annotations

import statistics
import time
from typing import Any

import numpy as np


def _rate(fn, steps: int, repeats: int) -> float:
    """Median steps per second of ``fn(steps)`` over ``repeats`` runs."""
    rates = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn(steps)
        rates.append(steps / (time.perf_counter() - t0))
    return statistics.median(rates)


def run_env_bench(steps: int = 600, n_vec: int = 1024, repeats: int = 3, preset: str = "tcpa") -> dict[str, Any]:
    """Env throughput and overhead, measured interleaved in this process (medians).

    Keys: ``env_steps_per_s_rigid`` and ``env_steps_per_s_reduced`` (the unwrapped
    ``VentricleEnv``, 0.1 s control step), ``bare_sim_steps_per_s_rigid`` (the coupled
    rigid simulator stepped through the same control steps with the same actions, no env),
    ``env_overhead_rigid`` (their time ratio, goal ≤ 1.3), ``vec_env_steps_per_s_reduced``
    (sub-env steps per second of the native vector env at N = ``n_vec``) and
    ``vec_vs_single_reduced`` (its ratio to the single reduced env, goal ≥ 20).
    """
    from softventricle.envs.vector_env import VectorVentricleEnv
    from softventricle.envs.ventricle_env import VentricleEnv

    rng = np.random.default_rng(0)
    actions = rng.uniform(-1.0, 1.0, size=(steps, 1)).astype(np.float32)
    rigid = VentricleEnv(preset=preset, backend="rigid")
    reduced = VentricleEnv(preset=preset, backend="reduced")
    bare = VentricleEnv(preset=preset, backend="rigid").physics
    native = [rigid.native_action(a) for a in actions]
    vec = VectorVentricleEnv(num_envs=n_vec, preset=preset)
    vec_actions = rng.uniform(-1.0, 1.0, size=(n_vec, 1)).astype(np.float32)

    def run_env(env):
        def go(n):
            env.reset(seed=0)
            for k in range(n):
                env.step(actions[k % steps])
        return go

    def run_bare(n):
        bare.reset()
        for k in range(n):
            bare.step(native[k % steps])

    vec_steps = max(10, steps // 10)

    def run_vec(n):
        vec.reset(seed=0)
        for _ in range(n):
            vec.step(vec_actions)

    env_rigid, sim_rigid, env_red, vec_rate = [], [], [], []
    for _ in range(repeats):  # interleaved, so that the machine's load falls on all alike
        env_rigid.append(_rate(run_env(rigid), steps, 1))
        sim_rigid.append(_rate(run_bare, steps, 1))
        env_red.append(_rate(run_env(reduced), steps, 1))
        vec_rate.append(_rate(run_vec, vec_steps, 1) * n_vec)
    med = statistics.median
    out = {
        "env_bench_preset": preset,
        "env_bench_steps": steps,
        "env_steps_per_s_rigid": med(env_rigid),
        "bare_sim_steps_per_s_rigid": med(sim_rigid),
        "env_overhead_rigid": med(sim_rigid) / med(env_rigid),
        "env_steps_per_s_reduced": med(env_red),
        "vec_env_num_envs": n_vec,
        "vec_env_steps_per_s_reduced": med(vec_rate),
    }
    out["vec_vs_single_reduced"] = out["vec_env_steps_per_s_reduced"] / out["env_steps_per_s_reduced"]
    out["env_goals"] = {"env_overhead_rigid<=1.3": out["env_overhead_rigid"] <= 1.3,
                        "vec_vs_single_reduced>=20": out["vec_vs_single_reduced"] >= 20.0}
    return out


def format_env_bench(r: dict[str, Any]) -> str:
    """Human-readable lines for the env bench keys."""
    return "\n".join([
        f"environments ({r['env_bench_preset']}, 0.1 s control step, median of interleaved runs):",
        f"  rigid env {r['env_steps_per_s_rigid']:.0f} steps/s, bare coupled simulator "
        f"{r['bare_sim_steps_per_s_rigid']:.0f} steps/s: env overhead {r['env_overhead_rigid']:.2f}x (goal ≤ 1.3)",
        f"  reduced env {r['env_steps_per_s_reduced']:.0f} steps/s; native vector env at N = {r['vec_env_num_envs']}: "
        f"{r['vec_env_steps_per_s_reduced']:.0f} sub-env steps/s, {r['vec_vs_single_reduced']:.1f}x (goal ≥ 20)",
    ])
