"""Cycle controllers: schedules (batched and optimised), cycle-to-cycle feedback, RL training and policies."""

import json
import os
import signal
import subprocess
import sys
import textwrap
import time

import numpy as np
import pytest

from softventricle.controllers import rl
from softventricle.controllers.evaluate import EvalSetup, evaluate, mean_loop_error
from softventricle.controllers.feedback import CycleFeedback
from softventricle.controllers.open_loop import BatchSchedule, PaperProtocol, Schedule
from softventricle.controllers.optimise import optimise_schedules, simulate_schedules
from softventricle.envs import targets as T
from softventricle.envs.ventricle_env import VentricleEnv, target_base
from softventricle.models.physics import BatchReducedPhysics, ReducedPhysics
from softventricle.models.physics.parameters import get_preset, with_overrides
from softventricle.scripts.cli import main

HELD = T.load_library()["tcpa"]["held_out"]


def tiny_config(**kw):
    """A training run small enough for a test: 16-unit nets, four sub-envs, a few hundred steps."""
    base = {"preset": "tcpa", "algo": "ppo", "steps": 512, "num_envs": 4, "extra_targets": 0, "checkpoint_every": 256,
            "eval_every": 100_000, "net_arch": (16, 16), "hyper": {"n_steps": 32, "batch_size": 64, "n_epochs": 2}}
    base.update(kw)
    return rl.TrainConfig(**base)


# --------------------------------------------------------------------------- schedules


@pytest.mark.parametrize("preset", ["tcpa", "sea"])
def test_batch_schedule_is_each_schedule_bit_for_bit(preset):
    p = get_preset(preset)
    plants = [p, with_overrides(p, {"R2": p.get("R2") * 1.2})]
    knobs = ({"level": [0.7, 0.9], "t_on": [6.0, 11.3]} if preset == "tcpa"
             else {"level": [0.8, 1.0], "t_on": [1.0, 1.5], "t_hold": [3.0, 2.0]})
    batch = BatchReducedPhysics(plants, 0.1)
    law = BatchSchedule(plants, 0.1, **{k: np.array(v) for k, v in knobs.items()})
    singles = [ReducedPhysics(q, 0.1) for q in plants]
    laws = [Schedule(q, 0.1, **{k: v[i] for k, v in knobs.items()}) for i, q in enumerate(plants)]
    for _ in range(650):
        a = law(batch.readouts())
        batch.step(a)
        for i, (sim, one) in enumerate(zip(singles, laws, strict=True)):
            b = one(sim.readouts())
            assert a[i] == b
            sim.step(b)
    for i, sim in enumerate(singles):
        assert batch.readouts()["P"][i] == sim.readouts()["P"] and batch.readouts()["V"][i] == sim.readouts()["V"]


def test_simulated_schedule_error_is_the_environments_measurement():
    t = HELD[2]
    env = VentricleEnv(backend="reduced", target=t, target_plant=True, randomize={"R2": 0.3})
    env.reset(seed=7)
    law = Schedule(env.plant, 0.1, level=0.8, t_on=10.0)
    for _ in range(3 * 300):
        *_, info = env.step(np.array([2 * law(env.physics.readouts()) - 1], np.float32))
    m = simulate_schedules([env.plant], [t], {"level": np.array([0.8]), "t_on": np.array([10.0])}, cycles=3)
    for k, v in info["cycle"].items():
        assert m[k][0] == v, k


@pytest.mark.slow
def test_optimiser_recovers_a_targets_schedule_and_the_oracle_beats_the_nominal_optimum():
    t = HELD[0]
    nominal = target_base(get_preset("tcpa"), t)
    shifted = with_overrides(nominal, {"R2": nominal.get("R2") * 0.75})
    x, e = optimise_schedules([nominal], [t], cycles=3)
    assert e[0] < 2e-3  # the generating schedule (duty 0.72 for 10 s) is on the grid
    assert x[0]["level"] == pytest.approx(t.meta["schedule"]["level"], abs=0.005)
    assert round(x[0]["t_on"], 1) == t.meta["schedule"]["t_on"]
    on_shifted = simulate_schedules([shifted], [t], {"level": np.array([x[0]["level"]]),
                                                     "t_on": np.array([x[0]["t_on"]])}, cycles=3)["loop_error"][0]
    _, e_oracle = optimise_schedules([shifted], [t], start=x, cycles=3)
    assert e_oracle[0] <= on_shifted and on_shifted > 5 * e[0]


# --------------------------------------------------------------------------- feedback


def test_feedback_converges_on_a_reachable_target_within_six_cycles():
    """From the paper's protocol (loop error 0.66) to below 0.01, SV and P_max within 1 %, in six cycles."""
    t = HELD[0]
    plant = target_base(get_preset("tcpa"), t)
    env = VentricleEnv(backend="reduced", target=t, target_plant=True)
    env.reset(seed=0)
    law = CycleFeedback(plant, 0.1, t)
    errors = []
    for _ in range(6 * 300):
        *_, info = env.step(np.array([2 * law(env.physics.readouts()) - 1], np.float32))
        if "cycle" in info:
            errors.append(info["cycle"])
    assert errors[0]["loop_error"] > 0.5
    assert errors[-1]["loop_error"] < 0.01
    assert errors[-1]["SV_error"] < 0.01 and errors[-1]["P_max_error"] < 0.01


def test_feedback_rejects_a_bad_gain():
    with pytest.raises(ValueError, match="gain=0"):
        CycleFeedback(get_preset("tcpa"), 0.1, HELD[0], gain=0.0)


# --------------------------------------------------------------------------- evaluation protocol


def test_every_controller_and_backend_meets_the_same_plants():
    setup = EvalSetup("tcpa", HELD[:3])
    plants = setup.plants()
    assert len({p.get("R2") for p in plants}) == 3
    for backend in ("reduced", "rigid"):
        for kw in ({}, {"feedback_obs": True, "lookahead": 12, "lookahead_dt": 2.5}):
            env = setup.env(backend, **kw)
            for i, t in enumerate(setup.targets):
                env.reset(seed=setup.seed + i, options={"target": t})
                assert env.plant == plants[i]


@pytest.mark.slow
def test_evaluate_scores_the_last_cycle_and_ranks_the_schedules():
    setup = EvalSetup("tcpa", HELD[3:5], cycles=3)
    rows, episodes = evaluate(setup, ["open_loop", "optimised", "oracle"], "reduced")
    means = mean_loop_error(rows)
    assert set(means) == {"open_loop", "optimised", "oracle"}
    assert means["oracle"] <= means["optimised"] < 0.1 * means["open_loop"]
    ep = episodes[f"oracle/{HELD[3].name}"]
    assert ep.P.shape == (300,) and np.isfinite(ep.P).all()
    # the stored loop is the scored cycle: its RMS error against the target is the row's loop error
    t = HELD[3]
    P_t, V_t = t.at(np.arange(300) / 300)
    rms = np.sqrt(np.mean(((ep.P - P_t) / t.P_span) ** 2 + ((ep.V - V_t) / t.V_span) ** 2))
    assert rms == pytest.approx(rows[4]["loop_error"], rel=1e-9)


# --------------------------------------------------------------------------- RL


def test_training_is_deterministic_under_a_seed(tmp_path):
    import torch

    params = []
    for k, seed in enumerate((3, 3, 4)):
        rl.train(tiny_config(seed=seed), tmp_path / f"r{k}", progress=False)
        model = rl.load_policy(tmp_path / f"r{k}" / "policy.zip").model
        params.append(torch.cat([p.detach().flatten() for p in model.policy.parameters()]))
    assert torch.equal(params[0], params[1])
    assert not torch.equal(params[0], params[2])


def test_policy_round_trip_metadata_and_refusals(tmp_path):
    rl.train(tiny_config(), tmp_path / "run", progress=False)
    path = tmp_path / "run" / "policy.zip"
    policy = rl.load_policy(path)
    meta = json.loads(path.with_suffix(".json").read_text())
    assert meta["preset"] == "tcpa" and meta["seed"] == 0 and meta["backend"] == "reduced"
    assert meta["command"].startswith("ventricle train --preset tcpa --algo ppo")
    assert {"softventricle", "stable_baselines3", "torch"} <= set(meta["versions"])
    # the loaded policy acts as the trained one, and decides every 5 steps of a 0.1 s env
    from stable_baselines3 import PPO

    ckpt = PPO.load(tmp_path / "run" / "checkpoints" / rl.latest_checkpoint(tmp_path / "run")["model"], device="cpu")
    env = VentricleEnv(backend="reduced", target_plant=True, **policy.env_kwargs)
    obs, _ = env.reset(seed=0)
    ctl = policy.controller(env)
    assert ctl.hold == 5
    held = None
    for k in range(20):
        if k % 5 == 0:
            held = ckpt.predict(obs, deterministic=True)[0]
        a = ctl(obs)
        assert np.array_equal(a, held)
        obs, *_ = env.step(a)
    with pytest.raises(ValueError, match="trained for preset 'tcpa'"):
        policy.controller(VentricleEnv(preset="sea", backend="reduced", **policy.env_kwargs))
    with pytest.raises(ValueError, match="observation layout"):
        policy.controller(VentricleEnv(backend="reduced"))
    with pytest.raises(ValueError, match="does not divide"):
        policy.controller(VentricleEnv(backend="reduced", control_dt=0.2, **policy.env_kwargs))
    path.with_suffix(".json").unlink()
    with pytest.raises(ValueError, match="no metadata file"):
        rl.load_policy(path)


def test_a_run_folder_is_not_overwritten_and_resume_needs_the_same_settings(tmp_path):
    out = tmp_path / "run"
    rl.train(tiny_config(), out, progress=False)
    with pytest.raises(ValueError, match="already holds a training run"):
        rl.train(tiny_config(), out, progress=False)
    with pytest.raises(ValueError, match="other settings.*seed"):
        rl.train(tiny_config(seed=9, steps=768), out, resume=True, progress=False)
    rl.train(tiny_config(steps=768), out, resume=True, progress=False)
    assert json.loads((out / "policy.json").read_text())["steps"] == 768
    rows = (out / "progress.csv").read_text().splitlines()
    col = rows[0].split(",").index("time/total_timesteps")
    steps = [int(r.split(",")[col]) for r in rows[1:]]
    assert steps == sorted(steps) and steps[-1] == 768


def test_a_failed_checkpoint_write_leaves_the_previous_one_latest(tmp_path, monkeypatch):
    out = tmp_path / "run"
    rl.train(tiny_config(), out, progress=False)
    before = rl.latest_checkpoint(out)

    class Dying:
        num_timesteps = 10_000

        def save(self, path):
            with open(path, "wb") as fh:
                fh.write(b"PK\x03\x04 half a zip")
            raise KeyboardInterrupt  # killed mid-write

    with pytest.raises(KeyboardInterrupt):
        rl.save_checkpoint(Dying(), out, tiny_config())
    assert rl.latest_checkpoint(out) == before
    assert not list((out / "checkpoints").glob("step-0000010000*"))
    assert not list((out / "checkpoints").glob(".*"))


@pytest.mark.slow
def test_kill_and_resume_loses_at_most_one_checkpoint_interval(tmp_path):
    out = tmp_path / "run"
    script = textwrap.dedent(f"""
        from softventricle.controllers import rl
        cfg = rl.TrainConfig(preset="tcpa", algo="ppo", steps=40_000, num_envs=4, extra_targets=0,
                             checkpoint_every=1024, eval_every=100_000, net_arch=(16, 16),
                             hyper={{"n_steps": 32, "batch_size": 64, "n_epochs": 2}})
        rl.train(cfg, {str(out)!r}, progress=False)
    """)
    proc = subprocess.Popen([sys.executable, "-c", script])
    deadline = time.monotonic() + 300
    while time.monotonic() < deadline:
        entry = rl.latest_checkpoint(out) if (out / "checkpoints" / "latest.json").is_file() else None
        if entry and entry["steps"] >= 3 * 1024:
            break
        time.sleep(0.2)
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    entry = rl.latest_checkpoint(out)
    assert entry["steps"] >= 3 * 1024
    from stable_baselines3 import PPO

    PPO.load(out / "checkpoints" / entry["model"], device="cpu")  # complete, loadable
    cfg = rl.TrainConfig(preset="tcpa", algo="ppo", steps=entry["steps"] + 2048, num_envs=4, extra_targets=0,
                         checkpoint_every=1024, eval_every=100_000, net_arch=(16, 16),
                         hyper={"n_steps": 32, "batch_size": 64, "n_epochs": 2})
    rl.train(cfg, out, resume=True, progress=False)
    meta = json.loads((out / "policy.json").read_text())
    assert meta["steps"] == entry["steps"] + 2048
    rows = (out / "progress.csv").read_text().splitlines()
    col = rows[0].split(",").index("time/total_timesteps")
    steps = [int(r.split(",")[col]) for r in rows[1:]]
    assert steps == sorted(steps) and steps[0] <= 1024 and steps[-1] == meta["steps"]


@pytest.mark.slow
@pytest.mark.parametrize(("algo", "steps", "bar"), [("ppo", 24_000, 0.6), ("sac", 24_000, 1.0)])
def test_rl_learns_a_trivially_reachable_target_better_than_the_open_loop_protocol(algo, steps, bar):
    """The target is the preset's own loop under full heating for 6 s (a bang-bang law in the phase).

    The paper's protocol heats for 9 s (loop error 0.518); a policy that heats fully for the
    first fifth of the cycle and not at all after reproduces the target exactly. Which loop
    error a run reaches is a draw: it moves with the seed and with the CPU (another CPU's
    floating point moves a run as another seed does), so the budget and the bar are set from
    the spread over seeds, measured with this set-up and one torch thread (one or two threads
    gave the same value, seed 0): as a fraction of the protocol's loop error,

    * PPO, 12,000 steps, seeds 0-6: 0.37 0.30 0.20 0.48 0.25 1.45 0.65 (the old bar 0.5 held by
      luck); 24,000 steps: 0.13 0.32 0.21 0.34 0.41 0.47 0.35, so 24,000 steps and a bar of 0.6;
    * SAC (γ = 0.9, four gradient steps per vector step, 64-64 nets), 12,000 steps, seeds 0-9:
      0.47 0.34 0.47 0.71 0.90 0.98 0.47 0.82 1.32 1.10 (five above the old bar 0.75, the
      failures on other machines); 24,000 steps, seeds 0-5 and 7-9: 0.50 0.43 0.30 0.54 0.49
      0.82 0.72 0.78 0.82, so 24,000 steps and a bar of 1.0: it learns to beat the protocol
      in every seed, not by a margin every seed reaches.

    Each bar is about 1.25 times the worst seed's value (docs/controllers.md, what is approximate).
    """
    import torch
    from stable_baselines3 import PPO, SAC

    from softventricle.envs.sb3 import SB3VecEnv
    from softventricle.envs.target_library import periodic_loop
    from softventricle.envs.vector_env import VectorVentricleEnv

    d = periodic_loop("tcpa", {"level": 1.0, "t_on": 6.0})
    target = T.TargetLoop("six-seconds", np.array(d["phase"]), np.array(d["P"]), np.array(d["V"]), 30.0)
    kw = {"target": target, "control_dt": 0.5, "weights": {"energy": 0.0}}
    from softventricle.controllers.rl.wrappers import DeadBand

    venv = DeadBand(SB3VecEnv(VectorVentricleEnv(num_envs=4, max_episode_steps=120, **kw)), "tcpa", rl.DEAD_BAND)
    if algo == "ppo":
        model = PPO("MlpPolicy", venv, n_steps=60, batch_size=120, n_epochs=4, learning_rate=3e-3, seed=0,
                    gamma=0.95, policy_kwargs={"net_arch": [16, 16]}, device="cpu")
    else:
        model = SAC("MlpPolicy", venv, learning_starts=200, batch_size=64, seed=0, learning_rate=1e-3,
                    gamma=0.9, gradient_steps=4, policy_kwargs={"net_arch": [64, 64]}, device="cpu")
    threads = torch.get_num_threads()
    torch.set_num_threads(1)  # as rl.train does: a run must not depend on the machine's core count
    try:
        model.learn(steps)
    finally:
        torch.set_num_threads(threads)

    def loop_error(act) -> float:
        env = VentricleEnv(backend="reduced", **kw)
        obs, _ = env.reset(seed=1)
        for _ in range(3 * 60):
            obs, _, _, _, info = env.step(act(env, obs))
        return info["cycle"]["loop_error"]

    protocol = loop_error(lambda env, obs: np.array(
        [2 * PaperProtocol(env.plant, 0.5)(env.physics.readouts()) - 1], np.float32))
    learned = loop_error(lambda env, obs: rl.dead_band(model.predict(obs, deterministic=True)[0], "tcpa"))
    assert learned < bar * protocol


# --------------------------------------------------------------------------- CLI


def test_evaluate_cli_json_contract(tmp_path, capsys):
    path = tmp_path / "mine.csv"
    t = HELD[1]
    path.write_text("phase,P,V\n" + "".join(f"{a},{b},{c}\n" for a, b, c in zip(t.phase, t.P, t.V, strict=True)))
    code = main(["evaluate", "--preset", "tcpa", "--controller", "open_loop,feedback", "--targets", str(path),
                 "--no-gap", "--cycles", "2", "--json", "--plot", str(tmp_path / "loops.png")])
    assert code == 0 and (tmp_path / "loops.png").stat().st_size > 10_000
    doc = json.loads(capsys.readouterr().out)
    assert [set(r) for r in doc["rows"]] == [{"controller", "target", "loop_error", "SV_error", "P_max_error",
                                              "energy_J"}] * 2
    assert [r["target"] for r in doc["rows"]] == ["mine", "mine"]
    assert set(doc["mean_loop_error"]) == {"open_loop", "feedback"}


def test_cli_errors_are_one_line_exit_2(tmp_path, capsys):
    assert main(["evaluate", "--preset", "tcpa", "--controller", "magic"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "controller" in err
    assert main(["evaluate", "--preset", "tcpa", "--controller", "ppo", "--policy", str(tmp_path / "none.zip")]) == 2
    assert "is not a file" in capsys.readouterr().err
    assert main(["train", "--preset", "tcpa", "--algo", "ppo", "--out", str(tmp_path / "x"), "--resume"]) == 2
    assert "no checkpoint" in capsys.readouterr().err


def test_sv_and_peak_pressure_alone_do_not_pin_the_schedule():
    """Why the feedback controller also measures the time of the peak (controllers/feedback.py)."""
    t = HELD[7]
    plant = target_base(get_preset("tcpa"), t)
    m = simulate_schedules([plant] * 2, [t] * 2, {"level": np.array([1.0, 0.61]), "t_on": np.array([4.0, 11.2])},
                           cycles=3)
    assert m["SV"][0] == pytest.approx(m["SV"][1], rel=0.03)
    assert m["P_max"][0] == pytest.approx(m["P_max"][1], rel=0.01)
    assert m["loop_error"][0] > 0.5 > 0.02 > m["loop_error"][1]
    assert m["t_peak"][0] < m["t_peak"][1] - 3.0


def test_sac_checkpoints_carry_the_replay_buffer_and_resume(tmp_path):
    out = tmp_path / "sac"
    sac = {"learning_starts": 64, "batch_size": 32, "buffer_size": 4000, "gradient_steps": 1}
    rl.train(tiny_config(algo="sac", steps=256, checkpoint_every=128, hyper=sac), out, progress=False)
    entry = rl.latest_checkpoint(out)
    assert entry["steps"] == 256 and (out / "checkpoints" / entry["replay"]).is_file()
    rl.train(tiny_config(algo="sac", steps=384, checkpoint_every=128, hyper=sac), out, resume=True, progress=False)
    policy = rl.load_policy(out / "policy.zip")
    assert policy.meta["algo"] == "sac" and policy.meta["steps"] == 384
    entry = rl.latest_checkpoint(out)
    policy.model.load_replay_buffer(out / "checkpoints" / entry["replay"])
    assert policy.model.replay_buffer.size() == 384 // 4  # the resumed run kept the first session's samples


@pytest.mark.slow
def test_training_on_the_rigid_backend(tmp_path):
    rl.train(tiny_config(backend="rigid", num_envs=2, steps=64, hyper={"n_steps": 32, "batch_size": 32,
                                                                        "n_epochs": 1}), tmp_path / "r", progress=False)
    assert rl.load_policy(tmp_path / "r" / "policy.zip").meta["backend"] == "rigid"


# --------------------------------------------------------------------------- cycle-level policies


class _Still:
    """A stand-in model whose every action is zero: the nominal schedule, unchanged."""

    def predict(self, obs, deterministic=True):
        return np.zeros((len(np.atleast_2d(obs)), 2), dtype=np.float32), None


@pytest.mark.slow  # eleven whole cycles of the batched twins: 6 s
def test_the_cycle_env_rewards_the_improvement_on_its_nominal_twin():
    from softventricle.envs.cycle_env import CYCLE_EPISODE, OBS_NAMES
    from softventricle.envs.sb3 import CycleVecEnv

    env = CycleVecEnv("tcpa", list(T.load_library()["tcpa"]["train"][:4]), 4, seed=0)
    obs = env.reset()
    assert obs.shape == (4, len(OBS_NAMES)) and np.all(obs[:, OBS_NAMES.index("first_cycle")] == 1)
    for j in range(CYCLE_EPISODE):
        env.step_async(np.zeros((4, 2)))
        obs, reward, done, infos = env.step_wait()
        # at u0 the ventricle is its twin, bit for bit: no gain, and the loop errors are equal
        assert np.all(reward == 0.0) and all(i["loop_error"] == i["nominal_loop_error"] for i in infos)
        assert done.all() == (j == CYCLE_EPISODE - 1)
    env.reset()
    env.step_async(np.array([[1.0, 0.0]] * 4))  # 0.03 more duty than the nominal optimum: worse than its twin
    _, reward, _, infos = env.step_wait()
    assert np.all(reward < 0) and all(i["loop_error"] > i["nominal_loop_error"] for i in infos)


def test_a_cycle_policy_at_zero_correction_is_its_nominal_schedule():
    """CyclePolicyController measures the cycle itself and clocks a Schedule: with a zero policy
    it must be the nominal schedule u0 exactly, step for step, so its row equals that schedule's."""
    from softventricle.controllers.evaluate import run_episode
    from softventricle.envs.cycle_env import OBS_NAMES
    from softventricle.envs.ventricle_env import env_action

    setup = EvalSetup("tcpa", HELD[2:3], cycles=3)
    u0 = dict(HELD[2].meta["schedule"])
    meta = {"preset": "tcpa", "algo": "ppo", "observation": list(OBS_NAMES), "env": {"cycle": True}}
    policy = rl.Policy(_Still(), meta, type("P", (), {"name": "still.zip"})())
    env = setup.env("reduced")
    driver = policy.controller(env)

    def cycle_policy(env):
        law = driver.bind(env.plant, setup.control_dt, setup.targets[0], u0)
        return lambda obs, r: env_action("tcpa", env.tcpa_action, env.I_max, [law(r)])

    def schedule(env):
        law = Schedule(env.plant, setup.control_dt, **u0)
        return lambda obs, r: env_action("tcpa", env.tcpa_action, env.I_max, [law(r)])

    a, b = run_episode(env, setup, 0, cycle_policy), run_episode(env, setup, 0, schedule)
    assert a.metrics == b.metrics and np.array_equal(a.P, b.P) and np.array_equal(a.V, b.V)
    with pytest.raises(ValueError, match="trained for preset 'tcpa'"):
        policy.controller(VentricleEnv(preset="sea", backend="reduced"))


@pytest.mark.slow  # a real (tiny) training run and an evaluation through the CLI: 10 s
def test_cycle_level_training_round_trip_and_evaluate_cli(tmp_path, capsys):
    cfg = rl.default_config("tcpa", "ppo", "cycle", steps=64, num_envs=8, extra_targets=0, checkpoint_every=32,
                            eval_every=10_000, net_arch=(8, 8), hyper={"n_steps": 4, "batch_size": 16, "n_epochs": 1})
    rl.train(cfg, tmp_path / "c", progress=False)
    path = tmp_path / "c" / "policy.zip"
    meta = json.loads(path.with_suffix(".json").read_text())
    assert meta["env"]["cycle"] is True and meta["command"].startswith("ventricle train --preset tcpa --algo ppo "
                                                                        "--level cycle")
    target = tmp_path / "t.csv"
    t = HELD[0]
    target.write_text("phase,P,V\n" + "".join(f"{a},{b},{c}\n" for a, b, c in zip(t.phase, t.P, t.V, strict=True)))
    code = main(["evaluate", "--preset", "tcpa", "--controller", "optimised,ppo", "--policy", str(path),
                 "--targets", str(target), "--no-gap", "--cycles", "2", "--json"])
    assert code == 0
    doc = json.loads(capsys.readouterr().out)
    assert set(doc["mean_loop_error"]) == {"optimised", "ppo"} and np.isfinite(doc["mean_loop_error"]["ppo"])
    with pytest.raises(ValueError, match="cycle level trains on the reduced model"):
        rl.default_config("tcpa", "ppo", "cycle", backend="rigid")
    with pytest.raises(ValueError, match="TCPA schedules"):
        rl.default_config("sea", "ppo", "cycle")


@pytest.mark.slow
def test_the_shipped_policy_meets_the_issue_bar_on_the_held_out_targets():
    """The acceptance of docs/controllers.md §5, on the reduced backend it was trained on: the
    shipped PPO policy's mean loop error over the 8 held-out TCPA targets (R2 ±30 %, the same
    seeded plants for every controller) is at most 1.25× the oracle's, below the optimised
    schedule's, and at most half the paper's protocol's."""
    policy = rl.load_policy(rl.shipped_policy("tcpa", "ppo"))
    meta = policy.meta
    assert meta["preset"] == "tcpa" and meta["backend"] == "reduced" and meta["seed"] == 0
    assert meta["command"].startswith("ventricle train --preset tcpa --algo ppo")
    assert {"softventricle", "stable_baselines3", "torch", "numpy"} <= set(meta["versions"])
    rows, _ = evaluate(EvalSetup("tcpa", HELD), ["open_loop", "optimised", "oracle", "ppo"], "reduced",
                       policies={"ppo": policy})
    m = mean_loop_error(rows)
    assert m["ppo"] <= 1.25 * m["oracle"] and m["ppo"] < m["optimised"] and m["ppo"] <= 0.5 * m["open_loop"]


def test_optimiser_grids_stay_within_the_knob_ranges():
    """The coarse grid's last point was 0.3 + 7·0.1 = 1.0000000000000002 for the SEA level, which
    Schedule (rightly) refuses: `ventricle evaluate --preset sea` failed on it."""
    from softventricle.controllers import optimise

    for kind, knobs in optimise.KNOBS.items():
        grid = optimise._grid(kind, 0, None)
        for k in knobs:
            assert grid[k.name].min() >= k.lo and grid[k.name].max() <= k.hi, (kind, k.name)
            assert grid[k.name].max() == k.hi


@pytest.mark.slow  # both backends, 8 held-out targets, two controllers, 10 cycles each
@pytest.mark.parametrize("preset", ["tcpa", "sea"])
def test_model_based_controllers_reach_the_rigid_loops_as_they_reach_the_reduced_ones(preset):
    """Scored against each target's loop on the backend driven (the same schedule on the same
    plant traced there), `oracle` and `feedback` on the rigid backend are each within 5x of their
    reduced-backend loop errors; the same rigid cycles against the reduced loops (the sim-to-sim
    gap) are further off than against the rigid ones."""
    from softventricle.controllers.evaluate import Offline, reduced_loop_errors

    setup = EvalSetup(preset, T.library_targets(preset, "held_out"))
    offline = Offline(setup)
    names = ["oracle", "feedback"]
    red_rows, _ = evaluate(setup, names, "reduced", offline=offline)
    rig_rows, rig_eps = evaluate(setup, names, "rigid", offline=offline)
    red, rig = mean_loop_error(red_rows), mean_loop_error(rig_rows)
    gap = mean_loop_error(reduced_loop_errors(setup, rig_rows, rig_eps))
    for name in names:
        assert rig[name] <= 5.0 * red[name], (name, rig[name], red[name])
        assert gap[name] > rig[name], (name, gap[name], rig[name])
