"""The evaluation protocol: every controller on the same seeded plants, the last of K cycles.

For each target i (in order) one plant is drawn by the environment itself:
``VentricleEnv(preset, backend, target_plant=True, randomize={"R2": 0.3}).reset(seed=seed + i,
options={"target": target_i})`` — the target's own plant (the R2 and preload it was made
with) with R2 scaled by U(0.7, 1.3). Every controller meets the same plant (the draw uses
only the seed; a test checks it), on either backend. Each controller runs
:data:`~softventricle.controllers.optimise.EVAL_CYCLES` cycles from rest at 0.1 s control
steps and is scored on the last: the environment's normalised loop error, relative SV and
P_max errors and actuator energy (``info["cycle"]``). docs/controllers.md §2 says why.

Controllers (:data:`CONTROLLERS`):

* ``random`` — uniform actions in [−1, 1] every step (seeded with the plant's seed);
* ``off`` — the actuator's neutral command throughout (TCPA heater off, SEA hold);
* ``open_loop`` — the paper's protocol (:class:`~softventricle.controllers.open_loop.PaperProtocol`);
* ``feedback`` — :class:`~softventricle.controllers.feedback.CycleFeedback` from the paper's
  protocol, with the nominal model's sensitivity;
* ``optimised`` — the Schedule optimised on the nominal plant (the target's plant, R2 as made);
* ``oracle`` — the Schedule optimised on the evaluation plant itself (it knows the drawn R2);
* ``ppo``, ``sac``, ``td3`` — a trained policy (:mod:`softventricle.controllers.rl`).

Offline are optimised on the reduced-order model (:mod:`softventricle.controllers.optimise`)
whichever backend they then drive.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import partial
from typing import Any

import numpy as np

from softventricle.controllers.feedback import CycleFeedback, fit_jacobians
from softventricle.controllers.optimise import EVAL_CYCLES, optimise_schedules, simulate_schedules
from softventricle.envs.schedules import PaperProtocol, Schedule
from softventricle.envs.targets import TargetLoop
from softventricle.envs.task import loop_error
from softventricle.envs.ventricle_env import VentricleEnv, env_action, target_base

POLICY_CONTROLLERS: tuple[str, ...] = ("ppo", "sac", "td3")
"""The controllers that run a trained policy (one per algorithm of :mod:`softventricle.controllers.rl`)."""

CONTROLLERS: tuple[str, ...] = ("random", "off", "open_loop", "feedback", "optimised", "oracle", *POLICY_CONTROLLERS)
"""Controller names of ``ventricle evaluate``."""

EVAL_SEED = 1000
"""Seed of the first evaluation plant (target i gets EVAL_SEED + i)."""

MAX_SEED = 2**32
"""Plant seeds are below this (numpy's generators and gymnasium's ``reset`` take 32-bit seeds)."""

EVAL_RANDOMIZE: dict[str, float] = {"R2": 0.3}
"""The evaluation plants' randomisation: R2 within ±30 %."""

ROW_KEYS: tuple[str, ...] = ("loop_error", "SV_error", "P_max_error", "energy_J")
"""The metrics of a result row (``--json``'s contract, with ``controller`` and ``target``)."""


@dataclass
class EvalSetup:
    """What an evaluation runs on (the same for every controller).

    Attributes:
        preset: ``"tcpa"`` or ``"sea"``.
        targets: the target loops, in order.
        seed: plant i is drawn with seed + i.
        cycles: cycles from rest; the last is scored.
        randomize: the plants' randomisation.
        target_plant: each target on the plant it was made on (library targets), else the preset's.
        control_dt: the control step of every controller (s); a policy decides every whole
            multiple of it.
    """

    preset: str
    targets: list[TargetLoop]
    seed: int = EVAL_SEED
    cycles: int = EVAL_CYCLES
    randomize: dict[str, float] = field(default_factory=lambda: dict(EVAL_RANDOMIZE))
    target_plant: bool = True
    control_dt: float = 0.1
    _cache: dict = field(default_factory=dict, repr=False, compare=False)

    def __post_init__(self) -> None:
        top = MAX_SEED - len(self.targets)
        if isinstance(self.seed, bool) or not isinstance(self.seed, int | np.integer) or not 0 <= self.seed < top:
            raise ValueError(f"seed={self.seed!r} is out of range: must be a whole number in [0, {top}) (plant i "
                             "is seeded seed + i, below 2^32)")
        if isinstance(self.cycles, bool) or not isinstance(self.cycles, int | np.integer) or self.cycles < 1:
            raise ValueError(f"cycles={self.cycles!r} is out of range: must be a whole number ≥ 1")

    def env(self, backend: str, **obs_kwargs) -> VentricleEnv:
        """An evaluation environment (``obs_kwargs``: a policy's observation arguments)."""
        return VentricleEnv(preset=self.preset, backend=backend, randomize=self.randomize,
                            target_plant=self.target_plant, control_dt=self.control_dt, **obs_kwargs)

    def plants(self) -> list:
        """The evaluation plants, one per target (as every environment draws them)."""
        if "plants" not in self._cache:
            env = self.env("reduced")
            out = []
            for i, t in enumerate(self.targets):
                env.reset(seed=self.seed + i, options={"target": t})
                out.append(env.plant)
            self._cache["plants"] = out
        return self._cache["plants"]

    def nominal(self) -> list:
        """The nominal plant of each target (the plants before randomisation)."""
        if "nominal" not in self._cache:
            env = self.env("reduced")
            self._cache["nominal"] = [target_base(env.base, t) if self.target_plant else env.base
                                      for t in self.targets]
        return self._cache["nominal"]


@dataclass
class Episode:
    """One scored cycle: the metrics and the last cycle's (P, V) after each control step."""

    metrics: dict[str, float]
    P: np.ndarray
    V: np.ndarray


def run_episode(env: VentricleEnv, setup: EvalSetup, i: int, make) -> Episode:
    """Run a controller on plant i for ``setup.cycles`` cycles and score the last.

    ``make(env)``, called after the reset, returns the per-step ``act(obs, readouts) → action``.
    """
    obs, _ = env.reset(seed=setup.seed + i, options={"target": setup.targets[i]})
    act = make(env)
    spc = env.task.steps_per_cycle
    P, V = np.empty(spc), np.empty(spc)
    metrics: dict[str, float] = {}
    for s in range(setup.cycles * spc):
        obs, _, terminated, _, info = env.step(act(obs, env.physics.readouts()))
        r = env.physics.readouts()
        P[s % spc], V[s % spc] = r["P"], r["V"]
        if "cycle" in info:
            metrics = info["cycle"]
        if terminated:
            metrics = {"loop_error": float("inf"), "SV_error": float("inf"), "P_max_error": float("inf"),
                       "energy_J": float("nan"), "failure": info.get("failure", "")}
            break
    return Episode(metrics, np.roll(P, 1), np.roll(V, 1))


class Offline:
    """What the controllers find offline on the model, once per setup, shared by both backends.

    The optimised and oracle schedules, and the feedback controller's sensitivities.
    """

    def __init__(self, setup: EvalSetup) -> None:
        self.setup = setup
        self._nominal: list[dict[str, float]] | None = None
        self._oracle: list[dict[str, float]] | None = None
        self._jacobians: list[np.ndarray] | None = None

    def feedback(self, i: int, tcpa_action: str = "duty", target: TargetLoop | None = None) -> CycleFeedback:
        """A fresh feedback controller for target i (its nominal-model J found with all others).

        ``target`` is the loop it drives to: the target as the backend driven traces it
        (``env.target``); by default the setup's (reduced-model) loop.
        """
        s = self.setup
        if self._jacobians is None:
            fresh = [CycleFeedback(p, s.control_dt, t, tcpa_action=tcpa_action, jacobian=np.zeros((3, 2)))
                     for p, t in zip(s.nominal(), s.targets, strict=True)]
            self._jacobians = fit_jacobians(fresh)
        return CycleFeedback(s.nominal()[i], s.control_dt, target or s.targets[i], tcpa_action=tcpa_action,
                             jacobian=self._jacobians[i])

    def _optimise(self) -> None:
        """Both searches in one batch; the oracle keeps the nominal optimum where that is better."""
        s = self.setup
        m = len(s.targets)
        x, _ = optimise_schedules(s.nominal() + s.plants(), s.targets + s.targets, cycles=s.cycles,
                                  control_dt=s.control_dt)
        nominal, oracle = x[:m], x[m:]
        both = nominal + oracle
        knobs = {k: np.array([d[k] for d in both]) for k in _schedule_knobs(s.plants()[0].kind, both[0])}
        e = simulate_schedules(s.plants() + s.plants(), s.targets + s.targets, knobs, s.cycles,
                               control_dt=s.control_dt)["loop_error"]
        self._nominal = nominal
        self._oracle = [nominal[i] if e[i] < e[m + i] else oracle[i] for i in range(m)]

    @property
    def nominal(self) -> list[dict[str, float]]:
        """The optimised knobs of each target on its nominal plant."""
        if self._nominal is None:
            self._optimise()
        return self._nominal

    @property
    def oracle(self) -> list[dict[str, float]]:
        """The optimised knobs of each target on its evaluation plant (never worse there than the nominal's)."""
        if self._oracle is None:
            self._optimise()
        return self._oracle


def _schedule_knobs(kind: str, x: dict[str, float]) -> dict[str, float]:
    out = {"level": x["level"], "t_on": x["t_on"]}
    if kind == "sea":
        out["t_hold"] = x["t_hold"]
    return out


def evaluate(setup: EvalSetup, controllers: list[str], backend: str, policies: dict[str, Any] | None = None,
             offline: Offline | None = None, progress=None) -> tuple[list[dict[str, Any]], dict[str, Episode]]:
    """Run each controller on each target of ``setup`` on ``backend``.

    Args:
        setup: the targets and plants.
        controllers: names from :data:`CONTROLLERS`.
        backend: ``"reduced"`` or ``"rigid"``.
        policies: ``{"ppo": Policy, "sac": Policy}`` for the RL controllers.
        offline: what is found offline on the model, shared (found on first use).
        progress: called once per finished episode (e.g. a tqdm bar's update).

    Returns:
        (rows ``{"controller", "target", loop_error, SV_error, P_max_error, energy_J}``,
        ``{"controller/target": Episode}``).

    Raises:
        ValueError: for an unknown controller or a missing or mismatched policy.
    """
    unknown = [c for c in controllers if c not in CONTROLLERS]
    if unknown:
        raise ValueError(f"controller={','.join(unknown)} is not valid; valid: {', '.join(CONTROLLERS)}")
    offline = offline or Offline(setup)
    policies = policies or {}
    rows, episodes = [], {}
    for name in controllers:
        policy = policies.get(name)
        if name in POLICY_CONTROLLERS and policy is None:
            raise ValueError(f"controller {name!r} needs a policy (--policy FILE)")
        env = setup.env(backend, **(policy.env_kwargs if policy is not None else {}))
        driver = policy.controller(env) if policy is not None else None
        for i, target in enumerate(setup.targets):
            ep = run_episode(env, setup, i, partial(_controller, name, setup, offline, i, driver))
            rows.append({"controller": name, "target": target.name, **{k: ep.metrics[k] for k in ROW_KEYS}})
            episodes[f"{name}/{target.name}"] = ep
            if progress is not None:
                progress()
    return rows, episodes


def _controller(name: str, setup: EvalSetup, offline: Offline, i: int, driver, env: VentricleEnv):
    """The per-step ``act(obs, readouts)`` of controller ``name`` for target i, on ``env``'s plant.

    Offline are clocked on the plant's own timing (and, SEA, its Eq. E7 release); what a
    controller may know of the plant beyond that is its design: the nominal model for
    ``feedback``, the drawn plant for ``oracle`` (through the schedules found for it). The
    closed-loop controllers (``feedback``, a cycle-level policy) aim at ``env.target``, the
    target as the backend driven traces it; the schedules are the knobs that make the target
    on its plant, whichever backend runs them.
    """
    dt, kind = setup.control_dt, env.kind
    if name == "random":  # uniform actions, seeded by the plant's seed
        rng = np.random.default_rng(setup.seed + i)
        return lambda obs, r: rng.uniform(-1.0, 1.0, 1).astype(np.float32)
    if name == "off":  # the actuator's neutral command throughout: TCPA heater off, SEA hold
        neutral = np.array([-1.0 if kind == "tcpa" else 0.0], np.float32)
        return lambda obs, r: neutral
    if name in POLICY_CONTROLLERS:
        if not hasattr(driver, "bind"):  # a per-step policy acts on the observation
            driver.reset()
            return lambda obs, r: driver(obs)
        # a cycle-level policy corrects the nominal optimum (the ``optimised`` knobs) each cycle
        law = driver.bind(env.plant, dt, env.target, _schedule_knobs(kind, offline.nominal[i]))
    elif name == "open_loop":
        law = PaperProtocol(env.plant, dt, env.tcpa_action)
    elif name == "feedback":  # aims at the target as the backend driven traces it
        law = offline.feedback(i, env.tcpa_action, env.target)
    else:
        knobs = (offline.nominal if name == "optimised" else offline.oracle)[i]
        law = Schedule(env.plant, dt, tcpa_action=env.tcpa_action, **_schedule_knobs(kind, knobs))
    return lambda obs, r: env_action(kind, env.tcpa_action, env.I_max, [law(r)])


def reduced_loop_errors(setup: EvalSetup, rows: list[dict[str, Any]], episodes: dict[str, Episode]
                        ) -> list[dict[str, Any]]:
    """The rows' loop errors against each target's *reduced-model* loop: the sim-to-sim gap.

    On the rigid backend every episode is scored against its target's rigid loop (the same
    schedule on the same plant traced there); scoring the same cycles against the reduced
    model's loops instead measures what a controller would see if it took the reduced model's
    prediction for the real pump.
    """
    by_name = {t.name: t.for_backend("reduced") for t in setup.targets}
    out = []
    for r in rows:
        ep = episodes[f"{r['controller']}/{r['target']}"]
        finite = np.isfinite(r["loop_error"])
        out.append({"controller": r["controller"], "target": r["target"],
                    "loop_error": loop_error(ep.P, ep.V, by_name[r["target"]]) if finite else float("inf")})
    return out


def mean_loop_error(rows: list[dict[str, Any]]) -> dict[str, float]:
    """The mean loop error of each controller over its rows (in the rows' order of controllers)."""
    out: dict[str, list[float]] = {}
    for r in rows:
        out.setdefault(r["controller"], []).append(r["loop_error"])
    return {k: float(np.mean(v)) for k, v in out.items()}
