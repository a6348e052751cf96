"""The rendering drivers: videos and stills of the rig over periodic cycles (``ventricle render``).

:class:`CycleFrames` steps a rigid-body simulator from frame to frame under the paper's protocol
and composes the 3-D view (:mod:`softventricle.envs.view`) and the P–V panel
(:mod:`softventricle.envs.panel`); :func:`render_video` writes them with
:class:`~softventricle.envs.video.VideoWriter`, :func:`render_stills` writes the five PNG stills
of docs/rigid.md and their manifest (the loops they show, for a test that finds stale stills).
"""

from __future__ import annotations

import contextlib
import time
from pathlib import Path

import numpy as np

from softventricle.envs import scenery
from softventricle.envs.panel import PVPanel
from softventricle.envs.video import VideoWriter, check_option, check_output
from softventricle.envs.view import VentricleRenderer
from softventricle.models.datafiles import atomic_write, check_output_path
from softventricle.models.physics.protocols import PaperProtocol
from softventricle.models.physics.rigid import RigidVentricle, simulate_rigid


def check_stills_dir(out_dir: str | Path, mkdir: bool = False) -> Path:
    """The stills' directory, checked like :func:`check_output`'s (nothing is created)."""
    return check_output_path(out_dir, None, mkdir, "stills")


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
    except BaseException:
        # what is in flight (an interrupt, an error) is what the caller sees, not a failure to
        # free the GL context after it
        with contextlib.suppress(Exception):
            view.close()
        raise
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
