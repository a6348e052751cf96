"""Gymnasium environment: drive a soft robotic ventricle so that it traces a target P–V loop."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from softventricle.envs import targets as targets_mod
from softventricle.envs.arguments import check_env_arguments
from softventricle.envs.residual import DEFAULT_SCALE, ResidualAction, baseline_knobs, check_residual, residual_obs
from softventricle.envs.task import CYCLE_METRICS, OBS_BOUND, REWARD_TERMS, TASK_READOUTS, TrackingTask
from softventricle.models.physics import PhysicalRangeError, ReducedPhysics
from softventricle.models.physics.parameters import PARAMETERS, VentricleParams, get_preset, with_overrides

BACKENDS: tuple[str, ...] = ("reduced", "rigid")
"""Physics backends: the reduced-order AWK3 (default, as the native vector env's) or the MuJoCo
rigid-body model (the same pump with its mechanics)."""

DEFAULT_BACKEND = "reduced"
"""The backend of ``gymnasium.make(id)`` and ``gymnasium.make_vec(id)`` alike."""

DEFAULT_PHYSICS_DT = {"rigid": 1e-3, "reduced": 0.01}
"""Physics step of each backend (s)."""

P_SAFE_MMHG = 300.0
"""Chamber pressure (mmHg) above which an episode terminates (over-pressure)."""

RANDOMIZABLE: tuple[str, ...] = ("R1", "R2", "R3", "R4", "C1", "C2", "P_th", "F_ext", "x_ED", "I", "k_c", "k_s")
"""Parameters that domain randomisation may scale, each by a factor uniform in [1 − f, 1 + f]."""


def build_params(preset: str, params: dict[str, Any] | VentricleParams | None) -> VentricleParams:
    """The preset with the user's flat ``NAME: VALUE`` overrides (or the user's own parameters)."""
    if isinstance(params, VentricleParams):
        return params
    return with_overrides(get_preset(preset), dict(params or {}))


def check_randomize(randomize: dict[str, float] | None, kind: str) -> dict[str, float]:
    """Validated randomisation ranges ``{name: fraction}``.

    Raises:
        ValueError: for a name that cannot be randomised or a fraction outside [0, 0.9].
    """
    out = {}
    for name, f in (randomize or {}).items():
        spec = PARAMETERS.get(name)
        if name not in RANDOMIZABLE or spec is None or (spec.kinds and kind not in spec.kinds):
            valid = [n for n in RANDOMIZABLE if not PARAMETERS[n].kinds or kind in PARAMETERS[n].kinds]
            raise ValueError(f"randomize has {name!r}, which cannot be randomised for a {kind.upper()}; "
                             f"valid: {', '.join(valid)}")
        if isinstance(f, bool) or not isinstance(f, int | float | np.integer | np.floating):
            raise ValueError(f"randomize[{name!r}]={f!r} is not a number: must be a fraction in [0, 0.9]")
        f = float(f)
        if not (math.isfinite(f) and 0.0 <= f <= 0.9):
            raise ValueError(f"randomize[{name!r}]={f} is out of range: must be in [0, 0.9]")
        out[name] = f
    return out


def sample_params(base: VentricleParams, randomize: dict[str, float], rng: np.random.Generator) -> VentricleParams:
    """``base`` with each randomised parameter scaled by an independent U(1 − f, 1 + f) draw."""
    if not randomize:
        return base
    return with_overrides(base, {n: base.get(n) * rng.uniform(1.0 - f, 1.0 + f) for n, f in sorted(randomize.items())})


def resolve_target(target, preset: str, t_cycle: float) -> targets_mod.TargetLoop | None:
    """A target from a :class:`~softventricle.envs.targets.TargetLoop`, a library name or a CSV path."""
    if target is None or isinstance(target, targets_mod.TargetLoop):
        return target
    text = str(target)
    if text.endswith(".csv") or Path(text).is_file():
        return targets_mod.read_target_csv(text, t_cycle)
    return targets_mod.find_target(preset, text)


def draw_episode(env, options: dict[str, Any], rng: np.random.Generator):
    """(plant, target) of a new episode of ``env`` (a single or vector env), from ``rng``.

    The preset's plant is drawn first, then the target (unless fixed); with
    ``env.target_plant`` the target comes first and the plant is the one it was made on. The
    target is the loop on ``env.backend`` (:meth:`~softventricle.envs.targets.TargetLoop.for_backend`).
    """
    def target():
        t = resolve_target(options.get("target"), env.preset, env.t_cycle) or env.fixed_target
        t = env.pool[int(rng.integers(len(env.pool)))] if t is None else t
        return t.for_backend(env.backend)

    if not env.target_plant:
        params = sample_params(env.base, env.randomize, rng)
        return params, target()
    t = target()
    return sample_params(target_base(env.base, t), env.randomize, rng), t


def target_base(base: VentricleParams, target: targets_mod.TargetLoop) -> VentricleParams:
    """``base`` with the parameters ``target`` was generated with (its ``meta["params"]``), if any."""
    plant = target.meta.get("params") or {}
    return with_overrides(base, plant) if plant else base


def target_panel(target: targets_mod.TargetLoop, size: int, title: str):
    """A live P–V panel (:class:`~softventricle.envs.panel.PVPanel`, ``size`` pixels square) around ``target``."""
    from softventricle.envs.panel import PVPanel

    pad_v, pad_p = 0.3 * target.V_span + 1.0, 0.3 * target.P_span + 5.0
    return PVPanel(size, size, (target.V.min() - pad_v, target.V.max() + pad_v),
                   (target.P.min() - pad_p, target.P.max() + pad_p), (target.V, target.P),
                   f"{title} vs target {target.name}")


def native_command(kind: str, tcpa_action: str, I_max: float, action):
    """The physical command of actions in [−1, 1] (floats or arrays; the class docstring's table)."""
    if kind == "sea":
        return action
    duty = 0.5 * (action + 1.0)
    return duty if tcpa_action == "duty" else duty * I_max


def env_action(kind: str, tcpa_action: str, I_max: float, native) -> np.ndarray:
    """The inverse of :func:`native_command`: the float32 actions of physical commands, clipped to [−1, 1].

    ``native_command(env_action(u))`` is the command the environment applies for ``u``, which
    differs from ``u`` by float32 rounding.
    """
    native = np.asarray(native, dtype=float)
    if kind == "sea":
        a = native
    else:
        a = 2.0 * (native if tcpa_action == "duty" else native / I_max) - 1.0
    return np.clip(a, -1.0, 1.0).astype(np.float32)


def power_max(params: VentricleParams, tcpa_action: str, I_max: float) -> float:
    """The actuator's largest power (W), the scale of the energy term.

    The muscles' Joule heat at full supply, or the SEA motor's largest mechanical power
    F_stall·v_free/4 (its linear force–velocity law).
    """
    a = params.actuator
    if params.kind == "tcpa":
        current = a.I if tcpa_action == "duty" else I_max
        return current**2 * a.phi_M * a.R_heater
    return a.F_stall * a.v_free / 4.0


class VentricleEnv(gym.Env):
    """Make a soft robotic ventricle trace a target pressure–volume loop.

    ## Description

    A bellows chamber between a reservoir and an outlet, each behind a passive check valve,
    is compressed by its actuator: twisted-and-coiled polymer muscles heated by a current
    (TCPA) or a linear motor through a series spring (SEA). The agent commands the actuator
    every ``control_dt`` seconds; the chamber's pressure P and volume V trace a loop each
    ``t_cycle`` (30 s). The goal is the target loop (P*, V*) of the task, phase by phase,
    with little energy. The systolic and diastolic circuits switch with the actuator
    (systole while it is driven), so the agent chooses the cycle's timing itself. Physics:
    the reduced-order AWK3 (``backend="reduced"``, the default of ``gymnasium.make`` and
    ``gymnasium.make_vec`` alike) or the MuJoCo rigid-body model of the same pump, the AWK3
    circuit plus the plate's and actuator's mechanics (``backend="rigid"``), behind one
    interface (``softventricle.models.physics``). A library target is scored against its loop
    on the backend driven (the same schedule on the same plant traced there).

    ## Action space

    ``Box(-1, 1, (1,), float32)``; values outside it, NaN or inf raise ``ValueError``.

    | preset | physical command for a ∈ [−1, 1] | unit |
    |---|---|---|
    | TCPA, duty | heating PWM duty d = (a + 1)/2 at the preset's current I | 1 |
    | TCPA, current | heating current (a + 1)/2·I_max | A |
    | SEA | signed motor command u = a: advance at duty u (App. E's law), retract at −u·v_free, 0 holds | 1 |

    The mean Joule power of the muscles is d·I²·φ_M·R_heater.

    ## Observation space

    ``Box(-1e4, 1e4, (8 + 2·lookahead [+ 5],), float32)`` (clipped there):

    | index | observation | scaling | unit |
    |---|---|---|---|
    | 0 | chamber pressure P | P/50 | mmHg |
    | 1 | chamber volume V | (V − mean V*)/10 | mL |
    | 2 | plate position (compression) | /0.01 | m |
    | 3 | plate velocity | /0.01 | m/s |
    | 4 | actuator state: TCPA thermal state θ, SEA motor position | θ; x_act/0.015 | 1; m |
    | 5 | systolic circuit in use | 0 or 1 | 1 |
    | 6, 7 | cycle phase φ | sin 2πφ, cos 2πφ | 1 |
    | 8 + 2k | target pressure at φ + k·lookahead_dt/t_cycle | P*/50 | mmHg |
    | 9 + 2k | target volume there | (V* − mean V*)/10 | mL |
    | + 0, 1 (``feedback_obs``) | (P − P*)/ΔP*, (V − V*)/ΔV* now, spans of the target | 1 | 1 |
    | + 2, 3, 4 (``feedback_obs``) | last cycle's (SV − SV*)/SV*, (P_max − P_max*)/P_max*, loop error | 1 | 1 |
    | + 4 (``baseline``) | the baseline's command b_k now; its level, t_on/t_cycle, t_hold/t_cycle | 1 | native; 1 |
    | + 3 (``residual_law="integral"``) | the correction c; last cycle's SV and P_max errors | 1; ×100 | 1; % |

    ## Rewards

    The sum of the named, bounded terms of :mod:`softventricle.envs.task` (weights
    ``weights``, default :data:`~softventricle.envs.task.DEFAULT_WEIGHTS`): phase-aligned
    tracking of the target loop, actuator energy, and at each cycle's end the stroke-volume
    and peak-pressure errors; a failure penalty when the state leaves its physical range.
    Every term is in ``info["reward_<name>"]``; at each cycle's last step ``info["cycle"]``
    holds the cycle's metrics (:data:`~softventricle.envs.task.CYCLE_METRICS`: SV, P_max, EDV,
    ESV in mL and mmHg, the normalised loop error, the relative SV and P_max errors, and the
    actuator's energy in J).

    ## Starting state

    The chamber at rest at its end-diastolic volume, the actuator off, at the start of a
    cycle; with ``randomize`` the plant's parameters are drawn anew at each reset from
    ``reset(seed=...)``'s generator, and the target is drawn from ``target_set`` unless fixed.

    ## Episode end

    ``terminated`` only on physical failure: a non-finite state or V < 0, pressure above
    300 mmHg, or the rigid model's end-stop breached. The episode length comes from
    ``max_episode_steps`` (registered: 5 cycles).

    ## Arguments

    ``gymnasium.make("SoftVentricle/TCPA-v0", backend="reduced", target="tcpa-heldout-03",
    randomize={"R2": 0.3}, ...)``:

    * ``preset`` — ``"tcpa"`` or ``"sea"`` (set by the id).
    * ``backend`` — ``"reduced"`` (default) or ``"rigid"``; ``coupling`` for the rigid model
      (``"two-way"``: every mechanical effect, or ``"one-way"``: without the fluid's push-back).
    * ``params`` — flat ``{NAME: VALUE}`` overrides of the preset (``ventricle simulate
      --set`` names), or a whole :class:`~softventricle.models.physics.parameters.VentricleParams`.
    * ``target`` — a library name, a CSV path (header ``phase,P,V``) or a
      :class:`~softventricle.envs.targets.TargetLoop`; None draws from ``target_set``
      (``"train"`` or ``"held_out"``) at each reset. ``reset(options={"target": ...})``
      overrides it for one episode.
    * ``randomize`` — ``{NAME: f}``: scale each named parameter by U(1 − f, 1 + f) per
      episode (names in :data:`RANDOMIZABLE`).
    * ``target_plant`` — False (default): every episode's plant is the preset's (with
      ``params``). True: it is the plant the episode's target was generated on (a library
      target's ``meta["params"]``, its R2 and preload, on top of ``params``), so library
      targets are reachable; the target is drawn before the plant, and ``randomize`` then
      scales that plant's parameters. Targets without recorded parameters (CSV) keep the preset's.
    * ``control_dt`` (0.1 s), ``physics_dt`` (1 ms rigid, 10 ms reduced), ``tcpa_action``,
      ``I_max`` (A), ``weights``, ``lookahead`` (4), ``lookahead_dt`` (0.5 s), ``feedback_obs``
      (False; True appends the five error observations of the table).
    * ``baseline`` — None (default: the action is the command) or ``"schedule"``: the action
      corrects, at every control step, the command of the episode's baseline schedule (the
      target's generating schedule, or ``reset(options={"baseline": {knobs}})``) by up to
      ``residual_scale`` (0.1) of the command's range, with a dead zone where the baseline
      is neutral; a = 0 is the baseline schedule exactly (:mod:`softventricle.envs.residual`).
      ``residual_law`` — ``"direct"`` (default, that law) or ``"integral"``: the action moves an
      observed correction c (5 cycles of a full action move it by 1) that the active steps add.
    * ``render_mode="rgb_array"`` — the rigid model's 3-D view beside the live P–V panel
      (``camera``, ``width``, ``height``); the reduced backend renders the panel alone.

    ## Version history

    * v0: initial version. Revised in place (issue 15): the rigid backend's fluid is the AWK3
      circuit (it was a one-node fluid of its own), ``gymnasium.make`` defaults to the reduced
      backend as ``gymnasium.make_vec`` does, library targets are scored against the loop of
      the backend driven, and the environment pickles and deep-copies. Revised in place
      (issue 19): the optional residual action (``baseline``), off by default.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 30}

    def __init__(
        self,
        preset: str = "tcpa",
        backend: str = DEFAULT_BACKEND,
        coupling: str = "two-way",
        params: dict[str, Any] | VentricleParams | None = None,
        target=None,
        target_set: str = "train",
        randomize: dict[str, float] | None = None,
        control_dt: float = 0.1,
        physics_dt: float | None = None,
        tcpa_action: str = "duty",
        I_max: float = 0.6,
        weights: dict[str, float] | None = None,
        lookahead: int = 4,
        lookahead_dt: float = 0.5,
        render_mode: str | None = None,
        camera: str | None = None,
        width: int = 480,
        height: int = 480,
        targets_file: str | None = None,
        target_plant: bool = False,
        feedback_obs: bool = False,
        baseline: str | None = None,
        residual_scale: float = DEFAULT_SCALE,
        residual_law: str = "direct",
    ) -> None:
        if backend not in BACKENDS:
            raise ValueError(f"backend={backend!r} is not valid; valid: {', '.join(BACKENDS)}")
        check_env_arguments(coupling=coupling, params=params, target=target, randomize=randomize,
                            control_dt=control_dt, physics_dt=physics_dt, tcpa_action=tcpa_action, I_max=I_max,
                            weights=weights, lookahead=lookahead, lookahead_dt=lookahead_dt,
                            targets_file=targets_file, target_plant=target_plant, feedback_obs=feedback_obs,
                            render_mode=render_mode, camera=camera, width=width, height=height)
        check_residual(baseline, residual_scale, residual_law)
        if target_set not in targets_mod.TARGET_SETS:
            raise ValueError(f"target_set={target_set!r} is not valid; valid: {', '.join(targets_mod.TARGET_SETS)}")
        self.base = build_params(preset, params)
        self.preset, self.kind = self.base.preset, self.base.kind
        self.backend, self.coupling = backend, coupling
        self.randomize = check_randomize(randomize, self.kind)
        self.control_dt = float(control_dt)
        self.physics_dt = DEFAULT_PHYSICS_DT[backend] if physics_dt is None else float(physics_dt)
        self.tcpa_action, self.I_max = tcpa_action, float(I_max)
        self.t_cycle = self.base.protocol.t_cycle
        self.fixed_target = resolve_target(target, self.preset, self.t_cycle)
        self.targets_file = targets_file
        self.target_plant = bool(target_plant)
        self.pool = targets_mod.library_targets(self.preset, target_set, targets_file)
        self.render_mode, self.camera, self.width, self.height = render_mode, camera, width, height
        self.physics = self._make_physics(self.base)  # validates the steps and the parameters
        self.task = TrackingTask(1, self.kind, self.t_cycle, self.control_dt,
                                 power_max(self.base, tcpa_action, self.I_max), weights, lookahead, lookahead_dt,
                                 feedback_obs)
        if self.task.steps_per_cycle * self.control_dt != self.t_cycle and abs(
                self.task.steps_per_cycle * self.control_dt - self.t_cycle) > 1e-9 * self.t_cycle:
            raise ValueError(f"control_dt={control_dt} does not divide t_cycle={self.t_cycle} s into whole steps")
        self.baseline, self.residual_scale, self.residual_law = baseline, float(residual_scale), residual_law
        self.residual = None if baseline is None else ResidualAction(
            1, self.kind, self.control_dt, self.residual_scale, tcpa_action, self.I_max, native_command, env_action,
            residual_law)
        self.observation_names = self.task.names + residual_obs(baseline, residual_law)
        """The names of the observation's entries, in order."""
        self.action_space = spaces.Box(-1.0, 1.0, (1,), np.float32)
        self.observation_space = spaces.Box(-OBS_BOUND, OBS_BOUND, (len(self.observation_names),), np.float32)
        self._params = self.base
        self._steps = 0
        self._view = None
        self._panel = None

    # ------------------------------------------------------------------ physics

    def _make_physics(self, params: VentricleParams):
        if self.backend == "reduced":
            return ReducedPhysics(params, self.control_dt, self.physics_dt, self.tcpa_action, self.I_max)
        from softventricle.models.physics.rigid import RigidVentricle

        return RigidVentricle(params, mode=self.coupling, control_dt=self.control_dt, physics_dt=self.physics_dt,
                              tcpa_action=self.tcpa_action, I_max=self.I_max)

    def native_action(self, action) -> float:
        """The physical command for an action in [−1, 1] (see the class docstring's table).

        Raises:
            ValueError: for a non-finite action or one outside [−1, 1].
        """
        a = np.asarray(action, dtype=float).reshape(-1)
        if a.size != 1:
            raise ValueError(f"action={action!r} has {a.size} values: must be one")
        x = float(a[0])
        if not math.isfinite(x):
            raise ValueError(f"action={x} is not finite: must be in [-1, 1]")
        if not -1.0 <= x <= 1.0:
            raise ValueError(f"action={x} is out of range: must be in [-1, 1]")
        if self.residual is not None:
            return float(self.residual.native(np.array([x]))[0])
        return float(native_command(self.kind, self.tcpa_action, self.I_max, x))

    # ------------------------------------------------------------------ gym API

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        """Start an episode at rest; see the class docstring (options: ``target``, ``baseline``)."""
        super().reset(seed=seed)
        params, target = draw_episode(self, options or {}, self.np_random)
        if self.residual is not None:
            self.residual.set(np.ones(1, dtype=bool), [params],
                              [baseline_knobs(target, (options or {}).get("baseline"), self.kind)])
        if params is not self._params or self.physics is None:
            self.physics = self._make_physics(params)
        self._params = params
        self.physics.reset()
        self.target = target
        self.task.set_target(0, target)
        self.task.restart(np.ones(1, dtype=bool))
        self._steps = 0
        r = self.physics.readouts()
        self._last_obs = self._observe(r, np.zeros(1, dtype=int))
        if self._panel is not None:
            self._panel.reset()
            self._panel.add(r["V"], r["P"])
        info = {"target": target.name, "params": {n: params.get(n) for n in self.randomize}}
        return self._last_obs.copy(), info

    @property
    def plant(self) -> VentricleParams:
        """The current episode's plant (after ``target_plant`` and ``randomize``)."""
        return self._params

    @staticmethod
    def _arrays(r: dict[str, float]) -> dict[str, np.ndarray]:
        """The task's read-outs as arrays over a batch of one."""
        return {k: np.array([r[k]], dtype=float) for k in TASK_READOUTS}

    def step(self, action):
        """One control step; see the class docstring."""
        native = self.native_action(action)
        failed = False
        try:
            self.physics.step(native)
        except PhysicalRangeError as exc:  # a physical failure ends the episode; a bad action is raised
            failed = True
            reason = str(exc)
        r = self.physics.readouts()
        if not failed:
            reason = self._breach(r)
            failed = reason is not None
        self._steps += 1
        steps = np.array([self._steps])
        arrays = self._arrays(r)
        reward, terms, done, metrics = self.task.reward(arrays, steps, np.array([failed]))
        obs = self._last_obs if failed else self._observe(r, steps, arrays)
        self._last_obs = obs
        info: dict[str, Any] = {f"reward_{k}": float(terms[k][0]) for k in REWARD_TERMS}
        info["phase"] = (self._steps % self.task.steps_per_cycle) / self.task.steps_per_cycle
        if done[0]:
            info["cycle"] = {k: float(metrics[k][0]) for k in CYCLE_METRICS}
        if failed:
            info["failure"] = reason
        if self._panel is not None:
            self._panel.add(r["V"], r["P"])
        return obs.copy(), float(reward[0]), bool(failed), False, info

    def _observe(self, r: dict[str, float], steps: np.ndarray, arrays: dict[str, np.ndarray] | None = None
                 ) -> np.ndarray:
        """The observation after ``steps`` steps (with a baseline, its command for the coming step).

        ``arrays`` is :meth:`_arrays` of ``r`` where the caller has it already.
        """
        obs = self.task.observe(self._arrays(r) if arrays is None else arrays, steps)[0]
        if self.residual is None:
            return obs
        self.residual.baseline({k: np.array([v]) for k, v in r.items()})
        return np.concatenate([obs, self.residual.observe(self.task.last)[0].astype(np.float32)])

    def _breach(self, r: dict[str, float]) -> str | None:
        """Why the state is physically unacceptable, or None."""
        if not all(math.isfinite(v) for v in r.values()):
            return "non-finite state"
        if r["P"] > P_SAFE_MMHG:
            return f"over-pressure: P={r['P']:.4g} mmHg > {P_SAFE_MMHG:g} mmHg"
        if self.backend == "rigid":
            c = self.physics.c
            if self.kind == "sea" and r["motor_position"] > float(c.x_stop) + 1e-3:
                return f"end stop breached: x_act={r['motor_position']:.4g} m > {float(c.x_stop):.4g} m"
            if r["plate_position"] > float(self.physics.model.jnt_range[self.physics.plate_qadr, 1]) + 1e-3:
                return "bellows collapse limit breached"
        return None

    # ------------------------------------------------------------------ state

    def get_state(self) -> dict[str, Any]:
        """Everything that affects the future (physics, task, clock, target, RNG)."""
        t = self.task
        return {"physics": self.physics.get_state(), "steps": self._steps, "target": self.target,
                "acc": {k: v.copy() for k, v in vars(t.acc).items()}, "last": t.last.copy(), "params": self._params,
                "rng": self.np_random.bit_generator.state, "obs": self._last_obs.copy(),
                "residual": None if self.residual is None else self.residual.get_state()}

    def set_state(self, state: dict[str, Any]) -> None:
        """Restore a snapshot from :meth:`get_state`."""
        if state["params"] is not self._params:
            self.physics = self._make_physics(state["params"])
            self._params = state["params"]
        self.physics.set_state(state["physics"])
        self._steps = state["steps"]
        self.target = state["target"]
        self.task.set_target(0, self.target)
        for k, v in state["acc"].items():
            getattr(self.task.acc, k)[:] = v
        self.task.last[:] = state["last"]
        self.np_random.bit_generator.state = state["rng"]
        self._last_obs = state["obs"].copy()
        if self.residual is not None:
            self.residual.set_state(state["residual"])

    # ------------------------------------------------------------------ pickling

    def __getstate__(self) -> dict[str, Any]:
        """Everything but the renderer (an OpenGL context; made again on the next ``render()``)."""
        state = self.__dict__.copy()
        state["_view"] = None
        return state

    # ------------------------------------------------------------------ render

    def render(self):
        """The current frame (``render_mode="rgb_array"``), else None."""
        if self.render_mode != "rgb_array":
            return None
        if self._panel is None:
            self._panel = target_panel(self.target, self.height, f"{self.preset.upper()} ({self.backend})")
            r = self.physics.readouts()
            self._panel.add(r["V"], r["P"])
        if self.backend == "reduced":
            return self._panel.frame()
        if self._view is None or self._view.sim is not self.physics:
            from softventricle.envs.view import VentricleRenderer

            if self._view is not None:
                self._view.close()
            self._view = VentricleRenderer(self.physics, self.width, self.height, panel=self._panel, camera=self.camera)
        return self._view.render()

    def close(self) -> None:
        """Release the renderer."""
        if self._view is not None:
            self._view.close()
            self._view = None
