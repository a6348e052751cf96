"""The batched solver's compiled kernel: the numpy path's steps, compiled with numba.

:func:`~softventricle.models.physics.solvers.solve_batched` (``backend="numba"``, the default)
integrates each segment of a cycle here instead of in numpy array operations: the same RK4
steps, the same step groups, the same per-step peak refinement and volume extremes, so the
results equal the numpy path's (``backend="numpy"``, the reference) to rounding (tested to
1e-12 relative on both presets). Threads run over chunks of sets (compiled with ``nogil``, a pool
of numba's thread count); within a chunk the loop over sets is innermost, one step at a time, so
it vectorises (4 doubles a lane on AVX2). Each right-hand side has its own compiled entry point,
compiled on first use: a run of the TCPA template compiles only the template's two. (Not
numba's ``prange``: its parallel region would hold the right-hand side as a run-time value,
which keeps numba's disk cache from loading in a new process.)

*Each formula once.* Nothing here writes physics. The right-hand side is the Python source of
:mod:`~softventricle.models.physics.awk3` and :mod:`~softventricle.models.physics.actuation`,
and the step :func:`~softventricle.models.physics.stepping.rk4_step`, compiled as they are by
:func:`jit_formula`: a copy of each function whose module globals point at compiled copies, and
whose ``np`` is numpy with one scalar stand-in (``np.where`` on two floats is a select; numba's
would allocate a 0-d array). This module adds only control: which drive a set has, where a step
starts, the chunking, and the bookkeeping of the step points (peak, volume extremes).

*The disk cache.* Compiled code is cached (``cache=True``) in a folder named after a hash of
the formula modules' sources, so that an edit of awk3.py, whose code the kernel inlines,
cannot load a stale kernel (numba's own cache checks only this file). The folder is
``$NUMBA_CACHE_DIR`` if set, else ``$XDG_CACHE_HOME/softventricle`` (``~/.cache``), else the
system's temporary folder; the first writable one is taken, so a read-only install caches in
the user's folder, and with none writable the kernel compiles in memory each process.
"""

from __future__ import annotations

import contextlib
import hashlib
import inspect
import os
import sys
import tempfile
import types
from collections import namedtuple
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numba
import numpy as np

from softventricle.models.physics import actuation, awk3, stepping

_FORMULA_MODULES = (actuation, awk3, stepping)
"""The modules whose functions the kernel compiles (and whose source keys the disk cache)."""

FIELDS = (
    "P_th", "G2", "P_ref", "G4", "K", "E_wall", "V_rest", "inv_R1C1", "inv_C1", "E_fill", "inv_R3C2",
    "dx", "u_on", "theta_ed", "theta_es", "tau_h", "tau_c", "t_sys", "t_cycle",
    "k_s", "k_par", "F_ext", "x_stop", "duty", "v_free", "F_stall",
)
"""The attributes of :class:`~softventricle.models.physics.awk3.Coefficients` the right-hand side
reads, one row each of the packed coefficient matrix (derived ones, such as ``G2`` = 1/R2, as
the numpy path computes them, so both read the same numbers)."""

SetCoefficients = namedtuple("SetCoefficients", FIELDS)
"""One parameter set's coefficients inside the kernel: what the formulas read as ``c.<name>``."""

TEMPLATE, THERMAL, SEA = 0, 1, 2
"""The drive of a batch: the Eq. F8 template (TCPA), the TCPA thermal state, the SEA motor."""


# --------------------------------------------------------------------------- compiling the formulas


@numba.njit(error_model="numpy")
def _select(cond, a, b):
    """np.where for scalars: a select (numba's np.where on scalars returns a 0-d array)."""
    return a if cond else b


_np_scalar = types.ModuleType("numpy_for_scalars")
_np_scalar.__dict__.update({k: getattr(np, k) for k in dir(np) if not k.startswith("__")})
_np_scalar.where = _select

_compiled: dict[object, object] = {}


def _compiled_module(source: types.ModuleType) -> types.ModuleType:
    """A stand-in for a formula module whose functions are compiled on first use (PEP 562 ``__getattr__``).

    A plain module registered by name, so that anything that pickles it refers to it by name.
    """
    name = source.__name__ + "__numba"
    if name not in sys.modules:
        mod = types.ModuleType(name)
        mod.__file__ = source.__file__

        def __getattr__(attr: str):
            value = getattr(source, attr)
            return jit_formula(value) if _is_formula(value) else value

        mod.__getattr__ = __getattr__
        sys.modules[name] = mod
    return sys.modules[name]


def _is_formula(value) -> bool:
    return inspect.isfunction(value) and any(value.__module__ == m.__name__ for m in _FORMULA_MODULES)


def _stand_in(value):
    if value is np:
        return _np_scalar
    if value is np.where:
        return _select
    if isinstance(value, types.ModuleType) and value in _FORMULA_MODULES:
        return _compiled_module(value)
    if _is_formula(value):
        return jit_formula(value)
    return value


def jit_formula(func, inline: str = "always"):
    """A numba-compiled copy of a formula function, from its own source (bytecode).

    The copy sees the module's globals with every formula module and function replaced by its
    compiled stand-in and ``np.where`` by a scalar select, and the same for its default
    arguments (``maximum=np.maximum`` stays numpy's, which numba compiles on floats). So the
    kernel and the numpy path read one definition. It is inlined into its callers at numba's
    level (``inline="always"``): the step's ``rate`` argument becomes a constant, and the loop
    over sets sees plain arithmetic it can vectorise.
    """
    if func in _compiled:
        return _compiled[func]
    g = dict(func.__globals__)  # filled with the stand-ins below, after registering (formulas call each other)
    defaults = tuple(_stand_in(d) for d in func.__defaults__) if func.__defaults__ else None
    copy = types.FunctionType(func.__code__, g, func.__name__, defaults, func.__closure__)
    copy.__qualname__, copy.__doc__ = func.__qualname__, func.__doc__
    _compiled[func] = out = numba.njit(copy, error_model="numpy", inline=inline)
    for name in func.__code__.co_names:
        if name in g:
            g[name] = _stand_in(g[name])
    return out


# the formulas the kernel calls
_rk4_step = jit_formula(stepping.rk4_step)
_parabola_peak = jit_formula(stepping.parabola_peak)
_rates_systole = jit_formula(awk3.hydraulic_rates_systole)
_rates_diastole = jit_formula(awk3.hydraulic_rates_diastole)
_template_compression = jit_formula(awk3.template_compression)
_sea_systole = jit_formula(awk3.sea_drive_systole)
_sea_diastole = jit_formula(awk3.sea_drive_diastole)
_thermal_systole = jit_formula(awk3.thermal_drive_systole)
_thermal_diastole = jit_formula(awk3.thermal_drive_diastole)
_sea_end_stop = jit_formula(awk3.sea_end_stop)


def _column_source() -> str:
    args = ", ".join(f"M[{k}, j]" for k in range(len(FIELDS)))
    return f"def _column(M, j):\n    return SetCoefficients({args})\n"


_ns: dict = {"SetCoefficients": SetCoefficients}
exec(_column_source(), _ns)  # noqa: S102 - a generated accessor: column j of M as named fields
_column = numba.njit(_ns["_column"], inline="always")


def pack(c) -> np.ndarray:
    """The coefficients a batch's right-hand side reads, as a (len(FIELDS), N) float matrix."""
    n = c.size
    return np.ascontiguousarray(np.stack([np.broadcast_to(np.asarray(getattr(c, f), dtype=float), (n,))
                                          for f in FIELDS]))


# --------------------------------------------------------------------------- the disk cache


def formula_hash() -> str:
    """A hash of the sources the kernel compiles (this module and the formula modules)."""
    h = hashlib.sha256()
    for m in (*_FORMULA_MODULES, sys.modules[__name__]):
        h.update(Path(inspect.getfile(m)).read_bytes())
    h.update(numba.__version__.encode())
    return h.hexdigest()[:16]


def cache_root(env: dict | None = None) -> Path | None:
    """The first writable cache folder of ``$NUMBA_CACHE_DIR``, the user's cache, the temporary folder."""
    env = os.environ if env is None else env
    candidates = []
    if env.get("NUMBA_CACHE_DIR"):
        candidates.append(Path(env["NUMBA_CACHE_DIR"]))
    xdg = env.get("XDG_CACHE_HOME") or (str(Path(env["HOME"]) / ".cache") if env.get("HOME") else "")
    if xdg:
        candidates.append(Path(xdg) / "softventricle")
    candidates.append(Path(tempfile.gettempdir()) / f"softventricle-{os.getuid() if hasattr(os, 'getuid') else 0}")
    for root in candidates:
        try:
            root.mkdir(parents=True, exist_ok=True)
        except OSError:
            continue
        if os.access(root, os.W_OK | os.X_OK):
            return root
    return None


@contextlib.contextmanager
def _cache_dir(path: Path | None):
    """Point numba's cache at ``path`` while the kernel's functions are decorated."""
    old = numba.config.CACHE_DIR
    if path is not None:
        numba.config.CACHE_DIR = str(path)
    try:
        yield
    finally:
        numba.config.CACHE_DIR = old


_root = cache_root()
CACHE_DIR: Path | None = None if _root is None else _root / f"kernel-{formula_hash()}"
"""Where the compiled kernel is cached (None: not cached)."""


# --------------------------------------------------------------------------- the kernel


def _enable_noalias() -> bool:
    """Let ``njit(noalias=True)`` set numba's ``noalias`` flag (its array arguments do not overlap).

    The flag exists in numba's compiler flags but not among the decorator's options; with it the
    loop over sets vectorises (without it LLVM cannot rule out that the state arrays overlap).
    Returns False, and the kernel compiles without it, where this numba has no such flag.
    """
    from numba.core import compiler, cpu, options

    if not hasattr(compiler.Flags, "noalias"):
        return False
    if not hasattr(cpu.CPUTargetOptions, "noalias"):
        cpu.CPUTargetOptions.noalias = options.TargetOptions.Mapping("noalias")
    return True


_NOALIAS = {"noalias": True} if _enable_noalias() else {}


def _inline(func):
    return numba.njit(func, error_model="numpy", inline="always")


@_inline
def _template_at(drive, tau):
    """(T, dT/dt) of the tabulated template at a stage's time: the step's start, midpoint or end."""
    if tau == drive[0][0]:
        return drive[0][1], drive[0][2]
    if tau == drive[1][0]:
        return drive[1][1], drive[1][2]
    return drive[2][1], drive[2][2]


# The right-hand side of each phase and drive, rate(ctx, tau, P, V, z) -> (dP/dt, dV/dt, dz/dt),
# ctx = (coefficients, SEA release, template drive, lowest pressures, set): one drive formula of awk3,
# then Eq. 7 or 13.


@numba.njit(error_model="numpy")  # not inlined by numba: its None test is resolved on its own types
def _note(low, j, P):
    """Keep set j's lowest stage pressure in low[j] (a top-up's cycle; low is None otherwise, compiled away)."""
    if low is not None:
        low[j] = min(low[j], P)


@_inline
def _template_systole(ctx, tau, P, V, z):
    _note(ctx[3], ctx[4], P)
    c, _, drive, _, _ = ctx
    r = _rates_systole(P, V, _template_compression(_template_at(drive, tau)[0], c), c)
    return r[0], r[1], 0.0


@_inline
def _template_diastole(ctx, tau, P, V, z):
    _note(ctx[3], ctx[4], P)
    c, _, drive, _, _ = ctx
    T, dT = _template_at(drive, tau)
    r = _rates_diastole(P, V, _template_compression(T, c), _template_compression(dT, c), c)
    return r[0], r[1], 0.0


@_inline
def _sea_advance(ctx, tau, P, V, z):
    _note(ctx[3], ctx[4], P)
    c = ctx[0]
    x, dz = _sea_systole(z, c, True)
    r = _rates_systole(P, V, x, c)
    return r[0], r[1], dz


@_inline
def _sea_hold(ctx, tau, P, V, z):
    _note(ctx[3], ctx[4], P)
    c = ctx[0]
    x, dz = _sea_systole(z, c, False)
    r = _rates_systole(P, V, x, c)
    return r[0], r[1], dz


@_inline
def _sea_release(ctx, tau, P, V, z):
    _note(ctx[3], ctx[4], P)
    c, release, _, _, _ = ctx
    x, dx, dz = _sea_diastole(tau, z, c, release)
    r = _rates_diastole(P, V, x, dx, c)
    return r[0], r[1], dz


@_inline
def _thermal_on(ctx, tau, P, V, z):
    _note(ctx[3], ctx[4], P)
    c = ctx[0]
    x, dz = _thermal_systole(z, c)
    r = _rates_systole(P, V, x, c)
    return r[0], r[1], dz


@_inline
def _thermal_off(ctx, tau, P, V, z):
    _note(ctx[3], ctx[4], P)
    c = ctx[0]
    x, dx, dz = _thermal_diastole(z, c)
    r = _rates_diastole(P, V, x, dx, c)
    return r[0], r[1], dz


@numba.njit(error_model="numpy", inline="always")
def _chunk(rate, lo, hi, args):
    """``n`` RK4 steps of the sets lo..hi−1, one step at a time, the loop over sets innermost.

    Set j starts at time a[j] with step h[j] (s). ``table`` holds the template drive at the step
    points and midpoints, rows (tau, T, dT/dt): step k's at rows 2k, 2k + 1, 2k + 2. ``release``
    is (3, N): the SEA's (v_motor, x_offset, t_release). At every step point the peak pressure
    is refined where the previous point was a local maximum (p1, p2, fell: the last two
    pressures and whether the pressure fell into the last), and the volume extreme kept.
    With P_min an array (else None) it also keeps each set's lowest pressure at every RK4 stage.
    ``args`` = (sea, systole, keep_max, M, P, V, z, a, h, n, table, P_max, V_ext, release, p1, p2, fell, P_min).
    """
    sea, systole, keep_max, M, P, V, z, a, h, n, table, P_max, V_ext, release, p1, p2, fell, P_min = args
    lo, hi = np.uintp(lo), np.uintp(hi)  # unsigned indices: no wraparound test, so the loop vectorises
    for j in range(lo, hi):
        p1[j] = P[j]
        p2[j] = P[j]
        fell[j] = False
    for k in range(n):
        r0 = 2 * k if table.shape[0] > 1 else 0
        tab = ((table[r0, 0], table[r0, 1], table[r0, 2]), (table[r0 + 1, 0], table[r0 + 1, 1], table[r0 + 1, 2]),
               (table[r0 + 2, 0], table[r0 + 2, 1], table[r0 + 2, 2])) if table.shape[0] > 1 else \
            ((0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
        for j in range(lo, hi):
            c = _column(M, j)
            ctx = (c, (release[0, j], release[1, j], release[2, j]), tab, P_min, j)
            tau = a[j] + k * h[j] if k else a[j]
            Pn, Vn, zn = _rk4_step(rate, ctx, tau, P[j], V[j], z[j], h[j], a[j] + (k + 1) * h[j])
            _note(P_min, j, Pn)
            if sea:
                zn = _sea_end_stop(zn, c, systole)
            falling = p1[j] > Pn
            peak = _parabola_peak(p2[j], p1[j], Pn)
            P_max[j] = max(P_max[j], peak) if k and falling and not fell[j] else P_max[j]
            P_max[j] = max(P_max[j], Pn)
            p2[j] = p1[j]
            p1[j] = Pn
            fell[j] = falling
            V_ext[j] = max(V_ext[j], Vn) if keep_max else min(V_ext[j], Vn)
            P[j] = Pn
            V[j] = Vn
            z[j] = zn



# One compiled entry point per right-hand side, each the inlined :func:`_chunk` with its rate fixed
# (a function passed in from Python would make the disk cache miss in every new process).
_kernel = numba.njit(error_model="numpy", nogil=True, cache=CACHE_DIR is not None, **_NOALIAS)

with _cache_dir(CACHE_DIR):

    @_kernel
    def _run_template_systole(lo, hi, args):
        _chunk(_template_systole, lo, hi, args)

    @_kernel
    def _run_template_diastole(lo, hi, args):
        _chunk(_template_diastole, lo, hi, args)

    @_kernel
    def _run_sea_advance(lo, hi, args):
        _chunk(_sea_advance, lo, hi, args)

    @_kernel
    def _run_sea_hold(lo, hi, args):
        _chunk(_sea_hold, lo, hi, args)

    @_kernel
    def _run_sea_release(lo, hi, args):
        _chunk(_sea_release, lo, hi, args)

    @_kernel
    def _run_thermal_on(lo, hi, args):
        _chunk(_thermal_on, lo, hi, args)

    @_kernel
    def _run_thermal_off(lo, hi, args):
        _chunk(_thermal_off, lo, hi, args)


RUNNERS = {(TEMPLATE, True, False): _run_template_systole, (TEMPLATE, False, False): _run_template_diastole,
           (SEA, True, True): _run_sea_advance, (SEA, True, False): _run_sea_hold,
           (SEA, False, False): _run_sea_release,
           (THERMAL, True, False): _run_thermal_on, (THERMAL, False, False): _run_thermal_off}
"""The compiled steps of each (drive, systole, motor advancing)."""

_pool: ThreadPoolExecutor | None = None


_thread_limit: int | None = None


def threads() -> int:
    """Threads the kernel runs on: numba's thread count (``NUMBA_NUM_THREADS``, default one per core).

    Fewer inside :func:`thread_limit`.
    """
    n = max(1, int(numba.config.NUMBA_NUM_THREADS))
    return n if _thread_limit is None else min(n, _thread_limit)


@contextlib.contextmanager
def thread_limit(n: int):
    """Run the kernel on at most ``n`` threads inside the block (a benchmark's one-core baseline).

    Raises:
        ValueError: for n < 1.
    """
    global _thread_limit
    if not (isinstance(n, int) and n >= 1):
        raise ValueError(f"n={n!r} is out of range: the kernel needs at least 1 thread")
    old, _thread_limit = _thread_limit, n
    try:
        yield
    finally:
        _thread_limit = old


def chunk_size(m: int, n_threads: int) -> int:
    """Sets per chunk: two or more chunks per thread, 64 to 512 sets each (a chunk's state stays in cache)."""
    return max(64, min(512, -(-m // (2 * n_threads))))


def segment(mode: int, systole: bool, advancing: bool, M: np.ndarray, P, V, z, a, h, n: int, table,
            P_max, V_ext, keep_max: bool, release, P_min: np.ndarray | None = None) -> None:
    """``n`` RK4 steps of a batch, in place on P, V, z (and the peak P_max, the volume extreme V_ext).

    ``mode`` is the drive (:data:`TEMPLATE`, :data:`THERMAL`, :data:`SEA`); M the packed
    coefficients (:func:`pack`); a, h each set's start time and step (s); table the template's
    drive (:func:`~softventricle.models.physics.solvers._template_table`); release (3, N) the
    SEA's E7 release; P_min, if given, takes each set's lowest pressure at every RK4 stage.
    Threads (:func:`threads`) run over chunks of sets; the sets are independent within a
    segment, so the result does not depend on the chunking. Compiled on first call, then
    cached on disk.
    """
    global _pool
    run = RUNNERS[(mode, systole, advancing)]
    m = P.shape[0]
    p1, p2, fell = np.empty(m), np.empty(m), np.empty(m, dtype=np.bool_)
    args = (mode == SEA, systole, keep_max, M, P, V, z, a, h, n, table, P_max, V_ext, release, p1, p2, fell,
            P_min)
    n_threads = threads()
    size = chunk_size(m, n_threads)
    bounds = [(lo, min(m, lo + size)) for lo in range(0, m, size)]
    if n_threads == 1 or len(bounds) == 1:
        for lo, hi in bounds:
            run(lo, hi, args)
        return
    if _pool is None:
        _pool = ThreadPoolExecutor(n_threads, thread_name_prefix="softventricle-kernel")
    for f in [_pool.submit(run, lo, hi, args) for lo, hi in bounds]:
        f.result()
