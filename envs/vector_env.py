"""A native vectorised environment: N reduced-order ventricles stepped in one numpy call.

``gymnasium.make_vec("SoftVentricle/TCPA-v0", num_envs=N, vectorization_mode="vector_entry_point")``
builds :class:`VectorVentricleEnv`. Sub-env k is the single
:class:`~softventricle.envs.ventricle_env.VentricleEnv` with ``backend="reduced"`` seeded with
``seed + k``, step for step and bit for bit (the physics and the task run the same
operations on arrays that the single environment runs on one ventricle). Sub-envs reset
themselves in the step that ends their episode (Gymnasium's ``AutoresetMode.SAME_STEP``):
the returned observation is the new episode's, the last one is in
``info["final_obs"]`` (and ``info["final_info"]``), masked by ``info["_final_obs"]``.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium import spaces
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from softventricle.envs import targets as targets_mod
from softventricle.envs.arguments import check_env_arguments
from softventricle.envs.task import CYCLE_METRICS, OBS_BOUND, REWARD_TERMS, TrackingTask
from softventricle.envs.ventricle_env import (
    DEFAULT_BACKEND,
    DEFAULT_PHYSICS_DT,
    P_SAFE_MMHG,
    build_params,
    check_randomize,
    draw_episode,
    native_command,
    power_max,
    resolve_target,
)
from softventricle.models.physics import BatchReducedPhysics


class VectorVentricleEnv(VectorEnv):
    """N copies of the reduced-backend :class:`~softventricle.envs.ventricle_env.VentricleEnv`.

    Args:
        num_envs: N ≥ 1.
        max_episode_steps: episode length (truncation), as the registered id's TimeLimit.
        backend: must be ``"reduced"`` (the native vectorisation runs the AWK3 model; use
            ``vectorization_mode="sync"`` for the rigid one).
        The other arguments are those of ``VentricleEnv`` (rendering excepted).

    Raises:
        ValueError: naming the argument, for invalid arguments or actions.
    """

    metadata = {"autoreset_mode": AutoresetMode.SAME_STEP}

    def __init__(
        self,
        num_envs: int = 1,
        preset: str = "tcpa",
        backend: str = DEFAULT_BACKEND,
        params: dict[str, Any] | None = None,
        target=None,
        target_set: str = "train",
        randomize: dict[str, float] | None = None,
        control_dt: float = 0.1,
        physics_dt: float | None = None,
        tcpa_action: str = "duty",
        I_max: float = 0.6,
        weights: dict[str, float] | None = None,
        lookahead: int = 4,
        lookahead_dt: float = 0.5,
        max_episode_steps: int | None = None,
        targets_file: str | None = None,
        coupling: str = "two-way",
        target_plant: bool = False,
        feedback_obs: bool = False,
    ) -> None:
        if backend != "reduced":
            raise ValueError(f"backend={backend!r} is not valid for the native vector env: it runs the reduced "
                             "backend; use gymnasium.make_vec(..., vectorization_mode='sync') for the rigid one")
        if not (isinstance(num_envs, int) and num_envs >= 1):
            raise ValueError(f"num_envs={num_envs!r} is out of range: must be a whole number ≥ 1")
        if max_episode_steps is not None and not (isinstance(max_episode_steps, int) and max_episode_steps >= 1):
            raise ValueError(f"max_episode_steps={max_episode_steps!r} is out of range: must be a whole number ≥ 1")
        if target_set not in targets_mod.TARGET_SETS:
            raise ValueError(f"target_set={target_set!r} is not valid; valid: {', '.join(targets_mod.TARGET_SETS)}")
        check_env_arguments(coupling=coupling, params=params, target=target, randomize=randomize,
                            control_dt=control_dt, physics_dt=physics_dt, tcpa_action=tcpa_action, I_max=I_max,
                            weights=weights, lookahead=lookahead, lookahead_dt=lookahead_dt,
                            targets_file=targets_file, target_plant=target_plant, feedback_obs=feedback_obs)
        self.num_envs = num_envs
        self.backend = backend
        self.base = build_params(preset, params)
        self.preset, self.kind = self.base.preset, self.base.kind
        self.randomize = check_randomize(randomize, self.kind)
        self.control_dt = float(control_dt)
        self.physics_dt = DEFAULT_PHYSICS_DT["reduced"] if physics_dt is None else float(physics_dt)
        self.tcpa_action, self.I_max = tcpa_action, float(I_max)
        self.t_cycle = self.base.protocol.t_cycle
        self.fixed_target = resolve_target(target, self.preset, self.t_cycle)
        self.target_plant = bool(target_plant)
        self.pool = targets_mod.library_targets(self.preset, target_set, targets_file)
        self.max_episode_steps = max_episode_steps
        self.params = [self.base] * num_envs
        self.physics = BatchReducedPhysics(self.params, self.control_dt, self.physics_dt, tcpa_action, self.I_max)
        self.task = TrackingTask(num_envs, self.kind, self.t_cycle, self.control_dt,
                                 power_max(self.base, tcpa_action, self.I_max), weights, lookahead, lookahead_dt,
                                 feedback_obs)
        self.single_action_space = spaces.Box(-1.0, 1.0, (1,), np.float32)
        self.single_observation_space = spaces.Box(-OBS_BOUND, OBS_BOUND, (len(self.task.names),), np.float32)
        self.action_space = batch_space(self.single_action_space, num_envs)
        self.observation_space = batch_space(self.single_observation_space, num_envs)
        self.rngs = [seeding.np_random(None)[0] for _ in range(num_envs)]
        self.steps = np.zeros(num_envs, dtype=int)
        self.target_names = [""] * num_envs
        self._obs = np.zeros((num_envs, len(self.task.names)), np.float32)

    # ------------------------------------------------------------------ helpers

    def native_actions(self, actions) -> np.ndarray:
        """Physical commands for actions in [−1, 1] (see ``VentricleEnv``'s table).

        Raises:
            ValueError: naming the first non-finite or out-of-range action.
        """
        a = np.asarray(actions, dtype=float).reshape(self.num_envs, -1)
        if a.shape[1] != 1:
            raise ValueError(f"actions has shape {np.shape(actions)}: must be ({self.num_envs}, 1)")
        a = a[:, 0]
        bad = ~np.isfinite(a) | (a < -1.0) | (a > 1.0)
        if bad.any():
            i = int(np.flatnonzero(bad)[0])
            raise ValueError(f"actions[{i}]={a[i]} is out of range: must be finite and in [-1, 1]")
        return native_command(self.kind, self.tcpa_action, self.I_max, a)

    def _restart(self, mask: np.ndarray, options: dict[str, Any]) -> None:
        """New episodes for the sub-envs in ``mask``: parameters, target, rest state."""
        idx = np.flatnonzero(mask)
        each = options.get("target")
        if isinstance(each, list | tuple) and len(each) != self.num_envs:
            raise ValueError(f"options['target'] has {len(each)} targets for {self.num_envs} sub-envs")
        new_params = []
        for i in idx:
            opts = {**options, "target": each[i]} if isinstance(each, list | tuple) else options
            p, target = draw_episode(self, opts, self.rngs[i])
            self.params[i] = p
            new_params.append(p)
            self.task.set_target(int(i), target)
            self.target_names[i] = target.name
        if self.randomize or self.target_plant:
            self.physics.set_params(new_params, mask)
        self.physics.reset(mask)
        self.task.restart(mask)
        self.steps[mask] = 0

    # ------------------------------------------------------------------ gym API

    def reset(self, *, seed: int | list[int] | None = None, options: dict[str, Any] | None = None):
        """Reset every sub-env; sub-env k is seeded with ``seed + k`` (or ``seed[k]``).

        ``options={"target": T}`` gives every sub-env the target T for this episode (as the
        single env's option); a list of N targets gives sub-env k the k-th.
        """
        if seed is not None:
            seeds = list(seed) if isinstance(seed, list | tuple) else [int(seed) + k for k in range(self.num_envs)]
            if len(seeds) != self.num_envs:
                raise ValueError(f"seed has {len(seeds)} values for {self.num_envs} sub-envs")
            self.rngs = [seeding.np_random(s)[0] for s in seeds]
        everyone = np.ones(self.num_envs, dtype=bool)
        self._restart(everyone, options or {})
        r = self.physics.readouts()
        self._obs = self.task.observe(r, self.steps)
        return self._obs.copy(), {"target": np.array(self.target_names, dtype=object)}

    def step(self, actions):
        """Step every sub-env; those whose episode ends are reset in the same step."""
        native = self.native_actions(actions)
        failed = self.physics.step(native)
        r = self.physics.readouts()
        failed = failed | ~np.all(np.isfinite(np.stack(list(r.values()))), axis=0) | (r["P"] > P_SAFE_MMHG)
        self.steps += 1
        reward, terms, done, metrics = self.task.reward(r, self.steps, failed)
        obs = self.task.observe(r, self.steps)
        obs[failed] = self._obs[failed]
        terminated = failed.copy()
        truncated = (~terminated) & (self.steps >= self.max_episode_steps) if self.max_episode_steps else \
            np.zeros(self.num_envs, dtype=bool)
        info: dict[str, Any] = {}
        every = np.ones(self.num_envs, dtype=bool)
        for k in REWARD_TERMS:
            info[f"reward_{k}"], info[f"_reward_{k}"] = terms[k].astype(float), every
        info["phase"], info["_phase"] = self.task.phase(self.steps), every
        if done.any():
            info["cycle"] = {k: metrics[k] for k in CYCLE_METRICS}
            info["_cycle"] = done.copy()
        ended = terminated | truncated
        if ended.any():
            final = np.empty(self.num_envs, dtype=object)  # one float32 row or None per sub-env, even when
            for i in np.flatnonzero(ended):  # every sub-env ends at once (np.array would stack them)
                final[i] = obs[i].copy()
            info["final_obs"] = final
            info["_final_obs"] = ended.copy()
            info["final_info"] = {"target": np.array(self.target_names, dtype=object), "_target": ended.copy()}
            info["_final_info"] = ended.copy()
            self._restart(ended, {})
            fresh = self.task.observe(self.physics.readouts(), self.steps)
            obs[ended] = fresh[ended]
        self._obs = obs
        return obs.copy(), reward.astype(float), terminated, truncated, info
