"""The residual level's twin reward: the policy's env and its zero-correction twin run one episode each."""

from __future__ import annotations

import numpy as np
import pytest

from softventricle.controllers.rl.config import default_config
from softventricle.controllers.rl.training_env import make_vec_env
from softventricle.envs.vector_env import VectorVentricleEnv


def _twin_env(num_envs: int = 4, steps: int = 20):
    cfg = default_config("tcpa", "ppo", "residual", num_envs=num_envs, extra_targets=0)
    assert cfg.twin_reward > 0  # the TCPA's residual runs train on the twin
    from softventricle.controllers.rl.wrappers import TwinReward

    env = make_vec_env(cfg, None)
    twin = env.venv
    assert isinstance(twin, TwinReward)
    twin.main.max_episode_steps = steps  # short episodes: several restarts in a test
    return env, twin


def test_a_zero_correction_is_paid_exactly_nothing_and_a_harmful_one_is_paid_less():
    env, twin = _twin_env()
    env.seed(7)
    env.reset()
    zeros = np.zeros((env.num_envs, 1), np.float32)
    paid = [env.step(zeros)[1] for _ in range(45)]  # across two restarts of every sub-env
    assert np.all(np.concatenate(paid) == 0.0)
    # a duty 0.02 below the baseline at every heating step, for two cycles, moves the loops off target
    twin.main.max_episode_steps = 1500
    cut = np.full((env.num_envs, 1), -1.0, np.float32)
    paid = np.concatenate([env.step(cut)[1] for _ in range(600)])
    assert paid.sum() < 0.0


def test_the_twin_follows_the_policys_episodes_from_rest():
    env, twin = _twin_env()
    env.seed(3)
    env.reset()
    main = twin.main
    for k in range(41):
        env.step(np.full((env.num_envs, 1), 0.5 if k % 2 else -0.5, np.float32))
        # after every restart (steps 20 and 40) the twin runs the policy's new plant, target, baseline
        assert [p for p in twin.twin.params] == [p for p in main.params]
        assert twin.twin.target_names == main.target_names
        np.testing.assert_array_equal(twin.twin.residual.knobs, main.residual.knobs)
        np.testing.assert_array_equal(twin.twin.steps, main.steps)
    fresh = main.steps == 1
    assert fresh.all()  # every sub-env is one step into a new episode


def test_mirror_refuses_an_env_of_another_shape():
    a = VectorVentricleEnv(num_envs=2, preset="tcpa", baseline="schedule", target_plant=True)
    b = VectorVentricleEnv(num_envs=3, preset="tcpa", baseline="schedule", target_plant=True)
    with pytest.raises(ValueError, match="source has 3 sub-envs"):
        a.mirror(b, np.ones(2, dtype=bool))


@pytest.mark.parametrize("bad", [-1.0, float("nan"), True, "1"])
def test_a_bad_twin_scale_is_refused_naming_it(bad):
    with pytest.raises(ValueError, match="twin_reward="):
        default_config("tcpa", "ppo", "residual", twin_reward=bad)


def test_the_twin_needs_the_residual_level_on_the_reduced_backend():
    with pytest.raises(ValueError, match="twin_reward=1000.0: the twin runs at the residual level"):
        default_config("tcpa", "ppo", "step", twin_reward=1000.0)
    with pytest.raises(ValueError, match="twin_reward"):
        default_config("tcpa", "ppo", "residual", backend="rigid")
