"""The rendering benchmark of ``ventricle bench``: the video path's frame rate beside MuJoCo's bare render."""

from __future__ import annotations

import time

import mujoco
import numpy as np

from softventricle.envs.panel import PVPanel
from softventricle.envs.view import VentricleRenderer
from softventricle.models.physics import awk3
from softventricle.models.physics.protocols import PaperProtocol
from softventricle.models.physics.rigid import RigidVentricle
from softventricle.scripts.render import CycleFrames


def measure_render_fps(
    params, width: int = 480, height: int = 480, frames: int = 120, repeats: int = 3, antialias: bool = True
) -> dict:
    """Frames per second of the video path (scenery, decorations, P-V panel with read-out).

    Each frame is what :func:`render_video` writes: the panel fed with the new samples,
    then :meth:`VentricleRenderer.render` (view + panel). Physics is excluded (stepped
    between frames, 180 frames per cycle as the default video). Also measures, side by
    side, MuJoCo's bare ``Renderer.render`` of the physics model at the same view size
    (no scenery, no decorations, no panel). Medians of ``repeats``.

    Returns:
        ``{"render_fps", "bare_render_fps", "render_cost_ratio"}`` (ratio = bare/full rate).
    """
    sim = RigidVentricle(params)
    panel = PVPanel(height, height, (0.0, 80.0), (0.0, 60.0), reference=(np.array([40.0, 60.0]), np.array([5.0, 40.0])))
    view = VentricleRenderer(sim, width=width, height=height, panel=panel, antialias=antialias)
    n = PaperProtocol(params, sim.control_dt).steps_per_cycle
    zeros = np.zeros(n + 1)
    labels = awk3.label_phases(np.arange(n + 1) * sim.control_dt, zeros, zeros, sim.c.t_sys)
    cyc = CycleFrames(sim, view, labels, 180)
    bare = mujoco.Renderer(sim.model, height=height, width=width)
    bare.scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = False
    bare.scene.flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = False
    view.render()  # warm up the GL contexts
    bare.update_scene(sim.data)
    bare.render()
    rates, bare_rates = [], []
    for _ in range(repeats):
        wall = wall_bare = 0.0
        for _ in range(frames):
            step = cyc.advance()  # physics, not timed
            t0 = time.perf_counter()
            cyc.feed(*step)
            view.render()
            t1 = time.perf_counter()
            bare.update_scene(sim.data)
            bare.render()
            wall += t1 - t0
            wall_bare += time.perf_counter() - t1
        rates.append(frames / wall)
        bare_rates.append(frames / wall_bare)
    view.close()
    bare.close()
    full, b = float(np.median(rates)), float(np.median(bare_rates))
    return {"render_fps": full, "bare_render_fps": b, "render_cost_ratio": b / full}
