"""CLI adapter for the rigid-body model.

``ventricle compare``, ``ventricle render`` and the rigid-body half of ``ventricle bench``.

``scripts/cli.py`` calls :func:`add_commands` on its subparsers; each handler takes the
parsed arguments and returns an exit code. Library ``ValueError``s propagate (the main CLI
prints them as one line on stderr and exits with 2). With ``--json`` the handlers print one
JSON document on stdout and nothing else there.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from dataclasses import asdict, replace
from dataclasses import fields as dataclass_fields
from typing import Any

import numpy as np

from softventricle.models.physics import mjcf
from softventricle.models.physics.metrics import METRIC_UNITS
from softventricle.models.physics.mjcf import RigidConfig
from softventricle.models.physics.parameters import get_preset, with_overrides
from softventricle.models.physics.rigid import MODE_EFFECTS, RigidVentricle, run_cycle, simulate_rigid
from softventricle.models.physics.simulate import simulate
from softventricle.scripts.common import (
    TABLE_KEYS,
    add_coupling_option,
    add_model_options,
    add_output_options,
    add_sweep_options,
    check_plot,
    make_parent,
    mkdir_worded,
    not_with,
    params_from_args,
    parse_values,
    resolve_backend,
)


def add_commands(subparsers: argparse._SubParsersAction) -> None:
    """Register ``compare`` and ``render`` on the main parser's subparsers."""
    p = subparsers.add_parser(
        "compare",
        help="reduced-order vs rigid-body model on the same scenarios",
        description="Run the same scenarios in the reduced-order and the rigid-body model; "
        "print the metric differences (or --json) and optionally plot the P-V loops overlaid.",
    )
    add_model_options(p)
    add_sweep_options(p, required=False)
    add_coupling_option(p)
    p.add_argument("--physics-dt", type=float, default=1e-3, help="rigid-body physics step (s)")
    fields_ = ", ".join(f.name for f in dataclass_fields(RigidConfig))
    p.add_argument("--rigid", action="append", default=[], metavar="NAME=VALUE",
                   help=f"a rigid-body number the paper does not give, each name once (mjcf.RigidConfig: {fields_})")
    add_output_options(p)
    p.set_defaults(func=cmd_compare, handler=cmd_compare)

    from softventricle.envs import scenery
    from softventricle.envs.video import LIMITS, check_option

    def limited(name: str, kind: type):
        def parse(text: str):
            try:
                value = kind(text)
            except ValueError:
                what = "a whole number" if kind is int else "a number"
                raise argparse.ArgumentTypeError(f"{name}={text!r} is not {what}") from None
            try:
                check_option(name, value)
            except ValueError as exc:
                raise argparse.ArgumentTypeError(str(exc)) from None
            return value

        return parse

    r = subparsers.add_parser(
        "render",
        help="offscreen video (or stills) of the rigid-body model with its P-V loop",
        description="Render the rig (frame, bellows, springs or TCPAs coloured by temperature, valves, "
        "reservoir, end stop) offscreen (MUJOCO_GL=egl by default), with the P-V loop drawn as it is "
        "traced. The SEA preset has no parallel springs: add them with --set phi_M=2. The file appears "
        "at --out only once it is complete; Ctrl-C stops with exit code 130 and leaves nothing there.",
    )
    add_model_options(r, preset_required=False)
    lo, hi, _ = LIMITS["cycles"]
    r.add_argument("--cycles", type=limited("cycles", int), default=None,
                   help=f"cycles to render ({lo:g}-{hi:g}; default 1)")
    out = r.add_mutually_exclusive_group(required=True)
    out.add_argument("--out", help="output file, .mp4 or .gif (with --preset)")
    out.add_argument(
        "--stills",
        metavar="DIR",
        help="instead, write the five PNG stills of docs/rigid.md to DIR (presets and cameras are fixed; "
        "only --width, --height, --coupling, --mkdir and --json apply)",
    )
    add_output_options(r, plot=False, quiet=True)
    add_coupling_option(r)
    r.add_argument(
        "--camera",
        choices=scenery.CAMERAS,
        default=None,
        help=f"named camera: front (three-quarter view), side, end_stop (close-up); default {scenery.DEFAULT_CAMERA}",
    )
    r.add_argument("--traces", action="store_true", help="add P(t) and V(t) traces below the P-V loop")
    r.add_argument("--width", type=limited("width", int), default=480, help="3-D view width (pixels, even)")
    r.add_argument(
        "--height", type=limited("height", int), default=480, help="3-D view and panel height (pixels, even)"
    )
    r.add_argument("--fps", type=limited("fps", float), default=None, help="video frames per second (default 30)")
    r.add_argument("--speed", type=limited("speed", float), default=None,
                   help="simulated seconds per video second (default 5)")
    r.set_defaults(func=cmd_render, handler=cmd_render)


DAMPING_RATIOS: tuple[float, ...] = (0.2, 0.5, 1.0)
"""The plate's structural damping ratios the paper cannot pin down; compare reports the spread."""

SPREAD_KEYS: tuple[str, ...] = ("SV", "EDV", "ESV", "P_max", "t_IVC", "t_ejection", "t_IVR", "t_filling")
"""The metrics whose spread over the damping ratios compare reports."""


def relative_difference(metrics: dict[str, float], reference: dict[str, float]) -> dict[str, float | None]:
    """(metric − reference)/|reference| per metric; None where the reference is 0 (to 1e-12)."""
    return {k: (metrics[k] - reference[k]) / abs(reference[k]) if abs(reference[k]) > 1e-12 else None
            for k in reference}


def rigid_config_from_args(args: argparse.Namespace) -> RigidConfig:
    """The default :class:`RigidConfig` with ``--rigid NAME=VALUE`` applied (each name once, checked)."""
    overrides: dict[str, str] = {}
    for item in getattr(args, "rigid", None) or []:
        name, sep, value = item.partition("=")
        name = name.strip()
        if not sep or not name:
            raise ValueError(f"--rigid {item!r} is not NAME=VALUE")
        if name in overrides:
            raise ValueError(f"--rigid {name} is given twice: give each name once")
        overrides[name] = value.strip()
    try:
        return mjcf.config_with_overrides(RigidConfig(), overrides)
    except ValueError as exc:
        raise ValueError(f"--rigid: {exc}") from None


def compare_scenarios(
    params, param: str | None = None, values: list | None = None, mode: str = "two-way", physics_dt: float = 1e-3,
    config: RigidConfig | None = None,
) -> tuple[dict[str, Any], list]:
    """The ``compare --json`` document (reduced vs rigid, effect by effect, per scenario) and the loops.

    Per scenario: the reduced model (the reference solver; TCPAs through the thermal state, as
    every physics interface drives them), the rigid model's quasi-static limit (no mechanical
    effect, ``effects=()``), the full model of ``mode`` (every effect it stands for), and for
    each of those effects the model with that effect *alone* and the full model *without* it,
    each as metrics and as relative differences from the reduced model: a difference between
    the backends is attributed to an effect when it vanishes without it. The rigid model also
    runs at each damping ratio of :data:`DAMPING_RATIOS` (``damping_spread``: min, max, spread
    per metric of :data:`SPREAD_KEYS`), a number the paper does not give.

    Returns:
        ``(doc, loops)`` with ``doc = {"preset", "mode", "effects", "physics_dt", "rigid_config", "damping_ratios",
        "scenarios": [{"param", "value", "reduced", "quasi_static", "rigid", "difference",
        "relative": {"quasi_static", "full", "alone": {effect: ...}, "without": {effect: ...}},
        "alone": {effect: metrics}, "without": {effect: metrics}, "damping_spread"}], "metric_units"}``
        and ``loops`` a list of ``(param, value, reduced_trace, rigid_trace)``.

    Raises:
        ValueError: for --param without --values (or the reverse) or invalid values.
    """
    if (param is None) != (values is None):
        raise ValueError("--param and --values go together: give both or neither")
    settings = [(None, None)] if param is None else [(param, v) for v in values]
    points = [(name, raw, params if name is None else with_overrides(params, {name: raw})) for name, raw in settings]
    default = config or RigidConfig()
    full = MODE_EFFECTS[mode]
    for _, _, p in points:  # every scenario's rigid model checked before anything is simulated
        mjcf.check_rigid(p, default, physics_dt)
    scenarios, loops = [], []
    for name, raw, p in points:
        red = simulate(with_overrides(p, {"drive": "thermal"}) if p.kind == "tcpa" else p)

        def rigid(effects, config=default, p=p):
            return simulate_rigid(p, effects=effects, physics_dt=physics_dt, config=config)

        rig, quasi = rigid(full), rigid(())
        alone = {e: rigid((e,)).metrics for e in full}
        without = {e: rigid(tuple(x for x in full if x != e)).metrics for e in full}
        runs = [rig] + [rigid(full, replace(default, damping_ratio=z)) for z in DAMPING_RATIOS
                        if z != default.damping_ratio]
        spread = {}
        for k in SPREAD_KEYS:
            vals = [r.metrics[k] for r in runs]
            spread[k] = {"min": min(vals), "max": max(vals), "spread": max(vals) - min(vals)}
        value = None if name is None else (p.get(name) if name not in ("R2_scale", "PWM", "EDV") else float(raw))
        ref = red.metrics
        scenarios.append({
            "param": name,
            "value": value,
            "reduced": ref,
            "quasi_static": quasi.metrics,
            "rigid": rig.metrics,
            "difference": {k: rig.metrics[k] - ref[k] for k in ref},
            "alone": alone,
            "without": without,
            "relative": {
                "quasi_static": relative_difference(quasi.metrics, ref),
                "full": relative_difference(rig.metrics, ref),
                "alone": {e: relative_difference(m, ref) for e, m in alone.items()},
                "without": {e: relative_difference(m, ref) for e, m in without.items()},
            },
            "damping_spread": spread,
        })
        loops.append((name, value, red.trace, rig.trace))
    doc = {
        "preset": params.preset,
        "mode": mode,
        "effects": list(full),
        "physics_dt": physics_dt,
        "rigid_config": asdict(default),
        "damping_ratios": list(DAMPING_RATIOS),
        "scenarios": scenarios,
        "metric_units": METRIC_UNITS,
    }
    return doc, loops


def _plot(loops: list, path, title: str) -> None:
    from softventricle.scripts.plots import plt, save_figure

    fig, ax = plt.subplots(figsize=(6.4, 4.8), dpi=120)
    for i, (name, value, red, rig) in enumerate(loops):
        color = f"C{i}"
        label = "preset" if name is None else f"{name}={value:g}" if isinstance(value, float) else f"{name}={value}"
        ax.plot(red.V, red.P, color=color, lw=1.5, label=f"{label} reduced")
        ax.plot(rig.V, rig.P, color=color, lw=1.5, ls="--", label=f"{label} rigid")
    ax.set_xlabel("V (mL)")
    ax.set_ylabel("P (mmHg)")
    ax.set_title(title)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    fig.tight_layout()
    save_figure(fig, path)


def cmd_compare(args: argparse.Namespace) -> int:
    """``ventricle compare``: prints a table (or --json); exit code 0."""
    resolve_backend(args)
    params = params_from_args(args)
    mjcf.check_physics_dt(args.physics_dt)
    values = None if args.values is None else parse_values(args.values)
    config = rigid_config_from_args(args)
    plot = check_plot(args)
    doc, loops = compare_scenarios(params, args.param, values, args.coupling, args.physics_dt, config)
    if plot:
        make_parent(plot, args)
        _plot(loops, plot, f"{params.preset.upper()}: reduced-order (solid) vs rigid-body {args.coupling} (dashed)")
    if args.json:
        json.dump(doc, sys.stdout)
        sys.stdout.write("\n")
        return 0
    effects = doc["effects"]
    for sc in doc["scenarios"]:
        head = "preset" if sc["param"] is None else f"{sc['param']} = {sc['value']}"
        print(f"{params.preset.upper()} {head}: reduced-order vs rigid-body ({args.coupling}: {', '.join(effects)})")
        cols = "".join(f" {'no ' + e:>14s}" for e in effects)
        print(f"  {'metric':12s} {'unit':8s} {'reduced':>10s} {'rigid':>10s} {'rigid/red':>10s} "
              f"{'quasi-st.':>10s}{cols}   [ζ spread]")
        rel = sc["relative"]

        def pct(x):
            return "       n/a" if x is None else f"{x * 100:+9.2f}%"

        for k in TABLE_KEYS:
            a, b = sc["reduced"][k], sc["rigid"][k]
            without = "".join(f" {pct(rel['without'][e][k]):>14s}" for e in effects)
            sp = sc["damping_spread"].get(k)
            zs = f"  [{sp['min']:.4g}, {sp['max']:.4g}]" if sp else ""
            print(f"  {k:12s} {METRIC_UNITS[k]:8s} {a:10.4g} {b:10.4g} {pct(rel['full'][k])} "
                  f"{pct(rel['quasi_static'][k])}{without}{zs}")
        zs = ", ".join(f"{z:g}" for z in doc["damping_ratios"])
        print("  rigid/red: the full rigid model's difference from the reduced model; quasi-st.: the rigid model "
              "with no mechanical effect; 'no X': the full model without effect X (a difference that vanishes there "
              f"comes from X); [ζ spread]: the rigid model over the plate's damping ratio ζ ∈ {{{zs}}} (not in the "
              "paper)")
    if plot:
        print(f"wrote {plot}")
    return 0


def cmd_render(args: argparse.Namespace) -> int:
    """``ventricle render``: writes the video (or the stills); exit code 0.

    Every option and the output path are checked before anything is simulated. An
    interrupted render leaves no file at ``--out`` (see ``VideoWriter``); the ``ventricle``
    entry point turns Ctrl-C into exit code 130 and SIGTERM into 143, with one line.
    """
    from softventricle.envs import scenery
    from softventricle.envs.video import check_output
    from softventricle.scripts.render import check_stills_dir, render_stills, render_video

    resolve_backend(args)
    if args.stills is not None:
        not_with(args, "--stills", {"preset": None, "set": [], "cycles": None, "camera": None, "traces": False,
                                    "fps": None, "speed": None})
        with mkdir_worded():
            stills_dir = check_stills_dir(args.stills, args.mkdir)
        make_parent(stills_dir, args, is_dir=True)  # undone if interrupted
        paths = render_stills(args.stills, width=args.width, height=args.height, mode=args.coupling, mkdir=args.mkdir)
        if args.json:
            json.dump({"stills": [str(p) for p in paths]}, sys.stdout)
            sys.stdout.write("\n")
        else:
            for path in paths:
                print(f"wrote {path}")
        return 0
    with mkdir_worded():
        out = check_output(args.out, args.mkdir)  # before anything is simulated
    params = params_from_args(args)
    make_parent(out, args)  # undone if interrupted
    info = render_video(
        params,
        args.out,
        cycles=1 if args.cycles is None else args.cycles,
        mode=args.coupling,
        width=args.width,
        height=args.height,
        fps=30.0 if args.fps is None else args.fps,
        speed=5.0 if args.speed is None else args.speed,
        progress=not args.quiet and not args.json and sys.stderr.isatty(),
        camera=scenery.DEFAULT_CAMERA if args.camera is None else args.camera,
        traces=args.traces,
        mkdir=args.mkdir,
    )
    if args.json:
        json.dump(info, sys.stdout)
        sys.stdout.write("\n")
    else:
        h, w = info["size"]
        print(
            f"wrote {info['path']}: {info['frames']} frames of {w}x{h} at {info['fps']:g} fps in {info['wall_s']:.1f} s"
        )
    return 0


# --------------------------------------------------------------------------- bench


def _cycle_snapshots(sim: RigidVentricle, protocol) -> list[tuple[np.ndarray, float]]:
    """MuJoCo's integration state at every control step of one cycle from rest.

    Each snapshot holds the controls and applied forces, with the SEA brake's target (m).
    """
    import mujoco

    m, d = sim.model, sim.data
    spec = mujoco.mjtState.mjSTATE_INTEGRATION
    out = []
    sim.reset()
    for _ in range(protocol.steps_per_cycle):
        sim.step(protocol(sim.readouts()))
        buf = np.empty(mujoco.mj_stateSize(m, spec))
        mujoco.mj_getState(m, d, buf, spec)
        out.append((buf, float(m.eq_data[sim.brake_id, 0]) if sim.kind == "sea" else 0.0))
    return out


def _replay_mj_steps(sim: RigidVentricle, snapshots: list[tuple[np.ndarray, float]]) -> float:
    """Seconds spent in bare ``mj_step`` calls from a Python loop, ``n_sub`` from each snapshot.

    That is the mechanics of the coupled cycle without the coupling; the restores are not timed.
    """
    import mujoco

    m, n_sub = sim.model, sim.n_sub
    d = mujoco.MjData(m)
    spec = mujoco.mjtState.mjSTATE_INTEGRATION
    step, clock = mujoco.mj_step, time.perf_counter
    brake = sim.brake_id if sim.kind == "sea" else None
    total = 0.0
    for buf, lock in snapshots:
        mujoco.mj_setState(m, d, buf, spec)
        if brake is not None:
            m.eq_data[brake, 0] = lock
        t0 = clock()
        for _ in range(n_sub):
            step(m, d)
        total += clock() - t0
    return total


def run_rigid_bench(repeats: int = 5, render_frames: int = 120, preset: str = "tcpa") -> dict[str, Any]:
    """Rigid-body benchmark, measured side by side in one process (medians of ``repeats``).

    Keys: ``rigid_realtime_factor`` (simulated s per wall s, one two-way TCPA cycle under the
    paper's protocol at 1 ms physics, 10 ms control),
    ``bare_mj_step_trajectory_per_s`` (the same model's mj_step called from a Python loop along
    the coupled cycle's own trajectory, restored at every control step, no coupling),
    ``bare_mj_step_per_s`` (the same from rest with nothing driven), ``coupled_step_per_s``,
    ``coupling_overhead`` (coupled / bare-trajectory time per step; what the coupling adds to
    the same mechanics) and ``coupling_overhead_vs_rest`` = ``rigid_cycle_vs_bare_mj_step``
    (the coupled cycle / bare mj_step from rest for the same number of steps; goal ≤ 1.35),
    ``rigid_cycle_python_loop_vs_bare_mj_step`` (the same on the Python step loop, ``loop="python"``),
    ``render_fps`` (the video path: 480x480 view of the rig plus the 480x480 P-V panel, 960x480),
    ``bare_render_fps`` and ``render_cost_ratio`` (MuJoCo's bare render of the physics model
    at the same view size, measured side by side), and ``cycle_wall_s``,
    ``bare_mj_step_nstep_per_s`` (mj_step's own C loop), ``sea_realtime_factor``, ``goals``.
    """
    import mujoco

    from softventricle.models.physics.protocols import PaperProtocol
    from softventricle.scripts.render_bench import measure_render_fps

    params = get_preset(preset)
    sim = RigidVentricle(params, mode="two-way", physics_dt=1e-3)
    reference = RigidVentricle(params, mode="two-way", physics_dt=1e-3, loop="python")
    protocol = PaperProtocol(params, sim.control_dt)
    m = sim.model
    n = protocol.steps_per_cycle * sim.n_sub
    bare, bare_c, coupled, replay, python_loop = [], [], [], [], []
    step = mujoco.mj_step
    snapshots = _cycle_snapshots(sim, protocol)  # also the warm-up
    for _ in range(repeats):
        replay.append(_replay_mj_steps(sim, snapshots))
        d = mujoco.MjData(m)
        t0 = time.perf_counter()
        for _ in range(n):
            step(m, d)
        bare.append(time.perf_counter() - t0)
        d = mujoco.MjData(m)
        t0 = time.perf_counter()
        mujoco.mj_step(m, d, nstep=n)
        bare_c.append(time.perf_counter() - t0)
        sim.reset()
        t0 = time.perf_counter()
        run_cycle(sim, protocol)
        coupled.append(time.perf_counter() - t0)
        reference.reset()
        t0 = time.perf_counter()
        run_cycle(reference, protocol)
        python_loop.append(time.perf_counter() - t0)
    sea_params = get_preset("sea")
    sea = RigidVentricle(sea_params, mode="two-way")
    sea_protocol = PaperProtocol(sea_params, sea.control_dt)
    sea_t = []
    for _ in range(max(1, repeats // 2)):
        sea.reset()
        t0 = time.perf_counter()
        run_cycle(sea, sea_protocol)
        sea_t.append(time.perf_counter() - t0)
    med = statistics.median
    t_cyc = med(coupled)
    out = {
        "preset": preset,
        "physics_dt": sim.dt,
        "steps_per_cycle": n,
        "repeats": repeats,
        "rigid_realtime_factor": sim.c.t_cycle / t_cyc,
        "cycle_wall_s": t_cyc,
        "bare_mj_step_per_s": n / med(bare),
        "bare_mj_step_nstep_per_s": n / med(bare_c),
        "bare_mj_step_trajectory_per_s": n / med(replay),
        "coupled_step_per_s": n / t_cyc,
        "coupling_overhead": t_cyc / med(replay),
        "coupling_overhead_vs_rest": t_cyc / med(bare),
        # the rigid backend's cycle against bare mj_step on the same model, the same number of
        # steps, measured side by side (the absolute cycle time depends on the machine's load)
        "rigid_cycle_vs_bare_mj_step": t_cyc / med(bare),
        # the same cycle on the Python step loop (the reference), for what the compiled loop saves
        "rigid_cycle_python_loop_vs_bare_mj_step": med(python_loop) / med(bare),
        "sea_realtime_factor": sea.c.t_cycle / med(sea_t),
        "render_size": [480, 960],
    }
    out.update(measure_render_fps(params, 480, 480, frames=render_frames, repeats=max(1, min(3, repeats))))
    out["goals"] = {
        "coupling_overhead<=2": out["coupling_overhead"] <= 2.0,
        "rigid_cycle_vs_bare_mj_step<=1.35": out["rigid_cycle_vs_bare_mj_step"] <= 1.35,
        "render_fps>=60": out["render_fps"] >= 60.0,
    }
    return out


def format_bench(result: dict[str, Any]) -> str:
    """Human-readable lines for the rigid-body bench keys."""
    r = result
    return "\n".join(
        [
            f"rigid-body ({r['preset']}, two-way, dt={r['physics_dt'] * 1e3:g} ms, median of {r['repeats']}):",
            f"  one {r['steps_per_cycle'] * r['physics_dt']:g} s cycle in {r['cycle_wall_s'] * 1e3:.1f} ms wall: "
            f"real-time factor {r['rigid_realtime_factor']:.0f}",
            f"  bare mj_step along the cycle {r['bare_mj_step_trajectory_per_s'] / 1e3:.0f} k/s, "
            f"from rest {r['bare_mj_step_per_s'] / 1e3:.0f} k/s "
            f"(C loop {r['bare_mj_step_nstep_per_s'] / 1e3:.0f} k/s), "
            f"coupled {r['coupled_step_per_s'] / 1e3:.0f} k/s: coupling overhead {r['coupling_overhead']:.2f}x "
            f"({r['rigid_cycle_vs_bare_mj_step']:.2f}x against the bare step from rest: rigid_cycle_vs_bare_mj_step, "
            f"goal ≤ 1.35; the Python step loop {r['rigid_cycle_python_loop_vs_bare_mj_step']:.2f}x)",
            f"  SEA real-time factor {r['sea_realtime_factor']:.0f}",
            f"  render {r['render_size'][1]}x{r['render_size'][0]} (480x480 view of the rig + P-V panel): "
            f"{r['render_fps']:.0f} frames/s; bare MuJoCo render of the physics model "
            f"{r['bare_render_fps']:.0f} frames/s ({r['render_cost_ratio']:.1f}x the cost)",
        ]
    )
