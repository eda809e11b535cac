"""Offscreen rendering of camera frames with exact ground-truth labels.

One RGB pass (with the sun's shadow pass) reads colour and depth together. A segmentation pass of
the props alone then gives the prop under every pixel, with its depth: a pixel shows that prop
where its depth equals the colour pass's (same geometry, same rasterisation), else terrain or sky.
Prop pixels take their geom's class; terrain pixels are back-projected with the depth into the
world and read the class raster; pixels hitting nothing (or beyond the far plane) are sky. Without
RGB (``rgb=False``), one segmentation pass of terrain and props gives labels and depth at once.

Under software GL the cost is the terrain's triangles, so only what the camera can see is drawn:
geoms outside its frustum (widened for the shadows of trees) are left out, and each terrain tile is
drawn at the coarsest level of detail whose vertical error projects to at most ``LOD_MAX_ERROR_PX``
pixels. Labels stay exact for the image drawn: they are read where the drawn surface is.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from offroad_sim.classes import SKY
from offroad_sim.geometry import CameraSpec
from offroad_sim.sim.gl import mujoco, shared_context
from offroad_sim.sim.mjcf import GROUP_HIDDEN, GROUP_PROPS, GROUP_TERRAIN, GROUP_VEHICLE, TERRAIN, BuiltModel
from offroad_sim.world.types import World, kinds_from_mask

MIN_PIXEL_RADIUS = 0.5  # geoms whose bounding sphere projects smaller than this are left out [px]
LOD_MAX_ERROR_PX = 0.5  # a tile's level of detail may move its surface by at most this on screen [px]
SKY_BINS = 512  # resolution of the skybox colour table over the ray's world z in [-1, 1]
SAME_DEPTH = 4.0 / (1 << 24)  # z-buffer values this close belong to the same surface (24-bit depth)
_FRONT_GROUPS = (GROUP_TERRAIN, GROUP_PROPS)  # not the ego vehicle
_PROP_GROUPS = (GROUP_PROPS,)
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
        self._opt_front, self._opt_props, self._opt_chase = (
            mujoco.MjvOption(),
            mujoco.MjvOption(),
            mujoco.MjvOption(),
        )
        for opt, groups in (
            (self._opt_front, _FRONT_GROUPS),
            (self._opt_props, _PROP_GROUPS),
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
        self._class_lut = np.where(
            built.geom_class == TERRAIN, 255, np.maximum(built.geom_class, SKY)
        ).astype(np.uint8)
        # Static geoms: centres and bounding radii for culling; trees also get their shadow's disc.
        cull_ids = built.cullable
        self._cull_centres = model.geom_pos[cull_ids].copy()
        self._cull_radii = model.geom_rbound[cull_ids].copy()
        self._shadow_centres, self._shadow_radii, self._shadow_index = _shadow_discs(built, world)
        self._tan_h = math.tan(math.radians(camera.fovx_deg) / 2)
        self._tan_v = math.tan(math.radians(camera.fovy_deg) / 2)
        self._sky_table: np.ndarray | None = None  # made on the first frame (see _make_sky_table)

    def close(self) -> None:
        """Frees this renderer's MuJoCo render context (also done when garbage-collected); the
        process's shared GL context stays for the next renderer."""
        if self._ctx is not None:
            self._ctx.make_current()
            self._con.free()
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

    def _tile_levels(self, pos: np.ndarray, focal_px: float) -> np.ndarray:
        """(ntiles,) level of detail per tile: the coarsest whose error projects to at most
        ``LOD_MAX_ERROR_PX`` from ``pos`` (distance to the tile's bounding box)."""
        box = self._built.tile_box
        gap = np.maximum(np.maximum(box[:, :3] - pos, pos - box[:, 3:]), 0.0)
        dist = np.maximum(np.linalg.norm(gap, axis=1), 1e-3)
        ok = self._built.tile_lod_error_m * focal_px <= LOD_MAX_ERROR_PX * dist[:, None]
        return np.where(ok, np.arange(ok.shape[1]), 0).max(axis=1)

    def _set_groups(self, pos: np.ndarray, rot: np.ndarray) -> None:
        """Hides the geoms outside the frustum (when culling is on) in ``model.geom_group``."""
        built = self._built
        groups = built.base_group.copy()
        if self._cull:
            keep = self._visible(self._cull_centres, self._cull_radii, pos, rot)
            if len(self._shadow_index):
                keep[self._shadow_index] |= self._visible(self._shadow_centres, self._shadow_radii, pos, rot)
            groups[built.cullable[~keep]] = GROUP_HIDDEN
        self._model.geom_group[:] = groups

    def _apply_lod(self, pos: np.ndarray, focal_px: float) -> None:
        """Points each terrain tile in the scene at its level-of-detail heightfield (when on)."""
        if not self._lod:
            return
        levels = self._tile_levels(pos, focal_px)
        built, scn = self._built, self._scene
        # The scene holds the drawn tiles first, in geom-id order (they are the world body's first
        # geoms): index them directly, and check that assumption at the ends of the run.
        drawn = np.flatnonzero(self._model.geom_group[built.tile_geoms] != GROUP_HIDDEN)
        n = len(drawn)
        ordered = n <= scn.ngeom and (
            n == 0
            or (
                scn.geoms[0].objid == built.tile_geoms[drawn[0]]
                and scn.geoms[n - 1].objid == built.tile_geoms[drawn[-1]]
            )
        )
        if ordered:
            for i in np.flatnonzero(levels[drawn]):
                tile = drawn[i]
                scn.geoms[int(i)].dataid = built.tile_lod[tile, levels[tile]]
            return
        for i in range(scn.ngeom):  # any other order: find the tiles by their ids
            g = scn.geoms[i]
            tile = built.tile_of_geom[g.objid] if g.objtype == mujoco.mjtObj.mjOBJ_GEOM else -1
            if tile >= 0 and levels[tile]:
                g.dataid = built.tile_lod[tile, levels[tile]]

    def _update_scene(self, data: mujoco.MjData, opt: mujoco.MjvOption) -> mujoco.MjvScene:
        mujoco.mjv_updateScene(
            self._model, data, opt, self._pert, self._cam, mujoco.mjtCatBit.mjCAT_ALL, self._scene
        )
        return self._scene

    def _colour(self, viewport: mujoco.MjrRect, zbuf: np.ndarray, rot: np.ndarray) -> np.ndarray:
        """Renders the scene in colour; returns (H, W, 3) uint8 RGB and reads the z-buffer into ``zbuf``.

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

    def _segment(self, viewport: mujoco.MjrRect, zbuf: np.ndarray | None) -> np.ndarray:
        """Renders the scene's segmentation pass; returns (H, W) uint8 label per pixel (SKY where
        nothing, 255 where terrain) and reads the pass's z-buffer into ``zbuf`` if given."""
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
        mujoco.mjr_render(viewport, scn, self._con)
        mujoco.mjr_readPixels(self._seg, zbuf, viewport, self._con)
        for f, v in saved.items():
            scn.flags[f] = v
        seg = np.flipud(self._seg).astype(np.int32)
        segid = seg[..., 0] + (seg[..., 1] << 8) + (seg[..., 2] << 16)  # scene geom index + 1; 0 = nothing
        lut = np.full(scn.ngeom + 1, SKY, dtype=np.uint8)
        for i in range(scn.ngeom):
            g = scn.geoms[i]
            if g.objtype == mujoco.mjtObj.mjOBJ_GEOM and g.segid >= 0:
                lut[g.segid + 1] = self._class_lut[g.objid]
        return lut[np.minimum(segid, scn.ngeom)]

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
        self._set_groups(pos, rot)
        self._cam.fixedcamid = cam_id
        viewport = mujoco.MjrRect(0, 0, self._camera.width, self._camera.height)
        want_depth = depth or labels
        try:
            self._update_scene(data, self._opt_front)
            self._apply_lod(pos, self._camera.focal_px)
            image = out = None
            if rgb:
                image = self._colour(viewport, self._zbuf, rot)
                if labels:
                    self._update_scene(data, self._opt_props)
                    props = self._segment(viewport, self._zseg)
                    # A prop pixel shows that prop only where it is the nearest surface drawn.
                    nearest = np.flipud(self._zseg <= self._zbuf + SAME_DEPTH) & (props != SKY)
                    out = np.where(nearest, props, np.where(np.flipud(self._zbuf < 1.0), 255, SKY))
                    out = out.astype(np.uint8)
            elif labels:
                out = self._segment(viewport, self._zbuf)
            else:  # depth alone
                self._segment(viewport, self._zbuf)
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
        self._apply_lod(data.cam_xpos[cam_id].copy(), focal)
        viewport = mujoco.MjrRect(0, 0, width, height)
        mujoco.mjr_render(viewport, self._scene, self._con)
        out = np.zeros((height, width, 3), dtype=np.uint8)
        mujoco.mjr_readPixels(out, None, viewport, self._con)
        return np.flipud(out).copy()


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
