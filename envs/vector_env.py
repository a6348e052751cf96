"""A native vectorised environment: N reduced-order ventricles stepped in one numpy call.

``gymnasium.make_vec("SoftVentricle/TCPA-v0", num_envs=N, vectorization_mode="vector_entry_point")``
builds :class:`VectorVentricleEnv`. Sub-env k is the single
:class:`~softventricle.envs.ventricle_env.VentricleEnv` with ``backend="reduced"`` seeded with
``seed + k``, step for step and bit for bit (the physics and the task run the same
operations on arrays that the single environment runs on one ventricle).

Autoreset (``autoreset_mode``): by default a sub-env resets itself in the step that ends its
episode (Gymnasium's ``AutoresetMode.SAME_STEP``, what stable-baselines3 expects): the
returned observation is the new episode's, the last one is in ``info["final_obs"]`` and that
step's whole info in ``info["final_info"]`` (every key of the step's info for the sub-envs that
ended, with the final observation as ``final_info["obs"]``), masked by ``info["_final_obs"]``
and ``info["_final_info"]``. With ``autoreset_mode=AutoresetMode.NEXT_STEP`` (or
``"next_step"``), the mode Gymnasium's own vector envs default to and that its stateful
vector wrappers (``NormalizeObservation``) require, the step that ends an episode returns its
final observation as usual and the sub-env resets in its next step, which ignores its action
and returns the first observation of the new episode with reward 0 and neither flag set.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium import spaces
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from softventricle.envs import targets as targets_mod
from softventricle.envs.arguments import check_env_arguments, check_render_options
from softventricle.envs.residual import DEFAULT_SCALE, ResidualAction, baseline_knobs, check_residual, residual_obs
from softventricle.envs.task import CYCLE_METRICS, OBS_BOUND, REWARD_TERMS, TrackingTask
from softventricle.envs.ventricle_env import (
    DEFAULT_BACKEND,
    DEFAULT_PHYSICS_DT,
    P_SAFE_MMHG,
    build_params,
    check_randomize,
    draw_episode,
    env_action,
    native_command,
    power_max,
    resolve_target,
    target_panel,
)
from softventricle.models.physics import BatchReducedPhysics

AUTORESET_MODES: dict[str, AutoresetMode] = {"same_step": AutoresetMode.SAME_STEP,
                                             "next_step": AutoresetMode.NEXT_STEP}
"""The autoreset modes the native vector env supports (by name, or the enum itself)."""


def check_autoreset_mode(mode) -> AutoresetMode:
    """The :class:`~gymnasium.vector.AutoresetMode` of ``mode`` (an enum member or its name).

    Raises:
        ValueError: for another mode (``DISABLED`` included: the env resets its sub-envs itself).
    """
    if isinstance(mode, AutoresetMode) and mode in AUTORESET_MODES.values():
        return mode
    if isinstance(mode, str) and mode.lower() in AUTORESET_MODES:
        return AUTORESET_MODES[mode.lower()]
    raise ValueError(f"autoreset_mode={mode!r} is not valid; valid: AutoresetMode.SAME_STEP (default), "
                     "AutoresetMode.NEXT_STEP, or their names 'same_step', 'next_step'")


class VectorVentricleEnv(VectorEnv):
    """N copies of the reduced-backend :class:`~softventricle.envs.ventricle_env.VentricleEnv`.

    Args:
        num_envs: N ≥ 1.
        max_episode_steps: episode length (truncation), as the registered id's TimeLimit.
        backend: must be ``"reduced"`` (the native vectorisation runs the AWK3 model; use
            ``vectorization_mode="sync"`` for the rigid one).
        autoreset_mode: ``AutoresetMode.SAME_STEP`` (default) or ``NEXT_STEP`` (module docstring).
        render_mode: None or ``"rgb_array"``: :meth:`render` returns each sub-env's live P–V
            panel (``height`` pixels square), as the reduced single env renders.
        The other arguments are those of ``VentricleEnv``.

    Raises:
        ValueError: naming the argument, for invalid arguments or actions.
    """

    metadata = {"autoreset_mode": AutoresetMode.SAME_STEP, "render_modes": ["rgb_array"], "render_fps": 30}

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
        baseline: str | None = None,
        residual_scale: float = DEFAULT_SCALE,
        residual_law: str = "direct",
        autoreset_mode: AutoresetMode | str = AutoresetMode.SAME_STEP,
        render_mode: str | None = None,
        width: int = 480,
        height: int = 480,
        camera: str | None = None,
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
        check_residual(baseline, residual_scale, residual_law)
        mode = check_autoreset_mode(autoreset_mode)
        check_render_options(render_mode, None, width, height)
        if camera is not None:
            raise ValueError(f"camera={camera!r} is not valid for the native vector env: it renders the P–V panel "
                             "of the reduced backend, which has no 3-D view (use None)")
        self.metadata = {**type(self).metadata, "autoreset_mode": mode}
        self.autoreset_mode = mode
        self.render_mode, self.width, self.height = render_mode, width, height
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
        self.baseline, self.residual_scale, self.residual_law = baseline, float(residual_scale), residual_law
        self.residual = None if baseline is None else ResidualAction(
            num_envs, self.kind, self.control_dt, self.residual_scale, tcpa_action, self.I_max, native_command,
            env_action, residual_law)
        self.observation_names = self.task.names + residual_obs(baseline, residual_law)
        """The names of a sub-env's observation entries, in order."""
        self.single_action_space = spaces.Box(-1.0, 1.0, (1,), np.float32)
        self.single_observation_space = spaces.Box(-OBS_BOUND, OBS_BOUND, (len(self.observation_names),), np.float32)
        self.action_space = batch_space(self.single_action_space, num_envs)
        self.observation_space = batch_space(self.single_observation_space, num_envs)
        self.rngs = [seeding.np_random(None)[0] for _ in range(num_envs)]
        self.steps = np.zeros(num_envs, dtype=int)
        self.target_names = [""] * num_envs
        self._obs = np.zeros((num_envs, len(self.observation_names)), np.float32)
        self._pending = np.zeros(num_envs, dtype=bool)  # NEXT_STEP: sub-envs that reset at their next step
        self._panels: list = [None] * num_envs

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
        if self.residual is not None:
            return self.residual.native(a)
        return native_command(self.kind, self.tcpa_action, self.I_max, a)

    def _restart(self, mask: np.ndarray, options: dict[str, Any]) -> None:
        """New episodes for the sub-envs in ``mask``: parameters, target, rest state."""
        idx = np.flatnonzero(mask)
        each = options.get("target")
        if isinstance(each, list | tuple) and len(each) != self.num_envs:
            raise ValueError(f"options['target'] has {len(each)} targets for {self.num_envs} sub-envs")
        new_params, knobs = [], []
        for i in idx:
            opts = {**options, "target": each[i]} if isinstance(each, list | tuple) else options
            p, target = draw_episode(self, opts, self.rngs[i])
            self.params[i] = p
            new_params.append(p)
            self.task.set_target(int(i), target)
            self.target_names[i] = target.name
            if self.residual is not None:
                given = options.get("baseline")
                knobs.append(baseline_knobs(target, given[i] if isinstance(given, list | tuple) else given, self.kind))
            self._panels[i] = None
        if self.residual is not None:
            self.residual.set(mask, new_params, knobs)
        if self.randomize or self.target_plant:
            self.physics.set_params(new_params, mask)
        self.physics.reset(mask)
        self.task.restart(mask)
        self.steps[mask] = 0

    def mirror(self, source: VectorVentricleEnv, mask: np.ndarray) -> None:
        """Start the sub-envs in ``mask`` on ``source``'s current episodes: its plants, targets, baselines.

        From rest, as a reset does; nothing is drawn (the episodes are ``source``'s). The
        zero-correction twin of a residual training run follows its policy's sub-envs so
        (:class:`~softventricle.controllers.rl.wrappers.TwinReward`).

        Raises:
            ValueError: for a ``source`` of another size, preset or control step.
        """
        if (source.num_envs, source.preset, source.control_dt) != (self.num_envs, self.preset, self.control_dt):
            raise ValueError(f"source has {source.num_envs} sub-envs of {source.preset!r} at {source.control_dt} s: "
                             f"must match this env's {self.num_envs} of {self.preset!r} at {self.control_dt} s")
        mask = np.asarray(mask, dtype=bool)
        if not mask.any():
            return
        idx = np.flatnonzero(mask)
        for i in idx:
            self.params[i] = source.params[i]
            self.task.set_target(int(i), source.task.targets[i])
            self.target_names[i] = source.target_names[i]
            self._panels[i] = None
        if self.residual is not None:
            knobs = [dict(zip(("level", "t_on", "t_hold"), source.residual.knobs[i], strict=True)) for i in idx]
            self.residual.set(mask, [self.params[i] for i in idx], knobs)
        self.physics.set_params([self.params[i] for i in idx], mask)
        self.physics.reset(mask)
        self.task.restart(mask)
        self.steps[mask] = 0
        self._pending[mask] = False
        self._obs[mask] = self._observe(self.physics.readouts())[mask]

    # ------------------------------------------------------------------ gym API

    def reset(self, *, seed: int | list[int] | None = None, options: dict[str, Any] | None = None):
        """Reset every sub-env; sub-env k is seeded with ``seed + k`` (or ``seed[k]``).

        ``options={"target": T}`` gives every sub-env the target T for this episode (as the
        single env's option); a list of N targets gives sub-env k the k-th. With a baseline,
        ``options={"baseline": knobs}`` (or a list of N) sets the baseline schedules.
        """
        if seed is not None:
            seeds = list(seed) if isinstance(seed, list | tuple) else [int(seed) + k for k in range(self.num_envs)]
            if len(seeds) != self.num_envs:
                raise ValueError(f"seed has {len(seeds)} values for {self.num_envs} sub-envs")
            self.rngs = [seeding.np_random(s)[0] for s in seeds]
        everyone = np.ones(self.num_envs, dtype=bool)
        self._restart(everyone, options or {})
        self._pending[:] = False
        r = self.physics.readouts()
        self._obs = self._observe(r)
        self._trace(r, everyone)
        return self._obs.copy(), {"target": np.array(self.target_names, dtype=object)}

    def _observe(self, r: dict[str, np.ndarray]) -> np.ndarray:
        """Every sub-env's observation (with a baseline, its command for the coming step)."""
        obs = self.task.observe(r, self.steps)
        if self.residual is None:
            return obs
        self.residual.baseline(r)
        return np.concatenate([obs, self.residual.observe(self.task.last).astype(np.float32)], axis=1)

    def step(self, actions):
        """Step every sub-env; those whose episode ends are reset in the same step (or the next)."""
        native = self.native_actions(actions)
        pending = self._pending.copy()
        failed = self.physics.step(native)
        r = self.physics.readouts()
        failed = failed | ~np.all(np.isfinite(np.stack(list(r.values()))), axis=0) | (r["P"] > P_SAFE_MMHG)
        failed &= ~pending
        self.steps += 1
        reward, terms, done, metrics = self.task.reward(r, self.steps, failed)
        obs = self._observe(r)
        obs[failed] = self._obs[failed]
        terminated = failed.copy()
        truncated = (~terminated) & (self.steps >= self.max_episode_steps) if self.max_episode_steps else \
            np.zeros(self.num_envs, dtype=bool)
        truncated &= ~pending
        done &= ~pending
        reward = np.where(pending, 0.0, reward)
        info: dict[str, Any] = {}
        every = ~pending
        for k in REWARD_TERMS:
            info[f"reward_{k}"], info[f"_reward_{k}"] = np.where(pending, 0.0, terms[k]).astype(float), every
        info["phase"], info["_phase"] = self.task.phase(self.steps), every
        if done.any():
            info["cycle"] = {k: metrics[k] for k in CYCLE_METRICS}
            info["_cycle"] = done.copy()
        if terminated.any():
            info["failure"] = np.where(terminated, "state out of its physical range", "").astype(object)
            info["_failure"] = terminated.copy()
        ended = terminated | truncated
        if self.autoreset_mode == AutoresetMode.NEXT_STEP:
            restart = pending
        else:
            restart = ended
            if ended.any():
                info["final_obs"], info["_final_obs"] = _rows(obs, ended), ended.copy()
                info["final_info"], info["_final_info"] = self._final_info(info, obs, ended), ended.copy()
        if restart.any():
            self._restart(restart, {})
            r = self.physics.readouts()
            fresh = self._observe(r)
            obs[restart] = fresh[restart]
        self._pending = ended if self.autoreset_mode == AutoresetMode.NEXT_STEP else np.zeros(self.num_envs, bool)
        self._obs = obs
        self._trace(r, np.ones(self.num_envs, dtype=bool))
        return obs.copy(), reward.astype(float), terminated, truncated, info

    def _final_info(self, info: dict[str, Any], obs: np.ndarray, ended: np.ndarray) -> dict[str, Any]:
        """The info of the step that ended the sub-envs in ``ended``, masked to them, with their final observations."""
        out: dict[str, Any] = {}
        for k, v in info.items():
            if k.startswith("_"):
                continue
            mask = info.get(f"_{k}", np.ones(self.num_envs, dtype=bool)) & ended
            out[k], out[f"_{k}"] = v, mask
        out["target"], out["_target"] = np.array(self.target_names, dtype=object), ended.copy()
        out["obs"], out["_obs"] = _rows(obs, ended), ended.copy()
        return out

    # ------------------------------------------------------------------ render

    def _trace(self, r: dict[str, np.ndarray], mask: np.ndarray) -> None:
        """Add the state to each live panel (only when rendering)."""
        if self.render_mode is None:
            return
        for i in np.flatnonzero(mask):
            if self._panels[i] is not None:
                self._panels[i].add(float(r["V"][i]), float(r["P"][i]))

    def render(self) -> tuple[np.ndarray, ...] | None:
        """Each sub-env's live P–V panel (``render_mode="rgb_array"``), else None."""
        if self.render_mode != "rgb_array":
            return None
        r = self.physics.readouts()
        frames = []
        for i in range(self.num_envs):
            if self._panels[i] is None:
                self._panels[i] = target_panel(self.task.targets[i], self.height, f"{self.preset.upper()} [{i}]")
                self._panels[i].add(float(r["V"][i]), float(r["P"][i]))
            frames.append(self._panels[i].frame())
        return tuple(frames)


def _rows(obs: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """One float32 row or None per sub-env, even when every sub-env is in ``mask`` (np.array would stack them)."""
    out = np.empty(len(mask), dtype=object)
    for i in np.flatnonzero(mask):
        out[i] = obs[i].copy()
    return out
