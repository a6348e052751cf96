"""The leaderboard: step-level RL algorithms × seeds beside the reference controllers, resumable.

Each *run* trains one algorithm with one seed on one preset at the residual step level
(:data:`~softventricle.controllers.rl.config.RESIDUAL_TRAIN_ENV`: the registered env's own
0.1 s action, correcting the target's baseline schedule) for the same budget of environment
steps (:data:`BUDGET`), then runs its deterministic policy through the evaluation protocol
(:mod:`softventricle.controllers.evaluate`: the held-out targets, each on its own plant with
R2 within ±30 %, the last of 10 cycles, reduced backend). The references (:data:`REFERENCES`)
are evaluated once per preset on the same plants.

Resumable: every finished run writes ``result.json`` in its own folder under ``out``, keyed
by algorithm, seed, preset, budget and :func:`code_version`; a later call with the same key
reuses it instead of training again, and a run interrupted part-way continues from its last
checkpoint. So the whole table can be built across several sittings, and a change of the
code that trains or scores a run starts that run afresh.
"""

from __future__ import annotations

import hashlib
import json
import shutil
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from softventricle.controllers import evaluate as ev
from softventricle.controllers.rl.config import ALGOS, default_config
from softventricle.envs.targets import library_targets

REFERENCES: tuple[str, ...] = ("random", "off", "open_loop", "feedback", "optimised", "oracle")
"""The reference controllers of the leaderboard (:data:`~softventricle.controllers.evaluate.CONTROLLERS`)."""

SEEDS: tuple[int, ...] = (0, 1, 2)
"""The seeds of each algorithm's runs."""

BUDGET = 150_000
"""Environment steps (0.1 s decisions, summed over sub-environments) per run: the same for
every algorithm, and what SAC and TD3 (the slower, two gradient steps per vector step of 8
sub-envs) finish in under 10 minutes on 2 cores."""

FORMAT = 1
"""Version of ``result.json``."""

_CODE = ("envs", "models/physics", "controllers/rl", "controllers/evaluate.py", "controllers/optimise.py",
         "controllers/feedback.py", "controllers/open_loop.py", "controllers/cycle_policy.py")


def code_version() -> str:
    """The package version and a digest of the code that trains and scores a run.

    The digest covers the Python files of the environments, the physics, the RL package and
    the evaluation (not the scripts or the docs) and the target library, so a run is reused
    only while the code it ran is unchanged.
    """
    from softventricle import __version__

    root = Path(__file__).resolve().parents[1]
    h = hashlib.sha256()
    for part in _CODE:
        p = root / part
        files = sorted(p.rglob("*.py")) if p.is_dir() else [p]
        for f in files:
            h.update(str(f.relative_to(root)).encode())
            h.update(f.read_bytes())
    h.update((root / "envs" / "data" / "targets.json").read_bytes())
    return f"{__version__}+{h.hexdigest()[:12]}"


@dataclass(frozen=True)
class Plan:
    """What one leaderboard call covers.

    Attributes:
        preset: ``"tcpa"`` or ``"sea"``.
        algos: the algorithms (from :data:`~softventricle.controllers.rl.config.ALGOS`).
        seeds: the seeds of each algorithm.
        budget: environment steps per run.
        references: the reference controllers.
        out: the folder of the runs and results.
        n_targets: the first this many held-out targets (None: all eight; fewer for a quick look).
    """

    preset: str
    algos: tuple[str, ...] = ALGOS
    seeds: tuple[int, ...] = SEEDS
    budget: int = BUDGET
    references: tuple[str, ...] = REFERENCES
    out: Path = Path("runs/leaderboard")
    n_targets: int | None = None

    def check(self) -> Plan:
        """The plan, checked before anything is built.

        Raises:
            ValueError: naming the argument, for an unknown preset, algorithm or reference,
                a seed or budget out of range, an ``out`` that is a file, or a stored result
                that cannot be read.
        """
        if self.preset not in ("tcpa", "sea"):
            raise ValueError(f"preset={self.preset!r} is not valid; valid: tcpa, sea")
        bad = [a for a in self.algos if a not in ALGOS]
        if bad or not self.algos:
            raise ValueError(f"algos={','.join(self.algos)!r} is not valid; valid: {', '.join(ALGOS)}")
        bad = [r for r in self.references if r not in REFERENCES]
        if bad:
            raise ValueError(f"references={','.join(self.references)!r} is not valid; valid: {', '.join(REFERENCES)}")
        for s in self.seeds:
            if isinstance(s, bool) or not isinstance(s, int) or not 0 <= s < 2**31:
                raise ValueError(f"seeds: {s!r} is out of range: must be a whole number in [0, 2^31)")
        if not self.seeds:
            raise ValueError("seeds is empty: give at least one seed")
        if isinstance(self.budget, bool) or not isinstance(self.budget, int) or not 64 <= self.budget <= 10**8:
            raise ValueError(f"budget={self.budget!r} is out of range: must be a whole number in [64, 1e8] "
                             "(environment steps per run)")
        n = self.n_targets
        if n is not None and (isinstance(n, bool) or not isinstance(n, int) or not 1 <= n <= 8):
            raise ValueError(f"n_targets={n!r} is out of range: must be a whole number in [1, 8] (held-out targets)")
        out = Path(self.out)
        if out.exists() and not out.is_dir():
            raise ValueError(f"out={str(out)!r} is not a directory")
        version = code_version()
        for algo in self.algos:
            for seed in self.seeds:
                _read_result(self.run_dir(algo, seed, version) / "result.json")
        _read_result(self.reference_file(version))
        for algo in self.algos:  # each run's settings are valid (the config's own checks)
            self.config(algo, self.seeds[0])
        return self

    def key(self, algo: str, seed: int, version: str) -> str:
        """The key of a run: algorithm, seed, preset, budget, targets, code version."""
        some = "" if self.n_targets is None else f"-{self.n_targets}targets"
        return f"{self.preset}-{algo}-seed{seed}-{self.budget}{some}-{version}"

    def run_dir(self, algo: str, seed: int, version: str) -> Path:
        """The folder of one run (training run and ``result.json``)."""
        return Path(self.out) / self.key(algo, seed, version)

    def reference_file(self, version: str) -> Path:
        """The stored results of the references."""
        some = "" if self.n_targets is None else f"-{self.n_targets}targets"
        return Path(self.out) / f"{self.preset}-references{some}-{version}" / "result.json"

    def config(self, algo: str, seed: int):
        """The training configuration of one run (the residual step level, this budget)."""
        every = max(1, self.budget // 4)  # checkpoints (a killed run resumes); no training-set evaluation
        return default_config(self.preset, algo, "residual", steps=self.budget, seed=seed,
                              checkpoint_every=every, eval_every=10 * self.budget)


def _read_result(path: Path) -> dict[str, Any] | None:
    """A stored ``result.json`` (None if there is none).

    Raises:
        ValueError: naming the file, for one that is not a result of this format.
    """
    if not path.is_file():
        return None
    try:
        doc = json.loads(path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise ValueError(f"{path}: not a leaderboard result ({exc}); delete it to run again") from None
    if not isinstance(doc, dict) or doc.get("format") != FORMAT or not isinstance(doc.get("rows"), list):
        raise ValueError(f"{path}: not a leaderboard result of format {FORMAT}; delete it to run again")
    return doc


def _write_result(path: Path, doc: dict[str, Any]) -> None:
    from softventricle.models.datafiles import write_text_atomic

    path.parent.mkdir(parents=True, exist_ok=True)
    write_text_atomic(path, json.dumps(doc, indent=1))


def run_leaderboard(plan: Plan, log=print, progress: bool | str | None = None) -> dict[str, Any]:
    """Train and evaluate what is missing; reuse what is stored. Returns the table's document.

    Args:
        plan: what to cover (checked by :meth:`Plan.check`).
        log: called with one line per run (trained, resumed or reused).
        progress: the training's progress report (:func:`~softventricle.controllers.rl.training.train`).

    Returns:
        ``{"preset", "budget", "code_version", "targets", "rows": [...], "runs": [...]}``; each row
        ``{"controller", "runs", "loop_error_mean", "loop_error_sd", "loop_error_seed_sd",
        "energy_J_mean", "energy_J_sd"}`` over the held-out targets (and the seeds).
    """
    from softventricle.controllers.rl.policies import load_policy
    from softventricle.controllers.rl.training import train

    plan = plan.check()
    version = code_version()
    targets = list(library_targets(plan.preset, "held_out"))[:plan.n_targets]
    setup = ev.EvalSetup(plan.preset, targets)
    results: dict[str, list[dict[str, Any]]] = {}
    runs = []
    ref_path = plan.reference_file(version)
    ref = _read_result(ref_path)
    missing = [r for r in plan.references if ref is None or r not in {row["controller"] for row in ref["rows"]}]
    if missing:
        rows, _ = ev.evaluate(setup, missing, "reduced")
        ref = {"format": FORMAT, "code_version": version, "rows": (ref["rows"] if ref else []) + rows}
        _write_result(ref_path, ref)
        log(f"references {','.join(missing)}: evaluated ({ref_path})")
    else:
        log(f"references: reused ({ref_path})")
    for name in plan.references:
        results[name] = [[r for r in ref["rows"] if r["controller"] == name]]
    for algo in plan.algos:
        results[algo] = []
        for seed in plan.seeds:
            folder = plan.run_dir(algo, seed, version)
            doc = _read_result(folder / "result.json")
            if doc is None:
                train_dir = folder / "run"
                resume = (train_dir / "checkpoints" / "latest.json").is_file()
                if not resume and train_dir.exists():
                    shutil.rmtree(train_dir)  # a run killed before its first checkpoint
                cfg = plan.config(algo, seed)
                policy_path = train(cfg, train_dir, resume=resume, progress=progress)
                policy = load_policy(policy_path)
                rows, _ = ev.evaluate(setup, [algo], "reduced", {algo: policy})
                meta = json.loads(policy_path.with_suffix(".json").read_text())
                doc = {"format": FORMAT, "key": plan.key(algo, seed, version), "algo": algo, "seed": seed,
                       "preset": plan.preset, "budget": plan.budget, "code_version": version,
                       "train_wall_s": meta["train_wall_s"], "rows": rows}
                _write_result(folder / "result.json", doc)
                how = "resumed and finished" if resume else "trained"
            else:
                how = "reused"
            mean = float(np.mean([r["loop_error"] for r in doc["rows"]]))
            log(f"{algo} seed {seed}: {how}, {doc['train_wall_s'] / 60:.1f} min of training, mean loop error "
                f"{mean:.4g} ({folder})")
            results[algo].append(doc["rows"])
            runs.append({"algo": algo, "seed": seed, "how": how, "folder": str(folder),
                         "train_wall_s": doc["train_wall_s"], "mean_loop_error": mean})
    table = [_row(name, per_run) for name, per_run in results.items()]
    return {"preset": plan.preset, "budget": plan.budget, "code_version": version,
            "targets": [t.name for t in targets], "seeds": list(plan.seeds), "rows": table, "runs": runs}


def _row(name: str, per_run: list[list[dict[str, Any]]]) -> dict[str, Any]:
    """Mean and spread over the held-out targets (and, for RL, the seeds)."""
    le = np.array([[r["loop_error"] for r in rows] for rows in per_run], dtype=float)
    en = np.array([[r["energy_J"] for r in rows] for rows in per_run], dtype=float)
    return {"controller": name, "runs": len(per_run), "loop_error_mean": float(le.mean()),
            "loop_error_sd": float(le.std(ddof=1)) if le.size > 1 else 0.0,
            "loop_error_seed_sd": float(le.mean(axis=1).std(ddof=1)) if len(per_run) > 1 else None,
            "energy_J_mean": float(en.mean()), "energy_J_sd": float(en.std(ddof=1)) if en.size > 1 else 0.0}


def format_table(doc: dict[str, Any]) -> str:
    """The leaderboard as a Markdown table (best loop error first)."""
    lines = [f"{doc['preset'].upper()}, held-out targets ({len(doc['targets'])}), each on its own plant with R2 "
             f"within ±30 %, last of 10 cycles, reduced backend; RL: residual step level, {doc['budget']:,} env "
             f"steps per run, seeds {','.join(map(str, doc['seeds']))}; code {doc['code_version']}",
             "",
             "| controller | runs | loop error mean | sd (targets × seeds) | sd of seed means | energy/cycle (J) "
             "| sd |",
             "|---|---|---|---|---|---|---|"]
    for r in sorted(doc["rows"], key=lambda r: r["loop_error_mean"]):
        seed_sd = "—" if r["loop_error_seed_sd"] is None else f"{r['loop_error_seed_sd']:.3g}"
        lines.append(f"| `{r['controller']}` | {r['runs']} | {r['loop_error_mean']:.4g} | {r['loop_error_sd']:.3g} | "
                     f"{seed_sd} | {r['energy_J_mean']:.4g} | {r['energy_J_sd']:.3g} |")
    return "\n".join(lines)
