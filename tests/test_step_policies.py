"""The shipped step-level policies: plain stable-baselines3 on ``gymnasium.make``, and their measured ratios."""

from __future__ import annotations

import json

import gymnasium as gym
import numpy as np
import pytest

import softventricle.envs  # noqa: F401 - registers the ids
from softventricle.controllers.rl import POLICY_DIR

SHIPPED = [p for p in ("tcpa", "sea") if (POLICY_DIR / f"{p}-step.zip").is_file()]
IDS = {"tcpa": "SoftVentricle/TCPA-v0", "sea": "SoftVentricle/SEA-v0"}
MAKE = {"baseline": "schedule", "residual_scale": 0.02, "residual_law": "integral", "feedback_obs": True}
"""What the policies were trained with (their .json's ``env``), as a user passes it to ``gymnasium.make``."""


def test_at_least_one_step_level_policy_ships_with_its_reproducing_command():
    assert SHIPPED
    for preset in SHIPPED:
        meta = json.loads((POLICY_DIR / f"{preset}-step.json").read_text())
        assert meta["preset"] == preset and meta["algo"] == "ppo" and meta["command"].startswith("ventricle train")
        assert {k: meta["env"][k] for k in MAKE} == MAKE and meta["env"]["control_dt"] == 0.1


@pytest.mark.parametrize("backend", ["reduced", "rigid"])
@pytest.mark.parametrize("preset", SHIPPED)
def test_a_shipped_step_policy_runs_with_plain_sb3_on_gym_make_for_one_cycle(preset, backend):
    from stable_baselines3 import PPO

    model = PPO.load(POLICY_DIR / f"{preset}-step.zip", device="cpu")
    env = gym.make(IDS[preset], backend=backend, **MAKE)
    obs, _ = env.reset(seed=1000)
    actions, info = [], {}
    for _ in range(300):  # one 30 s cycle at the env's own 0.1 s control step
        action, _ = model.predict(obs, deterministic=True)
        obs, reward, terminated, truncated, info = env.step(action)
        actions.append(float(action[0]))
        assert np.isfinite(reward) and not terminated
    assert "cycle" in info and np.isfinite(info["cycle"]["loop_error"])
    assert np.ptp(actions) > 0  # it acts at every step, not a constant


@pytest.mark.slow  # the evaluation protocol on the 8 held-out targets: a few minutes
@pytest.mark.parametrize("preset", SHIPPED)
def test_the_shipped_step_policy_ratios_are_those_documented(preset):
    """Re-measures the ratios of docs/controllers.md §5 (reduced backend) to 1 %, and the issue's bars."""
    from softventricle.controllers import evaluate as ev
    from softventricle.controllers.rl import load_policy
    from softventricle.envs.targets import library_targets

    documented = {"tcpa": {"oracle": 1.253, "optimised": 0.6264, "open_loop": 0.01191},
                  "sea": {"oracle": 0.6468, "optimised": 0.4775, "open_loop": 0.03514}}[preset]
    goals = {"tcpa": {"oracle": 1.5, "optimised": 0.8, "open_loop": 0.1},
             "sea": {"oracle": 2.0, "optimised": 0.9, "open_loop": 0.2}}[preset]
    setup = ev.EvalSetup(preset, list(library_targets(preset, "held_out")))
    rows, _ = ev.evaluate(setup, ["oracle", "optimised", "open_loop", "ppo"], "reduced",
                          {"ppo": load_policy(POLICY_DIR / f"{preset}-step.zip")})
    means = ev.mean_loop_error(rows)
    for ref, ratio in documented.items():
        assert means["ppo"] / means[ref] == pytest.approx(ratio, rel=0.01), ref
        assert means["ppo"] / means[ref] < goals[ref], ref  # the bars


@pytest.mark.slow  # three laws on two held-out targets, 10 cycles each: about half a minute
def test_an_integrating_residual_law_beats_the_memoryless_one_it_integrates():
    """docs/controllers.md §4.2b: the same law on the last cycle's SV error, integrated, corrects more."""
    from softventricle.scripts.residual_laws import law_loop_errors

    zero = law_loop_errors("tcpa", "zero", 0.0, n_targets=2).mean()
    direct = law_loop_errors("tcpa", "direct", 0.03, n_targets=2).mean()
    integral = law_loop_errors("tcpa", "integral", 0.25, n_targets=2).mean()
    assert integral < direct <= zero
    assert integral < 0.8 * zero  # the per-plant correction the issue asks the policies for


@pytest.mark.parametrize(("args", "name"), [(("tcpa", "pid", 1.0), "law"), (("tcpa", "integral", -1.0), "gain"),
                                            (("tcpa", "integral", 1.0, 0.02, 9), "n_targets"),
                                            (("tcpa", "integral", 1.0, 0.02, 1, "mujoco"), "backend")])
def test_the_residual_law_script_names_a_bad_argument(args, name):
    from softventricle.scripts.residual_laws import law_loop_errors

    with pytest.raises(ValueError, match=f"^{name}="):
        law_loop_errors(*args)
