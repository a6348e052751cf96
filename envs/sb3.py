"""A thin adapter: the native vector env as a stable-baselines3 ``VecEnv``."""

from __future__ import annotations

import time
from typing import Any

import numpy as np
from gymnasium.vector import AutoresetMode
from stable_baselines3.common.vec_env.base_vec_env import VecEnv

from softventricle.envs.vector_env import VectorVentricleEnv


class BatchedVecEnv(VecEnv):
    """A ``VecEnv`` whose sub-envs are one batched object, :meth:`_batch` (SB3's attribute plumbing)."""

    def _batch(self) -> Any:
        return self

    def get_attr(self, attr_name: str, indices=None) -> list:
        """The batched object's attribute, once per sub-env."""
        return [getattr(self._batch(), attr_name)] * len(self._indices(indices))

    def set_attr(self, attr_name: str, value: Any, indices=None) -> None:
        """Set an attribute of the batched object."""
        setattr(self._batch(), attr_name, value)

    def env_method(self, method_name: str, *method_args, indices=None, **method_kwargs) -> list:
        """Call a method of the batched object, once per requested sub-env."""
        return [getattr(self._batch(), method_name)(*method_args, **method_kwargs) for _ in self._indices(indices)]

    def env_is_wrapped(self, wrapper_class, indices=None) -> list[bool]:
        """The sub-envs are not gymnasium-wrapped."""
        return [False] * len(self._indices(indices))

    def _indices(self, indices) -> list[int]:
        if indices is None:
            return list(range(self.num_envs))
        return [indices] if isinstance(indices, int) else list(indices)


class SB3VecEnv(BatchedVecEnv):
    """:class:`~softventricle.envs.vector_env.VectorVentricleEnv` with SB3's conventions.

    SB3 resets finished sub-envs in the step that ends them, returns a list of per-env info
    dicts with ``terminal_observation`` and ``TimeLimit.truncated``, and seeds through
    :meth:`seed`. The per-step reward terms and the per-cycle metrics are copied into each
    info dict (``reward_<name>``, ``cycle``). At an episode's end the info holds
    ``episode = {"r": return, "l": length, "t": seconds since the wrapper began}``, as SB3's
    ``Monitor`` writes it, so ``ep_rew_mean`` and ``ep_len_mean`` are logged without a
    ``VecMonitor``.

    Raises:
        ValueError: for a vector env whose autoreset mode is not ``SAME_STEP`` (SB3's own).
    """

    def __init__(self, env: VectorVentricleEnv) -> None:
        if env.autoreset_mode != AutoresetMode.SAME_STEP:
            raise ValueError(f"env.autoreset_mode={env.autoreset_mode!r} is not valid for SB3VecEnv: stable-baselines3 "
                             "resets a sub-env in the step that ends it (AutoresetMode.SAME_STEP)")
        self.env = env
        super().__init__(env.num_envs, env.single_observation_space, env.single_action_space)
        self._actions: np.ndarray | None = None
        self._seed: int | None = None
        self._returns = np.zeros(env.num_envs)
        self._lengths = np.zeros(env.num_envs, dtype=int)
        self._t0 = time.perf_counter()

    def reset(self) -> np.ndarray:
        """Reset every sub-env (with the seed of :meth:`seed`, once)."""
        obs, _ = self.env.reset(seed=self._seed)
        self._seed = None
        self._returns[:] = 0.0
        self._lengths[:] = 0
        return obs

    def seed(self, seed: int | None = None):
        """Seed the next reset: sub-env k gets ``seed + k``."""
        self._seed = seed
        return [None if seed is None else seed + k for k in range(self.num_envs)]

    def step_async(self, actions: np.ndarray) -> None:
        """Store the actions for :meth:`step_wait`."""
        self._actions = actions

    def step_wait(self):
        """Step every sub-env; SB3's (obs, rewards, dones, infos)."""
        obs, rewards, terminated, truncated, info = self.env.step(self._actions)
        dones = terminated | truncated
        self._returns += rewards
        self._lengths += 1
        infos: list[dict[str, Any]] = [{} for _ in range(self.num_envs)]
        for i, d in enumerate(infos):
            for k, v in info.items():
                if k.startswith("reward_"):
                    d[k] = float(v[i])
            if "cycle" in info and info["_cycle"][i]:
                d["cycle"] = {k: float(v[i]) for k, v in info["cycle"].items()}
            if dones[i]:
                d["terminal_observation"] = info["final_obs"][i]
                d["TimeLimit.truncated"] = bool(truncated[i] and not terminated[i])
                d["episode"] = {"r": float(self._returns[i]), "l": int(self._lengths[i]),
                                "t": round(time.perf_counter() - self._t0, 6)}
        self._returns[dones] = 0.0
        self._lengths[dones] = 0
        return obs, rewards.astype(np.float32), dones, infos

    def close(self) -> None:
        """Nothing to release."""

    def _batch(self) -> VectorVentricleEnv:
        return self.env


class CycleVecEnv(BatchedVecEnv):
    """N cycle-level TCPA tasks (:class:`~softventricle.envs.cycle_env.CycleBatch`) as a stable-baselines3 ``VecEnv``.

    One step is one cycle of all N in one batched call; episodes last
    :data:`~softventricle.envs.cycle_env.CYCLE_EPISODE` cycles, all sub-envs together (a
    failed one restarts with the others' next episode). The training environment of the
    cycle-level policies (u₀ with :data:`~softventricle.envs.cycle_env.U0_NOISE`).

    Args:
        preset: the preset (TCPA).
        pool: the training targets (each with ``meta["params"]`` and ``meta["schedule"]``).
        num_envs: sub-environments.
        seed: the seed of the draws.
        randomize: the R2 half-width.
        control_dt: the control step (s).
        incremental: the integrating law.
    """

    def __init__(self, preset: str, pool, num_envs: int, seed: int = 0, randomize: float = 0.3,
                 control_dt: float = 0.1, incremental: bool = False) -> None:
        import gymnasium as gym

        from softventricle.envs.cycle_env import OBS_NAMES, CycleBatch

        self.batch = CycleBatch(preset, pool, num_envs, randomize, control_dt, incremental)
        self.kind = self.batch.kind
        obs_space = gym.spaces.Box(-np.inf, np.inf, (len(OBS_NAMES),), np.float32)
        act_space = gym.spaces.Box(-1.0, 1.0, (2,), np.float32)
        self.render_mode = None  # nothing to render (VecEnv asks before its own init)
        super().__init__(num_envs, obs_space, act_space)
        self.rng = np.random.default_rng(seed)
        self._actions = np.zeros((num_envs, 2), dtype=np.float32)

    def reset(self) -> np.ndarray:
        """Start a new episode in every sub-env."""
        return self.batch.new_episode(self.rng)

    def step_async(self, actions: np.ndarray) -> None:
        """Store the actions of the coming cycle."""
        self._actions = np.asarray(actions, dtype=np.float32).reshape(self.num_envs, 2)

    def step_wait(self):
        """Run one cycle; reset all sub-envs at an episode's end (terminal observations in ``infos``)."""
        from softventricle.envs.cycle_env import CYCLE_EPISODE

        obs, reward, failed, res = self.batch.step(self._actions)
        n = self.num_envs
        done = np.full(n, self.batch.cycle >= CYCLE_EPISODE) | failed
        infos: list[dict[str, Any]] = [{"loop_error": float(res["loop_error"][i]),
                                        "nominal_loop_error": float(res["nominal_loop_error"][i])} for i in range(n)]
        if done.all():
            for i in range(n):
                infos[i]["terminal_observation"] = obs[i]
                infos[i]["TimeLimit.truncated"] = not failed[i]
            obs = self.reset()
        elif done.any():  # a failed sub-env alone: its episode restarts with the others' next one
            done = np.zeros(n, dtype=bool)
        return obs, reward, done, infos

    def close(self) -> None:
        """Nothing to release."""
