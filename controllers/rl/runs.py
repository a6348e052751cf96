"""A training run's folder: atomic writes, checkpoints, the wall clock, the policy's metadata.

The folder holds ``config.json``, ``train_targets.json``, ``checkpoints/`` (the newest two,
``latest.json`` naming the newest complete one), ``progress.csv``, ``best.zip`` and at the end
``policy.zip`` with ``policy.json``. Every file is written to a temporary name and renamed, so
a kill at any moment leaves the previous complete file. Nothing here imports torch until a
model is saved.
"""

from __future__ import annotations

import json
import platform
import time
import zipfile
from pathlib import Path
from typing import Any

import numpy as np

from softventricle.controllers.rl.config import POLICY_FORMAT, TrainConfig
from softventricle.models.datafiles import atomic_write, read_json, write_text_atomic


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


class WallClock:
    """The training wall time of a run across its sessions (s): the earlier sessions' plus this one's.

    One per :func:`~softventricle.controllers.rl.training.train` call, so that a process can
    train any number of runs.
    """

    def __init__(self, before_s: float = 0.0) -> None:
        self.start, self.before_s = time.monotonic(), float(before_s)

    def seconds(self) -> float:
        """The run's wall time so far."""
        return self.before_s + time.monotonic() - self.start


def save_checkpoint(model, out: Path, cfg: TrainConfig, clock: WallClock | None = None) -> Path:
    """Save ``model`` (and SAC's or TD3's replay buffer) as the newest checkpoint, atomically.

    The files are written to temporary names and renamed; ``checkpoints/latest.json`` is
    replaced only after they are complete, so a kill at any moment leaves the previous
    checkpoint as the latest. ``clock`` gives the run's wall time recorded with it.
    """
    d = Path(out) / "checkpoints"
    d.mkdir(parents=True, exist_ok=True)
    steps = int(model.num_timesteps)
    name = f"step-{steps:010d}"
    save_model(model, d / f"{name}.zip")
    entry = {"steps": steps, "model": f"{name}.zip", "wall_s": round((clock or WallClock()).seconds(), 2)}
    if cfg.off_policy:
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
    wall = entry.get("wall_s", 0.0)
    if isinstance(wall, bool) or not isinstance(wall, int | float) or not np.isfinite(wall) or wall < 0:
        raise ValueError(f"{f}: wall_s={wall!r} is not a number of seconds ≥ 0")
    return entry


def check_checkpoint(out: Path, entry: dict[str, Any], algo: str) -> None:
    """Check that the files of a checkpoint entry are there and complete, before anything is set up.

    Raises:
        ValueError: naming the file, for a missing model (or replay buffer of an off-policy
            algorithm) or one that is not a complete stable-baselines3 archive.
    """
    from softventricle.controllers.rl.config import OFF_POLICY

    d = Path(out) / "checkpoints"
    off = algo in OFF_POLICY
    if off and "replay" not in entry:
        raise ValueError(f"{d / 'latest.json'}: a {algo.upper()} checkpoint needs its replay buffer (no key 'replay')")
    files = [entry["model"]] + ([entry["replay"]] if off else [])
    for name in files:
        path = d / str(name)
        if Path(str(name)).name != str(name) or not path.is_file():
            raise ValueError(f"{path}: the checkpoint's file is missing (checkpoints/latest.json names it)")
    check_archive(d / entry["model"], "checkpoint")


def check_archive(path: Path, what: str = "policy") -> None:
    """Check that ``path`` is a complete stable-baselines3 model archive (read, CRCs checked).

    Raises:
        ValueError: naming the file, for one that is not a zip archive, is truncated or
            corrupt, or holds no model.
    """
    try:
        with zipfile.ZipFile(path) as z:
            bad = z.testzip()
            names = set(z.namelist())
    except (zipfile.BadZipFile, OSError, EOFError) as exc:
        raise ValueError(f"{path}: not a complete {what} ({exc})") from None
    if bad is not None or not {"data", "policy.pth"} <= names:
        raise ValueError(f"{path}: not a complete {what} (" + (f"{bad} is corrupt" if bad else
                                                              "no model data in the archive") + ")")


def reproduce_command(cfg: TrainConfig) -> str:
    """The ``ventricle train`` command that reproduces a run of ``cfg`` (with the shipped defaults)."""
    return (f"ventricle train --preset {cfg.preset} --algo {cfg.algo} --level {cfg.level} "
            f"--steps {cfg.steps} --backend {cfg.backend} --seed {cfg.seed}")


def policy_metadata(cfg: TrainConfig, names: tuple[str, ...], steps: int, wall_s: float,
                    command: str | None) -> dict[str, Any]:
    """The metadata of a trained policy (``policy.json``)."""
    import torch

    return {"format": POLICY_FORMAT, "preset": cfg.preset, "algo": cfg.algo, "backend": cfg.backend,
            "seed": cfg.seed, "steps": steps, "observation": list(names), "env": cfg.env,
            "dead_band": cfg.dead_band,
            "train_wall_s": round(wall_s, 1), "torch_threads": int(torch.get_num_threads()), "versions": versions(),
            "command": command or reproduce_command(cfg), "config": cfg.to_json()}
