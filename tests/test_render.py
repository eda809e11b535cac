"""The fast renderer keeps labels exact: culling, levels of detail, the props-only label pass, the sky."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

from offroad_sim.classes import SKY
from offroad_sim.sim.gl import mujoco
from offroad_sim.sim.simulation import Simulation, camera_spec_for
from offroad_sim.world import Pose2, generate_world

POSITIONS_M = (3.0, 18.0, 33.0, 48.0, 63.0)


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
    # With RGB, labels come from a props-only segmentation pass compared in depth with the colour
    # pass; without RGB, from one segmentation pass of everything. Both must agree pixel for pixel.
    for with_rgb, labels_only in _frames(world, 64):
        assert labels_only.rgb is None
        np.testing.assert_array_equal(with_rgb.labels, labels_only.labels)
        np.testing.assert_array_equal(with_rgb.confounder_mask, labels_only.confounder_mask)
        np.testing.assert_array_equal(with_rgb.depth, labels_only.depth)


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
    frames = _frames(world, 48, positions=(30.0, 480.0, 950.0))
    for with_rgb, labels_only in frames:
        np.testing.assert_array_equal(with_rgb.labels, labels_only.labels)
        # The ground just ahead of the bumper, on the camera's centre line, is the trail.
        assert with_rgb.labels[-3, 24] in (1, 2, 3)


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
