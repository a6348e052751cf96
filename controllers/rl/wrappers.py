"""The training VecEnv's wrappers: the action's dead band, the twin's reward (imports stable-baselines3)."""

from __future__ import annotations

import numpy as np
from stable_baselines3.common.vec_env import VecEnvWrapper

from softventricle.controllers.rl.config import dead_band


class DeadBand(VecEnvWrapper):
    """Snap actions within ``width`` of the actuator's neutral command to it (:func:`dead_band`)."""

    def __init__(self, venv, kind: str, width: float) -> None:
        super().__init__(venv)
        self.kind, self.width = kind, width

    def step_async(self, actions) -> None:
        """Pass the snapped actions on."""
        self.venv.step_async(dead_band(actions, self.kind, self.width))

    def step_wait(self):
        """As the wrapped env."""
        return self.venv.step_wait()

    def reset(self):
        """As the wrapped env."""
        return self.venv.reset()


class TwinReward(VecEnvWrapper):
    """The reward as the improvement on a zero-correction twin: ``scale · (r − r₀)``.

    ``venv`` is the residual training env (:class:`~softventricle.envs.sb3.SB3VecEnv`, perhaps
    wrapped, on ``main``, a :class:`~softventricle.envs.vector_env.VectorVentricleEnv` with a
    baseline); ``twin`` a second vector env of the same arguments whose sub-env k runs sub-env k's episode (plant,
    target, baseline schedule: :meth:`~softventricle.envs.vector_env.VectorVentricleEnv.mirror`)
    under the zero action, the baseline schedule itself. r and r₀ are the environment's own
    rewards of the same step; a policy that stays at zero is paid exactly 0. The plants'
    spread of loop errors (R2 within ±30 % moves the baseline's loop error by ten times what a
    correction changes) is so taken out of the return, as the cycle level's twin does
    (:mod:`softventricle.envs.cycle_env`). Where a twin fails (its state leaves the physical
    range) the step pays ``scale · r`` until its sub-env's next episode.
    """

    def __init__(self, venv, main, twin, scale: float) -> None:
        super().__init__(venv)
        self.main, self.twin, self.scale = main, twin, float(scale)
        self._zeros = np.zeros((twin.num_envs, 1), dtype=np.float32)
        self._valid = np.ones(twin.num_envs, dtype=bool)

    def reset(self):
        """Reset both; the twin takes the policy's episodes."""
        obs = self.venv.reset()
        every = np.ones(self.twin.num_envs, dtype=bool)
        self.twin.mirror(self.main, every)
        self._valid[:] = True
        return obs

    def step_async(self, actions) -> None:
        """Pass the actions on."""
        self.venv.step_async(actions)

    def step_wait(self):
        """Step the policy's env and the twin; the reward is the difference (scaled)."""
        obs, rewards, dones, infos = self.venv.step_wait()
        _, r0, failed, _, _ = self.twin.step(self._zeros)
        self._valid &= ~failed
        r0 = r0.astype(np.float32)  # as the policy's reward reaches here (SB3's float32): a zero action is paid 0
        shaped = self.scale * (rewards.astype(np.float64) - np.where(self._valid, r0, 0.0))
        if dones.any():  # the policy's new episodes: the twin follows from rest
            self.twin.mirror(self.main, dones)
            self._valid[dones] = True
        return obs, shaped.astype(np.float32), dones, infos
