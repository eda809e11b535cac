"""The fast renderer keeps labels exact: culling, levels of detail (terrain and props), the
props' label pass (drawn outside MuJoCo's renderer), the sky."""

from __future__ import annotations

import math
import subprocess
import sys

import numpy as np
import pytest

from offroad_sim.classes import HIGH_VEGETATION, SKY
from offroad_sim.sim.gl import mujoco, shared_context
from offroad_sim.sim.mjcf import (
    BUILTIN_SLICES,
    BUILTIN_STACKS,
    capsule_mesh,
    split_for_mujoco_shading,
    surface_error,
    unit_box,
    unit_cylinder,
    unit_sphere,
)
from offroad_sim.sim.render import LOD_MAX_ERROR_PX, SAME_DEPTH
from offroad_sim.sim.simulation import Simulation, camera_spec_for
from offroad_sim.world import Pose2, generate_world

POSITIONS_M = (3.0, 18.0, 33.0, 48.0, 63.0)


def _same_surface(depth_a, depth_b, renderer):
    """Whether two depth images [m] differ by at most SAME_DEPTH in the z-buffer they were read from."""
    near, far = renderer._near, renderer._far
    z = [(1.0 - near / d.astype(np.float64)) / (1.0 - near / far) for d in (depth_a, depth_b)]
    return np.abs(z[0] - z[1]).max() <= SAME_DEPTH


@pytest.fixture(scope="module")
def world():
    return generate_world("trail_easy", 2)


def _frames(world, px, positions=POSITIONS_M, **flags):
    sim = Simulation(world, camera_spec_for(world, px, px), **flags)
    try:
        out = []
        for s in positions:
            sim.reset(Pose2(*world.trail.point_at(s)))
            out.append((sim.render_front(), sim.render_front(rgb=False)))
        return out
    finally:
        sim.close()


def test_props_pass_gives_the_labels_of_a_full_segmentation_pass(world):
    # With RGB, labels come from the props' label pass compared in depth with the colour pass;
    # without RGB, from MuJoCo's terrain and the label pass's props in one depth buffer. Labels
    # must agree pixel for pixel; depth too, to the z-buffer's rounding (the colour pass's props
    # are lit, the label pass's not: the same transform through two pipelines).
    sim = Simulation(world, camera_spec_for(world, 64, 64))
    try:
        for s in POSITIONS_M:
            sim.reset(Pose2(*world.trail.point_at(s)))
            with_rgb, labels_only = sim.render_front(), sim.render_front(rgb=False)
            assert labels_only.rgb is None
            np.testing.assert_array_equal(with_rgb.labels, labels_only.labels)
            np.testing.assert_array_equal(with_rgb.confounder_mask, labels_only.confounder_mask)
            assert _same_surface(with_rgb.depth, labels_only.depth, sim.renderer)
            assert (with_rgb.depth != labels_only.depth).mean() < 0.01
    finally:
        sim.close()


def test_realtime_shadows_leave_the_props_to_mujoco_with_labels_still_exact(world):
    # MuJoCo's shadow pass needs the props as casters, so with realtime shadows MuJoCo draws them
    # and the label pass compares depth with the colour pass to within SAME_DEPTH.
    sim = Simulation(world, camera_spec_for(world, 64, 64), shadows="realtime")
    try:
        assert sim.renderer._props_cast_shadows
        for s in POSITIONS_M[:3]:
            sim.reset(Pose2(*world.trail.point_at(s)))
            with_rgb, labels_only = sim.render_front(), sim.render_front(rgb=False)
            assert (with_rgb.labels != labels_only.labels).mean() < 0.002  # ties at prop-ground contacts
            assert (with_rgb.labels >= HIGH_VEGETATION).sum() > 20
            assert _same_surface(with_rgb.depth, labels_only.depth, sim.renderer)
    finally:
        sim.close()


def test_culling_never_drops_a_visible_object(world):
    drawn_all = _frames(world, 96, cull=False, lod=False)
    culled = _frames(world, 96, cull=True, lod=False)
    for (ref, _), (cut, _) in zip(drawn_all, culled, strict=True):
        # Only geoms whose bounding sphere is under half a pixel may go: a handful of pixels.
        assert (ref.labels != cut.labels).mean() < 0.002
        for cls in np.unique(ref.labels):
            if (ref.labels == cls).sum() >= 4:
                assert (cut.labels == cls).sum() >= 0.9 * (ref.labels == cls).sum(), cls


def test_levels_of_detail_move_only_silhouette_pixels(world):
    full = _frames(world, 96, cull=True, lod=False)
    lod = _frames(world, 96, cull=True, lod=True)
    for (ref, _), (new, _) in zip(full, lod, strict=True):
        changed = ref.labels != new.labels
        assert changed.mean() < 0.01
        # Where labels agree the surface is the same: depth differs by well under a decimetre.
        same = ~changed & (ref.labels != SKY)
        assert np.median(np.abs(ref.depth[same] - new.depth[same])) < 0.02
        assert np.abs(ref.rgb.astype(int) - new.rgb).mean() < 2.0


def test_sky_pixels_are_exactly_those_that_hit_nothing(world):
    sim = Simulation(world, camera_spec_for(world, 96, 96))
    try:
        sim.reset(Pose2(*world.trail.point_at(20.0)))
        frame = sim.render_front()
        far = sim.renderer._far
        sky = frame.labels == SKY
        assert sky.any() and (~sky).any()
        assert np.all(frame.depth[sky] >= far * 0.999)
        assert np.all(frame.depth[~sky] < far)
        # Terrain beyond MuJoCo's skybox sphere (about 35 m) is drawn, not hidden by the sky.
        assert (frame.depth[~sky] > 40.0).any()
        # The sky colour is MuJoCo's skybox colour for each ray, within two grey levels.
        r = sim.renderer
        r._update_scene(sim.data, r._opt_front)
        r._scene.ngeom = 0
        viewport = mujoco.MjrRect(0, 0, 96, 96)
        mujoco.mjr_render(viewport, r._scene, r._con)
        skybox = np.zeros((96, 96, 3), np.uint8)
        mujoco.mjr_readPixels(skybox, None, viewport, r._con)
        diff = np.abs(np.flipud(skybox).astype(int) - frame.rgb)[sky]
        assert diff.max() <= 2
    finally:
        sim.close()


def test_sleeping_static_world_leaves_physics_bit_identical(world):
    trajectories = []
    for sleep in (True, False):
        sim = Simulation(world, camera_spec_for(world, 32, 32))
        if not sleep:
            sim.model.opt.enableflags &= ~int(mujoco.mjtEnableBit.mjENBL_SLEEP)
        sim.reset()
        qpos = []
        for k in range(120):
            sim.apply_action(0.4 * np.sin(k / 15), 0.7 if k < 90 else -1.0)
            sim.step_physics(20)
            qpos.append(sim.data.qpos.copy())
        trajectories.append(np.array(qpos))
        sim.close()
    assert np.abs(trajectories[0][-1, :2] - trajectories[0][0, :2]).max() > 5.0  # it drove
    np.testing.assert_array_equal(trajectories[0], trajectories[1])


def test_trail_long_is_a_kilometre_with_exact_labels():
    world = generate_world("trail_long", 0)
    assert world.trail.length_m >= 1000.0
    positions = (30.0, 480.0, 950.0)
    frames = _frames(world, 48, positions=positions)
    for with_rgb, labels_only in frames:
        np.testing.assert_array_equal(with_rgb.labels, labels_only.labels)
        # The ground just ahead of the bumper, on the camera's centre line, is the trail.
        assert with_rgb.labels[-3, 24] in (1, 2, 3)
    # Culling tests only the geoms of the grid cells within the frustum's reach: the frames are
    # those of testing every geom of the kilometre.
    sim = Simulation(world, camera_spec_for(world, 48, 48))
    try:
        renderer = sim.renderer
        for grid in (renderer._cull_grid, renderer._shadow_grid):
            n = len(grid._order)
            assert len(grid.near(sim.data.cam_xpos[0], renderer._reach)) < n / 5  # it does cut
            grid.near = lambda pos, reach, n=n: np.arange(n)
        for s, (ref, _) in zip(positions, frames, strict=True):
            sim.reset(Pose2(*world.trail.point_at(s)))
            every = sim.render_front()
            np.testing.assert_array_equal(every.rgb, ref.rgb)
            np.testing.assert_array_equal(every.labels, ref.labels)
    finally:
        sim.close()


@pytest.mark.parametrize("slices, stacks", [(BUILTIN_SLICES, BUILTIN_STACKS), (8, 4), (6, 4), (4, 2)])
def test_unit_sphere_meshes_are_closed_outward_and_inscribed(slices, stacks):
    vert, normal, face = unit_sphere(slices, stacks)
    np.testing.assert_allclose(np.linalg.norm(vert, axis=1), 1.0)
    np.testing.assert_allclose(normal, vert)
    assert len(face) == 2 * slices * (stacks - 1)
    edges = np.sort(np.concatenate([face[:, [0, 1]], face[:, [1, 2]], face[:, [2, 0]]]), axis=1)
    _, count = np.unique(edges, axis=0, return_counts=True)
    assert (count == 2).all()  # closed: every edge shared by two triangles
    a, b, c = vert[face[:, 0]], vert[face[:, 1]], vert[face[:, 2]]
    assert (np.einsum("ij,ij->i", np.cross(b - a, c - a), a + b + c) > 0).all()  # outward (CCW)
    # The error bound lies between the chord sag of a slice and the nearest face's.
    err = surface_error(vert, face)
    assert 1 - math.cos(math.pi / slices) <= err < 1 - math.cos(math.pi / slices) * math.cos(math.pi / stacks)


@pytest.mark.parametrize(
    "shape, size, max_colour_diff",
    [
        # Trunks: the built-in cylinder's side and caps in 40 triangles instead of 220.
        ("cylinder", (0.2, 1.0, 1.0), 2),
        # Ellipsoids: the built-in sphere's layout, as triangles where MuJoCo draws quads.
        ("ellipsoid", (0.6, 0.4, 0.9), 8),
    ],
)
def test_finest_prop_meshes_draw_the_built_in_surfaces(shape, size, max_colour_diff):
    # The same silhouette and depth at every pixel as MuJoCo's own shape; colours differ only by
    # how the lighting is interpolated across the facets.
    if shape == "cylinder":
        mesh_arrays, scale = unit_cylinder(BUILTIN_SLICES), np.array([size[0], size[0], size[1]])
        assert surface_error(*mesh_arrays[::2]) == pytest.approx(1 - math.cos(math.pi / BUILTIN_SLICES))
        geom_type, geom_size = mujoco.mjtGeom.mjGEOM_CYLINDER, [size[0], size[1], 0.0]
    else:
        mesh_arrays, scale = unit_sphere(BUILTIN_SLICES, BUILTIN_STACKS), np.array(size)
        geom_type, geom_size = mujoco.mjtGeom.mjGEOM_ELLIPSOID, list(size)
    spec = mujoco.MjSpec()
    spec.visual.quality.numslices, spec.visual.quality.numstacks = BUILTIN_SLICES, BUILTIN_STACKS
    spec.visual.global_.offwidth = spec.visual.global_.offheight = 96
    vert, normal, face = split_for_mujoco_shading(*mesh_arrays)
    mesh = spec.add_mesh(name="m")
    mesh.uservert, mesh.usernormal, mesh.userface = vert.ravel(), normal.ravel(), face.ravel()
    spec.worldbody.add_geom(type=geom_type, size=geom_size, euler=[0.3, 0.0, 0.4])
    spec.worldbody.add_camera(name="c", pos=[0.0, -3.0, 1.0], xyaxes=[1, 0, 0, 0, 0.3, 1], fovy=60)
    model = spec.compile()
    shared_context().make_current()
    con = mujoco.MjrContext(model, mujoco.mjtFontScale.mjFONTSCALE_50)
    try:
        mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN, con)
        data = mujoco.MjData(model)
        mujoco.mj_forward(model, data)
        scn, cam = mujoco.MjvScene(model, 10), mujoco.MjvCamera()
        cam.type, cam.fixedcamid = mujoco.mjtCamera.mjCAMERA_FIXED, 0
        viewport = mujoco.MjrRect(0, 0, 96, 96)
        images = []
        for as_mesh in (False, True):
            mujoco.mjv_updateScene(
                model, data, mujoco.MjvOption(), None, cam, mujoco.mjtCatBit.mjCAT_ALL, scn
            )
            if as_mesh:
                g = scn.geoms[0]
                g.type, g.dataid = mujoco.mjtGeom.mjGEOM_MESH, 2 * model.mesh("m").id
                g.mat[:] = g.mat * scale
            mujoco.mjr_render(viewport, scn, con)
            rgb, depth = np.zeros((96, 96, 3), np.uint8), np.zeros((96, 96), np.float32)
            mujoco.mjr_readPixels(rgb, depth, viewport, con)
            images.append((rgb.astype(int), depth))
    finally:
        con.free()
    (rgb0, z0), (rgb1, z1) = images
    assert (z0 < 1).sum() > 500  # the shape fills a good part of the frame
    np.testing.assert_array_equal(z0 < 1, z1 < 1)  # the same silhouette
    assert np.abs(z0 - z1).max() <= SAME_DEPTH  # the same surface (rounding of other triangles)
    assert np.abs(rgb0 - rgb1).max() <= max_colour_diff
    assert np.abs(rgb0 - rgb1).mean() < 0.2


def test_meshes_split_where_mujoco_shades_flat():
    # MuJoCo's renderer shades a mesh corner with its face's normal where the vertex normal is more
    # than about 37 degrees off; the split meshes carry that normal, so a renderer drawing their
    # vertices with their own normals shades as MuJoCo does, and MuJoCo shades them as given.
    vert, normal, face = unit_sphere(4, 2)  # an octahedron-like sphere: every corner flat
    v2, n2, f2 = split_for_mujoco_shading(vert, normal, face)
    assert len(v2) == 3 * len(face)
    np.testing.assert_allclose(v2[f2], vert[face])  # the same triangles
    a, b, c = v2[f2[:, 0]], v2[f2[:, 1]], v2[f2[:, 2]]
    flat = np.cross(b - a, c - a)
    flat /= np.linalg.norm(flat, axis=1, keepdims=True)
    np.testing.assert_allclose(n2[f2], np.repeat(flat[:, None, :], 3, axis=1), atol=1e-12)
    again = split_for_mujoco_shading(v2, n2, f2)
    np.testing.assert_array_equal(again[2], f2)  # its own result
    v3, _, _ = split_for_mujoco_shading(*unit_sphere(BUILTIN_SLICES, BUILTIN_STACKS))
    assert len(v3) == len(unit_sphere(BUILTIN_SLICES, BUILTIN_STACKS)[0])  # smooth enough: shared


def test_prop_levels_of_detail_stay_under_half_a_pixel(world):
    sim = Simulation(world, camera_spec_for(world, 96, 96))
    try:
        renderer, props = sim.renderer, sim.renderer._props
        chosen = []
        levels_of = renderer._prop_levels
        renderer._prop_levels = lambda pos, focal, rows: (
            chosen.append((pos, rows, levels_of(pos, focal, rows))) or chosen[-1][2]
        )
        coarse = drawn = 0
        for s in POSITIONS_M:
            chosen.clear()
            sim.reset(Pose2(*world.trail.point_at(s)))
            sim.render_front()
            ((cam, rows, levels),) = chosen
            drawn += len(rows)
            for row, level in zip(rows, levels, strict=True):
                assert props.mesh[row, level] >= 0
                if level:
                    coarse += 1
                    dist = np.linalg.norm(props.centre[row] - cam) - props.radius[row]
                    assert props.error_m[row, level] * renderer._camera.focal_px <= LOD_MAX_ERROR_PX * dist
                if (
                    level + 1 < props.mesh.shape[1] and props.mesh[row, level + 1] >= 0
                ):  # the coarsest that passes
                    dist = np.linalg.norm(props.centre[row] - cam) - props.radius[row]
                    assert props.error_m[row, level + 1] * renderer._camera.focal_px > LOD_MAX_ERROR_PX * dist
        assert drawn >= 15 and coarse >= 10  # the far props do get coarser
    finally:
        sim.close()


@pytest.mark.parametrize("scenario, seed", [("trail_easy", 2), ("rock_on_trail", 0)])
def test_props_drawn_outside_mujoco_look_as_mujoco_draws_them(scenario, seed):
    # The renderer draws the props itself, lit as MuJoCo lights them, in one call. With the sun's
    # shadow pass on it must let MuJoCo draw them instead (its shadow casters); forcing that path
    # gives MuJoCo's own image of the same triangles to compare with: the same labels, the same
    # depth to the z-buffer's rounding, the same colours but for rounding in the lighting.
    # rock_on_trail has a log (a capsule).
    world = generate_world(scenario, seed)
    ours = Simulation(world, camera_spec_for(world, 96, 96))
    theirs = Simulation(world, camera_spec_for(world, 96, 96))
    try:
        theirs.renderer._props_cast_shadows = True
        classes = set()
        for s in (5.0, 20.0, 35.0):
            frames = []
            for sim in (ours, theirs):
                sim.reset(Pose2(*world.trail.point_at(s)))
                frames.append(sim.render_front())
            a, b = frames
            assert (a.labels == b.labels).mean() > 0.999
            assert _same_surface(a.depth, b.depth, ours.renderer)
            diff = np.abs(a.rgb.astype(int) - b.rgb)
            assert diff.mean() < 0.2 and np.percentile(diff, 99.9) <= 2
            prop = a.labels >= HIGH_VEGETATION  # classes only props have: vegetation, obstacles
            assert prop.sum() > 50
            classes |= set(np.unique(a.labels[prop]).tolist())
        if scenario == "rock_on_trail":
            log = [
                g
                for g in ours.built.obstacle_geoms
                if ours.model.geom_type[g] == mujoco.mjtGeom.mjGEOM_CAPSULE
            ]
            assert log and ours.renderer._props.row[log[0]] >= 0
        assert len(classes) >= 2
    finally:
        ours.close()
        theirs.close()


def test_capsule_and_box_meshes_are_closed_and_outward():
    for vert, _, face in (capsule_mesh(0.2, 1.5, BUILTIN_SLICES, BUILTIN_STACKS), unit_box()):
        edges = np.sort(np.concatenate([face[:, [0, 1]], face[:, [1, 2]], face[:, [2, 0]]]), axis=1)
        _, count = np.unique(edges, axis=0, return_counts=True)
        if len(vert) != 24:  # the cube has its own vertices per face: closed as a surface, not by index
            assert (count == 2).all()
        a, b, c = vert[face[:, 0]], vert[face[:, 1]], vert[face[:, 2]]
        assert (np.einsum("ij,ij->i", np.cross(b - a, c - a), a + b + c) > 0).all()
    vert = capsule_mesh(0.2, 1.5, BUILTIN_SLICES, BUILTIN_STACKS)[0]
    assert vert[:, 2].min() == pytest.approx(-1.7) and vert[:, 2].max() == pytest.approx(1.7)
    assert np.hypot(vert[:, 0], vert[:, 1]).max() == pytest.approx(0.2)
    with pytest.raises(ValueError, match="even"):
        capsule_mesh(0.2, 1.5, 10, 5)


def test_no_exception_at_exit_without_close():
    code = (
        "import gymnasium as gym, offroad_sim\n"
        "env = gym.make('OffroadSim/TrailNav-v0', obs_type='labels', camera_width=32, camera_height=32)\n"
        "env.reset(seed=0)\n"
        "env.step([0.0, 0.5])\n"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    assert "Exception ignored" not in done.stderr, done.stderr
