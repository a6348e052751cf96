"""The sweeps behind docs/model.md's "Where Table 2 cannot give the paper's figures".

``python -m softventricle.scripts.table2_limits`` derives each bound of
:mod:`softventricle.models.physics.limits` for the presets, runs the model across it and prints the
tables the section quotes (Markdown). About a minute on one core.
"""

from __future__ import annotations

import argparse
import contextlib
import sys
import tempfile
from collections.abc import Iterator
from dataclasses import replace
from pathlib import Path

import numpy as np
from scipy.optimize import brentq

from softventricle.models.physics import limits, tcpa_types, units
from softventricle.models.physics.parameters import get_preset, with_overrides
from softventricle.models.physics.simulate import simulate


def _sv(params, **overrides) -> float:
    return simulate(with_overrides(params, overrides)).metrics["SV"]


def sea_afterload() -> list[str]:
    """Bound 1: the SEA's afterload at the paper's 9 s systole."""
    base = with_overrides(get_preset("sea"), {"systole_fraction": 0.3})
    h, ch, a = base.hydraulics, base.chamber, base.actuator
    t_hold = base.protocol.t_sys - a.t_advance
    E_star = limits.afterload_elastance_limit(h.R1, h.R2, t_hold)
    out = [f"Hold {t_hold:g} s: a 15 % fall from R2 × 1 to × 4 needs E_es ≤ {E_star:.3g} mmHg/mL "
           f"(τ = (R1 + R2)/E_es ≥ {(h.R1 + h.R2) / E_star:.3g} s).", "",
           "| stiffness | E_es (mmHg/mL) | first-order SV(×4)/SV(×1) |", "|---|---|---|"]
    for name, k in (("k_s in series with k_c", a.k_s * ch.k_c / (a.k_s + ch.k_c)), ("k_c", ch.k_c),
                    ("k_s + k_c", a.k_s + ch.k_c)):
        E = units.elastance_mmhg_per_ml(k, ch.A_c)
        out.append(f"| {name} | {E:.3g} | {limits.afterload_sv_ratio(E, h.R1, h.R2, t_hold):.3f} |")
    out += ["", "The model at the 9 s systole, its chamber (A_c, k_c, k_s, F_stall, V_free) scaled by f, which "
            "keeps the mechanics and divides E_es = k_c/A_c² by f:", "",
            "| f | E_es (mmHg/mL) | SV × 1 / × 2 / × 4 (mL) | model SV(×4)/SV(×1) | first-order |",
            "|---|---|---|---|---|"]
    for f in (1.0, 2.0, 3.0, 4.0, 6.0, 8.0):
        p = with_overrides(base, {"A_c": ch.A_c * f, "k_c": ch.k_c * f, "k_s": a.k_s * f, "F_stall": a.F_stall * f,
                                  "V_free": ch.V_free * f})
        sv = [_sv(p, R2_scale=s) for s in (1.0, 2.0, 4.0)]
        E = units.elastance_mmhg_per_ml(ch.k_c * f, ch.A_c * f)
        out.append(f"| {f:g} | {E:.3g} | {sv[0]:.3g} / {sv[1]:.3g} / {sv[2]:.3g} | {sv[2] / sv[0]:.3f} | "
                   f"{limits.afterload_sv_ratio(E, h.R1, h.R2, t_hold):.3f} |")
    return out


@contextlib.contextmanager
def blocked_force(params, f_m0: float) -> Iterator:
    """Within the block, ``params`` with its muscle type's blocked force set to ``f_m0`` (N).

    The type is saved, under a name of its own, to a types file of the block's own.
    """
    t = replace(params.actuator.muscle, name="limits-sweep", source="illustrative", F_M0_N=float(f_m0))
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "types.json"
        tcpa_types.save_user_type(t, path)
        with tcpa_types.types_file(path):
            yield with_overrides(params, {"tcpa_type": t.name})


def tcpa_timing() -> list[str]:
    """Bound 2: the TCPA's ejection, mostly after t_sys."""
    base = get_preset("tcpa")
    h = base.hydraulics
    roomy = with_overrides(base, {"V_free": 5000.0})  # large strokes must not empty the chamber
    f_inf = limits.systolic_fraction(simulate(with_overrides(roomy, {"P_th": 1e-3, "P_ref": 0.0})).trace)
    m = base.actuator.muscle
    out = [f"R1·C1 = {h.R1 * h.C1:.3g} s against t_sys = {base.protocol.t_sys:g} s; the systolic fraction at the "
           f"preset is {limits.systolic_fraction(simulate(base).trace):.3f}; its limit for every F_M0, length and "
           f"k_t (the circuit with P_th, P_ref → 0) is {f_inf:.3f}.", "",
           "| F_M0 (N) | free contraction | drive amplitude (mmHg) | SV (mL) | systolic fraction |",
           "|---|---|---|---|---|"]
    free35 = limits.free_contraction_amplitude_mmhg(base, tcpa_types.FREE_CONTRACTION_MAX)
    k = m.k_t * m.length_m
    for f_m0 in (m.F_M0_N, tcpa_types.FREE_CONTRACTION_MAX * k, 20.0, 40.0, 100.0, 400.0):
        with blocked_force(roomy, f_m0) as p:
            r, amplitude = simulate(p), limits.drive_amplitude_mmhg(p)
        out.append(f"| {f_m0:.3g} | {f_m0 / k:.2f} | {amplitude:.4g} | {r.metrics['SV']:.3g} | "
                   f"{limits.systolic_fraction(r.trace):.3f} |")
    out += ["", f"At the 35 % free contraction the drive amplitude is {free35:.4g} mmHg.", "",
            "| doubled | SV (mL) | change |", "|---|---|---|"]
    sv0 = _sv(base)
    for name in ("R1", "R2", "C1", "R3", "C2", "R4"):
        sv = _sv(base, **{name: 2.0 * getattr(h, name)})
        out.append(f"| {name} | {sv:.3g} | {100.0 * (sv / sv0 - 1.0):+.0f} % |")
    return out


def tcpa_refill() -> list[str]:
    """Bound 3: the TCPA's negative EDP, a refill that lags the release."""
    base = get_preset("tcpa")

    def edp(**ov) -> float:
        return simulate(with_overrides(base, ov)).metrics["EDP"]

    def cycle(t_dia: float) -> dict:
        return {"t_cycle": base.protocol.t_sys + t_dia, "systole_fraction": base.protocol.t_sys / (
            base.protocol.t_sys + t_dia)}

    out = ["| setting | EDP, model (mmHg) | EDP, first-order P_ref − w (mmHg) |", "|---|---|---|"]
    rows = [("Table 2", {})] + [(f"R4 = {v:g}", {"R4": v}) for v in (10.0, 7.0, 3.0, 1.4)] + [
        (f"diastole {v:g} s", cycle(v)) for v in (26.0, 31.0, 51.0)] + [(f"F_ext = {v:g} N", {"F_ext": v})
                                                                          for v in (0.0, 10.0, 25.0)]
    for label, ov in rows:
        p = with_overrides(base, ov)
        out.append(f"| {label} | {edp(**ov):.3g} | {p.hydraulics.P_ref - limits.refill_suction_mmhg(p):.3g} |")
    out += ["", "| EDP reaches 0 mmHg at | R4 (mmHg·s/mL) | τ_c (s) | diastole (s) |", "|---|---|---|---|"]
    for label, load in (("the preset (φ_M = 4, 5 N)", {}), ("Fig. 6e's heaviest (φ_M = 9, 25 N)",
                                                           {"phi_M": 9, "F_ext": 25.0})):
        def at(load=load, **ov) -> float:
            return edp(**load, **ov)
        r4 = brentq(lambda v: at(R4=v), 0.5, 14.0, xtol=1e-3)
        tc = brentq(lambda v: at(tau_c=v), 1.0, 7.62, xtol=1e-3)
        td = brentq(lambda v: at(**cycle(v)), 21.0, 80.0, xtol=1e-2)
        out.append(f"| {label} | {r4:.3g} | {tc:.3g} | {td:.3g} |")
    return out


def tcpa_modules() -> list[str]:
    """Bound 4: Figs. 6e and 6f."""
    base = get_preset("tcpa")
    m, k_c, F_ext = base.actuator.muscle, base.chamber.k_c, base.actuator.F_ext
    slopes = [limits.load_stroke_slope(k_c, phi, t.k_p, t.k_t) for t in tcpa_types.TCPA_TYPES.values()
              for phi in (1, 4, 8, 16)]
    lim = limits.module_peak_force_length_limit(F_ext, k_c, m.k_p_per_strain_N, m.k_t_per_strain_N)
    out = [f"dΔx/dF_ext over every Table 1 type and φ_M = 1–16: {min(slopes):.3g} to {max(slopes):.3g} m/N (> 0).",
           "", "Stroke work against F_ext at φ_M = 8 (model):", "", "| F_ext (N) | SV (mL) | stroke work (mmHg·mL) |",
           "|---|---|---|"]
    for f in (0.0, 5.0, 10.0, 20.0, 30.0):
        r = simulate(with_overrides(base, {"phi_M": 8, "F_ext": f})).metrics
        out.append(f"| {f:g} | {r['SV']:.3g} | {r['stroke_work']:.4g} |")
    out += ["", f"At {F_ext:g} N the stroke peaks in φ_M only if F_M0·L < {lim:.3g} N·m (S-0.47-0.75's slopes); "
            f"with its {m.length_m:g} m that is F_M0 < {lim / m.length_m:.3g} N:", "",
            "| F_M0 (N) | F_M0·L (N·m) | φ_M at the stroke's peak | SV at φ_M = min(peak, 16) (mL) |",
            "|---|---|---|---|"]
    for f_m0 in (7.0, 6.0, 5.0, 4.0, 3.0):
        peak = limits.module_count_peak(F_ext, k_c, m.k_p, m.k_t, f_m0)
        with blocked_force(base, f_m0) as p:
            sv = _sv(p, phi_M=int(min(round(peak), 16)))
        out.append(f"| {f_m0:g} | {f_m0 * m.length_m:.3g} | {peak:.3g} | {sv:.3g} |")
    return out


SECTIONS = {"sea-afterload": sea_afterload, "tcpa-timing": tcpa_timing, "tcpa-refill": tcpa_refill,
            "tcpa-modules": tcpa_modules}


def main(argv: list[str] | None = None) -> int:
    """Print the tables (all, or the ``--only`` ones)."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--only", choices=list(SECTIONS), action="append", help="one section (repeatable)")
    args = ap.parse_args(argv)
    for name in args.only or SECTIONS:
        print(f"## {name}\n")
        print("\n".join(SECTIONS[name]()), end="\n\n", flush=True)
    return 0


if __name__ == "__main__":
    np.set_printoptions(precision=4)
    sys.exit(main())
