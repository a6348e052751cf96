"""Offscreen rendering: the rig in the scene, the P-V panel, rgb_array frames, safe MP4/GIF output."""

from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "egl")

import argparse
import json
import math
import signal
import subprocess
import sys
import time
import weakref
from pathlib import Path

import imageio.v2 as imageio
import mujoco
import numpy as np
import pytest

from softventricle.controllers.open_loop import PaperProtocol
from softventricle.envs import scenery
from softventricle.envs import view as view_mod
from softventricle.envs.panel import PHASE_COLORS, PVPanel
from softventricle.envs.video import VideoWriter
from softventricle.envs.view import VentricleRenderer, temperature_rgba
from softventricle.models.physics import mjcf
from softventricle.models.physics.parameters import get_preset, with_overrides
from softventricle.models.physics.rigid import RigidVentricle, simulate_rigid
from softventricle.models.physics.simulate import simulate
from softventricle.scripts import render, render_bench
from softventricle.scripts.render import CycleFrames, render_video

SEA = get_preset("sea")
SEA_SPRINGS = with_overrides(SEA, {"phi_M": 2})
TCPA = get_preset("tcpa")


# --------------------------------------------------------------------------- panel


def test_pv_panel_draws_incrementally():
    panel = PVPanel(240, 240, (50.0, 70.0), (0.0, 40.0))
    blank = panel.frame()
    assert blank.shape == (240, 240, 3) and blank.dtype == np.uint8
    panel.add(60.0, 10.0)
    panel.add([62.0, 64.0], [20.0, 30.0])
    red = np.all(panel.canvas == panel.color, axis=-1)
    assert red.sum() > 20  # a line, not a dot
    panel.reset()
    assert np.array_equal(panel.canvas, panel.background)


def test_pv_panel_colours_segments_by_phase():
    panel = PVPanel(240, 240, (50.0, 70.0), (0.0, 40.0))
    panel.add([52.0, 52.0], [5.0, 30.0], ["IVC", "IVC"])
    panel.add([60.0], [30.0], "ejection")
    x0, y0, x1, y1 = panel.axes_box
    inside = panel.canvas[y0:y1, x0:x1]  # the legend outside the axes has every colour
    for phase in ("IVC", "ejection"):
        assert np.all(inside == PHASE_COLORS[phase], axis=-1).sum() > 20
    assert not np.all(inside == PHASE_COLORS["filling"], axis=-1).any()


# slow: the SEA and the loop-only panel (the TCPA panel with traces, the fullest, runs fast)
@pytest.mark.parametrize("params", [pytest.param(SEA, marks=pytest.mark.slow), TCPA], ids=["sea", "tcpa"])
@pytest.mark.parametrize("traces", [pytest.param(False, marks=pytest.mark.slow), True], ids=["loop", "traces"])
def test_legend_does_not_overlap_the_loops(params, traces):
    """The legend's box (matplotlib's window extent) holds no pixel of either loop's line."""
    red = simulate(params).trace
    rig = simulate_rigid(params, mode="one-way").trace
    V, P = np.concatenate([red.V, rig.V]), np.concatenate([red.P, rig.P])
    pad = 0.08 * np.ptp(V), 0.08 * np.ptp(P)
    panel = PVPanel(
        480,
        480,
        (V.min() - pad[0], V.max() + pad[0]),
        (P.min() - pad[1], P.max() + pad[1]),
        reference=(red.V, red.P),
        t_range=(0.0, 30.0) if traces else None,
    )
    x0, y0, x1, y1 = panel.legend_box
    for v, p in ((red.V, red.P), (rig.V, rig.P)):
        x, y = panel.pixels(v, p)
        inside = (x >= x0 - 2) & (x <= x1 + 2) & (y >= y0 - 2) & (y <= y1 + 2)
        assert not inside.any()
    ax0, ay0, ax1, ay1 = panel.axes_box
    assert y1 < ay0  # the legend sits above the axes, outside the data
    assert x1 - x0 > 100  # and it is there


def test_readout_shows_time_phase_and_values():
    panel = PVPanel(480, 480, (30.0, 70.0), (0.0, 60.0))
    before = panel.frame()
    panel.set_readout(4.5, "ejection", 38.2, 55.1, 2.3)
    after = panel.frame()
    changed = np.any(before != after, axis=-1)
    rows = np.flatnonzero(changed.any(axis=1))
    assert rows.size and rows.max() < panel.axes_box[1]  # text above the axes
    assert np.all(after == PHASE_COLORS["ejection"], axis=-1).sum() > 5  # the phase in its colour


def test_temperature_colour_runs_cold_to_hot():
    cold, hot = temperature_rgba(0.0), temperature_rgba(1.0)
    assert cold[2] > cold[0] and hot[0] > hot[2]
    assert np.array_equal(temperature_rgba(2.0), hot)


# --------------------------------------------------------------------------- the rig in the scene


@pytest.mark.parametrize("params", [SEA_SPRINGS, TCPA], ids=["sea", "tcpa"])
def test_scenery_is_visual_only(params):
    """Same bodies, joints, masses and trajectory with and without the scenery."""
    physics = mjcf.build_model(params)
    render, layout = scenery.build_render_model(params)
    scenery.check_same_mechanics(physics, render)
    assert mjcf.element_counts(render) == mjcf.element_counts(physics) == mjcf.expected_counts(params)
    n_phys = physics.ngeom
    added = [i for i in range(render.ngeom) if render.geom(i).name not in {physics.geom(j).name for j in range(n_phys)}]
    assert len(added) == render.ngeom - n_phys > 10
    for i in added:
        assert render.geom_contype[i] == render.geom_conaffinity[i] == 0
        assert render.geom_bodyid[i] == 0  # static, on the world body (which has no mass)
    d_phys, d_rend = mujoco.MjData(physics), mujoco.MjData(render)
    for d in (d_phys, d_rend):
        d.ctrl[:] = 0.5
        mujoco.mj_step(physics if d is d_phys else render, d, nstep=500)
    np.testing.assert_array_equal(d_phys.qpos, d_rend.qpos)
    np.testing.assert_array_equal(d_phys.qvel, d_rend.qvel)


def test_renderer_refuses_a_different_mechanism():
    sim = RigidVentricle(TCPA, config=mjcf.RigidConfig(collapse_fraction=0.5))
    with pytest.raises(ValueError, match="RigidConfig"):
        VentricleRenderer(sim, 64, 64)
    VentricleRenderer(sim, 64, 64, config=mjcf.RigidConfig(collapse_fraction=0.5)).close()


_PROTOCOLS: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def _drive(sim, steps):
    """Step ``sim`` by ``steps`` control steps under the paper's protocol (one protocol per simulator:
    the SEA's E7 release command is read once, at the end of systole)."""
    protocol = _PROTOCOLS.setdefault(sim, PaperProtocol(sim.params, sim.control_dt))
    for _ in range(steps):
        sim.step(protocol(sim.readouts()))


def _instants(params):
    """(simulator at the periodic end-diastole, control steps to end-systole)."""
    _, sim, _ = simulate_rigid(params, return_sim=True)
    return sim, PaperProtocol(params, sim.control_dt).k_sys


# slow row: the TCPA rig (the SEA's, with springs and motor, has more parts and runs fast)
@pytest.mark.parametrize("params", [SEA_SPRINGS, pytest.param(TCPA, marks=pytest.mark.slow)], ids=["sea", "tcpa"])
def test_rig_fills_its_half_and_the_plate_moves(params):
    """From the pixels: the rig's bounding box covers at least half of the 3-D view, and
    the plate's image moves up between end-diastole and end-systole."""
    sim, n_es = _instants(params)
    view = VentricleRenderer(sim, 240, 240)
    frames, plates = [], []
    for step in (0, n_es):
        _drive(sim, step)
        mask = view.rig_mask()
        ys, xs = np.nonzero(mask)
        box = (xs.max() - xs.min() + 1) * (ys.max() - ys.min() + 1)
        assert box >= 0.5 * mask.size
        assert mask.mean() > 0.2  # not a thin frame around empty space
        plate = view.plate_mask()
        assert plate.sum() > 50
        plates.append(np.nonzero(plate)[0].mean())
        frames.append(view.render())
    view.close()
    assert plates[0] - plates[1] >= 2.0  # image rows grow downwards: the plate rose
    assert np.abs(frames[0].astype(int) - frames[1]).max() > 50


@pytest.mark.parametrize("camera", scenery.CAMERAS)
def test_named_cameras(camera):
    sim = RigidVentricle(SEA_SPRINGS)
    view = VentricleRenderer(sim, 96, 96, camera=camera)
    assert view.rig_mask().mean() > 0.2
    view.close()
    with pytest.raises(ValueError, match="camera='top' is not valid"):
        VentricleRenderer(sim, 96, 96, camera="top")


def test_valves_and_end_stop_follow_the_state():
    """The valves drawn open are the passive valves' state (inlet while P < P_ref, outlet while
    P > P_th): the outlet opens in ejection, the inlet in filling, both are shut in IVR; the
    SEA stop blocks light up while the carriage sits on them."""
    result, sim, _ = simulate_rigid(SEA, return_sim=True)
    view = VentricleRenderer(sim, 64, 64)
    phases = result.trace.phase
    h = SEA.hydraulics
    seen = {}
    for i in range(len(phases) - 1):
        if i % 5 == 0:
            state = view.valves_open()
            assert state == (sim.P < h.P_ref, sim.P > h.P_th)
            seen.setdefault(phases[i], set()).add(state)
        _drive(sim, 1)
    assert (False, True) in seen["ejection"]
    assert (True, False) in seen["filling"]
    assert seen["IVR"] == {(False, False)}
    stops = [view.model.geom(n).id for n in scenery.END_STOP_BLOCKS]
    sim.reset()
    view._sync()
    assert not view.end_stop_hit()
    np.testing.assert_allclose(view.model.geom_rgba[stops], [view_mod._STOP_IDLE] * 2)
    _drive(sim, int(0.8 * PaperProtocol(SEA, sim.control_dt).k_sys))  # held at the end stop late in systole
    view._sync()
    assert view.end_stop_hit() and sim.motor_position == pytest.approx(SEA.actuator.x_stop, abs=1e-4)
    np.testing.assert_allclose(view.model.geom_rgba[stops], [view_mod._STOP_HIT] * 2)
    view.close()


def test_tcpa_coils_follow_temperature():
    sim = RigidVentricle(TCPA)
    view = VentricleRenderer(sim, 64, 64)
    cold = temperature_rgba(sim.thermal_state)
    _drive(sim, PaperProtocol(TCPA, sim.control_dt).k_sys)
    hot = temperature_rgba(sim.thermal_state)
    assert hot[0] > cold[0] + 0.3
    view._scene()
    scn = view.scene
    coils = [scn.geoms[i] for i in range(scn.ngeom) if scn.geoms[i].type == int(mujoco.mjtGeom.mjGEOM_MESH)]
    assert len(coils) == 1 + TCPA.actuator.phi_M  # the bellows and one coil per muscle
    assert sum(np.allclose(g.rgba, hot) for g in coils) == TCPA.actuator.phi_M
    view.close()


# slow row: the SEA (the TCPA's frames run fast)
@pytest.mark.parametrize("params", [pytest.param(SEA, marks=pytest.mark.slow), TCPA], ids=["sea", "tcpa"])
def test_rgb_array_frames(params):
    sim = RigidVentricle(params)
    panel = PVPanel(160, 160, (30.0, 70.0), (0.0, 60.0))
    view = VentricleRenderer(sim, width=160, height=160, panel=panel)
    a = view.render()
    b = view.render()
    assert a.shape == (160, 320, 3) and a.dtype == np.uint8
    assert np.array_equal(a, b)  # same state, same frame
    assert a[:, :160].std() > 5  # the scene is not blank
    _drive(sim, 300)  # 3 s: the plate moves, the view changes
    assert not np.array_equal(view.render()[:, :160], a[:, :160])
    bare = VentricleRenderer(sim, width=160, height=160).render()
    assert bare.shape == (160, 160, 3)
    view.close()


def test_renderer_rejects_oversized_frames():
    with pytest.raises(ValueError, match="width"):
        VentricleRenderer(RigidVentricle(TCPA), width=4000, height=480)


@pytest.mark.slow  # a whole cycle of frames
def test_last_frame_of_a_cycle_closes_the_loop():
    result, sim, _ = simulate_rigid(TCPA, return_sim=True)
    panel = PVPanel(160, 160, (50.0, 70.0), (-15.0, 40.0))
    view = VentricleRenderer(sim, 64, 64, panel=panel)
    frames = CycleFrames(sim, view, result.trace.phase, 12)
    start = (sim.V, sim.P)
    for _ in range(12):
        frames.step()
    assert sim.time % sim.c.t_cycle == pytest.approx(0.0, abs=1e-9) and panel.readout[0] == pytest.approx(sim.c.t_cycle)
    assert panel._last[:2] == pytest.approx(start, abs=1e-4)  # periodic: back where it started
    view.close()


# --------------------------------------------------------------------------- output


def test_render_video_mp4_reads_back(tmp_path):
    out = tmp_path / "tcpa.mp4"
    info = render_video(TCPA, out, cycles=1, fps=10.0, speed=10.0, progress=False)
    assert info["frames"] == 30 == info["frames_per_cycle"]
    reader = imageio.get_reader(out)
    frames = [f for f in reader]
    reader.close()
    assert len(frames) == 30
    assert frames[0].shape == (480, 960, 3)
    assert info["size"] == [480, 960]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["tcpa.mp4"]  # no partial file left


@pytest.mark.slow  # the GIF path through the CLI (the missing-directory test renders a GIF fast)
def test_render_cli_gif(tmp_path, capsys):
    from softventricle.scripts.rigid_cli import add_commands

    ap = argparse.ArgumentParser()
    add_commands(ap.add_subparsers(dest="cmd"))
    out = tmp_path / "sea.gif"
    argv = ["render", "--preset", "sea", "--out", str(out), "--width", "128", "--height", "128"]
    args = ap.parse_args(argv + ["--fps", "5", "--speed", "15", "--json", "--camera", "side"])
    assert args.handler(args) == 0
    info = json.loads(capsys.readouterr().out)
    assert info["frames"] == 10 and info["camera"] == "side"
    frames = imageio.mimread(out)
    assert len(frames) == 10 and frames[0].shape[:2] == (128, 256)


@pytest.mark.slow  # a video with traces (the traces panel itself is drawn fast in the legend test)
def test_traces_below_the_loop(tmp_path):
    info = render_video(SEA, tmp_path / "t.gif", width=240, height=240, fps=2, speed=30, traces=True, progress=False)
    frame = imageio.mimread(tmp_path / "t.gif")[-1][..., :3]
    panel = frame[:, 240:]
    assert info["frames"] == 2
    lower = panel[140:]  # the traces: P(t) and V(t) drawn in the phase colours
    assert sum(np.all(lower == c, axis=-1).sum() for c in PHASE_COLORS.values()) > 100
    with pytest.raises(ValueError, match="height=128 is too small"):
        PVPanel(128, 128, (0, 1), (0, 1), t_range=(0, 30))


@pytest.mark.parametrize(
    "bad",
    [{"out": "x.avi"}, {"cycles": 0}, {"cycles": 21}, {"speed": 0.0}, {"width": 4000}, {"height": 100}, {"fps": 500}],
)
def test_render_video_rejects_bad_arguments_before_simulating(tmp_path, monkeypatch, bad):
    def no_simulation(*args, **kwargs):
        raise AssertionError("simulated before the arguments were checked")

    monkeypatch.setattr(render, "simulate_rigid", no_simulation)
    kw = {"out": tmp_path / "x.mp4", "cycles": 1, "speed": 5.0, **bad}
    with pytest.raises(ValueError, match=next(iter(bad))):
        render_video(TCPA, kw.pop("out"), progress=False, **kw)


def test_missing_output_directory_is_an_error_unless_mkdir(tmp_path, monkeypatch, capsys):
    from softventricle.scripts.cli import main

    out = tmp_path / "new" / "dir" / "x.gif"
    assert main(["render", "--preset", "sea", "--out", str(out), "--width", "64", "--height", "128"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "does not exist" in err[0] and "--mkdir" in err[0]
    argv = ["render", "--preset", "sea", "--out", str(out), "--width", "64", "--height", "128", "--fps", "1"]
    assert main(argv + ["--speed", "30", "--mkdir", "--quiet"]) == 0
    assert out.is_file()


@pytest.mark.parametrize(
    ("argv", "fragment"),
    [
        (["--width", "4000"], "argument --width: width=4000 is out of range: must be a whole number in [64, 1920]"),
        (["--height", "abc"], "argument --height: height='abc' is not a whole number"),
        (["--cycles", "100"], "argument --cycles: cycles=100 is out of range: must be a whole number in [1, 20]"),
        (["--fps", "0"], "argument --fps: fps=0.0 is out of range"),
        (["--camera", "top"], "argument --camera: invalid choice"),
    ],
)
def test_render_cli_one_line_errors(tmp_path, capsys, argv, fragment):
    from softventricle.scripts.cli import main

    assert main(["render", "--out", str(tmp_path / "x.mp4"), *argv]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and fragment in err[0]


@pytest.mark.parametrize("suffix", [".mp4", ".gif"])
def test_video_writer_is_atomic(tmp_path, suffix):
    out = tmp_path / f"x{suffix}"
    frame = np.zeros((16, 16, 3), np.uint8)
    with pytest.raises(RuntimeError), VideoWriter(out, fps=5) as w:
        for _ in range(3):
            w.write(frame)
        assert not out.exists()
        raise RuntimeError("killed mid-video")
    assert list(tmp_path.iterdir()) == []
    with VideoWriter(out, fps=5) as w:
        w.write(frame)
    assert [p.name for p in tmp_path.iterdir()] == [out.name]
    assert len(imageio.mimread(out)) == 1


class _Stop(Exception):
    pass


def test_signal_during_a_frame_write_waits_for_the_frame(tmp_path, capfd):
    """SIGTERM landing while a frame is in the encoder's pipe (large frames keep the pipe full,
    so it nearly always does) is raised by its own handler at the frame boundary: the encoder
    gets no truncated frame (it printed corrupt-packet errors and imageio raised OSError)."""
    import threading

    def stop(signum, frame):
        raise _Stop

    previous = signal.signal(signal.SIGTERM, stop)
    timer = threading.Timer(0.3, os.kill, (os.getpid(), signal.SIGTERM))
    frame = np.random.default_rng(0).integers(0, 256, (480, 960, 3), dtype=np.uint8)
    try:
        with pytest.raises(_Stop), VideoWriter(tmp_path / "x.mp4", fps=30) as w:
            timer.start()
            for _ in range(100_000):
                w.write(frame)
    finally:
        timer.cancel()
        signal.signal(signal.SIGTERM, previous)
    assert w.frames > 0
    assert capfd.readouterr().err == ""
    assert list(tmp_path.iterdir()) == []


def test_video_writer_rejects_suffix(tmp_path):
    with pytest.raises(ValueError, match="suffix"):
        VideoWriter(tmp_path / "x.webm")


# slow row: SIGTERM (the same abort path as Ctrl-C, which runs fast)
@pytest.mark.parametrize(("sig", "code"), [pytest.param(signal.SIGTERM, 143, marks=pytest.mark.slow),
                                           (signal.SIGINT, 130)], ids=["TERM", "INT"])
def test_killed_render_leaves_no_file(tmp_path, sig, code):
    """`ventricle render` killed mid-video: exit 143 (TERM) or 130 (Ctrl-C), one line on
    stderr, and nothing at the output path (nor a partial file beside it)."""
    out = tmp_path / "killed.mp4"
    cmd = [sys.executable, "-m", "softventricle.scripts.cli", "render", "--preset", "sea", "--cycles", "5"]
    cmd += ["--out", str(out), "--width", "64", "--height", "128", "--quiet"]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 120
    while not any(p.name.endswith(".part.mp4") for p in tmp_path.iterdir()):  # frames are being written
        assert proc.poll() is None, proc.communicate()
        assert time.monotonic() < deadline
        time.sleep(0.05)
    time.sleep(0.3)
    proc.send_signal(sig)
    stdout, stderr = proc.communicate(timeout=60)
    assert proc.returncode == code, (stdout, stderr)
    assert len(stderr.strip().splitlines()) == 1 and "no file written" in stderr
    assert list(tmp_path.iterdir()) == []


@pytest.mark.slow
def test_stills_are_small_pngs(tmp_path):
    paths = render.render_stills(tmp_path / "img", mkdir=True)
    assert [p.name for p in paths] == [s[0] for s in render.STILLS]
    for p in paths:
        img = imageio.imread(p)
        assert img.shape == (480, 960, 3) and p.stat().st_size < 300_000


def test_committed_stills_show_what_the_code_draws():
    """docs/img's stills were drawn from the loops the code computes today: their manifest records
    those loops (rigid and reduced, both presets) and each PNG's digest; regenerate with
    `ventricle render --stills docs/img` when the physics changes."""
    import hashlib

    img = Path(__file__).resolve().parents[1] / "docs" / "img"
    manifest = json.loads((img / render.STILLS_MANIFEST).read_text())
    assert sorted(manifest["files"]) == sorted(s[0] for s in render.STILLS)
    for name, digest in manifest["files"].items():
        assert hashlib.sha256((img / name).read_bytes()).hexdigest() == digest, f"{name} is not the recorded still"
    for preset, loops in manifest["loops"].items():
        _, result, _, reduced = render._stills_cycle(preset, manifest["mode"])
        for backend, trace in (("rigid", result.trace), ("reduced", reduced)):
            rec = loops[backend]
            gap = _distance_to_loop(np.column_stack([rec["V"], rec["P"]]), np.column_stack([trace.V, trace.P]))
            assert gap.max() < 2e-3, f"{preset} {backend}: the stills show another loop ({gap.max():.4g} mL/mmHg off)"


def _distance_to_loop(points: np.ndarray, loop: np.ndarray) -> np.ndarray:
    """Each point's distance (in the P–V plane, mL and mmHg) to the closed polyline ``loop``.

    The stills show P–V loops, not times: a CPU's rounding moves the event-located SEA trace's
    samples in time (0.3 mmHg at a sampled point of its steep pressure rise, on another CPU
    than the one that drew the stills) while the loop itself stays within 1e-4 of the record.
    """
    a, b = loop, np.roll(loop, -1, axis=0)
    ab = b - a
    out = np.empty(len(points))
    for i, q in enumerate(points):
        t = np.clip(((q - a) * ab).sum(1) / np.maximum((ab * ab).sum(1), 1e-30), 0.0, 1.0)
        out[i] = np.hypot(*(a + t[:, None] * ab - q).T).min()
    return out


def test_render_rate_times_the_whole_video_frame_and_the_bare_render_beside_it(monkeypatch):
    """What `render_fps` times: every frame is the full 960x480 video frame (view and P-V panel),
    rendered once per timed frame, and MuJoCo's bare render of the same view beside it."""
    import mujoco

    full, bare = [], []
    real_full, real_bare = VentricleRenderer.render, mujoco.Renderer.render

    def spy_full(self):
        img = real_full(self)
        full.append(img.shape)
        return img

    def spy_bare(self, *a, **kw):
        img = real_bare(self, *a, **kw)
        bare.append(img.shape)
        return img

    monkeypatch.setattr(VentricleRenderer, "render", spy_full)
    monkeypatch.setattr(mujoco.Renderer, "render", spy_bare)
    r = render_bench.measure_render_fps(TCPA, 240, 240, frames=3, repeats=2)
    assert full == [(240, 480, 3)] * (1 + 3 * 2)  # one warm-up, then frames x repeats
    assert bare == [(240, 240, 3)] * (1 + 3 * 2)
    assert all(math.isfinite(r[k]) and r[k] > 0 for k in ("render_fps", "bare_render_fps", "render_cost_ratio"))


@pytest.mark.slow
def test_rigid_bench_reports_every_key():
    """The rigid-body half of `ventricle bench`: every key present, finite, and in the text."""
    from softventricle.scripts.rigid_cli import format_bench, run_rigid_bench

    r = run_rigid_bench(repeats=1, render_frames=3)
    for key in ("rigid_realtime_factor", "bare_mj_step_per_s", "bare_mj_step_nstep_per_s", "coupled_step_per_s",
                "bare_mj_step_trajectory_per_s", "coupling_overhead", "sea_realtime_factor", "render_fps",
                "bare_render_fps", "cycle_wall_s"):
        assert math.isfinite(r[key]) and r[key] > 0, key
    assert r["steps_per_cycle"] == 30_000 and r["render_size"] == [480, 960]
    assert set(r["goals"]) == {"coupling_overhead<=2", "rigid_cycle_vs_bare_mj_step<=1.35", "render_fps>=60"}
    # the overheads are ratios of the rates reported beside them, against the same trajectory and at rest
    assert r["coupling_overhead"] == pytest.approx(r["bare_mj_step_trajectory_per_s"] / r["coupled_step_per_s"])
    assert r["coupling_overhead_vs_rest"] == pytest.approx(r["bare_mj_step_per_s"] / r["coupled_step_per_s"])
    assert f"{r['render_fps']:.0f} frames/s" in format_bench(r)
