"""PPO and SAC from stable-baselines3 on the project's environments, and their policies.

The package is split along its concerns:

* :mod:`~softventricle.controllers.rl.config` — the algorithms, hyper-parameters and training
  environments' arguments (:class:`TrainConfig`, :func:`default_config`), the action dead band;
* :mod:`~softventricle.controllers.rl.runs` — the run folder: atomic writes, checkpoints,
  the wall clock, the policy's metadata;
* :mod:`~softventricle.controllers.rl.training_env` — the environments a run trains and is
  monitored on;
* :mod:`~softventricle.controllers.rl.callbacks` and :mod:`~softventricle.controllers.rl.wrappers` — the
  stable-baselines3 callbacks, log writer and action wrapper;
* :mod:`~softventricle.controllers.rl.training` — :func:`train`, one seeded, resumable run;
* :mod:`~softventricle.controllers.rl.policies` — :func:`load_policy`, :class:`Policy` and the
  controllers that drive an environment with one.

Importing this package imports neither torch nor stable-baselines3 (the CLI checks its
arguments first). docs/controllers.md gives the training set-up and why.
"""

from __future__ import annotations

from softventricle.controllers.rl.config import (
    ALGOS,
    CYCLE_HYPER,
    CYCLE_NUM_ENVS,
    CYCLE_STEPS,
    CYCLE_TRAIN_ENV,
    DEAD_BAND,
    DEFAULT_STEPS,
    HYPER,
    LEVELS,
    MAX_SEED,
    NUM_ENVS,
    OFF_POLICY,
    POLICY_DIR,
    POLICY_FORMAT,
    RESIDUAL_HYPER,
    RESIDUAL_TRAIN_ENV,
    RESIDUAL_TWIN_REWARD,
    TRAIN_ENV,
    TrainConfig,
    dead_band,
    default_config,
)
from softventricle.controllers.rl.policies import (
    CycleLevel,
    Policy,
    PolicyController,
    load_policy,
    policy_observation_names,
    shipped_policy,
)
from softventricle.controllers.rl.runs import (
    WallClock,
    check_archive,
    check_checkpoint,
    latest_checkpoint,
    policy_metadata,
    reproduce_command,
    save_checkpoint,
    save_model,
    versions,
    write_json,
)
from softventricle.controllers.rl.training import check_run_folder, train

__all__ = [
    "ALGOS", "CYCLE_HYPER", "CYCLE_NUM_ENVS", "CYCLE_STEPS", "CYCLE_TRAIN_ENV", "DEAD_BAND", "DEFAULT_STEPS", "HYPER",
    "LEVELS", "MAX_SEED", "NUM_ENVS", "OFF_POLICY", "POLICY_DIR", "POLICY_FORMAT", "RESIDUAL_HYPER",
    "RESIDUAL_TRAIN_ENV", "RESIDUAL_TWIN_REWARD", "TRAIN_ENV", "CycleLevel",
    "Policy", "PolicyController", "TrainConfig", "WallClock", "check_archive", "check_checkpoint", "check_run_folder",
    "dead_band", "default_config", "latest_checkpoint", "load_policy", "policy_metadata", "policy_observation_names",
    "reproduce_command", "save_checkpoint", "save_model", "shipped_policy", "train", "versions", "write_json",
]
