"""``ventricle train`` conventions: progress off a terminal, ``--tensorboard``, the residual level."""

from __future__ import annotations

import importlib.util
import re

from softventricle.controllers import rl
from softventricle.scripts.cli import main


def test_tensorboard_without_the_extra_is_one_line_naming_it_before_anything_is_built(tmp_path, monkeypatch, capsys):
    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec", lambda name, *a: None if name == "tensorboard" else real(name, *a))
    out = tmp_path / "run"
    assert main(["train", "--preset", "tcpa", "--algo", "ppo", "--out", str(out), "--tensorboard",
                 str(tmp_path / "tb")]) == 2
    err = capsys.readouterr().err
    assert err == ("error: --tensorboard needs the optional extra 'tensorboard', which is not installed: "
                   "pip install 'softventricle[tensorboard]'\n")
    assert list(tmp_path.iterdir()) == []


def test_progress_off_a_terminal_is_periodic_log_lines(tmp_path, capsys):
    cfg = rl.TrainConfig(preset="sea", algo="ppo", steps=512, num_envs=4, extra_targets=0, checkpoint_every=256,
                         eval_every=100_000, net_arch=(16, 16), hyper={"n_steps": 32, "batch_size": 64, "n_epochs": 1})
    rl.train(cfg, tmp_path / "run", progress="log")
    lines = capsys.readouterr().err.splitlines()
    pattern = re.compile(r"^ppo sea: [\d,]+/512 steps \(\d+ %\), \d+ s, \d+ steps/s$")
    assert lines and all(pattern.match(line) for line in lines), lines
    assert lines[-1].startswith("ppo sea: 512/512 steps (100 %)") and len(lines) == len(set(lines))
    assert 5 <= len(lines) <= 11  # one per tenth of the run (128 steps a rollout here), the end once


def test_the_residual_level_trains_on_the_registered_envs_own_action():
    cfg = rl.default_config("sea", "td3", "residual")
    assert cfg.level == "residual" and cfg.env["baseline"] == "schedule" and cfg.env["control_dt"] == 0.1
    assert cfg.dead_band == 0.0 and cfg.hyper["action_noise_sigma"] == 0.1
    assert cfg.env["residual_law"] == "integral" and cfg.twin_reward == rl.RESIDUAL_TWIN_REWARD > 0
    assert rl.policy_observation_names(cfg)[-7:] == ("baseline", "baseline_level", "baseline_t_on", "baseline_t_hold",
                                                     "correction", "SV_error_last_pct", "P_max_error_last_pct")
    assert rl.reproduce_command(cfg).startswith("ventricle train --preset sea --algo td3 --level residual")
    assert rl.default_config("tcpa", "ppo", "residual").hyper["policy_kwargs"] == {"log_std_init": -0.5}
