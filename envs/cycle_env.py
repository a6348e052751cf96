"""The cycle-level task: one step per cycle, the TCPA schedule's two knobs as the action.

At each cycle's start the agent sets the knobs u = (level, t_on) of the TCPA heating
:class:`~softventricle.envs.schedules.Schedule` (the knobs the feedback controller and the
optimised schedules set) as a correction of the nominal optimum u₀:

    offset_j = clip(offset_{j−1} + INCREMENT·a_j, −1, 1)   (``incremental``; else offset_j = a_j)
    u_j = clip(u₀ + KNOB_SCALE·offset_j),   a_j ∈ [−1, 1]²

and observes (:data:`OBS_NAMES`) the last cycle's normalised SV, P_max and peak-time errors,
the offset applied, u₀, the target's SV, P_max and peak time, and the cycle's index. The
reward is the cycle's loop-error improvement on a *twin* ventricle — the same plant from the
same rest state kept at u₀ — run in the same batched call (REWARD_SCALE·(e₀ − e)).

:class:`CycleBatch` is the engine (N ventricles and their twins, one batched call per
cycle); :class:`CycleEnv` is one of them as a Gymnasium environment, registered as
``SoftVentricle/TCPA-Cycle-v0``; :class:`~softventricle.envs.sb3.CycleVecEnv` is N of them as
a stable-baselines3 ``VecEnv`` (the training environment of the shipped cycle-level policy).
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from softventricle.envs import CYCLE_EPISODE
from softventricle.envs import targets as targets_mod
from softventricle.envs.schedules import KNOBS, BatchSchedule
from softventricle.envs.targets import TargetLoop
from softventricle.envs.task import TrackingTask
from softventricle.envs.ventricle_env import P_SAFE_MMHG, env_action, native_command, power_max, target_base
from softventricle.models.physics import BatchReducedPhysics
from softventricle.models.physics.parameters import VentricleParams, get_preset, with_overrides

TIME_SCALE_S = 10.0
"""Seconds per unit of the peak-time error (and of the feedback controller's time knob)."""


def target_peak_time(target: TargetLoop) -> float:
    """Time of the target's peak pressure in its cycle (s)."""
    return float(target.phase[int(np.argmax(target.P))] * target.t_cycle)


KNOB_SCALE = np.array([0.03, 0.6])
"""How far an action of ±1 moves each knob from the nominal optimum u₀ (duty 1, s). With R2
within ±30 %, the evaluation plants' optima (``oracle``) lie within 0.013 in duty and 0.1 s
of the nominal ones on the library's held-out targets: the corrections are small, and so
must the exploration be."""

OBS_NAMES: tuple[str, ...] = (
    "SV_error", "P_max_error", "t_peak_error", "first_cycle", "offset_level", "offset_t_on",
    "u0_level", "u0_t_on", "SV_target", "P_max_target", "t_peak_target", "cycle",
)
"""The observation: the last cycle's errors (SV and P_max relative, peak time in units of
10 s; zero before the first cycle, flagged by ``first_cycle``), the applied action, u₀ (duty,
t_on/30 s), the target's SV/10 mL, P_max/50 mmHg and peak time/30 s, and the cycle index/10."""

REWARD_SCALE = 100.0
"""Reward per unit of loop error improved on the nominal schedule's twin."""

U0_NOISE = np.array([0.002, 0.05])
"""Half-widths of the uniform error added to u₀ in training (duty 1, s): the nominal
optimum is found on a grid (0.001 in duty, 0.1 s), not exactly."""


def knob_bounds(kind: str) -> tuple[np.ndarray, np.ndarray]:
    """The knobs' ranges (those the optimiser searches)."""
    if kind != "tcpa":
        raise ValueError(f"the cycle-level policy sets TCPA schedules; preset kind {kind!r} is not supported "
                         "(train it with --level step)")
    knobs = KNOBS["tcpa"]
    return np.array([k.lo for k in knobs]), np.array([k.hi for k in knobs])


INCREMENT = 0.25
"""With ``incremental``, the largest change of the offset per cycle (in units of KNOB_SCALE)."""


def next_offset(offset: np.ndarray, action: np.ndarray, incremental: bool) -> np.ndarray:
    """The knobs' offset from u₀ (units of KNOB_SCALE) after ``action``.

    The action itself, or with ``incremental`` the last offset moved by INCREMENT·action (an
    integrating law: a policy that outputs zero keeps the knobs, and an imprecise gain is
    corrected next cycle).
    """
    a = np.clip(np.asarray(action, dtype=float), -1.0, 1.0)
    return np.clip(offset + INCREMENT * a, -1.0, 1.0) if incremental else a


def knobs_of(u0: np.ndarray, action: np.ndarray, kind: str = "tcpa") -> np.ndarray:
    """The knobs u = clip(u₀ + KNOB_SCALE·a) for actions ``a`` in [−1, 1] (rows or one vector)."""
    lo, hi = knob_bounds(kind)
    return np.clip(u0 + KNOB_SCALE * np.clip(action, -1.0, 1.0), lo, hi)


def target_goal(target: TargetLoop) -> np.ndarray:
    """The target's (SV mL, P_max mmHg, peak time s)."""
    return np.array([target.SV, target.P_max, target_peak_time(target)])


def observation(errors: np.ndarray, first: np.ndarray, action: np.ndarray, u0: np.ndarray, goal: np.ndarray,
                cycle: np.ndarray) -> np.ndarray:
    """The :data:`OBS_NAMES` vector of N ventricles (arrays with a leading axis N), float32."""
    return np.concatenate([
        errors, first[:, None], action, u0 / np.array([1.0, 30.0]), goal / np.array([10.0, 50.0, 30.0]),
        cycle[:, None] / CYCLE_EPISODE], axis=1).astype(np.float32)


def cycle_errors(measured: np.ndarray, goal: np.ndarray) -> np.ndarray:
    """Normalised errors of measured (SV, P_max, t_peak) rows against the goals (as CycleFeedback's)."""
    return (measured - goal) / np.stack([goal[:, 0], goal[:, 1], np.full(len(goal), TIME_SCALE_S)], axis=1)


class CycleMeter:
    """SV, P_max and the peak's time of the cycle under way, for N ventricles (the feedback controller's rule)."""

    def __init__(self, n: int, control_dt: float, steps_per_cycle: int) -> None:
        self.control_dt, self.steps_per_cycle = control_dt, steps_per_cycle
        self.reset(n)

    def reset(self, n: int) -> None:
        """Start a new cycle."""
        self.V_max, self.V_min = np.full(n, -np.inf), np.full(n, np.inf)
        self.P_max, self.t_peak = np.full(n, -np.inf), np.zeros(n)

    def add(self, r: dict[str, Any]) -> None:
        """Read-outs at the start of a control step."""
        k = np.mod(np.round(np.asarray(r["t"]) / self.control_dt).astype(int), self.steps_per_cycle)
        P, V = np.asarray(r["P"], dtype=float), np.asarray(r["V"], dtype=float)
        np.maximum(self.V_max, V, out=self.V_max)
        np.minimum(self.V_min, V, out=self.V_min)
        higher = P > self.P_max
        self.P_max = np.where(higher, P, self.P_max)
        self.t_peak = np.where(higher, k * self.control_dt, self.t_peak)

    def measured(self) -> np.ndarray:
        """(N, 3): SV (mL), P_max (mmHg), t_peak (s) of the cycle."""
        return np.stack([self.V_max - self.V_min, self.P_max, self.t_peak], axis=1)


class CycleBatch:
    """N reduced-order TCPA ventricles and their nominal twins, one cycle per step.

    Each episode: every ventricle draws a target from ``pool``, runs it on the plant the
    target was made on with R2 scaled by U(1 − randomize, 1 + randomize) (as the environment's
    ``target_plant=True, randomize={"R2": ...}``), starts from rest, and gets u₀ = the
    target's generating schedule plus U(−1, 1)·``u0_noise``. A step applies the knobs of
    :func:`knobs_of` for one whole cycle (the physics stepped at ``control_dt`` through the
    environment's float32 actions, as :func:`~softventricle.controllers.optimise.simulate_schedules`).
    The reward is the cycle's improvement on the nominal schedule, REWARD_SCALE·(e₀ − e): e is
    the cycle's loop error (the environment's own metric) and e₀ that of a twin ventricle, the
    same plant from the same rest state run at u₀ throughout, in the same batched call. The
    targets' loop errors differ far more from one another (0.006 to 0.035 at u₀) than a good
    correction changes them (a few thousandths); the twin takes that spread out of the
    returns, so what is left is the policy's own effect. A ventricle over ``P_SAFE_MMHG``
    fails (reward −10).

    Args:
        preset: the preset (TCPA).
        pool: the targets (each with ``meta["params"]`` and ``meta["schedule"]``).
        n: ventricles.
        randomize: the R2 half-width.
        control_dt: the control step (s).
        incremental: the integrating law (each action moves the offset by INCREMENT at most).
        u0_noise: half-widths of the uniform error added to u₀ (duty 1, s).
    """

    def __init__(self, preset: str, pool: list[TargetLoop], n: int, randomize: float = 0.3, control_dt: float = 0.1,
                 incremental: bool = False, u0_noise=U0_NOISE) -> None:
        base = get_preset(preset)
        self.kind = base.kind
        knob_bounds(self.kind)
        missing = [t.name for t in pool if "schedule" not in t.meta]
        if missing:
            raise ValueError(f"pool: targets {', '.join(missing[:3])} carry no generating schedule (meta['schedule'])")
        self.base, self.pool, self.randomize, self.control_dt = base, list(pool), float(randomize), control_dt
        self.incremental, self.n = incremental, n
        self.u0_noise = np.asarray(u0_noise, dtype=float)

    def new_episode(self, rng: np.random.Generator, targets: list[TargetLoop] | None = None) -> np.ndarray:
        """Draw the episode of every ventricle (``targets``: given instead of drawn); the first observation."""
        n = self.n
        picks = rng.integers(0, len(self.pool), n)
        self.targets = [self.pool[j] for j in picks] if targets is None else list(targets)
        scale = rng.uniform(1.0 - self.randomize, 1.0 + self.randomize, n)
        self.plants: list[VentricleParams] = []
        for t, s in zip(self.targets, scale, strict=True):
            p = target_base(self.base, t)
            self.plants.append(with_overrides(p, {"R2": p.get("R2") * s}))
        sched = np.array([[t.meta["schedule"]["level"], t.meta["schedule"]["t_on"]] for t in self.targets])
        lo, hi = knob_bounds(self.kind)
        self.u0 = np.clip(sched + rng.uniform(-1.0, 1.0, (n, 2)) * self.u0_noise, lo, hi)
        self.goal = np.stack([target_goal(t) for t in self.targets])
        twins = self.plants + self.plants  # [0, n): the policy's; [n, 2n): the nominal schedule's twins
        self.sim = BatchReducedPhysics(twins, self.control_dt)
        self.task = TrackingTask(2 * n, self.kind, self.plants[0].protocol.t_cycle, self.control_dt,
                                 np.array([power_max(p, "duty", 0.6) for p in twins]))
        for i, t in enumerate(self.targets + self.targets):
            self.task.set_target(i, t)
        self.meter = CycleMeter(2 * n, self.control_dt, self.task.steps_per_cycle)
        self.steps = np.zeros(2 * n, dtype=int)
        self.offset = np.zeros((n, 2))
        self.cycle = 0
        zeros = np.zeros((n, 3))
        return observation(zeros, np.ones(n), np.zeros((n, 2)), self.u0, self.goal, np.zeros(n))

    def run_cycle(self, actions: np.ndarray) -> tuple[dict[str, np.ndarray], np.ndarray, np.ndarray]:
        """One cycle of every ventricle at the knobs of ``actions`` and of its twin at u₀.

        Returns (metrics, measured, failed) over the 2N ventricles, the twins last.
        """
        u = np.concatenate([knobs_of(self.u0, actions, self.kind), self.u0])
        schedule = BatchSchedule(self.plants + self.plants, self.control_dt, level=u[:, 0], t_on=u[:, 1])
        n = 2 * self.n
        failed = np.zeros(n, dtype=bool)
        self.meter.reset(n)
        metrics: dict[str, np.ndarray] = {}
        for _ in range(self.task.steps_per_cycle):
            r = self.sim.readouts()
            self.meter.add(r)
            a = env_action(self.kind, "duty", 0.6, schedule(r)).astype(float)
            failed |= self.sim.step(native_command(self.kind, "duty", 0.6, a))
            r = self.sim.readouts()
            failed |= r["P"] > P_SAFE_MMHG
            self.steps += 1
            _, _, done, m = self.task.reward(r, self.steps, failed)
            if done.any():
                metrics = m
        return metrics, self.meter.measured(), failed

    def step(self, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, dict[str, np.ndarray]]:
        """One cycle: (observation, reward, failed, per-ventricle results) of the N ventricles.

        The results: ``loop_error`` (inf for a failed one), ``nominal_loop_error`` (the twin's),
        and the cycle's metrics (:data:`~softventricle.envs.task.CYCLE_METRICS`).
        """
        actions = np.asarray(actions, dtype=np.float32).reshape(self.n, 2)
        self.offset = next_offset(self.offset, actions, self.incremental)
        metrics, measured, failed_all = self.run_cycle(self.offset)
        n = self.n
        loop_all = np.where(failed_all, np.inf, np.asarray(metrics["loop_error"], dtype=float))
        loop, loop0, failed, measured = loop_all[:n], loop_all[n:], failed_all[:n], measured[:n]
        gain = np.where(np.isfinite(loop0), loop0, 0.0) - loop
        reward = np.where(np.isfinite(loop), REWARD_SCALE * gain, -10.0).astype(np.float32)
        self.cycle += 1
        obs = observation(cycle_errors(measured, self.goal), np.zeros(n), self.offset, self.u0, self.goal,
                          np.full(n, self.cycle))
        obs[failed] = 0.0
        results = {k: np.asarray(v, dtype=float)[:n] for k, v in metrics.items()}
        results.update(loop_error=loop, nominal_loop_error=loop0)
        return obs, reward, failed, results


class CycleEnv(gym.Env):
    """The cycle-level task for one TCPA ventricle (``SoftVentricle/TCPA-Cycle-v0``).

    ## Description

    One step is one 30 s cycle of the reduced-order model. At each cycle's start the agent
    corrects the heating schedule's knobs (level, t_on) around the nominal optimum u₀, the
    target's generating schedule (what ``optimised`` finds on the library's targets); the
    plant is the target's own with R2 scaled by U(0.7, 1.3), unknown to the agent. The task
    is :class:`CycleBatch`'s with N = 1 (the module docstring gives the law).

    ## Action space

    ``Box(-1, 1, (2,), float32)``: the change of the offset of (level, t_on) from u₀, in units of
    INCREMENT·KNOB_SCALE = (0.0075 duty, 0.15 s) per cycle (``incremental=True``, default),
    or the offset itself in units of KNOB_SCALE = (0.03 duty, 0.6 s) (``incremental=False``).
    A zero action keeps u₀: the nominal schedule.

    ## Observation space

    ``Box(-inf, inf, (12,), float32)``, :data:`OBS_NAMES`: the last cycle's (SV − SV*)/SV*,
    (P_max − P_max*)/P_max*, (t_peak − t_peak*)/10 s (zero before the first cycle, flagged by
    ``first_cycle``), the offset (2, units of KNOB_SCALE), u₀ (duty, t_on/30 s), the target's
    SV/10 mL, P_max/50 mmHg and t_peak/30 s, and the cycle's index/10.

    ## Rewards

    REWARD_SCALE·(e₀ − e): the cycle's loop error e against that of the twin at u₀, e₀ (so a
    zero policy earns exactly 0); −10 on failure. ``info``: ``loop_error``,
    ``nominal_loop_error``, ``knobs`` and the cycle's metrics (``cycle``).

    ## Episode end

    ``terminated`` on over-pressure; the registered id truncates after :data:`CYCLE_EPISODE`
    cycles (the evaluation's ten; the tenth is scored).

    ## Arguments

    ``preset`` ("tcpa"), ``target`` (a library name or :class:`~softventricle.envs.targets.TargetLoop`
    with a generating schedule; None draws from ``target_set``), ``target_set``, ``targets_file``,
    ``randomize`` (the R2 half-width, 0.3), ``incremental`` (True), ``u0_noise`` (0: u₀ is the
    generating schedule; the training environment uses :data:`U0_NOISE`).

    ## Version history

    * v0: initial version.
    """

    metadata = {"render_modes": []}

    def __init__(self, preset: str = "tcpa", target=None, target_set: str = "train", targets_file: str | None = None,
                 randomize: float = 0.3, incremental: bool = True, u0_noise=(0.0, 0.0)) -> None:
        if target_set not in targets_mod.TARGET_SETS:
            raise ValueError(f"target_set={target_set!r} is not valid; valid: {', '.join(targets_mod.TARGET_SETS)}")
        if isinstance(randomize, bool) or not isinstance(randomize, int | float) or not 0.0 <= randomize <= 0.9:
            raise ValueError(f"randomize={randomize!r} is out of range: must be a fraction in [0, 0.9]")
        noise = np.asarray(u0_noise, dtype=float)
        if noise.shape != (2,) or not np.all(np.isfinite(noise)) or np.any(noise < 0):
            raise ValueError(f"u0_noise={u0_noise!r} is not valid: must be two half-widths ≥ 0 (duty, s)")
        self.preset = preset
        pool = targets_mod.library_targets(preset, target_set, targets_file)
        self.fixed_target = None
        if target is not None:
            self.fixed_target = target if isinstance(target, TargetLoop) else targets_mod.find_target(
                preset, str(target), targets_file)
        self.batch = CycleBatch(preset, pool if self.fixed_target is None else [self.fixed_target], 1,
                                float(randomize), 0.1, bool(incremental), noise)
        self.observation_space = spaces.Box(-np.inf, np.inf, (len(OBS_NAMES),), np.float32)
        self.action_space = spaces.Box(-1.0, 1.0, (2,), np.float32)

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        """A new episode: a target (``options={"target": ...}`` or drawn), its plant, u₀; from rest."""
        super().reset(seed=seed)
        given = (options or {}).get("target")
        if given is not None and not isinstance(given, TargetLoop):
            given = targets_mod.find_target(self.preset, str(given))
        obs = self.batch.new_episode(self.np_random, None if given is None else [given])
        t, u0 = self.batch.targets[0], self.batch.u0[0]
        return obs[0], {"target": t.name, "u0": {"level": float(u0[0]), "t_on": float(u0[1])},
                        "R2": self.batch.plants[0].get("R2")}

    def step(self, action):
        """One whole cycle at the corrected knobs."""
        a = np.asarray(action, dtype=np.float32).reshape(-1)
        if a.size != 2 or not np.all(np.isfinite(a)) or np.any(np.abs(a) > 1.0):
            raise ValueError(f"action={action!r} is out of range: must be two finite values in [-1, 1]")
        obs, reward, failed, res = self.batch.step(a[None, :])
        u = knobs_of(self.batch.u0, self.batch.offset, self.batch.kind)[0]
        info = {"loop_error": float(res["loop_error"][0]), "nominal_loop_error": float(res["nominal_loop_error"][0]),
                "knobs": {"level": float(u[0]), "t_on": float(u[1])},
                "cycle": {k: float(v[0]) for k, v in res.items() if k not in ("loop_error", "nominal_loop_error")}}
        info["cycle"]["loop_error"] = info["loop_error"]
        return obs[0], float(reward[0]), bool(failed[0]), False, info


def final_loop_errors(model, env) -> np.ndarray:
    """The last cycle's loop error of each sub-env under the deterministic policy, one episode.

    ``env`` is a :class:`~softventricle.envs.sb3.CycleVecEnv`.
    """
    obs = env.reset()
    loop = np.full(env.num_envs, np.inf)
    for _ in range(CYCLE_EPISODE):
        action, _ = model.predict(obs, deterministic=True)
        env.step_async(action)
        obs, _, _, infos = env.step_wait()
        loop = np.array([i["loop_error"] for i in infos])
    return loop
