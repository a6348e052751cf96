"""Many parameter sets at once: chunked batched solves, in-process or on a Dask cluster.

One code path. :func:`evaluate_sets` groups the sets by what a batch must share (kind,
protocol timing, drive), cuts each group into chunks, stacks each chunk's coefficients here
(so workers never look anything up by name) and hands the chunks to :func:`map_chunks`,
which runs :func:`evaluate_chunk` on each either in this process (``scheduler=None``) or on
a ``dask.distributed`` cluster (``scheduler`` an address such as ``tcp://host:8786`` or a
``Client``). The chunks and the function are the same either way, so the results are
bit-for-bit the same.

A design search streams its chunks instead (:func:`stream_chunks`: a bounded window of Dask
tasks, results folded in as they finish) and starts its own local cluster with
:func:`local_cluster`, whose worker processes are waited for on exit.

Everything here goes through the public solver API (:func:`stack_coefficients`,
:func:`solve_batched`, :class:`CycleTrace`, :func:`compute_metrics`).
"""

from __future__ import annotations

import contextlib
import itertools
import logging
import os
from collections.abc import Callable, Iterable, Iterator, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.spatial import cKDTree

from softventricle.models.physics.awk3 import stack_coefficients
from softventricle.models.physics.metrics import compute_metrics
from softventricle.models.physics.parameters import VentricleParams
from softventricle.models.physics.solvers import CycleTrace, solve_batched

SUMMARY = ("EDV", "ESV", "SV", "EF", "EDP", "ESP", "P_max", "stroke_work")
"""Metrics :func:`evaluate_chunk` returns per set (units as in ``metrics.METRIC_UNITS``)."""


@dataclass(frozen=True)
class TargetLoop:
    """A target P–V loop for the shape term of the loop error.

    Attributes:
        V: volumes (mL) and P: pressures (mmHg) of a closed curve, in order around the loop.
        V_scale: volume scale (mL), the target's stroke volume.
        P_scale: pressure scale (mmHg), the target's peak pressure.
    """

    V: np.ndarray
    P: np.ndarray
    V_scale: float
    P_scale: float

    @classmethod
    def from_curve(cls, V, P) -> TargetLoop:
        """Scales from the curve itself: its volume range and its peak pressure.

        Raises:
            ValueError: for a curve with no volume range or no positive pressure.
        """
        V, P = np.asarray(V, dtype=float), np.asarray(P, dtype=float)
        dv, pm = float(V.max() - V.min()), float(P.max())
        if not (dv > 0 and pm > 0):
            raise ValueError(f"target loop has stroke volume {dv:g} mL and peak pressure {pm:g} mmHg: "
                             "both must be > 0")
        return cls(V, P, dv, pm)


def resample_closed_curve(x: np.ndarray, y: np.ndarray, n: int = 400) -> np.ndarray:
    """``n`` points equally spaced in arc length along the closed curve (x, y); shape (n, 2)."""
    pts = np.column_stack([x, y])
    pts = np.vstack([pts, pts[:1]])
    seg = np.hypot(*np.diff(pts, axis=0).T)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    if s[-1] == 0:
        return np.repeat(pts[:1], n, axis=0)
    u = np.linspace(0.0, s[-1], n, endpoint=False)
    return np.column_stack([np.interp(u, s, pts[:, 0]), np.interp(u, s, pts[:, 1])])


def loop_shape_error(V, P, target: TargetLoop, n: int = 400) -> float:
    """Symmetric RMS nearest-point distance between a loop and the target, in scaled units.

    Both curves are resampled to ``n`` points equally spaced in arc length in the plane
    (V/V_scale, P/P_scale); the result is √(½(mean d²(a→b) + mean d²(b→a))), 0 for identical
    loops and about the relative size of a uniform offset otherwise.
    """
    a = resample_closed_curve(np.asarray(V) / target.V_scale, np.asarray(P) / target.P_scale, n)
    b = resample_closed_curve(target.V / target.V_scale, target.P / target.P_scale, n)
    dab = cKDTree(b).query(a)[0]
    dba = cKDTree(a).query(b)[0]
    return float(np.sqrt(0.5 * (np.mean(dab**2) + np.mean(dba**2))))


@dataclass(frozen=True)
class EvalOptions:
    """What :func:`evaluate_chunk` computes.

    Attributes:
        dt: batched solver step (s).
        tol: periodic-state tolerance (mmHg, mL).
        record: keep each set's cycle trace: needed for stroke work, ESP, the shape error,
            the actuator's travel and the resampled loops. Without it only EDV, ESV, SV,
            EF, EDP and P_max are returned (ESP and stroke_work are NaN).
        grid: with ``record``, also return P and V resampled at ``grid`` equally spaced
            times over the cycle (arrays of shape (N, grid)); 0 for none.
        target: a target loop for the shape error, or None.
    """

    dt: float = 0.05
    tol: float = 1e-4
    record: bool = True
    grid: int = 0
    target: TargetLoop | None = None


def _summary(tr: CycleTrace, opts: EvalOptions) -> dict[str, Any]:
    m = compute_metrics(tr)
    out: dict[str, Any] = {k: m[k] for k in SUMMARY}
    out["z_max"] = float(np.max(tr.z))
    if opts.target is not None:
        out["shape_error"] = loop_shape_error(tr.V, tr.P, opts.target)
    if opts.grid:
        tg = np.linspace(0.0, float(tr.t[-1]), opts.grid)
        out["P_grid"] = np.interp(tg, tr.t, tr.P)
        out["V_grid"] = np.interp(tg, tr.t, tr.V)
    return out


def evaluate_chunk(task: tuple[Any, EvalOptions]) -> dict[str, np.ndarray]:
    """Solve one chunk (stacked coefficients) and summarise each set; plain arrays out.

    Keys: the :data:`SUMMARY` metrics, ``periodic_error``, and with ``record`` also
    ``z_max`` (the actuator state's largest value: SEA motor travel in m), ``shape_error``
    (with a target) and ``P_grid``/``V_grid`` (with ``grid``).
    """
    coeffs, opts = task
    r = solve_batched(coeffs, dt=opts.dt, tol=opts.tol, record=opts.record)
    if not opts.record:
        nan = np.full(r.SV.shape, np.nan)
        return {"EDV": r.EDV, "ESV": r.ESV, "SV": r.SV, "EF": r.SV / r.EDV, "EDP": r.EDP, "ESP": nan,
                "P_max": r.P_max, "stroke_work": nan, "periodic_error": r.periodic_error}
    rows = [_summary(tr, opts) for tr in r.traces]
    out = {k: np.array([row[k] for row in rows]) for k in rows[0]}
    out["periodic_error"] = r.periodic_error
    return out


CONNECT_TIMEOUT_S = 8
"""Seconds to wait for a Dask scheduler before giving up: with the imports, the refusal of an
address where none answers comes within about 12 s."""

MAX_CHUNK = 20_000
"""Most parameter sets one chunk (one batched solve, one Dask task) may hold: with traces a set
keeps about 50 kB, so 20,000 is a gigabyte."""

MAX_WORKERS = os.cpu_count() or 1
"""Most worker processes :func:`local_cluster` starts: one per core (a CPU-bound solve gains
nothing from more)."""


def check_chunk_size(chunk_size: int) -> None:
    """Refuse a chunk size outside [1, :data:`MAX_CHUNK`] (sets per batched solve).

    Raises:
        ValueError: naming ``chunk_size``, its value and the valid range.
    """
    if isinstance(chunk_size, bool) or not isinstance(chunk_size, int | np.integer) or not 1 <= chunk_size <= MAX_CHUNK:
        raise ValueError(f"chunk_size={chunk_size!r} is out of range: must be a whole number in [1, {MAX_CHUNK}] "
                         "(parameter sets per batched solve)")


def check_workers(n_workers: int) -> None:
    """Refuse a worker count outside [1, :data:`MAX_WORKERS`] (one worker process per core at most).

    Raises:
        ValueError: naming ``n_workers``, its value and the valid range.
    """
    if isinstance(n_workers, bool) or not isinstance(n_workers, int | np.integer) or not 1 <= n_workers <= MAX_WORKERS:
        raise ValueError(f"n_workers={n_workers!r} is out of range: must be a whole number in [1, {MAX_WORKERS}] "
                         f"(worker processes, at most one per core of this machine)")


def _client(scheduler):
    from distributed import Client

    if isinstance(scheduler, Client):
        return scheduler, False
    return Client(scheduler, timeout=CONNECT_TIMEOUT_S), True


def connect(scheduler: str):
    """A ``distributed.Client`` of the scheduler at ``scheduler`` (e.g. ``tcp://host:8786``).

    Connect before anything is computed, so that an address that does not answer is
    refused within :data:`CONNECT_TIMEOUT_S` rather than after the work that precedes its use.

    Raises:
        ValueError: naming the address if it is malformed or no scheduler answers there.
    """
    try:
        return _client(scheduler)[0]
    except (OSError, ValueError, TypeError) as exc:
        raise ValueError(f"scheduler={scheduler!r}: cannot connect ({exc})") from None
    except Exception as exc:  # something answered, but not a Dask scheduler (garbage, a huge frame)  # noqa: BLE001
        raise ValueError(f"scheduler={scheduler!r}: cannot connect (what answers there is not a Dask scheduler: "
                         f"{type(exc).__name__})") from None


@contextlib.contextmanager
def local_cluster(n_workers: int) -> Iterator[Any]:
    """A ``distributed.Client`` of a fresh ``LocalCluster``: ``n_workers`` processes, one thread each.

    On exit the client and the cluster are closed and the worker processes are waited for
    (up to 30 s), so that nothing of the cluster competes with what runs next (a benchmark).

    Raises:
        ValueError: for a worker count outside [1, :data:`MAX_WORKERS`].
    """
    check_workers(n_workers)
    import psutil
    from distributed import Client, LocalCluster

    # its logs stay quiet (a task cancelled by Ctrl-C would print warnings beside the command's one line)
    # one core per worker: its compiled kernel on one thread too (two threads a worker would be four on two cores)
    cluster = LocalCluster(n_workers=int(n_workers), threads_per_worker=1, processes=True, dashboard_address=None,
                           silence_logs=logging.CRITICAL, env={"NUMBA_NUM_THREADS": "1"})
    workers: list = []
    try:
        client = Client(cluster)
        try:
            workers = [psutil.Process(pid) for pid in client.run(os.getpid).values()]
            yield client
        finally:
            client.close()
    finally:
        cluster.close()
        psutil.wait_procs(workers, timeout=30)


def stream_chunks(fn: Callable, tasks: Iterable, scheduler=None, window: int | None = None,
                  shared: Any = None) -> Iterator[Any]:
    """``fn(task)`` (or ``fn(shared, task)``) for every task, yielded as each finishes.

    In this process (``scheduler=None``) the tasks run one after another, in order. On a Dask
    cluster at most ``window`` tasks (default: twice the cluster's threads, at least 4) are
    in flight, so results never pile up: memory stays bounded however many tasks there are.
    ``shared`` (anything ``fn`` needs for every task) travels to each worker once. Results
    come in the order they finish: callers that need an order must carry it in the results.

    Raises:
        ValueError: if the scheduler cannot be reached.
    """
    if scheduler is None:
        for t in tasks:
            yield fn(t) if shared is None else fn(shared, t)
        return
    from distributed import as_completed

    try:
        client, owned = _client(scheduler)
    except OSError as exc:
        raise ValueError(f"scheduler={scheduler!r}: cannot connect ({exc})") from None
    try:
        if window is None:
            window = max(4, 2 * sum(client.nthreads().values()))
        ref = None if shared is None else client.scatter(shared, broadcast=True)
        args = () if ref is None else (ref,)
        it = iter(tasks)
        pending = as_completed()
        for t in itertools.islice(it, window):
            pending.add(client.submit(fn, *args, t, pure=False))
        for fut in pending:
            out = fut.result()
            fut.release()
            nxt = next(it, None)
            if nxt is not None:
                pending.add(client.submit(fn, *args, nxt, pure=False))
            yield out
    finally:
        if owned:
            client.close()


def map_chunks(fn: Callable, tasks: Sequence, scheduler=None, progress: bool = False, desc: str = "") -> list:
    """``[fn(t) for t in tasks]``, in order, in this process or on a Dask cluster.

    Args:
        fn: a module-level function (it travels to the workers by reference).
        tasks: its arguments, one per chunk.
        scheduler: None for in-process; a scheduler address or a ``distributed.Client``.
        progress: show a tqdm bar (on stderr) as chunks complete.
        desc: the bar's label.

    Raises:
        ValueError: if the scheduler cannot be reached.
    """
    from tqdm import tqdm

    bar = tqdm(total=len(tasks), desc=desc, unit="chunk", disable=not progress, leave=False)
    if scheduler is None:
        out = []
        for t in tasks:
            out.append(fn(t))
            bar.update()
        bar.close()
        return out
    from distributed import as_completed

    try:
        client, owned = _client(scheduler)
    except OSError as exc:
        bar.close()
        raise ValueError(f"scheduler={scheduler!r}: cannot connect ({exc})") from None
    try:
        futures = client.map(fn, list(tasks), pure=False)
        for _ in as_completed(futures):
            bar.update()
        return client.gather(futures)
    finally:
        bar.close()
        if owned:
            client.close()


def batch_key(p: VentricleParams) -> tuple:
    """What the sets of one batch must share: kind, protocol timing and the actuator's timing/drive."""
    if p.kind == "sea":
        return ("sea", p.protocol, p.get("t_advance"))
    return ("tcpa", p.protocol, p.get("drive"), p.get("tau_h"), p.get("tau_c"))


def evaluate_sets(
    sets: Sequence[VentricleParams],
    options: EvalOptions = EvalOptions(),
    scheduler=None,
    chunk_size: int = 250,
    progress: bool = False,
    desc: str = "solve",
) -> dict[str, np.ndarray]:
    """Evaluate many parameter sets: grouped by :func:`batch_key`, chunked, solved, reassembled.

    Returns arrays indexed like ``sets`` (see :func:`evaluate_chunk` for the keys).

    Raises:
        ValueError: for an empty list or a non-positive chunk size.
    """
    if not sets:
        raise ValueError("no parameter sets to evaluate")
    check_chunk_size(chunk_size)
    groups: dict[tuple, list[int]] = {}
    for i, p in enumerate(sets):
        groups.setdefault(batch_key(p), []).append(i)
    index_chunks = [idx[k:k + chunk_size] for idx in groups.values() for k in range(0, len(idx), chunk_size)]
    tasks = [(stack_coefficients([sets[i] for i in idx]), options) for idx in index_chunks]
    results = map_chunks(evaluate_chunk, tasks, scheduler, progress, desc)
    out: dict[str, np.ndarray] = {}
    for idx, res in zip(index_chunks, results, strict=True):
        for k, v in res.items():
            if k not in out:
                out[k] = np.empty((len(sets), *np.shape(v)[1:]), dtype=float)
            out[k][idx] = v
    return out
