"""Gymnasium and stable-baselines3 conventions of the environments (issue 19).

The native vector env under Gymnasium's own vector wrappers, the NEXT_STEP autoreset they
need, ``final_info``, episode statistics from ``SB3VecEnv``, ``make_vec(render_mode=...)``,
the residual action on a baseline schedule and the registered cycle-level task.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode

import softventricle.envs  # noqa: F401 - registers the ids
from softventricle.envs import EPISODE_CYCLES
from softventricle.envs.residual import INTEGRAL_CYCLES
from softventricle.envs.sb3 import SB3VecEnv
from softventricle.envs.schedules import Schedule
from softventricle.envs.targets import library_targets
from softventricle.envs.vector_env import VectorVentricleEnv
from softventricle.envs.ventricle_env import VentricleEnv, env_action

STEPS = EPISODE_CYCLES * 300  # the registered ids' episode (0.1 s control steps, 30 s cycles)


def test_gymnasium_vector_wrappers_run_on_make_vec_for_two_episodes():
    from gymnasium.wrappers.vector import ClipAction, NormalizeObservation, NormalizeReward, RecordEpisodeStatistics

    def base():
        return gym.make_vec("SoftVentricle/TCPA-v0", num_envs=4, vectorization_mode="vector_entry_point",
                            autoreset_mode="next_step")

    env = NormalizeReward(ClipAction(NormalizeObservation(RecordEpisodeStatistics(base()))))
    raw = base()  # the same sub-envs, unwrapped: its rewards are the episodes' returns
    assert env.metadata["autoreset_mode"] == AutoresetMode.NEXT_STEP
    rng = np.random.default_rng(0)
    obs, _ = env.reset(seed=3)
    raw.reset(seed=3)
    returns, episodes, running = [], [], np.zeros(4)
    for _ in range(2 * STEPS + 1):  # two episodes and the NEXT_STEP reset step between them
        a = rng.uniform(-1.2, 1.2, (4, 1)).astype(np.float32)  # ClipAction brings these into the box
        obs, r, term, trunc, info = env.step(a)
        _, r_raw, _, _, _ = raw.step(np.clip(a, -1, 1))
        running += r_raw
        assert np.all(np.isfinite(obs)) and np.all(np.isfinite(r))
        if "episode" in info:
            episodes.append(info["episode"]["l"][info["_episode"]])
            returns.append(info["episode"]["r"][info["_episode"]])
            assert np.allclose(returns[-1], running[info["_episode"]])
            running[info["_episode"]] = 0.0
    assert len(episodes) == 2 and all(np.array_equal(e, [STEPS] * 4) for e in episodes)
    assert not np.allclose(returns[0], returns[1])  # two different episodes, each counted from its start


def test_next_step_autoreset_returns_the_final_observation_then_the_new_episode():
    kw = {"preset": "tcpa", "num_envs": 2, "max_episode_steps": 300}  # one cycle: the last step ends it too
    same = VectorVentricleEnv(**kw)
    nxt = VectorVentricleEnv(**kw, autoreset_mode=AutoresetMode.NEXT_STEP)
    same.reset(seed=5)
    nxt.reset(seed=5)
    a = np.full((2, 1), 0.3, np.float32)
    for _ in range(299):
        o1, r1, *_ = same.step(a)
        o2, r2, *_ = nxt.step(a)
        assert np.array_equal(o1, o2) and np.array_equal(r1, r2)
    o1, r1, te1, tr1, info1 = same.step(a)
    o2, r2, te2, tr2, info2 = nxt.step(a)
    assert tr1.all() and tr2.all() and np.array_equal(r1, r2)
    # SAME_STEP: the new episode's observation, the last one in final_obs and final_info
    assert all(np.array_equal(info1["final_obs"][i], o2[i]) for i in range(2))
    final = info1["final_info"]
    assert all(np.array_equal(final["obs"][i], o2[i]) for i in range(2)) and final["_obs"].all()
    for key in ("reward_track", "reward_sv", "phase", "cycle", "target"):
        assert key in final, key
    assert np.array_equal(final["reward_track"], info2["reward_track"])
    assert final["cycle"]["loop_error"].tolist() == info2["cycle"]["loop_error"].tolist()
    assert "final_obs" not in info2
    # NEXT_STEP: the next step ignores the action and starts the new episode, reward 0, no flags
    o3, r3, te3, tr3, _ = nxt.step(np.ones((2, 1), np.float32))
    assert np.array_equal(r3, [0.0, 0.0]) and not te3.any() and not tr3.any()
    assert np.array_equal(o3, o1)  # the same first observation SAME_STEP returned a step earlier


def test_sb3_vec_env_reports_episode_returns_and_lengths():
    env = SB3VecEnv(VectorVentricleEnv(preset="sea", num_envs=2, max_episode_steps=7))
    env.seed(1)
    env.reset()
    total = np.zeros(2)
    for k in range(7):
        env.step_async(np.full((2, 1), 0.5, np.float32))
        _, rew, dones, infos = env.step_wait()
        total += rew
        assert dones.all() == (k == 6)
    assert [i["episode"]["l"] for i in infos] == [7, 7]
    assert np.allclose([i["episode"]["r"] for i in infos], total, rtol=1e-6)
    with pytest.raises(ValueError, match="autoreset_mode"):
        SB3VecEnv(VectorVentricleEnv(preset="sea", num_envs=2, autoreset_mode="next_step"))


def test_autoreset_mode_is_checked():
    with pytest.raises(ValueError, match="autoreset_mode='later' is not valid"):
        VectorVentricleEnv(preset="tcpa", num_envs=2, autoreset_mode="later")


def test_make_vec_accepts_render_mode():
    env = gym.make_vec("SoftVentricle/SEA-v0", num_envs=2, vectorization_mode="vector_entry_point",
                       render_mode="rgb_array", height=128)
    env.reset(seed=0)
    env.step(np.zeros((2, 1), np.float32))
    frames = env.render()
    assert len(frames) == 2 and all(f.shape == (128, 128, 3) and f.dtype == np.uint8 for f in frames)
    assert not np.array_equal(frames[0], np.zeros_like(frames[0]))
    with pytest.raises(ValueError, match="render_mode"):
        VectorVentricleEnv(preset="sea", num_envs=2, render_mode="human")


@pytest.mark.parametrize("law", ["direct", "integral"])
@pytest.mark.parametrize("preset", ["tcpa", "sea"])
def test_a_residual_of_zero_is_the_baseline_schedule_bit_for_bit(preset, law):
    target = library_targets(preset, "held_out")[0]
    knobs = target.meta["schedule"]
    res = VentricleEnv(preset=preset, baseline="schedule", target_plant=True, residual_law=law)
    plain = VentricleEnv(preset=preset, target_plant=True)
    assert res.observation_space.shape[0] == plain.observation_space.shape[0] + (4 if law == "direct" else 7)
    o_res, _ = res.reset(seed=2, options={"target": target})
    plain.reset(seed=2, options={"target": target})
    sched = Schedule(plain._params, plain.control_dt, knobs["level"], knobs["t_on"], knobs.get("t_hold", knobs["t_on"]))
    errors = []
    for _ in range(2 * 300):
        b = sched(plain.physics.readouts())
        o_res, r_res, *_, i_res = res.step(np.zeros(1, np.float32))
        _, r_pl, *_, i_pl = plain.step(np.array([env_action(res.kind, "duty", res.I_max, b)], np.float32))
        assert r_res == r_pl
        if "cycle" in i_res:
            errors.append((i_res["cycle"]["loop_error"], i_pl["cycle"]["loop_error"]))
    assert len(errors) == 2 and all(a == b for a, b in errors)
    # the vector env's sub-env is the single one, with the residual too
    vec = VectorVentricleEnv(preset=preset, num_envs=1, baseline="schedule", target_plant=True, residual_law=law)
    single = VentricleEnv(preset=preset, baseline="schedule", target_plant=True, residual_law=law)
    ov, _ = vec.reset(seed=4, options={"target": target})
    os_, _ = single.reset(seed=4, options={"target": target})
    assert np.array_equal(ov[0], os_)
    for a in np.linspace(-1, 1, 50, dtype=np.float32):
        ov, rv, *_ = vec.step(np.array([[a]], np.float32))
        os_, rs, *_ = single.step(np.array([a], np.float32))
        assert np.array_equal(ov[0], os_) and rv[0] == rs


@pytest.mark.parametrize("preset", ["tcpa", "sea"])
def test_the_integral_law_moves_an_observed_correction_that_the_active_steps_add(preset):
    target = library_targets(preset, "held_out")[0]
    env = VentricleEnv(preset=preset, baseline="schedule", target_plant=True, residual_law="integral")
    obs, _ = env.reset(seed=5, options={"target": target})
    col = env.observation_names.index("correction")
    assert obs[col] == 0.0
    spc = env.task.steps_per_cycle
    commands, baselines = [], []
    step = env.physics.step
    env.physics.step = lambda u: (commands.append(float(u)), step(u))[1]  # the command applied
    m = INTEGRAL_CYCLES
    for k in range(spc):  # a = 0.5 held for a cycle moves c by 0.5/m (a full action for m cycles: by 1)
        baselines.append(env.residual.command[0])
        obs, *_ = env.step(np.array([0.5], np.float32))
        assert obs[col] == pytest.approx(0.5 * (k + 1) / (m * spc), rel=1e-6)
    b, u = np.array(baselines), np.array(commands)
    neutral = b == 0.0
    assert neutral.any() and (~neutral).any()
    assert np.array_equal(u[neutral], b[neutral])  # the neutral command stays: the heater off, the SEA's hold
    c = 0.5 * np.arange(1, spc + 1) / (m * spc)
    hi = 1.0
    np.testing.assert_allclose(u[~neutral], np.minimum(b[~neutral] + 0.1 * c[~neutral], hi), atol=1e-6)
    for _ in range(2 * m * spc):  # clipped to its range
        obs, *_ = env.step(np.array([1.0], np.float32))
    assert obs[col] == 1.0
    obs, _ = env.reset(seed=5, options={"target": target})
    assert obs[col] == 0.0  # each episode starts at the baseline


def test_the_residual_arguments_are_checked():
    with pytest.raises(ValueError, match="residual_law='pid' is not valid"):
        VentricleEnv(preset="tcpa", baseline="schedule", residual_law="pid")
    with pytest.raises(ValueError, match="baseline='plan' is not valid"):
        VentricleEnv(preset="tcpa", baseline="plan")
    with pytest.raises(ValueError, match="residual_scale=0 is out of range"):
        VectorVentricleEnv(preset="tcpa", num_envs=2, baseline="schedule", residual_scale=0)


def test_the_cycle_task_is_registered_and_runs_the_shipped_cycle_policy_through_plain_sb3():
    from stable_baselines3 import PPO

    from softventricle.controllers.rl import shipped_policy

    env = gym.make("SoftVentricle/TCPA-Cycle-v0")
    model = PPO.load(shipped_policy("tcpa", "ppo"), device="cpu")
    assert model.observation_space.shape == env.observation_space.shape
    obs, _ = env.reset(seed=1000)
    errors, steps = [], 0
    while True:
        action, _ = model.predict(obs, deterministic=True)
        obs, reward, terminated, truncated, info = env.step(action)
        steps += 1
        errors.append(info["loop_error"])
        assert np.isfinite(reward)
        if terminated or truncated:
            break
    assert steps == 10 and truncated and not terminated
    assert np.isfinite(errors).all() and errors[-1] < errors[0]
