"""Plots of the design framework: isometric test, identification, design search (PNG, Agg)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from softventricle.scripts.plots import plt, save_figure


def plot_isometric(data, fit, antagonistic: dict | None, length_m: float | None, path: str | Path,
                   title: str = "") -> Path:
    """Force–strain curves as Fig. 5b, and the antagonistic construction of Fig. S4b."""
    fig, (ax, ax2) = plt.subplots(1, 2, figsize=(11, 4.2))
    eps = np.linspace(0.0, max(fit.strain_max, 1e-9), 50)
    ax.plot(data.strain, data.passive_force, "o", color="C0", ms=4, label="passive (measured)")
    ax.plot(eps, fit.passive(eps), "-", color="C0", label=f"k_p: {fit.E_p:.3g} ± {fit.E_p_sd:.2g} N/strain")
    ax.plot(data.strain, data.total_force, "s", color="C3", ms=4, label="total (measured)")
    ax.plot(eps, fit.total(eps), "-", color="C3",
            label=f"k_t: {fit.E_t:.3g} ± {fit.E_t_sd:.2g} N/strain, F_M0 {fit.F_M0:.3g} ± {fit.F_M0_sd:.2g} N")
    ax.plot(data.strain, data.total_force - data.passive_force, "^", color="C2", ms=4, label="active = total − passive")
    ax.plot(eps, fit.total(eps) - fit.passive(eps), "--", color="C2")
    ax.set_xlabel("strain (1)")
    ax.set_ylabel("force (N)")
    ax.set_title(title or "isometric test")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    if antagonistic is None or length_m is None:
        ax2.text(0.5, 0.5, "antagonistic stroke needs --length", ha="center", va="center", transform=ax2.transAxes)
        ax2.set_axis_off()
    else:
        s_max = 1.6 * antagonistic["strain"]
        s = np.linspace(0.0, s_max, 100)
        pre = antagonistic.get("prestrain", 0.0)
        ax2.plot(s * length_m * 1e3, fit.passive(pre + s), color="C0", label="idle muscle: passive, stretched by x")
        ax2.plot(s * length_m * 1e3, fit.total(pre - s), color="C3", label="heated muscle: total, shortened by x")
        ax2.plot(antagonistic["stroke_m"] * 1e3, antagonistic["force_N"], "ko",
                 label=f"stroke {antagonistic['stroke_m'] * 1e3:.3g} mm")
        ax2.set_xlabel("displacement x (mm)")
        ax2.set_ylabel("force (N)")
        ax2.set_title("antagonistic pair (App. D)")
        ax2.grid(alpha=0.3)
        ax2.legend(fontsize=7)
    return save_figure(fig, path)


def _band(ax, t, grid_values, colour, label):
    lo, hi = np.quantile(grid_values, [0.05, 0.95], axis=0)
    ax.fill_between(t, lo, hi, color=colour, alpha=0.3, lw=0, label=label)


def plot_fit(measured, V_measured, fitted_trace, predicted, band: dict | None, path: str | Path,
             title: str = "") -> Path:
    """Fitted P–V loop over the measured one (with the 5–95 % band), channels and residuals."""
    fig = plt.figure(figsize=(14, 6))
    gs = fig.add_gridspec(2, 4)
    ax_pv = fig.add_subplot(gs[:, 0])
    t = measured.t
    if band is not None:
        for k in range(min(100, band["P_grid"].shape[0])):
            ax_pv.plot(band["V_grid"][k], band["P_grid"][k], color="C1", lw=0.4, alpha=0.15)
        ax_pv.plot([], [], color="C1", lw=1, alpha=0.5, label="sampled fits (uncertainty)")
    ax_pv.plot(V_measured, measured.P, ".", color="0.5", ms=1.5, label="measured")
    ax_pv.plot(fitted_trace.V, fitted_trace.P, "k-", lw=1.4, label="fitted model")
    ax_pv.set_xlabel("V (mL)")
    ax_pv.set_ylabel("P (mmHg)")
    ax_pv.set_title(title or "fit")
    ax_pv.grid(alpha=0.3)
    ax_pv.legend(fontsize=7)
    units = {"P": "mmHg", "Q_out": "mL/s", "Q_in": "mL/s"}
    for col, c in enumerate(("P", "Q_out", "Q_in"), start=1):
        ax = fig.add_subplot(gs[0, col])
        ax.plot(t, measured.channel(c), ".", color="0.5", ms=1.5, label="measured")
        ax.plot(t, predicted.channel(c), "k-", lw=1.0, label="fitted")
        if band is not None and c == "P":
            _band(ax, band["t_grid"], band["P_grid"], "C1", "5–95 %")
        ax.set_ylabel(f"{c} ({units[c]})")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
        axr = fig.add_subplot(gs[1, col], sharex=ax)
        axr.plot(t, measured.channel(c) - predicted.channel(c), ".", ms=1.5, color="C0")
        axr.axhline(0.0, color="k", lw=0.8)
        axr.set_ylabel(f"residual {c} ({units[c]})")
        axr.set_xlabel("t (s)")
        axr.grid(alpha=0.3)
    fig.tight_layout()
    return save_figure(fig, path)


def plot_design(result, loops: list[tuple[str, object]], band: dict | None, path: str | Path,
                title: str = "") -> Path:
    """Pareto plot (loop error vs energy per cycle) beside the best loops and the target.

    ``result`` is a :class:`~softventricle.models.design.design.DesignResult`: its thinned
    scatter of the solved designs, its Pareto front and its best rows.
    """
    fig, (ax, ax2) = plt.subplots(1, 2, figsize=(12, 4.8))
    target, rows = result.target, result.rows
    err, energy = result.scatter
    label = "evaluated designs" if err.size == result.n_evaluated else f"{err.size:,} of the evaluated designs"
    ax.scatter(energy, err, s=6, color="0.6", label=label)
    front_err, front_energy = result.front
    ax.plot(front_energy, front_err, "o-", color="C3", ms=4, label="Pareto front")
    for r in rows[:3]:
        ax.annotate(f"#{r['rank']}", (r["energy_per_cycle_J"], r["loop_error"]), fontsize=8,
                    xytext=(4, 4), textcoords="offset points")
    ax.set_xlabel("energy per cycle (J)")
    ax.set_ylabel("loop error (1)")
    ax.set_yscale("log")
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=7)
    ax.set_title(title or "design search")
    if band is not None:
        for k in range(min(100, band["P_grid"].shape[0])):
            ax2.plot(band["V_grid"][k], band["P_grid"][k], color="C0", lw=0.4, alpha=0.12)
        ax2.plot([], [], color="C0", alpha=0.5, label="#1 under uncertainty")
    if target.loop is not None:
        ax2.plot(target.loop.V, target.loop.P, "k--", lw=2, label="target loop")
    for k, (label, tr) in enumerate(loops):
        ax2.plot(tr.V, tr.P, color=f"C{k + 1}", lw=1.4, label=label)
    ax2.axhline(target.P_max, color="0.4", lw=0.8, ls=":", label=f"target P_max {target.P_max:.3g} mmHg")
    ax2.set_xlabel("V (mL)")
    ax2.set_ylabel("P (mmHg)")
    ax2.set_title(f"best designs (target SV {target.SV:.3g} mL)")
    ax2.grid(alpha=0.3)
    ax2.legend(fontsize=7, loc="center")
    return save_figure(fig, path)
