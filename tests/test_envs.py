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


@pytest.mark.slow  # a held-out target re-simulated to its periodic state: 5-6 s per preset
@pytest.mark.parametrize("preset", ["tcpa", "sea"])
def test_library_target_is_the_periodic_loop_of_its_recorded_plant_and_schedule(preset):
    from softventricle.envs.target_library import periodic_loop

    t = T.load_library()[preset]["held_out"][0]
    assert set(t.meta["params"]) and t.meta["params"] != {}
    again = periodic_loop(preset, t.meta["schedule"], t.meta["params"])
    np.testing.assert_allclose(again["P"], t.P, atol=2e-6)
    np.testing.assert_allclose(again["V"], t.V, atol=2e-6)


@pytest.mark.slow  # 72 SEA cycles at the targets' 10 ms control step: about 35 s
def test_a_slowly_refilling_plant_gets_the_cycles_its_loop_needs_to_close():
    """Draw 301 of the SEA's training targets from seed 1 refills slowly: its loop is still 5.7e-3
    open after the usual 12 cycles. The library runs such a plant for SLOW_CYCLES instead, and its
    loop closes (so ``training_targets("sea", 1024, 1)`` no longer raises); the plants that closed
    in 12 keep their 12-cycle loops."""
    from softventricle.envs import target_library as L

    knobs, plants = L.draw_plants("sea", 302, np.random.default_rng(1))
    knobs, plants = [knobs[0], knobs[301]], [plants[0], plants[301]]
    first = L.periodic_loops("sea", knobs, plants)
    assert first[0]["closure"] <= L.CLOSURE_TOL < first[1]["closure"]
    closed = L._closed(L.periodic_loops, "sea", knobs, plants)
    assert closed[0] == first[0]
    assert closed[1]["closure"] <= L.CLOSURE_TOL


def test_user_csv_target(tmp_path):
    good = tmp_path / "loop.csv"
    ph = np.arange(50) / 50
    rows = ["phase,P,V"] + [f"{p},{10 + 30 * np.sin(np.pi * p) ** 2},{60 - 5 * np.sin(np.pi * p)}" for p in ph]
    good.write_text("\n".join(rows) + "\n")
    env = VentricleEnv(backend="reduced", target=str(good))
    env.reset(seed=0)
    assert env.target.name == "loop"
    cases = {
        "phase,P\n0,1\n": "line 1: missing column(s) V; the header must name phase,P,V",
        "phase,P,V\n0,5,60\n0.5,nan,60\n0.6,5,60\n0.7,5,60\n": "line 3: column P: nan is not a finite number",
        "phase,P,V\n0,5,60\n0.5,5,60\n0.4,5,60\n0.7,5,60\n": "line 4: phase=0.4 does not increase",
        "phase,P,V\n0,5,60\n0.2,40,55\n0.5,40,50\n0.9,5,50\n": "line 5: the loop is not closed",
        "phase,P,V\n0,5,60\n0.2,400,55\n0.5,40,50\n0.9,5,60\n": "line 3: P=400.0 is out of range",
        "phase,P,V\n0,5,60\n1.0,5,60\n": "2 data row(s): need at least 4",
    }
    for text, fragment in cases.items():
        bad = tmp_path / "bad.csv"
        bad.write_text(text)
        with pytest.raises(ValueError) as err:
            T.read_target_csv(bad, 30.0)
        assert fragment in str(err.value) and str(err.value).startswith(f"{bad}: ") and "\n" not in str(err.value)


# --------------------------------------------------------------------------- options for controllers


def test_target_plant_makes_a_library_target_reachable():
    """On the plant it was made on, a target's own schedule retraces it; on the preset's it cannot."""
    from softventricle.controllers.open_loop import Schedule

    t = T.load_library()["tcpa"]["held_out"][0]
    errors = {}
    for own in (True, False):
        env = VentricleEnv(backend="reduced", target=t.name, target_plant=own)
        env.reset(seed=0)
        assert (env.plant.get("F_ext") == t.meta["params"]["F_ext"]) is own
        law = Schedule(env.plant, 0.1, **t.meta["schedule"])
        for _ in range(12 * 300):
            d = law(env.physics.readouts())
            *_, info = env.step(np.array([2 * d - 1], np.float32))
        errors[own] = info["cycle"]["loop_error"]
    assert errors[True] < 1e-3 < 0.05 < errors[False]


def test_target_plant_draws_the_target_first_then_randomises_its_plant():
    env = VentricleEnv(backend="reduced", target_plant=True, randomize={"R2": 0.3}, target_set="held_out")
    _, info = env.reset(seed=4)
    t = env.target
    assert env.plant.get("F_ext") == t.meta["params"]["F_ext"]
    assert 0.7 <= info["params"]["R2"] / t.meta["params"]["R2"] <= 1.3


def test_feedback_obs_appends_the_errors_now_and_of_the_last_cycle():
    from softventricle.envs.task import FEEDBACK_OBS

    env = VentricleEnv(backend="reduced", feedback_obs=True, target="tcpa-train-03")
    obs, _ = env.reset(seed=0)
    assert env.task.names[-5:] == FEEDBACK_OBS and obs.shape == (16 + 5,)
    assert np.array_equal(obs[-3:], np.zeros(3))
    t = env.target
    for k in range(300):
        obs, _, _, _, info = env.step(np.array([0.4 if k < 90 else -1.0], np.float32))
    r = env.physics.readouts()
    P_t, V_t = t.at(0.0)
    assert obs[-5] == pytest.approx((r["P"] - P_t) / t.P_span, rel=1e-5)
    assert obs[-4] == pytest.approx((r["V"] - V_t) / t.V_span, rel=1e-5, abs=1e-6)
    c = info["cycle"]
    assert obs[-3] == pytest.approx((c["SV"] - t.SV) / t.SV, rel=1e-5)
    assert obs[-2] == pytest.approx((c["P_max"] - t.P_max) / t.P_max, rel=1e-5)
    assert obs[-1] == pytest.approx(c["loop_error"], rel=1e-5)
    assert abs(obs[-3]) == pytest.approx(c["SV_error"], rel=1e-5)
    state = env.get_state()
    env.reset(seed=1)
    env.set_state(state)
    assert np.array_equal(env.task.observe(env._arrays(env.physics.readouts()), np.array([300]))[0], obs)


def test_observation_shows_the_phase_and_the_target_ahead_of_it():
    env = VentricleEnv(backend="reduced", target="tcpa-train-03", lookahead=3, lookahead_dt=2.0)
    env.reset(seed=0)
    names, t, spc = env.task.names, env.target, env.task.steps_per_cycle
    ahead = round(2.0 / env.control_dt)
    for k in range(1, 2 * spc + 7, 37):  # across the cycle's wrap-around
        while env._steps < k:
            obs, *_ = env.step(np.array([0.3], np.float32))
        col = dict(zip(names, obs, strict=True))
        phase = (k % spc) / spc
        assert col["phase_sin"] == pytest.approx(np.sin(2 * np.pi * phase), abs=1e-6)
        assert col["phase_cos"] == pytest.approx(np.cos(2 * np.pi * phase), abs=1e-6)
        for j in range(3):
            P_t, V_t = t.at(phase + j * ahead / spc)
            assert col[f"P_target_{j}"] == pytest.approx(P_t / 50.0, rel=1e-6)
            assert col[f"V_target_{j}"] == pytest.approx((V_t - t.V_mean) / 10.0, rel=1e-5, abs=1e-6)


def test_vector_twin_holds_with_the_controller_options():
    kw = {"preset": "tcpa", "randomize": {"R2": 0.3}, "target_plant": True, "feedback_obs": True,
          "control_dt": 0.5, "lookahead": 12, "lookahead_dt": 2.5}
    n, seed, steps = 3, 5, 140
    vec = VectorVentricleEnv(num_envs=n, max_episode_steps=60, **kw)
    actions = np.random.default_rng(2).uniform(-1, 1, size=(steps, n, 1)).astype(np.float32)
    vobs, _ = vec.reset(seed=seed)
    got = [vobs[1]]
    for s in range(steps):
        vobs, _, _, _, vinfo = vec.step(actions[s])
        got.append(vinfo["final_obs"][1] if vinfo.get("_final_obs", np.zeros(n, bool))[1] else vobs[1])
    env = gym.wrappers.TimeLimit(VentricleEnv(backend="reduced", **kw), 60)
    obs, _ = env.reset(seed=seed + 1)
    assert np.array_equal(obs, got[0])
    for s in range(steps):
        obs, _, term, trunc, _ = env.step(actions[s, 1])
        assert np.array_equal(obs, got[s + 1]), s
        if term or trunc:
            obs, _ = env.reset()


def test_vector_env_final_obs_rows_when_every_sub_env_ends_at_once():
    vec = VectorVentricleEnv(num_envs=3, max_episode_steps=2)
    vec.reset(seed=0)
    vec.step(np.zeros((3, 1), np.float32))
    _, _, _, trunc, info = vec.step(np.zeros((3, 1), np.float32))
    assert trunc.all() and info["final_obs"].shape == (3,)
    assert all(o.dtype == np.float32 and o.shape == (16,) for o in info["final_obs"])
    sb3 = SB3VecEnv(VectorVentricleEnv(num_envs=2, max_episode_steps=1))
    sb3.reset()
    *_, infos = sb3.step(np.zeros((2, 1), np.float32))
    assert infos[0]["terminal_observation"].dtype == np.float32


def test_vector_reset_with_one_target_per_sub_env():
    held = T.load_library()["tcpa"]["held_out"][:3]
    vec = VectorVentricleEnv(num_envs=3, target_plant=True)
    _, info = vec.reset(seed=0, options={"target": held})
    assert list(info["target"]) == [t.name for t in held]
    assert [p.get("F_ext") for p in vec.params] == [t.meta["params"]["F_ext"] for t in held]
    with pytest.raises(ValueError, match="2 targets for 3 sub-envs"):
        vec.reset(seed=0, options={"target": held[:2]})


# --------------------------------------------------------------------------- one pump, two fidelities


def test_make_and_make_vec_default_to_the_same_backend():
    from softventricle.envs.ventricle_env import DEFAULT_BACKEND

    for env_id in IDS:
        single = gym.make(env_id, disable_env_checker=True).unwrapped
        vec = gym.make_vec(env_id, num_envs=2).unwrapped
        assert single.backend == vec.backend == DEFAULT_BACKEND == "reduced"
        assert type(single.physics).__name__ == "ReducedPhysics"
        assert type(vec.physics).__name__ == "BatchReducedPhysics"


def test_library_holds_each_targets_loop_on_both_backends():
    """The same schedule on the same plant, traced by each backend: closed loops at the same phases,
    and different (the rigid model's mechanics move the loop: the point of scoring each backend
    against its own)."""
    lib = T.load_library()
    for sets in lib.values():
        for loops in sets.values():
            for t in loops:
                rig = t.for_backend("rigid")
                assert rig is not t and rig.name == t.name and rig.meta["backend"] == "rigid"
                assert rig.phase is t.phase and rig.P.shape == t.P.shape == rig.V.shape
                assert rig.meta["schedule"] == t.meta["schedule"] and rig.meta["params"] == t.meta["params"]
                assert t.for_backend("reduced") is t
                T.validate_loop(t.name, rig.phase, rig.P, rig.V, rig.t_cycle)  # finite, in range, closed
                assert not np.allclose(rig.V, t.V, atol=1e-3)


@pytest.mark.parametrize("backend", ["reduced", "rigid"])
def test_env_scores_against_the_loop_of_its_backend(backend, tmp_path):
    name = "tcpa-heldout-02"
    target = T.find_target("tcpa", name)
    env = VentricleEnv(backend=backend, target=name, target_plant=True)
    env.reset(seed=0)
    assert env.target.name == name
    np.testing.assert_array_equal(env.target.V, target.for_backend(backend).V)
    np.testing.assert_array_equal(env.task.targets[0].P, target.for_backend(backend).P)
    # a user's loop (CSV) is the same on every backend
    csv = tmp_path / "mine.csv"
    phase = np.arange(40) / 40
    P, V = 20 + 15 * np.sin(2 * np.pi * phase), 60 + 3 * np.cos(2 * np.pi * phase)
    rows = zip(phase.tolist(), P.tolist(), V.tolist(), strict=True)
    csv.write_text("phase,P,V\n" + "".join(f"{f!r},{p!r},{v!r}\n" for f, p, v in rows))
    mine = VentricleEnv(backend=backend, target=str(csv))
    mine.reset(seed=0)
    np.testing.assert_array_equal(mine.target.V, V)


@pytest.mark.parametrize("env_id", IDS)
@pytest.mark.parametrize("backend", ["reduced", "rigid"])
def test_pickle_and_deepcopy_step_identically(env_id, backend):
    import copy
    import pickle

    env = gym.make(env_id, backend=backend, randomize={"R2": 0.3})
    env.reset(seed=5)
    rng = np.random.default_rng(3)
    for _ in range(9):
        env.step(rng.uniform(-1, 1, size=(1,)).astype(np.float32))
    clones = [pickle.loads(pickle.dumps(env)), copy.deepcopy(env)]
    actions = rng.uniform(-1, 1, size=(25, 1)).astype(np.float32)
    ref = [env.step(a) for a in actions]
    for clone in clones:
        got = [clone.step(a) for a in actions]
        for (o1, r1, t1, u1, i1), (o2, r2, t2, u2, i2) in zip(ref, got, strict=True):
            assert np.array_equal(o1, o2) and r1 == r2 and t1 == t2 and u1 == u2 and i1.keys() == i2.keys()
    ref_reset, clone_reset = env.reset(seed=11)[0], clones[0].reset(seed=11)[0]
    assert np.array_equal(ref_reset, clone_reset)


def test_a_physical_failure_ends_the_episode_and_a_bad_action_is_raised(monkeypatch):
    """The env tells a plant's failure from a bad argument by the exception's type, not its text:
    a PhysicalRangeError terminates the episode (whatever it says), any other ValueError is raised."""
    from softventricle.models.physics import PhysicalRangeError

    env = VentricleEnv(backend="reduced")
    env.reset(seed=0)

    def fails(action):
        raise PhysicalRangeError("action=0.5 drove the state out of range")  # 'action' in the text

    monkeypatch.setattr(env.physics, "step", fails)
    _, reward, terminated, truncated, info = env.step(np.zeros(1, np.float32))
    assert terminated and not truncated and "out of range" in info["failure"] and reward <= -100.0

    def refuses(action):
        raise ValueError("duty=2 is out of range")

    monkeypatch.setattr(env.physics, "step", refuses)
    with pytest.raises(ValueError, match="duty=2"):
        env.step(np.zeros(1, np.float32))
