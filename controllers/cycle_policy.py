"""A learnt cycle-to-cycle controller: a policy that sets the schedule's knobs once per cycle.

The per-step policies of :mod:`softventricle.controllers.rl` decide the heating every 0.5 s
from the pressure and volume; this one decides, at each cycle's start, the TCPA schedule's
two knobs u = (level, t_on) — the same knobs the feedback controller and the optimised
schedules set — from what the last cycle measured. It is residual on the nominal optimum
u₀ (the ``optimised`` controller's knobs, found offline on the nominal plant):

    u_j = clip(u₀ + KNOB_SCALE · a_j),   a_j = π(o_j) ∈ [−1, 1]²

and its observation o_j (:data:`OBS_NAMES`) is the last cycle's normalised SV, P_max and
peak-time errors (those :class:`~softventricle.controllers.feedback.CycleFeedback`
measures), the offset it applied, u₀ and the target's SV, P_max and peak time, and the
cycle's index. What it learns is what iterative learning control is designed to do —
correct the schedule for a plant that is not the nominal one — from the responses of 1,040
training targets on plants with R2 drawn within ±30 %, instead of from a fixed sensitivity.

:class:`CycleVecEnv` is the training environment (a stable-baselines3 ``VecEnv``; one step
is one cycle of N reduced-order ventricles in one batched call, stepped exactly as the
reduced environment steps them), :class:`CyclePolicyController` the same policy as a
per-step controller of either backend's environment (it measures the cycle from the
read-outs, as the feedback controller does).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from softventricle.controllers.feedback import TIME_SCALE_S, target_peak_time
from softventricle.controllers.open_loop import BatchSchedule, Schedule
from softventricle.controllers.optimise import KNOBS
from softventricle.envs.sb3 import BatchedVecEnv
from softventricle.envs.targets import TargetLoop
from softventricle.envs.task import TrackingTask
from softventricle.envs.ventricle_env import P_SAFE_MMHG, env_action, native_command, power_max, target_base
from softventricle.models.physics import BatchReducedPhysics
from softventricle.models.physics.parameters import VentricleParams, get_preset, with_overrides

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

CYCLE_EPISODE = 10
"""Cycles per training episode: the evaluation's ten (the tenth is scored)."""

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


class CycleVecEnv(BatchedVecEnv):
    """N reduced-order TCPA ventricles, one cycle per step, as a stable-baselines3 ``VecEnv``.

    Each episode: every sub-env draws a target from ``pool``, runs it on the plant the target
    was made on with R2 scaled by U(1 − randomize, 1 + randomize) (as the environment's
    ``target_plant=True, randomize={"R2": ...}``), starts from rest, and gets u₀ = the
    target's generating schedule plus :data:`U0_NOISE`. A step applies the knobs of
    :func:`knobs_of` for one whole cycle (the physics stepped at ``control_dt`` through the
    environment's float32 actions, as :func:`~softventricle.controllers.optimise.simulate_schedules`).
    The reward is the cycle's improvement on the nominal schedule, REWARD_SCALE·(e₀ − e): e is
    the cycle's loop error (the environment's own metric) and e₀ that of a twin ventricle, the
    same plant from the same rest state run at u₀ throughout, in the same batched call. The
    targets' loop errors differ far more from one another (0.006 to 0.035 at u₀) than a good
    correction changes them (a few thousandths); the twin takes that spread out of the
    returns, so what is left is the policy's own effect. Episodes last :data:`CYCLE_EPISODE`
    cycles, all sub-envs together; a ventricle over ``P_SAFE_MMHG`` ends its episode with
    the reward −10.

    Args:
        preset: the preset (TCPA).
        pool: the training targets (each with ``meta["params"]`` and ``meta["schedule"]``).
        num_envs: sub-environments.
        seed: the seed of the draws.
        randomize: the R2 half-width.
        control_dt: the control step (s).
    """

    def __init__(self, preset: str, pool: list[TargetLoop], num_envs: int, seed: int = 0,
                 randomize: float = 0.3, control_dt: float = 0.1, incremental: bool = False) -> None:
        import gymnasium as gym

        base = get_preset(preset)
        self.kind = base.kind
        knob_bounds(self.kind)
        missing = [t.name for t in pool if "schedule" not in t.meta]
        if missing:
            raise ValueError(f"pool: targets {', '.join(missing[:3])} carry no generating schedule (meta['schedule'])")
        self.base, self.pool, self.randomize, self.control_dt = base, list(pool), float(randomize), control_dt
        self.incremental = incremental
        obs_space = gym.spaces.Box(-np.inf, np.inf, (len(OBS_NAMES),), np.float32)
        act_space = gym.spaces.Box(-1.0, 1.0, (2,), np.float32)
        self.render_mode = None  # nothing to render (VecEnv asks before its own init)
        super().__init__(num_envs, obs_space, act_space)
        self.rng = np.random.default_rng(seed)
        self._actions = np.zeros((num_envs, 2), dtype=np.float32)

    # ------------------------------------------------------------------ episodes

    def _new_episode(self) -> np.ndarray:
        n = self.num_envs
        picks = self.rng.integers(0, len(self.pool), n)
        self.targets = [self.pool[j] for j in picks]
        scale = self.rng.uniform(1.0 - self.randomize, 1.0 + self.randomize, n)
        self.plants: list[VentricleParams] = []
        for t, s in zip(self.targets, scale, strict=True):
            p = target_base(self.base, t)
            self.plants.append(with_overrides(p, {"R2": p.get("R2") * s}))
        sched = np.array([[t.meta["schedule"]["level"], t.meta["schedule"]["t_on"]] for t in self.targets])
        lo, hi = knob_bounds(self.kind)
        self.u0 = np.clip(sched + self.rng.uniform(-1.0, 1.0, (n, 2)) * U0_NOISE, lo, hi)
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
        """One cycle of every sub-env at the knobs of ``actions`` and of its twin at u₀.

        Returns (metrics, measured, failed) over the 2N ventricles, the twins last.
        """
        u = np.concatenate([knobs_of(self.u0, actions, self.kind), self.u0])
        schedule = BatchSchedule(self.plants + self.plants, self.control_dt, level=u[:, 0], t_on=u[:, 1])
        n = 2 * self.num_envs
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

    # ------------------------------------------------------------------ VecEnv

    def reset(self) -> np.ndarray:
        """Start a new episode in every sub-env."""
        return self._new_episode()

    def step_async(self, actions: np.ndarray) -> None:
        """Store the actions of the coming cycle."""
        self._actions = np.asarray(actions, dtype=np.float32).reshape(self.num_envs, 2)

    def step_wait(self):
        """Run one cycle; reset all sub-envs at an episode's end (terminal observations in ``infos``)."""
        self.offset = next_offset(self.offset, self._actions, self.incremental)
        metrics, measured, failed_all = self.run_cycle(self.offset)
        n = self.num_envs
        loop_all = np.where(failed_all, np.inf, np.asarray(metrics["loop_error"], dtype=float))
        loop, loop0, failed, measured = loop_all[:n], loop_all[n:], failed_all[:n], measured[:n]
        gain = np.where(np.isfinite(loop0), loop0, 0.0) - loop
        reward = np.where(np.isfinite(loop), REWARD_SCALE * gain, -10.0).astype(np.float32)
        self.cycle += 1
        obs = observation(cycle_errors(measured, self.goal), np.zeros(n), self.offset, self.u0, self.goal,
                          np.full(n, self.cycle))
        obs[failed] = 0.0
        done = np.full(n, self.cycle >= CYCLE_EPISODE) | failed
        infos: list[dict[str, Any]] = [{"loop_error": float(loop[i]), "nominal_loop_error": float(loop0[i])}
                                       for i in range(n)]
        if done.all():
            for i in range(n):
                infos[i]["terminal_observation"] = obs[i]
                infos[i]["TimeLimit.truncated"] = not failed[i]
            obs = self._new_episode()
        elif done.any():  # a failed sub-env alone: its episode restarts with the others' next one
            done = np.zeros(n, dtype=bool)
        return obs, reward, done, infos

    def close(self) -> None:
        """Nothing to release."""


def final_loop_errors(model, env: CycleVecEnv) -> np.ndarray:
    """The last cycle's loop error of each sub-env under the deterministic policy, one episode."""
    obs = env.reset()
    loop = np.full(env.num_envs, np.inf)
    for _ in range(CYCLE_EPISODE):
        action, _ = model.predict(obs, deterministic=True)
        env.step_async(action)
        obs, _, _, infos = env.step_wait()
        loop = np.array([i["loop_error"] for i in infos])
    return loop


class CyclePolicyController:
    """A cycle-level policy as a per-step controller of the physics read-outs (either backend).

    Within a cycle a :class:`~softventricle.controllers.open_loop.Schedule` at the knobs the
    policy chose at the cycle's start; at each cycle's end it measures the cycle
    (:class:`CycleMeter`) and asks the policy for the next knobs.

    Args:
        model: the stable-baselines3 model (``predict``).
        params: the plant the schedule is clocked on.
        control_dt: the physics' control step (s).
        target: the target loop.
        u0: the nominal optimum ``{"level", "t_on"}``.
    """

    def __init__(self, model, params: VentricleParams, control_dt: float, target: TargetLoop,
                 u0: dict[str, float], incremental: bool = False) -> None:
        self.model, self.params, self.control_dt, self.incremental = model, params, control_dt, incremental
        self.offset = np.zeros((1, 2))
        self.u0 = np.array([u0["level"], u0["t_on"]], dtype=float)
        self.goal = target_goal(target)[None, :]
        self.steps_per_cycle = Schedule(params, control_dt, 0.5, 1.0).steps_per_cycle
        self.meter = CycleMeter(1, control_dt, self.steps_per_cycle)
        self.cycle = 0
        self.history: list[dict[str, float]] = []
        self._decide(np.zeros((1, 3)), first=True)

    def _decide(self, errors: np.ndarray, first: bool) -> None:
        obs = observation(errors, np.array([1.0 if first else 0.0]), self.offset, self.u0[None, :], self.goal,
                          np.array([self.cycle]))
        action, _ = self.model.predict(obs, deterministic=True)
        self.offset = next_offset(self.offset, np.asarray(action, dtype=np.float32).reshape(1, 2), self.incremental)
        u = knobs_of(self.u0, self.offset[0])
        self.history.append({"level": float(u[0]), "t_on": float(u[1])})
        self._schedule = Schedule(self.params, self.control_dt, level=float(u[0]), t_on=float(u[1]))
        self.meter.reset(1)

    def __call__(self, readouts: dict[str, float]) -> float:
        """The native action for the control step that starts now; decides at each cycle's start."""
        k = round(readouts["t"] / self.control_dt) % self.steps_per_cycle
        if k == 0 and readouts["t"] > 0.5 * self.control_dt:
            self.cycle += 1
            self._decide(cycle_errors(self.meter.measured(), self.goal), first=False)
        self.meter.add({key: np.array([readouts[key]]) for key in ("t", "P", "V")})
        return self._schedule(readouts)
