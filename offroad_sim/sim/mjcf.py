"""Builds the MuJoCo model of a World: tiled heightfield with a class texture, props, sun, vehicle.

The terrain is split into square heightfield tiles (``terrain.tile_m``) so the renderer can leave
out the tiles a camera cannot see; each tile carries its crop of the ground texture. Each tile also
has coarser heightfields for drawing only (levels of detail: every 2nd, 4th, ... vertex of the same
heights; assets without geoms, so physics never sees them), with the largest vertical error of each
against the full heights, so the renderer can draw far terrain with fewer triangles when the error is
below a pixel.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np

from offroad_sim.geometry import CameraSpec
from offroad_sim.resources import data_dir
from offroad_sim.sim.gl import mujoco
from offroad_sim.sim.texture import ground_texture
from offroad_sim.vehicle import VEHICLE
from offroad_sim.world.scenario import SHADOW_MODES
from offroad_sim.world.types import World

# geom_class codes besides the label ids 0..7.
TERRAIN = -2  # label from the class raster (back-projected depth)
VEHICLE_GEOM = -3  # part of the ego vehicle

# Geom groups: 0 terrain, 1 props, 2 vehicle visuals, 3 collision-only, 5 culled (never drawn).
GROUP_TERRAIN, GROUP_PROPS, GROUP_VEHICLE, GROUP_HIDDEN = 0, 1, 2, 5

EXTENT_M = 10.0  # pinned model.stat.extent: znear, zfar, fog and the shadow box scale with it
SHADOW_HALF_BOX_M = 40.0  # half side of the sun's shadow-map box around the vehicle [m]
SHADOW_MAP_PX = 2048  # shadow-map size when shadows are on [px]
BASE_DEPTH_M = 1.0  # solid base under each heightfield tile [m]
# Tiles farther than the far plane plus this from every trail point are never seen from the trail
# and share one plain material (MuJoCo allows at most MAX_TEXTURED_TILES materials with a skybox).
UNSEEN_TILE_MARGIN_M = 20.0
MAX_TEXTURED_TILES = 990
DISTANT_MATERIAL = "distant_ground"
LOD_LEVELS = 5  # level k keeps every 2**k-th vertex of a tile (level 0: the physics tile itself)

_SHAPES = {
    "ellipsoid": mujoco.mjtGeom.mjGEOM_ELLIPSOID,
    "capsule": mujoco.mjtGeom.mjGEOM_CAPSULE,
    "cylinder": mujoco.mjtGeom.mjGEOM_CYLINDER,
    "box": mujoco.mjtGeom.mjGEOM_BOX,
}


@dataclass(frozen=True)
class BuiltModel:
    """A compiled model and the maps from its geoms back to the world.

    Attributes:
        model: the compiled MjModel.
        geom_class: (ngeom,) label id per geom, TERRAIN or VEHICLE_GEOM.
        geom_prop: (ngeom,) index into ``world.props`` or -1.
        base_group: (ngeom,) the geom groups as built (culling changes ``model.geom_group``).
        cullable: ids of geoms the forward camera may leave out (terrain tiles and props).
        tile_geoms: (ntiles,) geom ids of the terrain tiles.
        tile_of_geom: (ngeom,) tile index of each geom, -1 for geoms that are not tiles.
        tile_lod: (ntiles, levels) heightfield ids of each tile's levels of detail; column 0 is the
            tile's own (collidable) heightfield, -1 where a tile is too small for that level.
        tile_lod_error_m: (ntiles, levels) largest vertical error of each level against the
            tile's full heights [m] (inf where the level does not exist).
        tile_box: (ntiles, 6) axis-aligned bounds of each tile: x0, y0, z0, x1, y1, z1 [m].
        tree_geoms: ids of tall props (tree parts) whose shadows reach far.
        obstacle_geoms: ids of collidable prop geoms.
        vehicle_geoms: ids of the ego vehicle's geoms.
        chassis_body: body id of the chassis.
        front_camera, chase_camera: camera ids.
    """

    model: mujoco.MjModel
    geom_class: np.ndarray
    geom_prop: np.ndarray
    base_group: np.ndarray
    cullable: np.ndarray
    tile_geoms: np.ndarray
    tile_of_geom: np.ndarray
    tile_lod: np.ndarray
    tile_lod_error_m: np.ndarray
    tile_box: np.ndarray
    tree_geoms: np.ndarray
    obstacle_geoms: np.ndarray
    vehicle_geoms: np.ndarray
    chassis_body: int
    front_camera: int
    chase_camera: int


def _camera_quat(pitch_deg: float) -> list[float]:
    """MuJoCo camera quaternion looking along +x of its body, pitched down by ``pitch_deg``."""
    p = math.radians(pitch_deg)
    x = np.array([0.0, -1.0, 0.0])
    y = np.array([math.sin(p), 0.0, math.cos(p)])
    z = np.cross(x, y)
    quat = np.zeros(4)
    mujoco.mju_mat2Quat(quat, np.stack([x, y, z], axis=1).ravel())
    return quat.tolist()


def build_model(
    world: World,
    camera: CameraSpec,
    *,
    shadows: str | None = None,
    offscreen: tuple[int, int] = (320, 240),
    texture: np.ndarray | None = None,
    sun_colour: tuple[float, float, float] = (1.0, 1.0, 1.0),
) -> BuiltModel:
    """Compiles the MuJoCo model of ``world`` with the vehicle from ``assets/vehicle.xml``.

    Args:
        world: the world.
        camera: the forward camera (size, fov, pitch, height).
        shadows: ``baked``, ``realtime`` or ``off`` (default: the scenario's ``sun.shadows``).
        offscreen: (width, height) of the largest other view rendered (the chase camera) [px].
        texture: ground texture (R, C, 3) uint8 aligned with the raster; default ``ground_texture(world)``
            (with baked shadows when ``shadows`` is ``baked``).
        sun_colour: RGB tint multiplying the sun's diffuse intensity (dataset appearance variation).
    """
    sc = world.scenario
    shadows = sc.sun.shadows if shadows is None else shadows
    if shadows not in SHADOW_MODES:
        raise ValueError(f"shadows: {shadows!r} is not allowed; allowed: {', '.join(SHADOW_MODES)}")
    realtime = shadows == "realtime"
    spec = mujoco.MjSpec.from_file(str(data_dir("assets") / "vehicle.xml"))
    spec.modelname = f"offroad_{sc.name}_{world.seed}"
    vis = spec.visual
    vis.global_.offwidth = max(camera.width, offscreen[0])
    vis.global_.offheight = max(camera.height, offscreen[1])
    vis.quality.shadowsize = SHADOW_MAP_PX if realtime else 0
    vis.quality.offsamples = 0
    vis.quality.numslices = 10  # ellipsoid/cylinder tessellation: ~40 % fewer triangles than 16/10,
    vis.quality.numstacks = 6  # indistinguishable at camera resolution
    spec.stat.extent = EXTENT_M
    vis.map.znear = 0.05 / EXTENT_M
    vis.map.zfar = sc.camera.far_m / EXTENT_M
    vis.map.fogstart = 0.6 * sc.camera.far_m / EXTENT_M
    vis.map.fogend = 2.5 * sc.camera.far_m / EXTENT_M  # at most ~20 % fog at the far plane
    vis.map.shadowclip = SHADOW_HALF_BOX_M / EXTENT_M
    vis.rgba.fog = [0.72, 0.8, 0.9, 1.0]
    vis.rgba.haze = [0.72, 0.8, 0.9, 1.0]
    vis.headlight.active = 1
    vis.headlight.ambient = [sc.sun.ambient] * 3
    vis.headlight.diffuse = [0.05] * 3
    vis.headlight.specular = [0.0] * 3
    spec.add_texture(
        name="sky",
        type=mujoco.mjtTexture.mjTEXTURE_SKYBOX,
        builtin=mujoco.mjtBuiltin.mjBUILTIN_GRADIENT,
        rgb1=[0.45, 0.62, 0.9],
        rgb2=[0.85, 0.9, 0.95],
        width=64,
        height=64,
    )

    texture = ground_texture(world, baked_shadows=shadows == "baked") if texture is None else texture
    t = sc.terrain
    n = round(t.tile_m / t.cell_m)
    k = round(t.tile_m / world.raster_cell_m)
    ny, nx = (world.heights.shape[0] - 1) // n, (world.heights.shape[1] - 1) // n
    zmin, zmax = float(world.heights.min()), float(world.heights.max())
    elevation = max(zmax - zmin, 0.01)
    seen = _tiles_seen_from_trail(world, nx, ny, t.tile_m)
    if seen.sum() > MAX_TEXTURED_TILES:
        raise ValueError(
            f"{sc.name}: {int(seen.sum())} terrain tiles are in sight of the trail, at most "
            f"{MAX_TEXTURED_TILES} can be textured; raise terrain.tile_m (now {t.tile_m} m)"
        )
    if not seen.all():
        spec.add_material(
            name=DISTANT_MATERIAL,
            rgba=[*(texture.reshape(-1, 3)[::97].mean(axis=0) / 255.0), 1.0],
            specular=0.05,
            shininess=0.1,
        )
    tile_names = []
    for ty in range(ny):
        for tx in range(nx):
            name = f"tile_{ty}_{tx}"
            spec.add_hfield(
                name=name,
                nrow=n + 1,
                ncol=n + 1,
                size=[t.tile_m / 2, t.tile_m / 2, elevation, BASE_DEPTH_M],
                userdata=[0.0] * (n + 1) ** 2,
            )
            if seen[ty, tx]:
                material = name
                crop = np.flipud(texture[ty * k : (ty + 1) * k, tx * k : (tx + 1) * k])  # row 0 = north
                tex = spec.add_texture(
                    name=name, type=mujoco.mjtTexture.mjTEXTURE_2D, width=k, height=k, nchannel=3
                )
                tex.data = np.ascontiguousarray(crop).tobytes()
                mat = spec.add_material(
                    name=name, texrepeat=[1, 1], texuniform=False, specular=0.05, shininess=0.1
                )
                mat.textures[mujoco.mjtTextureRole.mjTEXROLE_RGB] = name
            else:
                material = DISTANT_MATERIAL
            spec.worldbody.add_geom(
                name=name,
                type=mujoco.mjtGeom.mjGEOM_HFIELD,
                hfieldname=name,
                material=material,
                pos=[world.x0 + (tx + 0.5) * t.tile_m, world.y0 + (ty + 0.5) * t.tile_m, zmin],
                contype=1,
                conaffinity=0,
                group=GROUP_TERRAIN,
                friction=[1.0, 0.01, 0.001],
            )
            tile_names.append((name, ty, tx))
            for level in range(1, LOD_LEVELS):
                m = n >> level
                if m >= 1 and m << level == n:
                    spec.add_hfield(
                        name=f"{name}_lod{level}",
                        nrow=m + 1,
                        ncol=m + 1,
                        size=[t.tile_m / 2, t.tile_m / 2, elevation, BASE_DEPTH_M],
                        userdata=[0.0] * (m + 1) ** 2,
                    )

    prop_geom_names: list[tuple[str, int, int, bool, bool]] = []
    for i, prop in enumerate(world.props):
        for j, part in enumerate(prop.parts):
            name = f"prop{i}_{j}"
            spec.worldbody.add_geom(
                name=name,
                type=_SHAPES[part.shape],
                size=list(part.size) + [0.0] * (3 - len(part.size)),
                pos=list(part.pos),
                quat=list(part.quat),
                rgba=list(part.rgba),
                contype=1 if part.collidable else 0,
                conaffinity=0,
                group=GROUP_PROPS,
            )
            prop_geom_names.append((name, i, part.class_id, part.collidable, prop.kind == "tree"))

    front = spec.camera("front")
    front.pos = [camera.forward_m, 0.0, camera.height_m - VEHICLE.wheel_radius_m]
    front.quat = _camera_quat(camera.pitch_deg)
    front.fovy = camera.fovy_deg
    front.alt.type = mujoco.mjtOrientation.mjORIENTATION_QUAT
    sun = np.array(world.sun_dir)
    spec.body("chassis").add_light(
        name="sun",
        type=mujoco.mjtLightType.mjLIGHT_DIRECTIONAL,
        mode=mujoco.mjtCamLight.mjCAMLIGHT_TRACK,
        pos=(-sun * 60.0).tolist(),
        dir=sun.tolist(),
        castshadow=int(realtime),
        diffuse=[sc.sun.intensity * c for c in sun_colour],
        ambient=[0.0] * 3,
        specular=[0.1] * 3,
    )

    model = spec.compile()
    # Sleeping on, with every moving tree (the vehicle) never asleep: MuJoCo then skips the
    # world's static geoms in its kinematics, which otherwise cost per step in proportion to the
    # world's size. The physics is bit-identical to running without it.
    model.opt.enableflags |= int(mujoco.mjtEnableBit.mjENBL_SLEEP)
    model.tree_sleep_policy[:] = int(mujoco.mjtSleepPolicy.mjSLEEP_NEVER)
    tile_lod, tile_lod_error, tile_box = _fill_heights(model, world, tile_names, n, zmin, elevation)
    # Terrain and grass tufts cast no shadows: the shadow pass then draws a few props, not the
    # heightfield's triangles, which is most of its cost under software rendering.
    tiles = np.array([model.geom(name).id for name, _, _ in tile_names], dtype=np.int64)
    model.geom_castshadow[tiles] = 0
    tile_of_geom = np.full(model.ngeom, -1, dtype=np.int64)
    tile_of_geom[tiles] = np.arange(len(tiles))
    for name, i, _, _, _ in prop_geom_names:
        if world.props[i].kind == "grass":
            model.geom_castshadow[model.geom(name).id] = 0

    geom_class = np.full(model.ngeom, VEHICLE_GEOM, dtype=np.int16)
    geom_prop = np.full(model.ngeom, -1, dtype=np.int32)
    geom_class[tiles] = TERRAIN
    props, trees, obstacles = [], [], []
    for name, i, cls, collidable, tree in prop_geom_names:
        gid = model.geom(name).id
        geom_class[gid] = cls
        geom_prop[gid] = i
        props.append(gid)
        if tree:
            trees.append(gid)
        if collidable:
            obstacles.append(gid)
    vehicle = np.flatnonzero(geom_class == VEHICLE_GEOM)
    return BuiltModel(
        model=model,
        geom_class=geom_class,
        geom_prop=geom_prop,
        base_group=model.geom_group.copy(),
        cullable=np.concatenate([tiles, np.array(props, dtype=np.int64)]),
        tile_geoms=tiles,
        tile_of_geom=tile_of_geom,
        tile_lod=tile_lod,
        tile_lod_error_m=tile_lod_error,
        tile_box=tile_box,
        tree_geoms=np.array(trees, dtype=np.int64),
        obstacle_geoms=np.array(obstacles, dtype=np.int64),
        vehicle_geoms=vehicle,
        chassis_body=model.body("chassis").id,
        front_camera=model.camera("front").id,
        chase_camera=model.camera("chase").id,
    )


def _tiles_seen_from_trail(world: World, nx: int, ny: int, tile_m: float) -> np.ndarray:
    """(ny, nx) bool: tiles within the far plane plus ``UNSEEN_TILE_MARGIN_M`` of a trail point."""
    reach = world.scenario.camera.far_m + UNSEEN_TILE_MARGIN_M
    pts = world.trail.points[:: max(1, len(world.trail.points) // 2000)]
    seen = np.zeros((ny, nx), dtype=bool)
    cx = world.x0 + (np.arange(nx) + 0.5) * tile_m
    for ty in range(ny):
        cy = world.y0 + (ty + 0.5) * tile_m
        gx = np.maximum(np.abs(cx[:, None] - pts[None, :, 0]) - tile_m / 2, 0.0)
        gy = np.maximum(np.abs(cy - pts[None, :, 1]) - tile_m / 2, 0.0)
        seen[ty] = (np.hypot(gx, gy) <= reach).any(axis=1)
    return seen


def _fill_heights(
    model: mujoco.MjModel,
    world: World,
    tiles: list[tuple[str, int, int]],
    n: int,
    zmin: float,
    elevation: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Writes each tile's normalised heights and those of its coarser levels (shared zmin/elevation,
    so tiles meet seamlessly); returns the level heightfield ids, their vertical errors [m] and tile
    bounds."""
    lod = np.full((len(tiles), LOD_LEVELS), -1, dtype=np.int64)
    error = np.full((len(tiles), LOD_LEVELS), np.inf)
    box = np.zeros((len(tiles), 6))
    tile_m = n * world.cell_m
    for i, (name, ty, tx) in enumerate(tiles):
        block = np.asarray(world.heights[ty * n : ty * n + n + 1, tx * n : tx * n + n + 1], dtype=np.float64)
        x0, y0 = world.x0 + tx * tile_m, world.y0 + ty * tile_m
        box[i] = (x0, y0, block.min(), x0 + tile_m, y0 + tile_m, block.max())
        for level in range(LOD_LEVELS):
            hfield = name if level == 0 else f"{name}_lod{level}"
            hid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_HFIELD, hfield)
            if hid < 0:
                continue
            step = 1 << level
            coarse = block[::step, ::step]
            adr = model.hfield_adr[hid]
            model.hfield_data[adr : adr + coarse.size] = (
                ((coarse - zmin) / elevation).ravel().astype(np.float32)
            )
            lod[i, level] = hid
            error[i, level] = _level_error(block, coarse, step)
    return lod, error, box


def _level_error(block: np.ndarray, coarse: np.ndarray, step: int) -> float:
    """Largest vertical distance [m] between the full heights and a surface through every
    ``step``-th vertex, whichever diagonal splits its cells into triangles (bilinear deviation plus
    the most a triangle can differ from the bilinear patch: a quarter of the cell's twist)."""
    if step == 1:
        return 0.0
    w = _linear_weights(block.shape[0], coarse.shape[0], step)
    twist = np.abs(coarse[:-1, :-1] - coarse[1:, :-1] - coarse[:-1, 1:] + coarse[1:, 1:]).max(initial=0.0)
    return float(np.abs(w @ coarse @ w.T - block).max() + twist / 4)


@functools.lru_cache(maxsize=16)
def _linear_weights(n_fine: int, n_coarse: int, step: int) -> np.ndarray:
    """(n_fine, n_coarse) weights of linear interpolation from every ``step``-th vertex."""
    t = np.arange(n_fine) / step
    i = np.minimum(np.floor(t).astype(int), n_coarse - 2)
    w = np.zeros((n_fine, n_coarse))
    w[np.arange(n_fine), i] = 1.0 - (t - i)
    w[np.arange(n_fine), i + 1] = t - i
    return w
