"""A design search at scale: its refusals come first, in the CLI's words; its progress, its cluster, its signals.

The models speak no CLI (issue 17): the library names its parameters and scripts/ words a
refusal with the option, which a scan of the models' raised messages holds to.
"""

import ast
import json
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from softventricle.models.design import design as D
from softventricle.models.design import scaleout
from softventricle.scripts import design_cli
from softventricle.scripts.cli import main
from softventricle.scripts.design_args import Progress, as_option

ROOT = Path(__file__).resolve().parents[1]
DESIGN = ["design", "--preset", "tcpa", "--target-sv", "9", "--target-pmax", "37"]

NOT_YET: set[str] = set()
"""Modules whose option wording is still to be moved to scripts/ (none left)."""


def _option_literals(path: Path):
    """(line, text) of every string constant with an ``--option`` in a ``raise`` statement of ``path``."""
    tree = ast.parse(path.read_text(encoding="utf-8"), str(path))
    for node in ast.walk(tree):
        if isinstance(node, ast.Raise) and node.exc is not None:
            for sub in ast.walk(node.exc):
                if isinstance(sub, ast.Constant) and isinstance(sub.value, str) and re.search(r"--[a-z]", sub.value):
                    yield sub.lineno, sub.value


def test_no_model_module_words_its_errors_with_a_command_line_option():
    found = []
    for path in sorted((ROOT / "models").rglob("*.py")):
        rel = path.relative_to(ROOT).as_posix()
        if rel in NOT_YET:
            continue
        found += [f"{rel}:{line}: {text!r}" for line, text in _option_literals(path)]
    assert not found, "CLI wording in models/ (it belongs in scripts/):\n" + "\n".join(found)


def test_the_scan_sees_an_option_in_a_raised_message(tmp_path):
    bad = tmp_path / "bad.py"
    bad.write_text('def f(x):\n    raise ValueError(f"--axis {x} is malformed")\n')
    assert [line for line, _ in _option_literals(bad)] == [2]


def _forbid_search(monkeypatch):
    def forbidden(*args, **kwargs):
        raise AssertionError("the search started before every input was checked")

    monkeypatch.setattr(D, "search", forbidden)
    monkeypatch.setattr(design_cli, "local_cluster", forbidden)


@pytest.mark.parametrize(("extra", "fragment"), [
    (["--budget", "0"], "--budget=0 is out of range: must be a whole number in [1, 10000000] (designs)"),
    (["--budget", "10000001"], "--budget=10000001 is out of range"),
    (["--chunk-size", "0"], "--chunk-size=0 is out of range: must be a whole number in [1, 20000]"),
    (["--chunk-size", "20001"], "--chunk-size=20001 is out of range"),
    (["--workers", "0"], f"--workers=0 is out of range: must be a whole number in [1, {scaleout.MAX_WORKERS}]"),
    (["--workers", "100000"], "--workers=100000 is out of range"),
    (["--target-sv", "-1"], "--target-sv=-1.0 is out of range: must be > 0 mL"),
    (["--axis", "I=abc"], "--axis 'I=abc' is malformed"),
])
def test_a_search_setting_out_of_range_is_one_line_before_anything_starts(extra, fragment, monkeypatch, capsys):
    _forbid_search(monkeypatch)
    assert main(DESIGN + extra) == 2
    out, err = capsys.readouterr()
    assert err.startswith("error: ") and len(err.splitlines()) == 1 and fragment in err, err
    assert out == ""


def test_library_refusals_name_the_parameter_and_the_cli_the_option():
    with pytest.raises(ValueError, match=r"^target_pmax=-1.0 is out of range"):
        D.make_target(9.0, -1.0, None)
    with pytest.raises(ValueError, match=r"^n_workers=0 is out of range"):
        scaleout.check_workers(0)
    assert str(as_option(ValueError("chunk_size=0 is out of range"))) == "--chunk-size=0 is out of range"
    assert str(as_option(ValueError("scheduler='x': cannot connect"))) == "--scheduler='x': cannot connect"
    assert str(as_option(ValueError("R2=-1 is out of range"))) == "R2=-1 is out of range"  # a model parameter


def test_progress_off_a_terminal_is_a_line_now_and_then(capsys):
    now = [0.0]
    p = Progress("design", tty=False, clock=lambda: now[0])
    for done in range(0, 100_001, 10_000):
        now[0] += 10.0
        p(done, 100_000)
    p.close()
    lines = capsys.readouterr().err.splitlines()
    assert len(lines) == 4  # every 30 s of the 100 s, and the end
    assert lines[-1].startswith("design: 100,000 of 100,000 designs (100 %)")
    quiet = Progress("design", enabled=False, tty=False)
    quiet(5, 5)
    assert capsys.readouterr().err == ""


@pytest.mark.slow  # waits for the connection timeout (10 s)
def test_an_unreachable_scheduler_is_one_line(monkeypatch, capsys):
    _forbid_search(monkeypatch)
    assert main(DESIGN + ["--scheduler", "tcp://127.0.0.1:9"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: --scheduler='tcp://127.0.0.1:9': cannot connect") and len(err.splitlines()) == 1


@pytest.mark.slow  # starts a `dask scheduler` and a `dask worker` as separate processes
def test_design_on_a_separately_started_scheduler_and_worker_prints_the_in_process_ranking(tmp_path, capsys):
    pytest.importorskip("distributed")
    bin_dir = Path(sys.executable).parent
    file = tmp_path / "scheduler.json"
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    procs = [subprocess.Popen([str(bin_dir / "dask"), "scheduler", "--scheduler-file", str(file), "--port", "0",
                               "--no-dashboard"], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=env)]
    try:
        for _ in range(600):
            if file.exists() and file.stat().st_size:
                break
            time.sleep(0.1)
        address = json.loads(file.read_text())["address"]
        procs.append(subprocess.Popen([str(bin_dir / "dask"), "worker", address, "--nthreads", "1", "--no-nanny",
                                       "--no-dashboard"], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                                      env=env))
        argv = DESIGN + ["--json", "--quiet", "--axis", "phi_M=4,8", "--axis", "I=0.4,0.45", "--chunk-size", "7"]
        assert main(argv) == 0
        here = json.loads(capsys.readouterr().out)
        assert main(argv + ["--scheduler", address]) == 0
        assert json.loads(capsys.readouterr().out) == here
    finally:  # the worker first, then its scheduler; a worker that lingers on a busy machine is killed
        for p in reversed(procs):
            p.terminate()
            try:
                p.wait(timeout=20)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait(timeout=20)


@pytest.mark.slow  # a local cluster of two worker processes
def test_workers_run_the_search_on_a_local_cluster_and_give_the_in_process_ranking(capsys):
    pytest.importorskip("distributed")
    argv = DESIGN + ["--json", "--quiet", "--axis", "phi_M=4,8", "--axis", "I=0.4,0.45", "--chunk-size", "7"]
    assert main(argv) == 0
    here = json.loads(capsys.readouterr().out)
    assert main(argv + ["--workers", str(min(2, scaleout.MAX_WORKERS))]) == 0
    assert json.loads(capsys.readouterr().out) == here


@pytest.mark.slow  # the real console script on a million designs, interrupted
def test_ctrl_c_in_a_million_design_search_exits_130_and_writes_nothing(tmp_path):
    script = [sys.executable, "-m", "softventricle.scripts.cli", *DESIGN, "--budget", "1000000", "--json",
              "--plot", str(tmp_path / "design.png")]
    proc = subprocess.Popen(script, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=tmp_path)
    time.sleep(8.0)  # well into the search (the imports take about 2 s)
    assert proc.poll() is None
    proc.send_signal(signal.SIGINT)
    out, err = proc.communicate(timeout=120)
    assert proc.returncode == 130 and out == ""
    assert err.splitlines()[-1] == "ventricle design: interrupted; no file written", err
    assert list(tmp_path.iterdir()) == []
