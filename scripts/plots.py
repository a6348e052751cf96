"""Plots of P–V loops, traces and sweeps (matplotlib, Agg backend, PNG files)."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from softventricle.models.datafiles import atomic_write  # noqa: E402
from softventricle.models.physics import units  # noqa: E402

PHASE_COLOURS = {"IVC": "#fde0dd", "ejection": "#fa9fb5", "IVR": "#c6dbef", "filling": "#e5f5e0"}


def save_figure(fig, path: str | Path) -> Path:
    """Write the figure in one step (a failed write leaves no partial file) and close it."""
    path = Path(path)
    try:
        with atomic_write(path) as tmp:
            fig.savefig(tmp, dpi=120, bbox_inches="tight", format=path.suffix.lstrip(".") or "png")
    finally:
        plt.close(fig)
    return path


def plot_loops(loops: Sequence[tuple[str, object]], path: str | Path, title: str = "",
               legend_title: str | None = None) -> Path:
    """Overlay P–V loops; ``loops`` is a list of (label, CycleTrace)."""
    fig, ax = plt.subplots(figsize=(5.5, 4.5))
    colours = plt.cm.viridis(np.linspace(0.0, 0.85, max(len(loops), 1)))
    for (label, tr), col in zip(loops, colours, strict=False):
        ax.plot(tr.V, tr.P, color=col, lw=1.8, label=label)
        ax.plot(tr.V[0], tr.P[0], "o", color=col, ms=4)
    ax.set_xlabel("Volume V (mL)")
    ax.set_ylabel("Pressure P (mmHg)")
    ax.set_title(title)
    ax.grid(alpha=0.3)
    if loops:
        ax.legend(title=legend_title, fontsize=8, title_fontsize=8)
    return save_figure(fig, path)


def _shade_phases(ax, trace) -> None:
    """Shade ``ax`` by the trace's phases, the colours of :data:`PHASE_COLOURS`."""
    t, phase = trace.t, np.asarray(trace.phase)
    start = 0
    for k in range(1, len(t) + 1):
        if k == len(t) or phase[k] != phase[start]:
            ax.axvspan(t[start], t[min(k, len(t) - 1)], color=PHASE_COLOURS.get(str(phase[start]), "w"), lw=0)
            start = k


def plot_cycle(trace, path: str | Path, title: str = "") -> Path:
    """P–V loop beside P, P_act, V and Q against time, phases shaded."""
    fig = plt.figure(figsize=(11, 4.8))
    ax_pv = fig.add_subplot(1, 2, 1)
    ax_p = fig.add_subplot(3, 2, 2)
    ax_v = fig.add_subplot(3, 2, 4, sharex=ax_p)
    ax_q = fig.add_subplot(3, 2, 6, sharex=ax_p)
    phase = np.asarray(trace.phase)
    for name, colour in PHASE_COLOURS.items():
        mask = phase == name
        ax_pv.plot(trace.V[mask], trace.P[mask], ".", ms=2.5, color=colour, label=name)
    ax_pv.plot(trace.V, trace.P, "k-", lw=1.2)
    ax_pv.set_xlabel("Volume V (mL)")
    ax_pv.set_ylabel("Pressure P (mmHg)")
    ax_pv.legend(fontsize=8, markerscale=4)
    ax_pv.grid(alpha=0.3)
    ax_pv.set_title(title)
    t = trace.t
    for ax in (ax_p, ax_v, ax_q):
        _shade_phases(ax, trace)
        ax.grid(alpha=0.3)
    ax_p.plot(t, trace.P, "k", lw=1.2, label="P")
    ax_p.plot(t, trace.P_act, "r--", lw=1.0, label="P_act")
    ax_p.plot(t, trace.P_recoil, "m:", lw=1.0, label="P_recoil")
    ax_p.set_ylabel("mmHg")
    ax_p.legend(fontsize=7, loc="upper right")
    ax_v.plot(t, trace.V, "b", lw=1.2)
    ax_v.set_ylabel("V (mL)")
    ax_q.plot(t, trace.Q_out, "g", lw=1.2, label="Q_out")
    ax_q.plot(t, trace.Q_in, "b", lw=1.0, label="Q_in")
    ax_q.set_ylabel("Q (mL/s)")
    ax_q.legend(fontsize=7, loc="upper right")
    ax_q.set_xlabel("time in cycle t (s)")
    return save_figure(fig, path)


def plot_wk3(comparison, trace, A_c: float, path: str | Path, title: str = "") -> Path:
    """Fig. 3c as the paper draws it, over the whole cycle, phases shaded.

    (a) the AWK3's input, the actuator force on the chamber F_act = A_c·P_act (N); (b) the WK3's
    input, the chamber pressure sampled with sensor noise; (c) the dP/dt the WK3 must take of
    it; (d) the volumes: the AWK3's (the stand-in for the measurement) and the WK3's from the
    clean and the noisy pressure. ``comparison`` is :func:`~softventricle.models.physics.wk3.compare_volume`'s
    for ``trace``; ``A_c`` the chamber's area (m²).
    """
    c = comparison
    fig, axes = plt.subplots(4, 1, figsize=(7, 9), sharex=True)
    ax_f, ax_p, ax_d, ax_v = axes
    for ax in axes:
        _shade_phases(ax, trace)
        ax.grid(alpha=0.3)
    ax_f.plot(trace.t, units.mmhg_to_pa(trace.P_act) * A_c, "k", lw=1.4, label="F_act = A_c·P_act (AWK3 input)")
    ax_f.set_ylabel("F_act (N)")
    ax_f.legend(fontsize=8, loc="upper right")
    ax_f.set_title(title)
    noise = f"{c.noise_mmHg} mmHg RMS, {c.sample_rate_Hz:g} Hz"
    ax_p.plot(c.t, c.P_noisy, color="0.55", lw=0.6, label=f"P sampled + noise ({noise}): WK3 input")
    ax_p.plot(c.t, c.P, "k", lw=1.2, label="P (AWK3 output)")
    ax_p.set_ylabel("P (mmHg)")
    ax_p.legend(fontsize=8, loc="upper right")
    ax_d.plot(c.t, c.dPdt_noisy, color="0.55", lw=0.6,
              label=f"from the noisy samples (noise {c.dPdt_noise_rms:.3g} RMS)")
    ax_d.plot(c.t, c.dPdt_clean, "k", lw=1.2, label="from the clean samples")
    ax_d.set_ylabel("dP/dt (mmHg/s)")
    ax_d.legend(fontsize=8, loc="upper right")
    ax_v.plot(c.t, c.V_awk3, "k", lw=2, label="AWK3 (actuator force in)")
    ax_v.plot(c.t, c.V_wk3_clean, "b--", lw=1.4,
              label=f"WK3, clean pressure in (largest error {c.max_error_clean:.3g} mL)")
    ax_v.plot(c.t, c.V_wk3_noisy, "r:", lw=1.4,
              label=f"WK3, noisy pressure in ({c.noise_volume_error:.2g} mL from the clean)")
    ax_v.set_xlabel("time in cycle t (s)")
    ax_v.set_ylabel("V (mL)")
    ax_v.legend(fontsize=8, loc="lower left")
    return save_figure(fig, path)
