"""The environments a run trains and is monitored on: the target pool, the VecEnv, the training-set score.

The step level trains on the native vector env (:class:`~softventricle.envs.vector_env.VectorVentricleEnv`
through :class:`~softventricle.envs.sb3.SB3VecEnv`) or, on the rigid backend, on single
environments stepped in turn; the cycle level on :class:`~softventricle.envs.sb3.CycleVecEnv`.
Actions pass the policy's :func:`~softventricle.controllers.rl.config.dead_band` on the way in
(:class:`~softventricle.controllers.rl.wrappers.DeadBand`).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from softventricle.controllers.rl.config import TrainConfig, dead_band
from softventricle.controllers.rl.runs import write_json
from softventricle.envs import EPISODE_CYCLES
from softventricle.envs.targets import TargetLoop, library_targets
from softventricle.models.physics.parameters import get_preset


def steps_per_episode(env_kwargs: dict[str, Any], t_cycle: float = 30.0) -> int:
    """Decisions in one training episode (:data:`~softventricle.envs.EPISODE_CYCLES` cycles)."""
    return EPISODE_CYCLES * round(t_cycle / env_kwargs.get("control_dt", 0.1))


def training_pool(cfg: TrainConfig) -> list[TargetLoop]:
    """The training targets: the library's training set and ``extra_targets`` more draws."""
    from softventricle.envs.target_library import training_targets

    pool = list(library_targets(cfg.preset, "train"))
    if cfg.extra_targets:
        pool += training_targets(cfg.preset, cfg.extra_targets, cfg.target_seed)
    return pool


def write_pool(path: Path, preset: str, pool: list[TargetLoop]) -> None:
    """Write targets as a one-preset library file (the environments' ``targets_file``)."""
    write_json(path, {"generator": "softventricle.controllers.rl.training_env.training_pool",
                      "presets": {preset: {"train": [t.to_dict() for t in pool], "held_out": []}}})


def make_vec_env(cfg: TrainConfig, targets_file: Path | str | None, target_set: str = "train"):
    """The training environment as a stable-baselines3 VecEnv (with episode statistics)."""
    from stable_baselines3.common.vec_env import DummyVecEnv, VecMonitor

    if cfg.cycle_level:
        from softventricle.envs.sb3 import CycleVecEnv

        pool = library_targets(cfg.preset, target_set, targets_file)
        return VecMonitor(CycleVecEnv(cfg.preset, list(pool), cfg.num_envs, seed=cfg.seed,
                                      randomize=cfg.env["randomize"]["R2"], control_dt=cfg.env["control_dt"],
                                      incremental=cfg.env.get("incremental", False)))
    kw = dict(cfg.env, preset=cfg.preset, target_set=target_set,
              targets_file=None if targets_file is None else str(targets_file))
    n_steps = steps_per_episode(cfg.env)
    if cfg.backend == "reduced":
        from softventricle.controllers.rl.wrappers import DeadBand
        from softventricle.envs.sb3 import SB3VecEnv
        from softventricle.envs.vector_env import VectorVentricleEnv

        vec = VectorVentricleEnv(num_envs=cfg.num_envs, max_episode_steps=n_steps, **kw)
        inner = DeadBand(SB3VecEnv(vec), vec.kind, cfg.dead_band)
        if cfg.twin_reward:
            from softventricle.controllers.rl.wrappers import TwinReward

            inner = TwinReward(inner, vec, VectorVentricleEnv(num_envs=cfg.num_envs, **kw), cfg.twin_reward)
        return VecMonitor(inner)
    import gymnasium as gym

    from softventricle.controllers.rl.wrappers import DeadBand
    from softventricle.envs.ventricle_env import VentricleEnv

    def one(k: int):
        return lambda: gym.wrappers.TimeLimit(VentricleEnv(backend="rigid", **kw), n_steps)

    kind = get_preset(cfg.preset).kind
    return VecMonitor(DeadBand(DummyVecEnv([one(k) for k in range(cfg.num_envs)]), kind, cfg.dead_band))


def quick_loop_error(model, cfg: TrainConfig, targets: list[TargetLoop], seed: int = 10_000) -> float:
    """Mean last-cycle loop error of the deterministic policy on ``targets`` (training monitor).

    On the reduced training environment, one sub-env per target, seeded plants, one episode
    (:data:`~softventricle.envs.EPISODE_CYCLES` cycles), sampled at the policy's own control
    step; the evaluation of :mod:`softventricle.controllers.evaluate` measures at 0.1 s.
    A cycle-level policy runs on :class:`~softventricle.envs.sb3.CycleVecEnv`
    (u₀ the targets' generating schedules).
    """
    if cfg.cycle_level:
        from softventricle.envs.cycle_env import final_loop_errors
        from softventricle.envs.sb3 import CycleVecEnv

        env = CycleVecEnv(cfg.preset, list(targets), len(targets), seed=seed, randomize=cfg.env["randomize"]["R2"],
                          control_dt=cfg.env["control_dt"], incremental=cfg.env.get("incremental", False))
        return float(np.mean(final_loop_errors(model, env)))
    from softventricle.envs.vector_env import VectorVentricleEnv

    env = VectorVentricleEnv(num_envs=len(targets), preset=cfg.preset, **cfg.env)
    obs, _ = env.reset(seed=seed, options={"target": list(targets)})
    last = np.full(len(targets), np.nan)
    for _ in range(EPISODE_CYCLES * env.task.steps_per_cycle):
        action, _ = model.predict(obs, deterministic=True)
        obs, _, term, _, info = env.step(dead_band(action, env.kind, cfg.dead_band))
        if "cycle" in info:
            last = np.where(info["_cycle"], info["cycle"]["loop_error"], last)
        last[term] = np.inf
    return float(np.mean(last))
