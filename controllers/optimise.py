"""Open-loop schedules optimised offline on the reduced-order model, many at once.

The knobs of a :class:`~softventricle.controllers.open_loop.Schedule` (TCPA: heating level and
duration; SEA: advance duty, advance time and hold) are chosen to minimise the normalised
loop error of the last of ``cycles`` cycles from rest — exactly the quantity the evaluation
measures (:mod:`softventricle.controllers.evaluate`). Every candidate schedule of every
plant runs in one :class:`~softventricle.models.physics.BatchReducedPhysics` call with the
environments' own :class:`~softventricle.envs.task.TrackingTask` scoring it, and the commands
rounded through the environment's float32 actions, so a prediction here is the
reduced-backend environment's measurement bit for bit.

The search is a coarse-to-fine grid: a coarse grid over each knob's range, then finer grids
centred on the best point so far, down to 0.001 in duty and the control step in time (the
schedule's own resolution: a Schedule rounds its times to whole control steps). Near a
reachable target the loop error grows linearly, not quadratically, with the knobs' error
(it is a root mean square), so the last stage matters. One batched call evaluates a whole
grid for every plant: scipy's optimisers (Nelder–Mead, Powell, differential evolution) call
the model once per candidate, and one 10-cycle run of the scalar model costs about as much
as one batched step of a few hundred candidates. ``optimised`` runs the search on the
nominal plant, ``oracle`` on each evaluation plant (and keeps the nominal optimum where that
is better there, so an oracle is never worse than ``optimised`` on the model).
"""

from __future__ import annotations

import numpy as np

from softventricle.envs.schedules import KNOBS, BatchSchedule
from softventricle.envs.targets import TargetLoop
from softventricle.envs.task import CYCLE_METRICS, TrackingTask
from softventricle.envs.ventricle_env import P_SAFE_MMHG, env_action, native_command, power_max
from softventricle.models.physics import BatchReducedPhysics
from softventricle.models.physics.parameters import VentricleParams

EVAL_CYCLES = 10
"""Cycles run from rest; the last is measured (twice the registered episode, so that the
cycle-to-cycle feedback controller has converged; open-loop cycles are periodic by then)."""

COARSE_CYCLES = 3
"""Cycles the coarse grid stages score (the last of them)."""


def schedule_kwargs(kind: str, x: dict[str, np.ndarray | float]) -> dict:
    """Schedule keyword arguments (level, t_on, t_hold) from searched knob values."""
    out = {"level": x["level"], "t_on": x["t_on"]}
    if kind == "sea":
        out["t_hold"] = np.asarray(x["t_on"]) + np.asarray(x["hold"])
    return out


def simulate_schedules(
    plants: list[VentricleParams],
    targets: list[TargetLoop],
    knobs: dict[str, np.ndarray],
    cycles: int = EVAL_CYCLES,
    control_dt: float = 0.1,
    physics_dt: float = 0.01,
    tcpa_action: str = "duty",
    I_max: float = 0.6,
) -> dict[str, np.ndarray]:
    """The last cycle's metrics of N (plant, target, schedule) triples, batched.

    Args:
        plants: one plant per ventricle.
        targets: one target per ventricle.
        knobs: Schedule keyword arrays (``level``, ``t_on`` and, SEA, ``t_hold``), shape (N,).
        cycles: cycles from rest; the metrics are those of the last.
        control_dt: control step (s), as the environment's.
        physics_dt: RK4 step (s), as the reduced backend's.
        tcpa_action: ``"duty"`` or ``"current"``.
        I_max: largest current (A) with ``tcpa_action="current"``.

    Returns:
        ``{name: (N,)}`` for :data:`~softventricle.envs.task.CYCLE_METRICS` and ``t_peak``,
        the time of the peak pressure in the cycle (s); a ventricle whose state left its
        physical range (where the environment terminates) has loop error inf.
    """
    n = len(plants)
    if len(targets) != n:
        raise ValueError(f"targets has {len(targets)} loops for {n} plants")
    if not (isinstance(cycles, int) and cycles >= 1):
        raise ValueError(f"cycles={cycles!r} is out of range: must be a whole number ≥ 1")
    sim = BatchReducedPhysics(plants, control_dt, physics_dt, tcpa_action, I_max)
    schedule = BatchSchedule(plants, control_dt, tcpa_action=tcpa_action, **knobs)
    t_cycle, kind = plants[0].protocol.t_cycle, plants[0].kind
    task = TrackingTask(n, kind, t_cycle, control_dt,
                        np.array([power_max(p, tcpa_action, I_max) for p in plants]))
    for i, t in enumerate(targets):
        task.set_target(i, t)
    failed = np.zeros(n, dtype=bool)
    steps = np.zeros(n, dtype=int)
    metrics: dict[str, np.ndarray] = {}
    spc = task.steps_per_cycle
    peak, t_peak = np.full(n, -np.inf), np.zeros(n)
    for s in range(cycles * spc):
        failed |= sim.step(native_command(kind, tcpa_action, I_max,  # as the environment applies them
                                          env_action(kind, tcpa_action, I_max, schedule(sim.readouts())).astype(float)))
        r = sim.readouts()
        failed |= r["P"] > P_SAFE_MMHG
        steps += 1
        _, _, done, m = task.reward(r, steps, failed)
        if done.any():
            metrics = m
        if s >= (cycles - 1) * spc:
            higher = r["P"] > peak
            peak = np.where(higher, r["P"], peak)
            t_peak = np.where(higher, ((s + 1) % spc) * control_dt, t_peak)
    out = {k: np.asarray(metrics[k], dtype=float).copy() for k in CYCLE_METRICS}
    out["t_peak"] = t_peak
    out["loop_error"][failed] = np.inf
    return out


def _grid(kind: str, stage: int, centre: dict[str, float] | None) -> dict[str, np.ndarray]:
    """The flattened grid of one stage: the whole range, or ±one previous step around ``centre``."""
    axes = []
    for k in KNOBS[kind]:
        step = k.steps[stage]
        if centre is None:
            ax = np.minimum(np.arange(k.lo, k.hi + 1e-9, step), k.hi)  # 0.3 + 7·0.1 is 1.0000000000000002
        else:
            prev = k.steps[stage - 1]
            half = max(1, round(prev / step))
            ax = centre[k.name] + step * np.arange(-half, half + 1)
            ax = np.unique(np.clip(np.round(ax / step) * step, k.lo, k.hi))
        axes.append(ax)
    mesh = np.meshgrid(*axes, indexing="ij")
    return {k.name: m.ravel() for k, m in zip(KNOBS[kind], mesh, strict=True)}


def optimise_schedules(
    plants: list[VentricleParams],
    targets: list[TargetLoop],
    start: list[dict[str, float]] | None = None,
    cycles: int = EVAL_CYCLES,
    **sim_kwargs,
) -> tuple[list[dict[str, float]], np.ndarray]:
    """The best schedule for each (plant, target) pair by the coarse-to-fine grid.

    Args:
        plants: the plants (one schedule is found for each, with its target).
        targets: the targets.
        start: knobs (as returned) to include as candidates and to centre the fine stages on
            when they are better than the coarse grid's best (e.g. the nominal optimum).
        cycles: cycles from rest; the last is scored. All stages but the last score the last
            of at most :data:`COARSE_CYCLES` (the open-loop cycle is periodic to 1e-4 by then).
        **sim_kwargs: passed to :func:`simulate_schedules`.

    Returns:
        (knobs per pair — ``{level, t_on}`` and, SEA, ``hold`` and ``t_hold`` —, their loop
        errors on the model).
    """
    kind = plants[0].kind
    m = len(plants)
    best_x: list[dict[str, float]] = [{} for _ in range(m)]
    best_e = np.full(m, np.inf)
    for stage in range(len(KNOBS[kind][0].steps)):
        if stage == len(KNOBS[kind][0].steps) - 1:  # the last stage re-scores its centre on the full run
            best_e[:] = np.inf
        grids = [_grid(kind, stage, None if stage == 0 else best_x[i]) for i in range(m)]
        if stage == 0 and start is not None:
            grids = [{k: np.append(g[k], start[i][k]) for k in g} for i, g in enumerate(grids)]
        sizes = [len(g["level"]) for g in grids]
        flat = {k.name: np.concatenate([g[k.name] for g in grids]) for k in KNOBS[kind]}
        owner = np.repeat(np.arange(m), sizes)
        n_cycles = cycles if stage == len(KNOBS[kind][0].steps) - 1 else min(cycles, COARSE_CYCLES)
        err = simulate_schedules([plants[i] for i in owner], [targets[i] for i in owner],
                                 schedule_kwargs(kind, flat), n_cycles, **sim_kwargs)["loop_error"]
        offset = np.concatenate([[0], np.cumsum(sizes)])
        for i in range(m):
            e = err[offset[i]:offset[i + 1]]
            j = int(np.argmin(e))
            if e[j] < best_e[i]:
                best_e[i] = float(e[j])
                best_x[i] = {k.name: float(flat[k.name][offset[i] + j]) for k in KNOBS[kind]}
    for x in best_x:
        if kind == "sea":
            x["t_hold"] = x["t_on"] + x["hold"]
    return best_x, best_e
