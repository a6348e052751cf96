"""The ``ventricle`` command line.

Subcommands: ``simulate``, ``sweep``, ``figures``, ``bench``, ``demo`` (and ``compare``,
``render`` from the rigid-body model; ``isometric``, ``fit``, ``design`` from the design
framework, scripts/design_cli.py). Library errors (``ValueError``) become one line on
stderr and exit code 2, never a traceback; Ctrl-C exits with 130 and one line (SIGTERM
143), also while the modules are still loading (scripts/entry.py, the console script). The
options every subcommand shares are in scripts/common.py.
"""

from __future__ import annotations

if __name__ == "__main__":  # `python -m softventricle.scripts.cli`: a signal during the imports below is one line
    from softventricle.scripts.entry import stop_on_signals

    stop_on_signals()

import argparse  # noqa: E402
import json  # noqa: E402
import os  # noqa: E402
import signal  # noqa: E402
import sys  # noqa: E402
import threading  # noqa: E402
import warnings  # noqa: E402

# offscreen rendering by default (EGL works on CPU machines through Mesa); before mujoco loads
os.environ.setdefault("MUJOCO_GL", "egl")
from tqdm import tqdm  # noqa: E402

from softventricle import __version__  # noqa: E402
from softventricle.models.physics.parameters import get_preset, with_overrides  # noqa: E402
from softventricle.models.physics.simulate import SOLVERS, CycleResult, simulate  # noqa: E402
from softventricle.scripts.common import (  # noqa: E402
    UsageError,
    add_coupling_option,
    add_model_options,
    add_output_options,
    add_sweep_options,
    check_out_dir,
    check_plot,
    make_parent,
    metrics_table,
    number,
    params_from_args,
    resolve_backend,
    sweep_points,
    undo_outputs,
)

BACKENDS = ("reduced", "rigid")


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # one line, exit 2, no usage dump
        raise UsageError(f"{self.prog}: {message}")


def _run(params, args: argparse.Namespace) -> CycleResult:
    if args.backend == "rigid":
        from softventricle.models.physics.rigid import simulate_rigid

        return simulate_rigid(params, mode=args.coupling)
    return simulate(params, solver=args.solver)


def cmd_simulate(args: argparse.Namespace) -> int:
    """``ventricle simulate``: one periodic cycle."""
    resolve_backend(args)
    params = params_from_args(args)
    plot = check_plot(args)
    result = _run(params, args)
    if plot:
        from softventricle.scripts import plots

        make_parent(plot, args)
        plots.plot_cycle(result.trace, plot, f"{params.preset.upper()} ({result.solver})")
    if args.json:
        print(json.dumps(result.to_json(with_trace=args.trace)))
    else:
        print(metrics_table([(params.preset, result.metrics)]))
        if args.trace:
            print("t_s,P_mmHg,V_mL,Q_in_mL_s,Q_out_mL_s,P_act_mmHg,P_recoil_mmHg,phase")
            tr = result.trace
            for k in range(len(tr.t)):
                print(f"{tr.t[k]:.4f},{tr.P[k]:.5f},{tr.V[k]:.5f},{tr.Q_in[k]:.5f},{tr.Q_out[k]:.5f},"
                      f"{tr.P_act[k]:.5f},{tr.P_recoil[k]:.5f},{tr.phase[k]}")
    return 0


def cmd_sweep(args: argparse.Namespace) -> int:
    """``ventricle sweep``: one cycle per value of one parameter (every value checked first)."""
    resolve_backend(args)
    base = params_from_args(args)
    points = sweep_points(base, args.param, args.values)
    plot = check_plot(args)
    if getattr(args, "solver", None) == "batched":
        # every value in one batched solve (a sweep shares the cycle's timing, drive and kind)
        from softventricle.models.physics.simulate import simulate_batch

        results = list(zip([v for v, _ in points], simulate_batch([p for _, p in points]), strict=True))
    else:
        results = []
        for v, p in tqdm(points, desc=f"sweep {args.param}", disable=args.quiet or not sys.stderr.isatty()):
            results.append((v, _run(p, args)))
    if plot:
        from softventricle.scripts import plots

        make_parent(plot, args)
        plots.plot_loops([(str(v), r.trace) for v, r in results], plot,
                         f"{base.preset.upper()} sweep of {args.param}", args.param)
    if args.json:
        out = []
        for v, r in results:
            d = r.to_json()
            d["sweep"] = {"param": args.param, "value": number(v)}
            out.append(d)
        print(json.dumps(out))
    else:
        print(metrics_table([(f"{args.param}={v}", r.metrics) for v, r in results]))
    return 0


def cmd_figures(args: argparse.Namespace) -> int:
    """``ventricle figures``: the paper's panels as PNGs."""
    from softventricle.scripts.figures import make_figures

    out = check_out_dir(args)
    make_parent(out, args, is_dir=True)
    for path in make_figures(out, progress=sys.stderr.isatty() and not args.quiet):
        print(path)
    return 0


def cmd_bench(args: argparse.Namespace) -> int:
    """``ventricle bench``: solver speed and accuracy."""
    from softventricle.scripts.bench import format_bench, format_million, run_bench, run_million

    if args.million:
        r = run_million(n_sets=100_000 if args.quick else 1_000_000)
        print(json.dumps(r) if args.json else format_million(r))
        return 0
    r = run_bench(quick=args.quick)
    print(json.dumps(r) if args.json else format_bench(r))
    return 0


def cmd_demo(args: argparse.Namespace) -> int:
    """The TCPA baseline cycle and the SEA preload sweep: a metrics table and PNGs (written last)."""
    from softventricle.scripts import plots

    out = check_out_dir(args)
    tcpa = simulate(get_preset("tcpa"))
    rows = [("TCPA baseline", tcpa.metrics)]
    loops = []
    for x in (0.015, 0.0175, 0.020):
        r = simulate(with_overrides(get_preset("sea"), {"x_ED": x}))
        rows.append((f"SEA x_ED={x * 1e3:g}mm", r.metrics))
        loops.append((f"{x * 1e3:g} mm", r.trace))
    make_parent(out, args, is_dir=True)
    plots.plot_cycle(tcpa.trace, out / "tcpa_baseline.png", "TCPA baseline (S-0.47-0.75, φ_M = 4, 0.45 A)")
    plots.plot_loops(loops, out / "sea_preload_sweep.png", "SEA preload sweep (Fig. 4b)", "x_ED")
    print(metrics_table(rows))
    print(f"\nwrote {out / 'tcpa_baseline.png'} and {out / 'sea_preload_sweep.png'}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``ventricle``."""
    p = _Parser(prog="ventricle", description="Soft robotic ventricle simulator (AWK3 reduced-order model and "
                "MuJoCo rigid-body model).")
    p.add_argument("--version", action="version", version=f"ventricle {__version__}")
    sub = p.add_subparsers(dest="command", required=True, parser_class=_Parser)

    def model(sp: argparse.ArgumentParser, quiet: bool = False) -> None:
        add_model_options(sp)
        add_output_options(sp, quiet=quiet)
        sp.add_argument("--backend", default="reduced", choices=BACKENDS, help="reduced-order or rigid-body")
        add_coupling_option(sp)
        sp.add_argument("--solver", default=None, choices=SOLVERS,
                        help="reduced-order solver (default reference; --backend reduced only)")

    s = sub.add_parser("simulate", help="one periodic cycle and its P–V metrics")
    model(s)
    s.add_argument("--trace", action="store_true", help="include the cycle's arrays (t, P, V, Q, P_act, phase)")
    s.set_defaults(func=cmd_simulate)

    w = sub.add_parser("sweep", help="metrics over values of one parameter")
    model(w, quiet=True)
    add_sweep_options(w)
    w.set_defaults(func=cmd_sweep)

    f = sub.add_parser("figures", help="the paper's P–V panels as PNGs")
    f.add_argument("--out", default="out/figures", help="output folder (must exist unless --mkdir)")
    add_output_options(f, json=False, plot=False, quiet=True)
    f.set_defaults(func=cmd_figures)

    b = sub.add_parser("bench", help="solver speed and accuracy")
    add_output_options(b, plot=False, mkdir=False)
    b.add_argument("--quick", action="store_true", help="1,000 sets instead of 10,000 (smoke run)")
    b.add_argument("--million", action="store_true",
                   help="only 10^6 periodic TCPA sets in chunks of 20,000 (bounded memory): wall time, peak RSS")
    b.set_defaults(func=cmd_bench)

    d = sub.add_parser("demo", help="TCPA baseline and SEA preload sweep, table and PNGs")
    d.add_argument("--out", default="out", help="output folder (must exist unless --mkdir)")
    add_output_options(d, json=False, plot=False)
    d.set_defaults(func=cmd_demo)

    from softventricle.scripts.design_cli import add_commands as add_design_commands
    from softventricle.scripts.rigid_cli import add_commands as add_rigid_commands

    add_rigid_commands(sub)
    add_design_commands(sub)
    from softventricle.scripts.control_cli import add_commands as add_control_commands

    add_control_commands(sub)
    return p


class _Terminated(BaseException):
    """SIGTERM (handled like Ctrl-C: atomic writers leave nothing at the output path)."""


def _stop_once(signum, frame) -> None:
    """Raise the signal's exception once; later SIGINTs and SIGTERMs wait until it is handled.

    A second Ctrl-C (or a SIGTERM forwarded with it, as ``timeout`` does) arriving while the
    command cleans up would otherwise replace the first exception, and its note of what was
    kept, by one that says nothing was.
    """
    for other in (signal.SIGINT, signal.SIGTERM):
        signal.signal(other, signal.SIG_IGN)
    raise KeyboardInterrupt if signum == signal.SIGINT else _Terminated


def _one_line_warning(message, category, filename, lineno, file=None, line=None) -> None:
    print(f"warning: {message}", file=sys.stderr)


def _stopped(exc: BaseException) -> str:
    """What an interrupted command left: the note the command added, or that no file was written."""
    notes = getattr(exc, "__notes__", None)
    return notes[-1] if notes else "no file written"


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``ventricle`` console script.

    Exit codes: 0 done; 2 a library or usage error (one line on stderr, no traceback);
    130 Ctrl-C and 143 SIGTERM (one line; no output file is left behind, every writer being
    atomic and what a command added to its output directories removed again); 141 a closed
    stdout pipe. Warnings print as one line each.
    """
    import mujoco  # loaded with the rigid-body commands anyway

    parser = build_parser()  # imports every subcommand: still under the console script's signal handlers
    command = "ventricle"
    args = None
    done = False
    # MuJoCo's physics warnings are ValueErrors from RigidVentricle.step (one line); not printed twice
    mujoco_warning = mujoco.get_mju_user_warning()
    mujoco.set_mju_user_warning(lambda message: None)
    main_thread = threading.current_thread() is threading.main_thread()
    previous = {signal.SIGTERM: signal.signal(signal.SIGTERM, _stop_once),
                signal.SIGINT: signal.signal(signal.SIGINT, _stop_once)} if main_thread else {}
    try:
        with warnings.catch_warnings():
            warnings.showwarning = _one_line_warning
            args = parser.parse_args(argv)
            command = f"ventricle {args.command}"
            code = int(args.func(args) or 0)
            done = True
            return code
    except ValueError as exc:  # library errors and usage errors: one line, exit 2
        undo_outputs(args)
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:  # a file that cannot be read or written, a full disk
        if isinstance(exc, BrokenPipeError):  # `ventricle ... | head`: stop quietly
            sys.stdout = open(os.devnull, "w")  # noqa: SIM115 - stdout stays open to the end
            return 141
        undo_outputs(args)
        where = f" {exc.filename!r}" if exc.filename else ""
        print(f"error: {command}:{where} {exc.strerror or exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt as exc:
        undo_outputs(args)
        print(f"{command}: interrupted; {_stopped(exc)}", file=sys.stderr)
        return 130
    except _Terminated as exc:
        undo_outputs(args)
        print(f"{command}: terminated; {_stopped(exc)}", file=sys.stderr)
        return 143
    finally:
        if not done:
            undo_outputs(args)
        mujoco.set_mju_user_warning(mujoco_warning)
        for signum, handler in previous.items():
            signal.signal(signum, handler)


if __name__ == "__main__":
    sys.exit(main())
