"""One seeded training run in a run folder, resumable (:func:`train`)."""

from __future__ import annotations

import dataclasses
from pathlib import Path

from softventricle.controllers.rl.config import TrainConfig, algo_class
from softventricle.controllers.rl.runs import (
    WallClock,
    check_checkpoint,
    latest_checkpoint,
    policy_metadata,
    save_checkpoint,
    write_json,
)
from softventricle.controllers.rl.training_env import make_vec_env, training_pool, write_pool
from softventricle.envs.targets import library_targets
from softventricle.models.datafiles import atomic_write, read_json


def check_run_folder(cfg: TrainConfig, out: Path, resume: bool) -> dict | None:
    """The checkpoint a run resumes from (None for a fresh run), checked before anything is set up.

    Raises:
        ValueError: for an ``out`` that is not a directory, a resume without a checkpoint or
            with another config, or an ``out`` that already holds a run (without ``resume``).
    """
    out = Path(out)
    saved = out / "config.json"
    if out.exists() and not out.is_dir():
        raise ValueError(f"out={str(out)!r} is not a directory")
    entry = latest_checkpoint(out) if resume else None
    if resume:
        if entry is None or not saved.is_file():
            raise ValueError(f"--resume: {out} holds no checkpoint to resume from")
        check_checkpoint(out, entry, cfg.algo)
        before = read_json(saved, "a training run's config", ("algo", "preset"))
        now = cfg.to_json()
        fields = {f.name: f for f in dataclasses.fields(TrainConfig)}  # a field newer than the run: its default
        default = {k: f.default for k, f in fields.items() if f.default is not dataclasses.MISSING}
        diff = [k for k in now if k != "steps" and before.get(k, default.get(k)) != now[k]]
        if diff:
            raise ValueError(f"--resume: the run in {out} was started with other settings ({', '.join(diff)})")
    elif entry is not None or (out / "checkpoints").is_dir():
        raise ValueError(f"out={str(out)!r} already holds a training run: pass --resume or another --out")
    return entry


TENSORBOARD_EXTRA = "tensorboard"
"""The optional extra that ``--tensorboard`` needs (``pip install 'softventricle[tensorboard]'``)."""


def check_tensorboard() -> None:
    """Check that TensorBoard's writer is installed (before anything is built).

    Raises:
        ValueError: naming the extra to install.
    """
    import importlib.util

    if importlib.util.find_spec("tensorboard") is None:
        raise ValueError(f"--tensorboard needs the optional extra {TENSORBOARD_EXTRA!r}, which is not installed: "
                         f"pip install 'softventricle[{TENSORBOARD_EXTRA}]'")


def train(cfg: TrainConfig, out: str | Path, resume: bool = False, progress: bool | str | None = True,
          command: str | None = None, tensorboard: str | Path | None = None) -> Path:
    """Train (or, with ``resume``, continue) and write ``policy.zip`` + ``policy.json`` in ``out``.

    Args:
        cfg: the run's configuration (:func:`~softventricle.controllers.rl.config.default_config`).
        out: the run folder (config, training targets, checkpoints, ``progress.csv``, policy).
        resume: continue from the newest complete checkpoint in ``out``; the config must be
            the one saved there (``steps`` may grow).
        progress: ``"bar"`` (or True) a tqdm bar, ``"log"`` periodic lines on stderr, None (or
            False) nothing (:class:`~softventricle.controllers.rl.callbacks.Progress`).
        command: the command line to record in the policy's metadata.
        tensorboard: a folder for SB3's TensorBoard logs besides ``progress.csv`` (needs the
            ``tensorboard`` extra; :func:`check_tensorboard`).

    Returns:
        The path of ``policy.zip``.

    Raises:
        ValueError: for a bad config, a resume without a checkpoint or with another config,
            or an ``out`` that already holds a run (without ``resume``).
    """
    import torch

    cfg = cfg.validate()
    out = Path(out)
    if tensorboard is not None:
        check_tensorboard()
    entry = check_run_folder(cfg, out, resume)  # before anything is set up or written
    out.mkdir(parents=True, exist_ok=True)
    for part in out.glob("**/.*.tmp*"):  # leftovers of a killed write (models.datafiles.atomic_write)
        part.unlink(missing_ok=True)
    write_json(out / "config.json", cfg.to_json())
    torch.set_num_threads(1)  # one thread: on 2 shared cores a second one spins and slows everything
    clock = WallClock(float(entry.get("wall_s", 0.0)) if entry else 0.0)

    pool = training_pool(cfg)
    targets_file = out / "train_targets.json"
    write_pool(targets_file, cfg.preset, pool)
    env = make_vec_env(cfg, targets_file)
    Algo = algo_class(cfg.algo)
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
        sigma = hyper.pop("action_noise_sigma", None)
        if sigma is not None:  # TD3's exploration: Gaussian noise on the deterministic action
            import numpy as np
            from stable_baselines3.common.noise import NormalActionNoise

            dim = env.action_space.shape[0]
            hyper["action_noise"] = NormalActionNoise(np.zeros(dim), float(sigma) * np.ones(dim))
        model = Algo("MlpPolicy", env, seed=cfg.seed, device="cpu", verbose=0, policy_kwargs=policy_kwargs, **hyper)
        done = 0
    from stable_baselines3.common.callbacks import CallbackList
    from stable_baselines3.common.logger import Logger

    from softventricle.controllers.rl.callbacks import Checkpoints, CSVLog, Evaluate, Progress

    writers = [CSVLog(out / "progress.csv", keep_until=done if resume else None)]
    if tensorboard is not None:
        from stable_baselines3.common.logger import TensorBoardOutputFormat

        writers.append(TensorBoardOutputFormat(str(tensorboard)))
    model.set_logger(Logger(str(out), writers))
    callbacks = CallbackList([Checkpoints(cfg, out, clock),
                              Evaluate(cfg, out, list(library_targets(cfg.preset, "train"))),
                              Progress(cfg, progress)])
    if cfg.steps > done:
        model.learn(total_timesteps=cfg.steps - done, callback=callbacks, reset_num_timesteps=entry is None,
                    log_interval=1)
    ckpt = save_checkpoint(model, out, cfg, clock)
    wall = float(latest_checkpoint(out)["wall_s"])
    from softventricle.controllers.rl.policies import policy_observation_names

    meta = policy_metadata(cfg, policy_observation_names(cfg), int(model.num_timesteps), wall, command)
    with atomic_write(out / "policy.zip") as tmp:
        tmp.write_bytes(ckpt.read_bytes())
    write_json(out / "policy.json", meta)
    return out / "policy.zip"
