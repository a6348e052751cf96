"""The rig as it is built, for the renderer: visual-only additions to the physics MJCF.

:func:`build_render_model` takes the ``MjSpec`` of :func:`softventricle.models.physics.mjcf.build_spec`
and adds what a photograph of the bench shows (paper Figs. 2a, 4a, 6a and S6a) but the
mechanics do not need: a floor with a 10 mm grid, a neutral backdrop, the frame's posts
and base, the bellows' fixed end with its two ports, tubes and check valves, the
reservoir, the SEA's lead screw, guide rails and end-stop blocks, the TCPA rig's two
fans, lights and the named cameras of :data:`CAMERAS`. Everything added is a static geom
on the world body (``contype = conaffinity = 0``, ``mass = 0``, ``group`` :data:`GROUP`),
a light, a camera, a texture or a material, so the compiled model has the physics
model's bodies, joints, masses and sites exactly (``build_render_model`` checks this).

What moves with the state (the folding bellows, spring and muscle coils, valve states,
end-stop highlight) is drawn per frame by :class:`softventricle.envs.view.VentricleRenderer`
from the :class:`RigLayout` returned here.

Geometry that the paper does not give (post and reservoir sizes, tube routing, fold
count) is illustrative; the bellows' height is the chamber's V/A_c (a cylinder of area
A_c), so a stroke of x mm in the model is x mm in the picture.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco
import numpy as np

from softventricle.models.physics import awk3, mjcf
from softventricle.models.physics.parameters import VentricleParams

CAMERAS: tuple[str, ...] = ("front", mjcf.CAMERA, "end_stop")
"""Named cameras of the render model: a three-quarter front view (the default), a side
view and a close-up of the end stop (the SEA motor's stop blocks; the TCPA bellows' collapse)."""

DEFAULT_CAMERA = "front"
FLOOR = "floor"
BACKDROP: tuple[str, ...] = (FLOOR, "wall_back", "wall_right")
"""The floor and two plain walls behind the rig (a neutral background that is cheaper to
draw on llvmpipe than a textured skybox)."""
GROUP = 2
"""Geom group of the scenery (MuJoCo's viewer can hide it)."""
GRID_MM = 10.0
"""Side of one floor check (mm): the length scale of the scene."""
END_STOP_BLOCKS = (mjcf.END_STOP, "end_stop_2")
"""SEA: the two stop blocks on the guide rails that the carriage's top face meets."""

_FOV_DEG = 45.0
_METAL = (0.62, 0.64, 0.68, 1.0)
_DARK = (0.16, 0.16, 0.18, 1.0)
_ACRYLIC = (0.80, 0.88, 0.95, 0.28)
_TUBE = (0.85, 0.85, 0.80, 1.0)


@dataclass(frozen=True)
class RigLayout:
    """Where the drawn parts sit (m, z up, plate at z = qpos at its end-diastolic rest).

    Attributes:
        kind: ``"sea"`` or ``"tcpa"``.
        radius: chamber radius for the area A_c (m).
        plate_top: height of the plate's top face above the plate origin (m).
        cap_z: the bellows' fixed end (m): plate_top + V_rest/A_c.
        frame_z: underside of the frame plate (m).
        floor_z: floor height (m).
        x_collapse: plate travel at which the bellows is fully collapsed (m); the TCPA end stop.
        x_stop: SEA motor travel to the end-stop blocks, L_max − x_ED (m); 0 for the TCPA.
        carriage_top: SEA carriage top face above the carriage origin (m).
        inlet, outlet: centres of the inlet and outlet check valves (m).
        flow_axis: unit vector of the valves' forward flow direction, (inlet, outlet).
        mesh_length: unstretched length (m) of each coil mesh and of the bellows mesh (its
            height at the end-diastolic rest, V_rest/A_c), by mesh name.
        seat: gap between a spring's end and the part it sits on (m).
    """

    kind: str
    radius: float
    plate_top: float
    cap_z: float
    frame_z: float
    floor_z: float
    x_collapse: float
    x_stop: float
    carriage_top: float
    inlet: tuple[float, float, float]
    outlet: tuple[float, float, float]
    flow_axis: tuple[tuple[float, float, float], tuple[float, float, float]]
    mesh_length: dict[str, float]
    seat: float = 0.002


def _static(world, name: str, gtype, size, pos, rgba, **kw):
    """A visual-only geom on the world body (``mjcf``'s visual geom, in the scenery group)."""
    return mjcf._geom(world, name, gtype, size, pos, rgba, group=GROUP, **kw)


def _rod(world, name: str, a, b, radius: float, rgba, gtype=mujoco.mjtGeom.mjGEOM_CYLINDER):
    """A visual-only cylinder (or capsule) from point a to point b."""
    return _static(world, name, gtype, [radius], (0, 0, 0), rgba, fromto=list(a) + list(b))


def look_at(target, azimuth: float, elevation: float, distance: float) -> tuple[np.ndarray, np.ndarray]:
    """Camera position and ``xyaxes`` looking at ``target`` (MuJoCo's free-camera angles, degrees).

    ``azimuth`` is the heading of the viewing direction in the x-y plane (90 looks along +y),
    ``elevation`` its pitch (negative looks down).
    """
    az, el = math.radians(azimuth), math.radians(elevation)
    fwd = np.array([math.cos(el) * math.cos(az), math.cos(el) * math.sin(az), math.sin(el)])
    right = np.cross(fwd, [0.0, 0.0, 1.0])
    right /= np.linalg.norm(right)
    up = np.cross(right, fwd)
    return np.asarray(target, float) - distance * fwd, np.concatenate([right, up])


def fit_distance(lo, hi, azimuth: float, elevation: float, fill: float = 0.92, fovy: float = _FOV_DEG) -> float:
    """Distance at which the box [lo, hi] (m) fills ``fill`` of a square view, centred."""
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    c = 0.5 * (lo + hi)
    _, axes = look_at(c, azimuth, elevation, 1.0)
    right, up = axes[:3], axes[3:]
    fwd = np.cross(up, right)
    t = math.tan(math.radians(fovy) / 2) * fill
    corners = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])]) - c
    need = np.maximum(np.abs(corners @ right), np.abs(corners @ up)) / t - corners @ fwd
    return float(need.max())


def _camera(world, name: str, lo, hi, azimuth: float, elevation: float, fill: float = 0.92) -> None:
    c = 0.5 * (np.asarray(lo, float) + np.asarray(hi, float))
    pos, xy = look_at(c, azimuth, elevation, fit_distance(lo, hi, azimuth, elevation, fill))
    cam = world.add_camera(name=name, pos=pos.tolist(), fovy=_FOV_DEG)
    cam.alt.type = mujoco.mjtOrientation.mjORIENTATION_XYAXES
    cam.alt.xyaxes = xy.tolist()


def _look(spec: mujoco.MjSpec) -> None:
    """Backdrop, floor texture, lights and render quality (visual settings only)."""
    spec.add_texture(
        name="grid",
        type=mujoco.mjtTexture.mjTEXTURE_2D,
        builtin=mujoco.mjtBuiltin.mjBUILTIN_CHECKER,
        rgb1=[0.80, 0.80, 0.79],
        rgb2=[0.72, 0.72, 0.71],
        width=64,
        height=64,
    )
    # MuJoCo maps one repeat of the 2x2 checker onto 2/texrepeat m of a uniform plane
    mat = spec.add_material(name="grid", texuniform=True, texrepeat=[1000.0 / GRID_MM, 1000.0 / GRID_MM])
    textures = list(mat.textures)
    textures[int(mujoco.mjtTextureRole.mjTEXROLE_RGB)] = "grid"
    mat.textures = textures
    spec.add_material(name="metal", rgba=list(_METAL), specular=0.6, shininess=0.6)
    spec.add_material(name="silicone", rgba=[0.95, 0.93, 0.88, 1.0], specular=0.25, shininess=0.3)
    vis = spec.visual
    vis.quality.numslices = 32  # smooth discs and posts: the static parts are drawn once per state
    vis.quality.numstacks = 8
    vis.headlight.ambient = [0.32, 0.32, 0.32]
    vis.headlight.diffuse = [0.45, 0.45, 0.45]
    vis.headlight.specular = [0.1, 0.1, 0.1]
    vis.map.znear = 0.005
    world = spec.worldbody
    world.add_light(
        name="fill",
        type=mujoco.mjtLightType.mjLIGHT_DIRECTIONAL,
        dir=[0.5, 0.4, -0.75],
        diffuse=[0.35, 0.35, 0.35],
        specular=[0.1, 0.1, 0.1],
        castshadow=False,
    )


COIL_MESHES: tuple[str, ...] = ("tcpa_coil", "parallel_spring", "series_spring")
"""Helical coil meshes (one per kind of coil); the renderer stretches them per frame."""
BELLOWS_MESH = "bellows"


def helix_mesh(radius: float, wire: float, turns: float, length: float, per_turn: int = 12, around: int = 6):
    """Vertices (n, 3) and triangles (m, 3) of a wire of radius ``wire`` coiled ``turns`` times (m).

    The coil's axis is z from 0 to ``length``; its centre line has radius ``radius``.
    """
    n = max(2, int(round(turns * per_turn)))
    s = np.linspace(0.0, 1.0, n + 1)
    phi = 2 * np.pi * turns * s
    centre = np.stack([radius * np.cos(phi), radius * np.sin(phi), length * s], axis=1)
    tangent = np.stack(
        [-radius * np.sin(phi) * 2 * np.pi * turns, radius * np.cos(phi) * 2 * np.pi * turns, np.full_like(s, length)],
        axis=1,
    )
    tangent /= np.linalg.norm(tangent, axis=1)[:, None]
    normal = np.stack([-np.cos(phi), -np.sin(phi), np.zeros_like(s)], axis=1)
    binormal = np.cross(tangent, normal)
    th = 2 * np.pi * np.arange(around) / around
    ring = np.cos(th)[None, :, None] * normal[:, None, :] + np.sin(th)[None, :, None] * binormal[:, None, :]
    verts = (centre[:, None, :] + wire * ring).reshape(-1, 3)
    return verts, _tube_faces(n, around)


def bellows_mesh(radius: float, folds: int, height: float, around: int = 36, per_fold: int = 10):
    """A convoluted tube (bellows) of ``folds`` convolutions around z from 0 to ``height`` (m).

    Its radius runs between 0.9 and 1.2 times ``radius`` (valleys at both ends).
    """
    n = folds * per_fold
    z = np.linspace(0.0, height, n + 1)
    r = radius * (1.05 - 0.15 * np.cos(2 * np.pi * folds * z / height))
    th = 2 * np.pi * np.arange(around) / around
    verts = np.stack(
        [r[:, None] * np.cos(th)[None, :], r[:, None] * np.sin(th)[None, :], np.repeat(z[:, None], around, axis=1)],
        axis=2,
    ).reshape(-1, 3)
    return verts, _tube_faces(n, around)


def _tube_faces(n: int, around: int) -> np.ndarray:
    """Triangles joining n + 1 rings of ``around`` vertices (outward faces)."""
    i, j = np.meshgrid(np.arange(n), np.arange(around), indexing="ij")
    a = i * around + j
    b = i * around + (j + 1) % around
    c = (i + 1) * around + j
    d = (i + 1) * around + (j + 1) % around
    return np.concatenate([np.stack([a, b, d], -1).reshape(-1, 3), np.stack([a, d, c], -1).reshape(-1, 3)])


def _add_mesh(spec: mujoco.MjSpec, name: str, verts: np.ndarray, faces: np.ndarray) -> None:
    spec.add_mesh(
        name=name,
        uservert=verts.ravel().tolist(),
        userface=faces.ravel().astype(int).tolist(),
        inertia=mujoco.mjtMeshInertia.mjMESH_INERTIA_SHELL,  # open surfaces; used by no geom
    )


def add_scenery(spec: mujoco.MjSpec, params: VentricleParams) -> RigLayout:
    """Add the visual-only rig to ``spec`` (built by ``mjcf.build_spec(params, ...)``).

    Reads the rig's geometry from ``spec`` itself (frame height, joint ranges, carriage
    position), so it follows any ``RigidConfig``. Returns the layout the renderer needs.

    Raises:
        ValueError: if ``spec`` is not a set-up built by ``mjcf.build_spec`` for ``params``.
    """
    frame = spec.body(mjcf.FRAME)
    plate_joint = spec.joint(mjcf.PLATE_JOINT)
    if frame is None or plate_joint is None:
        raise ValueError("spec is not a ventricle set-up: build it with softventricle.models.physics.mjcf.build_spec")
    c = awk3.coefficients(params)
    kind = params.kind
    r = mjcf.chamber_radius(params)
    plate_top = float(spec.geom("plate_disc").size[1])
    frame_half = float(spec.geom("frame_plate").size[0])
    frame_t = float(spec.geom("frame_plate").size[2])
    top = float(frame.pos[2])
    frame_z = top - frame_t
    rest_h = float(c.V_rest / c.ml_per_m)
    cap_z = plate_top + rest_h
    x_collapse = float(plate_joint.range[1])
    world = spec.worldbody
    _look(spec)

    # --- base, floor and frame posts
    if kind == "sea":
        housing = spec.geom("motor_housing")
        base_top = float(housing.pos[2] - housing.size[2])
    else:
        weight = spec.body(mjcf.DEAD_WEIGHT)
        wgeom = spec.geom("dead_weight")
        lowest = float(weight.pos[2] - wgeom.size[2]) + min(0.0, float(plate_joint.range[0]) * 0.0)
        base_top = lowest - 0.018
    base_t = 0.003
    floor_z = base_top - 2 * base_t
    res_x = frame_half + 0.062
    res_half = (0.021, 0.021, 0.034)
    # floor and walls meet without overlap (llvmpipe pays for every covered pixel)
    back, right, near, far_h = 0.32, 0.42, 0.5, 0.45
    _static(
        world,
        FLOOR,
        mujoco.mjtGeom.mjGEOM_PLANE,
        [0.5 * (right + near), 0.5 * (back + near), 0.25],
        [0.5 * (right - near), 0.5 * (back - near), floor_z],
        (1, 1, 1, 1),
        material="grid",
    )
    for name, size, pos, euler in (
        (
            "wall_back",
            [0.5 * (right + near), 0.5 * far_h],
            [0.5 * (right - near), back, floor_z + 0.5 * far_h],
            [90, 0, 0],
        ),
        (
            "wall_right",
            [0.5 * far_h, 0.5 * (back + near)],
            [right, 0.5 * (back - near), floor_z + 0.5 * far_h],
            [0, -90, 0],
        ),
    ):
        wall = _static(world, name, mujoco.mjtGeom.mjGEOM_PLANE, size + [0.25], pos, (0.80, 0.81, 0.83, 1))
        wall.alt.type = mujoco.mjtOrientation.mjORIENTATION_EULER
        wall.alt.euler = euler
    _static(
        world,
        "base",
        mujoco.mjtGeom.mjGEOM_BOX,
        [frame_half + 0.004, frame_half + 0.004, base_t],
        [0.0, 0.0, base_top - base_t],
        (0.30, 0.31, 0.34, 1),
    )
    post = frame_half - 0.006
    for i, (sx, sy) in enumerate(((1, 1), (-1, 1), (-1, -1), (1, -1))):
        _rod(world, f"post_{i}", (sx * post, sy * post, base_top), (sx * post, sy * post, frame_z), 0.0032, _METAL)

    # --- the bellows' fixed end: a cap ring and a mounting column up to the frame, two ports
    col_r = 0.36 * r
    _static(
        world,
        "bellows_cap",
        mujoco.mjtGeom.mjGEOM_CYLINDER,
        [1.16 * r, 0.0025],
        [0, 0, cap_z + 0.0025],
        (0.34, 0.35, 0.38, 1),
    )
    _rod(world, "mount", (0, 0, cap_z + 0.005), (0, 0, frame_z), col_r, (0.72, 0.74, 0.78, 1))
    gap = frame_z - cap_z
    z_in = cap_z + 0.005 + 0.25 * (gap - 0.005)
    z_out = cap_z + 0.005 + 0.65 * (gap - 0.005)
    res_z = max(z_out + 0.004, frame_z - 0.012)  # reservoir centre: its top near the frame
    res_bottom = res_z - res_half[2]
    if res_bottom > z_in - 0.006:  # the inlet leaves the reservoir below its fluid level
        res_z -= res_bottom - (z_in - 0.006)
        res_bottom = res_z - res_half[2]
    wall = res_x - res_half[0]
    y_in, y_out = -0.009, 0.009
    valve_x = frame_half + 0.014
    tube_r = 0.0022
    # inlet: reservoir (low) -> inlet valve -> chamber
    _rod(world, "inlet_tube", (wall, y_in, z_in), (col_r, y_in, z_in), tube_r, _TUBE, mujoco.mjtGeom.mjGEOM_CAPSULE)
    # outlet: chamber -> outlet valve -> up and over into the reservoir's top (the systemic return)
    over = res_z + res_half[2] + 0.010
    pts = [(col_r, y_out, z_out), (res_x - 0.008, y_out, z_out)]
    _rod(world, "outlet_tube_0", pts[0], pts[1], tube_r, _TUBE, mujoco.mjtGeom.mjGEOM_CAPSULE)
    if over > z_out:
        _rod(world, "outlet_tube_1", pts[1], (res_x - 0.008, y_out, over), tube_r, _TUBE, mujoco.mjtGeom.mjGEOM_CAPSULE)
    for name, y, z in (("inlet_valve", y_in, z_in), ("outlet_valve", y_out, z_out)):
        _rod(world, name, (valve_x - 0.007, y, z), (valve_x + 0.007, y, z), 0.0046, (0.93, 0.93, 0.93, 1))

    # --- the reservoir on its stand: acrylic box, fluid, lid
    _static(world, "reservoir", mujoco.mjtGeom.mjGEOM_BOX, res_half, [res_x, 0, res_z], _ACRYLIC)
    level = 0.62
    fluid_h = level * res_half[2]
    _static(
        world,
        "reservoir_fluid",
        mujoco.mjtGeom.mjGEOM_BOX,
        [res_half[0] - 0.0015, res_half[1] - 0.0015, fluid_h],
        [res_x, 0, res_bottom + 0.0015 + fluid_h],
        (0.55, 0.12, 0.14, 0.85),
    )
    _static(
        world,
        "reservoir_lid",
        mujoco.mjtGeom.mjGEOM_BOX,
        [res_half[0] + 0.001, res_half[1] + 0.001, 0.0015],
        [res_x, 0, res_z + res_half[2] + 0.0015],
        (0.3, 0.31, 0.34, 1),
    )
    _rod(world, "reservoir_stand", (res_x, 0, floor_z), (res_x, 0, res_bottom), 0.0045, _METAL)
    _static(
        world,
        "reservoir_foot",
        mujoco.mjtGeom.mjGEOM_CYLINDER,
        [0.02, 0.002],
        [res_x, 0, floor_z + 0.002],
        (0.30, 0.31, 0.34, 1),
    )
    _static(
        world,
        "reservoir_shelf",
        mujoco.mjtGeom.mjGEOM_BOX,
        [res_half[0] + 0.002, res_half[1] + 0.002, 0.0015],
        [res_x, 0, res_bottom - 0.0015],
        (0.30, 0.31, 0.34, 1),
    )

    # --- actuator hardware
    carriage_top = 0.0
    x_stop = 0.0
    if kind == "sea":
        carriage = spec.body(mjcf.MOTOR_BODY)
        cgeom = spec.geom("carriage")
        cz = float(carriage.pos[2])
        carriage_top = float(cgeom.size[2])
        x_stop = float(params.actuator.x_stop)
        housing_top = float(housing.pos[2] + housing.size[2])
        stop_z = cz + carriage_top + x_stop  # the carriage's top face at the end of its travel
        rail_x = 0.8 * float(cgeom.size[0])
        rail_top = stop_z + 0.004  # the stop blocks cap the rails
        _rod(world, "lead_screw", (0, 0, housing_top), (0, 0, rail_top), 0.0021, (0.55, 0.5, 0.35, 1))
        _rod(world, "motor_shaft", (0, 0, housing_top), (0, 0, housing_top + 0.003), 0.006, _METAL)
        for i, sx in enumerate((1, -1)):
            _rod(world, f"rail_{i}", (sx * rail_x, 0, housing_top), (sx * rail_x, 0, rail_top), 0.0014, _METAL)
        # the physics model's end-stop marker becomes one of two blocks on the rails
        block = [0.0032, 0.0055, 0.002]
        stop = spec.geom(mjcf.END_STOP)
        stop.pos = [rail_x, 0.0, stop_z + block[2]]
        stop.size = block
        stop.group = GROUP
        _static(
            world, END_STOP_BLOCKS[1], mujoco.mjtGeom.mjGEOM_BOX, block, [-rail_x, 0.0, stop_z + block[2]], stop.rgba
        )
        housing.rgba = list(_DARK)
    else:
        # the TCPA end stop is the bellows' collapse (the plate joint's limit): drawn by the
        # renderer; the physics model's marker inside the chamber is hidden
        spec.geom(mjcf.END_STOP).rgba = [0, 0, 0, 0]
        fan_r = 0.017
        fan_z = 0.5 * (cap_z + frame_z)
        for i, sx in enumerate((1, -1)):
            x = sx * 0.028
            y = frame_half + 0.018
            _rod(world, f"fan_{i}", (x, y, fan_z), (x, y + 0.008, fan_z), fan_r, (0.22, 0.23, 0.26, 1))
            _rod(world, f"fan_{i}_hub", (x, y - 0.001, fan_z), (x, y, fan_z), 0.006, (0.5, 0.5, 0.55, 1))
            _rod(world, f"fan_{i}_stand", (x, y + 0.004, floor_z), (x, y + 0.004, fan_z - fan_r), 0.002, _METAL)

    # --- meshes the renderer stretches per frame: the bellows and the coils
    lengths = {BELLOWS_MESH: rest_h}
    _add_mesh(spec, BELLOWS_MESH, *bellows_mesh(r, 7, rest_h))
    phi = params.actuator.phi_M
    if phi:
        site_gap = float(spec.site(mjcf.ANCHOR_SITE.format(0)).pos[2]) - float(
            spec.site(mjcf.PLATE_SITE.format(0)).pos[2]
        )
        coil = COIL_MESHES[0] if kind == "tcpa" else COIL_MESHES[1]
        lengths[coil] = top + site_gap
        if kind == "tcpa":
            _add_mesh(spec, coil, *helix_mesh(0.0014, 0.00055, 24, lengths[coil], per_turn=8, around=4))
        else:
            _add_mesh(spec, coil, *helix_mesh(0.0035, 0.0006, 9, lengths[coil], per_turn=12, around=5))
    if kind == "sea":
        seat = 0.002
        lengths[COIL_MESHES[2]] = (-plate_top - seat) - (cz + carriage_top + seat)
        _add_mesh(spec, COIL_MESHES[2], *helix_mesh(0.0058, 0.0009, 7, lengths[COIL_MESHES[2]], per_turn=14, around=6))

    # --- cameras: the rig (frame, posts, reservoir) fills the view
    lo = (-frame_half - 0.004, -frame_half - 0.004, floor_z)
    hi = (res_x + res_half[0], frame_half + 0.004, top + frame_t)
    _camera(world, "front", lo, hi, azimuth=62.0, elevation=-14.0, fill=0.97)
    side = spec.camera(mjcf.CAMERA)
    if side is not None:
        spec.delete(side)
    _camera(world, mjcf.CAMERA, (lo[0], lo[1], lo[2]), (frame_half + 0.004, hi[1], hi[2]), azimuth=0.0, elevation=-8.0)
    if kind == "sea":  # the carriage, its stop blocks and the series spring above
        c_lo = (-0.03, -0.02, stop_z - 0.03)
        c_hi = (0.03, 0.02, stop_z + 0.016)
    else:
        c_lo = (-1.25 * r, -1.25 * r, -0.006)
        c_hi = (1.25 * r, 1.25 * r, x_collapse + 0.02)
    _camera(world, "end_stop", c_lo, c_hi, azimuth=70.0, elevation=-12.0, fill=0.9)

    return RigLayout(
        kind=kind,
        radius=r,
        plate_top=plate_top,
        cap_z=cap_z,
        frame_z=frame_z,
        floor_z=floor_z,
        x_collapse=x_collapse,
        x_stop=x_stop,
        carriage_top=carriage_top,
        inlet=(valve_x, y_in, z_in),
        outlet=(valve_x, y_out, z_out),
        flow_axis=((-1.0, 0.0, 0.0), (1.0, 0.0, 0.0)),
        mesh_length=lengths,
    )


def build_render_model(
    params: VentricleParams, config: mjcf.RigidConfig | None = None, physics_dt: float = 1e-3
) -> tuple[mujoco.MjModel, RigLayout]:
    """The physics model of ``params`` plus the scenery, compiled, and its layout.

    Raises:
        ValueError: for invalid parameters (from ``mjcf.build_spec``).
    """
    spec = mjcf.build_spec(params, config, physics_dt)
    layout = add_scenery(spec, params)
    return spec.compile(), layout


def check_same_mechanics(physics: mujoco.MjModel, render: mujoco.MjModel) -> None:
    """Raise ``ValueError`` unless ``render`` has ``physics``'s bodies, joints, masses and sites.

    The renderer copies the simulator's ``qpos`` into its own model; this makes sure the
    two describe the same mechanism (for instance, built with the same ``RigidConfig``).
    """
    for name in ("nq", "nv", "nbody", "njnt", "nsite", "ntendon", "nu"):
        a, b = getattr(physics, name), getattr(render, name)
        if a != b:
            raise ValueError(f"render model has {name}={b}, the simulator's model {a}: build both from the same set-up")
    for name in ("body_pos", "body_mass", "jnt_range", "site_pos", "qpos0"):
        if not np.allclose(getattr(physics, name), getattr(render, name), rtol=0, atol=1e-12):
            raise ValueError(
                f"render model's {name} differs from the simulator's: pass the simulator's RigidConfig to the renderer"
            )
