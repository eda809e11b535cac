"""Builds the MuJoCo model of a World: tiled heightfield with a class texture, props, sun, vehicle.

The terrain is split into square heightfield tiles (``terrain.tile_m``) so the renderer can leave
out the tiles a camera cannot see; each tile carries its crop of the ground texture. Each tile also
has coarser heightfields for drawing only (levels of detail: every 2nd, 4th, ... vertex of the same
heights; assets without geoms, so physics never sees them), with the largest vertical error of each
against the full heights, so the renderer can draw far terrain with fewer triangles when the error is
below a pixel. Every prop is drawn as a drawing-only mesh the same way: unit spheres (the finest is
MuJoCo's own sphere surface) and cylinders of fewer facets for ellipsoids and trunks, a unit cube for
boxes and one mesh per capsule, each with its largest distance from the geom's true surface, so the
renderer can draw a small or far prop with fewer triangles, and draw the props' labels itself from
the same triangles.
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
# unit cylinders. The finest of each has the built-in shape's slices and stacks, so it draws the same
# surface (the cylinder in 40 triangles instead of 220); capsules get one mesh each of the same
# tessellation, boxes a unit cube.
SPHERE_LODS = ((BUILTIN_SLICES, BUILTIN_STACKS), (8, 4), (6, 4), (4, 2))
CYLINDER_LODS = (BUILTIN_SLICES, 6, 4)
PROP_LOD_LEVELS = max(len(SPHERE_LODS), len(CYLINDER_LODS))  # columns of BuiltModel.prop_lod_mesh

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
        prop_lod_mesh: (ngeom, PROP_LOD_LEVELS) ids of the drawing-only meshes each prop geom is
            drawn with, finest first; -1 where there is no such level and for geoms that are not props.
        prop_lod_error_m: (ngeom, PROP_LOD_LEVELS) largest distance of each of those meshes, as
            drawn for the geom, from the geom's true surface [m] (inf where there is no level).
        prop_lod_scale: (ngeom, 3) scale of the mesh's axes for each prop geom [m] (ellipsoid
            semi-axes; cylinder radius, radius, half-length; box half-sizes; 1 for a capsule's own mesh).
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
    prop_lod_mesh: np.ndarray
    prop_lod_error_m: np.ndarray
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
    capsule_meshes: dict[str, float] = {}  # capsule geom -> its radius (its mesh: f"{name}_mesh")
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
                rgba=[round(c * 255) / 255 for c in part.rgba],  # 8-bit colours: drawn exactly from a buffer
                contype=1 if part.collidable else 0,
                conaffinity=0,
                group=GROUP_PROPS,
            )
            if part.shape == "capsule":
                radius, half_len = part.size[0], part.size[1]
                mesh = spec.add_mesh(name=f"{name}_mesh")
                _set_mesh(mesh, *capsule_mesh(radius, half_len, BUILTIN_SLICES, BUILTIN_STACKS))
                capsule_meshes[name] = radius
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
    lod_mesh, lod_error, lod_scale = _prop_lods(
        model, np.array(props, dtype=np.int64), lod_mesh_names, capsule_meshes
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
        prop_lod_mesh=lod_mesh,
        prop_lod_error_m=lod_error,
        prop_lod_scale=lod_scale,
        tree_geoms=np.array(trees, dtype=np.int64),
        obstacle_geoms=np.array(obstacles, dtype=np.int64),
        vehicle_geoms=vehicle,
        chassis_body=model.body("chassis").id,
        front_camera=model.camera("front").id,
        chase_camera=model.camera("chase").id,
    )


_UNIT_MESH_SHAPES = {  # geom type -> (kind name, levels) of the unit meshes it is drawn with
    int(mujoco.mjtGeom.mjGEOM_ELLIPSOID): ("sphere", SPHERE_LODS),
    int(mujoco.mjtGeom.mjGEOM_CYLINDER): ("cylinder", CYLINDER_LODS),
    int(mujoco.mjtGeom.mjGEOM_BOX): ("box", (None,)),
}


def _unit_mesh(kind: str, level) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    if kind == "sphere":
        return unit_sphere(*level)
    if kind == "cylinder":
        return unit_cylinder(level)
    return unit_box()


def _add_prop_meshes(spec: mujoco.MjSpec) -> dict[int, list[str]]:
    """Adds the drawing-only unit meshes (no geom uses them, so physics never sees them); returns
    their names, finest first, per geom type they draw."""
    names: dict[int, list[str]] = {}
    for geom_type, (kind, levels) in _UNIT_MESH_SHAPES.items():
        row = []
        for level in levels:
            tag = "x".join(str(v) for v in np.atleast_1d(level)) if level is not None else "unit"
            mesh = spec.add_mesh(name=f"lod_{kind}_{tag}")
            _set_mesh(mesh, *_unit_mesh(kind, level))
            row.append(mesh.name)
        names[geom_type] = row
    return names


def _set_mesh(mesh: mujoco.MjsMesh, vert: np.ndarray, normal: np.ndarray, face: np.ndarray) -> None:
    """Gives a spec mesh its vertices, normals and triangles, split as MuJoCo's renderer shades them
    (``split_for_mujoco_shading``), so that a renderer drawing the compiled vertices with their own
    normals shades each corner as MuJoCo does."""
    vert, normal, face = split_for_mujoco_shading(vert, normal, face)
    mesh.uservert, mesh.usernormal, mesh.userface = vert.ravel(), normal.ravel(), face.ravel()


MUJOCO_FLAT_COS = 0.8  # MuJoCo's mesh upload shades a corner flat where cos(vertex, face normal) < this


def split_for_mujoco_shading(
    vert: np.ndarray, normal: np.ndarray, face: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The same triangles with each corner's vertex carrying the normal MuJoCo's renderer gives it:
    its vertex normal, or its face's normal where they differ by more than MuJoCo allows (then the
    corner gets a vertex of its own). A mesh made so is its own result: MuJoCo shades it as given."""
    a, b, c = vert[face[:, 0]], vert[face[:, 1]], vert[face[:, 2]]
    flat = np.cross(b - a, c - a)
    flat /= np.linalg.norm(flat, axis=1, keepdims=True)
    corner_normal = normal[face]  # (f, 3, 3)
    keep = np.einsum("fcj,fj->fc", corner_normal, flat) >= MUJOCO_FLAT_COS
    corner_normal = np.where(keep[..., None], corner_normal, flat[:, None, :])
    # One vertex per distinct (vertex, normal): the kept corners share theirs, flat ones their face's.
    key = np.where(keep, face, -1 - np.arange(face.size).reshape(face.shape))
    _, first, inverse = np.unique(key.ravel(), return_index=True, return_inverse=True)
    src = face.ravel()[first]
    return vert[src], corner_normal.reshape(-1, 3)[first], inverse.reshape(face.shape).astype(np.int64)


def _prop_lods(
    model: mujoco.MjModel, props: np.ndarray, names: dict[int, list[str]], capsules: dict[str, float]
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """BuiltModel's prop_lod_* arrays (see there) from the compiled model; raises if a prop's shape
    has no mesh or MuJoCo moved a mesh's frame."""
    mesh = np.full((model.ngeom, PROP_LOD_LEVELS), -1, dtype=np.int64)
    error = np.full((model.ngeom, PROP_LOD_LEVELS), np.inf)
    scale = np.zeros((model.ngeom, 3))
    used = [name for row in names.values() for name in row] + [f"{name}_mesh" for name in capsules]
    for name in used:
        mid = model.mesh(name).id
        # The renderer places these centred, symmetric meshes with the geom's frame alone.
        if (
            np.abs(model.mesh_pos[mid]).max() > 1e-6
            or np.abs(model.mesh_quat[mid] - [1, 0, 0, 0]).max() > 1e-6
        ):
            raise RuntimeError(f"mesh {name}: MuJoCo moved its frame; the prop meshes assume it did not")
    sphere_error = surface_error(*unit_sphere(BUILTIN_SLICES, BUILTIN_STACKS)[::2])
    for geom_type, row in names.items():
        ids = props[model.geom_type[props] == geom_type]
        if not len(ids):
            continue
        unit_error = np.array([_mesh_error(model, model.mesh(name).id, geom_type) for name in row])
        if (np.diff(unit_error) <= 0).any():  # the renderer picks a level by counting those that pass
            raise RuntimeError(f"prop levels of detail must grow coarser, errors {unit_error.tolist()}")
        size = model.geom_size[ids]
        if geom_type == mujoco.mjtGeom.mjGEOM_CYLINDER:
            scale[ids] = np.stack([size[:, 0], size[:, 0], size[:, 1]], axis=1)
            extent = size[:, 0]  # the error is radial; the caps are exact
        else:
            scale[ids] = size
            extent = size.max(axis=1)
        mesh[ids, : len(row)] = [model.mesh(name).id for name in row]
        error[ids, : len(row)] = unit_error[None, :] * extent[:, None]
    for name, radius in capsules.items():
        gid = model.geom(name).id
        mesh[gid, 0] = model.mesh(f"{name}_mesh").id
        error[gid, 0] = sphere_error * radius  # its caps are the sphere's halves; its side is exact
        scale[gid] = 1.0
    missing = props[mesh[props, 0] < 0]
    if len(missing):
        shapes = sorted({mujoco.mjtGeom(int(t)).name for t in model.geom_type[missing]})
        raise ValueError(f"props of shape {shapes} have no drawing mesh; allowed shapes: {sorted(_SHAPES)}")
    return mesh, error, scale


def _mesh_error(model: mujoco.MjModel, mid: int, geom_type: int) -> float:
    """Largest distance of a unit mesh from its true unit surface (0 for the cube)."""
    if geom_type == mujoco.mjtGeom.mjGEOM_BOX:
        return 0.0
    adr, n = model.mesh_vertadr[mid], model.mesh_vertnum[mid]
    fadr, nf = model.mesh_faceadr[mid], model.mesh_facenum[mid]
    return surface_error(model.mesh_vert[adr : adr + n], model.mesh_face[fadr : fadr + nf])


def unit_sphere(slices: int, stacks: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Vertices, unit normals and counter-clockwise (outward) triangles of a sphere of radius 1
    with ``slices`` meridians and ``stacks`` bands from pole to pole, laid out as MuJoCo's own."""
    rings = [_ring(slices, i, stacks) for i in range(1, stacks)]
    vert = np.concatenate([[(0.0, 0.0, -1.0)], *rings, [(0.0, 0.0, 1.0)]])
    return vert, vert.copy(), _banded_faces(slices, stacks - 1)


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


def capsule_mesh(
    radius: float, half_len: float, slices: int, stacks: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Vertices, unit normals and outward triangles of a capsule along z [m]: a sphere of
    ``slices`` x ``stacks`` (even) cut at its equator ring, the halves moved apart by the cylinder."""
    if stacks % 2:
        raise ValueError(f"capsule_mesh: stacks must be even, got {stacks}")
    rings = [_ring(slices, i, stacks) for i in range(1, stacks)]
    south, north = rings[: stacks // 2], rings[stacks // 2 - 1 :]  # the equator ring in both
    normal = np.concatenate([[(0.0, 0.0, -1.0)], *south, *north, [(0.0, 0.0, 1.0)]])
    z = np.concatenate([[-1.0], np.full(len(south) * slices, -1.0), np.full(len(north) * slices, 1.0), [1.0]])
    vert = normal * radius + np.outer(z * half_len, [0.0, 0.0, 1.0])
    return vert, normal, _banded_faces(slices, len(south) + len(north))


def _ring(slices: int, i: int, stacks: int) -> np.ndarray:
    """(slices, 3) unit vectors of ring ``i`` of a sphere of ``stacks`` bands (1: nearest the south pole)."""
    el = -math.pi / 2 + math.pi * i / stacks
    az = 2 * math.pi * np.arange(slices) / slices
    return np.stack(
        [math.cos(el) * np.cos(az), math.cos(el) * np.sin(az), np.full(slices, math.sin(el))], axis=1
    )


def _banded_faces(slices: int, rings: int) -> np.ndarray:
    """Counter-clockwise (outward) triangles of a closed surface of ``rings`` rings of ``slices``
    vertices between a south pole (vertex 0) and a north pole (the last)."""
    top = 1 + rings * slices
    face = []
    for j in range(slices):
        a, b = 1 + j, 1 + (j + 1) % slices
        face.append((0, b, a))  # south cap
        c, d = top - slices + j, top - slices + (j + 1) % slices
        face.append((c, d, top))  # north cap
    for i in range(rings - 1):
        lo, hi = 1 + i * slices, 1 + (i + 1) * slices
        for j in range(slices):
            a, b = lo + j, lo + (j + 1) % slices
            c, d = hi + j, hi + (j + 1) % slices
            face += [(a, b, d), (a, d, c)]
    return np.array(face, dtype=np.int64)


def unit_box() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Vertices, unit normals and outward triangles of the cube [-1, 1]^3, four vertices a face
    (sharp edges)."""
    vert, normal, face = [], [], []
    for axis in range(3):
        for sign in (-1.0, 1.0):
            n = np.zeros(3)
            n[axis] = sign
            u, v = np.roll(np.eye(3), -axis, axis=0)[1:] * [[1.0], [sign]]  # u x v = n
            base = len(vert)
            for du, dv in ((-1, -1), (1, -1), (1, 1), (-1, 1)):
                vert.append(n + du * u + dv * v)
                normal.append(n)
            face += [(base, base + 1, base + 2), (base, base + 2, base + 3)]
    return np.array(vert), np.array(normal), np.array(face, dtype=np.int64)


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
