"""Offscreen rendering of camera frames with exact ground-truth labels.

MuJoCo's renderer draws the terrain; the props are drawn outside it, all in one draw call
(``gl.draw_triangles``), where MuJoCo's renderer makes a draw call and a round of state changes per
geom: under software GL that per-geom cost, not their triangles, was most of what props cost.

The colour pass: MuJoCo draws the terrain, then the props are drawn lit the way MuJoCo lights a
geom (its lights, fog and material left set up), and colour and depth are read together. The label
pass then draws the same triangles through the same transform unlit in their class colours, passing
only where the depth buffer holds their very depth: the fragments the colour image shows. Prop
pixels take their geom's class; terrain pixels are back-projected with the depth into the world and
read the class raster; pixels hitting nothing (or beyond the far plane) are sky. Without RGB
(``rgb=False``), MuJoCo draws the terrain unlit and the label pass the props into the same depth
buffer, giving labels and depth at once. With the sun's shadow pass on (``shadows="realtime"``),
MuJoCo needs the props as shadow casters and draws them in the colour pass; the label pass then
compares its depth with the colour pass's to within ``SAME_DEPTH`` (the same triangles through two
transforms round differently).

Under software GL the cost is triangles and draw calls, so only what the camera can see is drawn:
geoms outside its frustum (widened for the shadows of trees) are left out, and each terrain tile is
drawn at the coarsest level of detail whose vertical error projects to at most ``LOD_MAX_ERROR_PX``
pixels; every prop at the coarsest of its drawing meshes (``mjcf``) whose distance from the true
surface projects to at most that. Labels stay exact for the image drawn: every pass draws the same
levels and labels are read where the drawn surface is.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from offroad_sim.classes import SKY
from offroad_sim.geometry import CameraSpec
from offroad_sim.sim.gl import (
    Lighting,
    TriangleBuffer,
    View,
    draw_triangles,
    mujoco,
    reverse_z_in_use,
    shared_context,
)
from offroad_sim.sim.mjcf import GROUP_HIDDEN, GROUP_PROPS, GROUP_TERRAIN, GROUP_VEHICLE, BuiltModel
from offroad_sim.world.types import World, kinds_from_mask

MIN_PIXEL_RADIUS = 0.5  # geoms whose bounding sphere projects smaller than this are left out [px]
LOD_MAX_ERROR_PX = 0.5  # a tile's level of detail may move its surface by at most this on screen [px]
SKY_BINS = 512  # resolution of the skybox colour table over the ray's world z in [-1, 1]
SAME_DEPTH = 4.0 / (1 << 24)  # z-buffer values this close belong to the same surface (24-bit depth)
PROP_MARK = 255  # blue channel of the label pass's props (MuJoCo's id colours of terrain tiles keep it 0)
_MESH_TYPE = int(mujoco.mjtGeom.mjGEOM_MESH)  # a plain int: fast
_GEOM_OBJ = int(mujoco.mjtObj.mjOBJ_GEOM)
_FRONT_GROUPS = (GROUP_TERRAIN, GROUP_PROPS)  # not the ego vehicle
_CHASE_GROUPS = (GROUP_TERRAIN, GROUP_PROPS, GROUP_VEHICLE)


@dataclass(frozen=True)
class Frame:
    """One forward-camera frame.

    Attributes:
        rgb: (H, W, 3) uint8.
        depth: (H, W) float32 planar depth [m], or None; pixels that hit nothing hold the far distance.
        labels: (H, W) uint8 class ids, or None.
        confounder_mask: (H, W) uint8 confounder bits of the ground under each pixel, or None.
    """

    rgb: np.ndarray
    depth: np.ndarray | None
    labels: np.ndarray | None
    confounder_mask: np.ndarray | None

    @property
    def confounders_in_view(self) -> list[str]:
        """Confounder kinds visible in the frame (ground-truth)."""
        if self.confounder_mask is None:
            return []
        return kinds_from_mask(int(np.bitwise_or.reduce(self.confounder_mask, axis=None)))


class FrameRenderer:
    """Renders the forward camera (RGB, depth, labels) and the chase camera of a built world."""

    def __init__(
        self, built: BuiltModel, world: World, camera: CameraSpec, *, cull: bool = True, lod: bool = True
    ) -> None:
        model = built.model
        self._built, self._world, self._camera, self._cull, self._lod = built, world, camera, cull, lod
        self._model = model
        self._ctx = shared_context()
        self._con = mujoco.MjrContext(model, mujoco.mjtFontScale.mjFONTSCALE_50)
        mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN, self._con)
        self._scene = mujoco.MjvScene(model, maxgeom=model.ngeom + 64)
        self._scene.flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = 0
        self._scene.flags[mujoco.mjtRndFlag.mjRND_FOG] = 1
        self._opt_front, self._opt_chase = mujoco.MjvOption(), mujoco.MjvOption()
        for opt, groups in (
            (self._opt_front, _FRONT_GROUPS),
            (self._opt_chase, _CHASE_GROUPS),
        ):
            opt.geomgroup[:] = [int(g in groups) for g in range(len(opt.geomgroup))]
        self._pert = mujoco.MjvPerturb()
        self._cam = mujoco.MjvCamera()
        self._cam.type = mujoco.mjtCamera.mjCAMERA_FIXED
        w, h = camera.width, camera.height
        self._rgb = np.zeros((h, w, 3), dtype=np.uint8)
        self._seg = np.zeros((h, w, 3), dtype=np.uint8)
        self._zbuf = np.zeros((h, w), dtype=np.float32)
        self._zseg = np.zeros((h, w), dtype=np.float32)
        self._near = model.vis.map.znear * model.stat.extent
        self._far = model.vis.map.zfar * model.stat.extent
        rays = camera.rays_camera * np.array([1.0, -1.0, -1.0])  # MuJoCo camera frame: y up, looks -z
        self._rays_flat = np.ascontiguousarray(rays.reshape(-1, 3).T)  # (3, H * W)
        self._ray_inv_norm = 1.0 / np.linalg.norm(self._rays_flat, axis=0)
        # Static geoms: centres and bounding radii for culling; trees also get their shadow's disc.
        cull_ids = built.cullable
        self._cull_centres = model.geom_pos[cull_ids].copy()
        self._cull_radii = model.geom_rbound[cull_ids].copy()
        self._shadow_centres, self._shadow_radii, self._shadow_index = _shadow_discs(built, world)
        self._tan_h = math.tan(math.radians(camera.fovx_deg) / 2)
        self._tan_v = math.tan(math.radians(camera.fovy_deg) / 2)
        # Every point of the view frustum lies within this of the camera [m]: only geoms within it
        # (plus their radius) can be seen, so culling tests those of the grid cells around it.
        self._reach = self._far * math.sqrt(1 + self._tan_h**2 + self._tan_v**2)
        self._cull_grid = _Grid(self._cull_centres, self._cull_radii)
        self._shadow_grid = _Grid(self._shadow_centres, self._shadow_radii)
        self._sky_table: np.ndarray | None = None  # made on the first frame (see _make_sky_table)
        self._props, vertices = _PropMeshes.of(built)
        self._prop_buffer = TriangleBuffer(*vertices)  # on the shared context, current now
        # With the sun's shadow pass on, MuJoCo must draw the props (its shadow casters) itself.
        self._props_cast_shadows = bool(model.vis.quality.shadowsize > 0 and model.light_castshadow.any())
        self._reverse_z: bool | None = None  # MuJoCo's depth mapping, read after its first render
        self._frame_view: View | None = None  # this frame's camera for draw_triangles (see _view)

    def close(self) -> None:
        """Frees this renderer's MuJoCo render context (also done when garbage-collected); the
        process's shared GL context stays for the next renderer."""
        if self._ctx is not None:
            self._ctx.make_current()
            self._con.free()
            self._prop_buffer.free()
            self._ctx = None

    def _make_current(self) -> None:
        """Makes the shared GL context current with this renderer's offscreen framebuffer bound
        (another renderer on the same context may have bound its own)."""
        self._ctx.make_current()
        mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN, self._con)

    def __del__(self) -> None:
        # No module globals here (contextlib and the like): at interpreter exit they may be None.
        try:  # noqa: SIM105
            self.close()
        except Exception:  # interpreter shutdown: GL may already be gone
            pass

    def _visible(
        self, centres: np.ndarray, radii: np.ndarray, pos: np.ndarray, rot: np.ndarray
    ) -> np.ndarray:
        p = (centres - pos) @ rot  # camera frame: x right, y up, z backwards
        fwd = -p[:, 2]
        kh, kv = math.sqrt(1 + self._tan_h**2), math.sqrt(1 + self._tan_v**2)
        return (
            (radii * self._camera.focal_px >= MIN_PIXEL_RADIUS * np.maximum(fwd, 1e-6))  # not sub-pixel
            & (fwd > -radii)
            & (fwd < self._far + radii)
            & (np.abs(p[:, 0]) - self._tan_h * fwd < radii * kh)
            & (np.abs(p[:, 1]) - self._tan_v * fwd < radii * kv)
        )

    def _tile_levels(self, pos: np.ndarray, focal_px: float, tiles: np.ndarray) -> np.ndarray:
        """Level of detail of each of ``tiles`` (tile indices): the coarsest whose error projects
        to at most ``LOD_MAX_ERROR_PX`` from ``pos`` (distance to the tile's bounding box)."""
        box = self._built.tile_box[tiles]
        gap = np.maximum(np.maximum(box[:, :3] - pos, pos - box[:, 3:]), 0.0)
        dist = np.maximum(np.linalg.norm(gap, axis=1), 1e-3)
        ok = self._built.tile_lod_error_m[tiles] * focal_px <= LOD_MAX_ERROR_PX * dist[:, None]
        return np.where(ok, np.arange(ok.shape[1]), 0).max(axis=1)

    def _set_groups(self, pos: np.ndarray, rot: np.ndarray, *, props_in_scene: bool = True) -> np.ndarray:
        """Hides the geoms outside the frustum (when culling is on) in ``model.geom_group``, and
        every prop unless ``props_in_scene``; returns the rows (of ``_PropMeshes``) of the props
        that are to be drawn. Only the geoms of the grid cells within the frustum's reach are
        tested, so the cost does not grow with the world."""
        built = self._built
        groups = built.base_group.copy()
        if self._cull:
            near = self._cull_grid.near(pos, self._reach)
            seen = near[self._visible(self._cull_centres[near], self._cull_radii[near], pos, rot)]
            if len(self._shadow_index):
                near = self._shadow_grid.near(pos, self._reach)
                shade = self._visible(self._shadow_centres[near], self._shadow_radii[near], pos, rot)
                seen = np.concatenate([seen, self._shadow_index[near[shade]]])
            groups[built.cullable] = GROUP_HIDDEN
            groups[built.cullable[seen]] = built.base_group[built.cullable[seen]]
        geoms = self._props.geom
        rows = np.flatnonzero(groups[geoms] == GROUP_PROPS)
        if not props_in_scene:
            groups[geoms[rows]] = GROUP_HIDDEN
        self._model.geom_group[:] = groups
        return rows

    def _scene_ids(self) -> np.ndarray:
        """(ngeom, 2) per geom in the scene: the model geom id clipped to a valid index (for
        lookups masked by column 1), and the id or -1 for what is no model geom (such as decor);
        read once a frame (each field read is a Python call)."""
        scn = self._scene
        n = scn.ngeom
        raw = np.fromiter((k for g in scn.geoms[:n] for k in (g.objtype, g.objid)), np.int64, 2 * n)
        raw = raw.reshape(n, 2)
        geom = np.where(raw[:, 0] == _GEOM_OBJ, raw[:, 1], -1)
        return np.stack([np.clip(geom, 0, self._model.ngeom - 1), geom], axis=1)

    def _apply_tile_lod(self, pos: np.ndarray, focal_px: float, ids: np.ndarray) -> None:
        """Points each terrain tile in the scene at its level-of-detail heightfield (when on);
        ``ids`` from ``_scene_ids``."""
        if not self._lod:
            return
        tile = np.where(ids[:, 1] >= 0, self._built.tile_of_geom[ids[:, 0]], -1)
        at = np.flatnonzero(tile >= 0)
        levels = self._tile_levels(pos, focal_px, tile[at])
        geoms, lods = self._scene.geoms, self._built.tile_lod
        for i, t, level in zip(at.tolist(), tile[at].tolist(), levels.tolist(), strict=True):
            if level:
                geoms[i].dataid = int(lods[t, level])

    def _prop_levels(self, pos: np.ndarray, focal_px: float, rows: np.ndarray) -> np.ndarray:
        """Level of each prop of ``rows``: the coarsest mesh whose distance from the true surface
        projects to at most ``LOD_MAX_ERROR_PX`` from ``pos`` (from the nearest point of its
        bounding sphere); the finest when levels of detail are off."""
        if not self._lod:
            return np.zeros(len(rows), dtype=np.int64)
        props = self._props
        dist = np.linalg.norm(props.centre[rows] - pos, axis=1) - props.radius[rows]
        passing = (props.error_m[rows] * (focal_px / LOD_MAX_ERROR_PX) <= dist[:, None]).sum(axis=1)
        return np.maximum(passing - 1, 0)  # errors grow with the level: those that pass come first

    def _swap_props(self, ids: np.ndarray, rows: np.ndarray, levels: np.ndarray) -> None:
        """Draws each prop in the scene as its mesh at its level (``levels`` of the props of
        ``rows`` of ``_PropMeshes``; the finest for others), scaled to the geom in its frame;
        ``ids`` from ``_scene_ids``."""
        props = self._props
        level_of_row = np.zeros(len(props.geom), dtype=np.int64)
        level_of_row[rows] = levels
        row = np.where(ids[:, 1] >= 0, props.row[ids[:, 0]], -1)
        at = np.flatnonzero(row >= 0)
        row = row[at]
        dataid = 2 * props.mesh[row, level_of_row[row]]  # a mesh's display list (2 id + 1: its hull)
        geoms = self._scene.geoms
        for i, d, r in zip(at.tolist(), dataid.tolist(), row.tolist(), strict=True):
            g = geoms[i]
            g.type = _MESH_TYPE
            g.dataid = d
            g.mat[:] = props.mat32[r]

    def _update_scene(self, data: mujoco.MjData, opt: mujoco.MjvOption) -> mujoco.MjvScene:
        mujoco.mjv_updateScene(
            self._model, data, opt, self._pert, self._cam, mujoco.mjtCatBit.mjCAT_ALL, self._scene
        )
        return self._scene

    def _colour(
        self, viewport: mujoco.MjrRect, zbuf: np.ndarray, rot: np.ndarray, props: np.ndarray | None
    ) -> np.ndarray:
        """Renders the scene in colour, then the props' triangles ``props`` (lit, as MuJoCo lights
        them) when given; returns (H, W, 3) uint8 RGB and reads the z-buffer into ``zbuf``.

        MuJoCo draws its skybox as a sphere inside the far plane, which would hide terrain beyond
        it (and costs a full-screen pass), so the scene is drawn without it and pixels that hit
        nothing (z-buffer at 1) take the skybox's colour for their ray from ``_sky_table``.
        """
        scn = self._scene
        sky_flag = mujoco.mjtRndFlag.mjRND_SKYBOX
        scn.flags[sky_flag] = 0
        try:
            mujoco.mjr_render(viewport, scn, self._con)
        finally:
            scn.flags[sky_flag] = 1
        if props is not None:
            lighting = Lighting(lights=scn.nlight, fog=bool(scn.flags[mujoco.mjtRndFlag.mjRND_FOG]))
            draw_triangles(self._prop_buffer, props, self._view(viewport), lighting=lighting)
        mujoco.mjr_readPixels(self._rgb, zbuf, viewport, self._con)
        empty = np.flatnonzero(np.flipud(zbuf).reshape(-1) >= 1.0)
        image = np.flipud(self._rgb).copy()
        if len(empty):
            image.reshape(-1, 3)[empty] = self._sky_table[self._sky_bin(rot, empty)]
        return image

    def _sky_bin(self, rot: np.ndarray, pixels: np.ndarray) -> np.ndarray:
        """Sky-table bin of the world z of the view rays through ``pixels`` (flat indices)."""
        dz = (rot[2] @ self._rays_flat[:, pixels]) * self._ray_inv_norm[pixels]
        return np.clip(((dz + 1.0) * (SKY_BINS / 2)).astype(np.int64), 0, SKY_BINS - 1)

    def _make_sky_table(self, data: mujoco.MjData) -> np.ndarray:
        """(SKY_BINS, 3) uint8: MuJoCo's skybox colour by the world z of the view ray (a gradient
        skybox depends on nothing else), sampled from sky-only renders of the forward camera
        pitched from -75 to +75 degrees."""
        model, cam_id, scn = self._model, self._built.front_camera, self._scene
        scratch = mujoco.MjData(model)
        scratch.qpos[:] = data.qpos
        quat0 = model.cam_quat[cam_id].copy()
        w, h = self._camera.width, self._camera.height
        viewport = mujoco.MjrRect(0, 0, w, h)
        sums, counts = np.zeros((SKY_BINS, 3)), np.zeros(SKY_BINS)
        pixels = np.arange(w * h)
        self._cam.fixedcamid = cam_id
        try:
            for pitch in np.radians(np.arange(-75.0, 76.0, 25.0)):
                tilt = np.array([math.cos(pitch / 2), math.sin(pitch / 2), 0.0, 0.0])  # about camera x
                mujoco.mju_mulQuat(model.cam_quat[cam_id], quat0, tilt)
                mujoco.mj_kinematics(model, scratch)
                mujoco.mj_camlight(model, scratch)
                self._update_scene(scratch, self._opt_front)
                scn.ngeom = 0
                mujoco.mjr_render(viewport, scn, self._con)
                mujoco.mjr_readPixels(self._rgb, None, viewport, self._con)
                bins = self._sky_bin(scratch.cam_xmat[cam_id].reshape(3, 3), pixels)
                np.add.at(sums, bins, np.flipud(self._rgb).reshape(-1, 3))
                counts += np.bincount(bins, minlength=SKY_BINS)
        finally:
            model.cam_quat[cam_id] = quat0
        seen = np.flatnonzero(counts)
        table = np.stack(
            [np.interp(np.arange(SKY_BINS), seen, sums[seen, k] / counts[seen]) for k in range(3)], axis=1
        )
        return np.rint(table).astype(np.uint8)

    def _terrain_pass(self, viewport: mujoco.MjrRect) -> None:
        """Draws the scene (the terrain tiles alone) unlit in id colours, for its depth."""
        scn = self._scene
        flags = mujoco.mjtRndFlag
        saved = {
            f: scn.flags[f]
            for f in (flags.mjRND_SEGMENT, flags.mjRND_IDCOLOR, flags.mjRND_SHADOW, flags.mjRND_SKYBOX)
        }
        scn.flags[flags.mjRND_SEGMENT] = 1
        scn.flags[flags.mjRND_IDCOLOR] = 1
        scn.flags[flags.mjRND_SHADOW] = 0
        scn.flags[flags.mjRND_SKYBOX] = 0
        try:
            mujoco.mjr_render(viewport, scn, self._con)
        finally:
            for f, v in saved.items():
                scn.flags[f] = v

    def _view(self, viewport: mujoco.MjrRect) -> View:
        """The scene's camera as MuJoCo's renderer sets it up, for drawing outside it (computed
        once a frame); binds the offscreen framebuffer (draw and read) as ``mjr_setBuffer`` does."""
        mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN, self._con)
        if self._frame_view is not None:  # the scene's camera has not moved since
            return self._frame_view
        if self._reverse_z is None:
            self._reverse_z = reverse_z_in_use()  # MuJoCo has rendered on this context by now
        cam = mujoco.mjv_averageCamera(self._scene.camera[0], self._scene.camera[1])
        half = 0.5 * viewport.width / viewport.height * (cam.frustum_top - cam.frustum_bottom)
        frustum = (
            cam.frustum_center - half,
            cam.frustum_center + half,
            cam.frustum_bottom,
            cam.frustum_top,
            cam.frustum_near,
            cam.frustum_far,
        )
        self._frame_view = View((viewport.width, viewport.height), frustum, _look_at(cam), self._reverse_z)
        return self._frame_view

    def _label_pass(
        self,
        viewport: mujoco.MjrRect,
        props: np.ndarray,
        zbuf: np.ndarray | None,
        *,
        clear: bool = False,
        depth_equal: bool = False,
    ) -> np.ndarray:
        """Draws the props' triangles ``props`` unlit in their label colours (see ``draw_triangles`` for ``clear`` and
        ``depth_equal``) and reads the pass back; returns (H, W) uint8 class of the prop drawn at
        each pixel (SKY where none) and reads the depth into ``zbuf`` if given."""
        view = self._view(viewport)
        wipe = "all" if clear else "colour" if depth_equal else "none"  # depth_equal: the depth stays
        draw_triangles(self._prop_buffer, props, view, clear=wipe, depth_equal=depth_equal)
        mujoco.mjr_readPixels(self._seg, zbuf, viewport, self._con)
        seg = np.flipud(self._seg)
        return np.where(seg[..., 2] == PROP_MARK, seg[..., 0], SKY)

    def _props_over_ground(self, is_prop: np.ndarray, seg: np.ndarray) -> np.ndarray:
        """(H, W) uint8: the prop class of ``seg`` where ``is_prop``, else 255 (terrain, classed
        later from the depth) where the z-buffer holds a surface, else SKY."""
        return np.where(is_prop, seg, np.where(np.flipud(self._zbuf < 1.0), 255, SKY)).astype(np.uint8)

    def render_front(
        self, data: mujoco.MjData, *, rgb: bool = True, depth: bool = True, labels: bool = True
    ) -> Frame:
        """Renders the forward camera; ``labels`` needs depth and implies it. Without ``rgb``, the
        frame's ``rgb`` is None and one segmentation pass gives depth and labels."""
        if not (rgb or depth or labels):
            raise ValueError("render_front: nothing to render (rgb, depth and labels are all off)")
        self._make_current()
        if rgb and self._sky_table is None:  # only colour frames need the sky (labels-only: never)
            self._sky_table = self._make_sky_table(data)
        cam_id = self._built.front_camera
        pos, rot = data.cam_xpos[cam_id].copy(), data.cam_xmat[cam_id].reshape(3, 3).copy()
        # MuJoCo draws the props only where its shadow pass needs them as casters.
        mujoco_props = rgb and self._props_cast_shadows
        rows = self._set_groups(pos, rot, props_in_scene=mujoco_props)
        levels = self._prop_levels(pos, self._camera.focal_px, rows)
        props = self._props.triangles(rows, levels)
        self._cam.fixedcamid = cam_id
        viewport = mujoco.MjrRect(0, 0, self._camera.width, self._camera.height)
        want_depth = depth or labels
        try:
            self._update_scene(data, self._opt_front)
            self._frame_view = None  # a new camera: _view computes it once for this frame
            ids = self._scene_ids()
            self._apply_tile_lod(pos, self._camera.focal_px, ids)
            image = out = None
            if rgb:
                if mujoco_props:
                    self._swap_props(ids, rows, levels)
                image = self._colour(viewport, self._zbuf, rot, None if mujoco_props else props)
                if labels and mujoco_props:
                    # The same triangles through another transform: the nearest within rounding.
                    seg = self._label_pass(viewport, props, self._zseg, clear=True)
                    nearest = np.flipud(self._zseg <= self._zbuf + SAME_DEPTH) & (seg != SKY)
                    out = self._props_over_ground(nearest, seg)
                elif labels:  # the very fragments the colour pass kept
                    seg = self._label_pass(viewport, props, None, depth_equal=True)
                    out = self._props_over_ground(seg != SKY, seg)
            else:  # labels and depth in one go: terrain by MuJoCo, props by the label pass
                self._terrain_pass(viewport)
                seg = self._label_pass(viewport, props, self._zbuf)
                if labels:
                    out = self._props_over_ground(seg != SKY, seg)
        finally:
            self._model.geom_group[:] = self._built.base_group
        if not want_depth:
            return Frame(image, None, None, None)
        z = np.flipud(self._zbuf)
        dist = (self._near / (1.0 - z * (1.0 - self._near / self._far))).astype(np.float32)
        if not labels:
            return Frame(image, dist, None, None)
        terrain = out == 255
        # Back-projection of every pixel (cheaper than gathering the terrain ones first).
        ground = (rot[:2] @ self._rays_flat) * dist.reshape(-1) + pos[:2, None]
        r, c = self._world.raster_index(ground[0], ground[1])
        shape = out.shape
        out = np.where(terrain, self._world.classes[r, c].reshape(shape), out)
        conf = np.where(terrain, self._world.confounder_mask[r, c].reshape(shape), 0).astype(np.uint8)
        return Frame(image, dist, out, conf)

    def render_chase(self, data: mujoco.MjData, width: int, height: int) -> np.ndarray:
        """Renders the chase camera (RGB uint8, height x width) with every geom drawn."""
        self._make_current()
        cam_id = self._built.chase_camera
        self._cam.fixedcamid = cam_id
        focal = (height / 2) / math.tan(math.radians(self._model.cam_fovy[cam_id]) / 2)
        self._update_scene(data, self._opt_chase)
        pos, ids = data.cam_xpos[cam_id].copy(), self._scene_ids()
        self._apply_tile_lod(pos, focal, ids)
        rows = self._props.row[ids[ids[:, 1] >= 0, 0]]
        rows = rows[rows >= 0]
        self._swap_props(ids, rows, self._prop_levels(pos, focal, rows))
        viewport = mujoco.MjrRect(0, 0, width, height)
        mujoco.mjr_render(viewport, self._scene, self._con)
        out = np.zeros((height, width, 3), dtype=np.uint8)
        mujoco.mjr_readPixels(out, None, viewport, self._con)
        return np.flipud(out).copy()


class _Grid:
    """Points (x, y) of spheres bucketed into square cells, to find those that may lie within a
    distance of a position without testing all of them."""

    CELL_M = 16.0

    def __init__(self, centres: np.ndarray, radii: np.ndarray) -> None:
        xy = centres[:, :2] if len(centres) else np.zeros((0, 2))
        self._origin = xy.min(axis=0) if len(xy) else np.zeros(2)
        cell = np.floor((xy - self._origin) / self.CELL_M).astype(np.int64)
        self._shape = (cell.max(axis=0) + 1) if len(cell) else np.zeros(2, dtype=np.int64)
        key = cell[:, 1] * self._shape[0] + cell[:, 0]  # row-major: a row of cells is contiguous
        self._order = np.argsort(key, kind="stable")
        self._start = np.searchsorted(key[self._order], np.arange(int(np.prod(self._shape)) + 1))
        self._max_radius = float(radii.max()) if len(radii) else 0.0

    def near(self, pos: np.ndarray, reach: float) -> np.ndarray:
        """Indices (in cell order) of every sphere that may come within ``reach`` of ``pos`` (a
        superset: all spheres of the cells that the square of side 2 (reach + largest radius)
        around it touches)."""
        nx, ny = (int(v) for v in self._shape)
        if not nx:
            return np.zeros(0, dtype=np.int64)
        r = reach + self._max_radius
        lo = np.floor((pos[:2] - r - self._origin) / self.CELL_M).astype(np.int64)
        hi = np.floor((pos[:2] + r - self._origin) / self.CELL_M).astype(np.int64)
        x0, x1 = max(int(lo[0]), 0), min(int(hi[0]), nx - 1)
        y0, y1 = max(int(lo[1]), 0), min(int(hi[1]), ny - 1)
        if x0 > x1 or y0 > y1:
            return np.zeros(0, dtype=np.int64)
        rows = [
            self._order[self._start[y * nx + x0] : self._start[y * nx + x1 + 1]] for y in range(y0, y1 + 1)
        ]
        return np.concatenate(rows)


@dataclass(frozen=True)
class _PropMeshes:
    """Every prop geom with its drawing meshes, one row each: for the levels of detail and for
    drawing the props outside MuJoCo's renderer from one buffer of every prop at every level.

    Attributes:
        geom: (n,) geom id of each row; row: (ngeom,) each geom's row, -1 for geoms not props.
        centre: (n, 3) bounding-sphere centres [m]; radius: (n,) bounding radii [m].
        error_m: (n, levels) largest distance of each level from the geom's true surface [m]
            (inf where there is no such level).
        mesh: (n, levels) mesh id of each level, -1 where none.
        mat32: (n, 3, 3) float32 rotation times the mesh's scale (columns: the scaled axes), as
            ``mjvGeom.mat`` takes it.
        face: (M, 3) uint32 triangles of the buffer's vertices (``vertices``), each prop and level
            a block of them; face_start, face_count: (n, levels) where each block starts, its size.
    """

    geom: np.ndarray
    row: np.ndarray
    centre: np.ndarray
    radius: np.ndarray
    error_m: np.ndarray
    mesh: np.ndarray
    mat32: np.ndarray
    face: np.ndarray
    face_start: np.ndarray
    face_count: np.ndarray

    @classmethod
    def of(cls, built: BuiltModel) -> tuple[_PropMeshes, tuple[np.ndarray, ...]]:
        """The props of ``built`` and the vertices of every prop at every level for a
        ``TriangleBuffer``: world positions and normals as MuJoCo draws them (the scene's float32
        frame and position applied to its mesh vertices; normals through the inverse scale),
        8-bit colours and label colours (class, 0, PROP_MARK, 255)."""
        model = built.model
        ids = np.flatnonzero(built.prop_lod_mesh[:, 0] >= 0)
        classes = built.geom_class[ids]
        if len(ids) and (classes.min() <= SKY or classes.max() >= PROP_MARK):
            raise ValueError(
                f"prop classes must lie in {SKY + 1}..{PROP_MARK - 1}, got {sorted(set(classes))}"
            )
        rot = np.zeros((len(ids), 9))
        for k, quat in enumerate(model.geom_quat[ids]):  # static world-body geoms: their own frame
            mujoco.mju_quat2Mat(rot[k], quat)
        rot = rot.reshape(-1, 3, 3)
        scale = built.prop_lod_scale[ids]
        mat32 = (rot * scale[:, None, :]).astype(np.float32)
        normal_mat = rot / scale[:, None, :]
        pos32 = model.geom_pos[ids].astype(np.float32)  # as mjv_updateScene stores it
        rgba = np.rint(model.geom_rgba[ids] * 255).astype(np.uint8)  # mjcf keeps them 8-bit
        code = np.zeros((len(ids), 4), dtype=np.uint8)
        code[:, 0], code[:, 2], code[:, 3] = classes, PROP_MARK, 255
        mesh = built.prop_lod_mesh[ids]
        face_start = np.zeros(mesh.shape, dtype=np.int64)
        face_count = np.zeros(mesh.shape, dtype=np.int64)
        blocks: list[list[np.ndarray]] = [[], [], [], [], []]  # vert, normal, rgba, code, face
        nvert = nface = 0
        for mid in np.unique(mesh[mesh >= 0]).tolist():
            r, level = np.nonzero(mesh == mid)
            vadr, k = model.mesh_vertadr[mid], model.mesh_vertnum[mid]
            nadr, fadr, f = model.mesh_normaladr[mid], model.mesh_faceadr[mid], model.mesh_facenum[mid]
            face = model.mesh_face[fadr : fadr + f]
            if not np.array_equal(model.mesh_facenormal[fadr : fadr + f], face):
                raise RuntimeError(f"mesh {mid}: normals not one per vertex, as mjcf makes the prop meshes")
            unit = model.mesh_vert[vadr : vadr + k].astype(np.float64)
            unit_normal = model.mesh_normal[nadr : nadr + k].astype(np.float64)
            world = np.einsum("gij,kj->gki", mat32[r].astype(np.float64), unit) + pos32[r, None, :]
            blocks[0].append(world.reshape(-1, 3))
            blocks[1].append(np.einsum("gij,kj->gki", normal_mat[r], unit_normal).reshape(-1, 3))
            blocks[2].append(np.repeat(rgba[r], k, axis=0))
            blocks[3].append(np.repeat(code[r], k, axis=0))
            blocks[4].append((face[None] + (nvert + k * np.arange(len(r)))[:, None, None]).reshape(-1, 3))
            face_start[r, level] = nface + f * np.arange(len(r))
            face_count[r, level] = f
            nvert += k * len(r)
            nface += f * len(r)
        widths = (3, 3, 4, 4, 3)
        kinds = (np.float32, np.float32, np.uint8, np.uint8, np.uint32)
        vert, normal, colour, label, face = (
            np.concatenate(b).astype(t) if b else np.zeros((0, w), t)
            for b, w, t in zip(blocks, widths, kinds, strict=True)
        )
        row = np.full(model.ngeom, -1, dtype=np.int64)
        row[ids] = np.arange(len(ids))
        props = cls(
            geom=ids,
            row=row,
            centre=model.geom_pos[ids].copy(),
            radius=model.geom_rbound[ids].copy(),
            error_m=built.prop_lod_error_m[ids],
            mesh=mesh,
            mat32=mat32,
            face=face,
            face_start=face_start,
            face_count=face_count,
        )
        return props, (vert, normal, colour, label)

    def triangles(self, rows: np.ndarray, levels: np.ndarray) -> np.ndarray:
        """(m, 3) uint32 triangles of the buffer that draw the props of ``rows`` at ``levels``."""
        start, count = self.face_start[rows, levels], self.face_count[rows, levels]
        ends = np.cumsum(count)
        index = np.repeat(start - ends + count, count) + np.arange(int(ends[-1]) if len(ends) else 0)
        return self.face[index]


def _look_at(cam: mujoco.MjvGLCamera) -> np.ndarray:
    """(16,) float32 column-major world-to-camera matrix of an OpenGL camera, as MuJoCo's renderer
    computes it (its ``mjr_lookAt``)."""
    f = [float(v) for v in cam.forward]
    up = [float(v) for v in cam.up]
    eye = [float(v) for v in cam.pos]

    def unit(v: list[float]) -> list[float]:
        n = math.sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2])
        return [v[0] / n, v[1] / n, v[2] / n]

    def cross(a: list[float], b: list[float]) -> list[float]:
        return [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]

    f = unit(f)
    s = unit(cross(f, up))
    u = unit(cross(s, f))
    dot = lambda a, b: a[0] * b[0] + a[1] * b[1] + a[2] * b[2]  # noqa: E731
    return np.array(
        [s[0], u[0], -f[0], 0.0, s[1], u[1], -f[1], 0.0, s[2], u[2], -f[2], 0.0]
        + [-dot(s, eye), -dot(u, eye), dot(f, eye), 1.0],
        dtype=np.float32,
    )


def _shadow_discs(built: BuiltModel, world: World) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """For tree geoms: centre and radius of their shadow on the ground, and their index in ``cullable``."""
    if not len(built.tree_geoms):
        return np.zeros((0, 3)), np.zeros(0), np.zeros(0, dtype=np.int64)
    model = built.model
    dx, dy, dz = world.sun_dir
    index = np.searchsorted(built.cullable, built.tree_geoms)  # cullable ids are sorted
    pos = model.geom_pos[built.tree_geoms]
    ground = world.height_at(pos[:, 0], pos[:, 1])
    t = (pos[:, 2] - ground) / max(-dz, 1e-3)
    centres = np.stack([pos[:, 0] + dx * t, pos[:, 1] + dy * t, ground], axis=1)
    radii = model.geom_rbound[built.tree_geoms] / max(-dz, 0.2)
    return centres, radii, index
