"""CLI adapter for the design framework: ``ventricle isometric``, ``fit`` and ``design``.

``scripts/cli.py`` calls :func:`add_commands` on its subparsers. Library ``ValueError``s
propagate (the main CLI prints one line on stderr and exits with 2). With ``--json`` each
command prints one JSON document on stdout and nothing else there; progress bars go to
stderr (only on a terminal, and never with ``--quiet``). Everything is computed before
anything is written, and files are written atomically, so a failed command leaves no
partial output. docs/design.md describes the framework.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import statistics
import sys
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np

from softventricle.models.datafiles import read_json
from softventricle.models.design import design as design_mod
from softventricle.models.design import identify as ident
from softventricle.models.design import isometric as iso
from softventricle.models.design.scaleout import MAX_CHUNK, MAX_WORKERS, check_workers, connect, local_cluster
from softventricle.models.design.uncertainty import (
    DEFAULT_SAMPLES,
    lognormal_draws,
    propagate,
    uniform_draws,
)
from softventricle.models.physics.metrics import METRIC_UNITS
from softventricle.models.physics.parameters import get_preset, parameter_set_by, with_overrides
from softventricle.models.physics.simulate import simulate
from softventricle.models.physics.tcpa_types import check_new_type_name, get_tcpa_type, save_user_type, types_file
from softventricle.scripts.common import (
    UsageError,
    add_model_options,
    add_output_options,
    check_output_option,
    check_plot,
    make_parent,
    params_from_args,
    parse_assignments,
    parse_range,
)
from softventricle.scripts.design_args import Progress, options_worded, parse_axis

BAND_GRID = 200
"""Times per cycle at which sampled loops are kept for the uncertainty band."""

MAX_SAMPLES = 1_000_000
"""Most uncertainty draws ``--samples`` accepts."""


def add_commands(subparsers: argparse._SubParsersAction) -> None:
    """Register ``isometric``, ``fit`` and ``design`` on the main parser's subparsers."""
    i = subparsers.add_parser(
        "isometric", help="analyse an isometric test of a TCPA (k_p, k_t, F_M0, stresses, App. D stroke)",
        description="Fit the passive and total force-strain lines of an isometric test (CSV header "
        "strain,passive_force,total_force[,temperature]; forces in N, temperature in °C).")
    i.add_argument("data", help="CSV file")
    i.add_argument("--length", type=float, help="free length L0 of the muscle (m): gives k_p, k_t in N/m and the "
                   "antagonistic stroke")
    i.add_argument("--type", dest="tcpa_type", help="Table 1 (or saved) type whose coil geometry and heating "
                   "columns to use (stresses, Eq. B5, --write-type)")
    i.add_argument("--coils", type=float, help="number of coils N for Eq. B5 (default: close-coiled estimate L0/d)")
    i.add_argument("--shear-modulus", type=float, default=iso.NYLON_SHEAR_MODULUS_PA,
                   help=f"shear modulus G for Eq. B5 (Pa; default {iso.NYLON_SHEAR_MODULUS_PA:g}, illustrative)")
    i.add_argument("--prestrain", type=float, default=0.0, help="strain of both muscles of the antagonistic pair "
                   "before heating (1; default 0)")
    i.add_argument("--write-type", metavar="NAME", help="save the result as a TCPA type usable with "
                   "--set tcpa_type=NAME (needs --length)")
    i.add_argument("--replace", action="store_true", help="with --write-type: replace a saved type of that name")
    i.add_argument("--types-file", help="saved-types JSON file (default $SOFTVENTRICLE_TCPA_TYPES or "
                   "~/.config/softventricle/tcpa_types.json)")
    add_output_options(i)
    i.set_defaults(func=cmd_isometric)

    f = subparsers.add_parser(
        "fit", help="identify R1, R2, C1, P_th, R3, R4, C2 from measured traces",
        description="Fit the AWK3 circulation to one measured cycle (CSV header t,P,Q_out,Q_in[,x]: s, mmHg, "
        "mL/s, mL/s, m; t = 0 at the onset of systole) and sample its uncertainty through the batched solver.")
    f.add_argument("data", help="CSV file")
    add_model_options(f)
    f.add_argument("--params", help=f"comma-separated subset to fit (default {','.join(ident.FIT_NAMES)})")
    f.add_argument("--solver", default="reference", choices=("reference", "batched"),
                   help="model evaluations of the fit (default reference: event-aware)")
    _sampling_args(f)
    f.set_defaults(func=cmd_fit)

    d = subparsers.add_parser(
        "design", help="search actuator designs for a target SV, P_max and/or P-V loop",
        description="Search TCPA type x phi_M x I x F_ext (SEA: k_s x phi_M x x_ED x duty) with the batched "
        "solver; rank by loop error, with energy per cycle and the Pareto front.")
    add_model_options(d)
    d.add_argument("--target-sv", type=float, help="target stroke volume (mL)")
    d.add_argument("--target-pmax", type=float, help="target peak pressure (mmHg)")
    d.add_argument("--target-loop", metavar="FILE.csv", help="target loop, CSV header V,P[,t] (mL, mmHg, s)")
    d.add_argument("--axis", action="append", default=[], metavar="NAME=VALUES",
                   help="replace or add a search axis: NAME=v1,v2 or NAME=LO:HI:STEP (e.g. I=0.4:0.5:0.025)")
    d.add_argument("--budget", type=int, default=2000, help="designs to solve at most (default 2000; at most "
                   f"{design_mod.MAX_BUDGET:,}); above the default grid's size its continuous axes are refined")
    d.add_argument("--top", type=int, default=10, help="rows to print (default 10)")
    d.add_argument("--uncertain", action="append", default=[], metavar="NAME=RANGE",
                   help="uniform uncertainty of a parameter: NAME=LO:HI or NAME=P%% (around each design's value)")
    d.add_argument("--hydraulics", metavar="FIT.json", help="circulation from `ventricle fit --json`: its values "
                   "replace the preset's and its covariance is sampled")
    d.add_argument("--uncertainty-top", type=int, default=3, help="designs given uncertainty intervals (default 3)")
    d.add_argument("--types-file", help="saved-types JSON file (see `ventricle isometric --write-type`)")
    d.add_argument("--chunk-size", type=int, default=None, help="parameter sets per batched solve / Dask task "
                   f"(default {design_mod.SUMMARY_CHUNK} without traces, {design_mod.TRACE_CHUNK} with; at most "
                   f"{MAX_CHUNK:,})")
    _sampling_args(d)
    d.add_argument("--workers", type=int, default=None, metavar="N", help="solve on a local Dask cluster of N worker "
                   f"processes, one per core at most ({MAX_WORKERS} here); default in-process")
    d.set_defaults(func=cmd_design)


def _sampling_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--samples", type=int, default=DEFAULT_SAMPLES, help=f"uncertainty draws (default "
                   f"{DEFAULT_SAMPLES})")
    p.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    p.add_argument("--scheduler", metavar="ADDRESS", help="Dask scheduler (e.g. tcp://host:8786); default in-process")
    add_output_options(p, quiet=True)


def _progress(args: argparse.Namespace) -> bool:
    return not getattr(args, "quiet", False) and sys.stderr.isatty()


def _check_sampling(args: argparse.Namespace) -> None:
    if not 1 <= args.samples <= MAX_SAMPLES:
        raise ValueError(f"--samples={args.samples} is out of range: must be in [1, {MAX_SAMPLES}]")
    if not 0 <= args.seed < 2**32:
        raise ValueError(f"--seed={args.seed} is out of range: must be in [0, 2^32)")


@contextlib.contextmanager
def _connected(args: argparse.Namespace) -> Iterator[Any]:
    """The Dask client of ``--scheduler`` or of a local cluster of ``--workers`` (None: in-process).

    It is connected (or started) before anything is computed.
    """
    workers = getattr(args, "workers", None)
    if workers is not None:
        with options_worded():
            check_workers(workers)
        if args.scheduler:
            raise UsageError(f"ventricle {args.command}: give --scheduler or --workers, not both")
        with local_cluster(workers) as client:
            yield client
        return
    if not args.scheduler:
        yield None
        return
    with options_worded():
        client = connect(args.scheduler)
    try:
        yield client
    finally:
        client.close()


# --------------------------------------------------------------------------- isometric


def isometric_report(data, fit, base_type=None, coils: float | None = None,
                     shear_modulus: float = iso.NYLON_SHEAR_MODULUS_PA, prestrain: float = 0.0) -> dict[str, Any]:
    """The ``isometric --json`` document (see docs/design.md for every key)."""
    L = fit.length_m
    doc: dict[str, Any] = {
        "n_points": int(data.strain.size),
        "strain_max": fit.strain_max,
        "k_p_per_strain": fit.E_p, "k_p_per_strain_sd": fit.E_p_sd,
        "k_t_per_strain": fit.E_t, "k_t_per_strain_sd": fit.E_t_sd,
        "F_M0": fit.F_M0, "F_M0_sd": fit.F_M0_sd,
        "length": L,
        "k_p": fit.k_p, "k_p_sd": None if L is None else fit.E_p_sd / L,
        "k_t": fit.k_t, "k_t_sd": None if L is None else fit.E_t_sd / L,
        "passive_rms": fit.passive_rms_N, "total_rms": fit.total_rms_N,
        "active_to_passive_ratio": iso.active_to_passive_ratio(fit),
        "active_to_passive_ratio_strain": fit.strain_max,
        "stresses": None, "equivalent_fibre_diameter": None, "antagonistic": None, "temperature_C": None,
        "units": {"k_p_per_strain": "N", "k_t_per_strain": "N", "F_M0": "N", "length": "m", "k_p": "N/m",
                  "k_t": "N/m", "passive_rms": "N", "total_rms": "N", "stresses": "Pa", "diameters": "m"},
        "notes": [],
    }
    if data.temperature is not None:
        doc["temperature_C"] = {"min": float(data.temperature.min()), "max": float(data.temperature.max()),
                                "mean": float(data.temperature.mean())}
    if base_type is not None:
        d, D = iso.coil_geometry_m(base_type)
        f_max = float(np.max(data.total_force))
        doc["stresses"] = {"type": base_type.name, "strand_diameter_m": d, "coil_diameter_m": D,
                           "at_F_M0": iso.stresses_pa(fit.F_M0, d, D),
                           "at_max_total_force": {"force_N": f_max, **iso.stresses_pa(f_max, d, D)}}
        if L is not None:
            n = coils if coils is not None else L / d
            d_sim = iso.equivalent_fibre_diameter_m(fit.E_p / L, base_type.mandrel_mm * 1e-3, n, shear_modulus)
            doc["equivalent_fibre_diameter"] = {"d_sim": d_sim, "d_actual": d, "actual_over_sim": d / d_sim,
                                                "coils": n, "coils_estimated": coils is None,
                                                "shear_modulus_Pa": shear_modulus, "k_exp_N_per_m": fit.E_p / L}
            if coils is None:
                doc["notes"].append("Eq. B5 used the close-coiled estimate N = L0/d; pass --coils for a counted N")
    else:
        doc["notes"].append("stresses and Eq. B5 need the coil geometry: pass --type NAME")
    if L is not None:
        doc["antagonistic"] = iso.antagonistic_stroke_m(fit, L, prestrain, data)
    else:
        doc["notes"].append("k_p, k_t in N/m and the antagonistic stroke need --length L0")
    return doc


def cmd_isometric(args: argparse.Namespace) -> int:
    """``ventricle isometric``: fit, report, optionally plot and save a type."""
    if args.replace and not args.write_type:
        raise UsageError("ventricle isometric: --replace applies with --write-type only")
    if args.write_type and args.length is None:
        raise UsageError("ventricle isometric: --write-type needs --length (k_p and k_t in N/m)")
    iso.check_options(args.length, args.coils, args.shear_modulus, args.prestrain)
    plot = check_plot(args)
    if args.write_type and args.types_file:
        check_output_option(args.types_file, (".json",), args.mkdir, "--types-file")
    with types_file(args.types_file):
        data = iso.read_isometric_csv(args.data)
        fit = iso.fit_isometric(data, args.length)
        base_type = get_tcpa_type(args.tcpa_type) if args.tcpa_type else None
        doc = {"file": str(args.data), **isometric_report(data, fit, base_type, args.coils, args.shear_modulus,
                                                          args.prestrain)}
        new_type = None
        if args.write_type:
            temp = None if data.temperature is None else float(data.temperature.max())
            new_type = iso.fitted_type(fit, args.write_type, base_type, temp)
            check_new_type_name(new_type.name, replace=args.replace)
        if plot:
            from softventricle.scripts.design_plots import plot_isometric

            make_parent(plot, args)
            plot_isometric(data, fit, doc["antagonistic"], fit.length_m, plot, Path(args.data).name)
        if new_type is not None:
            extras = {"fit": {k: doc[k] for k in ("k_p_per_strain_sd", "k_t_per_strain_sd", "F_M0_sd")},
                      "data_file": str(Path(args.data).resolve())}
            path = save_user_type(new_type, replace=args.replace, extras=extras)
            doc["saved_type"] = {"name": new_type.name, "path": str(path)}
    if args.json:
        print(json.dumps(doc))
        return 0
    print(_isometric_text(doc))
    return 0


def _isometric_text(doc: dict[str, Any]) -> str:
    lines = [f"isometric test {doc['file']}: {doc['n_points']} points up to strain {doc['strain_max']:.3g}",
             f"  passive slope  {doc['k_p_per_strain']:.4g} ± {doc['k_p_per_strain_sd']:.2g} N per unit strain",
             f"  total slope    {doc['k_t_per_strain']:.4g} ± {doc['k_t_per_strain_sd']:.2g} N per unit strain",
             f"  blocked force  F_M0 = {doc['F_M0']:.4g} ± {doc['F_M0_sd']:.2g} N",
             f"  active/passive at strain {doc['active_to_passive_ratio_strain']:.3g}: "
             f"{doc['active_to_passive_ratio']:.3g}"]
    if doc["k_p"] is not None:
        lines.append(f"  k_p = {doc['k_p']:.4g} ± {doc['k_p_sd']:.2g} N/m, k_t = {doc['k_t']:.4g} ± "
                     f"{doc['k_t_sd']:.2g} N/m (L0 = {doc['length']:g} m)")
    if doc["stresses"]:
        s = doc["stresses"]["at_F_M0"]
        lines.append(f"  stresses at F_M0 (B1, B2, B3): {s['sigma_a_Pa'] / 1e6:.3g}, {s['sigma_b_Pa'] / 1e6:.3g}, "
                     f"{s['tau_c_Pa'] / 1e6:.3g} MPa (S = {s['spring_index']:.3g})")
    if doc["equivalent_fibre_diameter"]:
        e = doc["equivalent_fibre_diameter"]
        lines.append(f"  equivalent fibre diameter (B4-B5): {e['d_sim'] * 1e3:.3g} mm "
                     f"(actual {e['d_actual'] * 1e3:.3g} mm, N = {e['coils']:.3g})")
    if doc["antagonistic"]:
        a = doc["antagonistic"]
        lines.append(f"  antagonistic stroke (App. D): {a['stroke_m'] * 1e3:.4g} mm "
                     f"(closed form {a['closed_form_m'] * 1e3:.4g} mm)")
    if doc.get("saved_type"):
        lines.append(f"  saved type {doc['saved_type']['name']!r} in {doc['saved_type']['path']}")
    lines += [f"  note: {n}" for n in doc["notes"]]
    return "\n".join(lines)


# --------------------------------------------------------------------------- fit


def _band_of(prop, t_cycle: float) -> dict[str, np.ndarray]:
    return {"P_grid": prop.values["P_grid"], "V_grid": prop.values["V_grid"],
            "t_grid": np.linspace(0.0, t_cycle, prop.values["P_grid"].shape[1])}


def cmd_fit(args: argparse.Namespace) -> int:
    """``ventricle fit``: identification, uncertainty, plot."""
    _check_sampling(args)
    base = params_from_args(args)
    plot = check_plot(args)
    names = ident.FIT_NAMES if not args.params else tuple(n.strip() for n in args.params.split(",") if n.strip())
    bad = [n for n in names if n not in ident.FIT_NAMES]
    if bad or not names or len(set(names)) < len(names):
        raise UsageError(f"ventricle fit: --params {args.params!r} is not valid: a comma-separated subset of "
                         f"{','.join(ident.FIT_NAMES)}, each once")
    measured = ident.read_measured_csv(args.data, base.protocol.t_cycle)
    try:
        ident.check_coverage(measured, base, names)
    except ValueError as exc:
        raise ValueError(f"{args.data}: {exc}") from None
    with _connected(args) as scheduler:
        fit = ident.identify(measured, base, names, solver=args.solver)
        prop = ident.propagate_fit(fit, args.samples, args.seed, grid=BAND_GRID if plot else 0,
                                   scheduler=scheduler, progress=_progress(args))
        result = simulate(fit.params)
        doc = {"preset": base.preset, "file": str(args.data), "n_samples_measured": int(measured.t.size),
               **fit.to_json(), "metrics": result.metrics, "metric_units": METRIC_UNITS, **prop.intervals,
               "uncertainty": prop.to_json()}
        if plot:
            from softventricle.scripts.design_plots import plot_fit

            make_parent(plot, args)
            V_meas = ident.measured_volume(measured, result.metrics["EDV"], base.chamber.A_c)
            plot_fit(measured, V_meas, result.trace, ident.predicted(result.trace, measured.t),
                     _band_of(prop, base.protocol.t_cycle), plot, f"{base.preset.upper()} fit: {Path(args.data).name}")
        if args.json:
            print(json.dumps(doc))
            return 0
        print(_fit_text(doc))
        return 0


def _fmt_interval(doc: dict, key: str, unit: str) -> str:
    lo, hi = doc[f"{key}_interval"]
    return f"{key} {lo:.4g}–{hi:.4g} {unit}"


def _fit_text(doc: dict[str, Any]) -> str:
    lines = [f"fit of {doc['file']} ({doc['n_samples_measured']} samples) to the {doc['preset'].upper()} preset: "
             f"{doc['nfev']} model evaluations, {doc['message']}"]
    for n, p in doc["parameters"].items():
        if p["identifiable"]:
            lines.append(f"  {n:5s} {p['value']:10.4g} ± {p['sd']:.2g} {p['unit']:10s} ({p['phase']})")
        else:
            lines.append(f"  {n:5s} {'not identifiable':>10s}   {p['unit']:10s} ({p['phase']})")
    for d in doc["unidentifiable"]:
        lines.append(f"  flat direction: {d['combination']} is not fixed by these data")
    u = doc["uncertainty"]
    lines.append(f"  5–95 % over {u['n_valid']} draws: " + ", ".join(
        _fmt_interval(doc, k, METRIC_UNITS[k]) for k in ("SV", "P_max", "EF", "stroke_work")))
    return "\n".join(lines)


# --------------------------------------------------------------------------- design


def load_fit_json(path: str | Path) -> dict[str, Any]:
    """The values and log-covariance of a ``ventricle fit --json`` document.

    Raises:
        ValueError: ``"--hydraulics FILE: ..."`` if the file is not such a document: not JSON,
            no ``covariance_log`` with ``names`` (fitted Table 2 names, each once),
            ``log_values`` (finite numbers, one per name) and ``matrix`` (a finite, symmetric
            square matrix of that size).
    """
    what = "a `ventricle fit --json` document"
    try:
        doc = read_json(path, what, ("covariance_log",))
    except ValueError as exc:
        raise ValueError(f"--hydraulics {exc}") from None
    cov = doc["covariance_log"]
    if not isinstance(cov, dict) or set(cov) < {"names", "log_values", "matrix"}:
        keys = sorted(cov) if isinstance(cov, dict) else type(cov).__name__
        raise ValueError(f"--hydraulics {path}: not {what}: covariance_log must hold names, log_values and matrix "
                         f"(it has {keys})")
    names = cov["names"]
    if not (isinstance(names, list) and names and all(n in ident.FIT_NAMES for n in names)
            and len(set(names)) == len(names)):
        raise ValueError(f"--hydraulics {path}: covariance_log.names={names!r} is not valid: fitted parameters "
                         f"among {', '.join(ident.FIT_NAMES)}, each once")
    try:
        log_values = np.array(cov["log_values"], dtype=float)
        matrix = np.array(cov["matrix"], dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"--hydraulics {path}: covariance_log.log_values and .matrix must be numbers") from None
    if log_values.shape != (len(names),) or matrix.shape != (len(names), len(names)):
        raise ValueError(f"--hydraulics {path}: covariance_log has inconsistent shapes: {len(names)} names, "
                         f"log_values {log_values.shape}, matrix {matrix.shape}")
    if not (np.all(np.isfinite(log_values)) and np.all(np.isfinite(matrix)) and np.allclose(matrix, matrix.T)):
        raise ValueError(f"--hydraulics {path}: covariance_log must be finite with a symmetric matrix")
    return {"names": names, "log_values": log_values, "log_cov": matrix,
            "values": dict(zip(names, np.exp(log_values).tolist(), strict=True))}


def check_uncertain(params, uncertain: list[str], fit: dict | None) -> dict[str, str]:
    """``--uncertain`` as ``{name: range}``, each checked against ``params`` before any search.

    Raises:
        ValueError: for a malformed item or range, an unknown name, a name given twice (or
            under an alias), or one that ``--hydraulics`` samples too.
    """
    settings = parse_assignments(uncertain, "--uncertain")
    targets: dict[str, str] = {}
    for k, v in settings.items():
        target = parameter_set_by(k, params.kind)
        if target != k:
            raise UsageError(f"--uncertain {k}: give the parameter itself ({target}), not an alias")
        if isinstance(params.get(k), str):
            raise UsageError(f"--uncertain {k}: {k} is a name, not a number that can be uncertain")
        parse_range(k, v, float(params.get(k)))
        targets[k] = v
    if fit is not None:
        both = set(targets) & set(fit["names"])
        if both:
            raise UsageError(f"--uncertain {', '.join(sorted(both))} is also in --hydraulics: give it once")
    return targets


def design_draws(params, uncertain: list[str], fit: dict | None, n: int, seed: int
                 ) -> tuple[list[dict[str, float]], list[str]]:
    """Uncertainty draws for one design: uniform ``--uncertain`` ranges and the fit's covariance.

    Raises:
        ValueError: for a malformed range or a parameter given by both sources.
    """
    settings = check_uncertain(params, uncertain, fit)
    ranges = {k: parse_range(k, v, float(params.get(k))) for k, v in settings.items()}
    rng = np.random.default_rng(seed)
    draws = uniform_draws(ranges, n, rng) if ranges else [{} for _ in range(n)]
    sources = [f"{k}: uniform {lo:.4g}..{hi:.4g}" for k, (lo, hi) in ranges.items()]
    if fit is not None:
        logn = lognormal_draws(fit["names"], fit["log_values"], fit["log_cov"], n, rng)
        draws = [{**a, **b} for a, b in zip(draws, logn, strict=True)]
        sources.append(f"{', '.join(fit['names'])}: log-normal with the fit's covariance")
    return draws, sources


def cmd_design(args: argparse.Namespace) -> int:
    """``ventricle design``: search, rank, uncertainty for the best, plot."""
    if args.top < 1:
        raise ValueError(f"--top={args.top} is out of range: must be ≥ 1")
    if args.uncertainty_top < 0:
        raise ValueError(f"--uncertainty-top={args.uncertainty_top} is out of range: must be ≥ 0")
    with options_worded():
        design_mod.check_search(args.budget, args.chunk_size)
        if args.workers is not None:
            check_workers(args.workers)
    _check_sampling(args)
    plot = check_plot(args)
    with types_file(args.types_file):
        base = params_from_args(args)
        fit = load_fit_json(args.hydraulics) if args.hydraulics else None
        if fit is not None:
            base = with_overrides(base, fit["values"])
        check_uncertain(base, args.uncertain, fit)  # before the search, not after it
        loop = design_mod.read_target_loop(args.target_loop) if args.target_loop else None
        if loop is None and (args.target_sv is None or args.target_pmax is None):
            raise UsageError("ventricle design needs --target-sv and --target-pmax, or --target-loop FILE.csv")
        with options_worded():
            target = design_mod.make_target(args.target_sv, args.target_pmax, loop)
        user_axes = dict(parse_axis(a) for a in args.axis)
        axes = design_mod.design_axes(base.kind, args.budget, user_axes)
        keep = max(args.top, args.uncertainty_top, 3)
        with _connected(args) as scheduler:
            progress = Progress("design", enabled=not getattr(args, "quiet", False))
            try:
                with options_worded():
                    result = design_mod.search(base, target, axes, args.budget, args.seed, scheduler, progress,
                                               args.chunk_size, keep=keep)
            finally:
                progress.close()
            rows = result.rows[: args.top]
            band = None
            if args.uncertain or fit is not None:
                for k, row in enumerate(rows[: max(0, args.uncertainty_top)]):
                    draws, sources = design_draws(result.params[k], args.uncertain, fit, args.samples, args.seed)
                    prop = propagate(result.params[k], draws, args.seed, sources, grid=BAND_GRID if k == 0 else 0,
                                     scheduler=scheduler, progress=_progress(args),
                                     chunk_size=args.chunk_size or design_mod.TRACE_CHUNK)
                    row.update(prop.intervals)
                    row["uncertainty"] = prop.to_json()
                    if k == 0 and plot:
                        band = _band_of(prop, base.protocol.t_cycle)
            if plot:
                from softventricle.scripts.design_plots import plot_design

                loops = [(f"#{r['rank']} " + ", ".join(f"{k}={v:g}" if isinstance(v, float) else f"{k}={v}"
                                                       for k, v in r["design"].items()), simulate(p).trace)
                         for r, p in zip(rows[:3], result.params[:3], strict=False)]
                make_parent(plot, args)
                plot_design(result, loops, band, plot,
                            f"{base.preset.upper()}: {result.n_evaluated} designs of {result.n_grid}")
    if args.json:
        print(json.dumps(rows))
        return 0
    print(_design_text(result, rows))
    return 0


def _design_text(result, rows: list[dict]) -> str:
    t = result.target
    head = (f"target SV {t.SV:.4g} mL, P_max {t.P_max:.4g} mmHg" + (" and loop" if t.loop is not None else "")
            + f": {result.n_evaluated} of {result.n_grid} grid designs solved ({result.n_infeasible} infeasible)")
    names = list(result.axes)
    cols = [f"{'#':>3}", *[f"{n:>12}" for n in names], f"{'SV mL':>8}", f"{'P_max':>8}", f"{'EF':>6}",
            f"{'loop err':>9}", f"{'E/cycle J':>10}", " pareto"]
    lines = [head, "".join(cols)]
    for r in rows:
        vals = [f"{r['rank']:>3}"] + [f"{r['design'][n]:>12.4g}" if not isinstance(r["design"][n], str)
                                      else f"{r['design'][n]:>12}" for n in names]
        m = r["metrics"]
        vals += [f"{m['SV']:>8.3f}", f"{m['P_max']:>8.2f}", f"{m['EF']:>6.3f}", f"{r['loop_error']:>9.2e}",
                 f"{r['energy_per_cycle_J']:>10.4g}", "  *" if r["pareto"] else ""]
        lines.append("".join(vals))
        if "SV_interval" in r:
            lines.append("      5–95 %: " + ", ".join(_fmt_interval(r, k, METRIC_UNITS[k])
                                                     for k in ("SV", "P_max", "EF", "stroke_work")))
    return "\n".join(lines)


# --------------------------------------------------------------------------- bench


def _bench_rows(result) -> list:
    return [(r["design"], r["metrics"], r["loop_error"], r["energy_per_cycle_J"], r["pareto"]) for r in result.rows]


def run_design_bench(quick: bool = False, repeats: int = 3, workers: int = 2) -> dict[str, Any]:
    """Design evaluations per second in-process and on a local Dask cluster, same run, same designs.

    The workload is the million-design command's (``ventricle design --preset tcpa
    --target-sv 9 --target-pmax 37``) at a budget of 200,000 (2,000 with ``quick``): the TCPA
    default grid refined to the budget (171,696 designs; 1,680), in chunks of 8,192 (256), so
    that each of the cluster's ``workers`` processes (one core each: one Dask thread, the
    compiled kernel on one thread) gets several tasks, each worth its overhead. Three runs of
    the same search, interleaved over ``repeats``: in-process as by default (the kernel on every
    core), in-process with the kernel on one thread (one core: what each worker is), and on
    the cluster. ``design_dask_local_speedup`` is the cluster against the one-core run: how the
    search scales with the workers; ``design_dask_vs_inprocess_threaded`` against the default,
    which already uses the cores the cluster's workers run on. The cluster is started and
    warmed up before timing, and shut down with its processes waited for before this returns
    (nothing of it runs on into a later measurement). Medians of ``repeats``.
    ``design_evals_per_s_traced`` is the in-process rate of a search that traces every design
    (a target loop, 500 designs; 250 with ``quick``).
    """
    from softventricle.models.design.scaleout import TargetLoop

    base = get_preset("tcpa")
    from softventricle.models.physics import kernel

    budget, chunk = (2000, 256) if quick else (200_000, 8192)
    target = design_mod.make_target(9.0, 37.0, None)
    axes = design_mod.design_axes("tcpa", budget)

    def timed(scheduler=None, one_thread: bool = False) -> tuple[float, Any]:
        with kernel.thread_limit(1) if one_thread else contextlib.nullcontext():
            t0 = time.perf_counter()
            out = design_mod.search(base, target, axes, budget, scheduler=scheduler, chunk_size=chunk)
            return time.perf_counter() - t0, out

    times: dict[str, list[float]] = {"in": [], "one": [], "dask": []}
    with local_cluster(workers) as client:
        design_mod.search(base, target, {k: v[:2] for k, v in axes.items()}, scheduler=client)  # warm-up
        for _ in range(repeats):
            t, res_in = timed()
            times["in"].append(t)
            t, res_one = timed(one_thread=True)
            times["one"].append(t)
            t, res_dask = timed(client)
            times["dask"].append(t)
    t_in, t_one, t_dask = (statistics.median(times[k]) for k in ("in", "one", "dask"))
    equal = all(_bench_rows(res_in) == _bench_rows(other) and res_in.n_evaluated == other.n_evaluated
                and all(np.array_equal(a, b) for a, b in zip(res_in.front, other.front, strict=True))
                for other in (res_one, res_dask))
    n = res_in.n_evaluated + res_in.n_infeasible
    tr = simulate(base).trace
    loop_target = design_mod.make_target(None, None, TargetLoop.from_curve(tr.V, tr.P))
    n_traced = 250 if quick else 500
    flat_axes = design_mod.default_axes("tcpa")
    t0 = time.perf_counter()
    traced = design_mod.search(base, loop_target, flat_axes, budget=n_traced, seed=0)
    t_traced = time.perf_counter() - t0
    return {"design_evals": n, "design_evals_per_s_inprocess": n / t_in,
            "design_evals_per_s_inprocess_one_thread": n / t_one, "kernel_threads": kernel.threads(),
            "design_evals_per_s_dask_local": n / t_dask, "design_dask_workers": workers,
            "design_dask_local_speedup": t_one / t_dask, "design_dask_vs_inprocess_threaded": t_in / t_dask,
            "design_dask_equals_inprocess": bool(equal),
            "design_chunk_size": chunk, "design_evals_traced": traced.n_evaluated + traced.n_infeasible,
            "design_evals_per_s_traced": (traced.n_evaluated + traced.n_infeasible) / t_traced,
            "goal_design_evals_per_s_inprocess": 500, "goal_design_dask_local_speedup": 1.6}


def format_bench(r: dict[str, Any]) -> str:
    """Human-readable lines for the design bench keys."""
    return (f"design search ({r['design_evals']} TCPA designs for SV and P_max, chunks of {r['design_chunk_size']})\n"
            f"  in-process             {r['design_evals_per_s_inprocess']:.0f} designs/s"
            f"   (goal ≥ {r['goal_design_evals_per_s_inprocess']}; kernel on {r['kernel_threads']} thread(s))\n"
            f"  in-process, one core   {r['design_evals_per_s_inprocess_one_thread']:.0f} designs/s\n"
            f"  Dask LocalCluster ({r['design_dask_workers']} workers, one core each) "
            f"{r['design_evals_per_s_dask_local']:.0f} designs/s: {r['design_dask_local_speedup']:.2f}x one core "
            f"(design_dask_local_speedup, goal ≥ {r['goal_design_dask_local_speedup']}), "
            f"{r['design_dask_vs_inprocess_threaded']:.2f}x in-process on every core; "
            f"results equal: {r['design_dask_equals_inprocess']})\n"
            f"  in-process, every design traced (loop target, {r['design_evals_traced']} designs) "
            f"{r['design_evals_per_s_traced']:.0f} designs/s")
