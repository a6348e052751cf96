"""Parameter uncertainty carried through the model by sampling (seeded).

A distribution over flat parameters — a log-normal from a fit's covariance, or uniform
ranges a user gives — is sampled (at least 1,000 draws by default), every draw is solved by
the batched solver through :func:`~softventricle.models.design.scaleout.evaluate_sets`, and the
5–95 % intervals of SV, P_max, EF and stroke work are reported. Draws that fail parameter
validation (e.g. P_th sampled below P_ref) are dropped and counted.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from softventricle.models.design.scaleout import EvalOptions, evaluate_sets
from softventricle.models.physics.parameters import VentricleParams, with_overrides

INTERVAL_METRICS = ("SV", "P_max", "EF", "stroke_work")
"""Metrics given a 5–95 % interval; keys ``SV_interval``, ``P_max_interval``, ...."""

DEFAULT_SAMPLES = 1000


@dataclass
class Propagation:
    """Sampled predictions.

    Attributes:
        values: per-draw metrics (arrays over the valid draws), plus ``P_grid``/``V_grid``
            when the loop band was asked for.
        intervals: ``{"SV_interval": [q5, q95], ...}`` (units of the metric).
        n_samples: draws asked for; n_valid: draws that passed validation.
        seed: the random seed.
        sources: what was uncertain, in words.
    """

    values: dict[str, np.ndarray]
    intervals: dict[str, list[float]]
    n_samples: int
    n_valid: int
    seed: int
    sources: list[str] = field(default_factory=list)

    def to_json(self) -> dict:
        """Intervals and sample counts (the arrays stay out)."""
        return {**self.intervals, "n_samples": self.n_samples, "n_valid": self.n_valid, "seed": self.seed,
                "quantiles": [0.05, 0.95], "uncertain": self.sources}


def intervals(values: dict[str, np.ndarray], q: tuple[float, float] = (0.05, 0.95)) -> dict[str, list[float]]:
    """``{"SV_interval": [lo, hi], ...}`` from per-draw metrics (NaN where a metric is missing)."""
    out = {}
    for k in INTERVAL_METRICS:
        v = np.asarray(values.get(k, []), dtype=float)
        v = v[np.isfinite(v)]
        out[f"{k}_interval"] = [float(x) for x in np.quantile(v, q)] if v.size else [float("nan")] * 2
    return out


def lognormal_draws(names: Sequence[str], log_mean: np.ndarray, log_cov: np.ndarray, n: int,
                    rng: np.random.Generator) -> list[dict[str, float]]:
    """``n`` draws of ``exp(N(log_mean, log_cov))`` as ``{name: value}`` settings.

    ``log_cov`` may be singular (directions the data do not identify carry zero variance).
    """
    z = rng.multivariate_normal(np.asarray(log_mean, float), np.asarray(log_cov, float), size=n,
                                method="eigh", check_valid="ignore")
    return [dict(zip(names, np.exp(row).tolist(), strict=True)) for row in z]


def uniform_draws(ranges: dict[str, tuple[float, float]], n: int, rng: np.random.Generator
                  ) -> list[dict[str, float]]:
    """``n`` draws with each named parameter uniform on its (lo, hi) range."""
    cols = {k: rng.uniform(lo, hi, size=n) for k, (lo, hi) in ranges.items()}
    return [{k: float(v[i]) for k, v in cols.items()} for i in range(n)]


def propagate(
    base: VentricleParams,
    draws: Sequence[dict[str, float]],
    seed: int,
    sources: list[str],
    grid: int = 0,
    record: bool = True,
    scheduler=None,
    progress: bool = False,
    chunk_size: int = 250,
) -> Propagation:
    """Solve every draw (settings applied to ``base``) and summarise.

    Args:
        base: the parameter set the draws modify.
        draws: one ``{name: value}`` per draw.
        seed: recorded with the result.
        sources: what was uncertain, for the report.
        grid: resample each loop at this many times (for a band plot); 0 for none.
        record: keep traces (needed for stroke work; False is faster for SV/P_max/EF only).
        scheduler: None (in-process) or a Dask scheduler address / Client.
        progress: show a progress bar.
        chunk_size: sets per batched solve.

    Raises:
        ValueError: if no draw passes validation.
    """
    sets = []
    for d in draws:
        try:
            sets.append(with_overrides(base, d))
        except ValueError:
            continue
    if not sets:
        raise ValueError(f"none of the {len(draws)} uncertainty draws is a valid parameter set")
    values = evaluate_sets(sets, EvalOptions(record=record, grid=grid), scheduler=scheduler, progress=progress,
                           chunk_size=chunk_size, desc="uncertainty")
    return Propagation(values, intervals(values), len(draws), len(sets), seed, sources)
