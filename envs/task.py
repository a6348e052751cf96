"""The tracking task: observation, reward and per-cycle metrics, for N ventricles at once.

The task turns a physics' read-outs into what an agent sees and is paid; it knows nothing of
the backend. Every quantity is an array over the N ventricles of a batch (N = 1 for a single
environment), computed by the same numpy operations either way, so a vectorised
environment's sub-env k and a single environment agree bit for bit.

Reward (per control step), a weighted sum of named, bounded terms, each reported in
``info`` (see :data:`REWARD_TERMS`):

* ``track``  −w·min(1, e²), e² = ((P − P*)/ΔP*)² + ((V − V*)/ΔV*)², the phase-aligned
  distance to the target loop (P*, V*) at this step's phase, normalised by the target's
  pressure and volume spans;
* ``energy`` −w·p/p_max, the actuator's power (Joule heat of the muscles, or the SEA motor's
  mechanical power) over its largest value;
* ``sv`` and ``p_max``, at each cycle's last step, −w·min(1, |x − x*|/x*) for the cycle's
  stroke volume and peak pressure;
* ``failure`` −w on the step where the state leaves its physical range (the episode then
  terminates).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from softventricle.envs.targets import TargetLoop

REWARD_TERMS: tuple[str, ...] = ("track", "energy", "sv", "p_max", "failure")
"""Names of the reward terms (``info["reward_<name>"]``)."""

DEFAULT_WEIGHTS: dict[str, float] = {"track": 1.0, "energy": 0.05, "sv": 10.0, "p_max": 10.0, "failure": 100.0}
"""Weights of the reward terms (their sum is the reward)."""

OBS_SCALES: dict[str, float] = {"P": 50.0, "V": 10.0, "plate_position": 0.01, "plate_velocity": 0.01,
                                "motor_position": 0.015}
"""Divisors that bring the observations to order one (mmHg, mL, m, m/s, m)."""

OBS_BOUND = 1.0e4
"""Observations are clipped to ±OBS_BOUND (far beyond any physical state once scaled)."""

TASK_READOUTS: tuple[str, ...] = ("P", "V", "plate_position", "plate_velocity", "thermal_state", "motor_position",
                                  "systole", "power")
"""The physics read-outs the task reads (``observe`` and ``reward``)."""

CYCLE_METRICS: tuple[str, ...] = ("SV", "P_max", "EDV", "ESV", "loop_error", "SV_error", "P_max_error", "energy_J")
"""Per-cycle metrics in ``info["cycle"]`` at each cycle's last step (mL, mmHg, mL, mL, 1, 1, 1, J)."""


FEEDBACK_OBS: tuple[str, ...] = ("P_error", "V_error", "SV_error_last", "P_max_error_last", "loop_error_last")
"""Observations appended with ``feedback_obs``: the phase-aligned errors (P − P*)/ΔP* and
(V − V*)/ΔV* now, and the last completed cycle's signed relative SV and P_max errors and its
loop error (0 before the first cycle ends)."""


def squared_error(P, V, P_t, V_t, P_span, V_span):
    """e² = ((P − P*)/ΔP*)² + ((V − V*)/ΔV*)², the phase-aligned distance to a target loop (1).

    P, P* in mmHg, V, V* in mL, the spans ΔP*, ΔV* of the target (:attr:`TargetLoop.P_span`,
    :attr:`~TargetLoop.V_span`); the ``track`` reward is −min(1, e²) and a cycle's loop error the
    root of e²'s mean over its control steps.
    """
    return ((P - P_t) / P_span) ** 2 + ((V - V_t) / V_span) ** 2


def loop_error(P: np.ndarray, V: np.ndarray, target: TargetLoop) -> float:
    """The loop error of one cycle's samples against ``target`` (1), as the task scores a cycle.

    ``P[k]``, ``V[k]`` (mmHg, mL) are the state after k control steps of the cycle (k = 0 its
    start), compared with the target at phase k/len(P).
    """
    P, V = np.asarray(P, dtype=float), np.asarray(V, dtype=float)
    P_t, V_t = target.at(np.arange(P.size) / P.size)
    return float(np.sqrt(np.mean(squared_error(P, V, P_t, V_t, target.P_span, target.V_span))))


def observation_names(lookahead: int, feedback_obs: bool = False) -> tuple[str, ...]:
    """Names of the observation vector's entries, in order."""
    ahead = tuple(f"{q}_target_{k}" for k in range(lookahead) for q in ("P", "V"))
    base = ("P", "V", "plate_position", "plate_velocity", "actuator", "systole", "phase_sin", "phase_cos") + ahead
    return base + FEEDBACK_OBS if feedback_obs else base


@dataclass
class CycleAccumulator:
    """Running sums over the current cycle, one entry per ventricle."""

    sq_error: np.ndarray
    steps: np.ndarray
    V_max: np.ndarray
    V_min: np.ndarray
    P_max: np.ndarray
    energy_J: np.ndarray

    @classmethod
    def empty(cls, n: int) -> CycleAccumulator:
        """Nothing accumulated yet."""
        return cls(np.zeros(n), np.zeros(n), np.full(n, -np.inf), np.full(n, np.inf), np.full(n, -np.inf), np.zeros(n))

    def clear(self, mask: np.ndarray) -> None:
        """Start a new cycle for the ventricles in ``mask``."""
        fresh = CycleAccumulator.empty(mask.size)
        for k in vars(self):
            getattr(self, k)[mask] = getattr(fresh, k)[mask]


class TrackingTask:
    """Observation and reward of the target-tracking task for N ventricles.

    Args:
        n: the number of ventricles.
        kind: ``"tcpa"`` or ``"sea"`` (which actuator state is observed).
        t_cycle: the cycle period the target's phase refers to (s).
        control_dt: the control step (s); t_cycle must be a whole number of them.
        power_max: the actuator's largest power (W), the energy term's scale (per ventricle).
        weights: reward weights (missing names take :data:`DEFAULT_WEIGHTS`).
        lookahead: target samples ahead in the observation (the current phase included).
        lookahead_dt: their spacing (s), rounded to whole control steps.
        feedback_obs: append :data:`FEEDBACK_OBS` to the observation.

    Raises:
        ValueError: for unknown weight names, negative weights or a bad lookahead.

    The targets are tabulated at the control steps of one cycle when they are set, so that
    the per-step work is array indexing.
    """

    def __init__(self, n: int, kind: str, t_cycle: float, control_dt: float, power_max, weights=None,
                 lookahead: int = 4, lookahead_dt: float = 0.5, feedback_obs: bool = False) -> None:
        unknown = set(weights or {}) - set(REWARD_TERMS)
        if unknown:
            raise ValueError(f"weights has unknown terms {sorted(unknown)}; valid: {', '.join(REWARD_TERMS)}")
        self.weights = {**DEFAULT_WEIGHTS, **(weights or {})}
        for k, w in self.weights.items():
            if not (np.isfinite(w) and w >= 0):
                raise ValueError(f"weights[{k!r}]={w} is out of range: must be a finite number ≥ 0")
        if not (isinstance(lookahead, int) and 1 <= lookahead <= 32):
            raise ValueError(f"lookahead={lookahead!r} is out of range: must be a whole number in [1, 32]")
        self.n, self.kind, self.t_cycle, self.control_dt = n, kind, float(t_cycle), float(control_dt)
        self.steps_per_cycle = round(t_cycle / control_dt)
        self.lookahead, self.lookahead_dt = lookahead, float(lookahead_dt)
        self._ahead = max(1, round(lookahead_dt / control_dt)) * np.arange(lookahead)
        self._rows = np.arange(n)
        self.power_max = np.broadcast_to(np.asarray(power_max, dtype=float), (n,)).copy()
        self.feedback_obs = bool(feedback_obs)
        self.names = observation_names(lookahead, self.feedback_obs)
        self.acc = CycleAccumulator.empty(n)
        self.last = np.zeros((n, 3))  # the last cycle's signed SV and P_max errors and loop error
        self.targets: list[TargetLoop | None] = [None] * n
        self._tgt = np.zeros((n, 4))  # P span, V span, SV, P_max
        self._V_mean = np.zeros(n)
        self._table = np.zeros((2, n, self.steps_per_cycle))  # P*, V* at each control step of a cycle
        angle = 2.0 * np.pi * np.arange(self.steps_per_cycle) / self.steps_per_cycle  # one table: the same
        self._sin, self._cos = np.sin(angle), np.cos(angle)  # floats for every batch size
        # the observation's columns that depend on the phase alone (phase, target ahead), scaled
        # and clipped at each control step of a cycle; tabulated at the first observation after
        # a target is set (all new targets at once; never for a task that is only scored)
        self._static = slice(6, 8 + 2 * lookahead)
        k = np.arange(self.steps_per_cycle)
        self._ahead_k = np.mod(k[:, None] + self._ahead[None, :], self.steps_per_cycle)  # (steps, lookahead)
        self._obs_table: np.ndarray | None = None
        self._new_rows: set[int] = set()  # ventricles whose target changed since the table was made

    # ------------------------------------------------------------------ targets

    def set_target(self, i: int, target: TargetLoop) -> None:
        """Give ventricle i a target loop (tabulated at the control steps of one cycle)."""
        self.targets[i] = target
        self._tgt[i] = (target.P_span, target.V_span, target.SV, target.P_max)
        self._V_mean[i] = target.V_mean
        self._table[0, i], self._table[1, i] = target.at(np.arange(self.steps_per_cycle) / self.steps_per_cycle)
        self._new_rows.add(i)

    def _static_columns(self, k: np.ndarray) -> np.ndarray:
        """The phase-only observation columns of each ventricle at cycle step k, shape (n, 2 + 2·lookahead)."""
        if self._obs_table is None or self._new_rows:
            self._tabulate_static_columns()
        return self._obs_table[self._rows, k]

    def _tabulate_static_columns(self) -> None:
        """Tabulate the phase-only columns of the ventricles with new targets (all, the first time)."""
        if self._obs_table is None:
            self._obs_table = np.empty((self.n, self.steps_per_cycle, 2 + 2 * self.lookahead))
            rows = self._rows
        else:
            rows = np.array(sorted(self._new_rows))
        self._new_rows.clear()
        every = rows.size == self.n
        cols = self._obs_table if every else np.empty((rows.size,) + self._obs_table.shape[1:])
        cols[:, :, 0], cols[:, :, 1] = self._sin, self._cos
        P_ahead, V_ahead = cols[:, :, 2::2], cols[:, :, 3::2]
        np.divide(np.take(self._table[0, rows], self._ahead_k, axis=1), OBS_SCALES["P"], out=P_ahead)
        np.subtract(np.take(self._table[1, rows], self._ahead_k, axis=1), self._V_mean[rows, None, None], out=V_ahead)
        np.divide(V_ahead, OBS_SCALES["V"], out=V_ahead)
        np.clip(cols, -OBS_BOUND, OBS_BOUND, out=cols)
        if not every:
            self._obs_table[rows] = cols

    def target_at_step(self, k: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(P*, V*) of each ventricle's target at its cycle step k (arrays of shape (n,))."""
        return self._table[0, self._rows, k], self._table[1, self._rows, k]

    def phase(self, steps: np.ndarray) -> np.ndarray:
        """The cycle phase in [0, 1) after ``steps`` control steps of the episode."""
        k = np.mod(np.asarray(steps), self.steps_per_cycle)
        return k / self.steps_per_cycle

    # ------------------------------------------------------------------ observation

    def observe(self, r: dict[str, np.ndarray], steps: np.ndarray) -> np.ndarray:
        """The observation of each ventricle (float32, shape (n, len(names)))."""
        k = np.mod(np.asarray(steps), self.steps_per_cycle)
        obs = np.empty((self.n, len(self.names)))
        obs[:, 0] = r["P"] / OBS_SCALES["P"]
        obs[:, 1] = (r["V"] - self._V_mean) / OBS_SCALES["V"]
        obs[:, 2] = r["plate_position"] / OBS_SCALES["plate_position"]
        obs[:, 3] = r["plate_velocity"] / OBS_SCALES["plate_velocity"]
        obs[:, 4] = r["thermal_state"] if self.kind == "tcpa" else r["motor_position"] / OBS_SCALES["motor_position"]
        obs[:, 5] = r["systole"]
        obs[:, self._static] = self._static_columns(k)
        live = obs[:, :6]
        if self.feedback_obs:
            j = 8 + 2 * self.lookahead
            P_t, V_t = self.target_at_step(k)
            obs[:, j] = (r["P"] - P_t) / self._tgt[:, 0]
            obs[:, j + 1] = (r["V"] - V_t) / self._tgt[:, 1]
            obs[:, j + 2:j + 5] = self.last
            live = obs  # the static columns are clipped already: clipping them again changes nothing
        np.clip(live, -OBS_BOUND, OBS_BOUND, out=live)
        return obs.astype(np.float32)

    # ------------------------------------------------------------------ reward

    def reward(self, r: dict[str, np.ndarray], steps: np.ndarray, failed: np.ndarray):
        """Reward terms of the step that has just brought each ventricle to ``steps`` steps.

        Returns:
            ``(reward, terms, cycle_done, metrics)``: the summed reward (n,), the weighted
            terms ``{name: (n,)}``, which ventricles finished a cycle, and those cycles'
            metrics ``{name: (n,)}`` (NaN for the others; empty when none finished).
        """
        w = self.weights
        k = np.mod(steps, self.steps_per_cycle)
        P_t, V_t = self.target_at_step(k)
        P, V, power = r["P"], r["V"], r["power"]
        e2 = squared_error(P, V, P_t, V_t, self._tgt[:, 0], self._tgt[:, 1])
        acc = self.acc
        acc.sq_error += e2
        acc.steps += 1.0
        np.maximum(acc.V_max, V, out=acc.V_max)
        np.minimum(acc.V_min, V, out=acc.V_min)
        np.maximum(acc.P_max, P, out=acc.P_max)
        acc.energy_J += power * self.control_dt
        done = (k == 0) & (acc.steps > 0)
        any_done, any_failed = done.any(), failed.any()
        zero = np.zeros(self.n)
        terms = {
            "track": -w["track"] * np.minimum(1.0, e2),
            "energy": -w["energy"] * np.minimum(1.0, power / self.power_max),
            "sv": zero,
            "p_max": zero,
            "failure": np.where(failed, -w["failure"], zero) if any_failed else zero,
        }
        metrics: dict[str, np.ndarray] = {}
        if any_done:
            SV = acc.V_max - acc.V_min
            sv_err = np.abs(SV - self._tgt[:, 2]) / self._tgt[:, 2]
            p_err = np.abs(acc.P_max - self._tgt[:, 3]) / self._tgt[:, 3]
            terms["sv"] = np.where(done, -w["sv"] * np.minimum(1.0, sv_err), zero)
            terms["p_max"] = np.where(done, -w["p_max"] * np.minimum(1.0, p_err), zero)
            nan = np.full(self.n, np.nan)
            metrics = {
                "SV": np.where(done, SV, nan), "P_max": np.where(done, acc.P_max, nan),
                "EDV": np.where(done, acc.V_max, nan), "ESV": np.where(done, acc.V_min, nan),
                "loop_error": np.where(done, np.sqrt(acc.sq_error / np.maximum(acc.steps, 1.0)), nan),
                "SV_error": np.where(done, sv_err, nan), "P_max_error": np.where(done, p_err, nan),
                "energy_J": np.where(done, acc.energy_J, nan),
            }
            signed = np.stack([(SV - self._tgt[:, 2]) / self._tgt[:, 2],
                               (acc.P_max - self._tgt[:, 3]) / self._tgt[:, 3], metrics["loop_error"]], axis=1)
            self.last[done] = signed[done]
        reward = terms["track"] + terms["energy"]
        if any_done or any_failed:  # the other terms are zero on most steps
            reward = reward + terms["sv"] + terms["p_max"] + terms["failure"]
        if any_done:
            acc.clear(done)
        return reward, terms, done, metrics

    def restart(self, mask: np.ndarray) -> None:
        """Forget the cycle in progress of the ventricles in ``mask`` (at reset)."""
        if mask.any():
            self.acc.clear(mask)
            self.last[mask] = 0.0
