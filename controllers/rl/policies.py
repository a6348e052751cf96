"""Trained policies: their files, the checks against the environment they drive, and the controllers.

:func:`load_policy` reads a pair ``X.zip`` (stable-baselines3) + ``X.json`` (its metadata:
preset, algorithm, backend, seed, the environment it was trained in, the observation layout,
the package versions and the command that reproduces it); :meth:`Policy.controller` checks
it against the environment it is asked to drive and refuses another preset or observation
layout with a ``ValueError``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from softventricle.controllers.rl.config import ALGOS, POLICY_DIR, POLICY_FORMAT, TrainConfig, algo_class, dead_band
from softventricle.controllers.rl.runs import check_archive
from softventricle.envs.targets import TargetLoop
from softventricle.envs.task import observation_names
from softventricle.models.datafiles import read_json


def policy_observation_names(cfg: TrainConfig) -> tuple[str, ...]:
    """The observation layout of a policy trained with ``cfg``."""
    if cfg.cycle_level:
        from softventricle.envs.cycle_env import OBS_NAMES

        return OBS_NAMES
    names = observation_names(cfg.env.get("lookahead", 4), cfg.env.get("feedback_obs", False))
    from softventricle.envs.residual import residual_obs

    return names + residual_obs(cfg.env.get("baseline"), cfg.env.get("residual_law", "direct"))


@dataclass
class Policy:
    """A trained policy and its metadata (:func:`load_policy`)."""

    model: Any
    meta: dict[str, Any]
    path: Path

    @property
    def kind(self) -> str:
        """The actuator kind of the preset it was trained for."""
        return "sea" if self.meta["preset"] == "sea" else "tcpa"

    @property
    def env_kwargs(self) -> dict[str, Any]:
        """The observation-defining arguments of the environment it was trained in."""
        env = self.meta["env"]
        return {k: env[k] for k in ("lookahead", "lookahead_dt", "feedback_obs", "baseline", "residual_scale",
                                      "residual_law")
                if k in env}

    @property
    def cycle_level(self) -> bool:
        """Whether it sets the schedule's knobs once per cycle (:class:`CycleLevel`)."""
        return bool(self.meta["env"].get("cycle", False))

    def check(self, env) -> int:
        """The number of the environment's control steps per decision of the policy.

        Raises:
            ValueError: if ``env`` is another preset, has another observation layout, or a
                control step that does not divide the policy's.
        """
        m = self.meta
        if env.preset != m["preset"]:
            raise ValueError(f"policy {self.path.name} was trained for preset {m['preset']!r}; "
                             f"it cannot drive preset {env.preset!r}")
        if self.cycle_level:
            from softventricle.envs.cycle_env import OBS_NAMES

            if list(m["observation"]) != list(OBS_NAMES):
                raise ValueError(f"policy {self.path.name} expects the cycle observation layout "
                                 f"{','.join(m['observation'])}; this version has {','.join(OBS_NAMES)}")
            return round(env.task.steps_per_cycle)
        names = getattr(env, "observation_names", env.task.names)
        if list(names) != list(m["observation"]):
            raise ValueError(f"policy {self.path.name} expects the observation layout "
                             f"{','.join(m['observation'])}; the environment has {','.join(names)}")
        dt = float(m["env"].get("control_dt", 0.1))
        ratio = round(dt / env.control_dt)
        if ratio < 1 or not math.isclose(ratio * env.control_dt, dt, rel_tol=1e-9):
            raise ValueError(f"policy {self.path.name} decides every {dt} s; the environment's control_dt="
                             f"{env.control_dt} s does not divide it")
        return ratio

    def controller(self, env) -> PolicyController | CycleLevel:
        """A controller that drives ``env`` (checked by :meth:`check`).

        A cycle-level policy gives a :class:`CycleLevel`, which needs each target's nominal
        knobs before it drives (:mod:`softventricle.controllers.evaluate` supplies them).
        """
        hold = self.check(env)
        return CycleLevel(self) if self.cycle_level else PolicyController(self, hold)


@dataclass
class CycleLevel:
    """A cycle-level policy, to be bound to a target and its nominal knobs (:meth:`bind`)."""

    policy: Policy

    def reset(self) -> None:
        """Nothing is held between episodes (:meth:`bind` makes a fresh controller)."""

    def bind(self, params, control_dt: float, target: TargetLoop, u0: dict[str, float]):
        """The per-step controller of one episode (a ``cycle_policy.CyclePolicyController``)."""
        from softventricle.controllers.cycle_policy import CyclePolicyController

        return CyclePolicyController(self.policy.model, params, control_dt, target, u0,
                                     incremental=self.policy.meta["env"].get("incremental", False))


class PolicyController:
    """The deterministic policy as a per-step controller; it decides every ``hold`` steps."""

    def __init__(self, policy: Policy, hold: int) -> None:
        self.policy, self.hold = policy, hold
        self.k = 0
        self.action = None

    def reset(self) -> None:
        """Forget the held action (a new episode)."""
        self.k, self.action = 0, None

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        """The environment action for this step."""
        if self.k % self.hold == 0:
            action, _ = self.policy.model.predict(obs, deterministic=True)
            self.action = dead_band(action, self.policy.kind, self.policy.meta.get("dead_band", 0.0))
        self.k += 1
        return np.asarray(self.action, dtype=np.float32)


def shipped_policy(preset: str, algo: str) -> Path:
    """The path of the shipped policy for ``preset`` and ``algo``.

    Raises:
        ValueError: if none ships.
    """
    path = POLICY_DIR / f"{preset}-{algo}.zip"
    if not path.is_file():
        have = sorted(p.stem for p in POLICY_DIR.glob("*.zip"))
        raise ValueError(f"no shipped {algo.upper()} policy for preset {preset!r} (shipped: "
                         f"{', '.join(have) or 'none'}); train one with `ventricle train` and pass --policy")
    return path


def load_policy(path: str | Path) -> Policy:
    """Load a policy pair (``X.zip`` with its ``X.json``) from a path the user gives.

    Raises:
        ValueError: if either file is missing or the metadata is not a policy's.
    """
    path = Path(path)
    meta_path = path.with_suffix(".json")
    if not path.is_file():
        raise ValueError(f"policy={str(path)!r} is not a file")
    if not meta_path.is_file():
        raise ValueError(f"policy={str(path)!r} has no metadata file {meta_path.name} beside it")
    meta = read_json(meta_path, "a policy's metadata", ("format", "preset", "algo", "observation", "env"))
    check_archive(path)
    if meta["format"] != POLICY_FORMAT:
        raise ValueError(f"{meta_path}: format={meta['format']!r} is not supported (expected {POLICY_FORMAT})")
    if meta["algo"] not in ALGOS:
        raise ValueError(f"{meta_path}: algo={meta['algo']!r} is not valid; valid: {', '.join(ALGOS)}")
    import torch

    torch.set_num_threads(1)  # one thread: on 2 shared cores a second one spins and slows everything
    model = algo_class(meta["algo"]).load(path, device="cpu")
    expected = len(meta["observation"])
    if model.observation_space.shape != (expected,):
        raise ValueError(f"{path.name}: the network takes {model.observation_space.shape} observations, "
                         f"the metadata lists {expected}")
    return Policy(model, meta, path)
