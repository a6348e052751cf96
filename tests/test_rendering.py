"""Offscreen rendering: P-V panel, rgb_array frames, MP4/GIF written and read back."""

from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "egl")

import argparse
import json

import imageio.v2 as imageio
import numpy as np
import pytest

from softventricle.controllers.open_loop import PaperProtocol
from softventricle.envs.rendering import PVPanel, VentricleRenderer, VideoWriter, render_video, temperature_rgba
from softventricle.models.parameters import get_preset
from softventricle.models.rigid import RigidVentricle

SEA = get_preset("sea")
TCPA = get_preset("tcpa")


def test_pv_panel_draws_incrementally():
    panel = PVPanel(240, 240, (50.0, 70.0), (0.0, 40.0))
    blank = panel.frame()
    assert blank.shape == (240, 240, 3) and blank.dtype == np.uint8
    panel.add(60.0, 10.0)
    panel.add([62.0, 64.0], [20.0, 30.0])
    drawn = panel.canvas
    red = np.all(drawn == panel.color, axis=-1)
    assert red.sum() > 20  # a line, not a dot
    panel.reset()
    assert np.array_equal(panel.canvas, panel.background)


def test_temperature_colour_runs_cold_to_hot():
    cold, hot = temperature_rgba(0.0), temperature_rgba(1.0)
    assert cold[2] > cold[0] and hot[0] > hot[2]
    assert np.array_equal(temperature_rgba(2.0), hot)


@pytest.mark.parametrize("params", [SEA, TCPA])
def test_rgb_array_frames(params):
    sim = RigidVentricle(params)
    panel = PVPanel(160, 160, (30.0, 70.0), (0.0, 60.0))
    view = VentricleRenderer(sim, width=160, height=160, panel=panel)
    a = view.render()
    b = view.render()
    assert a.shape == (160, 320, 3) and a.dtype == np.uint8
    assert np.array_equal(a, b)  # same state, same frame
    assert a[:, :160].std() > 5  # the scene is not blank
    protocol = PaperProtocol(params, sim.control_dt)
    for _ in range(300):  # 3 s: the plate moves and the view changes
        sim.step(protocol(sim.readouts()))
    assert not np.array_equal(view.render()[:, :160], a[:, :160])
    bare = VentricleRenderer(sim, width=160, height=160).render()
    assert bare.shape == (160, 160, 3)
    view.close()


def test_renderer_rejects_oversized_frames():
    with pytest.raises(ValueError, match="width"):
        VentricleRenderer(RigidVentricle(TCPA), width=4000, height=480)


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


def test_render_cli_gif(tmp_path, capsys):
    from softventricle.scripts.rigid_cli import add_commands

    ap = argparse.ArgumentParser()
    add_commands(ap.add_subparsers(dest="cmd"))
    out = tmp_path / "tcpa.gif"
    args = ap.parse_args(
        [
            "render",
            "--preset",
            "tcpa",
            "--out",
            str(out),
            "--width",
            "128",
            "--height",
            "128",
            "--fps",
            "5",
            "--speed",
            "15",
            "--json",
        ]
    )
    assert args.handler(args) == 0
    info = json.loads(capsys.readouterr().out)
    assert info["frames"] == 10
    frames = imageio.mimread(out)
    assert len(frames) == 10 and frames[0].shape[:2] == (128, 256)


@pytest.mark.parametrize("bad", [{"out": "x.avi"}, {"cycles": 0}, {"speed": 0.0}])
def test_render_video_rejects_bad_arguments(tmp_path, bad):
    kw = {"out": tmp_path / "x.mp4", "cycles": 1, "speed": 5.0, **bad}
    with pytest.raises(ValueError, match=next(iter(bad))):
        render_video(TCPA, kw.pop("out"), progress=False, **kw)


def test_video_writer_rejects_suffix(tmp_path):
    with pytest.raises(ValueError, match="suffix"):
        VideoWriter(tmp_path / "x.webm")


def test_bench_keys_and_render_rate():
    """The bench measures what it names; its speed goals are judged by `ventricle bench`, not here."""
    from softventricle.scripts.rigid_cli import format_bench, run_rigid_bench

    r = run_rigid_bench(repeats=1, render_frames=30)
    for key in ("rigid_realtime_factor", "bare_mj_step_per_s", "coupled_step_per_s", "coupling_overhead", "render_fps"):
        assert r[key] > 0
    assert r["coupled_step_per_s"] == pytest.approx(r["steps_per_cycle"] / r["cycle_wall_s"])
    assert r["coupling_overhead"] == pytest.approx(r["bare_mj_step_per_s"] / r["coupled_step_per_s"])
    assert "frames/s" in format_bench(r)
