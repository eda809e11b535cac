"""Traversability on hand-made label maps with known answers."""

from __future__ import annotations

import dataclasses
import math
import subprocess
import sys

import numpy as np
import pytest

from offroad_sim.classes import GRASS, HIGH_VEGETATION, OBSTACLE, PUDDLE, ROUGH_TRAIL, SKY, SMOOTH_TRAIL
from offroad_sim.geometry import CameraSpec
from offroad_sim.traversability import (
    TraversabilityConfig,
    centroid_heading,
    estimate,
    fit_path,
    hazard_pixels,
    heading_error_deg,
    near_field_hazard,
    raised_pixels,
)
from offroad_sim.vehicle import CORRIDOR

CAMERA = CameraSpec()  # 128 x 128
H, W = CAMERA.height, CAMERA.width


def blank(fill: int = HIGH_VEGETATION) -> np.ndarray:
    return np.full((H, W), fill, dtype=np.uint8)


def flat_ground_depth(camera: CameraSpec) -> tuple[np.ndarray, np.ndarray]:
    """Planar depth [m] of the ground plane z = 0 and the mask of pixels that see it (others at 1000 m).

    Camera rays have unit z in the camera frame, so the ray parameter t that reaches z = 0 from the lens
    (origin_z + t * dir_z = 0) is already the planar depth.
    """
    dirs_z = camera.rays_vehicle[..., 2]
    ground = dirs_z < -1e-6
    depth = np.full(dirs_z.shape, 1000.0)
    depth[ground] = -camera.height_m / dirs_z[ground]
    return depth.astype(np.float32), ground


def ray_cast(camera: CameraSpec, wall_x_m: float, wall_h_m: float, wall_half_w_m: float = 0.4,
             ramp_from_m: float = math.inf, grade: float = 0.0) -> np.ndarray:  # fmt: skip
    """Planar depth [m] of ground z = 0 that climbs at ``grade`` beyond ``ramp_from_m``, with a wall
    ``wall_h_m`` high across |y| <= ``wall_half_w_m`` at x = ``wall_x_m`` (vehicle frame); 1000 m for sky.

    Rays have unit z in the camera frame, so the ray parameter of a hit is its planar depth."""
    d = camera.rays_vehicle
    ox, oz = camera.forward_m, camera.height_m
    with np.errstate(divide="ignore", invalid="ignore"):
        t = np.where(d[..., 2] < 0.0, -oz / d[..., 2], np.inf)
        # the ramp z = grade * (x - ramp_from): oz + t dz = grade (ox + t dx - ramp_from)
        t_ramp = (grade * (ox - ramp_from_m) - oz) / (d[..., 2] - grade * d[..., 0])
        on_ramp = (t_ramp > 0.0) & (ox + t_ramp * d[..., 0] > ramp_from_m)
        t = np.where(on_ramp & (t_ramp < t) | on_ramp & ~np.isfinite(t), t_ramp, t)
        t = np.where((ox + t * d[..., 0] < ramp_from_m) | on_ramp, t, np.inf)
        t_wall = (wall_x_m - ox) / d[..., 0]
        z_wall = oz + t_wall * d[..., 2]
        hit_wall = (t_wall > 0.0) & (t_wall < t) & (z_wall >= 0.0) & (z_wall <= wall_h_m)
        hit_wall &= np.abs(t_wall * d[..., 1]) <= wall_half_w_m
    t = np.where(hit_wall, t_wall, t)
    return np.where(np.isfinite(t), t, 1000.0).astype(np.float32)


def scene_with_box(
    x_range: tuple[float, float], y_range: tuple[float, float]
) -> tuple[np.ndarray, np.ndarray, int]:
    """Smooth-trail ground and sky, with obstacle labels on the ground inside an x/y box [m]."""
    depth, ground = flat_ground_depth(CAMERA)
    points = CAMERA.backproject(depth)
    labels = np.where(ground, SMOOTH_TRAIL, SKY).astype(np.uint8)
    box = (
        ground
        & (points[..., 0] > x_range[0])
        & (points[..., 0] < x_range[1])
        & (points[..., 1] > y_range[0])
        & (points[..., 1] < y_range[1])
    )
    labels[box] = OBSTACLE
    return labels, depth, int(box.sum())


def test_vertical_strip_presence_occupancy_path_and_heading():
    labels = blank()
    labels[:30] = SKY
    labels[:, 54:74] = SMOOTH_TRAIL  # centred at column 64.0 (pixel centres at j + 0.5)
    est = estimate(labels, CAMERA)

    assert est.presence
    assert est.trail_pixels == 20 * H
    assert est.occupancy_image == pytest.approx(20 * H / (H * W))
    assert est.occupancy_ground == pytest.approx(20 * H / (H * W - 30 * (W - 20)))
    path = est.path
    assert path is not None and path.degree == 2
    np.testing.assert_allclose(np.polyval(path.coefficients, np.arange(H) + 0.5), 64.0, atol=1e-6)
    assert path.rows[0] == H - 0.5 and path.rows[-1] == 0.5  # bottom to top
    assert path.length_px == pytest.approx(H - 1)
    assert path.mean_abs_curvature_per_px == pytest.approx(0.0, abs=1e-9)
    assert est.heading is not None and est.heading.smooth_only
    assert est.heading_deg == pytest.approx(0.0, abs=1e-9)


def test_tilted_strip_heading_matches_hand_computed_centroid():
    labels = blank()
    for i in range(64, H):
        a = 54 + (127 - i) // 2  # shifts right going up the image
        labels[i, a : a + 20] = SMOOTH_TRAIL
    heading = centroid_heading(labels)
    # Centroid: row (64 + 127) / 2 + 0.5 = 96; column mean(a) + 20 / 2 = 54 + 15.5 + 10 = 79.5.
    assert heading is not None
    assert heading.centroid_row == pytest.approx(96.0)
    assert heading.centroid_col == pytest.approx(79.5)
    assert heading.angle_deg == pytest.approx(math.degrees(math.atan2(79.5 - 64.0, 128.0 - 96.0)))
    assert heading.angle_deg > 0.0


def test_heading_falls_back_to_rough_trail_without_smooth_trail():
    labels = blank()
    labels[:, 84:104] = ROUGH_TRAIL  # centroid (row 64, col 94)
    heading = centroid_heading(labels)
    assert heading is not None and not heading.smooth_only
    assert heading.angle_deg == pytest.approx(math.degrees(math.atan2(30.0, 64.0)))

    labels[:, 54:74] = SMOOTH_TRAIL  # smooth trail present: the rough strip is ignored
    heading = centroid_heading(labels)
    assert heading is not None and heading.smooth_only
    assert heading.angle_deg == pytest.approx(0.0, abs=1e-9)


def test_no_trail_means_no_presence_path_or_heading():
    labels = blank(GRASS)
    labels[:40] = SKY
    est = estimate(labels, CAMERA)
    assert not est.presence
    assert est.heading is None and math.isnan(est.heading_deg)
    assert est.path is None and est.path_ground_m.shape == (0, 2)
    assert est.occupancy_ground == pytest.approx(1.0)
    trail = blank()
    trail[:, 54:74] = SMOOTH_TRAIL
    assert math.isnan(heading_error_deg(labels, trail))
    assert math.isnan(heading_error_deg(trail, labels))


def test_heading_error_between_two_known_maps():
    centred = blank()
    centred[64:, 54:74] = SMOOTH_TRAIL  # centroid (96, 64): 0 deg
    right = blank()
    right[64:, 86:106] = SMOOTH_TRAIL  # centroid (96, 96): atan2(32, 32) = 45 deg
    assert heading_error_deg(centred, right) == pytest.approx(45.0)
    assert heading_error_deg(right, centred) == pytest.approx(45.0)


def test_quadratic_trail_is_recovered():
    labels = blank()
    for i in range(H):
        centre = 40.0 + 0.004 * (i + 0.5) ** 2
        left = int(round(centre - 8.0))
        labels[i, left : left + 16] = SMOOTH_TRAIL
    path = fit_path(labels)
    assert path is not None and path.degree == 2
    a, b, c = path.coefficients
    assert a == pytest.approx(0.004, abs=2e-4)
    assert b == pytest.approx(0.0, abs=0.03)
    assert c == pytest.approx(40.0, abs=0.7)
    rows = np.arange(H) + 0.5
    np.testing.assert_allclose(np.polyval(path.coefficients, rows), 40.0 + 0.004 * rows**2, atol=0.7)
    assert path.mean_abs_curvature_per_px > 1e-3


def test_degenerate_trails_lower_the_degree_or_give_no_path():
    labels = blank()
    labels[100:102, 40:60] = SMOOTH_TRAIL  # two rows, 40 pixels
    assert fit_path(labels) is None
    path = fit_path(labels, config=TraversabilityConfig(min_path_rows=2))
    assert path is not None and path.degree == 1
    np.testing.assert_allclose(path.cols, 50.0)

    labels = blank()
    labels[100:103, 40:60] = SMOOTH_TRAIL
    path = fit_path(labels, config=TraversabilityConfig(path_degree=5))
    assert path is not None and path.degree == 2

    labels = blank()
    labels[100, 10:120] = SMOOTH_TRAIL  # one row only
    assert fit_path(labels, config=TraversabilityConfig(min_path_rows=2)) is None


def test_path_uses_the_largest_component_and_optionally_puddles():
    labels = blank()
    labels[64:, 54:74] = SMOOTH_TRAIL
    labels[:40, 54:74] = SMOOTH_TRAIL  # smaller, disconnected
    labels[40:64, 54:74] = PUDDLE
    path = fit_path(labels)
    assert path is not None and path.rows[-1] == 64.5
    path = fit_path(labels, config=TraversabilityConfig(include_puddle_in_path=True))
    assert path is not None and path.rows[-1] == 0.5


def test_low_confidence_half_barely_moves_the_fit():
    labels = blank()
    labels[64:, 40:64] = SMOOTH_TRAIL  # bottom half centred at 52
    labels[:64, 56:80] = SMOOTH_TRAIL  # top half centred at 68, touching the bottom half
    config = TraversabilityConfig(path_degree=0)
    uniform = fit_path(labels, config=config)
    confidence = np.ones((H, W))
    confidence[:64] = 0.01
    weighted = fit_path(labels, confidence=confidence, config=config)
    assert uniform is not None and weighted is not None
    assert uniform.coefficients[0] == pytest.approx(60.0)
    assert weighted.coefficients[0] == pytest.approx((52.0 + 68.0 * 0.01) / 1.01)


def test_obstacle_in_the_corridor_fires_the_hazard_at_its_distance():
    labels, depth, count = scene_with_box((4.5, 5.5), (-0.3, 0.3))
    assert count > 0
    for d in (depth, None):  # measured depth, then the flat-ground approximation
        hazard = near_field_hazard(labels, CAMERA, speed_mps=0.0, depth=d)
        assert hazard.detected
        assert hazard.distance_m == pytest.approx(4.5 - CORRIDOR.front_offset_m, abs=0.15)
        assert hazard.grid.non_traversable.sum() == hazard_pixels(labels).sum()
        assert hazard.corridor_length_m == CORRIDOR.length_m(0.0)
        raw = near_field_hazard(labels, CAMERA, depth=d, config=TraversabilityConfig(hazard_erode_px=0))
        assert raw.grid.non_traversable.sum() == count
    est = estimate(labels, CAMERA, depth=depth)
    assert est.hazard.detected


def test_obstacle_beside_the_corridor_does_not_fire():
    labels, depth, count = scene_with_box((4.5, 5.5), (1.7, 2.3))  # 2 m to the left
    assert count > 0
    hazard = near_field_hazard(labels, CAMERA, depth=depth)
    assert hazard.grid.non_traversable.sum() == hazard_pixels(labels).sum()
    assert not hazard.detected and hazard.distance_m == math.inf


def test_obstacle_beyond_the_corridor_fires_only_at_high_speed():
    near_edge = 8.0
    assert CORRIDOR.front_offset_m + CORRIDOR.length_m(0.0) < near_edge
    assert CORRIDOR.front_offset_m + CORRIDOR.length_m(6.0) > near_edge + 1.0
    labels, depth, _ = scene_with_box((near_edge, near_edge + 1.0), (-0.5, 0.5))
    assert not near_field_hazard(labels, CAMERA, speed_mps=0.0, depth=depth).detected
    fast = near_field_hazard(labels, CAMERA, speed_mps=6.0, depth=depth)
    assert fast.detected
    # The nearest counted pixel lies within two image rows (about 0.3 m each here) beyond the near
    # edge: the box's bottom row is dropped (hazard_erode_px).
    assert near_edge - CORRIDOR.front_offset_m <= fast.distance_m < near_edge - CORRIDOR.front_offset_m + 0.6


def test_hazard_rejects_isolated_and_low_confidence_pixels():
    labels, depth, _ = scene_with_box((4.5, 5.5), (-0.3, 0.3))
    confidence = np.where(labels == OBSTACLE, 0.2, 1.0)
    ungated = TraversabilityConfig(hazard_min_confidence=0.0)
    assert near_field_hazard(labels, CAMERA, depth=depth, confidence=confidence, config=ungated).detected
    gated = near_field_hazard(labels, CAMERA, depth=depth, confidence=confidence)  # default gate 0.95
    assert not gated.detected
    # The gated-out pixels are counted apart, so a cell holding them is not taken for free ground.
    assert gated.grid.non_traversable.sum() == 0
    assert (
        gated.grid.unconfident.sum()
        == near_field_hazard(
            labels, CAMERA, depth=depth, confidence=confidence, config=ungated
        ).grid.non_traversable.sum()
        > 0
    )
    sure = np.where(labels == OBSTACLE, 0.95, 1.0)
    assert near_field_hazard(labels, CAMERA, depth=depth, confidence=sure).detected

    single = np.where(labels == OBSTACLE, SMOOTH_TRAIL, labels).astype(np.uint8)
    rows, cols = np.nonzero(labels == OBSTACLE)
    single[rows[0], cols[0]] = OBSTACLE
    assert not near_field_hazard(single, CAMERA, depth=depth).detected


def test_path_ground_projection_of_a_centred_strip_runs_straight_ahead():
    depth, ground = flat_ground_depth(CAMERA)
    labels = np.where(ground, GRASS, SKY).astype(np.uint8)
    labels[:, 54:74] = SMOOTH_TRAIL
    with_depth = estimate(labels, CAMERA, depth=depth).path_ground_m
    flat = estimate(labels, CAMERA).path_ground_m
    centre = CAMERA.ground_points(np.arange(H) + 0.5, np.full(H, W / 2.0))
    in_range = np.hypot(centre[:, 0], centre[:, 1]) <= TraversabilityConfig().far_limit_m
    assert 0 < in_range.sum() < ground[:, 64].sum()
    assert with_depth.shape == (int(in_range.sum()), 2)
    np.testing.assert_allclose(with_depth, flat, atol=1e-4)
    np.testing.assert_allclose(with_depth[:, 1], 0.0, atol=1e-6)
    assert np.all(np.diff(with_depth[:, 0]) > 0.0)  # near to far
    assert with_depth[0, 0] == pytest.approx(
        CAMERA.ground_points(np.array([H - 0.5]), np.array([W / 2]))[0, 0]
    )


def test_near_class_share_counts_the_surface_under_the_near_path():
    labels = blank()
    labels[:, 44:84] = SMOOTH_TRAIL
    labels[110:, 60:68] = PUDDLE  # inside the trail, near the vehicle
    labels[:, 30:44] = GRASS  # beside the trail: not under the path
    ground_x = CAMERA.ground_points(np.arange(H) + 0.5, np.full(H, W / 2.0))[:, 0]
    near_rows = int(np.sum(ground_x <= TraversabilityConfig().near_field_m))
    assert 0 < near_rows < H - 18
    share = estimate(labels, CAMERA).near_class_share
    assert share[PUDDLE] == pytest.approx(8 * 18 / (40 * near_rows))
    assert share[SMOOTH_TRAIL] == pytest.approx(1.0 - 8 * 18 / (40 * near_rows))
    assert share[GRASS] == 0.0


def test_shape_mismatch_is_rejected():
    with pytest.raises(ValueError):
        estimate(np.zeros((64, 64), dtype=np.uint8), CAMERA)
    with pytest.raises(ValueError):
        estimate(blank(), CAMERA, depth=np.ones((64, 64), dtype=np.float32))


def test_traversability_imports_neither_mujoco_nor_torch():
    code = (
        "import sys, offroad_sim.traversability, offroad_sim.control; "
        "sys.exit(bool({'mujoco', 'torch'} & set(sys.modules)))"
    )
    assert subprocess.run([sys.executable, "-c", code], check=False).returncode == 0


def test_hazard_pixels_drop_the_bottom_row_of_each_region():
    """A segmenter's region spills a pixel onto the ground in front of an object; that row, placed
    with the ground's depth, would put the object nearer than it is."""
    labels = blank(SMOOTH_TRAIL)
    labels[50:60, 20:30] = OBSTACLE
    labels[90, 60:70] = HIGH_VEGETATION  # a one-pixel-high sliver: no hazard pixel below it
    kept = hazard_pixels(labels)
    assert kept[50:59, 20:30].all() and not kept[59, 20:30].any()
    assert not kept[90].any() and kept.sum() == 90
    raw = hazard_pixels(labels, TraversabilityConfig(hazard_erode_px=0))
    assert raw.sum() == 110
    with pytest.raises(ValueError, match="hazard_erode_px"):
        TraversabilityConfig(hazard_erode_px=-1)
    with pytest.raises(ValueError, match="hazard_side_margin_m"):
        TraversabilityConfig(hazard_side_margin_m=2.0)


def _trail_labels(depth: np.ndarray) -> np.ndarray:
    return np.where(depth < 1000.0, SMOOTH_TRAIL, SKY).astype(np.uint8)


def test_a_trail_coloured_rock_face_is_a_hazard_with_depth():
    """The segmenter labels a rock the colour of the trail as trail; depth shows it rise."""
    depth = ray_cast(CAMERA, wall_x_m=4.5, wall_h_m=0.3)
    labels = _trail_labels(depth)
    hazard = near_field_hazard(labels, CAMERA, depth=depth)
    assert hazard.detected
    assert hazard.distance_m == pytest.approx(4.5 - CORRIDOR.front_offset_m, abs=0.25)
    assert hazard.grid.raised.sum() == hazard.grid.non_traversable.sum() > 10
    # Without depth, or with the test off, the same labels are free trail.
    assert not near_field_hazard(labels, CAMERA).detected
    assert near_field_hazard(labels, CAMERA).grid.raised is None
    off = TraversabilityConfig(obstacle_min_rise_m=0.0)
    assert not near_field_hazard(labels, CAMERA, depth=depth, config=off).detected
    # Labelled obstacle, the face counts once, as a label hit: nothing is added for its rise.
    points = CAMERA.backproject(depth)
    face = (np.abs(points[..., 0] - 4.5) < 1e-3) & (points[..., 2] > 1e-3)
    labelled = np.where(face, OBSTACLE, labels).astype(np.uint8)
    seen = near_field_hazard(labelled, CAMERA, depth=depth)
    assert seen.detected and seen.grid.raised.sum() == 0


def test_with_hazard_needs_rise_a_flat_obstacle_label_brakes_for_nothing():
    """A shadow the segmenter took for an obstacle lies flat on the ground: with the gate only the
    pixels that rise count, so it does not brake, and a real face (labelled obstacle or trail) does."""
    rising = TraversabilityConfig(hazard_needs_rise=True)
    ground = ray_cast(CAMERA, wall_x_m=50.0, wall_h_m=0.0)
    points = CAMERA.backproject(ground)
    patch = (np.abs(points[..., 0] - 4.5) < 0.6) & (np.abs(points[..., 1]) < 0.5) & (ground < 1000.0)
    shadow = np.where(patch, OBSTACLE, _trail_labels(ground)).astype(np.uint8)
    assert near_field_hazard(shadow, CAMERA, depth=ground).detected  # without the gate it brakes
    gated = near_field_hazard(shadow, CAMERA, depth=ground, config=rising)
    assert not gated.detected and gated.grid.non_traversable.sum() == 0
    # The same labels without depth: the gate cannot apply, the label decides.
    assert near_field_hazard(shadow, CAMERA, config=rising).detected

    rock = ray_cast(CAMERA, wall_x_m=4.5, wall_h_m=0.3)
    rock_points = CAMERA.backproject(rock)
    face = (np.abs(rock_points[..., 0] - 4.5) < 1e-3) & (rock_points[..., 2] > 1e-3)
    labelled = np.where(face, OBSTACLE, _trail_labels(rock)).astype(np.uint8)
    plain, gated = (
        near_field_hazard(labelled, CAMERA, depth=rock, config=c) for c in (TraversabilityConfig(), rising)
    )
    assert gated.detected and gated.distance_m == pytest.approx(plain.distance_m, abs=0.25)
    assert 0 < gated.grid.non_traversable.sum() <= plain.grid.non_traversable.sum()
    assert gated.grid.raised.sum() == 0  # the face counts as labelled, not as an added rise
    assert near_field_hazard(_trail_labels(rock), CAMERA, depth=rock, config=rising).detected
    with pytest.raises(ValueError, match="hazard_needs_rise"):
        TraversabilityConfig(hazard_needs_rise=True, obstacle_min_rise_m=0.0)


def test_a_low_step_a_steep_grade_and_other_labels_do_not_rise():
    points = lambda depth: CAMERA.backproject(depth)  # noqa: E731
    kerb = ray_cast(CAMERA, wall_x_m=4.5, wall_h_m=0.06)  # lower than obstacle_min_rise_m
    assert not raised_pixels(_trail_labels(kerb), points(kerb), kerb < 1000.0).any()
    # a grade of 0.45 from 3 m on, seen from level ground: rise over run stays under 1
    ramp = ray_cast(CAMERA, wall_x_m=50.0, wall_h_m=0.0, ramp_from_m=3.0, grade=0.45)
    assert (ramp < 1000.0).mean() > (kerb < 1000.0).mean()  # the ramp hides sky: it was hit
    assert not raised_pixels(_trail_labels(ramp), points(ramp), ramp < 1000.0).any()
    assert not near_field_hazard(_trail_labels(ramp), CAMERA, depth=ramp, speed_mps=5.0).detected
    # the rock face, labelled grass (or anything but trail), is left to the segmenter
    rock = ray_cast(CAMERA, wall_x_m=4.5, wall_h_m=0.3)
    grass = np.where(rock < 1000.0, GRASS, SKY).astype(np.uint8)
    assert not raised_pixels(grass, points(rock), rock < 1000.0).any()
    assert raised_pixels(_trail_labels(rock), points(rock), rock < 1000.0).any()
    with pytest.raises(ValueError, match="obstacle_min_slope"):
        TraversabilityConfig(obstacle_min_slope=0.0)


def test_under_noisy_depth_the_rise_test_asks_a_rise_above_the_noise():
    """Flat trail through the depth error of the 128 px camera itself as the stereo rig (0.25 px on
    a 5 cm baseline, sigma_Z = 0.012 Z^2): noise alone makes rising faces without the range-aware
    threshold, far fewer with it. Through a zed2i-like rig a 0.3 m face at 4.5 m still rises, and
    flat trail does not."""
    from offroad_sim.sensors import load_rig
    from offroad_sim.sensors.stereo import stereo_depth

    def aware(spec):
        return TraversabilityConfig(
            depth_sigma_per_m2=spec.disparity_sigma_px / (spec.focal_px * spec.baseline_m)
        )

    coarse = dataclasses.replace(
        load_rig("d435").depth, subpixel_px=0.25, min_texture=0.0, max_range_m=1000.0
    )
    zed = dataclasses.replace(load_rig("zed2i").depth, min_texture=0.0)
    rgb = np.random.default_rng(0).integers(0, 256, (CAMERA.height, CAMERA.width, 3), dtype=np.uint8)
    ground = ray_cast(CAMERA, wall_x_m=50.0, wall_h_m=0.0)
    rock = ray_cast(CAMERA, wall_x_m=4.5, wall_h_m=0.3)
    labels = _trail_labels(ground)
    naive_hits = aware_hits = 0
    for seed in range(5):
        noisy = stereo_depth(ground, rgb, CAMERA, coarse, np.random.default_rng(seed))
        naive_hits += int(near_field_hazard(labels, CAMERA, depth=noisy).grid.raised.sum())
        aware_hits += int(
            near_field_hazard(labels, CAMERA, depth=noisy, config=aware(coarse)).grid.raised.sum()
        )
        flat = near_field_hazard(labels, CAMERA, depth=stereo_depth(ground, rgb, CAMERA, zed, np.random.default_rng(seed)),
                                 config=aware(zed))  # fmt: skip
        assert flat.grid.raised.sum() <= 3 and not flat.detected  # a stray pixel, never a cluster
        noisy_rock = stereo_depth(rock, rgb, CAMERA, zed, np.random.default_rng(seed))
        seen = near_field_hazard(_trail_labels(rock), CAMERA, depth=noisy_rock, config=aware(zed))
        assert seen.detected and seen.distance_m == pytest.approx(4.5 - CORRIDOR.front_offset_m, abs=0.3)
    assert naive_hits > 50 and aware_hits <= naive_hits / 4, (naive_hits, aware_hits)


def test_under_latency_the_corridor_keeps_its_far_end_and_counts_from_the_acting_bumper():
    # The corridor's reaction time already budgets the delay from a frame to its brake: with 0.2 s
    # of latency at 5 m/s the far end stays where it was (a box just beyond it brakes neither), a
    # box inside brakes both, and its distance counts from the bumper at the acting pose, 1 m on.
    far_end = CORRIDOR.front_offset_m + CORRIDOR.length_m(5.0) - TraversabilityConfig().hazard_margin_m
    late_config = TraversabilityConfig(latency_s=0.2)
    labels, depth, _ = scene_with_box((far_end + 0.2, far_end + 1.2), (-0.3, 0.3))
    for config in (TraversabilityConfig(), late_config):
        assert not near_field_hazard(labels, CAMERA, speed_mps=5.0, depth=depth, config=config).detected
    labels, depth, _ = scene_with_box((far_end - 1.5, far_end - 0.5), (-0.3, 0.3))
    base = near_field_hazard(labels, CAMERA, speed_mps=5.0, depth=depth)
    late = near_field_hazard(labels, CAMERA, speed_mps=5.0, depth=depth, config=late_config)
    assert base.detected and late.detected
    assert late.corridor_length_m == pytest.approx(base.corridor_length_m)
    assert late.distance_m == pytest.approx(base.distance_m - 1.0, abs=1e-4)
    with pytest.raises(ValueError, match="latency_s"):
        TraversabilityConfig(latency_s=-0.1)


def test_the_stack_gives_the_pilot_its_rigs_depth_error_and_latency():
    from offroad_sim.rollout.stack import Stack
    from offroad_sim.traversability import DEFAULT_CONFIG

    assert Stack("a", rig="ideal").traversability() == DEFAULT_CONFIG
    zed = Stack("a", rig="zed2i").traversability()
    assert zed.latency_s == pytest.approx(0.15) and zed.depth_sigma_per_m2 > 0
    assert Stack("a", rig="zed2i", latency_ms=0.0).traversability().latency_s == 0.0


def test_under_latency_the_corridor_is_the_one_of_the_pose_the_command_acts_at():
    from offroad_sim.traversability.hazard import acting_pose, in_corridor

    assert acting_pose(6.0, 0.0, 0.15) == (pytest.approx(0.9), 0.0, 0.0)
    x, y, yaw = acting_pose(6.0, 0.5, 0.2)  # a left bend: 1.2 m along an arc of radius 12 m
    assert (
        yaw == pytest.approx(0.1)
        and x == pytest.approx(12 * math.sin(0.1))
        and y == pytest.approx(12 * (1 - math.cos(0.1)))
    )
    config = TraversabilityConfig(latency_s=0.2)
    length = CORRIDOR.length_m(6.0)
    front, end = CORRIDOR.front_offset_m, CORRIDOR.front_offset_m + length - config.hazard_margin_m
    # Straight: the corridor reaches back to the current bumper (what lies before the acting pose
    # is driven over before any command acts) and ends where the current pose's corridor ends;
    # distances count from the bumper at the acting pose, 1.2 m on.
    pts_x = np.array([front - 0.1, front + 0.05, end - 0.05, end + 0.1])
    inside, ahead = in_corridor(pts_x, np.zeros(4), length, config, 6.0, 0.0)
    assert inside.tolist() == [False, True, True, False]
    assert ahead[1] == pytest.approx(front + 0.05 - 1.2)
    # On a left bend it follows the bend: a point ahead of the acting pose, left of the straight
    # corridor of the current heading, is in; one straight ahead of the current heading, where
    # that corridor ran off the bend, is out.
    speed, yaw_rate = 8.0, 0.5
    length = CORRIDOR.length_m(speed)
    end = front + length - config.hazard_margin_m
    dx, dy, yaw = acting_pose(speed, yaw_rate, 0.2)
    far = end - speed * 0.2 - 0.2  # straight ahead of the acting pose, inside its far end
    ahead_of_acting = (dx + far * math.cos(yaw), dy + far * math.sin(yaw))
    half = CORRIDOR.half_width_m - config.hazard_side_margin_m
    assert ahead_of_acting[1] > half  # the straight corridor would miss it
    xs, ys = np.array([ahead_of_acting[0], end - 2.0]), np.array([ahead_of_acting[1], -0.6])
    inside, _ = in_corridor(xs, ys, length, config, speed, yaw_rate)
    assert inside.tolist() == [True, False]
    # No latency: the corridor of before, to the bit.
    plain = TraversabilityConfig()
    xs = np.linspace(0, 15, 301, dtype=np.float32)
    inside, same = in_corridor(xs, np.zeros_like(xs), length, plain)
    assert (
        same is xs
        and inside.tolist() == ((xs >= front) & (xs <= front + length - plain.hazard_margin_m)).tolist()
    )


def test_the_slope_test_allows_for_the_run_noise_of_far_pairs():
    # Two points of flat ground 14 m out whose depths noise pulled together: a 0.12 m rise over a
    # 0.05 m run looks like a face unless the run's noise is allowed for.
    labels = np.full((8, 1), SMOOTH_TRAIL, np.uint8)
    points = np.zeros((8, 1, 3), np.float32)
    points[:, 0, 0] = 14.0 + 0.05 * np.arange(8)[::-1]
    points[:, 0, 2] = 0.12 * np.arange(8)[::-1] / 7
    points[0, 0, 2] = 0.12
    points[1:, 0, 2] = 0.0
    valid = np.ones((8, 1), bool)
    config = TraversabilityConfig(obstacle_max_rows=1)
    assert raised_pixels(labels, points, valid, config)[0, 0]
    slack = np.full((8, 1), 0.5, np.float32)
    assert not raised_pixels(labels, points, valid, config, run_slack_m=slack).any()


def test_the_run_allowance_on_trail_pixels_leaves_the_obstacle_labelled_ones_as_they_were():
    """Flat ground under coarse stereo noise, its left half labelled trail and its right half
    obstacle, with the rise gate: ``trail_run_sigmas`` takes rises out of the trail half only,
    ``run_sigmas`` out of both."""
    from offroad_sim.sensors import load_rig
    from offroad_sim.sensors.stereo import stereo_depth

    spec = dataclasses.replace(load_rig("d435").depth, subpixel_px=0.25, min_texture=0.0, max_range_m=1000.0)
    sigma = spec.disparity_sigma_px / (spec.focal_px * spec.baseline_m)
    base = TraversabilityConfig(hazard_needs_rise=True, depth_sigma_per_m2=sigma)
    rgb = np.random.default_rng(0).integers(0, 256, (CAMERA.height, CAMERA.width, 3), dtype=np.uint8)
    ground = ray_cast(CAMERA, wall_x_m=50.0, wall_h_m=0.0)
    labels = _trail_labels(ground)
    labels[:, CAMERA.width // 2 :][labels[:, CAMERA.width // 2 :] == SMOOTH_TRAIL] = OBSTACLE
    counts = {}
    for name, config in {
        "none": base,
        "trail": dataclasses.replace(base, trail_run_sigmas=3.0),
        "all": dataclasses.replace(base, run_sigmas=3.0),
    }.items():
        trail_rises = obstacle_rises = 0
        for seed in range(5):
            noisy = stereo_depth(ground, rgb, CAMERA, spec, np.random.default_rng(seed))
            grid = near_field_hazard(labels, CAMERA, depth=noisy, config=config).grid
            trail_rises += int(grid.raised.sum())
            obstacle_rises += int(grid.non_traversable.sum() - grid.raised.sum())
        counts[name] = (trail_rises, obstacle_rises)
    assert counts["none"][0] > 10 and counts["none"][1] > 10, counts
    assert counts["trail"][0] < counts["none"][0] / 2 and counts["trail"][1] == counts["none"][1], counts
    assert counts["all"][0] == counts["trail"][0] and counts["all"][1] < counts["none"][1] / 2, counts
    with pytest.raises(ValueError, match="trail_run_sigmas"):
        TraversabilityConfig(trail_run_sigmas=-1.0)


def test_the_run_noise_allowance_on_trail_pixels_is_opt_in_and_keyed():
    from offroad_sim.errors import InputError
    from offroad_sim.rollout.stack import Stack

    # Off by default under every rig: the default stack keeps the key it had before the option.
    assert Stack("a", rig="zed2i").traversability().trail_run_sigmas == 0.0
    assert Stack("a", rig="ideal").traversability().trail_run_sigmas == 0.0
    off = Stack("a", rig="zed2i", trail_run_sigmas=0)
    assert off.key == Stack("a", rig="zed2i").key and "trail_run_sigmas" not in off.settings()
    on = Stack("a", rig="zed2i", trail_run_sigmas=3)
    assert on.traversability().trail_run_sigmas == 3.0
    assert on.key != off.key and on.settings()["trail_run_sigmas"] == 3.0
    assert on.record()["trail_run_sigmas"] == 3.0 and off.record()["trail_run_sigmas"] == 0.0
    with pytest.raises(InputError, match="--trail-run-sigmas"):
        Stack("a", rig="zed2i", trail_run_sigmas=-1).traversability()
