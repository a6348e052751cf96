"""The P–V panel: the loop as it is traced, beside the rig's view, as a numpy image.

:class:`PVPanel` rasterises the axes once with matplotlib (Agg) and then draws the loop
(coloured by phase), optional P(t) and V(t) traces and a time / phase / P / V / Q read-out
into a numpy image, with no matplotlib figure per frame. The environments' ``render()`` of
the reduced backend shows it alone; :class:`~softventricle.envs.view.VentricleRenderer`
puts it beside the 3-D view.
"""

from __future__ import annotations

import math

import numpy as np

PHASES: tuple[str, ...] = ("IVC", "ejection", "IVR", "filling")
"""Phase labels of :func:`softventricle.models.physics.awk3.label_phases`, in cycle order."""

PHASE_COLORS: dict[str, tuple[int, int, int]] = {
    "IVC": (255, 127, 14),
    "ejection": (214, 39, 40),
    "IVR": (148, 103, 189),
    "filling": (31, 119, 180),
}
"""RGB colour of each phase on the loop and in the read-out (matplotlib's tab10)."""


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
