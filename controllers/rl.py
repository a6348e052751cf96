"""PPO and SAC from stable-baselines3 on the native vectorised environment, and their policies.

:func:`train` runs one seeded training in an output folder: checkpoints written atomically
every ``checkpoint_every`` steps (``--resume`` continues from the newest complete one), an
evaluation callback, a CSV log (``progress.csv``) and a tqdm progress bar. It ends with the
policy file pair ``policy.zip`` (stable-baselines3) and ``policy.json`` (its metadata: the
preset, the backend, the seed, the environment it was trained in, the observation layout,
the package versions and the command that reproduces it).

:func:`load_policy` reads such a pair; :meth:`Policy.controller` checks it against the
environment it is asked to drive and refuses another preset or observation layout with a
``ValueError``. docs/controllers.md gives the training set-up and why.
"""

from __future__ import annotations

import json
import math
import platform
import time
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from softventricle.envs import EPISODE_CYCLES
from softventricle.envs.targets import TargetLoop, library_targets
from softventricle.envs.task import observation_names
from softventricle.models.datafiles import atomic_write, read_json, write_text_atomic
from softventricle.models.physics.parameters import get_preset

ALGOS: tuple[str, ...] = ("ppo", "sac")
"""The reinforcement-learning algorithms (stable-baselines3)."""

POLICY_FORMAT = 1
"""Version of the policy metadata (``policy.json``)."""

POLICY_DIR = Path(__file__).resolve().parent / "policies"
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
"""The cycle-level training environment (:class:`~softventricle.controllers.cycle_policy.CycleVecEnv`):
one decision per cycle, the schedule's knobs as a correction of the nominal optimum that
each decision moves by at most a quarter of its range (``incremental``, an integrating law), each
target on its own plant with R2 randomised ±30 %, the physics at the evaluation's 0.1 s."""

LEVELS: tuple[str, ...] = ("cycle", "step")
"""What a policy decides: the schedule's knobs once per cycle (``cycle``, the shipped
policy's) or the actuator command every 0.5 s (``step``)."""

HYPER: dict[str, dict[str, Any]] = {
    "ppo": {"n_steps": 64, "batch_size": 1024, "n_epochs": 5, "gamma": 0.98, "gae_lambda": 0.95,
            "learning_rate": 3e-4},
    "sac": {"buffer_size": 200_000, "batch_size": 256, "learning_starts": 2_000, "train_freq": 1,
            "gradient_steps": 2, "gamma": 0.98, "learning_rate": 3e-4},
}
"""Hyperparameters of each algorithm (stable-baselines3 keyword arguments), per-step level."""

CYCLE_HYPER: dict[str, dict[str, Any]] = {
    "ppo": {"n_steps": 10, "batch_size": 512, "n_epochs": 10, "gamma": 0.9, "gae_lambda": 0.9,
            "learning_rate": "linear:3e-4", "policy_kwargs": {"log_std_init": -0.5}},
    "sac": {"buffer_size": 100_000, "batch_size": 256, "learning_starts": 2_560, "train_freq": 1,
            "gradient_steps": 4, "gamma": 0.9, "learning_rate": 3e-4},
}
"""Hyperparameters at the cycle level: one rollout is one 10-cycle episode of every sub-env,
a short horizon (γ = 0.9), a small initial exploration (the knobs' corrections are small), and
a learning rate decaying linearly to zero over the run (``"linear:LR"``; the last updates
then refine rather than move the policy)."""

NUM_ENVS = {"ppo": 32, "sac": 8}
"""Sub-environments per algorithm (per-step level)."""

CYCLE_NUM_ENVS = 256
"""Sub-environments at the cycle level (one batched call steps them all; 256 is where the
numpy calls stop dominating)."""

DEFAULT_STEPS = {"ppo": 3_000_000, "sac": 300_000}
"""Training steps of ``ventricle train --level step`` without ``--steps``."""

CYCLE_STEPS = {"ppo": 256_000, "sac": 51_200}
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
        algo: ``"ppo"`` or ``"sac"``.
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
        if not (isinstance(self.extra_targets, int) and self.extra_targets >= 0):
            raise ValueError(f"extra_targets={self.extra_targets!r} is out of range: must be a whole number ≥ 0")
        if self.cycle_level:
            from softventricle.controllers.cycle_policy import knob_bounds

            knob_bounds(get_preset(self.preset).kind)
            if self.backend != "reduced":
                raise ValueError(f"backend={self.backend!r}: the cycle level trains on the reduced model only "
                                 "(its policies then drive either backend; --level step trains on the rigid one)")
        hyper = {**(CYCLE_HYPER if self.cycle_level else HYPER)[self.algo], **self.hyper}
        return replace(self, hyper=hyper, net_arch=tuple(self.net_arch))

    @property
    def cycle_level(self) -> bool:
        """Whether the policy decides once per cycle (:mod:`~softventricle.controllers.cycle_policy`)."""
        return bool(self.env.get("cycle", False))

    def to_json(self) -> dict[str, Any]:
        """Plain data."""
        d = asdict(self)
        d["net_arch"] = list(self.net_arch)
        return d


def default_config(preset: str, algo: str, level: str = "cycle", **overrides) -> TrainConfig:
    """The shipped training set-up for ``preset``, ``algo`` and ``level`` (:data:`LEVELS`).

    Cycle level: :data:`CYCLE_TRAIN_ENV`, :data:`CYCLE_HYPER`, :data:`CYCLE_NUM_ENVS`,
    :data:`CYCLE_STEPS`, checkpoints and evaluations every 25,600 cycles. Step level:
    :data:`TRAIN_ENV`, :data:`HYPER`, :data:`NUM_ENVS`, :data:`DEFAULT_STEPS`.
    """
    if algo not in ALGOS:
        raise ValueError(f"algo={algo!r} is not valid; valid: {', '.join(ALGOS)}")
    if level not in LEVELS:
        raise ValueError(f"level={level!r} is not valid; valid: {', '.join(LEVELS)}")
    if level == "step":
        base = {"num_envs": NUM_ENVS[algo], "steps": DEFAULT_STEPS[algo]}
    else:
        base = {"num_envs": CYCLE_NUM_ENVS, "steps": CYCLE_STEPS[algo], "env": dict(CYCLE_TRAIN_ENV),
                "hyper": dict(CYCLE_HYPER[algo]), "checkpoint_every": 25_600, "eval_every": 25_600,
                "dead_band": 0.0}
    base.update({k: v for k, v in overrides.items() if v is not None})
    return TrainConfig(preset=preset, algo=algo, **base).validate()


# --------------------------------------------------------------------------- files


def write_json(path: Path, data: Any) -> None:
    """Write JSON atomically (a kill leaves the old file or the whole new one)."""
    write_text_atomic(path, json.dumps(data, indent=1) + "\n")


def save_model(model, path: Path) -> None:
    """Save an SB3 model atomically."""
    with atomic_write(path) as tmp:
        model.save(tmp)


def versions() -> dict[str, str]:
    """Versions of the packages a policy depends on."""
    import gymnasium
    import stable_baselines3
    import torch

    from softventricle import __version__ as sv_version

    return {"softventricle": sv_version, "stable_baselines3": stable_baselines3.__version__,
            "torch": torch.__version__, "gymnasium": gymnasium.__version__, "numpy": np.__version__,
            "python": platform.python_version()}


# --------------------------------------------------------------------------- environments


def steps_per_episode(env_kwargs: dict[str, Any], t_cycle: float = 30.0) -> int:
    """Decisions in one training episode (:data:`~softventricle.envs.EPISODE_CYCLES` cycles)."""
    return EPISODE_CYCLES * round(t_cycle / env_kwargs.get("control_dt", 0.1))


def training_pool(cfg: TrainConfig) -> list[TargetLoop]:
    """The training targets: the library's training set and ``extra_targets`` more draws."""
    from softventricle.scripts.make_targets import training_targets

    pool = list(library_targets(cfg.preset, "train"))
    if cfg.extra_targets:
        pool += training_targets(cfg.preset, cfg.extra_targets, cfg.target_seed)
    return pool


def write_pool(path: Path, preset: str, pool: list[TargetLoop]) -> None:
    """Write targets as a one-preset library file (the environments' ``targets_file``)."""
    write_json(path, {"generator": "softventricle.controllers.rl.training_pool",
                      "presets": {preset: {"train": [t.to_dict() for t in pool], "held_out": []}}})


def make_vec_env(cfg: TrainConfig, targets_file: Path | str | None, target_set: str = "train"):
    """The training environment as a stable-baselines3 VecEnv (with episode statistics)."""
    from stable_baselines3.common.vec_env import DummyVecEnv, VecMonitor

    if cfg.cycle_level:
        from softventricle.controllers.cycle_policy import CycleVecEnv

        pool = library_targets(cfg.preset, target_set, targets_file)
        return VecMonitor(CycleVecEnv(cfg.preset, list(pool), cfg.num_envs, seed=cfg.seed,
                                      randomize=cfg.env["randomize"]["R2"], control_dt=cfg.env["control_dt"],
                                      incremental=cfg.env.get("incremental", False)))
    kw = dict(cfg.env, preset=cfg.preset, target_set=target_set,
              targets_file=None if targets_file is None else str(targets_file))
    n_steps = steps_per_episode(cfg.env)
    if cfg.backend == "reduced":
        from softventricle.controllers.sb3_tools import DeadBand
        from softventricle.envs.sb3 import SB3VecEnv
        from softventricle.envs.vector_env import VectorVentricleEnv

        vec = VectorVentricleEnv(num_envs=cfg.num_envs, max_episode_steps=n_steps, **kw)
        return VecMonitor(DeadBand(SB3VecEnv(vec), vec.kind, cfg.dead_band))
    import gymnasium as gym

    from softventricle.envs.ventricle_env import VentricleEnv

    def one(k: int):
        return lambda: gym.wrappers.TimeLimit(VentricleEnv(backend="rigid", **kw), n_steps)

    from softventricle.controllers.sb3_tools import DeadBand

    kind = get_preset(cfg.preset).kind
    return VecMonitor(DeadBand(DummyVecEnv([one(k) for k in range(cfg.num_envs)]), kind, cfg.dead_band))


# --------------------------------------------------------------------------- callbacks


def quick_loop_error(model, cfg: TrainConfig, targets: list[TargetLoop], seed: int = 10_000) -> float:
    """Mean last-cycle loop error of the deterministic policy on ``targets`` (training monitor).

    On the reduced training environment, one sub-env per target, seeded plants, one episode
    (:data:`~softventricle.envs.EPISODE_CYCLES` cycles), sampled at the policy's own control
    step; the evaluation of :mod:`softventricle.controllers.evaluate` measures at 0.1 s.
    A cycle-level policy runs on :class:`~softventricle.controllers.cycle_policy.CycleVecEnv`
    (u₀ the targets' generating schedules).
    """
    if cfg.cycle_level:
        from softventricle.controllers.cycle_policy import CycleVecEnv, final_loop_errors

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


# --------------------------------------------------------------------------- checkpoints


def _algo_class(algo: str):
    from stable_baselines3 import PPO, SAC

    return {"ppo": PPO, "sac": SAC}[algo]


def save_checkpoint(model, out: Path, cfg: TrainConfig) -> Path:
    """Save ``model`` (and SAC's replay buffer) as the newest checkpoint, atomically.

    The files are written to temporary names and renamed; ``checkpoints/latest.json`` is
    replaced only after they are complete, so a kill at any moment leaves the previous
    checkpoint as the latest.
    """
    d = out / "checkpoints"
    d.mkdir(parents=True, exist_ok=True)
    steps = int(model.num_timesteps)
    name = f"step-{steps:010d}"
    save_model(model, d / f"{name}.zip")
    entry = {"steps": steps, "model": f"{name}.zip", "wall_s": round(_SESSION[1] + time.monotonic() - _SESSION[0], 2)}
    if cfg.algo == "sac":
        with atomic_write(d / f"{name}.replay.pkl") as tmp:
            model.save_replay_buffer(tmp)
        entry["replay"] = f"{name}.replay.pkl"
    old = latest_checkpoint(out)
    write_json(d / "latest.json", entry)
    if old is not None:  # keep the newest two checkpoints
        for f in sorted(d.glob("step-*.zip"))[:-2] + sorted(d.glob("step-*.replay.pkl"))[:-1]:
            f.unlink(missing_ok=True)
    return d / entry["model"]


def latest_checkpoint(out: Path) -> dict[str, Any] | None:
    """The newest complete checkpoint's entry (``steps``, ``model``, ...), or None.

    Raises:
        ValueError: naming the file, if ``checkpoints/latest.json`` exists but is not a
            checkpoint entry (not JSON, a missing key, a step count that is not a whole number).
    """
    f = Path(out) / "checkpoints" / "latest.json"
    if not f.is_file():
        return None
    entry = read_json(f, "a checkpoint entry", ("steps", "model"))
    steps, model = entry["steps"], entry["model"]
    if isinstance(steps, bool) or not isinstance(steps, int) or steps < 0:
        raise ValueError(f"{f}: steps={steps!r} is not a whole number of steps ≥ 0")
    if not isinstance(model, str) or Path(model).name != model:
        raise ValueError(f"{f}: model={model!r} is not a file name in {f.parent}")
    return entry


def check_checkpoint(out: Path, entry: dict[str, Any], algo: str) -> None:
    """Check that the files of a checkpoint entry are there and complete, before anything is set up.

    Raises:
        ValueError: naming the file, for a missing model (or SAC replay buffer) or one that is not
            a complete stable-baselines3 archive.
    """
    d = Path(out) / "checkpoints"
    files = [entry["model"]] + ([entry["replay"]] if algo == "sac" else [])
    if algo == "sac" and "replay" not in entry:
        raise ValueError(f"{d / 'latest.json'}: a SAC checkpoint needs its replay buffer (no key 'replay')")
    for name in files:
        path = d / str(name)
        if not path.is_file():
            raise ValueError(f"{path}: the checkpoint's file is missing (checkpoints/latest.json names it)")
    check_archive(d / entry["model"], "checkpoint")


def check_archive(path: Path, what: str = "policy") -> None:
    """Check that ``path`` is a complete stable-baselines3 model archive (read, CRCs checked).

    Raises:
        ValueError: naming the file, for one that is not a zip archive, is truncated or
            corrupt, or holds no model.
    """
    import zipfile

    try:
        with zipfile.ZipFile(path) as z:
            bad = z.testzip()
            names = set(z.namelist())
    except (zipfile.BadZipFile, OSError, EOFError) as exc:
        raise ValueError(f"{path}: not a complete {what} ({exc})") from None
    if bad is not None or not {"data", "policy.pth"} <= names:
        raise ValueError(f"{path}: not a complete {what} (" + (f"{bad} is corrupt" if bad else
                                                              "no model data in the archive") + ")")


_SESSION = [time.monotonic(), 0.0]  # this session's start, and the wall time of the sessions before it (s)


# --------------------------------------------------------------------------- training


def train(cfg: TrainConfig, out: str | Path, resume: bool = False, progress: bool = True,
          command: str | None = None) -> Path:
    """Train (or, with ``resume``, continue) and write ``policy.zip`` + ``policy.json`` in ``out``.

    Args:
        cfg: the run's configuration (:func:`default_config`).
        out: the run folder (config, training targets, checkpoints, ``progress.csv``, policy).
        resume: continue from the newest complete checkpoint in ``out``; the config must be
            the one saved there (``steps`` may grow).
        progress: show the progress bar.
        command: the command line to record in the policy's metadata.

    Returns:
        The path of ``policy.zip``.

    Raises:
        ValueError: for a bad config, a resume without a checkpoint or with another config,
            or an ``out`` that already holds a run (without ``resume``).
    """
    import torch

    cfg = cfg.validate()
    out = Path(out)
    saved = out / "config.json"
    if out.exists() and not out.is_dir():
        raise ValueError(f"out={str(out)!r} is not a directory")
    entry = latest_checkpoint(out) if resume else None
    if resume:
        if entry is None or not saved.is_file():
            raise ValueError(f"--resume: {out} holds no checkpoint to resume from")
        check_checkpoint(out, entry, cfg.algo)  # before anything is set up or written
        before = read_json(saved, "a training run's config", ("algo", "preset"))
        now = cfg.to_json()
        diff = [k for k in now if k != "steps" and before.get(k) != now[k]]
        if diff:
            raise ValueError(f"--resume: the run in {out} was started with other settings ({', '.join(diff)})")
    elif entry is not None or (out / "checkpoints").is_dir():
        raise ValueError(f"out={str(out)!r} already holds a training run: pass --resume or another --out")
    out.mkdir(parents=True, exist_ok=True)
    for part in out.glob("**/.*.tmp*"):  # leftovers of a killed write (models.datafiles.atomic_write)
        part.unlink(missing_ok=True)
    write_json(saved, cfg.to_json())
    torch.set_num_threads(1)  # one thread: on 2 shared cores a second one spins and slows everything
    _SESSION[:] = [time.monotonic(), float(entry.get("wall_s", 0.0)) if entry else 0.0]

    pool = training_pool(cfg)
    targets_file = out / "train_targets.json"
    write_pool(targets_file, cfg.preset, pool)
    env = make_vec_env(cfg, targets_file)
    Algo = _algo_class(cfg.algo)
    if entry is not None:
        model = Algo.load(out / "checkpoints" / entry["model"], env=env, device="cpu")
        if "replay" in entry:
            model.load_replay_buffer(out / "checkpoints" / entry["replay"])
        model.set_random_seed(cfg.seed + int(entry["steps"]))
        done = int(entry["steps"])
    else:
        hyper = dict(cfg.hyper)
        lr = hyper.get("learning_rate")
        if isinstance(lr, str):  # "linear:LR": SB3 calls it with the fraction of the run left (1 → 0)
            lr0 = float(lr.split(":", 1)[1])
            hyper["learning_rate"] = lambda remaining, lr0=lr0: lr0 * remaining
        policy_kwargs = {"net_arch": list(cfg.net_arch), **hyper.pop("policy_kwargs", {})}
        model = Algo("MlpPolicy", env, seed=cfg.seed, device="cpu", verbose=0, policy_kwargs=policy_kwargs, **hyper)
        done = 0
    from stable_baselines3.common.callbacks import CallbackList
    from stable_baselines3.common.logger import Logger

    from softventricle.controllers.sb3_tools import Checkpoints, CSVLog, Evaluate, Progress

    model.set_logger(Logger(str(out), [CSVLog(out / "progress.csv", keep_until=done if resume else None)]))
    callbacks = CallbackList([Checkpoints(cfg, out), Evaluate(cfg, out, list(library_targets(cfg.preset, "train"))),
                              Progress(cfg, progress)])
    if cfg.steps > done:
        model.learn(total_timesteps=cfg.steps - done, callback=callbacks, reset_num_timesteps=entry is None,
                    log_interval=1)
    ckpt = save_checkpoint(model, out, cfg)
    wall = float(latest_checkpoint(out)["wall_s"])
    meta = policy_metadata(cfg, policy_observation_names(cfg), int(model.num_timesteps), wall, command)
    with atomic_write(out / "policy.zip") as tmp:
        tmp.write_bytes(ckpt.read_bytes())
    write_json(out / "policy.json", meta)
    return out / "policy.zip"


def policy_observation_names(cfg: TrainConfig) -> tuple[str, ...]:
    """The observation layout of a policy trained with ``cfg``."""
    if cfg.cycle_level:
        from softventricle.controllers.cycle_policy import OBS_NAMES

        return OBS_NAMES
    return observation_names(cfg.env.get("lookahead", 4), cfg.env.get("feedback_obs", False))


def reproduce_command(cfg: TrainConfig) -> str:
    """The ``ventricle train`` command that reproduces a run of ``cfg`` (with the shipped defaults)."""
    return (f"ventricle train --preset {cfg.preset} --algo {cfg.algo} --level {'cycle' if cfg.cycle_level else 'step'} "
            f"--steps {cfg.steps} --backend {cfg.backend} --seed {cfg.seed}")


def policy_metadata(cfg: TrainConfig, names: tuple[str, ...], steps: int, wall_s: float,
                    command: str | None) -> dict[str, Any]:
    """The metadata of a trained policy (``policy.json``)."""
    return {"format": POLICY_FORMAT, "preset": cfg.preset, "algo": cfg.algo, "backend": cfg.backend,
            "seed": cfg.seed, "steps": steps, "observation": list(names), "env": cfg.env,
            "dead_band": cfg.dead_band,
            "train_wall_s": round(wall_s, 1), "torch_threads": _threads(), "versions": versions(),
            "command": command or reproduce_command(cfg), "config": cfg.to_json()}


def _threads() -> int:
    import torch

    return int(torch.get_num_threads())


# --------------------------------------------------------------------------- policies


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
        return {k: env[k] for k in ("lookahead", "lookahead_dt", "feedback_obs") if k in env}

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
            from softventricle.controllers.cycle_policy import OBS_NAMES

            if list(m["observation"]) != list(OBS_NAMES):
                raise ValueError(f"policy {self.path.name} expects the cycle observation layout "
                                 f"{','.join(m['observation'])}; this version has {','.join(OBS_NAMES)}")
            return round(env.task.steps_per_cycle)
        if list(env.task.names) != list(m["observation"]):
            raise ValueError(f"policy {self.path.name} expects the observation layout "
                             f"{','.join(m['observation'])}; the environment has {','.join(env.task.names)}")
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
    model = _algo_class(meta["algo"]).load(path, device="cpu")
    expected = len(meta["observation"])
    if model.observation_space.shape != (expected,):
        raise ValueError(f"{path.name}: the network takes {model.observation_space.shape} observations, "
                         f"the metadata lists {expected}")
    return Policy(model, meta, path)
