"""The training loop's stable-baselines3 callbacks and log writer: checkpoints, evaluation, progress, CSV.

Imported by :func:`softventricle.controllers.rl.training.train` (it pulls in torch).
"""

from __future__ import annotations

import csv
import io
import json
from pathlib import Path
from typing import Any

import numpy as np
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.logger import KVWriter

from softventricle.controllers.rl.config import TrainConfig
from softventricle.controllers.rl.runs import WallClock, save_checkpoint, save_model, write_json
from softventricle.controllers.rl.training_env import quick_loop_error
from softventricle.envs.targets import TargetLoop
from softventricle.models.datafiles import write_text_atomic


class CSVLog(KVWriter):
    """A log writer that appends to ``progress.csv`` across resumed sessions.

    SB3's own CSV writer truncates its file when it opens it; this one keeps the rows of
    earlier sessions up to the step a run resumes from, and rewrites the file (atomically)
    whenever a new column appears.
    """

    def __init__(self, path: Path, keep_until: int | None = None) -> None:
        self.path = Path(path)
        self.rows: list[dict[str, Any]] = []
        if keep_until is not None and self.path.is_file():
            with self.path.open(newline="") as fh:
                for row in csv.DictReader(fh):
                    if float(row.get("time/total_timesteps") or 0) <= keep_until:
                        self.rows.append(row)
        self.keys: list[str] = sorted({k for r in self.rows for k in r})
        write_text_atomic(self.path, _csv_text(self.keys, self.rows))

    def write(self, key_values: dict[str, Any], key_excluded: dict[str, tuple[str, ...]], step: int = 0) -> None:
        """Append one row (SB3's KVWriter interface)."""
        row = {k: v for k, v in key_values.items() if isinstance(v, int | float | str | np.number)
               and not (key_excluded.get(k) and "csv" in key_excluded[k])}
        self.rows.append(row)
        if set(row) - set(self.keys):
            self.keys = sorted(set(self.keys) | set(row))
            write_text_atomic(self.path, _csv_text(self.keys, self.rows))
        else:
            with self.path.open("a", newline="") as fh:
                fh.write(_csv_text(self.keys, [row], header=False))

    def close(self) -> None:
        """Nothing is held open."""


def _csv_text(keys: list[str], rows: list[dict[str, Any]], header: bool = True) -> str:
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=keys, extrasaction="ignore", lineterminator="\n")
    if header:
        w.writeheader()
    for r in rows:
        w.writerow(r)
    return buf.getvalue()


class _Every(BaseCallback):
    """Calls :meth:`fire` whenever the step count passes a multiple of ``every``."""

    def __init__(self, every: int) -> None:
        super().__init__()
        self.every, self.next = every, every

    def _on_training_start(self) -> None:
        self.next = (self.num_timesteps // self.every + 1) * self.every

    def _on_step(self) -> bool:
        if self.num_timesteps >= self.next:
            self.next = (self.num_timesteps // self.every + 1) * self.every
            self.fire()
        return True

    def fire(self) -> None:
        raise NotImplementedError


class Checkpoints(_Every):
    """Save the model (and SAC's replay buffer) atomically every ``checkpoint_every`` steps."""

    def __init__(self, cfg: TrainConfig, out: Path, clock: WallClock) -> None:
        super().__init__(cfg.checkpoint_every)
        self.cfg, self.out, self.clock = cfg, out, clock

    def fire(self) -> None:
        """Write a checkpoint."""
        save_checkpoint(self.model, self.out, self.cfg, self.clock)


class Evaluate(_Every):
    """Every ``eval_every`` steps: the deterministic policy's loop error on the training targets.

    Logged as ``eval/loop_error``; the best so far is kept as ``best.zip`` (with ``best.json``).
    Only training targets are used, so nothing of the held-out set steers the run. Where a
    zero action has a meaning — the cycle level's zero correction (the nominal knobs) and the
    residual level's baseline schedule — the same measurement of that zero policy is logged
    beside it as ``eval/baseline_loop_error``, so the log shows whether the policy beats it.
    """

    def __init__(self, cfg: TrainConfig, out: Path, targets: list[TargetLoop]) -> None:
        super().__init__(cfg.eval_every)
        self.cfg, self.out, self.targets = cfg, out, targets
        self.baseline: float | None = None

    def fire(self) -> None:
        """Evaluate, log, keep the best."""
        err = quick_loop_error(self.model, self.cfg, self.targets)
        self.logger.record("eval/loop_error", err)
        if self.cfg.cycle_level or self.cfg.residual:
            if self.baseline is None:
                self.baseline = quick_loop_error(ZeroPolicy(self.model.action_space.shape), self.cfg, self.targets)
            self.logger.record("eval/baseline_loop_error", self.baseline)
        best = self.out / "best.json"
        if not best.is_file() or err < json.loads(best.read_text())["loop_error"]:
            save_model(self.model, self.out / "best.zip")
            write_json(best, {"loop_error": err, "steps": int(self.num_timesteps)})


PROGRESS_MODES: tuple[str | None, ...] = (None, "bar", "log")
"""How training reports progress: not at all, a tqdm bar (a terminal), or log lines (a log file)."""

LOG_EVERY = 0.1
"""Off a terminal, one progress line per tenth of the run (and at its end)."""


class ZeroPolicy:
    """The policy that always answers zero (``predict`` as SB3's): the zero correction, the baseline."""

    def __init__(self, shape: tuple[int, ...]) -> None:
        self.shape = tuple(shape)

    def predict(self, obs, deterministic: bool = True):
        """Zeros, one row per observation row."""
        obs = np.asarray(obs)
        return np.zeros((obs.shape[0], *self.shape) if obs.ndim > 1 else self.shape, np.float32), None


class Progress(BaseCallback):
    """Progress on stderr: a tqdm bar on a terminal (``"bar"``), else periodic log lines (``"log"``).

    A log line reads ``ppo tcpa: 12,800/25,600 steps (50 %), 41 s, 312 steps/s``, one per
    :data:`LOG_EVERY` of the run and one at its end, so a job's log file shows where a run is
    without a bar's carriage returns.
    """

    def __init__(self, cfg: TrainConfig, show: bool | str | None) -> None:
        super().__init__()
        mode = "bar" if show is True else (None if show is False else show)
        if mode not in PROGRESS_MODES:
            raise ValueError(f"progress={show!r} is not valid; valid: None, 'bar', 'log' (or True, False)")
        self.cfg, self.mode, self.bar = cfg, mode, None

    def _on_training_start(self) -> None:
        import time

        from tqdm import tqdm

        self.bar = tqdm(total=self.cfg.steps, initial=self.num_timesteps, unit="step",
                        desc=f"{self.cfg.algo} {self.cfg.preset}", disable=self.mode != "bar", smoothing=0.05)
        self.shown = self.num_timesteps  # counted here: a disabled bar of tqdm's floor release keeps no count
        self.start_steps, self.t0, self.clock = self.num_timesteps, time.perf_counter(), time.perf_counter
        self.every = max(1, int(LOG_EVERY * self.cfg.steps))
        self.next_line = (self.num_timesteps // self.every + 1) * self.every
        self.logged = self.num_timesteps

    def _on_step(self) -> bool:
        self.bar.update(self.num_timesteps - self.shown)
        self.shown = self.num_timesteps
        if self.mode == "log" and self.num_timesteps >= self.next_line:
            self.next_line = (self.num_timesteps // self.every + 1) * self.every
            self.log_line()
        return True

    def log_line(self) -> None:
        """One progress line on stderr (flushed)."""
        import sys

        dt = self.clock() - self.t0
        rate = (self.num_timesteps - self.start_steps) / dt if dt > 0 else 0.0
        print(f"{self.cfg.algo} {self.cfg.preset}: {self.num_timesteps:,}/{self.cfg.steps:,} steps "
              f"({100.0 * self.num_timesteps / self.cfg.steps:.0f} %), {dt:.0f} s, {rate:.0f} steps/s",
              file=sys.stderr, flush=True)
        self.logged = self.num_timesteps

    def _on_training_end(self) -> None:
        self.bar.close()
        if self.mode == "log" and self.num_timesteps != self.logged:
            self.log_line()
