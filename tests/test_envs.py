"""Gymnasium environments: spec conformance, determinism, state, reward books, vector twin."""

import warnings

import gymnasium as gym
import numpy as np
import pytest

import softventricle.envs  # noqa: F401  (registers the ids)
from softventricle.envs import targets as T
from softventricle.envs.sb3 import SB3VecEnv
from softventricle.envs.task import REWARD_TERMS
from softventricle.envs.vector_env import VectorVentricleEnv
from softventricle.envs.ventricle_env import VentricleEnv

IDS = ["SoftVentricle/TCPA-v0", "SoftVentricle/SEA-v0"]


def rollout(env, seed, n, actions_seed=1):
    rng = np.random.default_rng(actions_seed)
    obs, _ = env.reset(seed=seed)
    out = [obs]
    for _ in range(n):
        obs, r, term, trunc, info = env.step(rng.uniform(-1, 1, size=(1,)).astype(np.float32))
        out.append(np.concatenate([obs, [r]]))
    return np.array(out, dtype=object)


@pytest.mark.parametrize("env_id", IDS)
@pytest.mark.parametrize("backend", ["reduced", "rigid"])
def test_checkers_pass_without_warnings(env_id, backend):
    from gymnasium.utils.env_checker import check_env
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        env = gym.make(env_id, backend=backend, disable_env_checker=True).unwrapped
        check_env(env, skip_render_check=True)
        sb3_check_env(VentricleEnv(preset=env.preset, backend=backend), warn=True)


def test_make_with_module_prefix_registers():
    env = gym.make("softventricle.envs:SoftVentricle/TCPA-v0", backend="reduced")
    assert env.spec.max_episode_steps == 1500
    env.close()


@pytest.mark.parametrize("env_id", IDS)
@pytest.mark.parametrize("backend", ["reduced", "rigid"])
def test_same_seed_same_rollout_and_reset_restores(env_id, backend):
    kw = {"backend": backend, "randomize": {"R2": 0.3}}
    a = rollout(gym.make(env_id, **kw), 7, 40)
    env = gym.make(env_id, **kw)
    b = rollout(env, 7, 40)
    c = rollout(env, 7, 40)  # reset after stepping: the full state is restored
    for x, y, z in zip(a, b, c, strict=True):
        assert np.array_equal(np.asarray(x, float), np.asarray(y, float))
        assert np.array_equal(np.asarray(x, float), np.asarray(z, float))


@pytest.mark.parametrize("env_id", IDS)
@pytest.mark.parametrize("backend", ["reduced", "rigid"])
def test_set_state_mid_episode_continues_identically(env_id, backend):
    env = gym.make(env_id, backend=backend).unwrapped
    env.reset(seed=3)
    for _ in range(35):
        env.step(np.array([0.6], np.float32))
    state = env.get_state()
    first = [env.step(np.array([a], np.float32))[:2] for a in np.linspace(-1, 1, 20)]
    env.set_state(state)
    again = [env.step(np.array([a], np.float32))[:2] for a in np.linspace(-1, 1, 20)]
    for (o1, r1), (o2, r2) in zip(first, again, strict=True):
        assert np.array_equal(o1, o2) and r1 == r2


@pytest.mark.parametrize("env_id", IDS)
def test_reward_is_the_sum_of_its_terms_and_cycles_report_metrics(env_id):
    env = gym.make(env_id, backend="reduced")
    env.reset(seed=0)
    cycles = 0
    for k in range(610):
        _, r, _, _, info = env.step(np.array([np.sin(k / 20.0)], np.float32))
        assert r == pytest.approx(sum(info[f"reward_{t}"] for t in REWARD_TERMS), abs=1e-12)
        assert all(info[f"reward_{t}"] <= 0.0 for t in REWARD_TERMS)
        if "cycle" in info:
            cycles += 1
            assert (k + 1) % 300 == 0 and info["cycle"]["loop_error"] >= 0 and info["cycle"]["energy_J"] > 0
    assert cycles == 2


@pytest.mark.parametrize("backend", ["reduced", "rigid"])
def test_interleaved_instances_match_each_alone(backend):
    a = rollout(gym.make("SoftVentricle/SEA-v0", backend=backend), 5, 30)
    x, y = gym.make("SoftVentricle/SEA-v0", backend=backend), gym.make("SoftVentricle/SEA-v0", backend=backend)
    x.reset(seed=5)
    y.reset(seed=11)
    rng, other = np.random.default_rng(1), np.random.default_rng(2)
    got = []
    for _ in range(30):
        obs, r, *_ = x.step(rng.uniform(-1, 1, size=(1,)).astype(np.float32))
        y.step(other.uniform(-1, 1, size=(1,)).astype(np.float32))
        got.append(np.concatenate([obs, [r]]))
    for g, e in zip(got, a[1:], strict=True):
        assert np.array_equal(g, np.asarray(e, float))


@pytest.mark.parametrize("preset", ["tcpa", "sea"])
def test_vector_sub_env_k_is_the_single_env_seeded_alike(preset):
    kw = {"preset": preset, "randomize": {"R2": 0.3}, "target_set": "train"}
    n, seed, steps = 4, 20, 650
    vec = VectorVentricleEnv(num_envs=n, max_episode_steps=320, **kw)
    rng = np.random.default_rng(9)
    actions = rng.uniform(-1, 1, size=(steps, n, 1)).astype(np.float32)
    vobs, _ = vec.reset(seed=seed)
    vec_rows = [[vobs[k]] for k in range(n)]
    for s in range(steps):
        vobs, vr, vterm, vtrunc, vinfo = vec.step(actions[s])
        for k in range(n):
            final = vinfo["final_obs"][k] if vinfo.get("_final_obs", np.zeros(n, bool))[k] else vobs[k]
            vec_rows[k].append((final, vr[k], bool(vterm[k] or vtrunc[k])))
    for k in (0, n - 1):
        env = gym.wrappers.TimeLimit(VentricleEnv(backend="reduced", **kw), 320)
        obs, _ = env.reset(seed=seed + k)
        assert np.array_equal(obs, vec_rows[k][0])
        for s in range(steps):
            obs, r, term, trunc, _ = env.step(actions[s, k])
            v_obs, v_r, v_done = vec_rows[k][s + 1]
            assert np.array_equal(obs, v_obs) and r == v_r and (term or trunc) == v_done, (k, s)
            if term or trunc:
                obs, _ = env.reset()


def test_make_vec_and_sb3_adapter():
    from stable_baselines3.common.vec_env import VecEnv

    vec = gym.make_vec("SoftVentricle/TCPA-v0", num_envs=3, vectorization_mode="vector_entry_point")
    obs, _ = vec.reset(seed=0)
    assert obs.shape == (3, 16) and vec.unwrapped.max_episode_steps == 1500
    sb3 = SB3VecEnv(vec.unwrapped)
    assert isinstance(sb3, VecEnv)
    sb3.seed(0)
    assert np.array_equal(sb3.reset(), obs)
    o, r, d, infos = sb3.step(np.zeros((3, 1), np.float32))
    assert o.shape == (3, 16) and r.shape == (3,) and not d.any() and "reward_track" in infos[0]
    with pytest.raises(ValueError, match="rigid"):
        gym.make_vec("SoftVentricle/TCPA-v0", num_envs=2, vectorization_mode="vector_entry_point", backend="rigid")


@pytest.mark.parametrize("bad", [np.nan, np.inf, 1.5, -3.0])
def test_bad_actions_raise(bad):
    env = gym.make("SoftVentricle/TCPA-v0", backend="reduced", disable_env_checker=True)
    env.reset(seed=0)
    with pytest.raises(ValueError, match="action="):
        env.step(np.array([bad], np.float32))
    vec = VectorVentricleEnv(num_envs=2)
    vec.reset(seed=0)
    with pytest.raises(ValueError, match=r"actions\[1\]="):
        vec.step(np.array([[0.0], [bad]], np.float32))


def test_physical_failure_terminates_with_the_failure_term():
    """Three times the rated current against a shut outlet: the pressure passes 300 mmHg."""
    env = VentricleEnv(backend="reduced", params={"P_th": 280.0}, tcpa_action="current", I_max=1.5)
    env.reset(seed=0)
    terminated = False
    for _ in range(3000):
        *_, terminated, _, info = env.step(np.array([1.0], np.float32))
        if terminated:
            break
    assert terminated and info["reward_failure"] < 0 and "over-pressure" in info["failure"]


# --------------------------------------------------------------------------- targets


def test_library_sets_are_disjoint_feasible_and_closed():
    lib = T.load_library()
    for preset in ("tcpa", "sea"):
        train, held = lib[preset]["train"], lib[preset]["held_out"]
        assert len(train) >= 10 and len(held) >= 5
        assert not {t.name for t in train} & {t.name for t in held}
        for t in train + held:
            T.validate_loop(t.name, t.phase, t.P, t.V, t.t_cycle)
            assert t.SV > 0.5 and t.P_max > 20


@pytest.mark.parametrize("preset", ["tcpa", "sea"])
def test_library_target_is_the_periodic_loop_of_its_recorded_plant_and_schedule(preset):
    from softventricle.scripts.make_targets import periodic_loop

    t = T.load_library()[preset]["held_out"][0]
    assert set(t.meta["params"]) and t.meta["params"] != {}
    again = periodic_loop(preset, t.meta["schedule"], t.meta["params"])
    np.testing.assert_allclose(again["P"], t.P, atol=2e-6)
    np.testing.assert_allclose(again["V"], t.V, atol=2e-6)


def test_user_csv_target(tmp_path):
    good = tmp_path / "loop.csv"
    ph = np.arange(50) / 50
    rows = ["phase,P,V"] + [f"{p},{10 + 30 * np.sin(np.pi * p) ** 2},{60 - 5 * np.sin(np.pi * p)}" for p in ph]
    good.write_text("\n".join(rows) + "\n")
    env = VentricleEnv(backend="reduced", target=str(good))
    env.reset(seed=0)
    assert env.target.name == "loop"
    cases = {
        "phase,P\n0,1\n": "header must be phase,P,V",
        "phase,P,V\n0,5,60\n0.5,nan,60\n0.6,5,60\n0.7,5,60\n": "row 3: P=nan is not finite",
        "phase,P,V\n0,5,60\n0.5,5,60\n0.4,5,60\n0.7,5,60\n": "row 4: phase=0.4 does not increase",
        "phase,P,V\n0,5,60\n0.2,40,55\n0.5,40,50\n0.9,5,50\n": "row 5: the loop is not closed",
        "phase,P,V\n0,5,60\n0.2,400,55\n0.5,40,50\n0.9,5,60\n": "row 3: P=400.0 is out of range",
        "phase,P,V\n0,5,60\n1.0,5,60\n": "need at least 4 samples",
    }
    for text, fragment in cases.items():
        bad = tmp_path / "bad.csv"
        bad.write_text(text)
        with pytest.raises(ValueError) as err:
            T.read_target_csv(bad, 30.0)
        assert fragment in str(err.value) and "\n" not in str(err.value)
