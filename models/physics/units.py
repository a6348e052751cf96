"""Unit conversions: the one place where hydraulic and mechanical units meet.

Hydraulics use the paper's units (mmHg, mL, s); mechanics use SI (N, m, N/m, m²).
Every conversion between the two systems goes through the constants here.
"""

from __future__ import annotations

PA_PER_MMHG: float = 133.322
"""Pascal per millimetre of mercury (conventional mmHg)."""

M3_PER_ML: float = 1.0e-6
"""Cubic metres per millilitre."""

J_PER_MMHG_ML: float = PA_PER_MMHG * M3_PER_ML
"""Joule per mmHg·mL (the unit of stroke work in P–V coordinates)."""


def mmhg_to_pa(p_mmhg: float) -> float:
    """Pressure in mmHg -> Pa."""
    return p_mmhg * PA_PER_MMHG


def ml_to_m3(v_ml: float) -> float:
    """Volume in mL -> m³."""
    return v_ml * M3_PER_ML


def force_to_mmhg(force_n: float, area_m2: float) -> float:
    """A force (N) spread over an area (m²) as a pressure in mmHg."""
    return force_n / area_m2 / PA_PER_MMHG


def displacement_to_ml(x_m: float, area_m2: float) -> float:
    """A plate displacement (m) over an area (m²) as a swept volume in mL."""
    return x_m * area_m2 / M3_PER_ML


def elastance_mmhg_per_ml(k_n_per_m: float, area_m2: float) -> float:
    """A spring k (N/m) acting on a plate of area A (m²) as an elastance in mmHg/mL.

    A plate displacement x sweeps A·x of volume and the spring force k·x acts over A,
    so the pressure per swept volume is k / A².
    """
    return k_n_per_m / area_m2**2 * M3_PER_ML / PA_PER_MMHG
