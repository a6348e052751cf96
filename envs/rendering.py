"""Offscreen rendering of the rigid-body ventricle and its P-V loop.

The chamber, springs and muscles are drawn with the P-V loop beside them as it is traced.

Three objects, none of them inside the physics loop:

* :class:`PVPanel` rasterises the P-V axes once with matplotlib (Agg) and then draws the
  loop incrementally into a numpy image (no matplotlib per frame);
* :class:`VentricleRenderer` turns a :class:`~softventricle.models.rigid.RigidVentricle` state into an
  RGB frame (``render_mode="rgb_array"``): MuJoCo's offscreen renderer without shadows or
  reflections (llvmpipe draws shadows about 6x slower), plus decorations added to the scene
  (bellows rings, spring coils, TCPAs coloured by temperature, the end stop);
* :class:`VideoWriter` writes MP4 (H.264, yuv420p, plays in standard players) or GIF.

:func:`render_video` runs a periodic cycle to fix the axes and then renders N cycles.
Offscreen OpenGL needs ``MUJOCO_GL=egl`` (set by default here if unset) or ``osmesa``.
"""

from __future__ import annotations

import math
import os
import time
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")

import mujoco  # noqa: E402
import numpy as np  # noqa: E402

from softventricle.controllers.open_loop import PaperProtocol  # noqa: E402
from softventricle.models import mjcf  # noqa: E402
from softventricle.models.rigid import RigidVentricle, simulate_rigid  # noqa: E402

_COLD = np.array([0.20, 0.40, 0.95, 1.0], dtype=np.float32)
_HOT = np.array([0.95, 0.20, 0.10, 1.0], dtype=np.float32)


def temperature_rgba(level: float) -> np.ndarray:
    """Blue (cold, 0) to red (hot, 1) for a normalised thermal state."""
    t = min(1.0, max(0.0, float(level)))
    return (1.0 - t) * _COLD + t * _HOT


# --------------------------------------------------------------------------- P-V panel


class PVPanel:
    """A P-V diagram drawn incrementally into an RGB image.

    Args:
        width, height: panel size (pixels).
        v_range, p_range: axis limits (mL, mmHg).
        reference: optional (V, P) arrays drawn once in grey (e.g. the reduced-order loop).
        title: axes title.
    """

    def __init__(
        self,
        width: int,
        height: int,
        v_range: tuple[float, float],
        p_range: tuple[float, float],
        reference: tuple[np.ndarray, np.ndarray] | None = None,
        title: str = "P-V loop",
    ) -> None:
        import matplotlib

        matplotlib.use("Agg", force=False)
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure

        dpi = 100
        fig = Figure(figsize=(width / dpi, height / dpi), dpi=dpi)
        canvas = FigureCanvasAgg(fig)
        ax = fig.add_axes((0.17, 0.13, 0.78, 0.78))
        ax.set_xlim(*v_range)
        ax.set_ylim(*p_range)
        ax.set_xlabel("V (mL)")
        ax.set_ylabel("P (mmHg)")
        ax.set_title(title, fontsize=10)
        ax.grid(alpha=0.3)
        if reference is not None:
            ax.plot(reference[0], reference[1], color="0.6", lw=1.2, label="reduced-order")
            ax.plot([], [], color="tab:red", lw=2, label="rigid-body")
            ax.legend(loc="upper right", fontsize=8, frameon=False)
        canvas.draw()
        self.background = np.asarray(canvas.buffer_rgba())[..., :3].copy()
        self.height, self.width = self.background.shape[:2]
        # data -> pixel (origin top-left) from the axes transform
        (x0, y0), (x1, y1) = ax.transData.transform([(v_range[0], p_range[0]), (v_range[1], p_range[1])])
        self._ax = (
            v_range[0],
            p_range[0],
            (x1 - x0) / (v_range[1] - v_range[0]),
            (y1 - y0) / (p_range[1] - p_range[0]),
        )
        self._origin = (x0, y0)
        self.color = np.array([214, 39, 40], dtype=np.uint8)
        self.reset()

    def reset(self) -> None:
        """Clear the loop."""
        self.canvas = self.background.copy()
        self._last: tuple[float, float] | None = None

    def _pixel(self, V: np.ndarray, P: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        v0, p0, sx, sy = self._ax
        x = self._origin[0] + (np.asarray(V) - v0) * sx
        y = self.height - (self._origin[1] + (np.asarray(P) - p0) * sy)
        return x, y

    def add(self, V: np.ndarray | float, P: np.ndarray | float) -> None:
        """Append points (mL, mmHg) to the loop, joined by 2-pixel lines."""
        V = np.atleast_1d(np.asarray(V, dtype=float))
        P = np.atleast_1d(np.asarray(P, dtype=float))
        if self._last is not None:
            V = np.concatenate([[self._last[0]], V])
            P = np.concatenate([[self._last[1]], P])
        self._last = (float(V[-1]), float(P[-1]))
        x, y = self._pixel(V, P)
        if x.size == 1:
            xs, ys = x, y
        else:
            seg = np.maximum(1, np.ceil(np.hypot(np.diff(x), np.diff(y))).astype(int))
            idx = np.repeat(np.arange(seg.size), seg)
            frac = np.concatenate([np.arange(n) / n for n in seg])
            xs = x[idx] + frac * (x[idx + 1] - x[idx])
            ys = y[idx] + frac * (y[idx + 1] - y[idx])
            xs = np.append(xs, x[-1])
            ys = np.append(ys, y[-1])
        xi = np.clip(np.rint(xs).astype(int), 0, self.width - 2)
        yi = np.clip(np.rint(ys).astype(int), 0, self.height - 2)
        c = self.canvas
        c[yi, xi] = self.color
        c[yi + 1, xi] = self.color
        c[yi, xi + 1] = self.color

    def frame(self) -> np.ndarray:
        """The panel with a marker at the current point (a new array)."""
        out = self.canvas.copy()
        if self._last is not None:
            x, y = self._pixel(self._last[0], self._last[1])
            xi, yi = int(round(float(x))), int(round(float(y)))
            out[max(0, yi - 3) : yi + 4, max(0, xi - 3) : xi + 4] = (20, 20, 20)
        return out


# --------------------------------------------------------------------------- 3-D view


class VentricleRenderer:
    """RGB frames of a rigid-body ventricle (``render_mode="rgb_array"``).

    Args:
        sim: the simulator whose state is drawn.
        width, height: size of the 3-D view (pixels).
        panel: a :class:`PVPanel` to draw beside the view (its height is matched), or None.
        camera: a camera name of the model, or None for a free camera framing the set-up.
        shadows: draw shadows (off by default: about 6x slower on llvmpipe).

    Raises:
        ValueError: for a size larger than the model's offscreen buffer or not positive.
    """

    def __init__(
        self,
        sim: RigidVentricle,
        width: int = 480,
        height: int = 480,
        panel: PVPanel | None = None,
        camera: str | None = None,
        shadows: bool = False,
    ) -> None:
        m = sim.model
        if width < 16 or height < 16:
            raise ValueError(f"width={width}, height={height} are out of range: must be ≥ 16 pixels")
        if width > m.vis.global_.offwidth or height > m.vis.global_.offheight:
            raise ValueError(
                f"width={width}, height={height} exceed the offscreen buffer "
                f"{m.vis.global_.offwidth}x{m.vis.global_.offheight}"
            )
        self.sim = sim
        self.panel = panel
        self.renderer = mujoco.Renderer(m, height=height, width=width)
        scn = self.renderer.scene
        scn.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = shadows
        scn.flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = False
        scn.flags[mujoco.mjtRndFlag.mjRND_SKYBOX] = False
        self.option = mujoco.MjvOption()
        self.option.flags[mujoco.mjtVisFlag.mjVIS_TENDON] = False  # drawn below as coils / muscles
        if camera is None:
            cam = mujoco.MjvCamera()
            cam.type = mujoco.mjtCamera.mjCAMERA_FREE
            top = float(m.body(mjcf.FRAME).pos[2])
            bottom = -0.075 if sim.params.kind == "sea" else -0.035
            cam.lookat[:] = (0.0, 0.0, 0.5 * (top + bottom))
            cam.distance = 1.9 * (top - bottom) + 0.05
            cam.azimuth = 90.0 + 25.0
            cam.elevation = -12.0
            self.camera: mujoco.MjvCamera | str = cam
        else:
            m.camera(camera)  # raises KeyError for an unknown name
            self.camera = camera
        self._ids()

    def _ids(self) -> None:
        m, sim = self.sim.model, self.sim
        phi = sim.params.actuator.phi_M
        self._anchors = [m.site(mjcf.ANCHOR_SITE.format(i)).id for i in range(phi)]
        self._plate_sites = [m.site(mjcf.PLATE_SITE.format(i)).id for i in range(phi)]
        self._frame_z = float(m.body(mjcf.FRAME).pos[2]) - 0.003
        self._radius = mjcf.chamber_radius(sim.params)
        self._motor_body = m.body(mjcf.MOTOR_BODY).id if sim.params.kind == "sea" else -1

    def close(self) -> None:
        """Free the OpenGL context."""
        self.renderer.close()

    # ------------------------------------------------------------------ scene decorations

    def _add(self, gtype, size, pos, rgba, mat=None) -> mujoco.MjvGeom | None:
        scn = self.renderer.scene
        if scn.ngeom >= scn.maxgeom:
            return None
        g = scn.geoms[scn.ngeom]
        mujoco.mjv_initGeom(
            g,
            int(gtype),
            np.asarray(size, dtype=float),
            np.asarray(pos, dtype=float),
            np.eye(3).ravel() if mat is None else mat,
            np.asarray(rgba, dtype=np.float32),
        )
        scn.ngeom += 1
        return g

    def _line(self, a, b, width: float, rgba) -> None:
        g = self._add(mujoco.mjtGeom.mjGEOM_CAPSULE, [width, 0, 0], [0, 0, 0], rgba)
        if g is not None:
            mujoco.mjv_connector(
                g, int(mujoco.mjtGeom.mjGEOM_CAPSULE), width, np.asarray(a, float), np.asarray(b, float)
            )

    def _coil(self, a, b, radius: float, turns: int, rgba) -> None:
        a, b = np.asarray(a, float), np.asarray(b, float)
        n = 2 * turns
        pts = [
            a + (b - a) * (i / n) + (np.array([radius, 0, 0]) * (1 if i % 2 else -1) if 0 < i < n else 0)
            for i in range(n + 1)
        ]
        for p, q in zip(pts[:-1], pts[1:], strict=True):
            self._line(p, q, 0.0009, rgba)

    def _decorate(self) -> None:
        sim, d = self.sim, self.sim.data
        plate_z = float(d.xpos[sim.model.body(mjcf.PLATE_BODY).id][2]) + 0.002
        top = self._frame_z
        r = self._radius
        # the bellows: a translucent body coloured by pressure and a stack of rings
        level = min(1.0, max(0.0, sim.P / 60.0))
        body_rgba = np.array([0.55 + 0.4 * level, 0.6 - 0.3 * level, 0.75 - 0.5 * level, 0.55])
        half = max(1e-4, 0.5 * (top - plate_z))
        self._add(mujoco.mjtGeom.mjGEOM_CYLINDER, [r, half, 0], [0, 0, plate_z + half], body_rgba)
        rings = 7
        for i in range(1, rings):
            z = plate_z + (top - plate_z) * i / rings
            self._add(mujoco.mjtGeom.mjGEOM_CYLINDER, [r * 1.06, 0.0012, 0], [0, 0, z], (0.85, 0.85, 0.9, 1))
        # springs / muscles between the frame and the plate
        if sim.params.kind == "tcpa":
            rgba = temperature_rgba(sim.thermal_state)
            for ia, ib in zip(self._anchors, self._plate_sites, strict=True):
                self._coil(d.site_xpos[ia], d.site_xpos[ib], 0.0025, 9, rgba)
        else:
            for ia, ib in zip(self._anchors, self._plate_sites, strict=True):
                self._coil(d.site_xpos[ia], d.site_xpos[ib], 0.004, 6, (0.9, 0.75, 0.2, 1))
            motor_top = d.xpos[self._motor_body] + np.array([0, 0, 0.006])
            plate_bottom = np.array([0, 0, plate_z - 0.004])
            self._coil(motor_top, plate_bottom, 0.006, 5, (0.3, 0.8, 0.4, 1))

    # ------------------------------------------------------------------ frames

    def render(self) -> np.ndarray:
        """The current frame, (H, W [+ panel width], 3) uint8."""
        self.renderer.update_scene(self.sim.data, camera=self.camera, scene_option=self.option)
        self._decorate()
        view = self.renderer.render()
        if self.panel is None:
            return view
        pv = self.panel.frame()
        if pv.shape[0] != view.shape[0]:
            raise ValueError(f"panel height {pv.shape[0]} differs from the view height {view.shape[0]}")
        return np.concatenate([view, pv], axis=1)


# --------------------------------------------------------------------------- video


class VideoWriter:
    """MP4 (H.264, yuv420p) or GIF writer chosen by the file suffix.

    Raises:
        ValueError: for a suffix other than .mp4 or .gif, or fps ≤ 0.
    """

    def __init__(self, path: str | Path, fps: float = 30.0) -> None:
        import imageio.v2 as imageio

        self.path = Path(path)
        suffix = self.path.suffix.lower()
        if suffix not in (".mp4", ".gif"):
            raise ValueError(f"out={str(path)!r} has an unsupported suffix: use .mp4 or .gif")
        if not fps > 0:
            raise ValueError(f"fps={fps} is out of range: must be > 0")
        self.path.parent.mkdir(parents=True, exist_ok=True)
        if suffix == ".mp4":
            self._w = imageio.get_writer(
                self.path, fps=fps, codec="libx264", pixelformat="yuv420p", quality=7, macro_block_size=16
            )
        else:
            self._w = imageio.get_writer(self.path, mode="I", duration=1000.0 / fps, loop=0)
        self.frames = 0

    def write(self, frame: np.ndarray) -> None:
        """Append one RGB frame."""
        self._w.append_data(frame)
        self.frames += 1

    def close(self) -> None:
        """Finish the file."""
        self._w.close()

    def __enter__(self) -> VideoWriter:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def _limits(values: np.ndarray, pad: float = 0.08) -> tuple[float, float]:
    lo, hi = float(np.min(values)), float(np.max(values))
    span = max(hi - lo, 1e-6)
    return lo - pad * span, hi + pad * span


def render_video(
    params,
    out: str | Path,
    cycles: int = 1,
    mode: str = "two-way",
    width: int = 480,
    height: int = 480,
    fps: float = 30.0,
    speed: float = 5.0,
    progress: bool = True,
    reference: bool = True,
) -> dict:
    """Render ``cycles`` periodic cycles of the rigid-body model to ``out`` (.mp4 or .gif).

    The simulator is first run to its periodic state (which also fixes the P-V axes);
    frames are taken every ``speed/fps`` simulated seconds (``speed`` simulated seconds per
    video second). The frame is the 3-D view (width x height) with the P-V panel
    (height x height) beside it.

    Returns:
        ``{"path", "frames", "fps", "size": [H, W], "wall_s", "frames_per_cycle"}``.

    Raises:
        ValueError: for invalid arguments (before anything is rendered).
    """
    from tqdm import tqdm

    if isinstance(cycles, bool) or not isinstance(cycles, int) or cycles < 1:
        raise ValueError(f"cycles={cycles!r} is out of range: must be a whole number ≥ 1")
    if not (speed > 0 and math.isfinite(speed)):
        raise ValueError(f"speed={speed} is out of range: must be > 0")
    if not (fps > 0 and math.isfinite(fps)):
        raise ValueError(f"fps={fps} is out of range: must be > 0")
    if Path(out).suffix.lower() not in (".mp4", ".gif"):
        raise ValueError(f"out={str(out)!r} has an unsupported suffix: use .mp4 or .gif")
    result, sim, _rows = simulate_rigid(params, mode=mode, return_sim=True)
    ref = None
    tr = result.trace
    vr, pr = _limits(tr.V), _limits(tr.P)
    if reference:
        from softventricle.models.simulate import simulate

        red = simulate(params).trace
        ref = (red.V, red.P)
        vr, pr = _limits(np.concatenate([tr.V, red.V])), _limits(np.concatenate([tr.P, red.P]))
    panel = PVPanel(height, height, vr, pr, reference=ref, title=f"{params.preset.upper()} rigid-body ({mode})")
    view = VentricleRenderer(sim, width=width, height=height, panel=panel)
    protocol = PaperProtocol(params, sim.control_dt)
    n_cycle = protocol.steps_per_cycle
    per_cycle = max(1, round(sim.c.t_cycle * fps / speed))
    marks = [round(i * n_cycle / per_cycle) for i in range(per_cycle + 1)]
    t0 = time.perf_counter()
    total = cycles * per_cycle
    with VideoWriter(out, fps=fps) as writer:
        bar = tqdm(total=total, desc="render", unit="frame", disable=not progress)
        for _ in range(cycles):
            panel.reset()
            panel.add(sim.V, sim.P)
            for i in range(per_cycle):
                writer.write(view.render())
                Vs, Ps = [], []
                for _ in range(marks[i + 1] - marks[i]):
                    sim.step(protocol(sim.readouts()))
                    Vs.append(sim.V)
                    Ps.append(sim.P)
                if Vs:
                    panel.add(Vs, Ps)
                bar.update(1)
        bar.close()
    view.close()
    wall = time.perf_counter() - t0
    return {
        "path": str(out),
        "frames": total,
        "fps": fps,
        "size": [height, width + height],
        "wall_s": wall,
        "frames_per_cycle": per_cycle,
    }


def measure_render_fps(params, width: int = 480, height: int = 480, frames: int = 120, repeats: int = 3) -> float:
    """Frames per second of :meth:`VentricleRenderer.render` with the P-V panel.

    Median of ``repeats``, physics excluded; the model is stepped between frames as in a video.
    """
    sim = RigidVentricle(params)
    protocol = PaperProtocol(params, sim.control_dt)
    panel = PVPanel(height, height, (0.0, 80.0), (0.0, 60.0))
    view = VentricleRenderer(sim, width=width, height=height, panel=panel)
    view.render()  # warm up the GL context
    rates = []
    for _ in range(repeats):
        wall = 0.0
        for _ in range(frames):
            Vs, Ps = [], []
            for _ in range(17):  # 0.17 s of simulated time per frame, as a 30 fps video at 5x
                sim.step(protocol(sim.readouts()))
                Vs.append(sim.V)
                Ps.append(sim.P)
            t0 = time.perf_counter()
            panel.add(Vs, Ps)
            view.render()
            wall += time.perf_counter() - t0
        rates.append(frames / wall)
    view.close()
    return float(np.median(rates))
