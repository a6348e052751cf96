"""Isometric test analysis of a TCPA (§3.3, Appendices B–D).

An isometric test holds a muscle at a series of strains and measures the passive force
(cold) and the total force (fully heated) at each (Fig. 5a–b). The linear characteristics
the model uses (Eqs. 20–24) are

    F_passive(ε) = E_p·ε,          F_total(ε) = F_M0 + E_t·ε

with the slopes E_p, E_t in N per unit strain (the paper's N/(mm/mm)) and the blocked force
F_M0 (N); for a muscle of free length L0 (m) the stiffnesses are k_p = E_p/L0 and
k_t = E_t/L0 (N/m). From the fit this module derives

* the stresses of Eqs. B1–B3 for a force F on a coil of strand diameter d and mean coil
  diameter D = S·d;
* the active-to-passive force ratio (Fig. S1f);
* the equivalent helical-spring diameter of Eqs. B4–B5;
* the stroke of the antagonistic structure of Appendix D: two identical muscles in series
  between fixed ends, one heated; the idle one is stretched by as much as the heated one
  shortens, and they settle where the passive curve meets the flipped total curve.

Forces in N, lengths in m, stresses in Pa (units in every name). docs/design.md says what
is approximate and what the paper leaves out.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.optimize import brentq, curve_fit

from softventricle.models.datafiles import read_csv_table, write_csv_columns
from softventricle.models.physics.tcpa_types import TCPAType

ISOMETRIC_COLUMNS = ("strain", "passive_force", "total_force")
"""Required CSV columns: strain (1), passive and total force (N); optional ``temperature`` (°C)."""

NYLON_SHEAR_MODULUS_PA = 1.0e9
"""Illustrative shear modulus G of nylon 6,6 at room temperature (Pa) for Eq. B5; the paper
gives none (E ≈ 2.5–3 GPa and ν ≈ 0.4 give G ≈ 0.9–1.1 GPa)."""


@dataclass(frozen=True)
class IsometricData:
    """One isometric test: strains (1), passive and total forces (N), temperatures (°C) or None."""

    strain: np.ndarray
    passive_force: np.ndarray
    total_force: np.ndarray
    temperature: np.ndarray | None = None


def read_isometric_csv(path: str | Path) -> IsometricData:
    """Read ``strain,passive_force,total_force[,temperature]`` (1, N, N, °C).

    Raises:
        ValueError: one line naming the file, line and problem (see
            :func:`~softventricle.models.datafiles.read_csv_table`), or fewer than two
            distinct strains.
    """
    cols = read_csv_table(path, ISOMETRIC_COLUMNS, ("temperature",), min_rows=3)
    if np.unique(cols["strain"]).size < 2:
        raise ValueError(f"{path}: all rows have the same strain: need at least two strains to fit a slope")
    return IsometricData(cols["strain"], cols["passive_force"], cols["total_force"], cols.get("temperature"))


@dataclass(frozen=True)
class IsometricFit:
    """Linear characteristics of one muscle with their standard errors.

    Attributes:
        E_p, E_p_sd: passive slope and its standard error (N per unit strain).
        E_t, E_t_sd: total slope and its standard error (N per unit strain).
        F_M0, F_M0_sd: blocked force, the total force at zero strain, and its error (N).
        cov_total: covariance of (F_M0, E_t) from the total-force fit.
        passive_rms_N, total_rms_N: RMS residuals of the two fits (N).
        strain_max: largest strain tested (1).
        length_m: free length L0 (m) or None.
    """

    E_p: float
    E_p_sd: float
    E_t: float
    E_t_sd: float
    F_M0: float
    F_M0_sd: float
    cov_total: np.ndarray
    passive_rms_N: float
    total_rms_N: float
    strain_max: float
    length_m: float | None = None

    @property
    def k_p(self) -> float | None:
        """Passive stiffness E_p/L0 (N/m), None without a length."""
        return None if self.length_m is None else self.E_p / self.length_m

    @property
    def k_t(self) -> float | None:
        """Total stiffness E_t/L0 (N/m), None without a length."""
        return None if self.length_m is None else self.E_t / self.length_m

    def passive(self, strain):
        """Fitted passive force (N) at ``strain`` (1)."""
        return self.E_p * np.asarray(strain)

    def total(self, strain):
        """Fitted total force (N) at ``strain`` (1)."""
        return self.F_M0 + self.E_t * np.asarray(strain)


def fit_isometric(data: IsometricData, length_m: float | None = None) -> IsometricFit:
    """Least-squares lines through the passive (through the origin) and total forces.

    The passive line goes through the origin because the test defines zero strain where the
    passive force balances the muscle's weight (§2). Standard errors come from
    :func:`scipy.optimize.curve_fit` with the residual variance as the noise estimate.

    Raises:
        ValueError: for a non-positive ``length_m``.
    """
    if length_m is not None and not (math.isfinite(length_m) and length_m > 0):
        raise ValueError(f"length={length_m} is out of range: must be > 0 m")
    eps = np.asarray(data.strain, dtype=float)
    (E_p,), cov_p = curve_fit(lambda e, a: a * e, eps, data.passive_force, p0=[1.0])
    (F_M0, E_t), cov_t = curve_fit(lambda e, f0, a: f0 + a * e, eps, data.total_force, p0=[1.0, 1.0])
    rms = lambda r: float(np.sqrt(np.mean(np.square(r))))  # noqa: E731
    return IsometricFit(
        E_p=float(E_p),
        E_p_sd=float(np.sqrt(cov_p[0, 0])),
        E_t=float(E_t),
        E_t_sd=float(np.sqrt(cov_t[1, 1])),
        F_M0=float(F_M0),
        F_M0_sd=float(np.sqrt(cov_t[0, 0])),
        cov_total=np.asarray(cov_t),
        passive_rms_N=rms(data.passive_force - E_p * eps),
        total_rms_N=rms(data.total_force - (F_M0 + E_t * eps)),
        strain_max=float(eps.max()),
        length_m=length_m,
    )


def active_to_passive_ratio(fit: IsometricFit, strain: float | None = None) -> float:
    """(F_total − F_passive)/F_passive of the fitted lines at ``strain`` (default: the largest tested).

    The ratio of Fig. S1f: above 1 the active force of the muscle exceeds its own passive
    resistance at that strain. It diverges towards zero strain, so it is quoted at a strain.
    """
    eps = fit.strain_max if strain is None else strain
    passive = float(fit.passive(eps))
    return float((fit.total(eps) - passive) / passive)


# --------------------------------------------------------------------------- Appendix B


def coil_geometry_m(t: TCPAType) -> tuple[float, float]:
    """(d, D): diameter of the coiled strand and mean coil diameter (m) of a Table 1 type.

    Table 1's spring index is S = D/d with D = mandrel + d, so d = mandrel/(S − 1). For
    monocoils d is the fiber (M-1-0.75: 0.75/0.75 = 1.0 mm); for supercoils and the
    hypercoil it is the plied strand (S-0.47-0.75: 1.19 mm for three 0.47 mm fibers).

    Raises:
        ValueError: if the type has no geometry or S ≤ 1.
    """
    if t.mandrel_mm is None or t.spring_index is None or not t.spring_index > 1.0:
        raise ValueError(f"tcpa_type={t.name!r} has no usable coil geometry (spring index {t.spring_index}): "
                         "need S > 1")
    d = t.mandrel_mm * 1e-3 / (t.spring_index - 1.0)
    return d, t.spring_index * d


def wahl_factor(S: float) -> float:
    """Wahl correction (4S − 1)/(4S − 4) + 0.615/S of Eq. B3 (S > 1)."""
    if not S > 1.0:
        raise ValueError(f"spring index S={S} is out of range: the Wahl factor needs S > 1")
    return (4.0 * S - 1.0) / (4.0 * S - 4.0) + 0.615 / S


def stresses_pa(force_N: float, d_m: float, D_m: float) -> dict[str, float]:
    """The stress definitions of Eqs. B1–B3 for an axial force on a coil (Pa).

    ``sigma_a`` = 4F/(πd²) (fiber area, B1), ``sigma_b`` = 4F/(πD²) (coil area, B2),
    ``tau_c`` = 8FD/(πd³)·K_W, the maximum shear stress of a helical spring with the Wahl
    factor K_W — the textbook (Wahl) formula. The paper prints B3 with d and D exchanged,
    8Fd/(πD³)·K_W, which is S⁴ times smaller: for M-1-2.33 (S = 3.33) it falls even below
    B2, which the text calls the lower bound, while the classical form exceeds both normal
    stresses for every S > 1, as the upper bound the text describes must. Both are returned
    (``tau_c_as_printed``).
    """
    S = D_m / d_m
    K = wahl_factor(S)
    return {
        "sigma_a_Pa": 4.0 * force_N / (math.pi * d_m**2),
        "sigma_b_Pa": 4.0 * force_N / (math.pi * D_m**2),
        "tau_c_Pa": 8.0 * force_N * D_m / (math.pi * d_m**3) * K,
        "tau_c_as_printed_Pa": 8.0 * force_N * d_m / (math.pi * D_m**3) * K,
        "spring_index": S,
        "wahl_factor": K,
    }


def equivalent_fibre_diameter_m(k_exp: float, mandrel_m: float, coils: float,
                                shear_modulus_pa: float = NYLON_SHEAR_MODULUS_PA) -> float:
    """d_sim solving Eq. B5, k_exp = G·d⁴/(8N(d + m)³), for a helical spring on a mandrel m.

    ``k_exp`` is Eq. B4's E*/L (N/m), ``coils`` the number of coils N. The right-hand side
    grows monotonically with d, so the root is unique.

    Raises:
        ValueError: for non-positive inputs.
    """
    for name, v in (("k_exp", k_exp), ("mandrel", mandrel_m), ("coils", coils), ("shear_modulus", shear_modulus_pa)):
        if not (math.isfinite(v) and v > 0):
            raise ValueError(f"{name}={v} is out of range: must be > 0")

    def f(d: float) -> float:
        return shear_modulus_pa * d**4 / (8.0 * coils * (d + mandrel_m) ** 3) - k_exp

    hi = 1e-6
    while f(hi) < 0:
        hi *= 2.0
    return float(brentq(f, 0.0, hi, xtol=1e-15, rtol=1e-12))


# --------------------------------------------------------------------------- Appendix D


def antagonistic_stroke_closed_form_m(E_p: float, E_t: float, F_M0: float, length_m: float,
                                      prestrain: float = 0.0) -> float:
    """Stroke (m) of two identical linear muscles in series, one heated (Appendix D).

    Both start at strain ε0 (``prestrain``); heated, one shortens by s and the other is
    stretched by s. Balance E_p·(ε0 + s/L0) = F_M0 + E_t·(ε0 − s/L0) gives
    s = L0·(F_M0 + (E_t − E_p)·ε0)/(E_p + E_t), which is F_M0/(k_p + k_t) at ε0 = 0.
    """
    return length_m * (F_M0 + (E_t - E_p) * prestrain) / (E_p + E_t)


def check_options(length_m: float | None = None, coils: float | None = None,
                  shear_modulus: float | None = None, prestrain: float = 0.0) -> None:
    """Check the analysis options of an isometric test before anything is read or fitted.

    Raises:
        ValueError: naming the option: a length, coil count or shear modulus that is not a
            finite number > 0, or a prestrain outside [0, 1) (a strain, the fraction of the
            length both muscles are stretched by before heating).
    """
    for name, value, unit in (("length", length_m, "m"), ("coils", coils, ""), ("shear_modulus", shear_modulus, "Pa")):
        if value is not None and not (math.isfinite(value) and value > 0):
            raise ValueError(f"{name}={value} is out of range: must be a finite number > 0 {unit}".rstrip())
    if not (math.isfinite(prestrain) and 0.0 <= prestrain < 1.0):
        raise ValueError(f"prestrain={prestrain} is out of range: must be a strain in [0, 1)")


def antagonistic_stroke_m(fit: IsometricFit, length_m: float, prestrain: float = 0.0,
                          data: IsometricData | None = None) -> dict[str, float]:
    """Stroke (m) where the idle muscle's passive curve meets the heated one's flipped total curve.

    The curves are the measured ones, interpolated linearly where ``data`` covers the
    strain, and the fitted lines outside it (the heated muscle's strain ε0 − s falls below
    the tested range as soon as s > ε0·L0). The root is found with :func:`scipy.optimize.brentq`.
    Returns ``{"stroke_m", "strain", "force_N", "closed_form_m", "prestrain", "extrapolated"}``.

    Raises:
        ValueError: if the heated muscle cannot shorten against the idle one (F_M0 ≤ 0) or
            for a non-positive length.
    """
    check_options(length_m, prestrain=prestrain)

    def measured(column, line):
        """The measured curve where ``data`` covers the strain, the fitted line elsewhere."""
        if data is None:
            return line
        order = np.argsort(data.strain)
        eps_d, f_d = np.asarray(data.strain)[order], np.asarray(column)[order]

        def f(eps: float) -> float:
            return float(np.interp(eps, eps_d, f_d)) if eps_d[0] <= eps <= eps_d[-1] else float(line(eps))

        return f

    passive = measured(None if data is None else data.passive_force, fit.passive)
    total = measured(None if data is None else data.total_force, fit.total)

    def imbalance(s_strain: float) -> float:
        return float(total(prestrain - s_strain)) - float(passive(prestrain + s_strain))

    if not imbalance(0.0) > 0:
        raise ValueError(f"F_M0={fit.F_M0:.4g} N: the heated muscle's total force at the start does not exceed "
                         "the idle one's passive force, so the antagonistic pair does not move")
    hi = 1e-3
    while imbalance(hi) > 0:
        hi *= 2.0
        if hi > 1e3:
            raise ValueError("the passive curve never meets the flipped total curve")
    s = float(brentq(imbalance, 0.0, hi, xtol=1e-14, rtol=1e-12))
    covered = data is not None and min(data.strain) <= prestrain - s and prestrain + s <= max(data.strain)
    return {
        "stroke_m": s * length_m,
        "strain": s,
        "force_N": float(passive(prestrain + s)),
        "closed_form_m": antagonistic_stroke_closed_form_m(fit.E_p, fit.E_t, fit.F_M0, length_m, prestrain),
        "prestrain": prestrain,
        "extrapolated": not covered,
    }


def implied_blocked_force_times_length(stroke_m: float, E_p: float, E_t: float) -> float:
    """F_M0·L0 (N·m) that an Appendix D stroke implies for linear muscles at zero pre-strain.

    From s = L0·F_M0/(E_p + E_t): the paper's stroke fixes only this product, not F_M0 and
    L0 separately.
    """
    return stroke_m * (E_p + E_t)


def write_isometric_csv(path: str | Path, data: IsometricData) -> Path:
    """Write a test as ``strain,passive_force,total_force[,temperature]``."""
    cols = {"strain": data.strain, "passive_force": data.passive_force, "total_force": data.total_force}
    if data.temperature is not None:
        cols["temperature"] = data.temperature
    return write_csv_columns(path, cols)


def synthetic_isometric(E_p: float, E_t: float, F_M0: float, strains, noise_N: float = 0.0,
                        seed: int = 0) -> IsometricData:
    """Force–strain data of a linear muscle with seeded Gaussian force noise (N)."""
    rng = np.random.default_rng(seed)
    eps = np.asarray(strains, dtype=float)
    passive = E_p * eps + noise_N * rng.standard_normal(eps.shape)
    total = F_M0 + E_t * eps + noise_N * rng.standard_normal(eps.shape)
    return IsometricData(eps, passive, total)


def fitted_type(fit: IsometricFit, name: str, base: TCPAType | None = None, temperature_C: float | None = None
                ) -> TCPAType:
    """A :class:`TCPAType` with the fitted slopes, blocked force and length.

    Geometry and heating columns come from ``base`` (a Table 1 or saved type), else they are
    unknown (None). ``source`` is ``"isometric fit"``.

    Raises:
        ValueError: without a length.
    """
    if fit.length_m is None:
        raise ValueError("fit.length_m=None: a model type needs the muscle length L0 (m) for its stiffness in N/m")
    g = dict(fiber_mm=None, structure="unknown", mandrel_mm=None, spring_index=None, heating="unknown",
             wire_mm=None, T_act_C=temperature_C)
    if base is not None:
        g = dict(fiber_mm=base.fiber_mm, structure=base.structure, mandrel_mm=base.mandrel_mm,
                 spring_index=base.spring_index, heating=base.heating, wire_mm=base.wire_mm,
                 T_act_C=base.T_act_C if temperature_C is None else temperature_C)
    return TCPAType(name=name, k_p_per_strain_N=fit.E_p, k_t_per_strain_N=fit.E_t, F_M0_N=fit.F_M0,
                    length_m=fit.length_m, source="isometric fit", **g)
