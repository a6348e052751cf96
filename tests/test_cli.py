"""The ``ventricle`` CLI: the JSON contract and one-line errors with exit code 2."""

import json
import subprocess
import sys

import pytest

from softventricle.models.physics.metrics import METRIC_UNITS
from softventricle.scripts.cli import main

METRICS = ["EDV", "ESV", "SV", "EF", "EDP", "ESP", "P_max", "stroke_work", "dPdt_max", "dPdt_min",
           "t_IVC", "t_ejection", "t_IVR", "t_filling", "closure_error"]


def run_json(capsys, argv):
    assert main(argv) == 0
    return json.loads(capsys.readouterr().out)


def test_simulate_json_contract(capsys):
    d = run_json(capsys, ["simulate", "--preset", "tcpa", "--json", "--trace"])
    assert d["preset"] == "tcpa"
    assert set(METRICS) <= set(d["metrics"]) and set(d["metrics"]) <= set(METRIC_UNITS)
    assert d["params"]["R1"] == {"value": 22.0, "unit": "mmHg·s/mL"}
    tr = d["trace"]
    n = len(tr["t"])
    assert all(len(tr[k]) == n for k in ("P", "V", "Q_in", "Q_out", "P_act", "P_recoil", "phase"))
    # the actuator's stroke, in m and as a strain of the muscle (Eq. 23)
    assert d["params"]["stroke"]["unit"] == "m" and 0.0 < d["params"]["stroke_strain"]["value"] < 0.34
    assert set(tr["phase"]) == {"IVC", "ejection", "IVR", "filling"}


def test_simulate_set_and_plot(capsys, tmp_path):
    png = tmp_path / "cycle.png"
    d = run_json(capsys, ["simulate", "--preset", "sea", "--set", "x_ED=0.02", "--set", "R2_scale=2",
                          "--json", "--plot", str(png)])
    assert d["params"]["x_ED"]["value"] == 0.02 and d["params"]["R2"]["value"] == pytest.approx(4.8)
    assert png.stat().st_size > 10_000


def test_sweep_json_is_a_list_per_value(capsys, tmp_path):
    d = run_json(capsys, ["sweep", "--preset", "sea", "--param", "x_ED", "--values", "0.015,0.02", "--json",
                          "--plot", str(tmp_path / "s.png"), "--quiet"])
    assert [x["sweep"]["value"] for x in d] == [0.015, 0.02]
    assert d[0]["metrics"]["SV"] > d[1]["metrics"]["SV"]


def test_sweep_batched_solver(capsys):
    d = run_json(capsys, ["sweep", "--preset", "tcpa", "--param", "I", "--values", "0.45,0.4", "--json",
                          "--solver", "batched", "--quiet"])
    assert d[0]["solver"] == "batched" and d[0]["metrics"]["SV"] > d[1]["metrics"]["SV"]


@pytest.mark.parametrize(("argv", "fragment"), [
    (["simulate", "--preset", "heart"], "preset='heart' is unknown"),
    (["simulate", "--preset", "sea", "--set", "R1=-2"], "R1=-2.0 is out of range: must be > 0"),
    (["simulate", "--preset", "sea", "--set", "duty=2"], "duty=2.0 is out of range: must be in [0.0, 1.0]"),
    (["simulate", "--preset", "tcpa", "--set", "F_ext=99"], "F_ext=99.0 is out of range"),
    (["simulate", "--preset", "tcpa", "--set", "tcpa_type=Q"], "tcpa_type='Q' is not a Table 1 TCPA type"),
    (["simulate", "--preset", "sea", "--set", "nope=1"], "unknown parameter 'nope'"),
    (["simulate", "--preset", "sea", "--set", "R1"], "is malformed: expected NAME=VALUE"),
    (["sweep", "--preset", "sea", "--param", "x_ED", "--values", ","], "--values ',' is malformed"),
    (["simulate"], "the following arguments are required: --preset"),
])
def test_bad_input_is_one_line_exit_2(capsys, argv, fragment):
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert fragment in err
    assert err.count("\n") == 1 and "Traceback" not in err


def test_console_script_exit_code_and_no_traceback():
    argv = [sys.executable, "-m", "softventricle.scripts.cli", "simulate", "--preset", "sea", "--set", "C1=0"]
    p = subprocess.run(argv, capture_output=True, text=True)
    assert p.returncode == 2
    assert p.stderr.startswith("error: C1=0.0 is out of range") and "Traceback" not in p.stderr


def _drawn_colours(png) -> int:
    """Distinct colours in a PNG: a blank or text-only figure has a handful, a drawn loop dozens."""
    import matplotlib.image

    img = (matplotlib.image.imread(png)[..., :3] * 255).astype(int)
    return len({tuple(p) for p in img.reshape(-1, 3)[::7]})


def test_a_figure_panel_draws_its_loops(tmp_path):
    """One panel of `ventricle figures` (Fig. 6d, three afterloads): a PNG with three loops."""
    import matplotlib.image
    import numpy as np

    from softventricle.scripts.figures import PANELS, make_figures

    panel = next(p for p in PANELS if p.name == "fig6d_tcpa_afterload")
    [png] = make_figures(tmp_path, progress=False, panels=(panel,), wk3=False)
    assert png == tmp_path / "fig6d_tcpa_afterload.png" and list(tmp_path.iterdir()) == [png]
    img = matplotlib.image.imread(png)[..., :3]
    assert img.shape[0] > 300 and img.shape[1] > 300
    # the three loops in their viridis colours (the legend's line samples alone are a few pixels)
    import matplotlib.pyplot as plt

    for colour in plt.cm.viridis(np.linspace(0.0, 0.85, len(panel.values)))[:, :3]:
        assert np.sum(np.all(np.abs(img - colour) < 0.02, axis=-1)) > 200
    assert _drawn_colours(png) > 20


@pytest.mark.slow
def test_every_figure_is_written(tmp_path):
    """All of `ventricle figures`: every panel of PANELS and Fig. 3c, each a drawn PNG."""
    from softventricle.scripts.figures import PANELS

    assert main(["figures", "--out", str(tmp_path / "f"), "--mkdir", "--quiet"]) == 0
    names = sorted(p.name for p in (tmp_path / "f").iterdir())
    assert names == sorted([f"{p.name}.png" for p in PANELS] + ["fig3c_wk3_vs_awk3.png"])
    assert all(_drawn_colours(tmp_path / "f" / n) > 20 for n in names)


def test_demo_writes_its_table_and_two_drawn_figures(tmp_path, capsys):
    assert main(["demo", "--out", str(tmp_path / "demo"), "--mkdir"]) == 0
    out = capsys.readouterr().out
    assert "TCPA baseline" in out and out.count("SEA x_ED=") == 3
    pngs = sorted((tmp_path / "demo").iterdir())
    assert [p.name for p in pngs] == ["sea_preload_sweep.png", "tcpa_baseline.png"]
    assert all(_drawn_colours(p) > 20 for p in pngs)


def test_simulate_rigid_backend_keeps_the_contract(capsys):
    d = run_json(capsys, ["simulate", "--preset", "tcpa", "--backend", "rigid", "--coupling", "one-way", "--json"])
    red = run_json(capsys, ["simulate", "--preset", "tcpa", "--json"])
    assert d["solver"] == "rigid-one-way"
    assert set(d["metrics"]) == set(red["metrics"])
    assert d["metrics"]["SV"] == pytest.approx(red["metrics"]["SV"], rel=0.015)


def test_atomic_outputs_get_the_permissions_of_a_plain_open(tmp_path):
    """mkstemp makes 0600 files; an output written through it must not stay private to its owner."""
    import os

    from softventricle.models.datafiles import write_text_atomic

    mask = os.umask(0o022)
    try:
        path = write_text_atomic(tmp_path / "x.json", "{}")
        plain = tmp_path / "y.json"
        plain.write_text("{}")
        assert (path.stat().st_mode & 0o777) == (plain.stat().st_mode & 0o777) == 0o644
    finally:
        os.umask(mask)


def test_every_help_text_reads_cleanly(capsys):
    """Each subcommand's --help exits 0 and shows no unformatted ``%%`` or ``%(``."""
    from softventricle.scripts.cli import build_parser

    commands = build_parser()._subparsers._group_actions[0].choices
    assert {"simulate", "bench", "render", "train", "evaluate", "isometric", "fit", "design"} <= set(commands)
    for name in commands:
        with pytest.raises(SystemExit) as done:
            main([name, "--help"])
        assert done.value.code == 0
        text = capsys.readouterr().out
        assert f"ventricle {name}" in text and "%%" not in text and "%(" not in text, name
