"""Every input gets an answer: one line naming the parameter and its range (exit 2), or physics.

Each row of :data:`~softventricle.scripts.bad_inputs.REFUSED` is a command line that must
fail before computing anything: exit code 2, exactly one line on stderr that names the
parameter (the row's fragment) and no traceback, and nothing created or changed in the
working directory or at the paths it names; each row of ``ENV_REFUSED`` is a
``gymnasium.make`` that must raise one such ``ValueError``. Each row of :data:`NEVER_EJECTS` is
legal but extreme and must give the physical answer instead: a valve that never opens
(P_th = 1e9, R2 = 1e30) or a motor that never runs (duty 0) ejects nothing, SV = 0 and
t_ejection = 0, on both backends alike.

The fast suite runs every row in this process (``main``); the slow suite runs them again as
``python -m softventricle.scripts.cli`` subprocesses, for the exit codes and stderr as a
user sees them. No test here times anything: the alarms are hang guards at five times and
more the slowest case's quiet time, and the 30 s goal for a refusal is checked outside the
suite by ``python -m softventricle.scripts.bad_inputs`` (CI runs it).
"""

import json
import math
import signal
import subprocess
import sys
from contextlib import contextmanager

import numpy as np
import pytest

from softventricle.models.physics.parameters import get_preset, with_overrides
from softventricle.models.physics.rigid import simulate_rigid
from softventricle.scripts.bad_inputs import ENV_ID, ENV_REFUSED, REFUSED, make_fixtures, run_row, snapshot
from softventricle.scripts.cli import main

REFUSAL_GUARD_S = 60
"""Hang guard of a refusal: the slowest rows took 1.8 s in this process here (the first
`evaluate` and `train`, which import the controllers; the 10^6-row file 0.9 s; most
0.01-0.5 s), so 60 s is over 30 times that."""

COMPUTE_GUARD_S = 120
"""Hang guard of a computed extreme: the slowest, the TCPA with P_th = 1e9 on the rigid body,
took 8.9 s here with the machine lightly loaded; the SEA with F_stall = 1 on the batched
solver, which hit the old 20 s alarm under load, took 3.4 s (12-14 s before the physics of
issue 16). 120 s is more than 13 times the slowest."""

# legal but extreme (NEVER_EJECTS x BACKENDS): SV = 0 and t_ejection = 0
NEVER_EJECTS = [
    pytest.param(["--preset", "tcpa", "--set", "P_th=1e9"], id="tcpa-P_th=1e9"),
    pytest.param(["--preset", "sea", "--set", "P_th=1e9"], id="sea-P_th=1e9"),
    pytest.param(["--preset", "tcpa", "--set", "R2=1e30"], id="tcpa-R2=1e30"),
    pytest.param(["--preset", "sea", "--set", "R2=1e30"], id="sea-R2=1e30"),
    pytest.param(["--preset", "sea", "--set", "duty=0"], id="sea-duty=0"),
    pytest.param(["--preset", "sea", "--set", "PWM=0"], id="sea-PWM=0"),
    pytest.param(["--preset", "sea", "--set", "F_stall=1"], id="sea-F_stall=1"),  # the motor cannot push
]
# the batched SEA and the rigid body iterate tens of cycles (seconds each) to the periodic volume
BACKENDS = [
    pytest.param([], id="reduced"),
    pytest.param(["--solver", "batched"], id="batched", marks=pytest.mark.slow),
    pytest.param(["--backend", "rigid"], id="rigid", marks=pytest.mark.slow),
]


@contextmanager
def alarm(seconds: int):
    def expire(signum, frame):
        raise TimeoutError(f"no answer within {seconds} s")

    previous = signal.signal(signal.SIGALRM, expire)
    signal.alarm(seconds)
    try:
        yield
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, previous)


@pytest.mark.parametrize("row", REFUSED, ids=[r.id for r in REFUSED])
def test_refused_before_computing_with_one_line(row, tmp_path, monkeypatch, capsys):
    make_fixtures(row.files, tmp_path)
    monkeypatch.chdir(tmp_path)
    before = snapshot(tmp_path)
    with alarm(REFUSAL_GUARD_S):
        code = main(list(row.argv))
    out, err = capsys.readouterr()
    assert code == 2, err
    assert len(err.splitlines()) == 1 and err.startswith("error: "), err
    assert row.fragment in err and "Traceback" not in err
    assert out == ""
    assert snapshot(tmp_path) == before  # nothing created or changed, not even a directory


@pytest.mark.parametrize("row", ENV_REFUSED, ids=[r.id for r in ENV_REFUSED])
def test_the_environment_refuses_bad_arguments_when_made(row, tmp_path, monkeypatch):
    import gymnasium as gym

    import softventricle.envs  # noqa: F401 - registers the ids

    make_fixtures(row.files, tmp_path)
    monkeypatch.chdir(tmp_path)
    before = snapshot(tmp_path)
    with alarm(REFUSAL_GUARD_S), pytest.raises(ValueError) as err:
        gym.make(ENV_ID, **row.kwargs)
    assert row.fragment in str(err.value) and "\n" not in str(err.value)
    assert snapshot(tmp_path) == before


@pytest.mark.slow
@pytest.mark.parametrize("row", REFUSED + ENV_REFUSED, ids=[r.id for r in REFUSED + ENV_REFUSED])
def test_refused_as_a_console_command(row, tmp_path):
    """The same rows as a user runs them, each in a fresh process: exit code 2 and one line."""
    outcome = run_row(row, [sys.executable, "-m", "softventricle.scripts.cli"], tmp_path, timeout_s=REFUSAL_GUARD_S)
    assert outcome.problems(goal_s=None) == [], outcome.stderr


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("argv", NEVER_EJECTS)
def test_nothing_ejected_is_the_same_answer_on_every_backend(argv, backend, capsys):
    """No outflow: SV = 0 and no ejection phase; the chamber has filled until the inlet stops
    opening, so the cycle closes and nothing flows in either."""
    with alarm(COMPUTE_GUARD_S):
        code = main(["simulate", *argv, *backend, "--json", "--trace"])
    out, err = capsys.readouterr()
    assert code == 0 and err == "", err
    doc = json.loads(out)
    m, tr = doc["metrics"], doc["trace"]
    assert m["SV"] == pytest.approx(0.0, abs=1e-6)
    assert m["t_ejection"] == 0.0 and "ejection" not in tr["phase"]
    assert max(tr["Q_out"]) < 1e-9
    assert m["closure_error"] < 2e-4  # the batched solver's periodicity tolerance is 1e-4
    # filled until the inlet stops opening: the lowest pressure at its threshold (the batched
    # SEA's and the rigid body's a little above it, between their samples), and no inflow left
    assert -0.02 < min(tr["P"]) - doc["params"]["P_ref"]["value"] < 0.3
    assert np.trapezoid(tr["Q_in"], tr["t"]) < 2e-4


def test_nothing_ejected_is_the_same_on_the_rigid_body():
    """The fast suite's rigid-body row of the table above: a SEA whose outlet never opens."""
    with alarm(COMPUTE_GUARD_S):
        rigid = simulate_rigid(with_overrides(get_preset("sea"), {"P_th": 1e9}))
    assert rigid.metrics["SV"] == pytest.approx(0.0, abs=1e-6) and rigid.metrics["t_ejection"] == 0.0
    assert -0.02 < np.min(rigid.trace.P) - 5.0 < 0.3 and np.trapezoid(rigid.trace.Q_in, rigid.trace.t) < 2e-4


def test_nothing_ejected_agrees_between_the_reduced_solvers():
    from softventricle.models.physics.simulate import simulate

    p = with_overrides(get_preset("tcpa"), {"P_th": 1e9})
    ref, bat = simulate(p), simulate(p, solver="batched")
    assert ref.trace.cycles < 20 and bat.trace.cycles < 30  # no 200-cycle creep
    assert bat.metrics["EDV"] == pytest.approx(ref.metrics["EDV"], abs=1e-3)
    assert bat.metrics["EDP"] == pytest.approx(ref.metrics["EDP"], abs=1e-3)


# --------------------------------------------------------------------------- the library


def _tcpa():
    from softventricle.models.physics.parameters import get_preset

    return get_preset("tcpa")


def _refused(fn, fragment):
    with alarm(REFUSAL_GUARD_S), pytest.raises(ValueError, match=fragment):
        fn()


@pytest.mark.parametrize(("dt", "fragment"), [(-1.0, r"dt=-1.0 is out of range"), (0.0, "dt=0.0"),
                                              (math.nan, "dt=nan"), (1e9, "dt=1000000000.0"),
                                              (1e-9, r"dt=1e-09 s is out of range for the batched solver")])
def test_simulate_many_refuses_a_bad_step(dt, fragment):
    from softventricle.models.physics.simulate import simulate_many

    _refused(lambda: simulate_many([_tcpa()], dt=dt), fragment)


@pytest.mark.parametrize("kw", [{"max_cycles": 0}, {"max_cycles": 2.5}, {"tol": 0.0}, {"tol": math.inf},
                                {"warm_dt": -1.0}])
def test_solve_batched_refuses_bad_arguments(kw):
    from softventricle.models.physics.awk3 import stack_coefficients
    from softventricle.models.physics.solvers import solve_batched

    _refused(lambda: solve_batched(stack_coefficients([_tcpa()]), **kw), f"{next(iter(kw))}=")


@pytest.mark.parametrize("kw", [{"max_cycles": 0}, {"samples": 1}, {"tol": -1.0}, {"rtol": 2.0}])
def test_solve_reference_refuses_bad_arguments(kw):
    from softventricle.models.physics.awk3 import coefficients
    from softventricle.models.physics.solvers import solve_reference

    _refused(lambda: solve_reference(coefficients(_tcpa()), **kw), f"{next(iter(kw))}=")


def test_the_stiffness_budget_names_the_parameter_and_a_range_that_works():
    """The bound in the message is real: just inside it the solve runs, just outside it is refused."""
    import re

    from softventricle.models.physics.parameters import get_preset, with_overrides
    from softventricle.models.physics.simulate import simulate

    sea = get_preset("sea")
    with pytest.raises(ValueError, match="R2=1e-09") as err:
        simulate(with_overrides(sea, {"R2": 1e-9}))
    bound = float(re.search(r"R2 ≥ ([0-9.e+-]+)", str(err.value)).group(1))
    with pytest.raises(ValueError, match="R2="):
        simulate(with_overrides(sea, {"R2": 0.9 * bound}))
    assert simulate(with_overrides(sea, {"R2": 1.1 * bound})).metrics["SV"] > 0


@pytest.mark.parametrize(("change", "fragment"), [
    (lambda d: {**d, "kind": "pump"}, "kind='pump' is not valid"),
    (lambda d: {**d, "hydraulics": {**d["hydraulics"], "R1": "3"}}, "R1='3' is not a number"),
    (lambda d: {**d, "hydraulics": {**d["hydraulics"], "R1": True}}, "R1=True is not a number"),
    (lambda d: {**d, "actuator": {**d["actuator"], "phi_M": 4.5}}, "phi_M=4.5 is not a whole number"),
    (lambda d: {**d, "hydraulics": {k: v for k, v in d["hydraulics"].items() if k != "R1"}}, "hydraulics="),
    (lambda d: {**d, "chamber": {**d["chamber"], "volume": 1.0}}, "chamber="),
    (lambda d: {k: v for k, v in d.items() if k != "protocol"}, "params keys"),
    (lambda d: [d], "is not a dict"),
])
def test_from_dict_refuses_what_to_dict_cannot_make(change, fragment):
    from softventricle.models.physics.parameters import from_dict

    _refused(lambda: from_dict(change(_tcpa().to_dict())), fragment)


@pytest.mark.parametrize("action", [math.nan, math.inf, -math.inf, 1e6, "on", None])
@pytest.mark.parametrize("backend", ["reduced", "rigid"])
def test_every_physics_refuses_a_non_finite_or_out_of_range_action(backend, action):
    from softventricle.models.physics import ReducedPhysics

    if backend == "rigid":
        from softventricle.models.physics.rigid import RigidVentricle

        sim = RigidVentricle(_tcpa())
    else:
        sim = ReducedPhysics(_tcpa())
    before = sim.get_state()
    _refused(lambda: sim.step(action), "action=")
    assert sim.get_state() == before if backend == "reduced" else True


@pytest.mark.parametrize(("kw", "fragment"), [({"control_dt": math.inf}, "control_dt=inf"),
                                              ({"control_dt": 1e6, "physics_dt": 1e6}, "physics_dt=1000000.0"),
                                              ({"physics_dt": -1.0}, "physics_dt=-1.0"),
                                              ({"control_dt": 0.1, "physics_dt": 0.03}, "not a whole number")])
def test_reduced_physics_refuses_a_bad_step(kw, fragment):
    from softventricle.models.physics import ReducedPhysics

    _refused(lambda: ReducedPhysics(_tcpa(), **kw), fragment)


def test_only_a_warning_raised_during_the_step_refuses_it():
    """MuJoCo's counters are compared before and after each control step: a counter left over
    from before (restored state, earlier failure) does not refuse the next step; the names a
    refusal gives are those of the counters that are set."""
    import mujoco

    from softventricle.models.physics.rigid import RigidVentricle

    sim = RigidVentricle(_tcpa())
    sim.data.warning[mujoco.mjtWarning.mjWARN_BADQACC].number = 3  # left over, not from this step
    sim.step(1.0)
    assert sim.n == sim.n_sub  # the step ran to its end
    assert sim._new_warnings() == ["bad acceleration"]


def test_mujoco_instability_is_a_value_error_not_a_reset():
    """A model made unstable behind the builder's back: MuJoCo warns (bad acceleration) and
    would reset and run on; the step refuses instead, naming MuJoCo's warning."""
    import mujoco

    from softventricle.models.physics.rigid import RigidVentricle

    sim = RigidVentricle(_tcpa())
    sim.model.jnt_stiffness[sim.model.joint("plate").id] = 1e13
    printer = mujoco.get_mju_user_warning()
    mujoco.set_mju_user_warning(lambda message: None)
    try:
        _refused(lambda: sim.step(1.0), "MuJoCo: bad acceleration")
    finally:
        mujoco.set_mju_user_warning(printer)


def test_rigid_stiffness_refused_before_compiling_with_a_bound_that_works():
    import re

    from softventricle.models.physics.parameters import get_preset, with_overrides
    from softventricle.models.physics.rigid import RigidVentricle

    with pytest.raises(ValueError, match="k_s=1e") as err:
        RigidVentricle(with_overrides(get_preset("sea"), {"k_s": 1e7}))
    bound = float(re.search(r"k_s ≤ ([0-9.e+-]+) N/m", str(err.value)).group(1))
    RigidVentricle(with_overrides(get_preset("sea"), {"k_s": 0.99 * bound}))
    with pytest.raises(ValueError, match="is out of range for physics_dt=0.001 s"):
        RigidVentricle(with_overrides(get_preset("sea"), {"k_s": 1.01 * bound}))


def test_a_chamber_that_would_empty_is_refused_with_the_volume_that_suffices():
    import re

    from softventricle.models.physics.parameters import with_overrides
    from softventricle.models.physics.simulate import simulate

    with pytest.raises(ValueError, match="V_free=1e-06") as err:
        simulate(with_overrides(_tcpa(), {"V_free": 1e-6}))
    bound = float(re.search(r"V_free > ([0-9.e+-]+) mL", str(err.value)).group(1))
    r = simulate(with_overrides(_tcpa(), {"V_free": bound + 0.5}))
    assert 0 < r.metrics["ESV"] < 1.0 and np.min(r.trace.V) > 0


# --------------------------------------------------------------------------- before computing, and Ctrl-C


@pytest.mark.parametrize("argv", [
    ["sweep", "--preset", "sea", "--param", "x_ED", "--values", "0.015,0.02,-1"],
    ["sweep", "--preset", "sea", "--param", "x_ED", "--values", "0.015,0.02", "--plot", "out.txt"],
    ["simulate", "--preset", "tcpa", "--plot", "missing/x.png"],
    ["compare", "--preset", "tcpa", "--param", "I", "--values", "0.45,0.4", "--plot", "missing/x.png"],
])
def test_a_bad_value_or_path_fails_before_the_first_simulation(argv, tmp_path, monkeypatch, capsys):
    from softventricle.scripts import cli, rigid_cli

    def no_simulation(*args, **kwargs):
        raise AssertionError("simulated before every value and path was checked")

    for module, name in ((cli, "simulate"), (rigid_cli, "simulate"), (rigid_cli, "simulate_rigid")):
        monkeypatch.setattr(module, name, no_simulation)
    monkeypatch.chdir(tmp_path)
    assert main(argv) == 2
    assert len(capsys.readouterr().err.splitlines()) == 1


@pytest.mark.parametrize(("interrupt", "code", "word"), [(KeyboardInterrupt, 130, "interrupted"),
                                                          (None, 143, "terminated")])
def test_every_subcommand_stops_on_ctrl_c_or_sigterm_with_one_line(interrupt, code, word, monkeypatch, capsys):
    from softventricle.scripts import cli

    def stopped(*args, **kwargs):
        if interrupt is None:
            cli._stop_once(signal.SIGTERM, None)
        raise interrupt

    monkeypatch.setattr(cli, "simulate", stopped)
    assert main(["simulate", "--preset", "tcpa"]) == code
    err = capsys.readouterr().err
    assert err == f"ventricle simulate: {word}; no file written\n"


@pytest.mark.parametrize("second", [signal.SIGINT, signal.SIGTERM])
def test_a_second_signal_during_the_clean_up_keeps_the_first_ones_account(second, monkeypatch, capsys):
    """A double Ctrl-C (or ``timeout`` forwarding a SIGTERM beside it) said "no file written" after a
    ``train`` had kept its checkpoints."""
    import os

    from softventricle.scripts import cli

    def stopped(*args, **kwargs):
        try:
            os.kill(os.getpid(), signal.SIGINT)  # the first: the CLI's handler raises KeyboardInterrupt
        except KeyboardInterrupt as exc:
            os.kill(os.getpid(), second)  # the second, while the command says what it kept
            exc.add_note("kept: the run folder")
            raise

    monkeypatch.setattr(cli, "simulate", stopped)
    assert main(["simulate", "--preset", "tcpa"]) == 130
    assert capsys.readouterr().err == "ventricle simulate: interrupted; kept: the run folder\n"
    assert signal.getsignal(signal.SIGINT) is not signal.SIG_IGN  # the handlers are restored afterwards


@pytest.mark.slow
def test_a_motor_too_weak_to_move_renders_a_still_chamber(tmp_path, capsys):
    """`render --set F_stall=1` (a traceback once): a valid video of a chamber that never ejects."""
    out = tmp_path / "weak.gif"
    argv = ["render", "--preset", "sea", "--set", "F_stall=1", "--out", str(out), "--width", "64", "--height", "128",
            "--fps", "1", "--speed", "30", "--quiet", "--json"]
    assert main(argv) == 0
    assert json.loads(capsys.readouterr().out)["frames"] == 1 and out.stat().st_size > 0


@pytest.mark.slow
def test_ctrl_c_during_a_sweep_exits_130_with_one_line(tmp_path):
    """A real SIGINT to a running `ventricle sweep` (rigid-body cycles, seconds each)."""
    import time

    cmd = [sys.executable, "-m", "softventricle.scripts.cli", "sweep", "--preset", "tcpa", "--backend", "rigid",
           "--param", "I", "--values", ",".join(["0.45"] * 20), "--plot", "sweep.png"]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=tmp_path)
    time.sleep(3.0)
    assert proc.poll() is None
    proc.send_signal(signal.SIGINT)
    out, err = proc.communicate(timeout=REFUSAL_GUARD_S)
    assert proc.returncode == 130 and err == "ventricle sweep: interrupted; no file written\n" and out == ""
    assert list(tmp_path.iterdir()) == []
