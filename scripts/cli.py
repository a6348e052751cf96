"""The ``ventricle`` command line.

Subcommands: ``simulate``, ``sweep``, ``figures``, ``bench``, ``demo`` (and ``compare``,
``render`` from the rigid-body model; ``isometric``, ``fit``, ``design`` from the design
framework, scripts/design_cli.py). Library errors (``ValueError``) become one line on
stderr and exit code 2, never a traceback.
"""

from __future__ import annotations

import argparse
import json
import os
import sys

# offscreen rendering by default (EGL works on CPU machines through Mesa); before mujoco loads
os.environ.setdefault("MUJOCO_GL", "egl")
from pathlib import Path
from typing import Any

from tqdm import tqdm

from softventricle.models.metrics import METRIC_UNITS
from softventricle.models.parameters import PARAMETERS, get_preset, parse_assignments, with_overrides
from softventricle.models.simulate import SOLVERS, CycleResult, simulate

BACKENDS = ("reduced", "rigid")


class UsageError(ValueError):
    """Bad command-line usage (reported like a ValueError: one line, exit code 2)."""


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # one line, exit 2, no usage dump
        raise UsageError(f"{self.prog}: {message}")


def _params_from_args(args: argparse.Namespace):
    return with_overrides(get_preset(args.preset), parse_assignments(args.set or []))


def _run(params, args: argparse.Namespace) -> CycleResult:
    if getattr(args, "backend", "reduced") == "rigid":
        from softventricle.models.rigid import simulate_rigid

        return simulate_rigid(params, mode=args.coupling)
    return simulate(params, solver=args.solver)


def _metrics_table(rows: list[tuple[str, dict[str, float]]]) -> str:
    keys = ["EDV", "ESV", "SV", "EF", "EDP", "ESP", "P_max", "stroke_work", "t_IVC", "t_ejection", "t_IVR",
            "t_filling", "closure_error"]
    head = f"{'':>14}" + "".join(f"{k:>14}" for k in keys)
    units = f"{'':>14}" + "".join(f"{METRIC_UNITS[k]:>14}" for k in keys)
    lines = [head, units]
    for label, m in rows:
        lines.append(f"{label:>14}" + "".join(f"{m[k]:>14.4g}" for k in keys))
    return "\n".join(lines)


def cmd_simulate(args: argparse.Namespace) -> int:
    """``ventricle simulate``: one periodic cycle."""
    params = _params_from_args(args)
    result = _run(params, args)
    if args.plot:
        from softventricle.scripts import plots

        plots.plot_cycle(result.trace, args.plot, f"{params.preset.upper()} ({result.solver})")
    if args.json:
        print(json.dumps(result.to_json(with_trace=args.trace)))
    else:
        print(_metrics_table([(params.preset, result.metrics)]))
        if args.trace:
            print("t_s,P_mmHg,V_mL,Q_in_mL_s,Q_out_mL_s,P_act_mmHg,P_recoil_mmHg,phase")
            tr = result.trace
            for k in range(len(tr.t)):
                print(f"{tr.t[k]:.4f},{tr.P[k]:.5f},{tr.V[k]:.5f},{tr.Q_in[k]:.5f},{tr.Q_out[k]:.5f},"
                      f"{tr.P_act[k]:.5f},{tr.P_recoil[k]:.5f},{tr.phase[k]}")
    return 0


def _parse_values(text: str) -> list[str]:
    values = [v.strip() for v in text.split(",") if v.strip()]
    if not values:
        raise UsageError(f"--values {text!r} is malformed: expected a comma-separated list, e.g. 1,2,4")
    return values


def cmd_sweep(args: argparse.Namespace) -> int:
    """``ventricle sweep``: one cycle per value of one parameter."""
    base = _params_from_args(args)
    values = _parse_values(args.values)
    results = []
    for v in tqdm(values, desc=f"sweep {args.param}", disable=args.quiet or not sys.stderr.isatty()):
        p = with_overrides(base, {args.param: v})
        results.append((v, _run(p, args)))
    if args.plot:
        from softventricle.scripts import plots

        plots.plot_loops([(str(v), r.trace) for v, r in results], args.plot,
                         f"{base.preset.upper()} sweep of {args.param}", args.param)
    if args.json:
        out = []
        for v, r in results:
            d = r.to_json()
            d["sweep"] = {"param": args.param, "value": _number(v)}
            out.append(d)
        print(json.dumps(out))
    else:
        print(_metrics_table([(f"{args.param}={v}", r.metrics) for v, r in results]))
    return 0


def _number(v: str) -> Any:
    try:
        f = float(v)
    except ValueError:
        return v
    return int(f) if f.is_integer() and "." not in v else f


def cmd_figures(args: argparse.Namespace) -> int:
    """``ventricle figures``: the paper's panels as PNGs."""
    from softventricle.scripts.figures import make_figures

    for path in make_figures(args.out, progress=sys.stderr.isatty()):
        print(path)
    return 0


def cmd_bench(args: argparse.Namespace) -> int:
    """``ventricle bench``: solver speed and accuracy."""
    from softventricle.scripts.bench import format_bench, run_bench

    r = run_bench(quick=args.quick)
    print(json.dumps(r) if args.json else format_bench(r))
    return 0


def cmd_demo(args: argparse.Namespace) -> int:
    """The TCPA baseline cycle and the SEA preload sweep: a metrics table and PNGs."""
    from softventricle.scripts import plots

    out = Path(args.out)
    tcpa = simulate(get_preset("tcpa"))
    plots.plot_cycle(tcpa.trace, out / "tcpa_baseline.png", "TCPA baseline (S-0.47-0.75, φ_M = 4, 0.45 A)")
    rows = [("TCPA baseline", tcpa.metrics)]
    loops = []
    for x in (0.015, 0.0175, 0.020):
        r = simulate(with_overrides(get_preset("sea"), {"x_ED": x}))
        rows.append((f"SEA x_ED={x * 1e3:g}mm", r.metrics))
        loops.append((f"{x * 1e3:g} mm", r.trace))
    plots.plot_loops(loops, out / "sea_preload_sweep.png", "SEA preload sweep (Fig. 4b)", "x_ED")
    print(_metrics_table(rows))
    print(f"\nwrote {out / 'tcpa_baseline.png'} and {out / 'sea_preload_sweep.png'}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``ventricle``."""
    p = _Parser(prog="ventricle", description="Soft robotic ventricle simulator (AWK3 reduced-order model).")
    sub = p.add_subparsers(dest="command", required=True, parser_class=_Parser)
    names = ", ".join(PARAMETERS)

    def common(sp: argparse.ArgumentParser) -> None:
        sp.add_argument("--preset", required=True, help="sea or tcpa")
        sp.add_argument("--set", action="append", metavar="NAME=VALUE",
                        help=f"override a parameter (SI mechanics, mmHg/mL/s hydraulics); names: {names}, "
                             "R2_scale, PWM")
        sp.add_argument("--json", action="store_true", help="print one JSON object to stdout")
        sp.add_argument("--plot", metavar="FILE.png", help="write a PNG")
        sp.add_argument("--backend", default="reduced", choices=BACKENDS, help="reduced-order or rigid-body")
        sp.add_argument("--coupling", default="two-way", choices=("two-way", "one-way"),
                        help="rigid-body coupling: fluid load on the plate (two-way) or not (one-way)")
        sp.add_argument("--solver", default="reference", choices=SOLVERS, help="reduced-order solver")

    s = sub.add_parser("simulate", help="one periodic cycle and its P–V metrics")
    common(s)
    s.add_argument("--trace", action="store_true", help="include the cycle's arrays (t, P, V, Q, P_act, phase)")
    s.set_defaults(func=cmd_simulate)

    w = sub.add_parser("sweep", help="metrics over values of one parameter")
    common(w)
    w.add_argument("--param", required=True, help="parameter to sweep (e.g. x_ED, R2_scale, phi_M, F_ext, PWM, I)")
    w.add_argument("--values", required=True, help="comma-separated values")
    w.add_argument("--quiet", action="store_true", help="no progress bar")
    w.set_defaults(func=cmd_sweep)

    f = sub.add_parser("figures", help="the paper's P–V panels as PNGs")
    f.add_argument("--out", default="out/figures", help="output folder")
    f.set_defaults(func=cmd_figures)

    b = sub.add_parser("bench", help="solver speed and accuracy")
    b.add_argument("--json", action="store_true")
    b.add_argument("--quick", action="store_true", help="1,000 sets instead of 10,000 (smoke run)")
    b.set_defaults(func=cmd_bench)

    d = sub.add_parser("demo", help="TCPA baseline and SEA preload sweep, table and PNGs")
    d.add_argument("--out", default="out")
    d.set_defaults(func=cmd_demo)

    try:
        from softventricle.scripts.rigid_cli import add_commands
    except ImportError:
        pass
    else:
        add_commands(sub)
    from softventricle.scripts.design_cli import add_commands as add_design_commands

    add_design_commands(sub)
    from softventricle.scripts.control_cli import add_commands as add_control_commands

    add_control_commands(sub)
    return p


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``ventricle`` console script."""
    try:
        args = build_parser().parse_args(argv)
        return int(args.func(args) or 0)
    except ValueError as exc:  # library errors and usage errors: one line, exit 2
        print(f"error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
