"""CLI adapter for the cycle controllers: ``ventricle train`` and ``ventricle evaluate``.

``scripts/cli.py`` calls :func:`add_commands` on its subparsers. Library ``ValueError``s
propagate (the main CLI prints one line on stderr and exits with 2). With ``--json``,
``evaluate`` prints one JSON document on stdout and nothing else there; progress bars go to
stderr, only on a terminal. docs/controllers.md describes the controllers and the protocol.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import sys
from pathlib import Path
from typing import Any

import numpy as np

from softventricle.controllers import evaluate as ev
from softventricle.controllers import rl
from softventricle.envs.targets import TARGET_SETS, library_targets
from softventricle.envs.ventricle_env import BACKENDS, resolve_target
from softventricle.models.datafiles import check_output_path
from softventricle.scripts.common import add_output_options, check_plot, make_parent

PRESETS = ("tcpa", "sea")


def add_commands(subparsers: argparse._SubParsersAction) -> None:
    """Register ``train`` and ``evaluate`` on the main parser's subparsers."""
    t = subparsers.add_parser(
        "train", help="train a PPO or SAC policy on the vectorised environment",
        description="Train a policy (stable-baselines3) with seeded, atomically written checkpoints, an "
        "evaluation callback, a CSV log (progress.csv) and a progress bar. Ends with policy.zip and policy.json "
        "in --out.")
    t.add_argument("--preset", required=True, choices=PRESETS)
    t.add_argument("--algo", required=True, choices=rl.ALGOS)
    t.add_argument("--level", default="cycle", choices=rl.LEVELS,
                   help="cycle (default, the shipped policy's): the schedule's knobs once per cycle, correcting the "
                   "nominal optimum; step: the actuator command every 0.5 s")
    t.add_argument("--steps", type=int, help="total environment steps: cycles at the cycle level (default "
                   f"{rl.CYCLE_STEPS['ppo']:,} for PPO), decisions at the step level (default "
                   f"{rl.DEFAULT_STEPS['ppo']:,})")
    t.add_argument("--backend", default="reduced", choices=BACKENDS,
                   help="reduced (native vector env, default) or rigid (sub-envs stepped in turn, ~50x slower)")
    t.add_argument("--out", help="run folder (default runs/<preset>-<algo>-seed<S>)")
    t.add_argument("--resume", action="store_true", help="continue from the newest checkpoint in --out")
    t.add_argument("--seed", type=int, default=0)
    t.add_argument("--checkpoint-every", type=int, help="steps between checkpoints and evaluations (default "
                   "25,600 at the cycle level, 100,000 at the step level)")
    t.add_argument("--quiet", action="store_true", help="no progress report (a bar on a terminal, else a line "
                   "per tenth of the run on stderr)")
    t.add_argument("--tensorboard", metavar="DIR", help="also write SB3's TensorBoard logs to DIR (needs the "
                   "optional extra: pip install 'softventricle[tensorboard]')")
    t.set_defaults(func=cmd_train)

    e = subparsers.add_parser(
        "evaluate", help="compare controllers on seeded plants: loop, SV and peak-pressure errors, energy",
        description="Run each controller on each target, every controller on the same seeded plants (each target's "
        "own plant with R2 within ±30 %), and score the last of the cycles; the other backend's figures beside.")
    e.add_argument("--preset", required=True, choices=PRESETS)
    e.add_argument("--controller", default=None,
                   help=f"comma-separated, from {','.join(ev.CONTROLLERS)} (default: all with a policy available)")
    e.add_argument("--policy", metavar="FILE", help="a policy .zip (with its .json) for the ppo or sac controller "
                   "(default: the shipped one)")
    e.add_argument("--targets", default="held_out", help="held_out (default), train, or a CSV file phase,P,V")
    e.add_argument("--backend", default="reduced", choices=BACKENDS, help="the backend of the main columns")
    e.add_argument("--no-gap", action="store_true", help="skip the other backend (the sim-to-sim gap)")
    e.add_argument("--cycles", type=int, default=ev.EVAL_CYCLES, help="cycles from rest; the last is scored")
    e.add_argument("--seed", type=int, default=ev.EVAL_SEED, help="plant i is drawn with seed + i")
    e.add_argument("--plants", default="target", choices=("target", "preset"),
                   help="each target on the plant it was made on (default) or on the preset's plant")
    add_output_options(e, quiet=True)
    e.set_defaults(func=cmd_evaluate)

    from softventricle.controllers import leaderboard as lb

    b = subparsers.add_parser(
        "leaderboard", help="PPO, SAC, TD3 at the step level × seeds beside the reference controllers (resumable)",
        description="Train each algorithm with each seed for the same budget of environment steps (the residual "
        "step level), evaluate it on the held-out targets (each on its own plant, R2 within ±30 %), evaluate the "
        "references on the same plants, and print the mean and spread of the loop error and the energy per cycle. "
        "Finished runs (keyed by algorithm, seed, preset, budget and code version) are reused.")
    b.add_argument("--preset", required=True, choices=PRESETS)
    b.add_argument("--algos", default=",".join(rl.ALGOS), help=f"comma-separated, from {','.join(rl.ALGOS)} "
                   "(default: all)")
    b.add_argument("--seeds", default=",".join(map(str, lb.SEEDS)), help="comma-separated seeds (default 0,1,2)")
    b.add_argument("--budget", type=int, default=lb.BUDGET, help=f"environment steps per run (default "
                   f"{lb.BUDGET:,})")
    b.add_argument("--references", default=",".join(lb.REFERENCES),
                   help=f"comma-separated, from {','.join(lb.REFERENCES)} (default: all; '' for none)")
    b.add_argument("--n-targets", type=int, help="the first N held-out targets only (default: all 8)")
    b.add_argument("--out", default="runs/leaderboard", help="folder of the runs and results (default "
                   "runs/leaderboard)")
    b.add_argument("--json", action="store_true", help="print one JSON document instead of the table")
    b.add_argument("--quiet", action="store_true", help="no progress report")
    b.set_defaults(func=cmd_leaderboard)


def _progress(args: argparse.Namespace) -> bool:
    return not getattr(args, "quiet", False) and sys.stderr.isatty()


def _train_progress(args: argparse.Namespace) -> str | None:
    """A bar on a terminal, periodic log lines off one, nothing with ``--quiet``."""
    if getattr(args, "quiet", False):
        return None
    return "bar" if sys.stderr.isatty() else "log"


# --------------------------------------------------------------------------- train


def cmd_train(args: argparse.Namespace) -> int:
    """``ventricle train``.

    Everything is checked before the environments are built: the config, the run folder (a
    writable place, no other run there without ``--resume``) and, with ``--resume``, the
    checkpoint. A fresh run that fails or is interrupted before its first checkpoint leaves
    nothing behind; after one, the run folder is kept and the message says where to resume.
    """
    cfg = rl.default_config(args.preset, args.algo, args.level, steps=args.steps, seed=args.seed,
                            backend=args.backend, checkpoint_every=args.checkpoint_every,
                            eval_every=args.checkpoint_every)
    out = Path(args.out or f"runs/{args.preset}-{args.algo}-seed{args.seed}")
    check_output_path(out, None, mkdir=True, name="--out")
    if args.tensorboard is not None:
        from softventricle.controllers.rl.training import check_tensorboard

        check_tensorboard()
        check_output_path(Path(args.tensorboard), None, mkdir=True, name="--tensorboard")
    missing = [d for d in (out, *out.parents) if not d.exists()]  # deepest first
    before = set(os.listdir(out)) if out.is_dir() else set()
    command = rl.reproduce_command(cfg)
    try:
        policy = rl.train(cfg, out, resume=args.resume, progress=_train_progress(args), command=command,
                          tensorboard=args.tensorboard)
    except BaseException as exc:
        entry = _checkpoint_or_none(out)
        if entry is not None:
            exc.add_note(f"kept: the run folder {out} at its checkpoint of step {entry['steps']:,} of "
                         f"{cfg.steps:,} (checkpoints/, progress.csv, config.json); no policy.zip written; continue "
                         f"with: ventricle train {_train_args(args)} --out {out} --resume")
        elif not args.resume:
            _remove_new(out, before, missing)
            exc.add_note(f"nothing kept: the run had reached no checkpoint, and what it wrote in {out} is "
                         "removed")
        raise
    meta = json.loads(policy.with_suffix(".json").read_text())
    best = out / "best.json"
    note = f"; best training-set loop error {json.loads(best.read_text())['loop_error']:.4g}" if best.is_file() else ""
    print(f"wrote {policy} ({meta['steps']:,} steps, {meta['train_wall_s'] / 60:.1f} min of training{note})")
    return 0


def _train_args(args: argparse.Namespace) -> str:
    """The settings of a ``train`` command line (to repeat with ``--resume``)."""
    parts = [f"--preset {args.preset}", f"--algo {args.algo}", f"--level {args.level}", f"--seed {args.seed}",
             f"--backend {args.backend}"]
    if args.steps is not None:
        parts.append(f"--steps {args.steps}")
    if args.checkpoint_every is not None:
        parts.append(f"--checkpoint-every {args.checkpoint_every}")
    return " ".join(parts)


def _checkpoint_or_none(out: Path) -> dict[str, Any] | None:
    try:
        return rl.latest_checkpoint(out)
    except ValueError:
        return None


def _remove_new(out: Path, before: set[str], missing: list[Path]) -> None:
    """Remove what a fresh run that never reached a checkpoint wrote in ``out`` (and the folders it made)."""
    if out.is_dir():
        for name in set(os.listdir(out)) - before:
            entry = out / name
            if entry.is_dir() and not entry.is_symlink():
                shutil.rmtree(entry, ignore_errors=True)
            else:
                entry.unlink(missing_ok=True)
    for d in missing:
        try:
            d.rmdir()
        except OSError:
            break


# --------------------------------------------------------------------------- leaderboard


def _names(value: str) -> tuple[str, ...]:
    return tuple(dict.fromkeys(v.strip() for v in value.split(",") if v.strip()))


def cmd_leaderboard(args: argparse.Namespace) -> int:
    """``ventricle leaderboard``: every argument is checked before anything is trained."""
    from softventricle.controllers import leaderboard as lb

    seeds = []
    for v in _names(args.seeds):
        try:
            seeds.append(int(v))
        except ValueError:
            raise ValueError(f"--seeds {args.seeds!r} is not valid: must be comma-separated whole numbers") from None
    plan = lb.Plan(args.preset, algos=_names(args.algos), seeds=tuple(seeds), budget=args.budget,
                   references=_names(args.references), out=Path(args.out), n_targets=args.n_targets)
    try:
        plan = plan.check()
    except ValueError as exc:  # the plan's field names as the CLI spells them
        msg = str(exc)
        for field in ("algos", "seeds", "budget", "references", "out", "n_targets"):
            if msg.startswith(field):
                msg = f"--{field.replace('_', '-')}{msg[len(field):]}"
                break
        raise ValueError(msg) from None
    try:
        doc = lb.run_leaderboard(plan, log=lambda line: print(line, file=sys.stderr, flush=True),
                                 progress=_train_progress(args))
    except BaseException as exc:
        exc.add_note(f"kept: every finished run's result in {plan.out} (and the run under way at its last "
                     "checkpoint); the same command continues from there")
        raise
    print(json.dumps(_finite(doc)) if args.json else lb.format_table(doc))
    return 0


# --------------------------------------------------------------------------- evaluate


def _targets(preset: str, spec: str):
    if spec in TARGET_SETS:
        return list(library_targets(preset, spec))
    target = resolve_target(spec, preset, 30.0)
    return [target]


def _policies(args: argparse.Namespace, controllers: list[str]) -> dict[str, rl.Policy]:
    out = {}
    given = rl.load_policy(args.policy) if args.policy else None
    for name in controllers:
        if name not in rl.ALGOS:
            continue
        if given is not None and given.meta["algo"] == name:
            out[name] = given
        else:
            out[name] = rl.load_policy(rl.shipped_policy(args.preset, name))
    if given is not None and given.meta["algo"] not in controllers:
        raise ValueError(f"--policy {args.policy} is a {given.meta['algo'].upper()} policy, but --controller "
                         f"does not include {given.meta['algo']}")
    return out


def _controllers(args: argparse.Namespace) -> list[str]:
    if args.controller:
        names = [c.strip() for c in args.controller.split(",") if c.strip()]
        bad = [c for c in names if c not in ev.CONTROLLERS]
        if bad or not names:
            raise ValueError(f"--controller {args.controller!r} is not valid; valid: {', '.join(ev.CONTROLLERS)}")
        return list(dict.fromkeys(names))
    names = ["open_loop", "feedback", "optimised", "oracle"]
    for algo in rl.ALGOS:
        if (args.policy and rl.load_policy(args.policy).meta["algo"] == algo) or \
                (rl.POLICY_DIR / f"{args.preset}-{algo}.zip").is_file():
            names.append(algo)
    return names


def cmd_evaluate(args: argparse.Namespace) -> int:
    """``ventricle evaluate``."""
    if not (isinstance(args.cycles, int) and args.cycles >= 1):
        raise ValueError(f"--cycles {args.cycles} is out of range: must be ≥ 1")
    if not 0 <= args.seed < ev.MAX_SEED:
        raise ValueError(f"--seed={args.seed} is out of range: must be in [0, 2^32) (plant i is seeded seed + i)")
    plot = check_plot(args)
    controllers = _controllers(args)
    targets = _targets(args.preset, args.targets)  # the user's file before the policies are loaded
    policies = _policies(args, controllers)
    setup = ev.EvalSetup(args.preset, targets, seed=args.seed, cycles=args.cycles,
                         target_plant=args.plants == "target")
    backends = [args.backend] + ([] if args.no_gap else [b for b in BACKENDS if b != args.backend])
    from tqdm import tqdm

    offline = ev.Offline(setup)
    results = {}
    with tqdm(total=len(backends) * len(controllers) * len(targets), desc="evaluate", unit="episode",
              disable=not _progress(args)) as bar:
        for b in backends:
            results[b] = ev.evaluate(setup, controllers, b, policies, offline, progress=lambda: bar.update(1))
    rows, episodes = results[args.backend]

    def block(b: str) -> dict[str, Any]:
        b_rows, b_episodes = results[b]
        out: dict[str, Any] = {"backend": b, "rows": b_rows, "mean_loop_error": ev.mean_loop_error(b_rows)}
        if b != "reduced":  # the sim-to-sim gap: the same cycles scored against the reduced model's loops
            out["mean_loop_error_vs_reduced_loops"] = ev.mean_loop_error(
                ev.reduced_loop_errors(setup, b_rows, b_episodes))
        return out

    doc: dict[str, Any] = {**block(args.backend), "setup": _setup_doc(setup, policies)}
    if len(backends) > 1:
        doc["other_backend"] = block(backends[1])
    if plot is not None:
        make_parent(plot, args)
        plot_loops(setup, controllers, episodes, plot, args.backend)
    print(json.dumps(_finite(doc)) if args.json else format_table(doc))
    return 0


def _setup_doc(setup: ev.EvalSetup, policies: dict[str, rl.Policy]) -> dict[str, Any]:
    plants = setup.plants()
    return {"preset": setup.preset, "targets": [t.name for t in setup.targets], "seed": setup.seed,
            "cycles": setup.cycles, "control_dt": setup.control_dt, "randomize": setup.randomize,
            "plants": "target" if setup.target_plant else "preset",
            "R2": [round(p.get("R2"), 6) for p in plants],
            "policies": {k: str(p.path) for k, p in policies.items()}}


def _finite(x):
    """JSON-safe: inf and NaN (a failed episode) become null."""
    if isinstance(x, dict):
        return {k: _finite(v) for k, v in x.items()}
    if isinstance(x, list):
        return [_finite(v) for v in x]
    if isinstance(x, float) and not np.isfinite(x):
        return None
    return x


def format_table(doc: dict[str, Any]) -> str:
    """The per-controller, per-target table with the other backend beside, and the means."""
    s = doc["setup"]
    main, other = doc["backend"], doc.get("other_backend")
    keys = ev.ROW_KEYS
    lines = [f"{s['preset'].upper()}: {len(s['targets'])} targets, each on "
             f"{'its own plant' if s['plants'] == 'target' else 'the preset plant'} with R2 ±"
             f"{100 * s['randomize'].get('R2', 0):g} % (plant i seeded {s['seed']} + i), last of {s['cycles']} cycles "
             f"at {s['control_dt']} s control steps"]
    head = f"{'controller':<10} {'target':<18}" + "".join(f"{k:>12}" for k in keys)
    if other:
        head += f"  | {other['backend']:>6}:" + "".join(f"{k:>12}" for k in keys)
    lines += [f"backend {main}" + (f"; {other['backend']} beside (sim-to-sim gap)" if other else ""), head]
    extra = {(r["controller"], r["target"]): r for r in (other["rows"] if other else [])}
    for r in doc["rows"]:
        line = f"{r['controller']:<10} {r['target']:<18}" + "".join(f"{r[k]:>12.4g}" for k in keys)
        if other:
            o = extra[(r["controller"], r["target"])]
            line += f"  | {'':>6} " + "".join(f"{o[k]:>12.4g}" for k in keys)
        lines.append(line)
    rigid = doc if main != "reduced" else other
    vs_reduced = rigid.get("mean_loop_error_vs_reduced_loops") if rigid else None
    lines += ["", "mean loop error, each backend against its own loops of the targets"
              + ("; 'rigid on reduced loops': the rigid runs scored against the reduced model's loops "
                 "(the sim-to-sim gap)" if vs_reduced else ""),
              f"{'controller':<16}{main:>10}" + (f"{other['backend']:>10}" if other else "")
              + (f"{'rigid on reduced loops':>24}" if vs_reduced else "")]
    means = doc["mean_loop_error"]
    for c, v in means.items():
        line = f"{c:<16}{v:>10.4g}"
        if other:
            line += f"{other['mean_loop_error'][c]:>10.4g}"
        if vs_reduced:
            line += f"{vs_reduced[c]:>24.4g}"
        lines.append(line)
    for rl_name in ("ppo", "sac"):
        if rl_name in means and {"oracle", "optimised", "open_loop"} <= set(means):
            m = means[rl_name]
            lines.append(f"{rl_name} / oracle = {m / means['oracle']:.3g} (goal ≤ 1.25), {rl_name} / optimised = "
                         f"{m / means['optimised']:.3g} (goal < 1), {rl_name} / open_loop = "
                         f"{m / means['open_loop']:.3g} (goal ≤ 0.5), on {main}")
    return "\n".join(lines)


def plot_loops(setup: ev.EvalSetup, controllers: list[str], episodes: dict[str, ev.Episode], path: str,
               backend: str) -> Path:
    """One panel per target: its loop (dashed) and each controller's last cycle."""
    from softventricle.scripts.plots import plt, save_figure

    n = len(setup.targets)
    cols = min(4, n)
    rows = (n + cols - 1) // cols
    fig, axes = plt.subplots(rows, cols, figsize=(3.6 * cols, 3.2 * rows), squeeze=False)
    colours = plt.cm.tab10(np.arange(len(controllers)))
    for k, t in enumerate(setup.targets):
        ax = axes[k // cols][k % cols]
        t = t.for_backend(backend)  # the target's loop on the backend plotted
        ax.plot(np.append(t.V, t.V[0]), np.append(t.P, t.P[0]), "k--", lw=1.6, label="target")
        for c, col in zip(controllers, colours, strict=True):
            ep = episodes[f"{c}/{t.name}"]
            ax.plot(np.append(ep.V, ep.V[0]), np.append(ep.P, ep.P[0]), color=col, lw=1.1, label=c)
        ax.set_title(t.name, fontsize=9)
        ax.set_xlabel("V (mL)", fontsize=8)
        ax.set_ylabel("P (mmHg)", fontsize=8)
        ax.tick_params(labelsize=7)
        ax.grid(alpha=0.3)
    for k in range(n, rows * cols):
        axes[k // cols][k % cols].axis("off")
    axes[0][0].legend(fontsize=7)
    fig.suptitle(f"{setup.preset.upper()} ({backend}): last of {setup.cycles} cycles against the target", fontsize=10)
    return save_figure(fig, path)
