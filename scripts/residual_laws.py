"""Hand-written residual laws on the held-out targets: why the step-level policies integrate.

``python -m softventricle.scripts.residual_laws --preset tcpa`` drives the registered env with
``baseline="schedule"`` (the target's generating schedule; on the TCPA what ``optimised`` finds) by fixed
laws that read the last completed cycle's signed SV error and prints each law's mean loop
error on the held-out targets (the evaluation protocol: each target on its own plant, R2
within ±30 %, seeds 1000+, last of 10 cycles; reduced backend, or ``--backend rigid``) and its
ratio to the zero residual's:

* ``zero``: a = 0 (the baseline schedule itself);
* ``direct k``: the action is the correction, a = −k·e (``residual_law="direct"``): a
  memoryless law, which must recompute the plant's correction from errors its own
  correction has already shrunk;
* ``integral k``: the action moves the correction, a = −k·e (``residual_law="integral"``):
  the correction is a state, moved by what the errors still are (iterative learning control).

e is the last cycle's relative SV error in percent; a is clipped to [−1, 1]. No law here is
learnt: these bound what each residual law lets a policy that reads these errors reach
(docs/controllers.md §4.2b quotes the table). 10–40 s per law on one core (rigid: ~2×).
"""

from __future__ import annotations

import argparse
import sys

import numpy as np

from softventricle.controllers.evaluate import EvalSetup, run_episode
from softventricle.envs.residual import DEFAULT_SCALE
from softventricle.envs.targets import library_targets

LAWS: tuple[tuple[str, float], ...] = (("zero", 0.0), ("direct", 0.03), ("direct", 0.1), ("direct", 0.3),
                                       ("integral", 0.1), ("integral", 0.25), ("integral", 0.5))
"""(law, gain per percent of SV error) pairs run by default."""


def law_loop_errors(preset: str, law: str, gain: float, residual_scale: float = 0.02,
                    n_targets: int = 8, backend: str = "reduced") -> np.ndarray:
    """The loop error of ``law`` with ``gain`` on each of the first ``n_targets`` held-out targets.

    On ``backend`` (``"reduced"`` or ``"rigid"``), each scored against the target's loop there.

    Raises:
        ValueError: for a law not in ``zero``, ``direct``, ``integral``, a gain that is not a
            finite number ≥ 0, ``n_targets`` outside [1, 8], or another backend.
    """
    if backend not in ("reduced", "rigid"):
        raise ValueError(f"backend={backend!r} is not valid; valid: reduced, rigid")
    if law not in ("zero", "direct", "integral"):
        raise ValueError(f"law={law!r} is not valid; valid: zero, direct, integral")
    if not (np.isfinite(gain) and gain >= 0):
        raise ValueError(f"gain={gain!r} is out of range: must be a finite number ≥ 0 (per percent of SV error)")
    targets = list(library_targets(preset, "held_out"))
    if not 1 <= n_targets <= len(targets):
        raise ValueError(f"n_targets={n_targets!r} is out of range: must be in [1, {len(targets)}]")
    setup = EvalSetup(preset, targets[:n_targets])
    env = setup.env(backend, baseline="schedule", residual_scale=residual_scale, feedback_obs=True,
                    residual_law="direct" if law == "zero" else law)
    column = env.observation_names.index("SV_error_last")

    def make(_env):
        return lambda obs, readouts: np.array([np.clip(-gain * 100.0 * obs[column], -1.0, 1.0)], dtype=np.float32)

    return np.array([run_episode(env, setup, i, make).metrics["loop_error"] for i in range(n_targets)])


def main(argv: list[str] | None = None) -> int:
    """Print the table (Markdown)."""
    p = argparse.ArgumentParser(prog="python -m softventricle.scripts.residual_laws",
                                description=__doc__.split("\n")[0])
    p.add_argument("--preset", choices=("tcpa", "sea"), default="tcpa")
    p.add_argument("--residual-scale", type=float, default=0.02,
                   help=f"the residual's scale (the step-level policies': 0.02; the env's default {DEFAULT_SCALE})")
    p.add_argument("--n-targets", type=int, default=8)
    p.add_argument("--backend", choices=("reduced", "rigid"), default="reduced")
    args = p.parse_args(argv)
    try:
        rows = [(law, gain, law_loop_errors(args.preset, law, gain, args.residual_scale, args.n_targets,
                                            args.backend)) for law, gain in LAWS]
    except ValueError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("residual_laws: interrupted; nothing printed", file=sys.stderr)
        return 130
    zero = rows[0][2].mean()
    print(f"| law ({args.preset}, {args.backend}) | gain (per % SV error) | mean loop error | / zero residual "
          "| per target |")
    print("|---|---|---|---|---|")
    for law, gain, e in rows:
        print(f"| {law} | {gain:g} | {e.mean():.5f} | {e.mean() / zero:.3f} | {' '.join(f'{x:.4f}' for x in e)} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
