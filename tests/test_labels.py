"""Ground-truth labels are exact: a camera straight down on a known raster, props at known places."""

from __future__ import annotations

import numpy as np
import pytest

from offroad_sim.classes import GRASS, LOW_VEGETATION, OBSTACLE, PUDDLE, ROUGH_TRAIL, SKY, SMOOTH_TRAIL
from offroad_sim.geometry import CameraSpec
from offroad_sim.sim.simulation import Simulation
from offroad_sim.sim.texture import GROUND_COLOURS
from offroad_sim.world import Pose2
from tests.worlds import make_world, rock

DOWN = CameraSpec(width=96, height=96, fovy_deg=60.0, height_m=6.0, forward_m=1.0, pitch_deg=90.0)


def _quadrant_raster(size_m: float = 64.0, rc: float = 0.1) -> np.ndarray:
    """Asymmetric pattern: NE smooth trail, NW rough trail, SW grass, SE low vegetation, a puddle disc."""
    n = round(size_m / rc)
    c = (np.arange(n) + 0.5) * rc - size_m / 2
    x, y = np.meshgrid(c, c)  # row = y (south first), col = x
    out = np.where(
        y >= 0, np.where(x >= 0, SMOOTH_TRAIL, ROUGH_TRAIL), np.where(x >= 0, LOW_VEGETATION, GRASS)
    )
    out[(x - 1.0) ** 2 + (y + 1.5) ** 2 < 0.6**2] = PUDDLE
    return out.astype(np.uint8)


@pytest.fixture(scope="module")
def down_sim():
    world = make_world(classes=_quadrant_raster())
    sim = Simulation(world, DOWN, shadows="off")
    sim.reset(Pose2(-1.0, 0.0, 0.0))  # camera 1 m ahead of the rear axle: right above the origin
    yield sim
    sim.close()


def test_top_down_labels_match_the_raster(down_sim):
    sim = down_sim
    frame = sim.render_front()
    assert frame.labels.shape == (96, 96) and frame.labels.dtype == np.uint8
    assert frame.depth.dtype == np.float32 and frame.rgb.shape == (96, 96, 3)
    # Independent expectation: rays from the camera's actual pose onto the flat ground z = 0.
    d = sim.data
    cam = sim.built.front_camera
    pos, rot = d.cam_xpos[cam], d.cam_xmat[cam].reshape(3, 3)
    rays = DOWN.rays_camera * np.array([1.0, -1.0, -1.0]) @ rot.T
    t = -pos[2] / rays[..., 2]
    hit = pos + rays * t[..., None]
    expected = sim.world.ground_class_at(hit[..., 0], hit[..., 1])
    # Only a pixel whose ground point lies within the depth buffer's precision (~1 mm) of a cell
    # boundary may differ: allow at most 0.1 % of the pixels.
    agree = np.mean(frame.labels == expected)
    assert agree >= 0.999, agree
    # Depth is planar z in metres: the ground lies camera-height below the lens.
    assert np.median(frame.depth) == pytest.approx(pos[2], rel=0.01)
    # Every pixel whose ray hits the north-east quadrant is smooth trail.
    ne = (hit[..., 0] > 0.3) & (hit[..., 1] > 0.3)
    assert np.all(frame.labels[ne] == SMOOTH_TRAIL)
    assert (frame.labels == PUDDLE).sum() > 20


def test_texture_drapes_the_right_way_round(down_sim):
    sim = down_sim
    frame = sim.render_front()
    rgb = frame.rgb.astype(float) / 255.0
    for cls in (SMOOTH_TRAIL, ROUGH_TRAIL, GRASS, LOW_VEGETATION):
        mask = frame.labels == cls
        assert mask.sum() > 200
        mean = rgb[mask].mean(axis=0)
        # The rendered colour of each labelled region is nearest to that class's texture colour.
        dists = {
            c: np.linalg.norm(mean / mean.sum() - np.array(col) / sum(col))
            for c, col in GROUND_COLOURS.items()
        }
        assert min(dists, key=dists.get) == cls, (cls, dists)


def test_props_at_known_places_are_labelled_from_the_segmentation_pass():
    world = make_world(props=(rock(3.0, 0.0, radius=0.6),))
    cam = CameraSpec(width=128, height=96, fovy_deg=60.0, height_m=1.6, forward_m=1.2, pitch_deg=10.0)
    sim = Simulation(world, cam, shadows="off")
    try:
        sim.reset(Pose2(-6.0, 0.0, 0.0))  # rock 9 m ahead on the centre line
        frame = sim.render_front()
        rows, cols = np.nonzero(frame.labels == OBSTACLE)
        assert len(rows) > 30
        # Centred horizontally, at the row where the pinhole model projects the rock's centre.
        assert abs(cols.mean() - 64) < 3
        fwd, up = 9.0 - cam.forward_m, 0.48 - cam.height_m
        p = np.radians(cam.pitch_deg)
        zc, yc = fwd * np.cos(p) - up * np.sin(p), -fwd * np.sin(p) - up * np.cos(p)
        assert rows.mean() == pytest.approx(cam.height / 2 + cam.focal_px * yc / zc, abs=2.5)
        # Its pixels are nearer than the ground behind it: depth ~ 9 m - 1.2 m - radius.
        assert 6.5 < np.median(frame.depth[frame.labels == OBSTACLE]) < 8.5
        assert (frame.labels == SKY).sum() > 0 and frame.labels[0].tolist() == [SKY] * 128
        # Turn away: the rock leaves the view.
        sim.reset(Pose2(-6.0, 0.0, np.pi / 2))
        assert not (sim.render_front().labels == OBSTACLE).any()
    finally:
        sim.close()


def test_closing_one_simulation_leaves_another_intact():
    world = make_world(props=(rock(3.0, 1.0),))
    a = Simulation(world, CameraSpec(width=64, height=64), shadows="off")
    b = Simulation(world, CameraSpec(width=64, height=64), shadows="off")
    a.render_front()
    before = b.render_front()
    a.close()
    after = b.render_front()
    b.close()
    assert np.array_equal(before.depth, after.depth) and np.array_equal(before.labels, after.labels)


def test_rendering_is_deterministic():
    world = make_world(props=(rock(3.0, 1.0),))
    frames = []
    for _ in range(2):
        sim = Simulation(world, CameraSpec(width=64, height=64), shadows="off")
        sim.reset(Pose2(-5.0, 0.0, 0.1))
        frames.append(sim.render_front())
        sim.close()
    assert np.array_equal(frames[0].rgb, frames[1].rgb)
    assert np.array_equal(frames[0].labels, frames[1].labels)
    assert np.array_equal(frames[0].depth, frames[1].depth)
