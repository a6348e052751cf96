"""The training VecEnv's action wrapper (imports stable-baselines3)."""

from __future__ import annotations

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
