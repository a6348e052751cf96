"""The SEA timing that shows Fig. 4's trends with Table 2's values, found by sweeping it.

``python -m softventricle.scripts.sea_timing`` runs the Fig. 4b–e and S5c sweeps of the SEA
at several systole durations (1.5 s motor advance, then a hold at the end stop) in the
paper's 30 s cycle and prints, per duration, whether each trend the paper's captions state
holds (docs/model.md, open point 4, quotes the table).
"""

from __future__ import annotations

import argparse
import sys

import numpy as np

from softventricle.models.physics.parameters import get_preset, with_overrides
from softventricle.models.physics.simulate import simulate

T_SYS: tuple[float, ...] = (1.5, 2.5, 2.75, 3.0, 3.25, 3.5, 3.75, 4.5, 9.0)
"""Systole durations tried (s): 1.5 s is App. E's contraction alone, 9 s is 30 % of 30 s."""

CHECKS: tuple[str, ...] = ("preload", "afterload", "springs", "load", "duty")


def trends(t_sys: float, t_cycle: float = 30.0) -> dict[str, bool | float]:
    """Whether each Fig. 4 / S5c trend holds for a systole of ``t_sys`` s (and two margins)."""
    base = with_overrides(get_preset("sea"), {"t_cycle": t_cycle, "systole_fraction": t_sys / t_cycle})

    def sweep(name, values):
        return [simulate(with_overrides(base, {name: v})).metrics for v in values]

    def col(ms, k):
        return np.array([m[k] for m in ms])

    pre = sweep("x_ED", (0.015, 0.0175, 0.020))
    aft = sweep("R2_scale", (0.5, 1.0, 2.0, 4.0))
    spr = sweep("phi_M", (0, 2, 4))
    load = sweep("F_ext", (0.0, 5.0, 10.0))
    duty = sweep("PWM", (255, 232))
    falling = {k: bool(np.all(np.diff(col(ms, "SV")) < 0) and np.all(np.diff(col(ms, "P_max")) < 0))
               for k, ms in (("preload", pre), ("springs", spr), ("load", load))}
    esv_ratio = float(np.ptp(col(pre, "ESV")) / np.ptp(col(pre, "EDV")))
    sv = col(aft, "SV")
    return {
        "preload": falling["preload"] and esv_ratio <= 0.25 and np.ptp(col(pre, "EDP")) <= 0.5,
        "afterload": bool(np.all(np.diff(col(aft, "P_max")) > 0) and np.all(np.diff(sv) < 0) and sv[3] <= 0.85 * sv[1]),
        "springs": falling["springs"],
        "load": falling["load"],
        "duty": bool(duty[1]["SV"] < duty[0]["SV"] and duty[1]["P_max"] <= duty[0]["P_max"]),
        "esv_spread_over_edv_spread": esv_ratio,
        "sv_x4_over_x1": float(sv[3] / sv[1]) if sv[1] > 0 else float("nan"),
    }


def main(argv: list[str] | None = None) -> int:
    """Print the table."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--t-sys", type=float, nargs="*", default=list(T_SYS), help="systole durations (s)")
    args = ap.parse_args(argv)
    print("| systole (s) | " + " | ".join(CHECKS) + " | ESV spread / EDV spread | SV(R2×4)/SV(R2×1) |")
    print("|---" * (len(CHECKS) + 3) + "|")
    for t in args.t_sys:
        r = trends(t)
        marks = " | ".join("yes" if r[k] else "**no**" for k in CHECKS)
        ratio = r["sv_x4_over_x1"]
        ratio = "no ejection" if ratio != ratio else f"{ratio:.2f}"
        print(f"| {t:g} | {marks} | {r['esv_spread_over_edv_spread']:.2f} | {ratio} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
