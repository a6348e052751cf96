"""What a training run is: the algorithms, their hyper-parameters, the training environments' arguments.

:class:`TrainConfig` holds everything a run depends on (``config.json`` in its folder);
:func:`default_config` gives the shipped set-up of each algorithm and level.
:func:`dead_band` is the action band policies train and run through.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from softventricle.models.physics.parameters import get_preset

ALGOS: tuple[str, ...] = ("ppo", "sac", "td3")
"""The reinforcement-learning algorithms (stable-baselines3)."""

OFF_POLICY: tuple[str, ...] = ("sac", "td3")
"""The algorithms with a replay buffer (saved with each checkpoint)."""

POLICY_FORMAT = 1
"""Version of the policy metadata (``policy.json``)."""

POLICY_DIR = Path(__file__).resolve().parents[1] / "policies"
"""Where the shipped policies live (``<preset>-<algo>.zip`` and ``.json``)."""

TRAIN_ENV: dict[str, Any] = {
    "control_dt": 0.5,
    "lookahead": 12,
    "lookahead_dt": 2.5,
    "feedback_obs": True,
    "target_plant": True,
    "randomize": {"R2": 0.3},
    "weights": {"energy": 0.0},
}
"""The training environment's arguments (beyond the preset and backend); docs/controllers.md §4.

A decision every 0.5 s (the thermal time constants are 5–8 s); the target seen over the whole
cycle (12 samples 2.5 s apart); the tracking errors now and of the last cycle observed; each
target on the plant it was made on, R2 randomised ±30 %; the energy term off (the task is
the loop; energy is reported, not traded)."""

CYCLE_TRAIN_ENV: dict[str, Any] = {
    "cycle": True,
    "incremental": True,
    "control_dt": 0.1,
    "target_plant": True,
    "randomize": {"R2": 0.3},
}
"""The cycle-level training environment (:class:`~softventricle.envs.sb3.CycleVecEnv`):
one decision per cycle, the schedule's knobs as a correction of the nominal optimum that
each decision moves by at most a quarter of its range (``incremental``, an integrating law), each
target on its own plant with R2 randomised ±30 %, the physics at the evaluation's 0.1 s."""

RESIDUAL_TRAIN_ENV: dict[str, Any] = {
    "control_dt": 0.1,
    "lookahead": 4,
    "lookahead_dt": 0.5,
    "feedback_obs": True,
    "target_plant": True,
    "randomize": {"R2": 0.3},
    "weights": {"energy": 0.0},
    "baseline": "schedule",
    "residual_scale": 0.02,
    "residual_law": "integral",
}
"""The residual step level's training environment: the registered env's own observation and
0.1 s control step, the action moving a correction of the episode's baseline schedule (the
target's generating schedule, :mod:`softventricle.envs.residual`) of up to 0.02 of the
command's range (the evaluation plants' optimal duties lie within 0.013 of the nominal ones;
a first run with 0.1 drifted to 2–6× the baseline's loop error within 2.2M steps); the
tracking errors observed; each target on its own plant with R2 randomised ±30 %; the energy
term off.

``residual_law="integral"``: the action moves a correction the policy observes, and a zero
action holds it. The evaluation plants need a correction held over the cycles, which a
policy that reads only the last cycle's errors cannot hold while its own correction moves
those errors: on the held-out TCPA targets a proportional law on the last cycle's SV error
reaches 0.87× the optimised schedule's loop error at best (and is unstable from a gain 3×
that one), the same law integrated 0.58×; with the direct law no TCPA PPO run beat the zero
residual, and the SEA's shipped direct-law policy transferred to the rigid backend at 2.1×
(docs/controllers.md §4.2b)."""

RESIDUAL_TWIN_REWARD = 1000.0
"""The twin's reward scale at the residual level: the policy trains on the improvement over
a zero-correction twin of each episode, 1000·(r − r₀) per step
(:class:`~softventricle.controllers.rl.wrappers.TwinReward`). The evaluation plants' optimal
corrections move the loop error by a few thousandths, a tenth of the spread of the baseline's
loop error over the plants (0.0008–0.026 on the held-out TCPA targets), which the twin takes
out of the return (docs/controllers.md §4.2b)."""

RESIDUAL_EXTRA_TARGETS = {"tcpa": 1024, "sea": 256}
"""Extra training targets at the residual level: the SEA's generator (seed 1) draws a loop
that is not periodic after 12 cycles at its 302nd target, so the SEA trains on the first 256."""

LEVELS: tuple[str, ...] = ("cycle", "step", "residual")
"""What a policy decides: the schedule's knobs once per cycle (``cycle``, the shipped
cycle-level policy's), the actuator command every 0.5 s (``step``), or a correction of a
baseline schedule's command every 0.1 s control step (``residual``, the registered env's
own action with ``baseline="schedule"``)."""

HYPER: dict[str, dict[str, Any]] = {
    "ppo": {"n_steps": 64, "batch_size": 1024, "n_epochs": 5, "gamma": 0.98, "gae_lambda": 0.95,
            "learning_rate": 3e-4},
    "sac": {"buffer_size": 200_000, "batch_size": 256, "learning_starts": 2_000, "train_freq": 1,
            "gradient_steps": 2, "gamma": 0.98, "learning_rate": 3e-4},
    "td3": {"buffer_size": 200_000, "batch_size": 256, "learning_starts": 2_000, "train_freq": 1,
            "gradient_steps": 2, "gamma": 0.98, "learning_rate": 1e-3, "action_noise_sigma": 0.1},
}
"""Hyperparameters of each algorithm (stable-baselines3 keyword arguments), per-step level.
``action_noise_sigma`` (TD3) is the standard deviation of SB3's Gaussian exploration noise
(``NormalActionNoise``), which TD3 has none of by default."""

RESIDUAL_HYPER: dict[str, dict[str, Any]] = {
    "ppo": {"n_steps": 256, "batch_size": 1024, "n_epochs": 5, "gamma": 0.98, "gae_lambda": 0.95,
            "learning_rate": "linear:3e-4", "policy_kwargs": {"log_std_init": -0.5}},
    "sac": {**HYPER["sac"], "gradient_steps": 1, "policy_kwargs": {"log_std_init": -0.5}},
    "td3": HYPER["td3"],
}
"""Hyperparameters at the residual step level: as :data:`HYPER`, with a small initial
exploration (a correction of a few hundredths of the command is what the plants need), PPO's
learning rate decaying linearly to zero over the run (``"linear:LR"``), and SAC at one
gradient step per vector step (with two, a 150,000-step leaderboard run took up to 13.7 min
on 2 shared cores, over the 10 min a run may take)."""

CYCLE_HYPER: dict[str, dict[str, Any]] = {
    "ppo": {"n_steps": 10, "batch_size": 512, "n_epochs": 10, "gamma": 0.9, "gae_lambda": 0.9,
            "learning_rate": "linear:3e-4", "policy_kwargs": {"log_std_init": -0.5}},
    "sac": {"buffer_size": 100_000, "batch_size": 256, "learning_starts": 2_560, "train_freq": 1,
            "gradient_steps": 4, "gamma": 0.9, "learning_rate": 3e-4},
    "td3": {"buffer_size": 100_000, "batch_size": 256, "learning_starts": 2_560, "train_freq": 1,
            "gradient_steps": 4, "gamma": 0.9, "learning_rate": 1e-3, "action_noise_sigma": 0.1},
}
"""Hyperparameters at the cycle level: one rollout is one 10-cycle episode of every sub-env,
a short horizon (γ = 0.9), a small initial exploration (the knobs' corrections are small), and
a learning rate decaying linearly to zero over the run (``"linear:LR"``; the last updates
then refine rather than move the policy)."""

NUM_ENVS = {"ppo": 32, "sac": 8, "td3": 8}
"""Sub-environments per algorithm (per-step level)."""

CYCLE_NUM_ENVS = 256
"""Sub-environments at the cycle level (one batched call steps them all; 256 is where the
numpy calls stop dominating)."""

DEFAULT_STEPS = {"ppo": 3_000_000, "sac": 300_000, "td3": 300_000}
"""Training steps of ``ventricle train --level step`` without ``--steps``."""

CYCLE_STEPS = {"ppo": 256_000, "sac": 51_200, "td3": 51_200}
"""Training steps (cycles) of ``ventricle train`` (cycle level) without ``--steps``."""

MAX_SEED = 2**32
"""Seeds are below this (numpy's and stable-baselines3's seeding take 32-bit seeds)."""

DEAD_BAND = 0.05
"""Actions within this of the actuator's neutral command are that command (:func:`dead_band`)."""


def dead_band(actions, kind: str, width: float = DEAD_BAND) -> np.ndarray:
    """Actions with those near the neutral command snapped to it: TCPA −1 (heater off), SEA 0 (hold).

    The environment's circuit switches on the exact neutral command: a TCPA fills only with
    the heater off (duty 0, action −1), an SEA holds only at 0. A squashed Gaussian (SAC)
    never samples −1 exactly, nor a clipped Gaussian (PPO) 0, so without the band SAC
    cannot learn to fill at all (a trivially reachable target was not learned in 8,000 steps
    without it). Policies are trained and run through the same band.
    """
    a = np.asarray(actions, dtype=np.float32).copy()
    neutral = -1.0 if kind == "tcpa" else 0.0
    a[np.abs(a - neutral) < width] = neutral
    return a


@dataclass(frozen=True)
class TrainConfig:
    """Everything a training run depends on (saved as ``config.json`` in its folder).

    Attributes:
        preset: ``"tcpa"`` or ``"sea"``.
        algo: ``"ppo"``, ``"sac"`` or ``"td3"``.
        steps: total environment steps (decisions), summed over the sub-environments.
        seed: the seed of the networks, the sub-environments (k gets seed + k) and the sampling.
        backend: ``"reduced"`` (the native vector env) or ``"rigid"`` (sub-envs stepped in turn).
        num_envs: sub-environments.
        extra_targets: training targets drawn beyond the library's (same generator,
            ``target_seed``); 0 trains on the library's 16 alone.
        target_seed: the seed of those extra targets.
        checkpoint_every: steps between checkpoints.
        eval_every: steps between evaluations (loop error on the library's training targets).
        net_arch: hidden layer widths of the policy and value networks.
        dead_band: :func:`dead_band`'s width (0: none).
        env: the environment's arguments (:data:`TRAIN_ENV`).
        hyper: the algorithm's keyword arguments (:data:`HYPER`).
        twin_reward: 0 (the environment's own reward) or the scale of the twin's reward at
            the residual level (:class:`~softventricle.controllers.rl.wrappers.TwinReward`;
            :data:`RESIDUAL_TWIN_REWARD`).
    """

    preset: str = "tcpa"
    algo: str = "ppo"
    steps: int = DEFAULT_STEPS["ppo"]
    seed: int = 0
    backend: str = "reduced"
    num_envs: int = 32
    extra_targets: int = 1024
    target_seed: int = 1
    checkpoint_every: int = 100_000
    eval_every: int = 100_000
    net_arch: tuple[int, ...] = (64, 64)
    dead_band: float = DEAD_BAND
    env: dict[str, Any] = field(default_factory=lambda: dict(TRAIN_ENV))
    hyper: dict[str, Any] = field(default_factory=dict)
    twin_reward: float = 0.0

    def validate(self) -> TrainConfig:
        """The config with the algorithm's defaults filled in.

        Raises:
            ValueError: naming the field, for a value out of range.
        """
        if self.algo not in ALGOS:
            raise ValueError(f"algo={self.algo!r} is not valid; valid: {', '.join(ALGOS)}")
        get_preset(self.preset)
        if self.backend not in ("reduced", "rigid"):
            raise ValueError(f"backend={self.backend!r} is not valid; valid: reduced, rigid")
        for name in ("steps", "num_envs", "checkpoint_every", "eval_every"):
            v = getattr(self, name)
            if not (isinstance(v, int) and v >= 1):
                raise ValueError(f"{name}={v!r} is out of range: must be a whole number ≥ 1")
        if not (isinstance(self.seed, int) and not isinstance(self.seed, bool)
                and 0 <= self.seed < MAX_SEED - self.num_envs):
            raise ValueError(f"seed={self.seed!r} is out of range: must be a whole number in [0, "
                             f"{MAX_SEED - self.num_envs}) (sub-environment k is seeded seed + k, below 2^32)")
        tw = self.twin_reward
        if isinstance(tw, bool) or not isinstance(tw, int | float) or not (np.isfinite(tw) and tw >= 0):
            raise ValueError(f"twin_reward={tw!r} is out of range: must be a finite number ≥ 0 (0: the env's reward)")
        if tw and not (self.residual and self.backend == "reduced"):
            raise ValueError(f"twin_reward={tw!r}: the twin runs at the residual level on the reduced backend only "
                             "(its zero action is the baseline schedule; 0 elsewhere)")
        if not (isinstance(self.extra_targets, int) and self.extra_targets >= 0):
            raise ValueError(f"extra_targets={self.extra_targets!r} is out of range: must be a whole number ≥ 0")
        if self.cycle_level:
            from softventricle.envs.cycle_env import knob_bounds

            knob_bounds(get_preset(self.preset).kind)
            if self.backend != "reduced":
                raise ValueError(f"backend={self.backend!r}: the cycle level trains on the reduced model only "
                                 "(its policies then drive either backend; --level step trains on the rigid one)")
        table = CYCLE_HYPER if self.cycle_level else (RESIDUAL_HYPER if self.residual else HYPER)
        hyper = {**table[self.algo], **self.hyper}
        return replace(self, hyper=hyper, net_arch=tuple(self.net_arch))

    @property
    def cycle_level(self) -> bool:
        """Whether the policy decides once per cycle (:mod:`~softventricle.controllers.cycle_policy`)."""
        return bool(self.env.get("cycle", False))

    @property
    def residual(self) -> bool:
        """Whether the policy corrects a baseline schedule (:data:`RESIDUAL_TRAIN_ENV`)."""
        return self.env.get("baseline") is not None

    @property
    def level(self) -> str:
        """The run's level (:data:`LEVELS`)."""
        return "cycle" if self.cycle_level else ("residual" if self.residual else "step")

    @property
    def off_policy(self) -> bool:
        """Whether the algorithm learns from a replay buffer (checkpointed with the model)."""
        return self.algo in OFF_POLICY

    def to_json(self) -> dict[str, Any]:
        """Plain data."""
        d = asdict(self)
        d["net_arch"] = list(self.net_arch)
        return d


def default_config(preset: str, algo: str, level: str = "cycle", **overrides) -> TrainConfig:
    """The shipped training set-up for ``preset``, ``algo`` and ``level`` (:data:`LEVELS`).

    Cycle level: :data:`CYCLE_TRAIN_ENV`, :data:`CYCLE_HYPER`, :data:`CYCLE_NUM_ENVS`,
    :data:`CYCLE_STEPS`, checkpoints and evaluations every 25,600 cycles. Step level:
    :data:`TRAIN_ENV`, :data:`HYPER`, :data:`NUM_ENVS`, :data:`DEFAULT_STEPS`. Residual:
    :data:`RESIDUAL_TRAIN_ENV`, :data:`RESIDUAL_HYPER`, the twin's reward
    (:data:`RESIDUAL_TWIN_REWARD`), no dead band (the integral residual law leaves a neutral
    baseline command as it is).
    """
    if algo not in ALGOS:
        raise ValueError(f"algo={algo!r} is not valid; valid: {', '.join(ALGOS)}")
    if level not in LEVELS:
        raise ValueError(f"level={level!r} is not valid; valid: {', '.join(LEVELS)}")
    if level == "step":
        base = {"num_envs": NUM_ENVS[algo], "steps": DEFAULT_STEPS[algo]}
    elif level == "residual":
        kind = get_preset(preset).kind
        base = {"num_envs": NUM_ENVS[algo], "steps": DEFAULT_STEPS[algo], "env": dict(RESIDUAL_TRAIN_ENV),
                "dead_band": 0.0, "extra_targets": RESIDUAL_EXTRA_TARGETS[kind]}
        base["twin_reward"] = RESIDUAL_TWIN_REWARD
    else:
        base = {"num_envs": CYCLE_NUM_ENVS, "steps": CYCLE_STEPS[algo], "env": dict(CYCLE_TRAIN_ENV),
                "hyper": dict(CYCLE_HYPER[algo]), "checkpoint_every": 25_600, "eval_every": 25_600,
                "dead_band": 0.0}
    base.update({k: v for k, v in overrides.items() if v is not None})
    return TrainConfig(preset=preset, algo=algo, **base).validate()


def algo_class(algo: str):
    """The stable-baselines3 class of ``algo`` (imports torch)."""
    from stable_baselines3 import PPO, SAC, TD3

    return {"ppo": PPO, "sac": SAC, "td3": TD3}[algo]
