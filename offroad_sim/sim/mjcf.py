"""Builds the MuJoCo model of a World: tiled heightfield with a class texture, props, sun, vehicle.

The terrain is split into square heightfield tiles (``terrain.tile_m``) so the renderer can leave
out the tiles a camera cannot see; each tile carries its crop of the ground texture. Each tile also
has coarser heightfields for drawing only (levels of detail: every 2nd, 4th, ... vertex of the same
heights; assets without geoms, so physics never sees them), with the largest vertical error of each
against the full heights, so the renderer can draw far terrain with fewer triangles when the error is
below a pixel. The props' ellipsoids and cylinders get drawing-only meshes the same way: unit spheres
and cylinders of fewer facets than MuJoCo's built-in shapes, with the largest distance of each from the
true surface, so the renderer can draw a small or far prop with fewer triangles.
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
BUILTIN_SLICES, BUILTIN_STACKS = 10, 6  # MuJoCo's tessellation of its built-in ellipsoids and cylinders
# Drawing-only prop meshes, finest first: (slices, stacks) of unit spheres for ellipsoids, slices of
# unit cylinders. A sphere level of (0, 0) is MuJoCo's built-in sphere (left as it is); the finest
# cylinder has the built-in's slices, so the same surface, in 40 triangles instead of 220.
SPHERE_LODS = ((0, 0), (8, 4), (6, 4), (4, 2))
CYLINDER_LODS = (BUILTIN_SLICES, 6, 4)
PROP_LOD_KINDS = ("ellipsoid", "cylinder")  # row of BuiltModel.prop_lod_mesh per kind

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
        prop_lod_kind: (ngeom,) row of ``prop_lod_mesh`` for prop geoms with drawing-only meshes
            (index into PROP_LOD_KINDS), -1 for the others.
        prop_lod_mesh: (kinds, levels) mesh ids of those meshes, finest first; -1: draw the geom
            as MuJoCo does (the built-in shape), -2: no such level.
        prop_lod_error: (kinds, levels) largest distance of each mesh from the true unit surface
            (inf where there is no level; the built-in sphere's own error at level 0).
        prop_lod_scale: (ngeom, 3) the unit mesh's scale for each such geom [m] (ellipsoid semi-axes;
            cylinder radius, radius, half-length).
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
    prop_lod_kind: np.ndarray
    prop_lod_mesh: np.ndarray
    prop_lod_error: np.ndarray
    prop_lod_scale: np.ndarray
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
    vis.quality.numslices = BUILTIN_SLICES
    vis.quality.numstacks = BUILTIN_STACKS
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

    lod_mesh_names = _add_prop_meshes(spec)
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
    lod_kind, lod_mesh, lod_error, lod_scale = _prop_lods(
        model, np.array(props, dtype=np.int64), lod_mesh_names
    )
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
        prop_lod_kind=lod_kind,
        prop_lod_mesh=lod_mesh,
        prop_lod_error=lod_error,
        prop_lod_scale=lod_scale,
        tree_geoms=np.array(trees, dtype=np.int64),
        obstacle_geoms=np.array(obstacles, dtype=np.int64),
        vehicle_geoms=vehicle,
        chassis_body=model.body("chassis").id,
        front_camera=model.camera("front").id,
        chase_camera=model.camera("chase").id,
    )


def _add_prop_meshes(spec: mujoco.MjSpec) -> list[list[str | None]]:
    """Adds the drawing-only unit meshes (no geom uses them, so physics never sees them); returns
    their names per kind and level (None: MuJoCo's built-in shape)."""
    names: list[list[str | None]] = []
    for kind, levels in zip(PROP_LOD_KINDS, (SPHERE_LODS, CYLINDER_LODS), strict=True):
        row: list[str | None] = []
        for level in levels:
            if level == (0, 0):
                row.append(None)
                continue
            vert, normal, face = unit_sphere(*level) if kind == "ellipsoid" else unit_cylinder(level)
            name = f"lod_{kind}_{level}" if kind == "cylinder" else f"lod_{kind}_{level[0]}x{level[1]}"
            mesh = spec.add_mesh(name=name)
            mesh.uservert = vert.ravel().tolist()
            mesh.usernormal = normal.ravel().tolist()
            mesh.userface = face.ravel().tolist()
            row.append(name)
        names.append(row)
    return names


def _prop_lods(
    model: mujoco.MjModel, props: np.ndarray, names: list[list[str | None]]
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """BuiltModel's prop_lod_* arrays (see there) from the compiled model."""
    width = max(len(row) for row in names)
    mesh = np.full((len(names), width), -2, dtype=np.int64)
    error = np.full((len(names), width), np.inf)
    for k, row in enumerate(names):
        for level, name in enumerate(row):
            if name is None:  # the built-in sphere: its error, for the level test's baseline
                mesh[k, level] = -1
                error[k, level] = surface_error(*unit_sphere(BUILTIN_SLICES, BUILTIN_STACKS)[::2])
                continue
            mid = model.mesh(name).id
            # MuJoCo keeps these centred, symmetric meshes in their own frame (checked, as the
            # renderer places them with the geom's frame alone).
            if (
                np.abs(model.mesh_pos[mid]).max() > 1e-6
                or np.abs(model.mesh_quat[mid] - [1, 0, 0, 0]).max() > 1e-6
            ):
                raise RuntimeError(
                    f"mesh {name}: MuJoCo moved its frame; the prop levels of detail assume it did not"
                )
            adr, n = model.mesh_vertadr[mid], model.mesh_vertnum[mid]
            fadr, nf = model.mesh_faceadr[mid], model.mesh_facenum[mid]
            mesh[k, level] = mid
            error[k, level] = surface_error(model.mesh_vert[adr : adr + n], model.mesh_face[fadr : fadr + nf])
    if (np.diff(error, axis=1) <= 0).any():  # the renderer picks a level by counting those that pass
        raise RuntimeError(f"prop levels of detail must grow coarser, errors {error.tolist()}")
    kind = np.full(model.ngeom, -1, dtype=np.int64)
    scale = np.zeros((model.ngeom, 3))
    types = model.geom_type[props]
    for k, geom_type in enumerate((mujoco.mjtGeom.mjGEOM_ELLIPSOID, mujoco.mjtGeom.mjGEOM_CYLINDER)):
        ids = props[types == geom_type]
        kind[ids] = k
        size = model.geom_size[ids]
        scale[ids] = size if k == 0 else np.stack([size[:, 0], size[:, 0], size[:, 1]], axis=1)
    return kind, mesh, error, scale


def unit_sphere(slices: int, stacks: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Vertices, unit normals and counter-clockwise (outward) triangles of a sphere of radius 1
    with ``slices`` meridians and ``stacks`` bands from pole to pole, laid out as MuJoCo's own."""
    rings = [
        (math.cos(el) * math.cos(az), math.cos(el) * math.sin(az), math.sin(el))
        for i in range(1, stacks)
        for el in [-math.pi / 2 + math.pi * i / stacks]
        for az in (2 * math.pi * j / slices for j in range(slices))
    ]
    vert = np.array([(0.0, 0.0, -1.0), *rings, (0.0, 0.0, 1.0)])
    top = len(vert) - 1
    face = []
    for j in range(slices):
        a, b = 1 + j, 1 + (j + 1) % slices
        face.append((0, b, a))  # south cap
        c, d = top - slices + j, top - slices + (j + 1) % slices
        face.append((c, d, top))  # north cap
    for i in range(stacks - 2):
        lo, hi = 1 + i * slices, 1 + (i + 1) * slices
        for j in range(slices):
            a, b = lo + j, lo + (j + 1) % slices
            c, d = hi + j, hi + (j + 1) % slices
            face += [(a, b, d), (a, d, c)]
    return vert, vert.copy(), np.array(face, dtype=np.int64)


def unit_cylinder(slices: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Vertices, unit normals and outward triangles of a cylinder of radius 1 from z = -1 to +1:
    ``slices`` side quads and two capping fans, with their own vertices (sharp edges)."""
    az = 2 * math.pi * np.arange(slices) / slices
    ring = np.stack([np.cos(az), np.sin(az), np.zeros(slices)], axis=1)
    lo, hi = ring + [0.0, 0.0, -1.0], ring + [0.0, 0.0, 1.0]
    vert = np.concatenate([lo, hi, lo, hi, [[0.0, 0.0, -1.0], [0.0, 0.0, 1.0]]])
    up = np.tile([0.0, 0.0, 1.0], (slices, 1))
    normal = np.concatenate([ring, ring, -up, up, [[0.0, 0.0, -1.0], [0.0, 0.0, 1.0]]])
    s, centre_lo, centre_hi = slices, 4 * slices, 4 * slices + 1
    face = []
    for j in range(s):
        k = (j + 1) % s
        face += [(j, k, s + k), (j, s + k, s + j)]  # side
        face.append((centre_lo, 2 * s + k, 2 * s + j))  # bottom, facing -z
        face.append((centre_hi, 3 * s + j, 3 * s + k))  # top, facing +z
    return vert, normal, np.array(face, dtype=np.int64)


def surface_error(vert: np.ndarray, face: np.ndarray) -> float:
    """Largest distance between a convex mesh inscribed in a unit sphere or cylinder (radial
    surface; vertices on it) and that surface: one minus the nearest face plane's distance from
    the axis, taken over the side faces (planar caps lie on the true caps)."""
    a, b, c = vert[face[:, 0]], vert[face[:, 1]], vert[face[:, 2]]
    n = np.cross(b - a, c - a)
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    side = np.abs(n[:, 2]) < 1.0 - 1e-9  # not a flat cap (a sphere has none)
    dist = np.abs(np.einsum("ij,ij->i", n, a))[side]
    return float(1.0 - dist.min())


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
