"""Parameters of the soft robotic ventricle: one source of truth for the paper's tables.

Frozen dataclasses, one unit system each: hydraulics in mmHg, mL, s (as the paper);
mechanics in SI (N, m, N/m, m²). Derived quantities are properties. Presets ``sea`` and
``tcpa`` hold Table 2 of the paper and the protocol of §2 (30 s cycle, 30 % systole,
0.45 A); every number the paper does not give is in :data:`ILLUSTRATIVE` with its reason.

Parameters are addressed by flat names (``R2``, ``x_ED``, ``phi_M``, ...) through
:data:`PARAMETERS`; :func:`with_overrides` applies ``NAME=VALUE`` settings and
:meth:`VentricleParams.describe` lists every resolved value with its unit.
"""

from __future__ import annotations

import math
from dataclasses import MISSING, asdict, dataclass, field, fields, replace
from typing import Any, Literal

from softventricle.models.physics import units
from softventricle.models.physics.tcpa_types import AMBIENT_C, NYLON_MELT_C, TCPA_TYPES, get_tcpa_type

# --------------------------------------------------------------------------- groups


@dataclass(frozen=True)
class Hydraulics:
    """Lumped hydraulic elements of the AWK3 model (Table 2).

    Attributes:
        R1: systolic proximal resistance (mmHg·s/mL).
        R2: systolic distal resistance, the afterload (mmHg·s/mL).
        R3: diastolic refilling resistance (mmHg·s/mL).
        R4: diastolic viscous damping resistance of the inlet path (mmHg·s/mL).
        C1: systolic compliance (mL/mmHg).
        C2: diastolic compliance (mL/mmHg).
        P_th: outlet-valve threshold pressure (mmHg).
        P_ref: filling reference pressure of Eq. 12, tied to the reservoir head (mmHg);
            illustrative, see ``docs/model.md``.
    """

    R1: float
    R2: float
    R3: float
    R4: float
    C1: float
    C2: float
    P_th: float
    P_ref: float


@dataclass(frozen=True)
class Chamber:
    """The bellows chamber and its plate.

    Attributes:
        k_c: intrinsic chamber stiffness (N/m), Table 2.
        A_c: cross-sectional area of the chamber (m²), Table 2.
        V_free: chamber volume at the free length of the assembly (mL); illustrative.
    """

    k_c: float
    A_c: float
    V_free: float

    @property
    def elastance(self) -> float:
        """Wall elastance k_c/A_c² seen by the fluid (mmHg/mL)."""
        return units.elastance_mmhg_per_ml(self.k_c, self.A_c)

    @property
    def pressure_per_m(self) -> float:
        """Pressure per metre of wall compression, k_c/A_c (mmHg/m)."""
        return units.force_to_mmhg(self.k_c, self.A_c)


@dataclass(frozen=True)
class Protocol:
    """Cycle timing.

    Attributes:
        t_cycle: cycle period (s); the paper uses 30 s.
        systole_fraction: fraction of the cycle in systole (dimensionless, 0–1); 0.3.
    """

    t_cycle: float = 30.0
    systole_fraction: float = 0.3

    @property
    def t_sys(self) -> float:
        """Duration of systole (s)."""
        return self.t_cycle * self.systole_fraction

    @property
    def t_dia(self) -> float:
        """Duration of diastole (s)."""
        return self.t_cycle - self.t_sys


@dataclass(frozen=True)
class SEAActuator:
    """Series-elastic actuator: linear motor, series spring, parallel springs (§3.2, App. E).

    Attributes:
        k_s: series spring stiffness (N/m), Table 2.
        k_p: stiffness of one parallel spring (N/m), Table 2.
        phi_M: number of parallel springs (count).
        F_ext: external load opposing the advance (N).
        L_max: actuator travel (m); 30 mm.
        x_ED: end-diastolic pre-displacement (m); 15, 17.5 or 20 mm in Fig. 4b.
        duty: PWM duty cycle (0–1); PWM 255 = 1.0, PWM 232 = 0.91.
        stroke_free: zero-load advance at full duty in ``t_advance`` (m); 17.16 mm (App. E).
        t_advance: duration of the motor's advance (s); 1.5 s (App. E).
        F_stall: motor stall force at full duty (N); illustrative.
        S_release: diastolic release rate of the actuation pressure, Eq. E7 (mmHg/s);
            illustrative.
    """

    k_s: float = 2.5e3
    k_p: float = 1.4e2
    phi_M: int = 0
    F_ext: float = 0.0
    L_max: float = 30e-3
    x_ED: float = 15e-3
    duty: float = 1.0
    stroke_free: float = 17.16e-3
    t_advance: float = 1.5
    F_stall: float = 200.0
    S_release: float = 30.0

    kind: Literal["sea"] = field(default="sea", init=False, repr=False)

    @property
    def v_free(self) -> float:
        """Zero-load motor speed at full duty (m/s)."""
        return self.stroke_free / self.t_advance

    @property
    def x_stop(self) -> float:
        """Travel left before the end stop, L_max − x_ED (m) (Eq. 15)."""
        return self.L_max - self.x_ED


@dataclass(frozen=True)
class TCPAActuator:
    """Twisted-and-coiled polymer actuators in parallel with the chamber (§3.4, App. F).

    Attributes:
        tcpa_type: Table 1 name of the muscle.
        phi_M: number of muscles in parallel (count).
        F_ext: external diastolic load, a dead weight (N).
        I: Joule heating current during systole (A).
        I_ref: current at which the muscles were characterised (A); 0.45 A.
        tau_h: heating time constant (s); 5.19 s (App. F).
        tau_c: cooling time constant (s); 7.62 s (App. F).
        drive: ``"template"`` uses Eq. F8 and F9 as the paper does; ``"thermal"`` drives a
            first-order thermal state with the current (reproduces Eq. F8 at I_ref).
        R_heater: electrical resistance of one muscle's heating wire (Ω); illustrative. The
            Joule power of the φ_M muscles wired in series is I²·φ_M·R_heater.
    """

    tcpa_type: str = "S-0.47-0.75"
    phi_M: int = 4
    F_ext: float = 5.0
    I: float = 0.45
    I_ref: float = 0.45
    tau_h: float = 5.19
    tau_c: float = 7.62
    drive: Literal["template", "thermal"] = "template"
    R_heater: float = 20.0

    kind: Literal["tcpa"] = field(default="tcpa", init=False, repr=False)

    @property
    def muscle(self):  # -> TCPAType
        """The Table 1 row of this muscle."""
        return get_tcpa_type(self.tcpa_type)

    @property
    def gamma_I(self) -> float:
        """Current scaling γ_I = (I/I_ref)² of Eq. F9 (dimensionless)."""
        return (self.I / self.I_ref) ** 2


Actuator = SEAActuator | TCPAActuator


def parallel_stiffness(chamber: Chamber, actuator: Actuator) -> float:
    """k_par = k_c + φ_M·k_p (N/m): the chamber and the passive elements in parallel with it.

    The SEA's parallel springs or the TCPAs at their passive stiffness: what the actuator
    compresses (Eqs. 16–18) and what a load elongates at end-diastole (Eq. 20).
    """
    k_p = actuator.k_p if isinstance(actuator, SEAActuator) else actuator.muscle.k_p
    return chamber.k_c + actuator.phi_M * k_p


@dataclass(frozen=True)
class VentricleParams:
    """Everything one simulation needs.

    Attributes:
        preset: name of the preset the parameters started from.
        hydraulics: the AWK3 circuit.
        chamber: the bellows chamber.
        protocol: cycle timing.
        actuator: the SEA or the TCPA set-up.
    """

    preset: str
    hydraulics: Hydraulics
    chamber: Chamber
    protocol: Protocol
    actuator: Actuator

    def __post_init__(self) -> None:
        validate(self)

    @property
    def kind(self) -> str:
        """``"sea"`` or ``"tcpa"``."""
        return self.actuator.kind

    @property
    def k_par(self) -> float:
        """k_c + φ_M·k_p (N/m), see :func:`parallel_stiffness`."""
        return parallel_stiffness(self.chamber, self.actuator)

    def get(self, name: str) -> Any:
        """Value of a parameter by its flat name (see :data:`PARAMETERS`)."""
        spec = _spec(name, self.kind)
        if spec.group is None:
            return spec.getter(self)
        return getattr(getattr(self, spec.group), spec.attr)

    def describe(self) -> dict[str, dict[str, Any]]:
        """Every resolved parameter: ``{name: {"value", "unit", "description"}}``."""
        out: dict[str, dict[str, Any]] = {}
        for name, spec in PARAMETERS.items():
            if spec.kinds and self.kind not in spec.kinds:
                continue
            out[name] = {"value": self.get(name), "unit": spec.unit, "description": spec.doc}
        return out

    def to_dict(self) -> dict[str, Any]:
        """Nested plain-data form (for files and for rebuilding with :func:`from_dict`)."""
        d = asdict(self)
        d["actuator"].pop("kind", None)
        d["kind"] = self.kind
        return d


def from_dict(d: dict[str, Any]) -> VentricleParams:
    """Inverse of :meth:`VentricleParams.to_dict`.

    Raises:
        ValueError: naming the key, for a document that is not a ``to_dict`` form: a missing or
            unknown key, an unknown ``kind``, a value of the wrong type, or a value out of range.
    """
    if not isinstance(d, dict):
        raise ValueError(f"params={d!r} is not a dict (expected the form of VentricleParams.to_dict)")
    kinds = {"sea": SEAActuator, "tcpa": TCPAActuator}
    keys = ("kind", "preset", "hydraulics", "chamber", "protocol", "actuator")
    missing = [k for k in keys if k not in d]
    if missing or set(d) - set(keys):
        raise ValueError(f"params keys {sorted(d)} are not valid: expected exactly {', '.join(keys)}")
    if d["kind"] not in kinds:
        raise ValueError(f"kind={d['kind']!r} is not valid; valid: {', '.join(kinds)}")
    if not isinstance(d["preset"], str):
        raise ValueError(f"preset={d['preset']!r} is not a name")
    groups = {}
    for key, cls in (("hydraulics", Hydraulics), ("chamber", Chamber), ("protocol", Protocol),
                     ("actuator", kinds[d["kind"]])):
        given = d[key]
        names = [f.name for f in fields(cls) if f.init]
        required = [f.name for f in fields(cls) if f.init and f.default is MISSING]
        if not isinstance(given, dict) or set(given) - set(names) or set(required) - set(given):
            raise ValueError(f"{key}={given!r} is not valid: expected a dict with the keys {', '.join(names)}")
        groups[key] = cls(**given)
    return VentricleParams(preset=d["preset"], **groups)


# --------------------------------------------------------------------------- presets

TABLE2_SEA = Hydraulics(R1=11.0, R2=2.4, R3=6.0e1, R4=0.80, C1=0.25, C2=0.11, P_th=4.0e1, P_ref=5.0)
TABLE2_TCPA = Hydraulics(R1=22.0, R2=1.8, R3=1.8, R4=14.0, C1=0.55, C2=0.45, P_th=3.0e1, P_ref=5.0)
"""Table 2 hydraulics. ``P_ref`` is not in Table 2: illustrative (see ILLUSTRATIVE)."""

CHAMBER_SEA = Chamber(k_c=2.9e3, A_c=1.2e-3, V_free=60.0)
CHAMBER_TCPA = Chamber(k_c=7.1e2, A_c=1.2e-3, V_free=60.0)

SEA_PROTOCOL = Protocol(t_cycle=30.0, systole_fraction=0.1)
"""The SEA's 3 s systole: the 1.5 s motor advance of Appendix E plus an equal hold at the end
stop, in the 30 s cycle of §2.4. Illustrative: the only reading of the paper's timing under
which Table 2's values show every Fig. 4 trend (see ILLUSTRATIVE and docs/model.md, point 4)."""

PRESETS: dict[str, VentricleParams] = {}


def _register_presets() -> None:
    PRESETS["sea"] = VentricleParams("sea", TABLE2_SEA, CHAMBER_SEA, SEA_PROTOCOL, SEAActuator())
    PRESETS["tcpa"] = VentricleParams("tcpa", TABLE2_TCPA, CHAMBER_TCPA, Protocol(), TCPAActuator())


ILLUSTRATIVE: dict[str, tuple[str, str]] = {
    "P_ref": (
        "5 mmHg (both)",
        "reservoir head that sets the filling threshold of Eq. 12; the paper's "
        "P_ref = P_dia(t_cycle) iterated on its own decays to 0 mmHg (see docs/model.md).",
    ),
    "V_free": (
        "60 mL (both)",
        "chamber volume at the assembly's free length; a 12 cm² bellows about "
        "5 cm tall. It shifts EDV and ESV equally and changes only EF.",
    ),
    "F_stall": (
        "200 N",
        "SEA motor stall force at full duty. Appendix E says the 1.5 s advance is "
        "limited by time, not force: at 200 N the load of the spring chain (≤ 40 N) slows "
        "the motor by at most a few per cent and every Fig. 4b pre-displacement reaches "
        "the end stop, as the paper states.",
    ),
    "S_release": (
        "30 mmHg/s",
        "slope of Eq. E7: P_act falls from P_sys,ES at S and reaches zero after P_sys,ES/S, about "
        "1.5 s, a release that 'completes quickly' (App. E); the motor retracts at the speed that "
        "brings the drive to zero at S, at 30 mmHg/s at most 5.3 mm/s in every Fig. 4 setting, "
        "within its no-load 11.4 mm/s (17.16 mm per 1.5 s).",
    ),
    "systole_fraction (SEA)": (
        "0.1 (3 s of the 30 s cycle)",
        "the 1.5 s motor advance of Appendix E plus a 1.5 s hold at the end stop. A 9 s "
        "systole (30 % of §2.4's cycle) lets every ejection finish, so afterload cannot change "
        "SV (Fig. 4c); a 1.5 s systole ends before the motor has reached the end stop, so the "
        "preload loops cannot converge at end-systole (Fig. 4b). With Table 2's values every "
        "Fig. 4 trend holds for a systole of 2.5 to 3.5 s (docs/model.md, open point 4).",
    ),
    "phi_M (SEA)": ("0", "baseline without parallel springs; Fig. 4d adds them."),
    "F_ext": (
        "0 N SEA, 5 N TCPA",
        "no load on the SEA baseline; a 0.5 kg dead weight on the TCPA baseline so that δ_ED > 0 (Eq. 20).",
    ),
    "phi_M (TCPA)": ("4", "the four muscles wired in series in §2 (Methods)."),
    "R_heater": (
        "20 Ω per muscle",
        "heating-wire resistance, for the Joule energy per cycle: 0.1 mm wire (Table 1) twisted "
        "into a 0.15 m supercoil, about 0.3 m of wire at ~70 Ω/m. At 0.45 A one muscle "
        "dissipates 4 W. It sets only the energy read-outs, not the mechanics.",
    ),
    "I (TCPA), upper limit": (
        "I_ref·√((260 − 25)/(T_act − 25)): 0.62 A for S-0.47-0.75",
        "the largest heating current accepted: Joule heating raises the steady temperature above the 25 °C "
        "ambient ∝ I², each type reaches its Table 1 temperature at I_ref, and the limit is where that would "
        "reach 260 °C, the melting point of nylon 6,6 (the paper says only nylon; nylon 6 melts at 220 °C).",
    ),
    "TCPA isometric data": (
        "see models/physics/tcpa_types.py",
        "F_M0 and all slopes other than S-0.47-0.75's (Appendix C), set at 80 °C to meet the trends of Figs. 5, S1 "
        "and App. D's strokes, carried to each type's Table 1 temperature by one rule (App. F); the muscle lengths.",
    ),
}
"""Every value the paper does not give: (value, reason). Mirrored in docs/parameters.md."""


# --------------------------------------------------------------------------- flat names


@dataclass(frozen=True)
class ParamSpec:
    """How a flat parameter name maps onto the nested dataclasses."""

    group: str | None
    attr: str
    unit: str
    doc: str
    kinds: tuple[str, ...] = ()
    kind_of_value: type = float
    getter: Any = None


def _h(attr: str, unit: str, doc: str) -> ParamSpec:
    return ParamSpec("hydraulics", attr, unit, doc)


PARAMETERS: dict[str, ParamSpec] = {
    "R1": _h("R1", "mmHg·s/mL", "systolic proximal resistance"),
    "R2": _h("R2", "mmHg·s/mL", "systolic distal resistance (afterload)"),
    "R3": _h("R3", "mmHg·s/mL", "diastolic refilling resistance"),
    "R4": _h("R4", "mmHg·s/mL", "diastolic viscous damping resistance"),
    "C1": _h("C1", "mL/mmHg", "systolic compliance"),
    "C2": _h("C2", "mL/mmHg", "diastolic compliance"),
    "P_th": _h("P_th", "mmHg", "outlet valve threshold pressure"),
    "P_ref": _h("P_ref", "mmHg", "filling reference pressure (reservoir head)"),
    "k_c": ParamSpec("chamber", "k_c", "N/m", "intrinsic chamber stiffness"),
    "A_c": ParamSpec("chamber", "A_c", "m^2", "chamber cross-sectional area"),
    "V_free": ParamSpec("chamber", "V_free", "mL", "chamber volume at the free length"),
    "t_cycle": ParamSpec("protocol", "t_cycle", "s", "cycle period"),
    "systole_fraction": ParamSpec("protocol", "systole_fraction", "1", "fraction of the cycle in systole"),
    "k_s": ParamSpec("actuator", "k_s", "N/m", "series spring stiffness", ("sea",)),
    "k_p": ParamSpec("actuator", "k_p", "N/m", "unit parallel spring stiffness", ("sea",)),
    "phi_M": ParamSpec("actuator", "phi_M", "count", "number of parallel springs / muscles", kind_of_value=int),
    "F_ext": ParamSpec("actuator", "F_ext", "N", "external load"),
    "L_max": ParamSpec("actuator", "L_max", "m", "actuator travel", ("sea",)),
    "x_ED": ParamSpec("actuator", "x_ED", "m", "end-diastolic pre-displacement", ("sea",)),
    "duty": ParamSpec("actuator", "duty", "1", "PWM duty cycle (PWM/255)", ("sea",)),
    "stroke_free": ParamSpec("actuator", "stroke_free", "m", "zero-load advance at full duty", ("sea",)),
    "t_advance": ParamSpec("actuator", "t_advance", "s", "duration of the motor advance", ("sea",)),
    "F_stall": ParamSpec("actuator", "F_stall", "N", "motor stall force at full duty", ("sea",)),
    "S_release": ParamSpec("actuator", "S_release", "mmHg/s", "diastolic release rate (Eq. E7)", ("sea",)),
    "tcpa_type": ParamSpec("actuator", "tcpa_type", "", "Table 1 muscle type", ("tcpa",), str),
    "I": ParamSpec("actuator", "I", "A", "Joule heating current in systole", ("tcpa",)),
    "I_ref": ParamSpec("actuator", "I_ref", "A", "characterisation current", ("tcpa",)),
    "tau_h": ParamSpec("actuator", "tau_h", "s", "heating time constant", ("tcpa",)),
    "tau_c": ParamSpec("actuator", "tau_c", "s", "cooling time constant", ("tcpa",)),
    "drive": ParamSpec("actuator", "drive", "", "TCPA drive model: template or thermal", ("tcpa",), str),
    "R_heater": ParamSpec("actuator", "R_heater", "ohm", "heating-wire resistance of one muscle", ("tcpa",)),
}

ALIASES: dict[str, str] = {
    "R2_scale": "scale of R2 relative to the preset's Table 2 value (1)",
    "PWM": "PWM command 0–255 of the SEA motor (sets duty = PWM/255)",
    "EDV": "end-diastolic rest volume in mL, the preload (sets x_ED for the SEA, F_ext for TCPAs)",
}
"""Names accepted by :func:`with_overrides` that set another parameter (:func:`parameter_set_by`)."""


def _valid_names(kind: str) -> list[str]:
    return [n for n, s in PARAMETERS.items() if not s.kinds or kind in s.kinds] + [
        a for a in ALIASES if a != "PWM" or kind == "sea"]


def _spec(name: str, kind: str) -> ParamSpec:
    spec = PARAMETERS.get(name)
    if spec is None or (spec.kinds and kind not in spec.kinds):
        valid = ", ".join(_valid_names(kind))
        raise ValueError(f"unknown parameter {name!r} for a {kind.upper()} preset; valid: {valid}")
    return spec


def parameter_set_by(name: str, kind: str) -> str:
    """The parameter that the flat name ``name`` sets on a preset of ``kind``: itself, or an alias's target.

    ``R2_scale`` sets R2, ``PWM`` the SEA's duty, ``EDV`` the SEA's x_ED or the TCPAs' F_ext.

    Raises:
        ValueError: for a name that is neither a parameter of ``kind`` nor one of its aliases.
    """
    if name == "PWM" and kind != "sea":
        _spec(name, kind)  # the TCPAs have no motor: PWM is unknown there (and raises)
    target = {"R2_scale": "R2", "PWM": "duty", "EDV": "x_ED" if kind == "sea" else "F_ext"}.get(name, name)
    _spec(target, kind)
    return target


def check_each_set_once(settings: dict[str, Any], kind: str) -> dict[str, str]:
    """``{name: the parameter it sets}`` for every name of ``settings``, each parameter set once.

    Aliases resolve first, so ``R2_scale`` and ``R2`` (or ``PWM`` and ``duty``, ``EDV`` and
    the preload it sets) cannot both be given.

    Raises:
        ValueError: for an unknown name, or two names that set the same parameter.
    """
    seen: dict[str, str] = {}
    for name in settings:
        target = parameter_set_by(name, kind)
        if target in seen:
            other = seen[target]
            raise ValueError(f"{other}={settings[other]} and {name}={settings[name]} both set {target}: give one of "
                             "them")
        seen[target] = name
    return {name: target for target, name in seen.items()}


def get_preset(name: str) -> VentricleParams:
    """A preset by name (``sea`` or ``tcpa``).

    Raises:
        ValueError: for an unknown preset.
    """
    if not PRESETS:
        _register_presets()
    try:
        return PRESETS[name]
    except KeyError:
        raise ValueError(f"preset={name!r} is unknown; valid: {', '.join(PRESETS)}") from None


def _coerce(name: str, value: Any, target: type) -> Any:
    if target is str:
        return str(value)
    try:
        number = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name}={value!r} is not a number") from None
    if target is int:
        if not number.is_integer():
            raise ValueError(f"{name}={value!r} must be a whole number")
        return int(number)
    return number


def with_overrides(params: VentricleParams, overrides: dict[str, Any]) -> VentricleParams:
    """Apply flat ``{NAME: VALUE}`` settings; values may be strings (from the CLI).

    ``R2_scale`` multiplies the preset's Table 2 R2; ``PWM`` sets ``duty = PWM/255``; ``EDV``
    sets the preload that gives that rest volume, with every other setting applied first.
    Each parameter is set once: an alias and the parameter it sets cannot both be given.

    Raises:
        ValueError: naming the parameter for an unknown name, a parameter set twice, a
            malformed value or a value out of its valid range.
    """
    check_each_set_once(overrides, params.kind)
    groups: dict[str, dict[str, Any]] = {"hydraulics": {}, "chamber": {}, "protocol": {}, "actuator": {}}
    for name, raw in overrides.items():
        if name == "EDV":
            continue
        if name == "R2_scale":
            scale = _coerce(name, raw, float)
            if not (math.isfinite(scale) and scale > 0):
                raise ValueError(f"R2_scale={raw} is out of range: must be > 0")
            groups["hydraulics"]["R2"] = get_preset(params.preset).hydraulics.R2 * scale
            continue
        if name == "PWM":
            pwm = _coerce(name, raw, float)
            if not 0 <= pwm <= 255:
                raise ValueError(f"PWM={raw} is out of range: must be in [0, 255]")
            name, raw = "duty", pwm / 255.0
        spec = _spec(name, params.kind)
        groups[spec.group][spec.attr] = _coerce(name, raw, spec.kind_of_value)
    if "EDV" in overrides:
        edv = _coerce("EDV", overrides["EDV"], float)
        if not math.isfinite(edv):
            raise ValueError(f"EDV={overrides['EDV']} is out of range: must be a finite volume (mL)")
        name, value = _preload_setting(params, edv, groups)
        groups["actuator"][name] = value
    return VentricleParams(
        preset=params.preset,
        hydraulics=replace(params.hydraulics, **groups["hydraulics"]),
        chamber=replace(params.chamber, **groups["chamber"]),
        protocol=replace(params.protocol, **groups["protocol"]),
        actuator=replace(params.actuator, **groups["actuator"]),
    )


def _preload_setting(params: VentricleParams, edv_ml: float, groups: dict) -> tuple[str, float]:
    """The x_ED (SEA) or F_ext (TCPA) that puts the chamber's rest volume at ``edv_ml``.

    SEA: V_rest = V_free − A_c·k_s·x_ED/(k_s + k_c + φ_M·k_p) (the pre-displacement reaches the
    plate through the series spring); TCPA: V_rest = V_free + A_c·F_ext/(k_c + φ_M·k_p) (Eq. 20).
    """
    c = replace(params.chamber, **groups["chamber"])
    a = replace(params.actuator, **groups["actuator"])
    dx = units.ml_to_m3(edv_ml - c.V_free) / c.A_c
    if isinstance(a, SEAActuator):
        return "x_ED", -dx * (a.k_s + parallel_stiffness(c, a)) / a.k_s
    return "F_ext", dx * parallel_stiffness(c, a)


# --------------------------------------------------------------------------- validation


def _positive(name: str, value: float, unit: str) -> None:
    if not (math.isfinite(value) and value > 0):
        raise ValueError(f"{name}={value} is out of range: must be > 0 {unit}".rstrip())


def _within(
    name: str, value: float, lo: float, hi: float, unit: str = "", lo_open: bool = False, hi_open: bool = False
) -> None:
    ok = math.isfinite(value) and (value > lo if lo_open else value >= lo) and (value < hi if hi_open else value <= hi)
    if not ok:
        left, right = ("(" if lo_open else "["), (")" if hi_open else "]")
        raise ValueError(f"{name}={value} is out of range: must be in {left}{lo}, {hi}{right} {unit}".rstrip())


def _check_types(p: VentricleParams) -> None:
    """Every field holds a value of its declared kind (a number, a whole number, a name)."""
    if not isinstance(p.preset, str):
        raise ValueError(f"preset={p.preset!r} is not a name")
    for group in (p.hydraulics, p.chamber, p.protocol, p.actuator):
        if not isinstance(group, Hydraulics | Chamber | Protocol | SEAActuator | TCPAActuator):
            raise ValueError(f"{group!r} is not a parameter group")
        for f in fields(group):
            value = getattr(group, f.name)
            spec = PARAMETERS.get(f.name)
            target = spec.kind_of_value if spec is not None else (str if f.name == "kind" else float)
            if target is str:
                ok = isinstance(value, str)
            elif target is int:
                ok = isinstance(value, int) and not isinstance(value, bool)
            else:
                ok = isinstance(value, int | float) and not isinstance(value, bool)
            if not ok:
                what = {str: "a name", int: "a whole number"}.get(target, "a number")
                raise ValueError(f"{f.name}={value!r} is not {what}")


def max_current(a: TCPAActuator) -> float:
    """Largest heating current (A) the muscles of ``a`` survive.

    Joule heating raises the muscle's steady temperature above ambient in proportion to I²
    (the same scaling as γ_I, Eq. F9); the type reaches its actuation temperature T_act at
    I_ref. The current is capped where that temperature would reach nylon 6,6's melting point
    (:data:`~softventricle.models.physics.tcpa_types.NYLON_MELT_C`, illustrative):
    I_ref·√((T_melt − T_amb)/(T_act − T_amb)), 0.62 A for S-0.47-0.75 (150 °C at 0.45 A).
    """
    m = a.muscle
    return a.I_ref * math.sqrt((NYLON_MELT_C - AMBIENT_C) / (m.T_act_C - AMBIENT_C))


def validate(p: VentricleParams) -> None:
    """Check every parameter; raise ``ValueError`` naming the first bad one and its range."""
    _check_types(p)
    h, c, pr, a = p.hydraulics, p.chamber, p.protocol, p.actuator
    for f in fields(h):
        if f.name not in ("P_th", "P_ref"):
            _positive(f.name, getattr(h, f.name), PARAMETERS[f.name].unit)
    _positive("P_th", h.P_th, "mmHg")
    _within("P_ref", h.P_ref, 0.0, h.P_th, "mmHg (0 ≤ P_ref < P_th)", hi_open=True)
    _positive("k_c", c.k_c, "N/m")
    _positive("A_c", c.A_c, "m^2")
    _positive("V_free", c.V_free, "mL")
    _positive("t_cycle", pr.t_cycle, "s")
    _within("systole_fraction", pr.systole_fraction, 0.0, 1.0, "", lo_open=True, hi_open=True)
    if isinstance(a, SEAActuator):
        for name in ("k_s", "k_p", "L_max", "stroke_free", "t_advance", "F_stall", "S_release"):
            _positive(name, getattr(a, name), PARAMETERS[name].unit)
        _within("duty", a.duty, 0.0, 1.0)
        _within("x_ED", a.x_ED, 0.0, a.L_max, f"m (0 ≤ x_ED < L_max = {a.L_max})", hi_open=True)
        _within("phi_M", a.phi_M, 0, 1000, "springs")
        _within("F_ext", a.F_ext, 0.0, math.inf, "N", hi_open=True)
        if a.t_advance > pr.t_sys:
            raise ValueError(f"t_advance={a.t_advance} is out of range: must be ≤ t_sys = t_cycle·systole_fraction = "
                             f"{pr.t_sys:g} s (or lengthen t_cycle = {pr.t_cycle:g} s or systole_fraction)")
    elif isinstance(a, TCPAActuator):
        if a.tcpa_type not in TCPA_TYPES:
            get_tcpa_type(a.tcpa_type)
        _within("phi_M", a.phi_M, 1, 1000, "muscles")
        for name in ("I", "I_ref", "tau_h", "tau_c", "R_heater"):
            _positive(name, getattr(a, name), PARAMETERS[name].unit)
        i_max = max_current(a)
        if a.I > i_max:
            raise ValueError(f"I={a.I} A is out of range: must be in (0, {i_max:.3g}] A for {a.tcpa_type} (at "
                             f"{i_max:.3g} A its Joule heating, ∝ I², would reach nylon's melting point, "
                             f"{NYLON_MELT_C:g} °C; {a.muscle.T_act_C:g} °C at I_ref = {a.I_ref} A)")
        _within("F_ext", a.F_ext, 0.0, math.inf, "N", hi_open=True)
        if a.drive not in ("template", "thermal"):
            raise ValueError(f"drive={a.drive!r} is not valid; valid: template, thermal")
        limit = a.phi_M * a.gamma_I * a.muscle.F_M0_N
        if not a.F_ext < limit:
            raise ValueError(
                f"F_ext={a.F_ext} is out of range: the TCPAs contract only if F_ext < phi_M·γ_I·F_M0 "
                f"= {limit:.4g} N (Eq. 22)"
            )
    else:  # pragma: no cover - the type union is closed
        raise ValueError(f"actuator={a!r} is not an SEA or TCPA actuator")


_register_presets()
