"""``ventricle leaderboard``: a tiny budget, the resume that reuses finished runs, bad arguments."""

from __future__ import annotations

import json

import pytest

from softventricle.controllers import leaderboard as lb
from softventricle.scripts.cli import main


def tiny(monkeypatch):
    """Runs small enough for a test: no extra targets, four sub-envs, 16-unit nets."""
    real = lb.default_config

    def small(preset, algo, level, **kw):
        return real(preset, algo, level, extra_targets=0, num_envs=4, net_arch=(16, 16),
                    hyper={"n_steps": 32, "batch_size": 64, "n_epochs": 1}, **kw)

    monkeypatch.setattr(lb, "default_config", small)


def test_a_tiny_leaderboard_runs_and_a_second_call_reuses_every_run(tmp_path, monkeypatch, capsys):
    tiny(monkeypatch)
    args = ["leaderboard", "--preset", "tcpa", "--algos", "ppo", "--seeds", "0,1", "--budget", "128",
            "--references", "off", "--n-targets", "1", "--out", str(tmp_path / "lb"), "--json", "--quiet"]
    assert main(args) == 0
    out, err = capsys.readouterr()
    first = json.loads(out)
    assert "ppo seed 0: trained" in err and "ppo seed 1: trained" in err and "references off: evaluated" in err
    rows = {r["controller"]: r for r in first["rows"]}
    assert set(rows) == {"ppo", "off"} and rows["ppo"]["runs"] == 2 and rows["off"]["runs"] == 1
    assert rows["ppo"]["loop_error_seed_sd"] is not None and rows["off"]["energy_J_mean"] == 0.0
    assert 0 < rows["ppo"]["loop_error_mean"] < rows["off"]["loop_error_mean"]  # a residual on the schedule
    assert [r["how"] for r in first["runs"]] == ["trained", "trained"]

    def no_training(*a, **k):
        raise AssertionError("a finished run was trained again")

    monkeypatch.setattr("softventricle.controllers.rl.training.train", no_training)
    monkeypatch.setattr(lb.ev, "evaluate", no_training)
    assert main(args) == 0
    out, err = capsys.readouterr()
    again = json.loads(out)
    assert [r["how"] for r in again["runs"]] == ["reused", "reused"] and "references: reused" in err
    assert again["rows"] == first["rows"]
    # another budget is another key: not reused
    key0 = lb.Plan("tcpa", budget=128, n_targets=1).key("ppo", 0, lb.code_version())
    assert key0 != lb.Plan("tcpa", budget=256, n_targets=1).key("ppo", 0, lb.code_version())
    assert len(first["targets"]) == 1
    assert (tmp_path / "lb" / key0 / "result.json").is_file()


@pytest.mark.parametrize(("extra", "message"), [
    (["--budget", "-5"], "error: --budget=-5 is out of range"),
    (["--seeds", "-1"], "error: --seeds: -1 is out of range"),
    (["--seeds", "a"], "error: --seeds 'a' is not valid"),
    (["--algos", "dqn"], "error: --algos='dqn' is not valid"),
    (["--references", "oracle,guess"], "error: --references='oracle,guess' is not valid"),
    (["--n-targets", "9"], "error: --n-targets=9 is out of range"),
])
def test_bad_arguments_are_one_line_before_anything_is_built(tmp_path, capsys, extra, message):
    out = tmp_path / "lb"
    assert main(["leaderboard", "--preset", "tcpa", "--out", str(out), *extra]) == 2
    err = capsys.readouterr().err
    assert err.startswith(message) and err.count("\n") == 1, err
    assert not out.exists()


def test_a_corrupt_stored_result_is_named(tmp_path, capsys):
    plan = lb.Plan("sea", algos=("sac",), seeds=(2,), out=tmp_path)
    bad = plan.run_dir("sac", 2, lb.code_version()) / "result.json"
    bad.parent.mkdir(parents=True)
    bad.write_text("{not json")
    assert main(["leaderboard", "--preset", "sea", "--algos", "sac", "--seeds", "2", "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"error: {bad}: not a leaderboard result") and err.count("\n") == 1
