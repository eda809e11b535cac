"""Offscreen rendering of camera frames with exact ground-truth labels.

One RGB pass (with the sun's shadow pass) reads colour and depth together; one segmentation pass
gives the geom under every pixel. Prop pixels take their geom's class; terrain pixels are
back-projected with the depth into the world and read the class raster; pixels hitting nothing
(or beyond the far plane) are sky. Geoms the camera cannot see (outside its frustum, widened for
the shadows of trees) are left out of both passes: that is most of the cost under software GL.
"""

from __future__ import annotations

import contextlib
import math
from dataclasses import dataclass

import numpy as np

from offroad_sim.classes import SKY
from offroad_sim.geometry import CameraSpec
from offroad_sim.sim.gl import make_context, mujoco
from offroad_sim.sim.mjcf import GROUP_HIDDEN, GROUP_PROPS, GROUP_TERRAIN, GROUP_VEHICLE, TERRAIN, BuiltModel
from offroad_sim.world.types import World, kinds_from_mask

MIN_PIXEL_RADIUS = 0.5  # geoms whose bounding sphere projects smaller than this are left out [px]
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

    def __init__(self, built: BuiltModel, world: World, camera: CameraSpec, *, cull: bool = True) -> None:
        model = built.model
        self._built, self._world, self._camera, self._cull = built, world, camera, cull
        self._model = model
        self._ctx = make_context(model.vis.global_.offwidth, model.vis.global_.offheight)
        self._con = mujoco.MjrContext(model, mujoco.mjtFontScale.mjFONTSCALE_50)
        mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN, self._con)
        self._scene = mujoco.MjvScene(model, maxgeom=model.ngeom + 64)
        self._scene.flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = 0
        self._scene.flags[mujoco.mjtRndFlag.mjRND_FOG] = 1
        self._opt_front, self._opt_chase = mujoco.MjvOption(), mujoco.MjvOption()
        for opt, groups in ((self._opt_front, _FRONT_GROUPS), (self._opt_chase, _CHASE_GROUPS)):
            opt.geomgroup[:] = [int(g in groups) for g in range(len(opt.geomgroup))]
        self._pert = mujoco.MjvPerturb()
        self._cam = mujoco.MjvCamera()
        self._cam.type = mujoco.mjtCamera.mjCAMERA_FIXED
        w, h = camera.width, camera.height
        self._rgb = np.zeros((h, w, 3), dtype=np.uint8)
        self._seg = np.zeros((h, w, 3), dtype=np.uint8)
        self._zbuf = np.zeros((h, w), dtype=np.float32)
        self._near = model.vis.map.znear * model.stat.extent
        self._far = model.vis.map.zfar * model.stat.extent
        self._rays = camera.rays_camera * np.array([1.0, -1.0, -1.0])  # MuJoCo camera frame: y up, looks -z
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

    def close(self) -> None:
        """Frees the GL context (also done when garbage-collected)."""
        if self._ctx is not None:
            self._ctx.make_current()  # free this renderer's buffers, not those of the current context
            self._con.free()
            self._ctx.free()
            self._ctx = None

    def __del__(self) -> None:
        with contextlib.suppress(Exception):  # interpreter shutdown: GL may already be gone
            self.close()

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

    def _apply_culling(self, data: mujoco.MjData, cam_id: int) -> None:
        groups = self._built.base_group.copy()
        if self._cull:
            pos, rot = data.cam_xpos[cam_id], data.cam_xmat[cam_id].reshape(3, 3)
            keep = self._visible(self._cull_centres, self._cull_radii, pos, rot)
            if len(self._shadow_index):
                keep[self._shadow_index] |= self._visible(self._shadow_centres, self._shadow_radii, pos, rot)
            groups[self._built.cullable[~keep]] = GROUP_HIDDEN
        self._model.geom_group[:] = groups

    def render_front(self, data: mujoco.MjData, *, depth: bool = True, labels: bool = True) -> Frame:
        """Renders the forward camera; ``labels`` needs depth and implies it."""
        self._ctx.make_current()
        cam_id = self._built.front_camera
        self._apply_culling(data, cam_id)
        self._cam.fixedcamid = cam_id
        scn = self._scene
        mujoco.mjv_updateScene(
            self._model, data, self._opt_front, self._pert, self._cam, mujoco.mjtCatBit.mjCAT_ALL, scn
        )
        self._model.geom_group[:] = self._built.base_group
        viewport = mujoco.MjrRect(0, 0, self._camera.width, self._camera.height)
        mujoco.mjr_render(viewport, scn, self._con)
        want_depth = depth or labels
        mujoco.mjr_readPixels(self._rgb, self._zbuf if want_depth else None, viewport, self._con)
        rgb = np.flipud(self._rgb).copy()
        if not want_depth:
            return Frame(rgb, None, None, None)
        z = np.flipud(self._zbuf)
        dist = (self._near / (1.0 - z * (1.0 - self._near / self._far))).astype(np.float32)
        if not labels:
            return Frame(rgb, dist, None, None)

        scn.flags[mujoco.mjtRndFlag.mjRND_SEGMENT] = 1
        scn.flags[mujoco.mjtRndFlag.mjRND_IDCOLOR] = 1
        scn.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = 0
        scn.flags[mujoco.mjtRndFlag.mjRND_SKYBOX] = 0
        mujoco.mjr_render(viewport, scn, self._con)
        mujoco.mjr_readPixels(self._seg, None, viewport, self._con)
        scn.flags[mujoco.mjtRndFlag.mjRND_SEGMENT] = 0
        scn.flags[mujoco.mjtRndFlag.mjRND_IDCOLOR] = 0
        scn.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = 1
        scn.flags[mujoco.mjtRndFlag.mjRND_SKYBOX] = 1
        seg = np.flipud(self._seg).astype(np.int32)
        segid = seg[..., 0] + (seg[..., 1] << 8) + (seg[..., 2] << 16)  # scene geom index + 1; 0 = nothing
        lut = np.full(scn.ngeom + 1, SKY, dtype=np.uint8)
        for i in range(scn.ngeom):
            g = scn.geoms[i]
            if g.objtype == mujoco.mjtObj.mjOBJ_GEOM and g.segid >= 0:
                lut[g.segid + 1] = self._class_lut[g.objid]
        out = lut[np.minimum(segid, scn.ngeom)]
        conf = np.zeros_like(out)
        terrain = out == 255
        if terrain.any():
            pos, rot = data.cam_xpos[cam_id], data.cam_xmat[cam_id].reshape(3, 3)
            pts = pos + (self._rays[terrain] * dist[terrain, None]) @ rot.T
            r, c = self._world.raster_index(pts[:, 0], pts[:, 1])
            out[terrain] = self._world.classes[r, c]
            conf[terrain] = self._world.confounder_mask[r, c]
        return Frame(rgb, dist, out, conf)

    def render_chase(self, data: mujoco.MjData, width: int, height: int) -> np.ndarray:
        """Renders the chase camera (RGB uint8, height x width) with every geom drawn."""
        self._ctx.make_current()
        self._cam.fixedcamid = self._built.chase_camera
        mujoco.mjv_updateScene(
            self._model, data, self._opt_chase, self._pert, self._cam, mujoco.mjtCatBit.mjCAT_ALL, self._scene
        )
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
