"""Every bad input gets one line: the table of refused inputs, and a check that times them.

:data:`REFUSED` lists command lines of ``ventricle`` that must be refused; :data:`ENV_REFUSED`
lists ``gymnasium.make("SoftVentricle/TCPA-v0", **kwargs)`` arguments that must be. Each
row names the fragment its message must contain and the input files it needs
(:data:`FIXTURES`, made in a fresh working directory before it runs). A refusal is: exit
code 2, exactly one line on stderr (``error: ...``) holding the fragment, no traceback,
nothing on stdout, no file created or changed, and (for the command line) an answer within
:data:`GOAL_S` seconds. The test suite runs every row in its own process (fast, without a
clock); ``python -m softventricle.scripts.bad_inputs`` runs each as a user does, a fresh
process per row, times it, and fails on any row that breaks a rule or takes longer than
:data:`GOAL_S` (CI runs it; the suite itself asserts no times).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

GOAL_S = 30.0
"""Seconds within which every bad input is refused (measured per row, process start included)."""

READ_ONLY = "/proc"
"""A directory no one can create files in, not even root (chmod does not stop root)."""

ENV_ID = "SoftVentricle/TCPA-v0"


# --------------------------------------------------------------------------- input files


def _binary(path: Path) -> None:
    """A file that is not text: bytes of a ZIP/XLSX header, then invalid UTF-8."""
    path.write_bytes(b"PK\x03\x04\x14\x00\x06\x00" + bytes(range(128, 256)) + b"\xc5\xff\n")


def _trace_rows(rows: int = 301) -> list[str]:
    """A valid measured TCPA cycle (t, P, Q_out, Q_in), written from the reference solver."""
    import numpy as np

    from softventricle.models.design import identify as ident
    from softventricle.models.physics.parameters import get_preset

    m = ident.synthetic_measurement(get_preset("tcpa"), noise=0.0, samples=rows)
    return [f"{t:.6g},{p:.6g},{qo:.6g},{qi:.6g}" for t, p, qo, qi in np.column_stack([m.t, m.P, m.Q_out, m.Q_in])]


def _write_rows(path: Path, rows: list[str], header: str = "t,P,Q_out,Q_in") -> None:
    path.write_text("\n".join([header, *rows]) + "\n", encoding="utf-8")


def _p_overflow(path: Path) -> None:
    """A valid trace with one pressure of 1e300 mmHg (squared, it overflows)."""
    rows = _trace_rows()
    t, _, qo, qi = rows[40].split(",")
    rows[40] = f"{t},1e300,{qo},{qi}"
    _write_rows(path, rows)


def _one_second(path: Path) -> None:
    """1 s of a 30 s cycle (the first 11 samples of a valid trace)."""
    _write_rows(path, _trace_rows()[:11])


def _million_rows(path: Path) -> None:
    """10^6 rows of a flat trace over one cycle."""
    with path.open("w", encoding="utf-8") as fh:
        fh.write("t,P,Q_out,Q_in\n")
        fh.writelines(f"{30.0 * k / 1_000_000:.7f},1,0,0\n" for k in range(1_000_001))


def _backflow(path: Path) -> None:
    """A valid trace with an outflow reading of −2 mL/s while the valve is shut (no noise explains it)."""
    rows = _trace_rows()
    t, p, _, qi = rows[200].split(",")
    rows[200] = f"{t},{p},-2,{qi}"
    _write_rows(path, rows)


def _isometric(path: Path) -> None:
    import numpy as np

    from softventricle.models.design import isometric as iso

    iso.write_isometric_csv(path, iso.synthetic_isometric(15.66, 18.38, 1.92, np.arange(0.0, 0.1001, 0.005)))


def _fit_keys(path: Path) -> None:
    """A JSON document that is not ``ventricle fit --json``'s: covariance_log without its keys."""
    path.write_text(json.dumps({"covariance_log": {"names": ["R1"]}}), encoding="utf-8")


def _read_only_png(path: Path) -> None:
    path.write_bytes(b"\x89PNG\r\n\x1a\n a plot someone protected")
    path.chmod(0o444)


def _run(path: Path, model: bytes | None, latest: str | None = None) -> None:
    """A training run folder of ``train --preset tcpa --algo ppo`` with a broken newest checkpoint."""
    from softventricle.controllers import rl

    (path / "checkpoints").mkdir(parents=True)
    (path / "config.json").write_text(json.dumps(rl.default_config("tcpa", "ppo").to_json()), encoding="utf-8")
    name = "step-0000025600.zip"
    (path / "checkpoints" / "latest.json").write_text(
        latest if latest is not None else json.dumps({"steps": 25600, "model": name}), encoding="utf-8")
    if model is not None:
        (path / "checkpoints" / name).write_bytes(model)


FIXTURES: dict[str, Callable[[Path], None]] = {
    "binary.csv": _binary,
    "binary.zip": _binary,
    "p1e300.csv": _p_overflow,
    "one-second.csv": _one_second,
    "million.csv": _million_rows,
    "backflow.csv": _backflow,
    "iso.csv": _isometric,
    "fit-keys.json": _fit_keys,
    "protected.png": _read_only_png,
    "run-corrupt": lambda p: _run(p, b"PK\x03\x04 truncated"),
    "run-missing": lambda p: _run(p, None),
    "run-latest": lambda p: _run(p, None, latest='{"steps": 25600, "model": '),
}
"""Input files by name: each function writes its file (or folder) at the path it is given."""


def make_fixtures(names, directory: Path) -> None:
    """Write the input files ``names`` (keys of :data:`FIXTURES`) into ``directory``."""
    for name in names:
        FIXTURES[name](Path(directory) / name)
    if "binary.zip" in names:  # a policy's metadata beside it, so the archive itself is what is read
        (Path(directory) / "binary.json").write_text(json.dumps(
            {"format": 1, "preset": "tcpa", "algo": "ppo", "observation": [], "env": {}}), encoding="utf-8")


# --------------------------------------------------------------------------- the table


@dataclass(frozen=True)
class Bad:
    """One refused input.

    Attributes:
        argv: the ``ventricle`` arguments (or, for :data:`ENV_REFUSED`, None).
        fragment: what the one line must contain.
        files: input files (keys of :data:`FIXTURES`) the row needs.
        kwargs: ``gymnasium.make`` arguments (:data:`ENV_REFUSED` only).
    """

    argv: tuple[str, ...] | None
    fragment: str
    files: tuple[str, ...] = ()
    kwargs: dict[str, Any] | None = None

    @property
    def id(self) -> str:
        """A short test id."""
        text = " ".join(self.argv) if self.argv is not None else json.dumps(self.kwargs)
        return text[:70]


def _rows(rows) -> list[Bad]:
    return [Bad(tuple(r[0]), r[1], tuple(r[2]) if len(r) > 2 else ()) for r in rows]


_DESIGN = ["design", "--preset", "tcpa", "--target-sv", "9", "--target-pmax", "37"]

REFUSED: list[Bad] = _rows([
    # stiffness and cycle length: a work budget names the parameter responsible (these hung)
    (["simulate", "--preset", "sea", "--set", "R2=1e-9"], "R2=1e-09 mmHg·s/mL is out of range for the reference"),
    (["simulate", "--preset", "sea", "--set", "R2=1e-9", "--solver", "batched"], "R2=1e-09 mmHg·s/mL is out of range"),
    (["simulate", "--preset", "tcpa", "--set", "t_cycle=1e9"], "t_cycle=1e+09 s is out of range"),
    (["simulate", "--preset", "tcpa", "--set", "t_cycle=1e9", "--solver", "batched"], "t_cycle=1e+09 s is out of"),
    (["simulate", "--preset", "tcpa", "--set", "t_cycle=1e9", "--backend", "rigid"], "t_cycle=1e+09 s is out of"),
    (["simulate", "--preset", "sea", "--set", "t_cycle=1", "--backend", "rigid"], "t_advance=1.5 is out of range"),
    (["simulate", "--preset", "tcpa", "--set", "k_c=1e8", "--backend", "rigid"], "k_c=1e+08 N/m is out of range"),
    (["simulate", "--preset", "sea", "--set", "k_s=1e7", "--backend", "rigid"], "k_s=1e+07 N/m is out of range"),
    (["compare", "--preset", "tcpa", "--physics-dt", "0"], "physics_dt=0.0 is out of range"),
    (["compare", "--preset", "tcpa", "--physics-dt", "1"], "physics_dt=1.0 is out of range"),
    # values out of their physical range
    (["simulate", "--preset", "tcpa", "--set", "V_free=1e-6"], "V_free=1e-06 mL is out of range"),
    (["simulate", "--preset", "sea", "--set", "V_free=1e-6"], "V_free=1e-06 mL is out of range"),
    (["simulate", "--preset", "tcpa", "--set", "I=1e3"], "I=1000.0 A is out of range"),
    (["simulate", "--preset", "tcpa", "--set", "I=1e3", "--backend", "rigid"], "I=1000.0 A is out of range"),
    (["simulate", "--preset", "sea", "--set", "R1=nan"], "R1=nan is out of range"),
    (["simulate", "--preset", "sea", "--set", "C2=inf"], "C2=inf is out of range"),
    (["simulate", "--preset", "tcpa", "--set", "phi_M=2.5"], "phi_M='2.5' must be a whole number"),
    (["simulate", "--preset", "tcpa", "--set", "phi_M=0"], "phi_M=0 is out of range"),
    (["simulate", "--preset", "sea", "--set", "x_ED=abc"], "x_ED='abc' is not a number"),
    (["simulate", "--preset", "tcpa", "--set", "P_ref=40"], "P_ref=40.0 is out of range"),
    (["simulate", "--preset", "tcpa", "--set", "systole_fraction=1"], "systole_fraction=1.0 is out of range"),
    (["simulate", "--preset", "tcpa", "--set", "F_ext=-1"], "F_ext=-1.0 is out of range"),
    (["simulate", "--preset", "tcpa", "--set", "tau_h=0"], "tau_h=0.0 is out of range"),
    (["simulate", "--preset", "tcpa", "--set", "drive=magic"], "drive='magic' is not valid"),
    (["simulate", "--preset", "sea", "--set", "L_max=0.01"], "x_ED=0.015 is out of range"),
    (["simulate", "--preset", "sea", "--set", "EDV=1000"], "x_ED=-"),
    (["simulate", "--preset", "sea", "--set", "R2_scale=0"], "R2_scale=0 is out of range"),
    (["simulate", "--preset", "sea", "--set", "PWM=300"], "PWM=300 is out of range"),
    (["simulate", "--preset", "sea", "--set", "I=0.4"], "unknown parameter 'I' for a SEA preset"),
    # command-line hygiene: every value and path checked before anything is computed
    (["simulate", "--preset", "sea", "--set", "R2=3", "--set", "R2=4"], "--set R2 is given twice"),
    (["simulate", "--preset", "sea", "--backend", "rigid", "--solver", "batched"], "--solver applies to --backend"),
    (["simulate", "--preset", "sea", "--coupling", "one-way"], "--coupling applies to --backend rigid only"),
    (["sweep", "--preset", "sea", "--param", "x_ED", "--values", "0.015,,0.02"], "--values '0.015,,0.02' is malformed"),
    (["sweep", "--preset", "sea", "--param", "x_ED", "--values", "0.015,0.02,-1"], "x_ED=-1.0 is out of range"),
    (["sweep", "--preset", "sea", "--param", "nope", "--values", "1"], "unknown parameter 'nope'"),
    (["sweep", "--preset", "sea", "--param", "x_ED", "--values", " "], "--values ' ' is malformed"),
    (["compare", "--preset", "tcpa", "--param", "I", "--values", "0.4,,0.45"], "--values '0.4,,0.45' is malformed"),
    (["compare", "--preset", "tcpa", "--param", "I"], "--param and --values go together"),
    (["compare", "--preset", "tcpa", "--mode", "one-way"], "unrecognized arguments: --mode"),
    (["simulate", "--preset", "tcpa", "--plot", "missing/x.png"], "--plot='missing/x.png': directory 'missing' does"),
    (["simulate", "--preset", "tcpa", "--plot", "out.txt"], "--plot='out.txt' has an unsupported suffix"),
    (["simulate", "--preset", "tcpa", "--plot", f"{READ_ONLY}/x.png"], f"directory '{READ_ONLY}' is not writable"),
    (["sweep", "--preset", "sea", "--param", "x_ED", "--values", "0.02", "--plot", "x.gif"], "unsupported suffix"),
    (["figures", "--out", "missing/figs"], "--out='missing/figs': directory 'missing/figs' does not exist"),
    (["demo", "--out", READ_ONLY], f"directory '{READ_ONLY}' is not writable"),
    (["render", "--preset", "tcpa", "--out", "missing/dir/x.mp4"], "directory 'missing/dir' does not exist"),
    (["render", "--preset", "tcpa", "--out", f"{READ_ONLY}/x.mp4"], f"directory '{READ_ONLY}' is not writable"),
    (["render", "--preset", "tcpa", "--out", "x.avi"], "out='x.avi' has an unsupported suffix"),
    (["render", "--preset", "tcpa", "--out", "."], "out='.' has an unsupported suffix"),
    (["render", "--preset", "tcpa", "--out", "x.mp4", "--fps", "1e-9"], "fps=1e-09 is out of range"),
    (["render", "--preset", "tcpa", "--out", "x.mp4", "--cycles", "1000000000"], "cycles=1000000000 is out of range"),
    (["render", "--out", "x.mp4"], "--preset is required"),
    (["render", "--stills", "st", "--cycles", "2"], "--cycles does not apply with --stills"),
    (["render", "--stills", "st", "--preset", "sea", "--camera", "side"], "--preset, --camera do not apply"),
    (["render", "--preset", "tcpa", "--out", "x.mp4", "--set", "F_stall=1"], "unknown parameter 'F_stall' for a TCPA"),
    (["fit", "missing.csv", "--preset", "tcpa"], "missing.csv: cannot read"),
    (["fit", "missing.csv", "--preset", "tcpa", "--samples", "0"], "--samples=0 is out of range"),
    (["design", "--preset", "tcpa", "--target-sv", "5", "--target-pmax", "40", "--axis", "I=0:1:1e-12"],
     "--axis 'I=0:1:1e-12' is out of range"),
    (["design", "--preset", "tcpa", "--target-sv", "5", "--target-pmax", "40", "--axis", "phi_M=2,,4"],
     "--axis phi_M '2,,4' is malformed"),
    (["design", "--preset", "tcpa", "--target-sv", "5", "--target-pmax", "40", "--axis", "phi_M=2.5"],
     "phi_M takes whole numbers"),
    (["isometric", "missing.csv", "--replace"], "--replace applies with --write-type only"),
    # --- issue 17: late refusals (each was refused only after the work it should precede)
    (_DESIGN + ["--uncertain", "k_c=abc"], "--uncertain k_c='abc' is malformed"),
    (_DESIGN + ["--uncertain", "k_c=5%", "--uncertain", "k_c=10%"], "--uncertain k_c is given twice"),
    (["train", "--preset", "tcpa", "--algo", "ppo", "--out", "run-corrupt", "--resume"],
     "step-0000025600.zip: not a complete checkpoint", ["run-corrupt"]),
    (["train", "--preset", "tcpa", "--algo", "ppo", "--out", "run-missing", "--resume"],
     "the checkpoint's file is missing", ["run-missing"]),
    (["train", "--preset", "tcpa", "--algo", "ppo", "--seed", "-1", "--out", "run"], "seed=-1 is out of range"),
    # --- issue 17: wrong or foreign messages
    (["isometric", "binary.csv"], "binary.csv: line 1: byte 0x", ["binary.csv"]),
    (["fit", "binary.csv", "--preset", "tcpa"], "binary.csv: line 1: byte 0x", ["binary.csv"]),
    (_DESIGN + ["--target-loop", "binary.csv"], "binary.csv: line 1: byte 0x", ["binary.csv"]),
    (["evaluate", "--preset", "tcpa", "--targets", "binary.csv"], "binary.csv: line 1: byte 0x", ["binary.csv"]),
    (["simulate", "--preset", "tcpa", "--set", "PWM=128"], "unknown parameter 'PWM' for a TCPA preset"),
    (["isometric", "iso.csv", "--prestrain", "inf"], "prestrain=inf is out of range", ["iso.csv"]),
    (["fit", "million.csv", "--preset", "tcpa", "--samples", "10"], "million.csv: 1000001 data rows: at most",
     ["million.csv"]),
    (["train", "--preset", "tcpa", "--algo", "ppo", "--out", "run-latest", "--resume"],
     "latest.json: line 1: column 27: not JSON", ["run-latest"]),
    (_DESIGN + ["--hydraulics", "fit-keys.json"], "covariance_log must hold names, log_values and matrix",
     ["fit-keys.json"]),
    # --- issue 17: tracebacks
    (["evaluate", "--preset", "tcpa", "--seed", "-1"], "--seed=-1 is out of range"),
    # --- issue 17: accepted garbage
    (["simulate", "--preset", "sea", "--set", "R2_scale=2", "--set", "R2=3"], "R2_scale=2 and R2=3 both set R2"),
    (["fit", "p1e300.csv", "--preset", "tcpa"], "column P: 1e+300 mmHg is out of range", ["p1e300.csv"]),
    (["fit", "one-second.csv", "--preset", "tcpa"], "needs the whole cycle (diastole for R3, R4, C2)",
     ["one-second.csv"]),
    (["sweep", "--preset", "tcpa", "--param", "I", "--set", "I=0.4", "--values", "0.45,0.42"],
     "--param I and --set I=0.4 both set I"),
    # --- issue 17: files
    (["simulate", "--preset", "tcpa", "--plot", "protected.png"], "'protected.png' is a read-only file",
     ["protected.png"]),
    # --- more of the same kinds
    (["simulate", "--preset", "sea", "--set", "EDV=70", "--set", "x_ED=0.01"], "EDV=70 and x_ED=0.01 both set x_ED"),
    (["simulate", "--preset", "sea", "--set", "PWM=128", "--set", "duty=0.5"], "PWM=128 and duty=0.5 both set duty"),
    (["sweep", "--preset", "sea", "--param", "R2_scale", "--set", "R2=3", "--values", "1,2"],
     "--param R2_scale and --set R2=3 both set R2"),
    (["compare", "--preset", "tcpa", "--param", "F_ext", "--set", "EDV=70", "--values", "1,2"],
     "--param F_ext and --set EDV=70 both set F_ext"),
    (["fit", "backflow.csv", "--preset", "tcpa"], "column Q_out: -2 mL/s is below", ["backflow.csv"]),
    (["fit", "one-second.csv", "--preset", "tcpa", "--params", "R1,R2,C1,P_th"], "needs systole, t = 0 to t_sys = 9 s",
     ["one-second.csv"]),
    (["fit", "binary.csv", "--preset", "tcpa", "--params", "R1,R9"], "--params 'R1,R9' is not valid"),
    (_DESIGN + ["--scheduler", "nonsense"], "scheduler='nonsense': cannot connect"),
    (_DESIGN + ["--budget", "0"], "--budget=0 is out of range"),
    (_DESIGN + ["--uncertain", "R2_scale=5%"], "--uncertain R2_scale: give the parameter itself (R2)"),
    (["isometric", "iso.csv", "--length", "-0.1"], "length=-0.1 is out of range", ["iso.csv"]),
    (["isometric", "iso.csv", "--write-type", "mine"], "--write-type needs --length", ["iso.csv"]),
    (["isometric", "iso.csv", "--plot", "protected.png"], "is a read-only file", ["iso.csv", "protected.png"]),
    (["evaluate", "--preset", "tcpa", "--controller", "ppo", "--policy", "binary.zip"],
     "binary.zip: not a complete policy", ["binary.zip"]),
    (["evaluate", "--preset", "tcpa", "--targets", "backflow.csv"], "missing column(s) phase, V", ["backflow.csv"]),
    (["train", "--preset", "tcpa", "--algo", "ppo", "--out", "iso.csv"], "'iso.csv' is not a directory", ["iso.csv"]),
])
"""Command lines that must be refused with one line (exit code 2) and nothing written."""

ENV_REFUSED: list[Bad] = [Bad(None, frag, tuple(files), kw) for kw, frag, files in [
    ({"target": "binary.csv"}, "binary.csv: line 1: byte 0x", ["binary.csv"]),
    ({"width": 64, "height": 64, "render_mode": "rgb_array"}, "height=64 is out of range", []),
    ({"width": 0, "render_mode": "rgb_array"}, "width=0 is out of range", []),
    ({"randomize": {"R2": "lots"}}, "randomize['R2']='lots' is not a number", []),
    ({"randomize": "R2"}, "randomize='R2' is not valid", []),
    ({"backend": "reduced", "control_dt": "x"}, "control_dt='x' is not a number", []),
    ({"backend": "reduced", "coupling": "both"}, "coupling='both' is not valid", []),
    ({"weights": {"energy": "x"}}, "weights['energy']='x' is not a number", []),
    ({"lookahead_dt": float("inf")}, "lookahead_dt=inf is out of range", []),
    ({"params": "R1=3"}, "params='R1=3' is not valid", []),
    ({"params": {"R2_scale": 2, "R2": 3}}, "R2_scale=2 and R2=3 both set R2", []),
    ({"target_plant": "yes"}, "target_plant='yes' is not valid", []),
    ({"target": 5}, "target=5 is not valid", []),
    ({"targets_file": "binary.csv"}, "binary.csv: line 1: byte 0x", ["binary.csv"]),
    ({"camera": "top", "render_mode": "rgb_array"}, "camera='top' is not valid", []),
]]
"""``gymnasium.make(ENV_ID, **kwargs)`` arguments that must be refused with one ``ValueError`` line."""


# --------------------------------------------------------------------------- running a row


def snapshot(root: Path) -> dict[str, tuple[int, int, int]]:
    """Every path under ``root`` with its (size, mtime in ns, mode): what a refusal must not change.

    A directory's time is left out: checking that an output directory is writable creates
    and removes a probe file in it, which changes nothing but that time.
    """
    out = {}
    for p in sorted(Path(root).rglob("*")):
        st = p.lstat()
        out[str(p.relative_to(root))] = (st.st_size if not p.is_dir() else 0,
                                         st.st_mtime_ns if not p.is_dir() else 0, st.st_mode)
    return out


_ENV_CODE = """
import json, sys
import gymnasium as gym
import softventricle.envs
try:
    gym.make(sys.argv[1], **json.loads(sys.argv[2]))
except ValueError as exc:
    print(f"error: {exc}", file=sys.stderr)
    sys.exit(2)
"""


@dataclass
class Outcome:
    """How one row was answered."""

    row: Bad
    code: int | None
    stdout: str
    stderr: str
    wall_s: float
    changed: bool

    def problems(self, goal_s: float | None = GOAL_S) -> list[str]:
        """What breaks the rules (empty if none); ``goal_s`` None leaves the time out."""
        out = []
        if self.code != 2:
            out.append(f"exit code {self.code}, not 2")
        lines = self.stderr.splitlines()
        if len(lines) != 1 or not self.stderr.startswith("error: "):
            out.append(f"{len(lines)} lines on stderr, not one 'error: ...' line")
        if self.row.fragment not in self.stderr:
            out.append(f"no {self.row.fragment!r} in the message")
        if "Traceback" in self.stderr:
            out.append("a traceback")
        if self.stdout:
            out.append("output on stdout")
        if self.changed:
            out.append("a file was created or changed")
        if goal_s is not None and self.wall_s > goal_s:
            out.append(f"{self.wall_s:.1f} s, more than {goal_s:g} s")
        return out


def run_row(row: Bad, command: list[str], directory: Path, timeout_s: float = 5 * GOAL_S) -> Outcome:
    """Run one row in a fresh process in ``directory`` (its input files made there first)."""
    directory = Path(directory)
    make_fixtures(row.files, directory)
    before = snapshot(directory)
    argv = (command + list(row.argv) if row.argv is not None
            else [sys.executable, "-c", _ENV_CODE, ENV_ID, json.dumps(row.kwargs)])
    env = {**os.environ, "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl")}
    t0 = time.perf_counter()
    try:
        p = subprocess.run(argv, capture_output=True, text=True, cwd=directory, env=env, timeout=timeout_s)
        code, out, err = p.returncode, p.stdout, p.stderr
    except subprocess.TimeoutExpired as exc:
        code, out, err = None, exc.stdout or "", (exc.stderr or "") + f"(no answer within {timeout_s:g} s)"
        out, err = (out.decode() if isinstance(out, bytes) else out), (err.decode() if isinstance(err, bytes) else err)
    wall = time.perf_counter() - t0
    return Outcome(row, code, out, err, wall, snapshot(directory) != before)


def default_command() -> list[str]:
    """The installed ``ventricle`` beside this Python, else ``python -m softventricle.scripts.cli``."""
    script = Path(sys.executable).with_name("ventricle")
    return [str(script)] if script.is_file() else [sys.executable, "-m", "softventricle.scripts.cli"]


def main(argv: list[str] | None = None) -> int:
    """Run every row as a user does, time it, print one line per row; exit 1 if any breaks a rule."""
    p = argparse.ArgumentParser(prog="python -m softventricle.scripts.bad_inputs", description=__doc__.split("\n")[0])
    p.add_argument("--ventricle", help="the ventricle command to run (default: the one beside this Python)")
    p.add_argument("--goal", type=float, default=GOAL_S, help=f"seconds per row (default {GOAL_S:g})")
    args = p.parse_args(argv)
    command = [args.ventricle] if args.ventricle else default_command()
    failures, times = 0, []
    rows = REFUSED + ENV_REFUSED
    for k, row in enumerate(rows, start=1):
        with tempfile.TemporaryDirectory(prefix="softventricle-bad-input-") as tmp:
            outcome = run_row(row, command, Path(tmp), timeout_s=5 * args.goal)
        problems = outcome.problems(args.goal)
        times.append(outcome.wall_s)
        failures += bool(problems)
        status = "ok  " if not problems else "FAIL"
        print(f"{status} {outcome.wall_s:5.1f} s  [{k}/{len(rows)}] {row.id}" + (f"  <- {'; '.join(problems)}: "
              f"{outcome.stderr.strip()[-300:]!r}" if problems else ""), flush=True)
    print(f"{len(rows) - failures} of {len(rows)} refused as they must be; slowest {max(times):.1f} s, median "
          f"{sorted(times)[len(times) // 2]:.1f} s (goal {args.goal:g} s)")
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main())
