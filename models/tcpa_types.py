"""Table 1 of the paper (the ten TCPA types) with their isometric characteristics.

Geometry and heating columns are the paper's Table 1. The isometric characteristics
(passive slope, total slope, blocked force ``F_M0`` and muscle length) appear in the paper
only as curves (Fig. 5d–f), except the passive and total slopes of S-0.47-0.75
(Appendix C: 15.66 and 18.38 N per unit strain). Every other isometric number here is
*illustrative*: chosen to follow the trends the paper states, with the reason recorded in
``ILLUSTRATIVE_NOTES`` and in ``docs/parameters.md``.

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


def thermal_factor(T_C: float, T_ref_C: float) -> float:
    """Ratio of the temperature rises above ambient, (T − RT)/(T_ref − RT) (dimensionless).

    Appendix F's argument for Eq. F9: the blocked force and the post-activation stiffness
    both scale with the fraction of polymer through the thermal transition, which grows
    with the temperature rise above ambient. The same factor carries an isometric
    characteristic from one actuation temperature to another.
    """
    return (T_C - AMBIENT_C) / (T_ref_C - AMBIENT_C)


S047_F_M0_N = 10.0
"""Blocked force of S-0.47-0.75 at its 150 °C actuation temperature (N); illustrative.

Scaled back to 80 °C by :func:`thermal_factor` (÷ 2.27) it is 4.40 N, for which Appendix D's
antagonistic stroke, F_M0·L/(k_p + k_t) with the App. C slopes, is the paper's 5.64 mm for a
test muscle 43.6 mm long (the paper does not give that length). It is the smallest round
value with which the TCPA preset still ejects well against Table 2's circuit; its free
contraction F_M0/k_t is 24 % of the muscle length (see ILLUSTRATIVE_NOTES)."""


def _row(
    name: str,
    fiber: float,
    structure: str,
    mandrel: float,
    index: float,
    heating: str,
    wire: float | None,
    temp: float,
    kp: float,
    kt: float,
    fm0: float,
    source: str,
) -> TCPAType:
    return TCPAType(name, fiber, structure, mandrel, index, heating, wire, temp, kp, kt, fm0, MUSCLE_LENGTH_M, source)


TCPA_TYPES: dict[str, TCPAType] = {
    t.name: t
    for t in (
        _row("M-1-0.75", 1.0, "Monocoil", 0.75, 1.75, "Heat gun", None, 100, 74.6, 82.1, 4.0, "illustrative"),
        _row("M-1-1.15", 1.0, "Monocoil", 1.15, 2.15, "Heat gun", None, 100, 40.0, 44.0, 2.5, "illustrative"),
        _row("M-1-2.33", 1.0, "Monocoil", 2.33, 3.33, "Heat gun", None, 100, 10.8, 11.9, 0.8, "illustrative"),
        _row("M-1.3-0.75", 1.3, "Monocoil", 0.75, 1.58, "Heat gun", None, 100, 131.0, 144.1, 6.0, "illustrative"),
        _row("M-1.3-1.15", 1.3, "Monocoil", 1.15, 1.88, "Heat gun", None, 100, 77.8, 85.6, 4.0, "illustrative"),
        _row("M-1.3-2.33", 1.3, "Monocoil", 2.33, 2.79, "Heat gun", None, 100, 23.8, 26.2, 1.5, "illustrative"),
        _row("S-0.47-0.75", 0.47, "Supercoil", 0.75, 1.63, "Joule heating", 0.1, 150, APPENDIX_C["k_p_per_strain_N"],
             APPENDIX_C["k_t_per_strain_N"] * thermal_factor(150.0, APPENDIX_C["T_C"]), S047_F_M0_N, "paper"),
        _row("S-0.47-1.5", 0.47, "Supercoil", 1.50, 2.26, "Joule heating", 0.1, 150, 5.9, 6.9, 8.0, "illustrative"),
        _row("S-0.15-0.25", 0.15, "Supercoil", 0.25, 1.37, "Joule heating", 0.075, 100, 4.0, 4.3, 1.0, "illustrative"),
        _row("H-0.47-0.32", 0.47, "Hypercoil", 0.32, 1.16, "Joule heating", 0.1, 160, 3.0, 3.6, 5.0, "illustrative"),
    )
}

ILLUSTRATIVE_NOTES: dict[str, str] = {
    "length_m": "0.15 m for every type: the paper gives no muscle length. With it the App. C "
    "slopes of S-0.47-0.75 become k_p = 104.4 N/m and, at 150 °C, k_t = 278.5 N/m.",
    "k_t_per_strain_N (S-0.47-0.75)": "App. C's 18.38 N per unit strain was measured at 80 °C; at "
    "the 150 °C operating temperature it is scaled by App. F's rule (the post-activation "
    "stiffness grows with the fraction of polymer through the transition, ∝ the temperature "
    "rise above 25 °C): × 125/55 = 2.27, 41.77 N per unit strain. The passive slope 15.66 is "
    "temperature-independent (App. F).",
    "k_p_per_strain_N (monocoils)": "scaled as d/S³ from M-1-1.15 = 40 N: Appendix B states the "
    "monocoil slopes go as the inverse cube of the spring index, and stiffness grows with fiber "
    "diameter; passive force falls as the mandrel grows (Fig. 5d).",
    "k_p_per_strain_N (S-0.47-1.5)": "S-0.47-0.75 scaled by (1.63/2.26)³: larger mandrel, lower "
    "passive force (Fig. 5d).",
    "k_p_per_strain_N (S-0.15-0.25, H-0.47-0.32)": "low, so that their active-to-passive ratio "
    "orders as the paper says: S-0.15-0.25 passive-dominated, H-0.47-0.32 the highest ratio "
    "(Fig. S1f).",
    "k_t_per_strain_N": "1.1 × k_p for monocoils (passive-dominated, Appendix B); the supercoil and "
    "hypercoil ratios follow S-0.47-0.75's 18.38/15.66 = 1.17.",
    "F_M0_N": "S-0.47-0.75 = 10 N at 150 °C, the highest of all (Fig. 5e). With Table 2's "
    "R1·C1 = 12.1 s the systolic pressure reaches only about 40 % of P_act in a 9 s systole, so "
    "P_act must approach 80 mmHg to eject well against P_th = 30 mmHg: the preset's Eq. 23 stroke "
    "is 20 mm (P_act = 88 mmHg). Bounds it respects: scaled to 80 °C by App. F's rule it gives "
    "App. D's 5.64 mm antagonistic stroke for a 43.6 mm test muscle; its free contraction at "
    "150 °C, F_M0/k_t, is 24 % of the muscle length, below the 34 % tensile stroke reported for "
    "coiled nylon muscles (Haines et al., Science 2014). App. D's value taken at 80 °C for a "
    "0.15 m muscle (1.3 N) would give a 7 mm stroke and no ejection at all. Other types scale "
    "down with mandrel size and are below their passive force at 10 % strain for monocoils and "
    "S-0.15-0.25 (Appendix B).",
}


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


def user_type_extras(name: str, path: str | Path | None = None) -> dict:
    """What was saved with a type besides its fields (fit uncertainties, source file)."""
    return dict(_read_user_file(Path(path) if path else user_types_path())[1].get(name, {}))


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


def available_tcpa_types() -> dict[str, TCPAType]:
    """Table 1 and the saved types together (Table 1 first)."""
    return {**TCPA_TYPES, **load_user_types()}
