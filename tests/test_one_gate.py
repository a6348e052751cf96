"""One gate for every input (issue 17): what the table of refused inputs cannot show on its own.

The rows of :data:`softventricle.scripts.bad_inputs.REFUSED` check the message, the exit code
and that nothing is written (tests/test_bad_inputs.py). The tests here check the rest: that
a refusal comes before the work it should precede (the work is replaced by a function that
fails the test), that signals during the imports get one line, that extreme but legal input
gets a consistent answer, that good data with sensor noise is accepted, and that an
interrupted command leaves nothing behind.
"""

import json
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from softventricle.models.design import identify as ident
from softventricle.models.physics.parameters import get_preset, with_overrides
from softventricle.models.physics.simulate import simulate
from softventricle.scripts.bad_inputs import make_fixtures, snapshot
from softventricle.scripts.cli import main

DESIGN = ["design", "--preset", "tcpa", "--target-sv", "9", "--target-pmax", "37"]


def _forbid(monkeypatch, module, *names):
    def forbidden(*args, **kwargs):
        raise AssertionError("the work started before every input was checked")

    for name in names:
        monkeypatch.setattr(module, name, forbidden)


def _one_line(capsys, fragment: str) -> str:
    out, err = capsys.readouterr()
    assert err.startswith("error: ") and len(err.splitlines()) == 1 and fragment in err, err
    assert "Traceback" not in err and out == ""
    return err


# --------------------------------------------------------------------------- late refusal


@pytest.mark.parametrize(("uncertain", "fragment"), [
    (["k_c=abc"], "--uncertain k_c='abc' is malformed"),
    (["k_c=5%", "k_c=10%"], "--uncertain k_c is given twice (k_c=5%, k_c=10%)"),
    (["R2=3:1"], "--uncertain R2='3:1' is out of range: need LO < HI"),
    (["nope=5%"], "unknown parameter 'nope'"),
])
def test_design_checks_uncertain_before_the_search(uncertain, fragment, monkeypatch, capsys):
    """`design --uncertain k_c=abc` was refused after the whole search (25 s); twice, as `--set k_c`."""
    from softventricle.models.design import design

    _forbid(monkeypatch, design, "search")
    argv = DESIGN + [x for u in uncertain for x in ("--uncertain", u)]
    assert main(argv) == 2
    _one_line(capsys, fragment)


@pytest.mark.parametrize(("run", "fragment"), [
    ("run-corrupt", "step-0000025600.zip: not a complete checkpoint"),
    ("run-missing", "step-0000025600.zip: the checkpoint's file is missing"),
    ("run-latest", "latest.json: line 1: column 27: not JSON"),
])
def test_train_resume_checks_the_checkpoint_before_setting_up(run, fragment, tmp_path, monkeypatch, capsys):
    """`train --resume` with a corrupt or missing checkpoint was refused after 40 s of set-up."""
    from softventricle.controllers.rl import training

    make_fixtures([run], tmp_path)
    _forbid(monkeypatch, training, "training_pool", "make_vec_env")
    before = snapshot(tmp_path)
    assert main(["train", "--preset", "tcpa", "--algo", "ppo", "--out", str(tmp_path / run), "--resume"]) == 2
    _one_line(capsys, fragment)
    assert snapshot(tmp_path) == before


def test_train_checks_the_seed_before_writing_its_config(tmp_path, monkeypatch, capsys):
    """`train --seed -1` was refused by numpy after config.json was written."""
    from softventricle.controllers.rl import training

    _forbid(monkeypatch, training, "training_pool", "make_vec_env", "write_json")
    assert main(["train", "--preset", "tcpa", "--algo", "sac", "--seed", "-1", "--out", str(tmp_path / "r")]) == 2
    _one_line(capsys, "seed=-1 is out of range")
    assert list(tmp_path.iterdir()) == []


def test_fit_checks_its_parameters_and_file_before_fitting(tmp_path, monkeypatch, capsys):
    _forbid(monkeypatch, ident, "identify")
    make_fixtures(["one-second.csv", "p1e300.csv"], tmp_path)
    for name, fragment in (("one-second.csv", "needs the whole cycle (diastole for R3, R4, C2)"),
                           ("p1e300.csv", "1e+300 mmHg")):
        assert main(["fit", str(tmp_path / name), "--preset", "tcpa"]) == 2
        _one_line(capsys, fragment)


def test_the_samples_must_cover_the_phases_fitted():
    """A record of systole alone serves the systolic parameters; the diastolic ones need the cycle."""
    m = _noisy_trace(get_preset("tcpa"), 0.01, seed=1, samples=301)
    systole = ident.MeasuredTraces(*(x[m.t <= 9.0] for x in (m.t, m.P, m.Q_out, m.Q_in)))
    base = get_preset("tcpa")
    ident.check_coverage(systole, base, ident.SYSTOLIC)
    with pytest.raises(ValueError, match=r"needs the whole cycle \(diastole for R3, R4, C2\).*fit only R1,R2,C1,P_th"):
        ident.check_coverage(systole, base)
    gappy = ident.MeasuredTraces(*(x[(m.t < 10) | (m.t > 12)] for x in (m.t, m.P, m.Q_out, m.Q_in)))
    with pytest.raises(ValueError, match="jumps from 9.9 s to 12.1 s"):
        ident.check_coverage(gappy, base)


def test_design_connects_to_its_scheduler_before_the_search(monkeypatch, capsys):
    from softventricle.models.design import design

    _forbid(monkeypatch, design, "search")
    assert main(DESIGN + ["--scheduler", "nonsense"]) == 2
    _one_line(capsys, "scheduler='nonsense': cannot connect")


# --------------------------------------------------------------------------- wrong or foreign messages


@pytest.mark.parametrize("reader", ["isometric", "fit", "target loop", "evaluate targets", "env target"])
def test_a_binary_file_is_named_with_its_line(reader, tmp_path, capsys):
    """A binary file got `'utf-8' codec can't decode byte 0xc5...` with no file or line named."""
    make_fixtures(["binary.csv"], tmp_path)
    path = str(tmp_path / "binary.csv")
    if reader == "env target":
        import gymnasium as gym

        import softventricle.envs  # noqa: F401 - registers the ids

        with pytest.raises(ValueError, match=r"binary\.csv: line 1: byte 0x80 is not UTF-8 text"):
            gym.make("SoftVentricle/TCPA-v0", target=path)
        return
    argv = {"isometric": ["isometric", path], "fit": ["fit", path, "--preset", "tcpa"],
            "target loop": DESIGN + ["--target-loop", path],
            "evaluate targets": ["evaluate", "--preset", "tcpa", "--targets", path]}[reader]
    assert main(argv) == 2
    _one_line(capsys, f"{path}: line 1: byte 0x80 is not UTF-8 text")


def test_the_csv_reader_names_the_line_of_a_bad_byte_and_of_a_nul(tmp_path):
    from softventricle.models.datafiles import read_csv

    bad = tmp_path / "latin1.csv"
    bad.write_bytes("V,P\n60,5\n61,6\n62,7 mmHg \xb1 1\n".encode("latin-1"))
    with pytest.raises(ValueError, match=r"latin1\.csv: line 4: byte 0xb1 is not UTF-8 text"):
        read_csv(bad, ("V", "P"))
    nul = tmp_path / "nul.csv"
    nul.write_bytes(b"V,P\n60,5\n\x0061,6\n")
    with pytest.raises(ValueError, match=r"nul\.csv: line 3: NUL byte"):
        read_csv(nul, ("V", "P"))


def test_json_documents_are_named_with_their_line(tmp_path):
    from softventricle.controllers.rl import latest_checkpoint
    from softventricle.envs.targets import load_library

    make_fixtures(["run-latest"], tmp_path)
    with pytest.raises(ValueError, match=r"latest\.json: line 1: column 27: not JSON \(Expecting value\)"):
        latest_checkpoint(tmp_path / "run-latest")
    lib = tmp_path / "lib.json"
    lib.write_text('{"presets": {"tcpa": {"train": [{"name": "x"}]}}}')
    with pytest.raises(ValueError, match=r"lib\.json: not a target library: no key 'phase'"):
        load_library(lib)


def test_pwm_is_unknown_on_a_tcpa_under_its_own_name():
    """`--set PWM=128` on the TCPA named `duty`."""
    with pytest.raises(ValueError, match="unknown parameter 'PWM' for a TCPA preset") as err:
        with_overrides(get_preset("tcpa"), {"PWM": 128})
    assert "duty" not in str(err.value) and "PWM" not in str(err.value).split("valid: ")[1]


def test_an_infinite_prestrain_is_named(tmp_path, capsys):
    """`isometric --prestrain inf` blamed F_M0."""
    make_fixtures(["iso.csv"], tmp_path)
    assert main(["isometric", str(tmp_path / "iso.csv"), "--length", "0.1", "--prestrain", "inf"]) == 2
    err = _one_line(capsys, "prestrain=inf is out of range")
    assert "F_M0" not in err


def test_too_many_rows_are_named_as_rows_of_the_file(tmp_path, capsys):
    """`fit` on 10^6 rows said `samples=2000001 is out of range` when the user gave `--samples 10`."""
    make_fixtures(["million.csv"], tmp_path)
    assert main(["fit", str(tmp_path / "million.csv"), "--preset", "tcpa", "--samples", "10"]) == 2
    err = _one_line(capsys, "million.csv: 1000001 data rows: at most 100000")
    assert "samples" not in err


def test_hydraulics_with_wrong_keys_says_which(tmp_path, capsys):
    """`--hydraulics` with wrong keys ended with a KeyError repr (`('log_values')`)."""
    make_fixtures(["fit-keys.json"], tmp_path)
    assert main(DESIGN + ["--hydraulics", str(tmp_path / "fit-keys.json")]) == 2
    err = _one_line(capsys, "covariance_log must hold names, log_values and matrix (it has ['names'])")
    assert "('log_values')" not in err


@pytest.mark.parametrize(("kwargs", "fragment"), [
    ({"width": 64, "height": 64}, "height=64 is out of range: must be a whole number in [128, 1080]"),
    ({"width": 0}, "width=0 is out of range: must be a whole number in [64, 1920]"),
])
def test_render_sizes_are_checked_when_the_env_is_made(kwargs, fragment):
    """width=height=64 got MuJoCo's 'must be non-negative' at the first frame; width=0 matplotlib's."""
    from softventricle.envs.ventricle_env import VentricleEnv

    with pytest.raises(ValueError) as err:
        VentricleEnv(backend="reduced", render_mode="rgb_array", **kwargs)
    assert fragment in str(err.value)


def test_a_randomisation_that_is_not_a_number_is_named():
    """`randomize={'R2': 'lots'}` got 'could not convert string to float'."""
    from softventricle.envs.vector_env import VectorVentricleEnv
    from softventricle.envs.ventricle_env import VentricleEnv

    for make in (lambda: VentricleEnv(backend="reduced", randomize={"R2": "lots"}),
                 lambda: VectorVentricleEnv(num_envs=2, randomize={"R2": "lots"})):
        with pytest.raises(ValueError, match=r"randomize\['R2'\]='lots' is not a number"):
            make()


# --------------------------------------------------------------------------- tracebacks


def test_evaluate_refuses_a_negative_seed_in_one_line(capsys):
    """`evaluate --seed -1` printed a 24-line gymnasium.error.Error traceback."""
    assert main(["evaluate", "--preset", "tcpa", "--seed", "-1", "--controller", "open_loop", "--no-gap"]) == 2
    _one_line(capsys, "--seed=-1 is out of range")


@pytest.mark.parametrize(("signum", "code", "word"), [(signal.SIGINT, 130, "interrupted"),
                                                       (signal.SIGTERM, 143, "terminated")])
def test_a_signal_while_the_modules_load_is_one_line(signum, code, word, tmp_path):
    """A SIGINT during the imports printed a KeyboardInterrupt traceback; a SIGTERM killed with no line.

    The signal is sent by the process itself right after the console script's first
    instruction, so it lands during the imports on any machine.
    """
    child = ("import os, signal, sys\n"
             "sys.argv = ['ventricle', 'simulate', '--preset', 'tcpa']\n"
             "from softventricle.scripts.entry import stop_on_signals\n"
             "stop_on_signals()\n"
             f"os.kill(os.getpid(), {int(signum)})\n"
             "import softventricle.scripts.cli\n"
             "print('imported')\n")
    p = subprocess.run([sys.executable, "-c", child], capture_output=True, text=True, cwd=tmp_path, timeout=60)
    assert (p.returncode, p.stdout, p.stderr) == (code, "", f"ventricle simulate: {word}; no file written\n")


@pytest.mark.slow
@pytest.mark.parametrize("delay", [0.3, 0.8])
@pytest.mark.parametrize(("signum", "code", "word"), [(signal.SIGINT, 130, "interrupted"),
                                                       (signal.SIGTERM, 143, "terminated")])
def test_a_signal_to_the_console_script_at_any_moment_is_one_line(signum, code, word, delay, tmp_path):
    """The real console script, signalled while it loads or while it runs: the same one line either way."""
    script = [sys.executable, "-m", "softventricle.scripts.cli", "simulate", "--preset", "tcpa", "--backend", "rigid"]
    proc = subprocess.Popen(script, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=tmp_path)
    time.sleep(delay)
    proc.send_signal(signum)
    out, err = proc.communicate(timeout=120)
    assert proc.returncode == code and out == "" and err == f"ventricle simulate: {word}; no file written\n", err
    assert list(tmp_path.iterdir()) == []


# --------------------------------------------------------------------------- accepted garbage


@pytest.mark.parametrize("R1", [1e3, 1e308])
def test_an_outlet_that_opens_after_the_actuator_releases_makes_an_ejection(R1):
    """`--set R1=1e308` (and 1e3) reported t_ejection = 0 while SV = 6.0 mL and Q_out peaked at 5.9 mL/s.

    With R1·C1 far longer than systole the pressure follows the wall only once the diastolic
    circuit takes over: the outlet opens after t_sys. That is an ejection, and every sample
    with outflow is labelled so.
    """
    r = simulate(with_overrides(get_preset("tcpa"), {"R1": R1}))
    tr, m = r.trace, r.metrics
    out = tr.Q_out > 1e-9
    assert out.any() and np.all(tr.phase[out] == "ejection")
    ej = np.flatnonzero(tr.phase == "ejection")
    ejected = np.trapezoid(tr.Q_out, tr.t)
    assert tr.V[ej[0]] - tr.V[ej[-1]] == pytest.approx(ejected, rel=0.02)  # what left is the ejection's volume
    assert m["t_ejection"] > 2.0 and m["SV"] > 5.0
    assert {"IVC", "ejection", "IVR", "filling"} == set(tr.phase)


def test_the_reference_cycle_is_labelled_by_its_valves():
    tr = simulate(get_preset("tcpa")).trace
    assert {"IVC", "ejection", "IVR", "filling"} == set(tr.phase)
    assert np.all(tr.phase[tr.Q_out > 1e-9] == "ejection") and np.all(tr.phase[tr.Q_in > 1e-9] == "filling")


@pytest.mark.parametrize(("kind", "settings", "target"), [
    ("sea", {"R2_scale": 2, "R2": 3}, "R2"), ("sea", {"PWM": 128, "duty": 0.5}, "duty"),
    ("sea", {"EDV": 70, "x_ED": 0.01}, "x_ED"), ("tcpa", {"F_ext": 2, "EDV": 66}, "F_ext"),
])
def test_an_alias_and_its_parameter_cannot_both_be_set(kind, settings, target):
    """`--set R2_scale=2 --set R2=3` let the last one win, bypassing 'each name once'."""
    with pytest.raises(ValueError, match=f"both set {target}: give one of them"):
        with_overrides(get_preset(kind), settings)


def test_edv_is_resolved_after_the_settings_it_depends_on():
    """EDV sets the preload that gives that rest volume, whatever the order of the other settings."""
    a = with_overrides(get_preset("sea"), {"EDV": 58.0, "k_s": 4000.0})
    b = with_overrides(get_preset("sea"), {"k_s": 4000.0, "EDV": 58.0})
    assert a.get("x_ED") == b.get("x_ED")


@pytest.mark.parametrize(("argv", "fragment"), [
    (["sweep", "--preset", "tcpa", "--param", "I", "--set", "I=0.4", "--values", "0.45,0.42"],
     "--param I and --set I=0.4 both set I"),
    (["sweep", "--preset", "sea", "--param", "x_ED", "--set", "EDV=60", "--values", "0.015"],
     "--param x_ED and --set EDV=60 both set x_ED"),
])
def test_a_swept_parameter_cannot_also_be_set(argv, fragment, monkeypatch, capsys):
    """`sweep --param I --set I=0.4` silently overrode the --set."""
    from softventricle.scripts import cli

    _forbid(monkeypatch, cli, "simulate")
    assert main(argv) == 2
    _one_line(capsys, fragment)


# --------------------------------------------------------------------------- good data refused


def _noisy_trace(params, noise: float, seed: int, samples: int = 3001) -> ident.MeasuredTraces:
    """The reference solver's periodic cycle at ``samples`` times with seeded Gaussian noise of
    ``noise`` times each channel's peak on every channel, the flows not clipped."""
    t = np.linspace(0.0, params.protocol.t_cycle, samples)
    clean = ident.predicted(simulate(params, samples=samples).trace, t)
    rng = np.random.default_rng(seed)
    ch = {c: clean.channel(c) + noise * np.max(np.abs(clean.channel(c))) * rng.standard_normal(samples)
          for c in ident.CHANNELS}
    return ident.MeasuredTraces(t, ch["P"], ch["Q_out"], ch["Q_in"])


def test_flow_readings_slightly_below_zero_are_read_as_noise(tmp_path):
    """`fit` refused an outflow sensor reading −0.053 mL/s while the valve was shut."""
    m = _noisy_trace(get_preset("tcpa"), 0.01, seed=3)
    assert m.Q_out.min() < -0.05 and m.Q_in.min() < 0  # real sensors read below zero around zero flow
    path = tmp_path / "noisy.csv"
    ident.write_measured_csv(path, m)
    back = ident.read_measured_csv(path, 30.0)
    np.testing.assert_allclose(back.Q_out, m.Q_out, rtol=1e-9, atol=1e-12)
    # what no noise explains: a backward flow of 6 % of the range through a check valve
    floor = ident.FLOW_NOISE_FLOOR * max(m.Q_out.max(), m.Q_in.max())
    ident.write_measured_csv(path, ident.MeasuredTraces(m.t, m.P, np.where(np.arange(m.t.size) == 2000,
                                                                          -1.2 * floor, m.Q_out), m.Q_in))
    with pytest.raises(ValueError, match=r"noisy\.csv: line 2002: column Q_out: .* is below .* \(the noise floor"):
        ident.read_measured_csv(path, 30.0)


@pytest.mark.slow  # identification with the reference solver: hundreds of periodic solves
def test_fit_recovers_the_circulation_from_noisy_traces_with_negative_flows(tmp_path, capsys):
    """R1, R2, C1 and P_th within 5 % from a trace with 1 % Gaussian noise on every channel.

    The trace is the project's reference solver (``simulate``) at the true parameters plus
    seeded noise of 1 % of each channel's peak, the flows not clipped, so the shut valves'
    sensors read values below zero; it goes through ``ventricle fit`` as a CSV file.
    """
    base = get_preset("tcpa")
    rng = np.random.default_rng(17)
    truth = {n: base.get(n) * float(rng.uniform(0.8, 1.25)) for n in ident.FIT_NAMES}
    m = _noisy_trace(with_overrides(base, truth), 0.01, seed=17)
    assert m.Q_out.min() < 0 and m.Q_in.min() < 0
    path = tmp_path / "noisy.csv"
    ident.write_measured_csv(path, m)
    assert main(["fit", str(path), "--preset", "tcpa", "--json", "--samples", "50"]) == 0
    doc = json.loads(capsys.readouterr().out)
    for n in ident.SYSTOLIC:
        assert doc["parameters"][n]["value"] == pytest.approx(truth[n], rel=0.05), n


# --------------------------------------------------------------------------- files


def test_an_interrupted_fresh_training_leaves_no_run_folder(tmp_path, monkeypatch, capsys):
    """`train`, interrupted at 25 s, said 'no file written' and left config.json; now it says nothing is kept."""
    from softventricle.controllers.rl import training

    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(training, "training_pool", interrupted)
    out = tmp_path / "runs" / "first"
    assert main(["train", "--preset", "tcpa", "--algo", "ppo", "--out", str(out)]) == 130
    assert capsys.readouterr().err == (f"ventricle train: interrupted; nothing kept: the run had reached no "
                                       f"checkpoint, and what it wrote in {out} is removed\n")
    assert list(tmp_path.iterdir()) == []


def test_an_interrupted_resume_keeps_the_run_and_says_so(tmp_path, monkeypatch, capsys):
    from softventricle.controllers.rl import training

    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    make_fixtures(["run-missing"], tmp_path)
    monkeypatch.setattr(training, "check_checkpoint", lambda *a: None)
    monkeypatch.setattr(training, "training_pool", interrupted)
    before = snapshot(tmp_path)
    assert main(["train", "--preset", "tcpa", "--algo", "ppo", "--out", str(tmp_path / "run-missing"),
                 "--resume"]) == 130
    err = capsys.readouterr().err
    assert err.startswith(f"ventricle train: interrupted; kept: the run folder {tmp_path / 'run-missing'} at its "
                          "checkpoint of step 25,600 of 256,000 (checkpoints/, progress.csv, config.json); no "
                          "policy.zip written; continue with: ventricle train --preset tcpa --algo ppo --level cycle "
                          "--seed 0 --backend reduced --out "), err
    assert err.rstrip().endswith("--resume") and err.count("\n") == 1, err
    assert set(snapshot(tmp_path)) >= set(before)


def test_a_read_only_plot_is_refused_not_replaced(tmp_path, capsys):
    """`--plot` onto a read-only file replaced it with a 0644 file."""
    make_fixtures(["protected.png"], tmp_path)
    path = tmp_path / "protected.png"
    before = path.read_bytes()
    assert main(["simulate", "--preset", "tcpa", "--plot", str(path)]) == 2
    _one_line(capsys, "is a read-only file")
    assert path.read_bytes() == before and (path.stat().st_mode & 0o777) == 0o444


def test_a_replaced_output_keeps_its_permissions(tmp_path):
    from softventricle.models.datafiles import write_text_atomic

    path = tmp_path / "shared.json"
    path.write_text("{}")
    path.chmod(0o664)
    write_text_atomic(path, '{"a": 1}')
    assert path.read_text() == '{"a": 1}' and (path.stat().st_mode & 0o777) == 0o664


@pytest.mark.parametrize("command", ["figures", "demo"])
def test_an_interrupted_command_removes_the_directory_mkdir_made(command, tmp_path, monkeypatch, capsys):
    """`figures` interrupted with --mkdir left an empty directory (and the panels written so far)."""
    from softventricle.scripts import figures, plots

    def first_then_interrupted(out_dir, *args, **kwargs):
        (out_dir / "fig4b_sea_preload.png").write_bytes(b"a finished panel")
        raise KeyboardInterrupt

    def interrupted_plot(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(figures, "make_figures", first_then_interrupted)
    monkeypatch.setattr(plots, "plot_loops", interrupted_plot)
    out = tmp_path / "new" / "figs"
    assert main([command, "--out", str(out), "--mkdir"]) == 130
    assert capsys.readouterr().err == f"ventricle {command}: interrupted; no file written\n"
    assert list(tmp_path.iterdir()) == []


def test_a_failed_plot_into_an_existing_directory_keeps_what_was_there(tmp_path, monkeypatch, capsys):
    from softventricle.scripts import figures

    def fails(out_dir, *args, **kwargs):
        (out_dir / "new.png").write_bytes(b"x")
        raise ValueError("a panel failed")

    (tmp_path / "mine.txt").write_text("keep me")
    monkeypatch.setattr(figures, "make_figures", fails)
    assert main(["figures", "--out", str(tmp_path)]) == 2
    assert sorted(p.name for p in tmp_path.iterdir()) == ["mine.txt"]


def test_render_writes_no_progress_bar_into_a_redirected_stderr(tmp_path, capsys):
    """`render` wrote tqdm bars into a redirected stderr."""
    out = tmp_path / "x.gif"
    argv = ["render", "--preset", "tcpa", "--out", str(out), "--width", "64", "--height", "128", "--fps", "1",
            "--speed", "30"]
    assert main(argv) == 0
    captured = capsys.readouterr()
    assert captured.err == "" and captured.out.startswith(f"wrote {out}")


def test_a_missing_output_directory_is_worded_for_its_caller(tmp_path, capsys):
    """The library says how a caller allows the directory (mkdir=True); the CLI says --mkdir."""
    from softventricle.models.datafiles import MissingDirectoryError, check_output_path

    missing = tmp_path / "nowhere" / "loop.png"
    with pytest.raises(MissingDirectoryError, match=r"does not exist \(create it or pass mkdir=True\)"):
        check_output_path(missing, (".png",), name="plot")
    assert main(["simulate", "--preset", "tcpa", "--plot", str(missing)]) == 2
    line = _one_line(capsys, "does not exist (create it or pass --mkdir)")
    assert "mkdir=True" not in line and not (tmp_path / "nowhere").exists()
