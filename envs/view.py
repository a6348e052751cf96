"""The 3-D view of the rig as it is built, drawn offscreen from a rigid-body simulator's state.

:class:`VentricleRenderer` turns a :class:`~softventricle.models.physics.rigid.RigidVentricle`
state into an RGB frame (``render_mode="rgb_array"``): the simulator's ``qpos`` is copied into a
render model (the physics model plus the visual-only scenery of :mod:`softventricle.envs.scenery`)
and drawn by MuJoCo's offscreen renderer without shadows or reflections (llvmpipe draws shadows
about 6x slower); what moves with the state is added to the scene per frame: the bellows' folds,
helical springs and TCPAs (coloured by temperature), the check valves (open or closed) and the
end stop (red while it is hit). With a :class:`~softventricle.envs.panel.PVPanel` the frame has
the P–V loop beside the view. Nothing here runs inside the physics loop.

Offscreen OpenGL needs ``MUJOCO_GL=egl`` (set by default here if unset) or ``osmesa``.
"""

from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "egl")

import mujoco  # noqa: E402
import numpy as np  # noqa: E402

from softventricle.envs import scenery  # noqa: E402
from softventricle.envs.panel import PVPanel  # noqa: E402
from softventricle.envs.video import LIMITS  # noqa: E402
from softventricle.models.physics import awk3, mjcf  # noqa: E402
from softventricle.models.physics.rigid import RigidVentricle  # noqa: E402

_COLD = np.array([0.20, 0.40, 0.95, 1.0], dtype=np.float32)
_HOT = np.array([0.95, 0.20, 0.10, 1.0], dtype=np.float32)


def temperature_rgba(level: float) -> np.ndarray:
    """Blue (cold, 0) to red (hot, 1) for a normalised thermal state."""
    t = min(1.0, max(0.0, float(level)))
    return (1.0 - t) * _COLD + t * _HOT


# --------------------------------------------------------------------------- 3-D view

_SILICONE = np.array([0.95, 0.93, 0.88, 1.0], dtype=np.float32)
_STOP_IDLE = np.array([0.55, 0.28, 0.25, 1.0], dtype=np.float32)
_STOP_HIT = np.array([1.0, 0.08, 0.04, 1.0], dtype=np.float32)
_OPEN = np.array([0.15, 0.75, 0.30, 1.0], dtype=np.float32)
_CLOSED = np.array([0.70, 0.12, 0.10, 1.0], dtype=np.float32)
_STEEL = np.array([0.55, 0.62, 0.72, 1.0], dtype=np.float32)
_GOLD = np.array([0.88, 0.72, 0.30, 1.0], dtype=np.float32)
_HIT_TOL = 1e-4  # within 0.1 mm of a travel limit counts as hitting it (m)
_GL_RGB, _GL_RGBA = 0x1907, 0x1908
_MOVING_GROUP = 1  # render-model geoms on moving bodies: drawn every frame, the rest is cached


class _Offscreen:
    """An EGL/OSMesa context with MuJoCo's render context and one scene.

    What :class:`mujoco.Renderer` does, plus rendering a crop of the view alone (an
    off-centre frustum) and reading colour with coverage (RGBA) and depth in one pass.
    """

    def __init__(self, model: mujoco.MjModel, width: int, height: int, max_geom: int = 2000) -> None:
        self.width, self.height = width, height
        self.gl = mujoco.GLContext(width, height)
        self.gl.make_current()
        self.con = mujoco.MjrContext(model, mujoco.mjtFontScale.mjFONTSCALE_150.value)
        mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN.value, self.con)
        self.scene = mujoco.MjvScene(model, maxgeom=max_geom)
        self.camera = mujoco.MjvCamera()
        self.camera.type = mujoco.mjtCamera.mjCAMERA_FIXED
        self.perturb = mujoco.MjvPerturb()

    def update(self, model, data, option, camera_id: int) -> None:
        """The scene of ``data`` from the model camera ``camera_id``."""
        self.camera.fixedcamid = camera_id
        mujoco.mjv_updateScene(model, data, option, self.perturb, self.camera, mujoco.mjtCatBit.mjCAT_ALL, self.scene)

    def draw(self, crop=None, rgba: bool = False, depth: bool = False):
        """Render and read back (colour, depth or None), rows top to bottom.

        ``crop`` = (x0, y0, x1, y1), a pixel box of the full view (origin top-left) to render
        alone, exactly as it appears in the full view. Colour is RGB, or RGBA whose alpha is
        the pixel's coverage (the clear colour is transparent black). Depth is OpenGL's
        window depth (0 near, 1 far: the background).
        """
        self.gl.make_current()
        W, H = self.width, self.height
        x0, y0, x1, y1 = (0, 0, W, H) if crop is None else crop
        if crop is not None:
            for cam in self.scene.camera:  # both eyes of MuJoCo's (mono) camera pair
                half_w = cam.frustum_width or 0.5 * W / H * (cam.frustum_top - cam.frustum_bottom)
                left = cam.frustum_center - half_w
                bottom, top = cam.frustum_bottom, cam.frustum_top
                l2 = left + 2 * half_w * x0 / W
                r2 = left + 2 * half_w * x1 / W
                cam.frustum_center = 0.5 * (l2 + r2)
                cam.frustum_width = 0.5 * (r2 - l2)
                cam.frustum_bottom = bottom + (top - bottom) * (H - y1) / H
                cam.frustum_top = bottom + (top - bottom) * (H - y0) / H
        rect = mujoco.MjrRect(0, 0, x1 - x0, y1 - y0)
        mujoco.mjr_render(rect, self.scene, self.con)
        self.con.readPixelFormat = _GL_RGBA if rgba else _GL_RGB
        colour = np.empty((y1 - y0, x1 - x0, 4 if rgba else 3), dtype=np.uint8)
        dbuf = np.empty((y1 - y0, x1 - x0), dtype=np.float32) if depth else None
        mujoco.mjr_readPixels(colour, dbuf, rect, self.con)
        return colour[::-1], None if dbuf is None else dbuf[::-1]

    def close(self) -> None:
        """Free the contexts (with this one current: GL object names are per context)."""
        if getattr(self, "gl", None) is not None:
            self.gl.make_current()
            self.con.free()
            self.gl.free()
            self.gl = None

    def __del__(self) -> None:
        try:
            self.close()
        except Exception:  # noqa: BLE001 - at interpreter exit EGL may be gone already
            pass


class VentricleRenderer:
    """RGB frames of a rigid-body ventricle (``render_mode="rgb_array"``).

    What does not move (backdrop, frame, reservoir, valve bodies...) is rendered once per
    valve and end-stop state and cached with its depth; each frame renders only the moving
    parts, in the box of the view they can reach, and composites them by depth and coverage
    (exact 4x-multisampled edges). Segmentation renders (:meth:`rig_mask`) draw everything.

    Args:
        sim: the simulator whose state is drawn.
        width, height: size of the 3-D view (pixels).
        panel: a :class:`PVPanel` to draw beside the view (its height is matched), or None.
        camera: one of :data:`softventricle.envs.scenery.CAMERAS` (None: ``"front"``).
        shadows: draw shadows (off by default: about 6x slower on llvmpipe; disables the cache).
        config: the ``RigidConfig`` the simulator was built with (None: the default).
        antialias: 4x multisampling (smooth edges).

    Raises:
        ValueError: for a size out of range, an unknown camera, or a render model whose
            mechanism differs from the simulator's.
    """

    def __init__(
        self,
        sim: RigidVentricle,
        width: int = 480,
        height: int = 480,
        panel: PVPanel | None = None,
        camera: str | None = None,
        shadows: bool = False,
        config: mjcf.RigidConfig | None = None,
        antialias: bool = True,
    ) -> None:
        for name, value in (("width", width), ("height", height)):
            hi = LIMITS[name][1]
            if not (isinstance(value, int) and 16 <= value <= hi):
                raise ValueError(f"{name}={value!r} is out of range: must be a whole number in [16, {hi}] (pixels)")
        camera = scenery.DEFAULT_CAMERA if camera is None else camera
        if camera not in scenery.CAMERAS:
            raise ValueError(f"camera={camera!r} is not valid; valid: {', '.join(scenery.CAMERAS)}")
        self.sim = sim
        self.panel = panel
        self.camera = camera
        self.width, self.height = width, height
        self.model, self.layout = scenery.build_render_model(sim.params, config, sim.dt)
        scenery.check_same_mechanics(sim.model, self.model)
        self.data = mujoco.MjData(self.model)
        self.model.vis.quality.offsamples = 4 if antialias else 0
        self._ids()
        self._gl = _Offscreen(self.model, width, height)
        scn = self._gl.scene
        scn.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = shadows
        scn.flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = False
        scn.flags[mujoco.mjtRndFlag.mjRND_SKYBOX] = False
        self._cache_ok = not shadows  # shadows of moving parts fall on static ones
        self.option = self._option(range(6))
        self._static_option = self._option(g for g in range(6) if g != _MOVING_GROUP)
        self._moving_option = self._option([_MOVING_GROUP])
        self._static: dict = {}

    @staticmethod
    def _option(groups) -> mujoco.MjvOption:
        opt = mujoco.MjvOption()
        opt.flags[mujoco.mjtVisFlag.mjVIS_TENDON] = False  # drawn as coils / muscles
        opt.sitegroup[:] = 0
        opt.geomgroup[:] = 0
        for g in groups:
            opt.geomgroup[g] = 1
        return opt

    @property
    def scene(self) -> mujoco.MjvScene:
        """The MuJoCo scene of the last render."""
        return self._gl.scene

    def _ids(self) -> None:
        m, sim = self.model, self.sim
        phi = sim.params.actuator.phi_M
        self._anchors = [m.site(mjcf.ANCHOR_SITE.format(i)).id for i in range(phi)]
        self._plate_sites = [m.site(mjcf.PLATE_SITE.format(i)).id for i in range(phi)]
        self._plate_body = m.body(mjcf.PLATE_BODY).id
        self._weight_body = m.body(mjcf.DEAD_WEIGHT).id
        self._weight_half = float(m.geom("dead_weight").size[2])
        self._floor = m.geom(scenery.FLOOR).id
        self._backdrop = [m.geom(n).id for n in scenery.BACKDROP]
        self._plate_geom = m.geom("plate_disc").id
        self._sea = sim.params.kind == "sea"
        self._motor_body = m.body(mjcf.MOTOR_BODY).id if self._sea else -1
        self._stops = [m.geom(n).id for n in scenery.END_STOP_BLOCKS] if self._sea else []
        self._loaded = sim.params.actuator.F_ext > 0
        self._meshes = {}
        for name in self.layout.mesh_length:
            k = m.mesh(name).id
            rot = np.empty(9)
            mujoco.mju_quat2Mat(rot, m.mesh_quat[k])
            self._meshes[name] = (2 * k, m.mesh_pos[k].copy(), rot.reshape(3, 3))
        world = 0
        for g in range(m.ngeom):  # geoms on moving bodies are redrawn every frame
            if m.geom_bodyid[g] != world and m.body_weldid[m.geom_bodyid[g]] != world:
                m.geom_group[g] = _MOVING_GROUP
        self._moving_geoms = np.flatnonzero(m.geom_group == _MOVING_GROUP)
        self._camera_id = m.camera(self.camera).id

    def close(self) -> None:
        """Free the OpenGL context."""
        self._gl.close()

    # ------------------------------------------------------------------ state

    def flows(self) -> tuple[bool, float]:
        """``(systole, Q)``: the circuit in use and the flow (mL/s) through the open valve.

        The valves are passive (:func:`softventricle.models.physics.awk3.valve_flows`): Q is the
        outflow while the outlet is open, else the inflow (0 with both shut).
        """
        sim = self.sim
        Q_in, Q_out = awk3.valve_flows(sim.P, sim.c, maximum=max)
        return bool(sim.systole), float(Q_out if Q_out > 0 else Q_in)

    def valves_open(self) -> tuple[bool, bool]:
        """``(inlet, outlet)``: which check valve passes flow now."""
        Q_in, Q_out = awk3.valve_flows(self.sim.P, self.sim.c, maximum=max)
        return Q_in > 0, Q_out > 0

    def end_stop_hit(self) -> bool:
        """Whether the end stop acts now: the SEA carriage at its stop blocks, the TCPA bellows collapsed."""
        if self._sea:
            return self.sim.motor_position >= self.layout.x_stop - _HIT_TOL
        return self.sim.plate_position >= self.layout.x_collapse - _HIT_TOL

    def _sync(self) -> None:
        m, d = self.model, self.data
        d.qpos[:] = self.sim.data.qpos
        mujoco.mj_kinematics(m, d)
        mujoco.mj_camlight(m, d)
        hit = self.end_stop_hit()
        for g in self._stops:
            m.geom_rgba[g] = _STOP_HIT if hit else _STOP_IDLE

    # ------------------------------------------------------------------ scene decorations

    def _add(self, gtype, size, pos, rgba, mat=None) -> mujoco.MjvGeom | None:
        scn = self._gl.scene
        if scn.ngeom >= scn.maxgeom:
            return None
        g = scn.geoms[scn.ngeom]
        mujoco.mjv_initGeom(
            g,
            int(gtype),
            np.asarray(size, dtype=float),
            np.asarray(pos, dtype=float),
            np.eye(3).ravel() if mat is None else mat,
            np.asarray(rgba, dtype=np.float32),
        )
        g.segid = scn.ngeom  # drawn (and counted as the rig) in segmentation renders
        scn.ngeom += 1
        return g

    def _line(self, a, b, width: float, rgba, gtype=mujoco.mjtGeom.mjGEOM_CAPSULE) -> None:
        g = self._add(gtype, [width, 0, 0], [0, 0, 0], rgba)
        if g is not None:
            mujoco.mjv_connector(g, int(gtype), width, np.asarray(a, float), np.asarray(b, float))

    def _stretched(self, mesh: str, a, b, rgba, widen: float = 1.0) -> None:
        """Mesh ``mesh`` (built along z from 0 to its ``mesh_length``) stretched from point a to b."""
        a, b = np.asarray(a, float), np.asarray(b, float)
        axis = b - a
        length = float(np.linalg.norm(axis))
        if length < 1e-6:
            return
        w = axis / length
        u = np.cross(w, [1.0, 0.0, 0.0] if abs(w[0]) < 0.9 else [0.0, 1.0, 0.0])
        u /= np.linalg.norm(u)
        rot = np.column_stack([u, np.cross(w, u), w])  # maps z to the axis
        M = rot * np.array([widen, widen, length / self.layout.mesh_length[mesh]])
        mid, pos0, rot0 = self._meshes[mesh]  # MuJoCo re-centres mesh vertices: undo it
        g = self._add(mujoco.mjtGeom.mjGEOM_MESH, [0, 0, 0], a + M @ pos0, rgba, (M @ rot0).ravel())
        if g is not None:
            g.dataid = mid

    def _bellows(self, plate_z: float, hit: bool) -> None:
        """The convolutions between the plate's top face and the fixed cap, folding with the plate."""
        lay = self.layout
        rest_h = lay.mesh_length[scenery.BELLOWS_MESH]
        h = max(1e-4, lay.cap_z - plate_z)
        squeeze = min(1.0, max(0.0, 1.0 - h / rest_h))
        self._stretched(
            scenery.BELLOWS_MESH,
            (0, 0, plate_z),
            (0, 0, lay.cap_z),
            _STOP_HIT if hit else _SILICONE,
            widen=1.0 + 0.08 * squeeze,
        )  # the folds bulge out as they close

    def _valves(self, inlet: bool, outlet: bool) -> None:
        """The check valves' state bands, and a flow arrow over an open one."""
        lay = self.layout
        for centre, forward, open_ in ((lay.inlet, lay.flow_axis[0], inlet), (lay.outlet, lay.flow_axis[1], outlet)):
            c, f = np.asarray(centre, float), np.asarray(forward, float)
            rgba = _OPEN if open_ else _CLOSED
            self._line(c - 0.0025 * f, c + 0.0025 * f, 0.0052, rgba, mujoco.mjtGeom.mjGEOM_CYLINDER)
            if open_:
                start = c + np.array([0.0, 0.0, 0.0085]) - 0.008 * f
                g = self._add(mujoco.mjtGeom.mjGEOM_ARROW, [0.0018, 0.0018, 0.016], [0, 0, 0], _OPEN)
                if g is not None:
                    mujoco.mjv_connector(g, int(mujoco.mjtGeom.mjGEOM_ARROW), 0.0018, start, start + 0.016 * f)

    def _moving(self) -> None:
        """Everything that moves with the state (added to the scene per frame)."""
        sim, d, lay = self.sim, self.data, self.layout
        plate = d.xpos[self._plate_body]
        plate_z = float(plate[2]) + lay.plate_top
        self._bellows(plate_z, hit=not self._sea and self.end_stop_hit())
        coil = scenery.COIL_MESHES[1] if self._sea else scenery.COIL_MESHES[0]
        rgba = _GOLD if self._sea else temperature_rgba(sim.thermal_state)
        for ia, ib in zip(self._anchors, self._plate_sites, strict=True):
            a, b = d.site_xpos[ia], d.site_xpos[ib]
            self._stretched(coil, a, b, rgba)
        if self._sea:  # the series spring between its seats on the carriage and under the plate
            seat = lay.seat
            lo = d.xpos[self._motor_body] + np.array([0, 0, lay.carriage_top])
            hi = np.array([0.0, 0.0, float(plate[2]) - lay.plate_top])
            for p in (lo + [0, 0, 0.5 * seat], hi - [0, 0, 0.5 * seat]):
                self._add(mujoco.mjtGeom.mjGEOM_CYLINDER, [0.0075, 0.5 * seat, 0], p, (0.3, 0.31, 0.34, 1))
            self._stretched(scenery.COIL_MESHES[2], lo + [0, 0, seat], hi - [0, 0, seat], _STEEL)
        if self._loaded:
            w = d.xpos[self._weight_body]
            top = w + np.array([0, 0, self._weight_half])
            anchor = np.array([top[0], top[1], float(plate[2]) - lay.plate_top])
            self._line(anchor, top, 0.0007, (0.2, 0.2, 0.2, 1))

    def _decorate(self) -> None:
        """All per-frame additions to the scene (moving parts and valve states)."""
        self._moving()
        self._valves(*self.valves_open())

    # ------------------------------------------------------------------ frames

    def _scene(self) -> None:
        """The whole scene of the current state (segmentation and uncached renders)."""
        self._sync()
        self._gl.update(self.model, self.data, self.option, self._camera_id)
        self._decorate()

    def _static_view(self, key: tuple) -> tuple[np.ndarray, np.ndarray]:
        """The static parts for one (inlet, outlet, end stop) state: colour and depth, cached."""
        if key not in self._static:
            inlet, outlet, _hit = key
            self._gl.update(self.model, self.data, self._static_option, self._camera_id)
            self._valves(inlet, outlet)
            self._static[key] = self._gl.draw(depth=True)
        return self._static[key]

    def _crop(self) -> tuple[int, int, int, int]:
        """The pixel box (x0, y0, x1, y1; origin top-left) that holds the moving parts now.

        The bounding boxes of the geoms on moving bodies (the series spring lies between the
        carriage's and the plate's), and the column of the bellows and the coils (anchor
        circle plus coil radius) from the plate up to the frame, projected with the current
        camera (after ``_Offscreen.update``), plus a 2-pixel margin.
        """
        m, d = self.model, self.data
        moving = self._moving_geoms
        centres, radii = d.geom_xpos[moving], m.geom_rbound[moving]
        reach = 1.6 * self.layout.radius + 0.006
        z_plate = float(d.xpos[self._plate_body][2])
        corners = [self._box_corners(c, r) for c, r in zip(centres, radii, strict=True)]
        for z in (z_plate, self.layout.frame_z):
            corners.append(self._box_corners([0.0, 0.0, z], reach))
        xs, ys = self._project(np.concatenate(corners))
        W, H = self.width, self.height
        x0, x1 = int(max(0, np.floor(xs.min()) - 2)), int(min(W, np.ceil(xs.max()) + 2))
        y0, y1 = int(max(0, np.floor(ys.min()) - 2)), int(min(H, np.ceil(ys.max()) + 2))
        return (x0, y0, x1, y1) if x1 > x0 and y1 > y0 else (0, 0, W, H)

    _CUBE = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)], dtype=float)

    @classmethod
    def _box_corners(cls, centre, half: float) -> np.ndarray:
        return np.asarray(centre, float) + half * cls._CUBE

    def _project(self, pts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Pixel coordinates (origin top-left) of world points in the current camera."""
        cam = mujoco.mjv_averageCamera(*self._gl.scene.camera)  # the mono view between the two eyes
        fwd, up = np.asarray(cam.forward, float), np.asarray(cam.up, float)
        right = np.cross(fwd, up)
        rel = pts - np.asarray(cam.pos, float)
        depth = np.maximum(rel @ fwd, 1e-6)
        W, H = self.width, self.height
        half_h = 0.5 * (cam.frustum_top - cam.frustum_bottom)
        half_w = cam.frustum_width or half_h * W / H
        u = (rel @ right) * cam.frustum_near / depth - cam.frustum_center
        v = (rel @ up) * cam.frustum_near / depth - 0.5 * (cam.frustum_top + cam.frustum_bottom)
        return (u / half_w + 1) * 0.5 * W, (1 - v / half_h) * 0.5 * H

    def render_view(self, out: np.ndarray | None = None) -> np.ndarray:
        """The 3-D view alone, (H, W, 3) uint8 (written into ``out`` if given)."""
        self._sync()
        if not self._cache_ok:
            self._gl.update(self.model, self.data, self.option, self._camera_id)
            self._decorate()
            view = self._gl.draw()[0]
            if out is None:
                return view
            np.copyto(out, view)
            return out
        inlet, outlet = self.valves_open()
        rgb_s, depth_s = self._static_view((inlet, outlet, self.end_stop_hit()))
        self._gl.update(self.model, self.data, self._moving_option, self._camera_id)
        x0, y0, x1, y1 = box = self._crop()
        self._moving()
        rgba, depth = self._gl.draw(crop=box, rgba=True, depth=True)
        out = np.empty((self.height, self.width, 3), np.uint8) if out is None else out
        np.copyto(out, rgb_s)
        below = out[y0:y1, x0:x1]
        alpha = rgba[..., 3]
        # in front of the static parts, or a partly covered edge pixel over the background
        front = (alpha > 0) & ((depth <= depth_s[y0:y1, x0:x1]) | (depth >= 1.0))
        solid = front & (alpha == 255)
        below[solid] = rgba[..., :3][solid]
        edge = front & ~solid  # premultiplied colour over what lies behind: exact multisampled edges
        if edge.any():
            a = 255 - alpha[edge].astype(np.uint16)[:, None]
            mixed = rgba[..., :3][edge] + (a * below[edge] + 127) // 255
            below[edge] = np.minimum(mixed, 255).astype(np.uint8)
        return out

    def render(self) -> np.ndarray:
        """The current frame, (H, W [+ panel width], 3) uint8 (a new array)."""
        if self.panel is None:
            return self.render_view()
        if self.panel.height != self.height:
            raise ValueError(f"panel height {self.panel.height} differs from the view height {self.height}")
        frame = np.empty((self.height, self.width + self.panel.width, 3), np.uint8)
        self.render_view(out=frame[:, : self.width])
        self.panel.frame(out=frame[:, self.width :])
        return frame

    def _segments(self) -> tuple[np.ndarray, np.ndarray]:
        """(objid, objtype) of every pixel (-1 for the background), all parts drawn."""
        self._scene()
        scn = self._gl.scene
        scn.flags[mujoco.mjtRndFlag.mjRND_SEGMENT] = True
        scn.flags[mujoco.mjtRndFlag.mjRND_IDCOLOR] = True
        try:
            rgb = self._gl.draw()[0].astype(np.int64)
        finally:
            scn.flags[mujoco.mjtRndFlag.mjRND_SEGMENT] = False
            scn.flags[mujoco.mjtRndFlag.mjRND_IDCOLOR] = False
        seg = rgb[..., 0] + (rgb[..., 1] << 8) + (rgb[..., 2] << 16)  # segid + 1, 0 = background
        table = np.full((scn.ngeom + 1, 2), -1, dtype=np.int64)
        for i in range(scn.ngeom):
            g = scn.geoms[i]
            if g.segid >= 0:
                table[g.segid + 1] = (g.objid, g.objtype)
        ids = table[np.clip(seg, 0, scn.ngeom)]
        return ids[..., 0], ids[..., 1]

    def rig_mask(self) -> np.ndarray:
        """(H, W) bool: the view's pixels that show the rig (not the backdrop or the floor)."""
        objid, objtype = self._segments()
        backdrop = (objtype == int(mujoco.mjtObj.mjOBJ_GEOM)) & np.isin(objid, self._backdrop)
        return (objtype != -1) & ~backdrop

    def plate_mask(self) -> np.ndarray:
        """(H, W) bool: the view's pixels that show the plate (for checks of its motion)."""
        objid, objtype = self._segments()
        return (objtype == int(mujoco.mjtObj.mjOBJ_GEOM)) & (objid == self._plate_geom)
