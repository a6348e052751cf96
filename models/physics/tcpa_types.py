"""Table 1 of the paper (the ten TCPA types) with their isometric characteristics.

Geometry and heating columns are the paper's Table 1. The isometric characteristics
(passive slope, total slope, blocked force ``F_M0`` and muscle length) appear in the paper
only as curves (Fig. 5d–f), except the passive and total slopes of S-0.47-0.75
(Appendix C: 15.66 and 18.38 N per unit strain, at 80 °C). Every other isometric number here
is *illustrative*: chosen to follow the trends the paper states, with the reason recorded in
``ILLUSTRATIVE_NOTES`` and in ``docs/parameters.md``.

One rule makes every row. Each type's characteristics are set at App. C's test temperature,
80 °C, and carried to the type's Table 1 actuation temperature by App. F's rule for Eq. F9
(:func:`thermal_factor`): the blocked force and the total slope scale with the temperature
rise above ambient, the passive slope does not. Every muscle in the ventricle is
:data:`MUSCLE_LENGTH_M` long, and App. D's antagonistic strokes are those of test muscles
:data:`APPENDIX_D_LENGTH_M` long at 80 °C (:func:`appendix_d_stroke_m`), one rig for both
types it reports.

Slopes are given per unit strain (N, as the paper reports them: N/(mm/mm)); the
stiffness in N/m is the slope divided by the muscle length.
"""

from __future__ import annotations

import contextlib
import json
import os
from collections.abc import Iterator
from dataclasses import asdict, dataclass, fields
from pathlib import Path


@dataclass(frozen=True)
class TCPAType:
    """One row of Table 1 plus its isometric characteristics.

    Attributes:
        name: the paper's name, coil type–fiber diameter–mandrel diameter.
        fiber_mm: fiber diameter (mm).
        structure: Monocoil, Supercoil or Hypercoil.
        mandrel_mm: mandrel diameter (mm).
        spring_index: spring index S = D/d (dimensionless).
        heating: heating method.
        wire_mm: heating wire diameter (mm), ``None`` for heat-gun actuation.
        T_act_C: actuation temperature (°C).
        k_p_per_strain_N: passive force–strain slope (N per unit strain).
        k_t_per_strain_N: total (post-activation) force–strain slope (N per unit strain).
        F_M0_N: total force at zero strain when fully actuated, the blocked force (N).
        length_m: free length of one muscle (m).
        source: ``"paper"`` where the isometric slopes are the paper's numbers,
            ``"illustrative"`` otherwise (``F_M0_N`` and ``length_m`` are always
            illustrative).
    """

    name: str
    fiber_mm: float
    structure: str
    mandrel_mm: float
    spring_index: float
    heating: str
    wire_mm: float | None
    T_act_C: float
    k_p_per_strain_N: float
    k_t_per_strain_N: float
    F_M0_N: float
    length_m: float
    source: str

    @property
    def k_p(self) -> float:
        """Passive stiffness of one muscle (N/m)."""
        return self.k_p_per_strain_N / self.length_m

    @property
    def k_t(self) -> float:
        """Post-activation (total) stiffness of one muscle (N/m)."""
        return self.k_t_per_strain_N / self.length_m

    def antagonistic_stroke_m(self) -> float:
        """Stroke of two identical muscles in series, one actuated (Appendix D), in m.

        The actuated muscle's total curve F_M0 − k_t·d meets the idle muscle's passive
        curve k_p·d at d = F_M0 / (k_p + k_t).
        """
        return self.F_M0_N / (self.k_p + self.k_t)

    @property
    def free_contraction(self) -> float:
        """Unloaded contraction F_M0/k_t as a fraction of the muscle's length (1)."""
        return self.F_M0_N / self.k_t_per_strain_N

    def passive_force_N(self, strain: float) -> float:
        """Passive force of the isometric test at ``strain`` (N), at room temperature."""
        return self.k_p_per_strain_N * strain

    def total_force_N(self, strain: float) -> float:
        """Total force of the isometric test at ``strain`` (N), at the actuation temperature."""
        return self.F_M0_N + self.k_t_per_strain_N * strain

    def active_force_N(self, strain: float) -> float:
        """Active force, total less passive (N), at ``strain`` (Fig. 5e)."""
        return self.total_force_N(strain) - self.passive_force_N(strain)


MUSCLE_LENGTH_M = 0.15
"""Illustrative free length of every muscle in the ventricle (m): the paper gives none."""

AMBIENT_C = 25.0
"""Room temperature (°C), the 'RT' of Fig. 1 from which the TCPAs are heated."""

NYLON_MELT_C = 260.0
"""Melting point (°C) of the muscles' polymer, the limit of any heating; illustrative: the paper
says only "nylon" (fishing line); this is nylon 6,6's (nylon 6 melts at 220 °C)."""

APPENDIX_C = {"k_p_per_strain_N": 15.66, "k_t_per_strain_N": 18.38, "T_C": 80.0}
"""S-0.47-0.75 passive and total force–strain slopes of the isometric test at 80 °C (App. C)."""

APPENDIX_D_STROKE_M = {"M-1-1.15": 2.02e-3, "S-0.47-0.75": 5.64e-3}
"""Predicted strokes of the antagonistic structure (App. D), at the App. C temperature."""

APPENDIX_D_LENGTH_M = 0.0436
"""Length of App. D's test muscles (m), one rig for both types; illustrative: the paper gives
none. With S-0.47-0.75's App. C slopes and its 80 °C blocked force it gives App. D's 5.64 mm."""

FREE_CONTRACTION_MAX = 0.35
"""Largest unloaded contraction F_M0/k_t of any type, as a fraction of its length: coiled
nylon muscles contract freely by about a third (34 % tensile stroke, Haines et al., Science
2014); beyond it the linear isometric model of Eqs. 20–24 is outside what a muscle does."""


def thermal_factor(T_C: float, T_ref_C: float) -> float:
    """Ratio of the temperature rises above ambient, (T − RT)/(T_ref − RT) (dimensionless).

    Appendix F's argument for Eq. F9: the blocked force and the post-activation stiffness
    both scale with the fraction of polymer through the thermal transition, which grows
    with the temperature rise above ambient. The same factor carries an isometric
    characteristic from one actuation temperature to another.
    """
    return (T_C - AMBIENT_C) / (T_ref_C - AMBIENT_C)


def appendix_d_stroke_m(t: TCPAType, length_m: float = APPENDIX_D_LENGTH_M) -> float:
    """App. D's antagonistic stroke (m) of two muscles of type ``t``, ``length_m`` long, at 80 °C.

    The type's blocked force and total slope are carried back from its actuation temperature
    to App. C's 80 °C (:func:`thermal_factor`), and the actuated muscle's total curve meets the
    idle one's passive curve at F_M0·L/(k_p + k_t) (slopes per unit strain).
    """
    back = thermal_factor(APPENDIX_C["T_C"], t.T_act_C)
    return t.F_M0_N * back * length_m / (t.k_p_per_strain_N + t.k_t_per_strain_N * back)


def _monocoils() -> dict[str, tuple[float, float, float]]:
    """The six monocoils' 80 °C characteristics (see ``ILLUSTRATIVE_NOTES["monocoils"]``)."""
    # passive slopes as d/S³ (App. B: monocoil slopes go as the inverse cube of the spring index),
    # the total slope 1.1 × the passive (passive-dominated, Fig. S1g), the blocked force as the
    # fiber's torque over the coil radius, d²/S; M-1-1.15's numbers fix the scale
    passive, force = 20.0, 1.95  # M-1-1.15 at 80 °C: N per unit strain, N
    out = {}
    for name, d, index in (("M-1-0.75", 1.0, 1.75), ("M-1-1.15", 1.0, 2.15), ("M-1-2.33", 1.0, 3.33),
                           ("M-1.3-0.75", 1.3, 1.58), ("M-1.3-1.15", 1.3, 1.88), ("M-1.3-2.33", 1.3, 2.79)):
        k_p = passive * (d / index**3) * 2.15**3
        out[name] = (k_p, 1.1 * k_p, force * (d * d / index) * 2.15)
    return out


def _supercoils() -> dict[str, tuple[float, float, float]]:
    """The supercoils' and the hypercoil's 80 °C characteristics (``ILLUSTRATIVE_NOTES``)."""
    # S-0.47-0.75: App. C's slopes and a blocked force of 4.40 N (10 N at 150 °C). The others keep
    # App. C's total-to-passive ratio; S-0.47-1.5 and S-0.15-0.25 also S-0.47-0.75's free
    # contraction F_M0/k_t, S-0.47-1.5's passive slope as S³ from S-0.47-0.75's
    k_p0, k_t0, f_m0 = APPENDIX_C["k_p_per_strain_N"], APPENDIX_C["k_t_per_strain_N"], 4.40
    ratio, free = k_t0 / k_p0, f_m0 / k_t0
    out = {"S-0.47-0.75": (k_p0, k_t0, f_m0)}
    for name, k_p in (("S-0.47-1.5", k_p0 * (1.63 / 2.26) ** 3), ("S-0.15-0.25", 5.0)):
        out[name] = (k_p, ratio * k_p, free * ratio * k_p)
    out["H-0.47-0.32"] = (2.0, ratio * 2.0, 0.60)
    return out


ISOMETRIC_80C: dict[str, tuple[float, float, float]] = {**_monocoils(), **_supercoils()}
"""Each type's (passive slope, total slope, blocked force) at 80 °C (N per unit strain, N per unit
strain, N), from which its row of :data:`TCPA_TYPES` is made."""


def _row(name: str, fiber: float, structure: str, mandrel: float, index: float, heating: str, wire: float | None,
         temp: float) -> TCPAType:
    """Table 1's row ``name`` with its 80 °C characteristics carried to its actuation temperature."""
    k_p, k_t, f_m0 = ISOMETRIC_80C[name]
    up = thermal_factor(temp, APPENDIX_C["T_C"])
    return TCPAType(name, fiber, structure, mandrel, index, heating, wire, temp, k_p, k_t * up, f_m0 * up,
                    MUSCLE_LENGTH_M, "paper" if name == "S-0.47-0.75" else "illustrative")


TCPA_TYPES: dict[str, TCPAType] = {
    t.name: t
    for t in (
        _row("M-1-0.75", 1.0, "Monocoil", 0.75, 1.75, "Heat gun", None, 100),
        _row("M-1-1.15", 1.0, "Monocoil", 1.15, 2.15, "Heat gun", None, 100),
        _row("M-1-2.33", 1.0, "Monocoil", 2.33, 3.33, "Heat gun", None, 100),
        _row("M-1.3-0.75", 1.3, "Monocoil", 0.75, 1.58, "Heat gun", None, 100),
        _row("M-1.3-1.15", 1.3, "Monocoil", 1.15, 1.88, "Heat gun", None, 100),
        _row("M-1.3-2.33", 1.3, "Monocoil", 2.33, 2.79, "Heat gun", None, 100),
        _row("S-0.47-0.75", 0.47, "Supercoil", 0.75, 1.63, "Joule heating", 0.1, 150),
        _row("S-0.47-1.5", 0.47, "Supercoil", 1.50, 2.26, "Joule heating", 0.1, 150),
        _row("S-0.15-0.25", 0.15, "Supercoil", 0.25, 1.37, "Joule heating", 0.075, 100),
        _row("H-0.47-0.32", 0.47, "Hypercoil", 0.32, 1.16, "Joule heating", 0.1, 160),
    )
}

ILLUSTRATIVE_NOTES: dict[str, str] = {
    "rule": "every type's slopes and blocked force are set at App. C's 80 °C and carried to its Table 1 "
    "actuation temperature by App. F's rule (the blocked force and the total slope grow with the fraction of "
    "polymer through the thermal transition, ∝ the temperature rise above 25 °C: × 1.36 at 100 °C, 2.27 at "
    "150 °C, 2.45 at 160 °C); the passive slope is temperature-independent (App. F). All muscles in the "
    "ventricle are 0.15 m long; App. D's test muscles are 43.6 mm long, one rig for both of its types.",
    "length_m": "0.15 m for every type: the paper gives no muscle length. With it the App. C "
    "slopes of S-0.47-0.75 become k_p = 104.4 N/m and, at 150 °C, k_t = 278.5 N/m. A muscle as short as "
    "App. D's (43.6 mm) could not eject against Table 2's circuit within the free-contraction bound: its Eq. 23 "
    "stroke stays below 8 mm whatever F_M0.",
    "APPENDIX_D_LENGTH_M": "43.6 mm, so that S-0.47-0.75's 80 °C blocked force (4.40 N) gives App. D's 5.64 mm "
    "with the App. C slopes; the same rig gives M-1-1.15's 2.02 mm with its own numbers.",
    "F_M0_N (S-0.47-0.75)": "4.40 N at 80 °C, 10 N at 150 °C, the highest active force of all (Fig. 5e). With "
    "Table 2's R1·C1 = 12.1 s the systolic pressure reaches only about 40 % of P_act in a 9 s systole, so P_act "
    "must approach 80 mmHg to eject well against P_th = 30 mmHg: the preset's Eq. 23 stroke is 20 mm "
    "(P_act = 88 mmHg). Its free contraction is 24 % of the length, below the 35 % bound.",
    "monocoils": "passive slope ∝ d/S³ (App. B: the monocoil slopes go as the inverse cube of the spring index; "
    "passive force falls as the mandrel grows, Fig. 5d), 20 N per unit strain for M-1-1.15 — low enough that "
    "the stiffest, M-1.3-0.75, stays below S-0.47-0.75's active force (Fig. 5e); total slope 1.1 × passive, so "
    "that at 100 °C the active slope stays below the passive one (passive-dominated, Fig. S1g); blocked force "
    "∝ d²/S, the fiber's torque over the coil radius (active force falls as the mandrel grows, Fig. 5e), "
    "1.95 N at 80 °C for M-1-1.15, which gives App. D's 2.02 mm on App. D's rig.",
    "S-0.47-1.5": "passive slope S-0.47-0.75's × (1.63/2.26)³ (larger mandrel, lower passive force, Fig. 5d), "
    "App. C's total-to-passive ratio, S-0.47-0.75's free contraction: 1.65 N at 80 °C, 3.75 N at 150 °C.",
    "S-0.15-0.25": "passive slope 5 N per unit strain (the thinnest fiber), App. C's ratio and S-0.47-0.75's "
    "free contraction; at its 100 °C the active slope stays below the passive one (passive-dominated with the "
    "monocoils, Fig. S1g).",
    "H-0.47-0.32": "passive slope 2 N per unit strain, App. C's ratio, blocked force 0.60 N at 80 °C (1.47 N at "
    "160 °C): the lowest absolute force of all types with the highest active-to-passive ratio (Fig. S1f), and "
    "still above the 1.25 N per muscle that four muscles need to contract against the TCPA preset's 5 N.",
}
"""Why each illustrative isometric number is what it is (mirrored in docs/parameters.md)."""


def get_tcpa_type(name: str) -> TCPAType:
    """Look up a TCPA type by its Table 1 name, then among the saved types.

    Saved types are those written by ``ventricle isometric --write-type`` to
    :func:`user_types_path`.

    Raises:
        ValueError: for an unknown name, listing the valid ones.
    """
    try:
        return TCPA_TYPES[name]
    except KeyError:
        pass
    saved = load_user_types()
    if name in saved:
        return saved[name]
    extra = f"; saved types in {user_types_path()}: {', '.join(saved) or 'none'}"
    raise ValueError(f"tcpa_type={name!r} is not a Table 1 TCPA type; valid: {', '.join(TCPA_TYPES)}{extra}")


# --------------------------------------------------------------------------- saved types

USER_TYPES_ENV = "SOFTVENTRICLE_TCPA_TYPES"
"""Environment variable naming the JSON file of saved TCPA types."""


def user_types_path() -> Path:
    """The JSON file of saved TCPA types.

    ``$SOFTVENTRICLE_TCPA_TYPES`` if set, else ``$XDG_CONFIG_HOME/softventricle/tcpa_types.json``
    (``~/.config/softventricle/tcpa_types.json`` without XDG_CONFIG_HOME). Nothing is written
    there except by :func:`save_user_type`.
    """
    env = os.environ.get(USER_TYPES_ENV)
    if env:
        return Path(env).expanduser()
    base = os.environ.get("XDG_CONFIG_HOME") or Path.home() / ".config"
    return Path(base) / "softventricle" / "tcpa_types.json"


@contextlib.contextmanager
def types_file(path: str | Path | None) -> Iterator[None]:
    """Within the block, saved types are read from and written to ``path`` (None: unchanged)."""
    if path is None:
        yield
        return
    old = os.environ.get(USER_TYPES_ENV)
    os.environ[USER_TYPES_ENV] = str(path)
    try:
        yield
    finally:
        if old is None:
            os.environ.pop(USER_TYPES_ENV, None)
        else:
            os.environ[USER_TYPES_ENV] = old


_CACHE: dict[Path, tuple[float, dict[str, TCPAType], dict[str, dict]]] = {}
_FIELDS = [f.name for f in fields(TCPAType)]


def _read_user_file(path: Path) -> tuple[dict[str, TCPAType], dict[str, dict]]:
    try:
        mtime = path.stat().st_mtime
    except FileNotFoundError:
        return {}, {}
    hit = _CACHE.get(path)
    if hit is not None and hit[0] == mtime:
        return hit[1], hit[2]
    from softventricle.models.datafiles import read_json

    try:
        entries = read_json(path, "a saved TCPA types file", ("types",))["types"]
        types = {e["name"]: TCPAType(**{k: e[k] for k in _FIELDS}) for e in entries}
    except KeyError as exc:
        raise ValueError(f"{path}: not a saved TCPA types file: a type has no key {exc}; fix or remove it") from None
    except (ValueError, TypeError) as exc:
        raise ValueError(f"{exc}; fix or remove the saved TCPA types file" if str(exc).startswith(str(path))
                         else f"{path}: not a saved TCPA types file ({exc}); fix or remove it") from None
    extras = {e["name"]: {k: v for k, v in e.items() if k not in _FIELDS} for e in entries}
    _CACHE[path] = (mtime, types, extras)
    return types, extras


def load_user_types(path: str | Path | None = None) -> dict[str, TCPAType]:
    """The saved TCPA types (empty if the file does not exist).

    Raises:
        ValueError: if the file exists but is not a types file.
    """
    return dict(_read_user_file(Path(path) if path else user_types_path())[0])


def check_new_type_name(name: str, path: str | Path | None = None, replace: bool = False) -> Path:
    """The saved-types file that :func:`save_user_type` would write ``name`` to.

    Raises:
        ValueError: if ``name`` is empty, a Table 1 name, or already saved and ``replace`` is False.
    """
    path = Path(path) if path else user_types_path()
    if not name.strip():
        raise ValueError("type name is empty")
    if name in TCPA_TYPES:
        raise ValueError(f"type name {name!r} is a Table 1 type; choose another name")
    if name in _read_user_file(path)[0] and not replace:
        raise ValueError(f"type name {name!r} is already saved in {path}; choose another name or replace it")
    return path


def save_user_type(t: TCPAType, path: str | Path | None = None, replace: bool = False,
                   extras: dict | None = None) -> Path:
    """Add ``t`` to the saved-types file (created if needed), written atomically.

    Raises:
        ValueError: if ``t.name`` is a Table 1 name, or already saved and ``replace`` is False.
    """
    from softventricle.models.datafiles import write_text_atomic

    path = check_new_type_name(t.name, path, replace)
    types, old_extras = _read_user_file(path)
    entries = {n: {**asdict(v), **old_extras.get(n, {})} for n, v in types.items()}
    entries[t.name] = {**asdict(t), **(extras or {})}
    doc = {"format": "softventricle TCPA types, version 1", "types": list(entries.values())}
    write_text_atomic(path, json.dumps(doc, indent=1) + "\n", mkdir=True)
    return path

