"""MJCF models of the SEA and TCPA set-ups, built with ``mujoco.MjSpec`` from the presets.

One source of truth: every stiffness, load, travel and area comes from a
:class:`~softventricle.models.physics.parameters.VentricleParams`; only the few numbers the paper does not give
for a rigid-body model (masses, damping, contact softness) live in :class:`RigidConfig`,
all marked illustrative in ``docs/rigid.md``.

Geometry (SI, z up; compression of the chamber moves the plate *up*)::

            ================  frame (world-fixed; the chamber hangs from it)
             |  chamber  |  ||   <- phi_M parallel springs (SEA) or TCPAs (spatial tendons)
            -+-----------+--++   plate: slide joint "plate", qpos = compression from ED rest
                   |              dead weight: F_ext/g hanging on the plate (gravity -z)
                  [s]  series spring k_s: fixed tendon q_motor - q_plate   (SEA)
                  [M]  motor carriage: slide joint "motor", range [0, L_max - x_ED]

* the plate's slide joint carries the chamber stiffness k_c (``stiffness``, ``springref``),
  light damping and the plate's mass; its coordinate is the compression x_drive of the
  reduced-order model (0 at the end-diastolic rest);
* F_ext is a dead weight of mass F_ext/g on a welded child body under gravity; the plate
  and the motor carriage have ``gravcomp=1`` so that only the dead weight feels gravity;
* SEA: a velocity servo on the motor joint with ``kv = F_stall/v_free`` reproduces the
  linear force-velocity law of Appendix E; the end stop of Eq. 15 is the motor joint's
  range; a joint equality ``motor_brake`` (inactive by default) is the self-locking
  lead screw that holds the motor between the end of its advance and the end of systole;
* TCPA: phi_M spatial tendons from the frame to the plate with stiffness k_p and spring
  length equal to the muscle's free length (two-sided, as Eqs. 20-22 assume), each with a
  ``general`` actuator whose force is ``ctrl * (F_M0 - k_t * shortening)`` (affine in the
  tendon length): the muscle's total isometric curve scaled by the activation ``ctrl``.

The physics never depends on rendering; the few ``visual`` settings (offscreen buffer,
no shadows) only matter to :mod:`softventricle.envs.view`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields, replace

import mujoco

from softventricle.models.physics import actuation, awk3
from softventricle.models.physics.parameters import SEAActuator, TCPAActuator, VentricleParams, validate, with_overrides
from softventricle.models.physics.solvers import fastest_rate

GRAVITY = 9.81
"""Gravitational acceleration of the model (m/s²); the dead weight's mass is F_ext/GRAVITY."""

# element names (code reads parts by these names, never by index)
PLATE_BODY = "plate"
PLATE_JOINT = "plate"
DEAD_WEIGHT = "dead_weight"
FRAME = "frame"
MOTOR_BODY = "motor_carriage"
MOTOR_JOINT = "motor"
MOTOR_ACTUATOR = "motor"
SERIES_SPRING = "series_spring"
BRAKE = "motor_brake"
END_STOP = "end_stop"
PARALLEL_SPRING = "parallel_spring_{}"
TCPA_TENDON = "tcpa_{}"
TCPA_ACTUATOR = "tcpa_{}_active"
ANCHOR_SITE = "anchor_{}"
PLATE_SITE = "plate_site_{}"
CAMERA = "side"


@dataclass(frozen=True)
class RigidConfig:
    """Rigid-body numbers the paper does not give (all illustrative; see docs/rigid.md).

    Attributes:
        plate_mass: mass of the chamber plate and the moving half of the bellows (kg).
        motor_mass: mass of the SEA motor carriage plus the rotor inertia reflected through
            the lead screw, J·(2π/lead)² (kg); it also keeps MuJoCo's constraint solver (which
            ignores the implicit servo damping) consistent with the integrator.
        damping_ratio: damping of the plate's slide joint as a fraction of critical for its
            end-diastolic stiffness and mass (1).
        stop_timeconst_steps: time constant of the SEA end stop and brake, in physics steps
            (MuJoCo's solref; ≥ 2 for stability) (1).
        plate_stop_timeconst_steps: time constant of the plate's limits (its end-diastolic
            rest, on which F_ext and the reservoir head press it, and the collapse), in
            physics steps (1). Two steps let the heavily damped plate chatter on its rest
            against the explicit fluid load, which feeds the energy books; five do not.
        collapse_fraction: compression at which the bellows is fully collapsed, as a
            fraction of its rest height V_rest/A_c (1); the upper limit of the plate joint.
        spring_length: free length of the SEA parallel springs, only geometry (m).
    """

    plate_mass: float = 0.05
    motor_mass: float = 20.0
    damping_ratio: float = 0.2
    stop_timeconst_steps: float = 2.0
    plate_stop_timeconst_steps: float = 5.0
    collapse_fraction: float = 0.8
    spring_length: float = 0.06

    def validate(self) -> None:
        """Raise ``ValueError`` naming the first bad field and its range."""
        for name in ("plate_mass", "motor_mass", "spring_length"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"{name}={value} is out of range: must be > 0")
        if not (math.isfinite(self.damping_ratio) and self.damping_ratio >= 0):
            raise ValueError(f"damping_ratio={self.damping_ratio} is out of range: must be ≥ 0")
        for name in ("stop_timeconst_steps", "plate_stop_timeconst_steps"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 2):
                raise ValueError(f"{name}={value} is out of range: must be ≥ 2")
        if not (0 < self.collapse_fraction <= 1):
            raise ValueError(f"collapse_fraction={self.collapse_fraction} is out of range: must be in (0, 1]")


def config_with_overrides(config: RigidConfig, overrides: dict[str, float]) -> RigidConfig:
    """``config`` with some fields replaced by numbers (e.g. ``{"plate_mass": 0.5}``), validated.

    Raises:
        ValueError: naming an unknown field (with the valid ones), a value that is not a
            finite number, or a value out of the field's range (:meth:`RigidConfig.validate`).
    """
    valid = [f.name for f in fields(RigidConfig)]
    values = {}
    for name, value in overrides.items():
        if name not in valid:
            raise ValueError(f"{name!r} is not a rigid-body setting; valid: {', '.join(valid)}")
        try:
            x = float(value)
        except (TypeError, ValueError):
            raise ValueError(f"{name}={value!r} is not a number") from None
        if not math.isfinite(x):
            raise ValueError(f"{name}={x} is out of range: must be finite")
        values[name] = x
    out = replace(config, **values)
    out.validate()
    return out


_SITE_GAP = 0.005  # anchor sites sit 3 mm below the frame, plate sites 2 mm above the plate (m)

MAX_PHYSICS_DT = 5e-3
"""Largest physics step accepted (s): the plate's fastest modes (~50 Hz) need ≲ 1/60 period."""


def check_physics_dt(physics_dt: float) -> None:
    """Raise ``ValueError`` unless 0 < physics_dt ≤ MAX_PHYSICS_DT (s)."""
    if not (isinstance(physics_dt, int | float) and math.isfinite(physics_dt) and 0 < physics_dt <= MAX_PHYSICS_DT):
        raise ValueError(f"physics_dt={physics_dt} is out of range: must be in (0, {MAX_PHYSICS_DT}] s")


def chamber_radius(params: VentricleParams) -> float:
    """Radius of the circular plate with the chamber's area A_c (m)."""
    return math.sqrt(params.chamber.A_c / math.pi)


def tcpa_delta_ED(params: VentricleParams) -> float:
    """Elongation of the TCPA assembly at end-diastole, Eq. 20 (m)."""
    a, c = params.actuator, params.chamber
    return float(actuation.tcpa_delta_ED(a.F_ext, c.k_c, a.phi_M, a.muscle.k_p))


def _slide(body, name: str, **kw):
    j = body.add_joint(name=name, type=mujoco.mjtJoint.mjJNT_SLIDE, axis=[0, 0, 1])
    for key, value in kw.items():
        if key in ("stiffness", "damping"):
            arr = getattr(j, key)
            arr[0] = value
            setattr(j, key, arr)
        else:
            setattr(j, key, value)
    return j


def _geom(body, name: str, gtype, size, pos=(0, 0, 0), rgba=(0.7, 0.7, 0.7, 1), mass: float = 0.0, **kw):
    return body.add_geom(
        name=name,
        type=gtype,
        size=list(size) + [0.0] * (3 - len(size)),
        pos=list(pos),
        rgba=list(rgba),
        mass=mass,
        contype=0,
        conaffinity=0,
        **kw,
    )


def plate_damping(params: VentricleParams, config: RigidConfig, mass_scale: float = 1.0) -> float:
    """Structural damping of the plate's slide joint (N·s/m).

    ``damping_ratio`` of critical for the plate's end-diastolic stiffness and mass (plate and
    dead weight, times ``mass_scale``). The plate carries no hydraulic dashpot: R1 is in the
    circuit (Eq. 7), which the plate drives.
    """
    a = params.actuator
    stiff_ed = params.k_par
    if isinstance(a, SEAActuator):
        stiff_ed += a.k_s  # the motor is near-rigid (servo or brake) behind the series spring
    mass = (config.plate_mass + a.F_ext / GRAVITY) * mass_scale
    return 2.0 * config.damping_ratio * math.sqrt(stiff_ed * mass)


def plate_stiffnesses(params: VentricleParams) -> dict[str, float]:
    """The mechanical stiffnesses (N/m) acting on the plate at most, by name.

    The chamber k_c; the SEA's parallel springs and its series spring (the motor behind it
    near-rigid, servo or brake); the TCPAs' passive and active stiffness at the largest of
    γ_I and 1 (the paper's current or more).
    """
    a, c = params.actuator, params.chamber
    parts = {"k_c": c.k_c}
    if isinstance(a, SEAActuator):
        parts.update({"k_s": a.k_s, "phi_M·k_p": a.phi_M * a.k_p})
    else:
        m = a.muscle
        parts["phi_M·(k_p + k_t)"] = a.phi_M * (m.k_p + max(1.0, a.gamma_I) * m.k_t)
    return parts


def _fastest_mode(params: VentricleParams, config: RigidConfig, physics_dt: float,
                  mass_scale: float = 1.0) -> tuple[float, dict[str, float]]:
    """The plate's (or SEA carriage's) fastest mass–spring angular frequency (rad/s) and the plate's stiffnesses."""
    a = params.actuator
    parts = plate_stiffnesses(params)
    # the implicit dashpot's share of the effective mass
    mass = (config.plate_mass + a.F_ext / GRAVITY) * mass_scale
    m_eff = mass + plate_damping(params, config, mass_scale) * physics_dt
    omega = math.sqrt(sum(parts.values()) / m_eff)
    if isinstance(a, SEAActuator):
        omega = max(omega, math.sqrt(a.k_s / (config.motor_mass * mass_scale)))
    return omega, parts


STABLE_OMEGA_DT = 0.5
"""Largest ω·dt of the stiffest mass–spring mode the explicit coupling accepts (1)."""


def _bisect_log(passes, value: float) -> float | None:
    """The boundary nearest ``value`` (which fails) of the values that pass, by bisection in log space.

    The largest passing x below ``value`` if small values pass, else the smallest above it; None
    if nothing within 60 e-folds either side passes.
    """
    for far in (math.log(value) - 60.0, math.log(value) + 60.0):
        if passes(math.exp(far)):
            good, bad = far, math.log(value)
            for _ in range(60):
                mid = 0.5 * (good + bad)
                good, bad = (mid, bad) if passes(math.exp(mid)) else (good, mid)
            return math.exp(good)
    return None


def check_stability(params: VentricleParams, config: RigidConfig, physics_dt: float, mass_scale: float = 1.0) -> None:
    """Refuse a step that cannot resolve the stiffest mass–spring mode (ω·dt ≤ 0.5).

    The plate carries k_c, the parallel springs or muscles (active stiffness included) and
    the series spring; the SEA carriage carries k_s. MuJoCo integrates the joint's damping
    implicitly, so the plate's effective mass for an explicit spring is m + c·dt. The message
    names what to change: the plate's mass when the configured plate is lighter than the
    default one and the default would pass (a plate so light that the explicit coupling is
    unstable), else the largest stiffness, with the value that passes (bisection).

    Raises:
        ValueError: naming the mass or stiffness, its value and the range that passes.
    """
    def ok(p: VentricleParams, cfg: RigidConfig) -> bool:
        return _fastest_mode(p, cfg, physics_dt, mass_scale)[0] * physics_dt <= STABLE_OMEGA_DT

    if ok(params, config):
        return
    omega, parts = _fastest_mode(params, config, physics_dt, mass_scale)
    default = RigidConfig()
    for name in ("plate_mass", "motor_mass"):
        value = getattr(config, name)
        if value < getattr(default, name) and ok(params, replace(config, **{name: getattr(default, name)})):
            least = _bisect_log(lambda x, name=name: ok(params, replace(config, **{name: x})), value)
            raise ValueError(f"{name}={value:.4g} kg is out of range for physics_dt={physics_dt} s: the explicit "
                             f"coupling is unstable (fastest mode ω = {omega:.4g} rad/s needs ω·dt ≤ "
                             f"{STABLE_OMEGA_DT}); valid: {name} ≥ {least:.4g} kg with the rest as it is "
                             "(or a smaller physics_dt)")
    name, value = max(parts.items(), key=lambda kv: kv[1])
    valid = f"no value of {name} alone"
    if name in ("k_c", "k_s"):
        largest = _bisect_log(lambda k: ok(with_overrides(params, {name: k}), config), value)
        if largest is not None:
            valid = f"{name} ≤ {largest:.4g} N/m with the rest as it is"
    raise ValueError(f"{name}={value:.4g} N/m is out of range for physics_dt={physics_dt} s: the plate's "
                     f"fastest mode ω = {omega:.4g} rad/s needs ω·dt ≤ {STABLE_OMEGA_DT}; valid: {valid} "
                     "(or a smaller physics_dt)")


def check_circuit_step(c: awk3.Coefficients, physics_dt: float) -> None:
    """Refuse a physics step the explicit (Euler) update of the AWK3 circuit cannot resolve.

    The circuit advances by dt times its rates every physics step; that is stable for
    rate·dt < 2 and accurate to the circuit's own timescale for rate·dt ≤ 1, with the rate
    bound of :func:`~softventricle.models.physics.solvers.set_rates`.

    Raises:
        ValueError: naming physics_dt and the largest step that passes.
    """
    rate = fastest_rate(c)
    if rate * physics_dt > 1.0:
        raise ValueError(f"physics_dt={physics_dt:g} s is out of range for the circuit of these parameters (fastest "
                         f"rate {rate:.4g} 1/s, from the valves R2, R4, the wall k_c/A_c² and C1, C2): valid: "
                         f"physics_dt ≤ {1.0 / rate:.3g} s with the rest as it is")


def plate_range(params: VentricleParams, config: RigidConfig) -> tuple[float, float]:
    """The plate joint's limits (m of compression from the ED rest).

    SEA: from 0 (the plate rests where x_c = 0 of Eq. 18, F_ext pressing it down) to the
    bellows' collapse; TCPA: from the bellows fully stretched (−V_rest/A_c, never reached) to
    the collapse, ``collapse_fraction`` of the rest height V_rest/A_c.
    """
    c = awk3.coefficients(params)
    rest_height = float(c.V_rest / c.ml_per_m)
    lo = 0.0 if isinstance(params.actuator, SEAActuator) else -rest_height
    return lo, config.collapse_fraction * rest_height


def check_rigid(params: VentricleParams, config: RigidConfig | None = None, physics_dt: float = 1e-3,
                mass_scale: float = 1.0) -> RigidConfig:
    """Every check :func:`build_spec` makes before it builds anything; returns the configuration used.

    The parameters (``validate``), the configuration, the physics step, the mechanical
    stability (:func:`check_stability`) and the circuit's explicit step (:func:`check_circuit_step`).
    Cheap: callers run it for every scenario before they simulate any.

    Raises:
        ValueError: naming the parameter, setting or step, with its valid range.
    """
    if not isinstance(params, VentricleParams):
        raise ValueError(f"params={params!r} is not a VentricleParams")
    validate(params)
    config = config or RigidConfig()
    config.validate()
    check_physics_dt(physics_dt)
    if not (math.isfinite(mass_scale) and 0 < mass_scale <= 1):
        raise ValueError(f"mass_scale={mass_scale} is out of range: must be in (0, 1]")
    check_stability(params, config, physics_dt, mass_scale)
    check_circuit_step(awk3.coefficients(params), physics_dt)
    return config


def build_spec(
    params: VentricleParams,
    config: RigidConfig | None = None,
    physics_dt: float = 1e-3,
    mass_scale: float = 1.0,
    ideal_contact: bool = False,
) -> mujoco.MjSpec:
    """The MJCF of ``params``'s set-up as an editable ``MjSpec`` (validated first).

    ``mass_scale`` multiplies every moving mass (plate, dead weight, SEA carriage) and divides
    gravity, so F_ext is kept (the rigid model's inertia switched off, with a finer step).
    ``ideal_contact`` builds the plate and the SEA carriage without joint limits: the simulator
    then enforces them as ideal, inelastic stops itself.

    Raises:
        ValueError: naming the parameter, for invalid parameters, configuration, step or a
            stiffness the step cannot resolve; nothing is built then.
    """
    config = check_rigid(params, config, physics_dt, mass_scale)
    c = awk3.coefficients(params)

    a = params.actuator
    r = chamber_radius(params)
    ring = 1.6 * r
    spec = mujoco.MjSpec()
    spec.modelname = f"softventricle_{params.kind}"
    opt = spec.option
    opt.timestep = physics_dt
    opt.gravity = [0.0, 0.0, -GRAVITY / mass_scale]  # only the dead weight feels it (gravcomp elsewhere)
    opt.integrator = (
        mujoco.mjtIntegrator.mjINT_IMPLICITFAST if params.kind == "sea" else mujoco.mjtIntegrator.mjINT_EULER
    )
    opt.disableflags = int(mujoco.mjtDisableBit.mjDSBL_CONTACT)
    vis = spec.visual
    vis.global_.offwidth = 1920
    vis.global_.offheight = 1080
    vis.quality.shadowsize = 0
    vis.quality.numslices = 12  # coarse cylinders and capsules: llvmpipe draws every triangle
    vis.quality.numstacks = 4
    vis.headlight.ambient = [0.35, 0.35, 0.35]
    vis.headlight.diffuse = [0.6, 0.6, 0.6]

    solref = [config.stop_timeconst_steps * physics_dt, 1.0]
    solimp = [0.99, 0.9999, 0.001, 0.5, 2.0]
    rest_height = c.V_rest / c.ml_per_m  # chamber height at ED rest (m)
    x_collapse = config.collapse_fraction * rest_height
    m_weight = a.F_ext / GRAVITY * mass_scale
    limited = mujoco.mjtLimited.mjLIMITED_FALSE if ideal_contact else mujoco.mjtLimited.mjLIMITED_TRUE

    world = spec.worldbody
    world.add_light(name="key", pos=[0.3, -0.4, 0.6], dir=[-0.45, 0.6, -0.65], castshadow=False)
    world.add_camera(name=CAMERA, pos=[0.0, -0.42, 0.02], xyaxes=[1, 0, 0, 0, 0.25, 1])

    # plate at z = 0 at ED rest; chamber of height rest_height above it; frame on top
    if isinstance(a, TCPAActuator):
        d_ed = tcpa_delta_ED(params)
        top = a.muscle.length_m + d_ed + _SITE_GAP  # muscle length at ED = free length + δ_ED (Eq. 20)
    else:
        d_ed = 0.0
        top = config.spring_length + _SITE_GAP
    top = max(top, rest_height)
    frame = world.add_body(name=FRAME, pos=[0, 0, top])
    _geom(
        frame, "frame_plate", mujoco.mjtGeom.mjGEOM_BOX, [ring + 0.012, ring + 0.012, 0.003], rgba=(0.45, 0.45, 0.5, 1)
    )

    plate = world.add_body(name=PLATE_BODY, pos=[0, 0, 0], gravcomp=1.0)
    _slide(
        plate,
        PLATE_JOINT,
        stiffness=params.chamber.k_c,
        springref=d_ed,
        damping=plate_damping(params, config, mass_scale),
        limited=limited,
        range=list(plate_range(params, config)),
        solref_limit=[config.plate_stop_timeconst_steps * physics_dt, 1.0],
        solimp_limit=solimp,
    )
    _geom(
        plate,
        "plate_disc",
        mujoco.mjtGeom.mjGEOM_CYLINDER,
        [ring + 0.006, 0.002],
        rgba=(0.8, 0.8, 0.82, 1),
        mass=config.plate_mass * mass_scale,
    )
    weight_pos = [0, 0, -0.02] if isinstance(a, TCPAActuator) else [ring + 0.02, 0, -0.012]
    weight = plate.add_body(name=DEAD_WEIGHT, pos=weight_pos)
    alpha = 1.0 if m_weight > 0 else 0.0
    _geom(
        weight,
        "dead_weight",
        mujoco.mjtGeom.mjGEOM_BOX,
        [0.01, 0.01, 0.008],
        rgba=(0.25, 0.25, 0.28, alpha),
        mass=m_weight,
    )
    if isinstance(a, SEAActuator):
        _geom(
            plate,
            "weight_hanger",
            mujoco.mjtGeom.mjGEOM_BOX,
            [0.5 * (ring + 0.02), 0.0015, 0.0015],
            pos=[0.5 * (ring + 0.02), 0, -0.003],
            rgba=(0.25, 0.25, 0.28, alpha),
        )
    if m_weight == 0:
        weight.mass = 0.0

    for i in range(a.phi_M):
        ang = 2 * math.pi * i / max(a.phi_M, 1)
        x, y = ring * math.cos(ang), ring * math.sin(ang)
        frame.add_site(name=ANCHOR_SITE.format(i), pos=[x, y, -0.003], size=[0.002, 0, 0])
        plate.add_site(name=PLATE_SITE.format(i), pos=[x, y, 0.002], size=[0.002, 0, 0])

    if isinstance(a, SEAActuator):
        _build_sea(spec, world, params, config, solref, solimp, top, mass_scale, limited)
    else:
        _build_tcpa(spec, params)

    # end stop marker at the plate's collapse limit (TCPA) or on the motor's travel (SEA, in _build_sea)
    if isinstance(a, TCPAActuator):
        _geom(
            frame,
            END_STOP,
            mujoco.mjtGeom.mjGEOM_BOX,
            [0.008, 0.008, 0.004],
            pos=[0, 0, x_collapse - top + 0.006],
            rgba=(0.85, 0.15, 0.1, 1),
        )

    s_pos = spec.add_sensor(name="plate_pos", type=mujoco.mjtSensor.mjSENS_JOINTPOS)
    s_pos.objtype, s_pos.objname = mujoco.mjtObj.mjOBJ_JOINT, PLATE_JOINT
    s_vel = spec.add_sensor(name="plate_vel", type=mujoco.mjtSensor.mjSENS_JOINTVEL)
    s_vel.objtype, s_vel.objname = mujoco.mjtObj.mjOBJ_JOINT, PLATE_JOINT
    return spec


def _build_sea(spec, world, params, config, solref, solimp, top, mass_scale, limited) -> None:
    a: SEAActuator = params.actuator
    z0 = -0.045  # carriage rest height below the plate (geometry only)
    motor = world.add_body(name=MOTOR_BODY, pos=[0, 0, z0], gravcomp=1.0)
    _slide(
        motor,
        MOTOR_JOINT,
        limited=limited,
        range=[0.0, a.x_stop],  # Eq. 15: the travel left after the pre-displacement x_ED
        solref_limit=solref,
        solimp_limit=solimp,
    )
    _geom(
        motor,
        "carriage",
        mujoco.mjtGeom.mjGEOM_BOX,
        [0.012, 0.012, 0.006],
        rgba=(0.2, 0.35, 0.7, 1),
        mass=config.motor_mass * mass_scale,
    )
    # end stop: the carriage's top face meets it after x_stop of travel
    _geom(
        world,
        END_STOP,
        mujoco.mjtGeom.mjGEOM_BOX,
        [0.006, 0.014, 0.002],
        pos=[0.012, 0, z0 + 0.006 + a.x_stop + 0.002],
        rgba=(0.85, 0.15, 0.1, 1),
    )
    _geom(
        world,
        "motor_housing",
        mujoco.mjtGeom.mjGEOM_BOX,
        [0.016, 0.016, 0.01],
        pos=[0, 0, z0 - 0.02],
        rgba=(0.15, 0.15, 0.18, 1),
    )

    series = spec.add_tendon(name=SERIES_SPRING)
    series.wrap_joint(MOTOR_JOINT, 1.0)
    series.wrap_joint(PLATE_JOINT, -1.0)
    stiff = series.stiffness
    stiff[0] = a.k_s
    series.stiffness = stiff
    series.springlength = [0.0, 0.0]

    for i in range(a.phi_M):
        # relaxed at ED rest; two-sided (compression spring)
        _add_spring_tendon(spec, PARALLEL_SPRING.format(i), i, a.k_p, top - _SITE_GAP, [0.9, 0.75, 0.2, 1], 0.0015)

    kv = a.F_stall / a.v_free
    act = spec.add_actuator(name=MOTOR_ACTUATOR, target=MOTOR_JOINT, trntype=mujoco.mjtTrn.mjTRN_JOINT)
    act.gaintype = mujoco.mjtGain.mjGAIN_FIXED
    act.gainprm = [kv] + [0.0] * 9
    act.biastype = mujoco.mjtBias.mjBIAS_AFFINE
    act.biasprm = [0.0, 0.0, -kv] + [0.0] * 7
    # the law itself caps the force at duty·F_stall while advancing (v ≥ 0); the range only
    # bounds a backdriven motor and must not clip in normal use (a clipped servo chatters)
    act.forcelimited = mujoco.mjtLimited.mjLIMITED_TRUE
    act.forcerange = [-2.0 * a.F_stall, 2.0 * a.F_stall]
    act.ctrllimited = mujoco.mjtLimited.mjLIMITED_TRUE
    act.ctrlrange = [-2.0 * a.v_free, 2.0 * a.v_free]

    brake = spec.add_equality(name=BRAKE, type=mujoco.mjtEq.mjEQ_JOINT)
    brake.name1 = MOTOR_JOINT
    brake.objtype = mujoco.mjtObj.mjOBJ_JOINT
    brake.data = [0.0] * len(brake.data)  # mjNEQDATA is 11 before MuJoCo 3.17, 12 from it
    brake.active = False
    brake.solref = solref
    brake.solimp = solimp
    s = spec.add_sensor(name="motor_pos", type=mujoco.mjtSensor.mjSENS_JOINTPOS)
    s.objtype, s.objname = mujoco.mjtObj.mjOBJ_JOINT, MOTOR_JOINT


def _add_spring_tendon(spec, name: str, i: int, k: float, length: float, rgba: list, width: float):
    """A spatial tendon anchor i → plate site i with stiffness k (N/m) relaxed at ``length`` (m)."""
    t = spec.add_tendon(name=name, rgba=rgba, width=width)
    t.wrap_site(ANCHOR_SITE.format(i))
    t.wrap_site(PLATE_SITE.format(i))
    stiff = t.stiffness
    stiff[0] = k
    t.stiffness = stiff
    t.springlength = [length, length]
    return t


def _build_tcpa(spec, params) -> None:
    a: TCPAActuator = params.actuator
    m = a.muscle
    for i in range(a.phi_M):
        # passive stiffness at the muscle's free length; two-sided like Eqs. 20-22
        _add_spring_tendon(spec, TCPA_TENDON.format(i), i, m.k_p, m.length_m, [0.2, 0.4, 0.9, 1], 0.0012)
        act = spec.add_actuator(name=TCPA_ACTUATOR.format(i), target=TCPA_TENDON.format(i))
        act.trntype = mujoco.mjtTrn.mjTRN_TENDON
        act.gaintype = mujoco.mjtGain.mjGAIN_AFFINE
        # tension = ctrl*(F_M0 - k_t*(L_free - L)); actuator force along the tendon is -tension
        act.gainprm = [-(m.F_M0_N - m.k_t * m.length_m), -m.k_t] + [0.0] * 8
        act.biastype = mujoco.mjtBias.mjBIAS_NONE
        act.ctrllimited = mujoco.mjtLimited.mjLIMITED_TRUE
        act.ctrlrange = [0.0, 10.0]


def build_model(
    params: VentricleParams,
    config: RigidConfig | None = None,
    physics_dt: float = 1e-3,
    mass_scale: float = 1.0,
    ideal_contact: bool = False,
) -> mujoco.MjModel:
    """Compile the set-up of ``params`` (validated before anything is compiled; see :func:`build_spec`).

    Raises:
        ValueError: for invalid parameters, configuration or physics step.
    """
    return build_spec(params, config, physics_dt, mass_scale, ideal_contact).compile()


def to_xml(params: VentricleParams, config: RigidConfig | None = None, physics_dt: float = 1e-3) -> str:
    """The MJCF text of the set-up (for inspection or for MuJoCo's viewer)."""
    spec = build_spec(params, config, physics_dt)
    spec.compile()
    return spec.to_xml()


def element_counts(model: mujoco.MjModel) -> dict[str, int]:
    """``{"nq", "nv", "ntendon", "nu", "neq", "nbody", "nsensor"}`` of a compiled model."""
    return {k: int(getattr(model, k)) for k in ("nq", "nv", "ntendon", "nu", "neq", "nbody", "nsensor")}


def expected_counts(params: VentricleParams) -> dict[str, int]:
    """The element counts the builder promises for ``params`` (pinned by a test)."""
    phi = params.actuator.phi_M
    if params.kind == "sea":
        return {"nq": 2, "nv": 2, "ntendon": 1 + phi, "nu": 1, "neq": 1, "nbody": 5, "nsensor": 3}
    return {"nq": 1, "nv": 1, "ntendon": phi, "nu": phi, "neq": 0, "nbody": 4, "nsensor": 2}
