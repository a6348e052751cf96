"""Offscreen rendering of the rigid-body ventricle and its P-V loop.

The rig as it is built (:mod:`softventricle.envs.scenery`) with the P-V loop beside it as
it is traced. Four objects, none of them inside the physics loop:

* :class:`PVPanel` rasterises the axes once with matplotlib (Agg) and then draws the loop
  (coloured by phase), optional P(t) and V(t) traces and a time / phase / P / V / Q
  read-out into a numpy image (no matplotlib figure per frame);
* :class:`VentricleRenderer` turns a :class:`~softventricle.models.physics.rigid.RigidVentricle`
  state into an RGB frame (``render_mode="rgb_array"``): the simulator's ``qpos`` is copied
  into a render model (the physics model plus visual-only scenery) and drawn by MuJoCo's
  offscreen renderer without shadows or reflections (llvmpipe draws shadows about 6x
  slower); what moves with the state is added to the scene per frame: the bellows' folds,
  helical springs and TCPAs (coloured by temperature), the check valves (open or closed)
  and the end stop (red while it is hit);
* :class:`VideoWriter` writes MP4 (H.264, yuv420p) or GIF to a temporary file beside the
  output and renames it when complete, so a failed or killed render leaves no file there;
* :class:`CycleFrames` steps the simulator from frame to frame and composes view and panel;
  :func:`render_video`, :func:`render_stills` and :func:`measure_render_fps` use it.

Offscreen OpenGL needs ``MUJOCO_GL=egl`` (set by default here if unset) or ``osmesa``.
"""

from __future__ import annotations

import contextlib
import math
import os
import secrets
import signal
import threading
import time
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")

import mujoco  # noqa: E402
import numpy as np  # noqa: E402

from softventricle.envs import scenery  # noqa: E402
from softventricle.models.datafiles import atomic_write, check_output_path  # noqa: E402
from softventricle.models.physics import awk3, mjcf  # noqa: E402
from softventricle.models.physics.protocols import PaperProtocol  # noqa: E402
from softventricle.models.physics.rigid import RigidVentricle, simulate_rigid  # noqa: E402

_COLD = np.array([0.20, 0.40, 0.95, 1.0], dtype=np.float32)
_HOT = np.array([0.95, 0.20, 0.10, 1.0], dtype=np.float32)

PHASES: tuple[str, ...] = ("IVC", "ejection", "IVR", "filling")
"""Phase labels of :func:`softventricle.models.physics.awk3.label_phases`, in cycle order."""

PHASE_COLORS: dict[str, tuple[int, int, int]] = {
    "IVC": (255, 127, 14),
    "ejection": (214, 39, 40),
    "IVR": (148, 103, 189),
    "filling": (31, 119, 180),
}
"""RGB colour of each phase on the loop and in the read-out (matplotlib's tab10)."""

LIMITS: dict[str, tuple[float, float, str]] = {
    "width": (64, 1920, "pixels"),
    "height": (128, 1080, "pixels"),
    "cycles": (1, 20, "cycles"),
    "fps": (1.0, 120.0, "frames per second"),
    "speed": (0.1, 600.0, "simulated seconds per video second"),
}
"""Valid ranges of the video options (inclusive). Width and height are those of the 3-D
view (the model's offscreen buffer is 1920x1080); the P-V panel adds ``height`` pixels of
width and needs at least 128 to hold its labels. ``cycles`` is capped so that a typing
slip cannot start an hour-long render."""

SUFFIXES: tuple[str, ...] = (".mp4", ".gif")


def check_option(name: str, value) -> None:
    """Raise ``ValueError`` naming ``name``, ``value`` and the range of :data:`LIMITS` unless it fits.

    ``width``, ``height`` and ``cycles`` must be whole numbers; MP4 frames need an even
    total size (yuv420p), so ``width`` and ``height`` must be even.
    """
    lo, hi, unit = LIMITS[name]
    whole = name in ("width", "height", "cycles")
    ok = isinstance(value, int | float) and not isinstance(value, bool) and math.isfinite(value)
    if whole:
        ok = ok and float(value).is_integer()
    if not (ok and lo <= value <= hi):
        kind = "a whole number" if whole else "a number"
        raise ValueError(f"{name}={value!r} is out of range: must be {kind} in [{lo:g}, {hi:g}] ({unit})")
    if name in ("width", "height") and int(value) % 2:
        raise ValueError(f"{name}={value!r} is not valid: must be even (H.264 video with yuv420p)")


def check_output(out: str | Path, mkdir: bool = False) -> Path:
    """The output path, checked: a .mp4 or .gif file in an existing, writable directory.

    With ``mkdir`` a missing directory is allowed (:func:`render_video` creates it just
    before writing); nothing is created here.

    Raises:
        ValueError: for another suffix, a directory as output, or a missing or read-only directory.
    """
    return check_output_path(out, SUFFIXES, mkdir, "out")


def check_stills_dir(out_dir: str | Path, mkdir: bool = False) -> Path:
    """The stills' directory, checked like :func:`check_output`'s (nothing is created)."""
    return check_output_path(out_dir, None, mkdir, "stills")


def temperature_rgba(level: float) -> np.ndarray:
    """Blue (cold, 0) to red (hot, 1) for a normalised thermal state."""
    t = min(1.0, max(0.0, float(level)))
    return (1.0 - t) * _COLD + t * _HOT


# --------------------------------------------------------------------------- text and lines


class _Text:
    """Monospaced text stamped into an RGB image from a glyph strip rasterised once.

    matplotlib's FreeType renders the printable ASCII characters once, at a size whose
    advance is a whole number of pixels; a line is then the concatenation of its cells
    (no FreeType call, no figure per frame).
    """

    _CHARS = "".join(chr(c) for c in range(32, 127))

    def __init__(self, size_pt: float, dpi: float = 100.0, family: str = "DejaVu Sans Mono") -> None:
        from matplotlib import font_manager
        from matplotlib.ft2font import FT2Font

        font = FT2Font(font_manager.findfont(family))
        font.set_size(size_pt, dpi)
        font.set_text("0", 0.0)
        advance = font.get_width_height()[0] / 64.0  # one monospaced cell at this size (px)
        self.cell = max(4, int(round(advance)))
        font.set_size(size_pt * self.cell / advance, dpi)  # a whole-pixel advance
        font.set_text(self._CHARS, 0.0)
        font.draw_glyphs_to_bitmap(antialiased=True)
        strip = np.asarray(font.get_image(), dtype=np.float32) / 255.0
        x_off = int(round(font.get_bitmap_offset()[0] / 64.0))
        self.descent = int(round(font.get_descent() / 64.0))
        pad = np.zeros((strip.shape[0], self.cell * len(self._CHARS) + self.cell), np.float32)
        pad[:, x_off : x_off + strip.shape[1]] = strip[:, : pad.shape[1] - x_off]
        self._cells = {c: pad[:, i * self.cell : (i + 1) * self.cell] for i, c in enumerate(self._CHARS)}
        self.line_px = int(round(size_pt * dpi / 72.0 * 1.35))

    def draw(self, img: np.ndarray, x: int, baseline: int, text: str, rgb=(20, 20, 20)) -> int:
        """Draw ``text`` with its baseline at row ``baseline`` from column ``x``; returns the end column."""
        blank = self._cells[" "]
        alpha = np.concatenate([self._cells.get(c, blank) for c in text], axis=1)
        h, w = alpha.shape
        top = baseline - (h - self.descent)
        y0, x0 = max(0, top), max(0, x)
        y1, x1 = min(img.shape[0], top + h), min(img.shape[1], x + w)
        if y1 > y0 and x1 > x0:
            a = alpha[y0 - top : y1 - top, x0 - x : x1 - x, None]
            region = img[y0:y1, x0:x1].astype(np.float32)
            img[y0:y1, x0:x1] = (region * (1.0 - a) + np.asarray(rgb, np.float32) * a).astype(np.uint8)
        return x + w


def _polyline(img: np.ndarray, x: np.ndarray, y: np.ndarray, colors: np.ndarray, clip) -> None:
    """Draw a 2-pixel polyline through pixel points (x, y); ``colors[i]`` colours segment i.

    ``clip`` = (x0, y0, x1, y1) keeps the line inside the axes.
    """
    if x.size == 1:
        xs, ys, cs = x, y, colors[:1]
    else:
        seg = np.maximum(1, np.ceil(np.hypot(np.diff(x), np.diff(y))).astype(int))
        idx = np.repeat(np.arange(seg.size), seg)
        frac = np.concatenate([np.arange(n) / n for n in seg])
        xs = np.append(x[idx] + frac * (x[idx + 1] - x[idx]), x[-1])
        ys = np.append(y[idx] + frac * (y[idx + 1] - y[idx]), y[-1])
        cs = np.concatenate([colors[idx], colors[-1:]])
    x0, y0, x1, y1 = clip
    xi = np.clip(np.rint(xs).astype(int), x0, x1 - 1)
    yi = np.clip(np.rint(ys).astype(int), y0, y1 - 1)
    img[yi, xi] = cs
    img[yi + 1, xi] = cs
    img[yi, xi + 1] = cs


def _dot(img: np.ndarray, x: float, y: float, rgb, radius: int = 5) -> None:
    """A filled disc with a dark rim at pixel (x, y)."""
    xi, yi = int(round(float(x))), int(round(float(y)))
    r = radius + 1
    y0, y1 = max(0, yi - r), min(img.shape[0], yi + r + 1)
    x0, x1 = max(0, xi - r), min(img.shape[1], xi + r + 1)
    if y1 <= y0 or x1 <= x0:
        return
    yy, xx = np.mgrid[y0:y1, x0:x1]
    d2 = (yy - yi) ** 2 + (xx - xi) ** 2
    img[y0:y1, x0:x1][d2 <= r * r] = (25, 25, 25)
    img[y0:y1, x0:x1][d2 <= radius * radius] = rgb


class _Map:
    """Data to image pixels (origin top-left) of one matplotlib axes, from its transform."""

    def __init__(self, ax, fig_height: int) -> None:
        (x0, y0), (x1, y1) = ax.transData.transform(
            [(ax.get_xlim()[0], ax.get_ylim()[0]), (ax.get_xlim()[1], ax.get_ylim()[1])]
        )
        self.lo = (ax.get_xlim()[0], ax.get_ylim()[0])
        self.scale = (
            (x1 - x0) / (ax.get_xlim()[1] - ax.get_xlim()[0]),
            (y1 - y0) / (ax.get_ylim()[1] - ax.get_ylim()[0]),
        )
        self.origin = (x0, y0)
        self.h = fig_height
        bb = ax.get_window_extent()
        self.box = (
            int(math.ceil(bb.x0)) + 1,
            int(math.ceil(fig_height - bb.y1)) + 1,
            int(math.floor(bb.x1)) - 1,
            int(math.floor(fig_height - bb.y0)) - 2,
        )

    def __call__(self, u, w) -> tuple[np.ndarray, np.ndarray]:
        x = self.origin[0] + (np.asarray(u, float) - self.lo[0]) * self.scale[0]
        y = self.h - (self.origin[1] + (np.asarray(w, float) - self.lo[1]) * self.scale[1])
        return x, y


# --------------------------------------------------------------------------- P-V panel


class PVPanel:
    """A P-V diagram (and optional P(t), V(t) traces) drawn incrementally into an RGB image.

    The legend sits above the axes, outside the data; a read-out line (time, phase, P, V,
    Q) sits between legend and axes. Segments are coloured by phase (:data:`PHASE_COLORS`);
    the current point is a disc of its phase's colour.

    Args:
        width, height: panel size (pixels).
        v_range, p_range: axis limits (mL, mmHg).
        reference: optional (V, P) arrays drawn once in grey (e.g. the reduced-order loop).
        title: title line.
        t_range: time-axis limits (s) of the P(t) and V(t) traces drawn below the loop;
            None for no traces.
    """

    def __init__(
        self,
        width: int,
        height: int,
        v_range: tuple[float, float],
        p_range: tuple[float, float],
        reference: tuple[np.ndarray, np.ndarray] | None = None,
        title: str = "P-V loop",
        t_range: tuple[float, float] | None = None,
    ) -> None:
        import matplotlib

        matplotlib.use("Agg", force=False)
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure
        from matplotlib.lines import Line2D

        dpi = 100
        fs = max(6.0, min(10.0, 8.0 * height / 480))
        fig = Figure(figsize=(width / dpi, height / dpi), dpi=dpi)
        canvas = FigureCanvasAgg(fig)
        line_h = fs * 1.45 / 72 * dpi / height  # one text line as a fraction of the height
        top = 1.0 - 0.3 * line_h
        fig.text(0.5, top, title, ha="center", va="top", fontsize=fs + 1)
        handles = [Line2D([], [], color=np.array(PHASE_COLORS[p]) / 255, lw=2.5, label=p) for p in PHASES]
        if reference is not None:
            handles.insert(0, Line2D([], [], color="0.6", lw=1.5, label="reduced-order"))
        legend_top = top - 1.2 * line_h
        legend = fig.legend(
            handles=handles,
            loc="upper center",
            bbox_to_anchor=(0.5, legend_top),
            ncol=len(handles),
            fontsize=fs - 1,
            frameon=False,
            handlelength=1.3,
            columnspacing=0.9,
            handletextpad=0.4,
        )
        readout_top = legend_top - 1.6 * line_h
        axes_top = readout_top - 2.3 * line_h
        left, right = 0.15, 0.96
        bottom = 0.085 + 0.4 * line_h
        if t_range is None:
            boxes = [(left, bottom, right - left, axes_top - bottom)]
        else:
            gap = 1.9 * line_h
            small = 0.2 * (axes_top - bottom - 2 * gap)  # each trace; the loop keeps the rest
            pv_bottom = bottom + 2 * small + 2 * gap - 0.3 * line_h
            if axes_top - pv_bottom < 3 * line_h:
                raise ValueError(f"height={height} is too small for the P-V panel with traces: use ≥ 240 pixels")
            boxes = [
                (left, pv_bottom, right - left, axes_top - pv_bottom),
                (left, bottom + small + 0.6 * line_h, right - left, small),
                (left, bottom, right - left, small),
            ]
        ax = fig.add_axes(boxes[0])
        ax.set_xlim(*v_range)
        ax.set_ylim(*p_range)
        ax.set_xlabel("V (mL)", fontsize=fs, labelpad=1)
        ax.set_ylabel("P (mmHg)", fontsize=fs, labelpad=2)
        ax.tick_params(labelsize=fs - 1)
        ax.grid(alpha=0.3)
        if reference is not None:
            ax.plot(reference[0], reference[1], color="0.6", lw=1.2)
        self._trace_axes = []
        if t_range is not None:
            for box, (lim, label) in zip(boxes[1:], ((p_range, "P (mmHg)"), (v_range, "V (mL)")), strict=True):
                tax = fig.add_axes(box)
                tax.set_xlim(*t_range)
                tax.set_ylim(*lim)
                tax.set_ylabel(label, fontsize=fs - 1, labelpad=2)
                tax.tick_params(labelsize=fs - 2)
                tax.grid(alpha=0.3)
                tax.locator_params(axis="y", nbins=3)
                self._trace_axes.append(tax)
            self._trace_axes[0].tick_params(labelbottom=False)
            self._trace_axes[1].set_xlabel("t (s)", fontsize=fs - 1, labelpad=1)
        canvas.draw()
        self.background = np.asarray(canvas.buffer_rgba())[..., :3].copy()
        self.height, self.width = self.background.shape[:2]
        self._pv = _Map(ax, self.height)
        self._traces = [_Map(a, self.height) for a in self._trace_axes]
        lb = legend.get_window_extent()
        self.legend_box = (lb.x0, self.height - lb.y1, lb.x1, self.height - lb.y0)
        """Legend bounding box in image pixels (x0, y0, x1, y1), origin top-left."""
        self.axes_box = self._pv.box
        """Inside of the P-V axes in image pixels (x0, y0, x1, y1), origin top-left."""
        self._text = _Text(fs)
        self._readout_y = int(round((1.0 - readout_top) * self.height)) + self._text.line_px - 2
        self._readout_x = int(0.03 * self.width)
        self.readout: tuple[float, str, float, float, float] | None = None
        self.color = np.array(PHASE_COLORS["ejection"], dtype=np.uint8)
        self.reset()

    def reset(self) -> None:
        """Clear the loop and the traces."""
        self.canvas = self.background.copy()
        self._last: tuple[float, float, float | None, str | None] | None = None

    def pixels(self, V, P) -> tuple[np.ndarray, np.ndarray]:
        """Image pixel coordinates (x, y; origin top-left) of P-V points (mL, mmHg)."""
        return self._pv(V, P)

    def add(self, V, P, phase=None, t=None) -> None:
        """Append points (mL, mmHg) to the loop and, with ``t`` (s), to the traces.

        ``phase`` is one label of :data:`PHASES` per point (or one for all; None draws in
        the ejection colour). Consecutive calls are joined.
        """
        V = np.atleast_1d(np.asarray(V, dtype=float))
        P = np.atleast_1d(np.asarray(P, dtype=float))
        if phase is None:
            cols = np.repeat(self.color[None], V.size, axis=0)
        else:
            labels = [phase] * V.size if isinstance(phase, str) else list(phase)
            cols = np.array([PHASE_COLORS[p] for p in labels], dtype=np.uint8)
        T = None if t is None or not self._traces else np.atleast_1d(np.asarray(t, dtype=float))
        last = self._last
        # segment j joins point j to j + 1 and takes the new point's colour
        seg_cols = cols if last is not None or len(cols) == 1 else cols[1:]
        if last is not None:
            V = np.concatenate([[last[0]], V])
            P = np.concatenate([[last[1]], P])
            if T is not None and last[2] is not None:
                T = np.concatenate([[last[2]], T])
        self._last = (
            float(V[-1]),
            float(P[-1]),
            None if T is None else float(T[-1]),
            None if phase is None else (phase if isinstance(phase, str) else list(phase)[-1]),
        )
        x, y = self._pv(V, P)
        _polyline(self.canvas, x, y, seg_cols, self._pv.box)
        if T is not None:
            n = T.size
            for m, values in zip(self._traces, (P[-n:], V[-n:]), strict=True):
                tx, ty = m(T, values)
                _polyline(self.canvas, tx, ty, seg_cols[-max(1, n - 1) :], m.box)

    def set_readout(self, t: float, phase: str, P: float, V: float, Q: float) -> None:
        """The values shown above the axes: cycle time (s), phase, P (mmHg), V (mL), valve flow Q (mL/s)."""
        self.readout = (float(t), str(phase), float(P), float(V), float(Q))

    def frame(self, out: np.ndarray | None = None) -> np.ndarray:
        """The panel with the current point and the read-out (a new array, or written into ``out``)."""
        if out is None:
            out = self.canvas.copy()
        else:
            np.copyto(out, self.canvas)
        if self._last is not None:
            rgb = PHASE_COLORS.get(self._last[3] or "", tuple(int(c) for c in self.color))
            x, y = self._pv(self._last[0], self._last[1])
            _dot(out, x, y, rgb)
            if self._last[2] is not None:
                for m, value in zip(self._traces, (self._last[1], self._last[0]), strict=True):
                    tx, ty = m(self._last[2], value)
                    _dot(out, tx, ty, rgb, radius=3)
        if self.readout is not None:
            t, phase, P, V, Q = self.readout
            txt = self._text
            x = txt.draw(out, self._readout_x, self._readout_y, f"t = {t:5.2f} s  ")
            txt.draw(out, x, self._readout_y, phase, PHASE_COLORS.get(phase, (20, 20, 20)))
            txt.draw(
                out,
                self._readout_x,
                self._readout_y + txt.line_px,
                f"P = {P:5.1f} mmHg  V = {V:5.1f} mL  Q = {Q:4.1f} mL/s",
            )
        return out


# --------------------------------------------------------------------------- 3-D view

_SILICONE = np.array([0.95, 0.93, 0.88, 1.0], dtype=np.float32)
_STOP_IDLE = np.array([0.55, 0.28, 0.25, 1.0], dtype=np.float32)
_STOP_HIT = np.array([1.0, 0.08, 0.04, 1.0], dtype=np.float32)
_OPEN = np.array([0.15, 0.75, 0.30, 1.0], dtype=np.float32)
_CLOSED = np.array([0.70, 0.12, 0.10, 1.0], dtype=np.float32)
_STEEL = np.array([0.55, 0.62, 0.72, 1.0], dtype=np.float32)
_GOLD = np.array([0.88, 0.72, 0.30, 1.0], dtype=np.float32)
_HIT_TOL = 1e-4  # within 0.1 mm of a travel limit counts as hitting it (m)
_GL_RGB, _GL_RGBA = 0x1907, 0x1908
_MOVING_GROUP = 1  # render-model geoms on moving bodies: drawn every frame, the rest is cached


class _Offscreen:
    """An EGL/OSMesa context with MuJoCo's render context and one scene.

    What :class:`mujoco.Renderer` does, plus rendering a crop of the view alone (an
    off-centre frustum) and reading colour with coverage (RGBA) and depth in one pass.
    """

    def __init__(self, model: mujoco.MjModel, width: int, height: int, max_geom: int = 2000) -> None:
        self.width, self.height = width, height
        self.gl = mujoco.GLContext(width, height)
        self.gl.make_current()
        self.con = mujoco.MjrContext(model, mujoco.mjtFontScale.mjFONTSCALE_150.value)
        mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN.value, self.con)
        self.scene = mujoco.MjvScene(model, maxgeom=max_geom)
        self.camera = mujoco.MjvCamera()
        self.camera.type = mujoco.mjtCamera.mjCAMERA_FIXED
        self.perturb = mujoco.MjvPerturb()

    def update(self, model, data, option, camera_id: int) -> None:
        """The scene of ``data`` from the model camera ``camera_id``."""
        self.camera.fixedcamid = camera_id
        mujoco.mjv_updateScene(model, data, option, self.perturb, self.camera, mujoco.mjtCatBit.mjCAT_ALL, self.scene)

    def draw(self, crop=None, rgba: bool = False, depth: bool = False):
        """Render and read back (colour, depth or None), rows top to bottom.

        ``crop`` = (x0, y0, x1, y1), a pixel box of the full view (origin top-left) to render
        alone, exactly as it appears in the full view. Colour is RGB, or RGBA whose alpha is
        the pixel's coverage (the clear colour is transparent black). Depth is OpenGL's
        window depth (0 near, 1 far: the background).
        """
        self.gl.make_current()
        W, H = self.width, self.height
        x0, y0, x1, y1 = (0, 0, W, H) if crop is None else crop
        if crop is not None:
            for cam in self.scene.camera:  # both eyes of MuJoCo's (mono) camera pair
                half_w = cam.frustum_width or 0.5 * W / H * (cam.frustum_top - cam.frustum_bottom)
                left = cam.frustum_center - half_w
                bottom, top = cam.frustum_bottom, cam.frustum_top
                l2 = left + 2 * half_w * x0 / W
                r2 = left + 2 * half_w * x1 / W
                cam.frustum_center = 0.5 * (l2 + r2)
                cam.frustum_width = 0.5 * (r2 - l2)
                cam.frustum_bottom = bottom + (top - bottom) * (H - y1) / H
                cam.frustum_top = bottom + (top - bottom) * (H - y0) / H
        rect = mujoco.MjrRect(0, 0, x1 - x0, y1 - y0)
        mujoco.mjr_render(rect, self.scene, self.con)
        self.con.readPixelFormat = _GL_RGBA if rgba else _GL_RGB
        colour = np.empty((y1 - y0, x1 - x0, 4 if rgba else 3), dtype=np.uint8)
        dbuf = np.empty((y1 - y0, x1 - x0), dtype=np.float32) if depth else None
        mujoco.mjr_readPixels(colour, dbuf, rect, self.con)
        return colour[::-1], None if dbuf is None else dbuf[::-1]

    def close(self) -> None:
        """Free the contexts (with this one current: GL object names are per context)."""
        if getattr(self, "gl", None) is not None:
            self.gl.make_current()
            self.con.free()
            self.gl.free()
            self.gl = None

    def __del__(self) -> None:
        try:
            self.close()
        except Exception:  # noqa: BLE001 - at interpreter exit EGL may be gone already
            pass


class VentricleRenderer:
    """RGB frames of a rigid-body ventricle (``render_mode="rgb_array"``).

    What does not move (backdrop, frame, reservoir, valve bodies...) is rendered once per
    valve and end-stop state and cached with its depth; each frame renders only the moving
    parts, in the box of the view they can reach, and composites them by depth and coverage
    (exact 4x-multisampled edges). Segmentation renders (:meth:`rig_mask`) draw everything.

    Args:
        sim: the simulator whose state is drawn.
        width, height: size of the 3-D view (pixels).
        panel: a :class:`PVPanel` to draw beside the view (its height is matched), or None.
        camera: one of :data:`softventricle.envs.scenery.CAMERAS` (None: ``"front"``).
        shadows: draw shadows (off by default: about 6x slower on llvmpipe; disables the cache).
        config: the ``RigidConfig`` the simulator was built with (None: the default).
        antialias: 4x multisampling (smooth edges).

    Raises:
        ValueError: for a size out of range, an unknown camera, or a render model whose
            mechanism differs from the simulator's.
    """

    def __init__(
        self,
        sim: RigidVentricle,
        width: int = 480,
        height: int = 480,
        panel: PVPanel | None = None,
        camera: str | None = None,
        shadows: bool = False,
        config: mjcf.RigidConfig | None = None,
        antialias: bool = True,
    ) -> None:
        for name, value in (("width", width), ("height", height)):
            hi = LIMITS[name][1]
            if not (isinstance(value, int) and 16 <= value <= hi):
                raise ValueError(f"{name}={value!r} is out of range: must be a whole number in [16, {hi}] (pixels)")
        camera = scenery.DEFAULT_CAMERA if camera is None else camera
        if camera not in scenery.CAMERAS:
            raise ValueError(f"camera={camera!r} is not valid; valid: {', '.join(scenery.CAMERAS)}")
        self.sim = sim
        self.panel = panel
        self.camera = camera
        self.width, self.height = width, height
        self.model, self.layout = scenery.build_render_model(sim.params, config, sim.dt)
        scenery.check_same_mechanics(sim.model, self.model)
        self.data = mujoco.MjData(self.model)
        self.model.vis.quality.offsamples = 4 if antialias else 0
        self._ids()
        self._gl = _Offscreen(self.model, width, height)
        scn = self._gl.scene
        scn.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = shadows
        scn.flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = False
        scn.flags[mujoco.mjtRndFlag.mjRND_SKYBOX] = False
        self._cache_ok = not shadows  # shadows of moving parts fall on static ones
        self.option = self._option(range(6))
        self._static_option = self._option(g for g in range(6) if g != _MOVING_GROUP)
        self._moving_option = self._option([_MOVING_GROUP])
        self._static: dict = {}

    @staticmethod
    def _option(groups) -> mujoco.MjvOption:
        opt = mujoco.MjvOption()
        opt.flags[mujoco.mjtVisFlag.mjVIS_TENDON] = False  # drawn as coils / muscles
        opt.sitegroup[:] = 0
        opt.geomgroup[:] = 0
        for g in groups:
            opt.geomgroup[g] = 1
        return opt

    @property
    def scene(self) -> mujoco.MjvScene:
        """The MuJoCo scene of the last render."""
        return self._gl.scene

    def _ids(self) -> None:
        m, sim = self.model, self.sim
        phi = sim.params.actuator.phi_M
        self._anchors = [m.site(mjcf.ANCHOR_SITE.format(i)).id for i in range(phi)]
        self._plate_sites = [m.site(mjcf.PLATE_SITE.format(i)).id for i in range(phi)]
        self._plate_body = m.body(mjcf.PLATE_BODY).id
        self._weight_body = m.body(mjcf.DEAD_WEIGHT).id
        self._weight_half = float(m.geom("dead_weight").size[2])
        self._floor = m.geom(scenery.FLOOR).id
        self._backdrop = [m.geom(n).id for n in scenery.BACKDROP]
        self._plate_geom = m.geom("plate_disc").id
        self._sea = sim.params.kind == "sea"
        self._motor_body = m.body(mjcf.MOTOR_BODY).id if self._sea else -1
        self._stops = [m.geom(n).id for n in scenery.END_STOP_BLOCKS] if self._sea else []
        self._loaded = sim.params.actuator.F_ext > 0
        self._meshes = {}
        for name in self.layout.mesh_length:
            k = m.mesh(name).id
            rot = np.empty(9)
            mujoco.mju_quat2Mat(rot, m.mesh_quat[k])
            self._meshes[name] = (2 * k, m.mesh_pos[k].copy(), rot.reshape(3, 3))
        world = 0
        for g in range(m.ngeom):  # geoms on moving bodies are redrawn every frame
            if m.geom_bodyid[g] != world and m.body_weldid[m.geom_bodyid[g]] != world:
                m.geom_group[g] = _MOVING_GROUP
        self._moving_geoms = np.flatnonzero(m.geom_group == _MOVING_GROUP)
        self._camera_id = m.camera(self.camera).id

    def close(self) -> None:
        """Free the OpenGL context."""
        self._gl.close()

    # ------------------------------------------------------------------ state

    def flows(self) -> tuple[bool, float]:
        """``(systole, Q)``: the circuit in use and the flow (mL/s) through the open valve.

        The valves are passive (:func:`softventricle.models.physics.awk3.valve_flows`): Q is the
        outflow while the outlet is open, else the inflow (0 with both shut).
        """
        sim = self.sim
        Q_in, Q_out = awk3.valve_flows(sim.P, sim.c, maximum=max)
        return bool(sim.systole), float(Q_out if Q_out > 0 else Q_in)

    def valves_open(self) -> tuple[bool, bool]:
        """``(inlet, outlet)``: which check valve passes flow now."""
        Q_in, Q_out = awk3.valve_flows(self.sim.P, self.sim.c, maximum=max)
        return Q_in > 0, Q_out > 0

    def end_stop_hit(self) -> bool:
        """Whether the end stop acts now: the SEA carriage at its stop blocks, the TCPA bellows collapsed."""
        if self._sea:
            return self.sim.motor_position >= self.layout.x_stop - _HIT_TOL
        return self.sim.plate_position >= self.layout.x_collapse - _HIT_TOL

    def _sync(self) -> None:
        m, d = self.model, self.data
        d.qpos[:] = self.sim.data.qpos
        mujoco.mj_kinematics(m, d)
        mujoco.mj_camlight(m, d)
        hit = self.end_stop_hit()
        for g in self._stops:
            m.geom_rgba[g] = _STOP_HIT if hit else _STOP_IDLE

    # ------------------------------------------------------------------ scene decorations

    def _add(self, gtype, size, pos, rgba, mat=None) -> mujoco.MjvGeom | None:
        scn = self._gl.scene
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
        g.segid = scn.ngeom  # drawn (and counted as the rig) in segmentation renders
        scn.ngeom += 1
        return g

    def _line(self, a, b, width: float, rgba, gtype=mujoco.mjtGeom.mjGEOM_CAPSULE) -> None:
        g = self._add(gtype, [width, 0, 0], [0, 0, 0], rgba)
        if g is not None:
            mujoco.mjv_connector(g, int(gtype), width, np.asarray(a, float), np.asarray(b, float))

    def _stretched(self, mesh: str, a, b, rgba, widen: float = 1.0) -> None:
        """Mesh ``mesh`` (built along z from 0 to its ``mesh_length``) stretched from point a to b."""
        a, b = np.asarray(a, float), np.asarray(b, float)
        axis = b - a
        length = float(np.linalg.norm(axis))
        if length < 1e-6:
            return
        w = axis / length
        u = np.cross(w, [1.0, 0.0, 0.0] if abs(w[0]) < 0.9 else [0.0, 1.0, 0.0])
        u /= np.linalg.norm(u)
        rot = np.column_stack([u, np.cross(w, u), w])  # maps z to the axis
        M = rot * np.array([widen, widen, length / self.layout.mesh_length[mesh]])
        mid, pos0, rot0 = self._meshes[mesh]  # MuJoCo re-centres mesh vertices: undo it
        g = self._add(mujoco.mjtGeom.mjGEOM_MESH, [0, 0, 0], a + M @ pos0, rgba, (M @ rot0).ravel())
        if g is not None:
            g.dataid = mid

    def _bellows(self, plate_z: float, hit: bool) -> None:
        """The convolutions between the plate's top face and the fixed cap, folding with the plate."""
        lay = self.layout
        rest_h = lay.mesh_length[scenery.BELLOWS_MESH]
        h = max(1e-4, lay.cap_z - plate_z)
        squeeze = min(1.0, max(0.0, 1.0 - h / rest_h))
        self._stretched(
            scenery.BELLOWS_MESH,
            (0, 0, plate_z),
            (0, 0, lay.cap_z),
            _STOP_HIT if hit else _SILICONE,
            widen=1.0 + 0.08 * squeeze,
        )  # the folds bulge out as they close

    def _valves(self, inlet: bool, outlet: bool) -> None:
        """The check valves' state bands, and a flow arrow over an open one."""
        lay = self.layout
        for centre, forward, open_ in ((lay.inlet, lay.flow_axis[0], inlet), (lay.outlet, lay.flow_axis[1], outlet)):
            c, f = np.asarray(centre, float), np.asarray(forward, float)
            rgba = _OPEN if open_ else _CLOSED
            self._line(c - 0.0025 * f, c + 0.0025 * f, 0.0052, rgba, mujoco.mjtGeom.mjGEOM_CYLINDER)
            if open_:
                start = c + np.array([0.0, 0.0, 0.0085]) - 0.008 * f
                g = self._add(mujoco.mjtGeom.mjGEOM_ARROW, [0.0018, 0.0018, 0.016], [0, 0, 0], _OPEN)
                if g is not None:
                    mujoco.mjv_connector(g, int(mujoco.mjtGeom.mjGEOM_ARROW), 0.0018, start, start + 0.016 * f)

    def _moving(self) -> None:
        """Everything that moves with the state (added to the scene per frame)."""
        sim, d, lay = self.sim, self.data, self.layout
        plate = d.xpos[self._plate_body]
        plate_z = float(plate[2]) + lay.plate_top
        self._bellows(plate_z, hit=not self._sea and self.end_stop_hit())
        coil = scenery.COIL_MESHES[1] if self._sea else scenery.COIL_MESHES[0]
        rgba = _GOLD if self._sea else temperature_rgba(sim.thermal_state)
        for ia, ib in zip(self._anchors, self._plate_sites, strict=True):
            a, b = d.site_xpos[ia], d.site_xpos[ib]
            self._stretched(coil, a, b, rgba)
        if self._sea:  # the series spring between its seats on the carriage and under the plate
            seat = lay.seat
            lo = d.xpos[self._motor_body] + np.array([0, 0, lay.carriage_top])
            hi = np.array([0.0, 0.0, float(plate[2]) - lay.plate_top])
            for p in (lo + [0, 0, 0.5 * seat], hi - [0, 0, 0.5 * seat]):
                self._add(mujoco.mjtGeom.mjGEOM_CYLINDER, [0.0075, 0.5 * seat, 0], p, (0.3, 0.31, 0.34, 1))
            self._stretched(scenery.COIL_MESHES[2], lo + [0, 0, seat], hi - [0, 0, seat], _STEEL)
        if self._loaded:
            w = d.xpos[self._weight_body]
            top = w + np.array([0, 0, self._weight_half])
            anchor = np.array([top[0], top[1], float(plate[2]) - lay.plate_top])
            self._line(anchor, top, 0.0007, (0.2, 0.2, 0.2, 1))

    def _decorate(self) -> None:
        """All per-frame additions to the scene (moving parts and valve states)."""
        self._moving()
        self._valves(*self.valves_open())

    # ------------------------------------------------------------------ frames

    def _scene(self) -> None:
        """The whole scene of the current state (segmentation and uncached renders)."""
        self._sync()
        self._gl.update(self.model, self.data, self.option, self._camera_id)
        self._decorate()

    def _static_view(self, key: tuple) -> tuple[np.ndarray, np.ndarray]:
        """The static parts for one (inlet, outlet, end stop) state: colour and depth, cached."""
        if key not in self._static:
            inlet, outlet, _hit = key
            self._gl.update(self.model, self.data, self._static_option, self._camera_id)
            self._valves(inlet, outlet)
            self._static[key] = self._gl.draw(depth=True)
        return self._static[key]

    def _crop(self) -> tuple[int, int, int, int]:
        """The pixel box (x0, y0, x1, y1; origin top-left) that holds the moving parts now.

        The bounding boxes of the geoms on moving bodies (the series spring lies between the
        carriage's and the plate's), and the column of the bellows and the coils (anchor
        circle plus coil radius) from the plate up to the frame, projected with the current
        camera (after ``_Offscreen.update``), plus a 2-pixel margin.
        """
        m, d = self.model, self.data
        moving = self._moving_geoms
        centres, radii = d.geom_xpos[moving], m.geom_rbound[moving]
        reach = 1.6 * self.layout.radius + 0.006
        z_plate = float(d.xpos[self._plate_body][2])
        corners = [self._box_corners(c, r) for c, r in zip(centres, radii, strict=True)]
        for z in (z_plate, self.layout.frame_z):
            corners.append(self._box_corners([0.0, 0.0, z], reach))
        xs, ys = self._project(np.concatenate(corners))
        W, H = self.width, self.height
        x0, x1 = int(max(0, np.floor(xs.min()) - 2)), int(min(W, np.ceil(xs.max()) + 2))
        y0, y1 = int(max(0, np.floor(ys.min()) - 2)), int(min(H, np.ceil(ys.max()) + 2))
        return (x0, y0, x1, y1) if x1 > x0 and y1 > y0 else (0, 0, W, H)

    _CUBE = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)], dtype=float)

    @classmethod
    def _box_corners(cls, centre, half: float) -> np.ndarray:
        return np.asarray(centre, float) + half * cls._CUBE

    def _project(self, pts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Pixel coordinates (origin top-left) of world points in the current camera."""
        cam = mujoco.mjv_averageCamera(*self._gl.scene.camera)  # the mono view between the two eyes
        fwd, up = np.asarray(cam.forward, float), np.asarray(cam.up, float)
        right = np.cross(fwd, up)
        rel = pts - np.asarray(cam.pos, float)
        depth = np.maximum(rel @ fwd, 1e-6)
        W, H = self.width, self.height
        half_h = 0.5 * (cam.frustum_top - cam.frustum_bottom)
        half_w = cam.frustum_width or half_h * W / H
        u = (rel @ right) * cam.frustum_near / depth - cam.frustum_center
        v = (rel @ up) * cam.frustum_near / depth - 0.5 * (cam.frustum_top + cam.frustum_bottom)
        return (u / half_w + 1) * 0.5 * W, (1 - v / half_h) * 0.5 * H

    def render_view(self, out: np.ndarray | None = None) -> np.ndarray:
        """The 3-D view alone, (H, W, 3) uint8 (written into ``out`` if given)."""
        self._sync()
        if not self._cache_ok:
            self._gl.update(self.model, self.data, self.option, self._camera_id)
            self._decorate()
            view = self._gl.draw()[0]
            if out is None:
                return view
            np.copyto(out, view)
            return out
        inlet, outlet = self.valves_open()
        rgb_s, depth_s = self._static_view((inlet, outlet, self.end_stop_hit()))
        self._gl.update(self.model, self.data, self._moving_option, self._camera_id)
        x0, y0, x1, y1 = box = self._crop()
        self._moving()
        rgba, depth = self._gl.draw(crop=box, rgba=True, depth=True)
        out = np.empty((self.height, self.width, 3), np.uint8) if out is None else out
        np.copyto(out, rgb_s)
        below = out[y0:y1, x0:x1]
        alpha = rgba[..., 3]
        # in front of the static parts, or a partly covered edge pixel over the background
        front = (alpha > 0) & ((depth <= depth_s[y0:y1, x0:x1]) | (depth >= 1.0))
        solid = front & (alpha == 255)
        below[solid] = rgba[..., :3][solid]
        edge = front & ~solid  # premultiplied colour over what lies behind: exact multisampled edges
        if edge.any():
            a = 255 - alpha[edge].astype(np.uint16)[:, None]
            mixed = rgba[..., :3][edge] + (a * below[edge] + 127) // 255
            below[edge] = np.minimum(mixed, 255).astype(np.uint8)
        return out

    def render(self) -> np.ndarray:
        """The current frame, (H, W [+ panel width], 3) uint8 (a new array)."""
        if self.panel is None:
            return self.render_view()
        if self.panel.height != self.height:
            raise ValueError(f"panel height {self.panel.height} differs from the view height {self.height}")
        frame = np.empty((self.height, self.width + self.panel.width, 3), np.uint8)
        self.render_view(out=frame[:, : self.width])
        self.panel.frame(out=frame[:, self.width :])
        return frame

    def _segments(self) -> tuple[np.ndarray, np.ndarray]:
        """(objid, objtype) of every pixel (-1 for the background), all parts drawn."""
        self._scene()
        scn = self._gl.scene
        scn.flags[mujoco.mjtRndFlag.mjRND_SEGMENT] = True
        scn.flags[mujoco.mjtRndFlag.mjRND_IDCOLOR] = True
        try:
            rgb = self._gl.draw()[0].astype(np.int64)
        finally:
            scn.flags[mujoco.mjtRndFlag.mjRND_SEGMENT] = False
            scn.flags[mujoco.mjtRndFlag.mjRND_IDCOLOR] = False
        seg = rgb[..., 0] + (rgb[..., 1] << 8) + (rgb[..., 2] << 16)  # segid + 1, 0 = background
        table = np.full((scn.ngeom + 1, 2), -1, dtype=np.int64)
        for i in range(scn.ngeom):
            g = scn.geoms[i]
            if g.segid >= 0:
                table[g.segid + 1] = (g.objid, g.objtype)
        ids = table[np.clip(seg, 0, scn.ngeom)]
        return ids[..., 0], ids[..., 1]

    def rig_mask(self) -> np.ndarray:
        """(H, W) bool: the view's pixels that show the rig (not the backdrop or the floor)."""
        objid, objtype = self._segments()
        backdrop = (objtype == int(mujoco.mjtObj.mjOBJ_GEOM)) & np.isin(objid, self._backdrop)
        return (objtype != -1) & ~backdrop

    def plate_mask(self) -> np.ndarray:
        """(H, W) bool: the view's pixels that show the plate (for checks of its motion)."""
        objid, objtype = self._segments()
        return (objtype == int(mujoco.mjtObj.mjOBJ_GEOM)) & (objid == self._plate_geom)


# --------------------------------------------------------------------------- video


_HELD_SIGNALS = (signal.SIGINT, signal.SIGTERM)


@contextlib.contextmanager
def _signals_held():
    """Hold Ctrl-C and SIGTERM until the block is done, then act on the first one as before.

    Only the main thread has signal handlers; elsewhere the block runs as it is.
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    caught: list[tuple[int, object]] = []
    previous = {}
    for signum in _HELD_SIGNALS:
        handler = signal.getsignal(signum)
        if handler is not None:  # None: installed outside Python, left alone
            previous[signum] = signal.signal(signum, lambda n, f: caught.append((n, f)))
    try:
        yield
    finally:
        for signum, handler in previous.items():
            signal.signal(signum, handler)
        if caught:
            signum, frame = caught[0]
            handler = previous[signum]
            if callable(handler):
                handler(signum, frame)
            elif handler == signal.SIG_DFL:
                signal.raise_signal(signum)


class VideoWriter:
    """MP4 (H.264, yuv420p) or GIF writer chosen by the file suffix, written atomically.

    Frames go to a hidden temporary file in the output's directory; :meth:`close` renames
    it to ``path`` once the file is complete. Leaving a ``with`` block by an exception
    (KeyboardInterrupt included) deletes the temporary file instead, so ``path`` is either
    the complete video or untouched.

    Raises:
        ValueError: for a suffix other than .mp4 or .gif, fps ≤ 0 or a missing directory.
    """

    def __init__(self, path: str | Path, fps: float = 30.0) -> None:
        import imageio.v2 as imageio

        self.path = check_output(path)
        if not (isinstance(fps, int | float) and math.isfinite(fps) and fps > 0):
            raise ValueError(f"fps={fps} is out of range: must be > 0")
        suffix = self.path.suffix.lower()
        # a hidden name beside the output (same file system: the final rename is atomic); the
        # writer creates it, so it gets the usual permissions
        self.partial = self.path.with_name(f".{self.path.name}.{os.getpid()}-{secrets.token_hex(4)}.part{suffix}")
        try:
            if suffix == ".mp4":
                self._w = imageio.get_writer(
                    self.partial, fps=fps, codec="libx264", pixelformat="yuv420p", quality=7, macro_block_size=2
                )
            else:
                self._w = imageio.get_writer(self.partial, mode="I", duration=1000.0 / fps, loop=0)
        except BaseException:
            self.partial.unlink(missing_ok=True)
            raise
        self.frames = 0
        self._done = False

    def write(self, frame: np.ndarray) -> None:
        """Append one RGB frame.

        A frame goes to the encoder whole: Ctrl-C or SIGTERM arriving during the write is
        held until it is done (else the encoder gets a truncated frame, prints its own errors
        and imageio turns the interrupt into an ``OSError``), then raised at the frame boundary.
        """
        with _signals_held():
            self._w.append_data(frame)
        self.frames += 1

    def close(self) -> None:
        """Finish the file and move it to ``path``."""
        if self._done:
            return
        self._done = True
        try:
            self._w.close()
            os.replace(self.partial, self.path)
        except BaseException:
            self.partial.unlink(missing_ok=True)
            raise

    def abort(self) -> None:
        """Stop writing and delete the temporary file; ``path`` is not touched."""
        if self._done:
            return
        self._done = True
        try:
            self._w.close()
        except Exception:  # noqa: BLE001 - the partial file is discarded either way
            pass
        finally:
            self.partial.unlink(missing_ok=True)

    def __enter__(self) -> VideoWriter:
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is None:
            self.close()
        else:
            self.abort()


def _limits(values: np.ndarray, pad: float = 0.08) -> tuple[float, float]:
    lo, hi = float(np.min(values)), float(np.max(values))
    span = max(hi - lo, 1e-6)
    return lo - pad * span, hi + pad * span


class CycleFrames:
    """Frames of periodic cycles, the paper's protocol driving the simulator between frames.

    It also feeds the panel.

    Args:
        sim: the simulator, at a cycle boundary.
        view: its renderer (with the panel to feed, or none).
        phases: the phase label of every trace sample of the periodic cycle
            (``CycleTrace.phase``; sample k is control step k of the cycle).
        frames_per_cycle: frames per cycle; frame i shows the state at the end of the
            i-th of as many equal stretches, so the last frame of a cycle shows the closed loop.
    """

    def __init__(self, sim: RigidVentricle, view: VentricleRenderer, phases, frames_per_cycle: int) -> None:
        self.sim, self.view, self.panel = sim, view, view.panel
        self.protocol = PaperProtocol(sim.params, sim.control_dt)
        self.n_cycle = self.protocol.steps_per_cycle
        self.phases = list(phases)
        self.per_cycle = int(frames_per_cycle)
        self.marks = [round(i * self.n_cycle / self.per_cycle) for i in range(self.per_cycle + 1)]
        self.i = 0

    def _phase(self, k: int) -> str:
        return self.phases[min(k, len(self.phases) - 1)]

    def advance(self) -> tuple[int, list]:
        """Physics only: step to the next frame's state; returns (frame in cycle, rows (k, P, V))."""
        i = self.i % self.per_cycle
        if i == 0:
            self._start = (self.sim.V, self.sim.P)
        rows: list = []
        sim, protocol = self.sim, self.protocol
        for k in range(self.marks[i] + 1, self.marks[i + 1] + 1):
            sim.step(protocol(sim.readouts()))
            rows.append((k, sim.P, sim.V))
        self.i += 1
        return i, rows

    def feed(self, i: int, rows: list) -> None:
        """Draw the path of :meth:`advance` into the panel and set its read-out."""
        sim, panel = self.sim, self.panel
        if panel is None:
            return
        if i == 0:
            panel.reset()
            panel.add(*self._start, self._phase(0), 0.0)
        k_end = self.marks[i + 1]
        dt = sim.control_dt
        if rows:
            ks = [r[0] for r in rows]
            panel.add([r[2] for r in rows], [r[1] for r in rows], [self._phase(k) for k in ks], [k * dt for k in ks])
        panel.set_readout(k_end * dt, self._phase(k_end), sim.P, sim.V, self.view.flows()[1])

    def step(self) -> None:
        """Advance to the next frame's state and feed the panel."""
        self.feed(*self.advance())

    def next(self) -> np.ndarray:
        """Step to the next frame and render it."""
        self.step()
        return self.view.render()


def _panel_for(params, result, mode: str, height: int, traces: bool, reference: bool) -> PVPanel:
    tr = result.trace
    vs, ps = [tr.V], [tr.P]
    ref = None
    if reference:
        from softventricle.models.physics.simulate import simulate

        red = simulate(params).trace
        ref = (red.V, red.P)
        vs.append(red.V)
        ps.append(red.P)
    t_range = (0.0, float(tr.t[-1])) if traces else None
    grid = f"floor squares {scenery.GRID_MM:g} mm"
    title = f"{params.preset.upper()} rigid-body ({mode}), φ_M = {params.actuator.phi_M}; {grid}"
    return PVPanel(height, height, _limits(np.concatenate(vs)), _limits(np.concatenate(ps)), ref, title, t_range)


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
    camera: str | None = None,
    traces: bool = False,
    mkdir: bool = False,
) -> dict:
    """Render ``cycles`` periodic cycles of the rigid-body model to ``out`` (.mp4 or .gif).

    Every argument is checked (:data:`LIMITS`, the suffix, the camera, the output
    directory) before anything is simulated. The simulator is then run to its periodic
    state (which also fixes the P-V axes); frames are taken every ``speed/fps`` simulated
    seconds (``speed`` simulated seconds per video second). The frame is the 3-D view
    (width x height) with the P-V panel (height x height) beside it. The file appears at
    ``out`` only when complete (see :class:`VideoWriter`).

    Returns:
        ``{"path", "frames", "fps", "size": [H, W], "wall_s", "frames_per_cycle", "camera"}``.

    Raises:
        ValueError: for invalid arguments (before anything is simulated or written).
    """
    from tqdm import tqdm

    for name, value in (("width", width), ("height", height), ("cycles", cycles), ("fps", fps), ("speed", speed)):
        check_option(name, value)
    camera = scenery.DEFAULT_CAMERA if camera is None else camera
    if camera not in scenery.CAMERAS:
        raise ValueError(f"camera={camera!r} is not valid; valid: {', '.join(scenery.CAMERAS)}")
    out = check_output(out, mkdir)
    result, sim, _rows = simulate_rigid(params, mode=mode, return_sim=True)
    panel = _panel_for(params, result, mode, height, traces, reference)
    view = VentricleRenderer(sim, width=width, height=height, panel=panel, camera=camera)
    per_cycle = max(1, round(sim.c.t_cycle * fps / speed))
    frames = CycleFrames(sim, view, result.trace.phase, per_cycle)
    t0 = time.perf_counter()
    total = cycles * per_cycle
    if mkdir:
        out.parent.mkdir(parents=True, exist_ok=True)
    try:
        with VideoWriter(out, fps=fps) as writer:
            bar = tqdm(total=total, desc="render", unit="frame", disable=not progress)
            try:
                for _ in range(total):
                    writer.write(frames.next())
                    bar.update(1)
            finally:
                bar.close()
    finally:
        view.close()
    wall = time.perf_counter() - t0
    return {
        "path": str(out),
        "frames": total,
        "fps": fps,
        "size": [height, width + height],
        "wall_s": wall,
        "frames_per_cycle": per_cycle,
        "camera": camera,
    }


STILLS: tuple[tuple[str, str, str, str], ...] = (
    ("tcpa_end_diastole.png", "tcpa", "end_diastole", "front"),
    ("tcpa_end_systole.png", "tcpa", "end_systole", "front"),
    ("sea_end_diastole.png", "sea", "end_diastole", "front"),
    ("sea_end_systole.png", "sea", "end_systole", "front"),
    ("sea_end_stop.png", "sea", "end_systole", "end_stop"),
)
"""The stills of :func:`render_stills`: (file, preset, instant, camera)."""

STILLS_SEA_PHI_M = 2
"""Parallel springs in the SEA stills (the preset has none; Fig. 4d uses up to four)."""

STILLS_MANIFEST = "stills.json"
"""The record :func:`render_stills` writes beside the stills: the loops they were drawn from and
each PNG's SHA-256, so that a test finds stills that no longer show what the code computes."""

LOOP_RECORD_SAMPLES = 100
"""Samples of each recorded loop (every 30th of the 3001 of a 10 ms cycle)."""


def _stills_cycle(preset: str, mode: str):
    """(params, rigid result, simulator at the end of the cycle, reduced trace) of one still's preset."""
    from softventricle.models.physics.parameters import get_preset, with_overrides
    from softventricle.models.physics.simulate import simulate

    params = get_preset(preset)
    if preset == "sea":
        params = with_overrides(params, {"phi_M": STILLS_SEA_PHI_M})
    result, sim, _ = simulate_rigid(params, mode=mode, return_sim=True)
    return params, result, sim, simulate(params).trace


def _loop_record(trace) -> dict[str, list[float]]:
    """A cycle's P (mmHg) and V (mL) at :data:`LOOP_RECORD_SAMPLES` evenly spaced samples, rounded."""
    idx = np.linspace(0, trace.t.size - 1, LOOP_RECORD_SAMPLES).round().astype(int)
    return {"P": np.round(trace.P[idx], 4).tolist(), "V": np.round(trace.V[idx], 4).tolist()}


def stills_loops(mode: str = "two-way") -> dict[str, dict[str, dict[str, list[float]]]]:
    """The loops the stills show, as :func:`render_stills` records them: ``{preset: {"rigid", "reduced"}}``."""
    out = {}
    for preset in ("tcpa", "sea"):
        _, result, _, reduced = _stills_cycle(preset, mode)
        out[preset] = {"rigid": _loop_record(result.trace), "reduced": _loop_record(reduced)}
    return out


def render_stills(
    out_dir: str | Path, width: int = 480, height: int = 480, mode: str = "two-way", mkdir: bool = False
) -> list[Path]:
    """Write the five PNG stills of :data:`STILLS` to ``out_dir``; returns their paths.

    End-diastole is the end of the periodic cycle (the loop closed), end-systole t = t_sys.
    The SEA stills use :data:`STILLS_SEA_PHI_M` parallel springs so that they show them.
    Each PNG is quantised to 256 colours (small files for the docs). All five are rendered
    before the first is written, each atomically: an interrupted run leaves none. Beside them
    :data:`STILLS_MANIFEST` records the loops drawn (:func:`stills_loops`) and each file's
    SHA-256 (the manifest is not among the returned paths).

    Raises:
        ValueError: for invalid sizes or a missing or read-only directory (missing is allowed
            with ``mkdir``).
    """
    import hashlib
    import json

    import imageio.v2 as imageio
    from PIL import Image

    check_option("width", width)
    check_option("height", height)
    out_dir = check_stills_dir(out_dir, mkdir)
    images = []
    loops = {}
    for preset in ("tcpa", "sea"):
        params, result, sim, reduced = _stills_cycle(preset, mode)
        loops[preset] = {"rigid": _loop_record(result.trace), "reduced": _loop_record(reduced)}
        panel = _panel_for(params, result, mode, height, traces=False, reference=True)
        start = sim.get_state()
        for name, kind, instant, camera in STILLS:
            if kind != preset:
                continue
            sim.set_state(start)
            view = VentricleRenderer(sim, width, height, panel=panel, camera=camera)
            protocol = PaperProtocol(params, sim.control_dt)
            frames = CycleFrames(sim, view, result.trace.phase, protocol.steps_per_cycle)
            stop = protocol.steps_per_cycle if instant == "end_diastole" else protocol.k_sys
            for _ in range(stop):
                frames.step()
            img = view.render()
            view.close()
            pal = Image.fromarray(img).quantize(colors=256, method=Image.Quantize.MEDIANCUT, dither=Image.Dither.NONE)
            images.append((out_dir / name, np.asarray(pal.convert("RGB"))))
    if mkdir:
        out_dir.mkdir(parents=True, exist_ok=True)
    digests = {}
    for path, img in images:
        with atomic_write(path) as tmp:
            imageio.imwrite(tmp, img, optimize=True)
        digests[path.name] = hashlib.sha256(path.read_bytes()).hexdigest()
    manifest = {"generator": f"ventricle render --stills {out_dir}" + (f" --coupling {mode}" if mode != "two-way"
                                                                         else ""),
                "mode": mode, "size": [height, width], "loops": loops, "files": digests}
    with atomic_write(out_dir / STILLS_MANIFEST) as tmp, open(tmp, "w") as fh:
        json.dump(manifest, fh, indent=1)
    return [path for path, _ in images]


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
