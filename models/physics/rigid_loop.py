"""The rigid backend's coupled physics steps, compiled: circuit, push-back, drive and ``mj_step`` in one loop.

:meth:`RigidVentricle._run <softventricle.models.physics.rigid.RigidVentricle._run>` advances the
AWK3 circuit, sets the push-back load and the actuator's controls, and calls ``mj_step`` once per
physics step. In Python that loop costs about as much again as ``mj_step`` itself (the circuit's
rates, the muscles' activation, a dozen buffer reads and writes per step). Here the same loop is
compiled with numba and calls MuJoCo's C ``mj_step`` directly (its address looked up with
:mod:`ctypes` in the library the bindings load, called through a small numba intrinsic on the
addresses of the very ``MjModel`` and ``MjData`` the bindings hold), so a control step of
``n_sub`` physics steps is one call from Python.

*Each formula once.* The circuit's rates are awk3's :func:`~softventricle.models.physics.awk3.hydraulic_rates_systole`
and :func:`~softventricle.models.physics.awk3.hydraulic_rates_diastole`, the E7 release offset
:func:`~softventricle.models.physics.awk3.release_offset` and the muscles' activation
:func:`~softventricle.models.physics.actuation.tcpa_muscle_activation`, compiled from their own
source by :func:`~softventricle.models.physics.kernel.jit_formula` as the batched kernel compiles
them. The Python loop stays as the reference (``RigidVentricle(..., loop="python")``, and the
path of the work books and ideal contacts); the two give the same state bit for bit (tested).

*What differs from the bindings' ``mujoco.mj_step``.* The bindings turn a MuJoCo *error*
(``mju_error``: in ``mj_step`` only an arena too small for the step's allocations; physics
instabilities are warnings, which :meth:`RigidVentricle.step` turns into a ``ValueError`` from
``MjData.warning`` on either loop) into a Python exception; a call from compiled code cannot, and
the process ends instead. The rigid models' arenas are sized by MuJoCo for their few
bodies, joints and limits, far above what a step allocates.

The compiled loop is cached on disk beside the batched kernel's, in a folder named after the
sources it compiles.
"""

from __future__ import annotations

import ctypes
import glob
import hashlib
import inspect
import os
import sys
from pathlib import Path

import mujoco
import numba
import numpy as np
from llvmlite import ir
from numba import types
from numba.extending import intrinsic

from softventricle.models.physics import actuation, awk3, kernel

__all__ = ["CoupledLoop", "available"]


def _load_mj_step() -> int | None:
    """The address of MuJoCo's C ``mj_step`` in the library the bindings load (None where it cannot be found)."""
    here = os.path.dirname(mujoco.__file__)
    names = sorted(glob.glob(os.path.join(here, "libmujoco*.so*")) + glob.glob(os.path.join(here, "libmujoco*.dylib"))
                   + glob.glob(os.path.join(here, "mujoco*.dll")))
    for path in names:
        try:
            lib = ctypes.CDLL(path)
        except OSError:
            continue
        return ctypes.cast(lib.mj_step, ctypes.c_void_p).value
    return None


_MJ_STEP = _load_mj_step()


def available() -> bool:
    """Whether the compiled loop can run here (MuJoCo's shared library found, the model's address readable)."""
    return _MJ_STEP is not None and hasattr(mujoco.MjModel, "_address")


def _source_hash() -> str:
    h = hashlib.sha256(kernel.formula_hash().encode())
    h.update(Path(inspect.getfile(sys.modules[__name__])).read_bytes())
    h.update(mujoco.__version__.encode())
    return h.hexdigest()[:16]


@intrinsic
def _call_mj_step(typingctx, fn, m_ptr, d_ptr):
    """Call ``void mj_step(const mjModel*, mjData*)`` at the address ``fn`` (integers all three).

    The address is an argument, not a global, so the compiled loop caches to disk; passing the
    ``ctypes`` function object instead would cost about 1.7 µs a call in numba's dispatcher.
    """
    sig = types.void(types.intp, types.intp, types.intp)

    def codegen(context, builder, signature, args):
        address, m, d = args
        void_p = ir.IntType(8).as_pointer()
        fn_type = ir.FunctionType(ir.VoidType(), [void_p, void_p])
        step = builder.inttoptr(address, fn_type.as_pointer())
        builder.call(step, [builder.inttoptr(m, void_p), builder.inttoptr(d, void_p)])
        return context.get_dummy_value()

    return sig, codegen


_root = kernel.cache_root()
CACHE_DIR: Path | None = None if _root is None else _root / f"rigid-{_source_hash()}"
"""Where the compiled loop is cached (None: compiled in memory in each process)."""

_rates_systole = kernel.jit_formula(awk3.hydraulic_rates_systole)
_rates_diastole = kernel.jit_formula(awk3.hydraulic_rates_diastole)
_release_offset = kernel.jit_formula(awk3.release_offset)
_activation = kernel.jit_formula(actuation.tcpa_muscle_activation)

with kernel._cache_dir(CACHE_DIR):

    @numba.njit(error_model="numpy", cache=CACHE_DIR is not None)
    def _coupled_steps(mj_step, m_ptr, d_ptr, n, M, qpos, qvel, qfrc, ctrl, acts, brake_q, iq, iv,
                       P, V, theta, t, dt, systole, x_off, t_rel, t_sw, tcpa, u, f, law, retract, speed, push):
        """``n`` coupled physics steps (the Python loop of ``RigidVentricle._run``, step for step).

        Returns the circuit's (P (mmHg), V (mL), θ) after them; MuJoCo's buffers (qpos, qvel,
        qfrc_applied, ctrl, the brake's target) are updated in place.
        """
        c = kernel._column(M, 0)
        V_rest = c.V_rest
        a_held = ctrl[acts[0]] if tcpa else 0.0
        for _ in range(n):
            q = qpos[iq]
            if systole:
                r = _rates_systole(P, V, q, c)
            elif x_off != 0.0 and t - t_sw < t_rel:  # inside the E7 release
                off, doff = _release_offset(x_off, t_rel, t - t_sw)
                r = _rates_diastole(P, V, q - off, qvel[iv] + doff, c)
            else:
                r = _rates_diastole(P, V, q, qvel[iv], c)
            dP, dV = r[0], r[1]
            if push != 0.0:
                qfrc[iv] = push * (V_rest - V)  # k_c·x_p: the wall relaxed by the fluid that has left
            if tcpa:
                a = _activation(theta, law[0], law[1], law[2], law[3], law[4], law[5], law[6])
                if a != a_held:
                    for j in acts:
                        ctrl[j] = a
                    a_held = a
                theta = u + (theta - u) * f
            elif retract:
                lock = brake_q[0] - speed
                brake_q[0] = lock if lock > 0.0 else 0.0
            _call_mj_step(mj_step, m_ptr, d_ptr)
            P += dt * dP
            V += dt * dV
            t += dt
        return P, V, theta


class CoupledLoop:
    """The compiled loop bound to one simulator's MuJoCo buffers and coefficients.

    Args:
        model, data: the simulator's ``MjModel`` and ``MjData`` (kept alive by the simulator).
        c: its circuit coefficients (:class:`~softventricle.models.physics.awk3.Coefficients`, one set).
        plate: (qpos address, dof address) of the plate joint.
        acts: the TCPA muscle actuators (empty for the SEA).
        brake_q: the SEA lock's target (a view of ``model.eq_data``'s row) or None.
        law: the TCPA activation law's seven coefficients
            (:func:`~softventricle.models.physics.actuation.tcpa_muscle_activation`) or None.
    """

    def __init__(self, model: mujoco.MjModel, data: mujoco.MjData, c, plate: tuple[int, int], acts: list[int],
                 brake_q: np.ndarray | None, law: tuple[float, ...] | None) -> None:
        if not available():
            raise ValueError("loop='compiled' needs MuJoCo's shared library beside its bindings; use loop='python'")
        self._m_ptr, self._d_ptr = int(model._address), int(data._address)
        self._M = np.ascontiguousarray([[float(getattr(c, name))] for name in kernel.FIELDS])
        self._qpos, self._qvel, self._qfrc, self._ctrl = data.qpos, data.qvel, data.qfrc_applied, data.ctrl
        self._acts = np.asarray(acts if acts else [0], dtype=np.int64)
        self._brake = brake_q if brake_q is not None else np.zeros(1)
        self._law = np.asarray(law if law is not None else (0.0,) * 7, dtype=float)
        self._iq, self._iv = int(plate[0]), int(plate[1])
        self._data = data  # the buffers above are views of it

    def run(self, n: int, P: float, V: float, theta: float, t: float, dt: float, systole: bool, x_off: float,
            t_rel: float, t_sw: float, tcpa: bool, u: float, f: float, retract: bool, speed: float,
            push: float) -> tuple[float, float, float]:
        """``n`` physics steps from the circuit state (P mmHg, V mL, θ) at time t (s); returns the new state."""
        return _coupled_steps(_MJ_STEP, self._m_ptr, self._d_ptr, n, self._M, self._qpos, self._qvel, self._qfrc,
                              self._ctrl, self._acts, self._brake, self._iq, self._iv, P, V, theta, t, dt, systole,
                              x_off, t_rel, t_sw, tcpa, u, f, self._law, retract, speed, push)
