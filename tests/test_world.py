from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from offroad_sim.classes import NUM_CLASSES, OBSTACLE, PUDDLE, ROUGH_TRAIL, SMOOTH_TRAIL
from offroad_sim.world import CONFOUNDER_BITS, ScenarioError, generate_world, list_scenarios, load_scenario


@pytest.mark.parametrize("name", sorted(list_scenarios()))
def test_same_seed_bit_identical_world(name):
    a, b = generate_world(name, 3), generate_world(name, 3)
    assert a.fingerprint() == b.fingerprint()
    assert np.array_equal(a.heights, b.heights) and np.array_equal(a.classes, b.classes)
    assert generate_world(name, 4).fingerprint() != a.fingerprint()


@pytest.mark.parametrize("name", sorted(list_scenarios()))
def test_world_is_consistent(name):
    w = generate_world(name, 1)
    assert np.isfinite(w.heights).all()
    assert w.classes.max() < NUM_CLASSES
    # Start and goal lie on the trail, on trail-class ground.
    for x, y in ((w.start.x, w.start.y), w.goal):
        assert w.ground_class_at(x, y) in (SMOOTH_TRAIL, ROUGH_TRAIL, PUDDLE)
        assert w.inside(x, y, margin_m=5.0)
    s, lat = w.trail.project(w.start.x, w.start.y)
    assert abs(lat) < 1e-6 and s == pytest.approx(3.0, abs=0.05)
    assert w.goal_s_m > 0.8 * w.trail.length_m
    for prop in w.props:
        assert w.inside(prop.x, prop.y)
    # The trail bed is smoothed: along the centre line heights change gently.
    h = w.height_at(w.trail.points[:, 0], w.trail.points[:, 1])
    grade = np.abs(np.diff(h)) / np.diff(w.trail.s)
    assert grade.max() < 0.35


def test_different_seeds_look_different():
    a, b = generate_world("trail_easy", 0), generate_world("trail_easy", 1)
    assert a.fingerprint() != b.fingerprint()
    assert not np.allclose(a.trail.points[-1], b.trail.points[-1])  # the trail bends elsewhere
    assert abs(a.trail.tangent_yaw[0] - b.trail.tangent_yaw[0]) > 1e-3
    assert {(p.kind, round(p.x, 3)) for p in a.props} != {(p.kind, round(p.x, 3)) for p in b.props}


def test_stages_are_independent_streams():
    sc = load_scenario("trail_easy")
    more_rocks = dataclasses.replace(sc, obstacles=dataclasses.replace(sc.obstacles, rocks_beside_trail=30))
    a, b = generate_world(sc, 5), generate_world(more_rocks, 5)
    assert np.array_equal(a.heights, b.heights) and np.array_equal(a.trail.points, b.trail.points)
    assert sum(p.kind == "rock" for p in b.props) > sum(p.kind == "rock" for p in a.props)


def test_rocks_on_trail_block_the_trail():
    w = generate_world("rock_on_trail", 2)
    on_trail = [
        p
        for p in w.props
        if p.kind in ("rock", "log") and abs(w.trail.project(p.x, p.y)[1]) < w.trail.half_width_m
    ]
    assert len(on_trail) >= 4  # 3 rocks + 1 log
    for p in on_trail:
        r, c = w.raster_index(p.x, p.y)
        assert w.occupancy[r, c] == OBSTACLE
        assert w.blocked[r, c]
        assert w.ground_class_at(p.x, p.y) != OBSTACLE  # the ground under it keeps its class


def test_shadow_trail_has_shadows_across_the_trail_and_nothing_on_it():
    w = generate_world("shadow_trail", 0)
    kinds = [c.kind for c in w.confounders]
    assert kinds.count("shadow") >= 10
    assert {"mud", "puddle", "litter"} <= set(kinds)
    shadow_on_trail = (w.confounder_mask & CONFOUNDER_BITS["shadow"]) > 0
    trail = np.isin(w.classes, (SMOOTH_TRAIL, ROUGH_TRAIL))
    assert (shadow_on_trail & trail).sum() * w.raster_cell_m**2 > 50.0  # > 50 m^2 of shadowed trail
    assert shadow_on_trail[w.shadow == 0].sum() == 0  # the bit only marks real shadow
    pts = w.trail.points[::10]
    r, c = w.raster_index(pts[:, 0], pts[:, 1])
    assert not w.blocked[r, c].any()


def test_tile_must_divide_into_cells(tmp_path):
    path = tmp_path / "x.yaml"
    path.write_text("terrain:\n  cell_m: 0.3\n  tile_m: 16.0\n")
    with pytest.raises(ScenarioError, match="tile_m"):
        generate_world(path, 0)


def test_raster_cell_must_divide_the_tile(tmp_path):
    path = tmp_path / "x.yaml"
    path.write_text("raster_cell_m: 0.07\n")
    with pytest.raises(ScenarioError, match="raster_cell_m"):
        generate_world(path, 0)


def test_props_stay_on_the_map_with_a_small_margin_and_low_sun(tmp_path):
    path = tmp_path / "x.yaml"
    path.write_text(
        "terrain:\n  margin_m: 5\nconfounders:\n  shadow_trees: 20\n"
        "sun:\n  elevation_deg: 10\n  azimuth_deg: 90\n  azimuth_relative_to_trail: true\n"
    )
    for seed in range(3):
        w = generate_world(path, seed)
        assert all(w.inside(p.x, p.y) for p in w.props)


def test_negative_seed_rejected():
    with pytest.raises(ScenarioError, match="seed"):
        generate_world("trail_easy", -1)
