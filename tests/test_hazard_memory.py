"""HazardMemory: evidence across frames, dead reckoning, forgetting; the Pilot with a memory."""

from __future__ import annotations

import math

import numpy as np
import pytest

from offroad_sim.classes import GRASS, OBSTACLE, SKY, SMOOTH_TRAIL
from offroad_sim.control.hazard_memory import HazardMemory, HazardMemoryConfig
from offroad_sim.control.pilot import Pilot
from offroad_sim.geometry import CameraSpec
from offroad_sim.perception.runtime.segmenter import OracleSegmenter
from offroad_sim.traversability import DEFAULT_CONFIG, NearFieldHazard, TraversabilityConfig
from offroad_sim.traversability.hazard import GroundGrid, clustered_cells
from offroad_sim.vehicle import BRAKE_COMMAND_THRESHOLD, CORRIDOR

CFG = DEFAULT_CONFIG
NX = math.ceil(CFG.grid_x_max_m / CFG.grid_cell_m - 1e-9)
NY = math.ceil(2 * CFG.grid_y_half_m / CFG.grid_cell_m - 1e-9)
FRONT = CORRIDOR.front_offset_m


def frame(
    blocked_xy: list[tuple[float, float]] = (),
    *,
    free: bool = True,
    corridor_m: float = 8.0,
    unconfident_xy: list[tuple[float, float]] = (),
) -> NearFieldHazard:
    """A frame's hazard test: 10 non-traversable pixels in the 0.2 m cell under each (x, y) [m]
    (vehicle frame), every other cell seen as traversable when ``free``; cells under
    ``unconfident_xy`` also hold 2 non-traversable pixels below the confidence gate."""
    non_traversable = np.zeros((NX, NY), dtype=np.int64)
    for x, y in blocked_xy:
        ix, iy = int(x / CFG.grid_cell_m), int((y + CFG.grid_y_half_m) / CFG.grid_cell_m)
        if 0 <= ix < NX and 0 <= iy < NY:
            non_traversable[ix, iy] = 10
    traversable = np.where(non_traversable > 0, 0, 10 if free else 0)
    unconfident = np.zeros_like(traversable)
    for x, y in unconfident_xy:
        unconfident[int(x / CFG.grid_cell_m), int((y + CFG.grid_y_half_m) / CFG.grid_cell_m)] = 2
    grid = GroundGrid(CFG.grid_cell_m, 0.0, -CFG.grid_y_half_m, non_traversable, traversable, unconfident)
    return NearFieldHazard(detected=False, distance_m=math.inf, corridor_length_m=corridor_m, grid=grid)


def test_hazard_cells_apply_the_cluster_rule_over_the_whole_grid():
    grid = frame([(12.1, 2.1), (5.1, 0.1)]).grid
    grid.non_traversable[40, 0] = 1  # a lone pixel: below min_hazard_hits
    cells = clustered_cells(grid.non_traversable, CFG)
    assert cells.sum() == 2
    assert cells[60, 25] and cells[25, 15] and not cells[40, 0]


def test_a_hazard_brakes_only_once_confirmed():
    memory = HazardMemory(HazardMemoryConfig(min_travel_m=0.0, confirm_frames=3))
    seen = [memory.update(frame([(5.1, 0.1)]), 0.0, 0.0, CFG) for _ in range(3)]
    assert [h.detected for h in seen] == [False, False, True]
    assert seen[-1].distance_m == pytest.approx(5.1 - FRONT, abs=0.2)


def test_a_confirmed_hazard_out_of_view_is_carried_by_dead_reckoning():
    memory = HazardMemory(HazardMemoryConfig(confirm_frames=2), dt_s=0.1)
    for k in range(2):  # 0.2 m closer per frame at 2 m/s (none before the first frame)
        first = memory.update(frame([(6.1 - 0.2 * k, 0.1)]), 2.0, 0.0, CFG)
    assert first.detected
    # Nothing in view any more (below the image's near edge): 0.2 m per frame at 2 m/s.
    later = [memory.update(frame(free=False), 2.0, 0.0, CFG) for _ in range(5)]
    assert all(h.detected for h in later)
    assert later[-1].distance_m == pytest.approx(first.distance_m - 1.0, abs=0.21)


def test_turning_moves_a_remembered_hazard_to_the_other_side():
    memory = HazardMemory(HazardMemoryConfig(confirm_frames=1, keep_behind_m=50.0), dt_s=0.1)
    memory.update(frame([(8.1, 0.1)]), 0.0, 0.0, CFG)
    for _ in range(10):  # 1 s turning left at 0.3 rad/s, standing
        memory.update(frame(free=False), 0.0, 0.3, CFG)
    assert memory.pose[2] == pytest.approx(0.3)
    ((vx, vy, evidence, confirmed),) = memory.remembered_m()
    # Seen as a hazard in the corridor, the cell was given max_evidence (it braked the vehicle).
    assert evidence == memory.config.max_evidence and confirmed == 1
    assert vy == pytest.approx(-8.1 * math.sin(0.3), abs=0.25)  # now to the right
    assert vx == pytest.approx(8.1 * math.cos(0.3), abs=0.25)


def test_a_flicker_is_forgotten_when_the_cell_is_seen_free():
    memory = HazardMemory(HazardMemoryConfig(min_travel_m=0.0, confirm_frames=3, max_evidence=6))
    for _ in range(2):
        memory.update(frame([(5.1, 0.1)]), 0.0, 0.0, CFG)
    assert len(memory.remembered_m()) == 1
    memory.update(frame(), 0.0, 0.0, CFG)
    memory.update(frame(), 0.0, 0.0, CFG)
    assert memory.cells == 0
    assert not memory.update(frame([(5.1, 0.1)]), 0.0, 0.0, CFG).detected


def test_a_confirmed_hazard_holds_until_its_evidence_is_gone():
    memory = HazardMemory(HazardMemoryConfig(min_travel_m=0.0, confirm_frames=3, max_evidence=4))
    for _ in range(4):
        memory.update(frame([(5.1, 0.1)]), 0.0, 0.0, CFG)
    # Three free frames take the evidence from 4 to 1: below confirm_frames, still braking.
    assert all(memory.update(frame(), 0.0, 0.0, CFG).detected for _ in range(3))
    assert not memory.update(frame(), 0.0, 0.0, CFG).detected
    assert len(memory.remembered_m()) == 0


def test_doubtful_pixels_do_not_clear_a_hazard():
    memory = HazardMemory(HazardMemoryConfig(min_travel_m=0.0, confirm_frames=2, max_evidence=2))
    for _ in range(2):
        memory.update(frame([(5.1, 0.1)]), 0.0, 0.0, CFG)
    # The obstacle's pixels fall below the gate: its cell is not seen free, so nothing is forgotten.
    assert all(memory.update(frame(unconfident_xy=[(5.1, 0.1)]), 0.0, 0.0, CFG).detected for _ in range(10))
    assert not all(memory.update(frame(), 0.0, 0.0, CFG).detected for _ in range(2))


def test_frames_at_a_standstill_add_no_evidence():
    memory = HazardMemory(HazardMemoryConfig(confirm_frames=2, max_evidence=2, min_travel_m=0.1), dt_s=0.1)
    # The first frame counts; standing, the same view again does not, for hazards or for free ground.
    assert not any(memory.update(frame([(5.1, 0.1)]), 0.0, 0.0, CFG).detected for _ in range(5))
    for k in range(1, 3):  # rolling at 1 m/s: 0.1 m per frame, so each frame is a new view
        seen = memory.update(frame([(5.1 - 0.1 * k, 0.1)]), 1.0, 0.0, CFG)
    assert seen.detected
    for _ in range(2):  # stopping within 0.05 m: neither frame is a new view
        memory.update(frame(), 0.0, 0.0, CFG)
    assert all(memory.update(frame(), 0.0, 0.0, CFG).detected for _ in range(20))


def test_a_hazard_off_the_corridor_or_left_behind_does_not_brake():
    memory = HazardMemory(HazardMemoryConfig(confirm_frames=1, keep_behind_m=1.0), dt_s=0.1)
    beside = memory.update(frame([(5.1, 2.5), (4.1, 0.1)]), 0.0, 0.0, CFG)
    assert beside.detected and beside.distance_m == pytest.approx(4.1 - FRONT, abs=0.2)
    for _ in range(30):  # drive 8.7 m at 3 m/s: both cells end up behind the rear axle
        memory.update(frame(free=False), 3.0, 0.0, CFG)
    assert memory.cells == 0


def test_bad_memory_settings_are_rejected():
    with pytest.raises(ValueError, match="confirm_frames"):
        HazardMemoryConfig(confirm_frames=0)
    with pytest.raises(ValueError, match="max_evidence"):
        HazardMemoryConfig(confirm_frames=4, max_evidence=3)
    with pytest.raises(ValueError, match="dt_s"):
        HazardMemory(dt_s=0.0)


CAMERA = CameraSpec()


def flat_scene(obstacle: bool) -> tuple[np.ndarray, np.ndarray]:
    """Labels and planar depth of flat ground with a trail, optionally a 0.8 m wide obstacle at 5-6 m."""
    dirs_z = CAMERA.rays_vehicle[..., 2]
    ground = dirs_z < -1e-6
    depth = np.full(dirs_z.shape, 1000.0)
    depth[ground] = -CAMERA.height_m / dirs_z[ground]
    points = CAMERA.backproject(depth.astype(np.float32))
    x, y = points[..., 0], points[..., 1]
    labels = np.where(ground, GRASS, SKY).astype(np.uint8)
    labels[ground & (np.abs(y) <= 1.5)] = SMOOTH_TRAIL
    if obstacle:
        labels[ground & (x > 5.0) & (x < 6.0) & (np.abs(y) < 0.4)] = OBSTACLE
    return labels, depth.astype(np.float32)


def test_pilot_with_memory_brakes_after_confirmation_and_needs_a_yaw_rate():
    labels, depth = flat_scene(obstacle=True)
    rgb = np.zeros((*labels.shape, 3), np.uint8)
    pilot = Pilot(OracleSegmenter(lambda: labels), CAMERA, memory=HazardMemoryConfig(confirm_frames=2))
    braking = [
        pilot.step(rgb, 1.0, depth=depth, yaw_rate_rps=0.0).action[1] < BRAKE_COMMAND_THRESHOLD
        for _ in range(3)
    ]
    assert braking == [False, True, True]
    with pytest.raises(ValueError, match="yaw_rate_rps"):
        pilot.step(rgb, 1.0, depth=depth)
    pilot.reset()
    assert pilot.memory.cells == 0
    from offroad_sim.control.hazard_memory import DEFAULT_HAZARD_MEMORY

    assert Pilot(OracleSegmenter(lambda: labels), CAMERA).memory.config is DEFAULT_HAZARD_MEMORY
    plain = Pilot(OracleSegmenter(lambda: labels), CAMERA, memory=None)
    assert plain.step(rgb, 1.0, depth=depth).action[1] < BRAKE_COMMAND_THRESHOLD


def test_hazard_memory_config_from_a_frame_count():
    from offroad_sim.control.hazard_memory import DEFAULT_HAZARD_MEMORY
    from offroad_sim.errors import InputError
    from offroad_sim.rollout.stack import hazard_memory_config

    assert hazard_memory_config() is DEFAULT_HAZARD_MEMORY
    assert hazard_memory_config(0) is None
    many = hazard_memory_config(9)
    assert many.confirm_frames == 9 and many.max_evidence == 9
    for bad in (-1, 1.5, True):
        with pytest.raises(InputError, match="--hazard-memory"):
            hazard_memory_config(bad)


def test_the_video_ground_panel_shows_confirmed_hazards_inside_the_corridor():
    from offroad_sim.viz.video import PANEL_PX, _ground_panel

    labels, depth = flat_scene(obstacle=True)
    rgb = np.zeros((*labels.shape, 3), np.uint8)
    pilot = Pilot(OracleSegmenter(lambda: labels), CAMERA, memory=HazardMemoryConfig(confirm_frames=2))
    first = _ground_panel(pilot.step(rgb, 1.0, depth=depth, yaw_rate_rps=0.0), CFG, pilot.memory)
    panel = _ground_panel(pilot.step(rgb, 1.0, depth=depth, yaw_rate_rps=0.0), CFG, pilot.memory)
    assert panel.shape == (PANEL_PX, round(PANEL_PX * 2 * CFG.grid_y_half_m / CFG.grid_x_max_m), 3)
    red = np.argwhere(np.all(panel == (255, 30, 30), axis=-1))
    assert len(red) and not np.all(first == (255, 30, 30), axis=-1).any()  # confirmed on the 2nd view
    # The obstacle lies 5-6 m ahead, centred: rows for x in [5, 6] m, the middle columns.
    scale = PANEL_PX / CFG.grid_x_max_m
    assert (CFG.grid_x_max_m - 6.3) * scale <= red[:, 0].min() and red[:, 0].max() <= (
        CFG.grid_x_max_m - 4.7
    ) * scale
    assert abs(red[:, 1].mean() - panel.shape[1] / 2) < 0.6 * scale


def test_a_hazard_that_brakes_takes_max_evidence_free_views_to_release():
    """Close up, the model may take a rock for trail in the last frames before it passes under the
    image; a few such views must not release the brake (rock_on_trail worlds 600 and 624)."""
    memory = HazardMemory(HazardMemoryConfig(min_travel_m=0.0, confirm_frames=3, max_evidence=6))
    results = [memory.update(frame([(5.1, 0.1)]), 0.0, 0.0, CFG).detected for _ in range(3)]
    assert results == [False, False, True]  # confirmed at the third view, inside the corridor
    assert all(memory.update(frame(), 0.0, 0.0, CFG).detected for _ in range(5))
    assert not memory.update(frame(), 0.0, 0.0, CFG).detected  # the sixth free view releases it
    # A cell confirmed outside the corridor keeps only the evidence it gathered.
    far = HazardMemory(HazardMemoryConfig(min_travel_m=0.0, confirm_frames=3, max_evidence=6))
    for _ in range(3):
        far.update(frame([(14.1, 0.1)]), 0.0, 0.0, CFG)
    ((_, _, evidence, confirmed),) = far.remembered_m()
    assert evidence == 3 and confirmed == 1


def test_a_hazard_confirmed_before_it_reaches_the_corridor_brakes_with_max_evidence():
    """A rock confirmed from afar (3 views) that the model misses close up: three free views used to
    release it, 2.8 m before the rock (rock_on_trail world 1437). Braking starts with max_evidence."""
    memory = HazardMemory(HazardMemoryConfig(min_travel_m=0.0, confirm_frames=3, max_evidence=6))
    short = [memory.update(frame([(5.1, 0.1)], corridor_m=1.0), 0.0, 0.0, CFG).detected for _ in range(3)]
    assert short == [False] * 3  # confirmed, but beyond the short corridor's far end
    ((_, _, evidence, confirmed),) = memory.remembered_m()
    assert evidence == 3 and confirmed == 1
    # The corridor grows over it while every view is free: it brakes for max_evidence views.
    seen = [memory.update(frame(corridor_m=8.0), 0.0, 0.0, CFG).detected for _ in range(7)]
    assert seen == [True] * 6 + [False]


def test_the_hold_covers_the_whole_released_patch():
    """A 2 m patch taken for an obstacle brakes with its near cells; once those are released, the far
    ones must not brake again within the hold (trail_rough world 1415)."""
    patch = [(4.1 + 0.2 * i, 0.1) for i in range(11)]  # 4.1-6.1 m, one connected patch
    for hold, brakes in ((1.0, False), (0.0, True)):
        config = HazardMemoryConfig(min_travel_m=0.0, confirm_frames=3, rebrake_hold_s=hold)
        memory = HazardMemory(config, dt_s=0.1)
        for _ in range(3):  # corridor to 4.6 m: only the near cells (4.1, 4.3, 4.5) are inside
            near_only = memory.update(frame(patch, corridor_m=2.5), 0.0, 0.0, CFG)
        assert near_only.detected and near_only.distance_m == pytest.approx(4.1 - FRONT, abs=0.2)
        # The near cells are seen free (the far ones still as hazards) until the brake is released.
        while memory.update(frame(patch[5:], corridor_m=2.5), 0.0, 0.0, CFG).detected:
            pass
        assert memory.clock_s < 1.5
        # At once the corridor reaches the far cells (5.1-6.1 m), confirmed long ago.
        far = memory.update(frame(patch[5:], corridor_m=5.0), 0.0, 0.0, CFG)
        assert far.detected is brakes, hold
        assert memory.held is not brakes


def _release(memory: HazardMemory, xy=(5.1, 0.1), speed=0.0) -> None:
    """Confirms a hazard at ``xy`` (3 views, braking), then releases it with free views."""
    assert [memory.update(frame([xy]), speed, 0.0, CFG).detected for _ in range(3)][-1]
    while memory.update(frame(), speed, 0.0, CFG).detected:
        pass


def test_a_released_hazard_does_not_brake_again_within_the_hold():
    """A flickering patch: braked for, released, seen again at once. Within rebrake_hold_s it does
    not brake again (no burst); after the hold it does."""
    config = HazardMemoryConfig(min_travel_m=0.0, confirm_frames=3, rebrake_hold_s=1.0)
    memory = HazardMemory(config, dt_s=0.1)
    _release(memory)
    again = [memory.update(frame([(5.1, 0.1)]), 0.0, 0.0, CFG).detected for _ in range(5)]
    assert again == [False] * 5  # confirmed again at the third view, but held
    assert memory.held
    later = [memory.update(frame([(5.1, 0.1)]), 0.0, 0.0, CFG).detected for _ in range(6)]
    assert later[-1] and not all(later)  # the hold ends 1 s after the release
    # Without the hold the same frames brake again at the third view.
    memory = HazardMemory(HazardMemoryConfig(min_travel_m=0.0, confirm_frames=3, rebrake_hold_s=0.0))
    _release(memory)
    assert [memory.update(frame([(5.1, 0.1)]), 0.0, 0.0, CFG).detected for _ in range(3)] == [
        False,
        False,
        True,
    ]


def test_the_hold_lets_a_new_hazard_or_one_within_the_braking_distance_brake():
    config = HazardMemoryConfig(min_travel_m=0.0, confirm_frames=3, rebrake_hold_s=1.0)
    memory = HazardMemory(config, dt_s=0.1)
    _release(memory)
    # Another hazard 1.5 m farther on: the corridor changed, it brakes at its third view.
    seen = [memory.update(frame([(5.1, 0.1), (6.7, 0.1)]), 0.0, 0.0, CFG) for _ in range(3)]
    assert [h.detected for h in seen] == [False, False, True]
    assert seen[-1].distance_m == pytest.approx(6.7 - FRONT, abs=0.2)  # the new one, not the held one
    # The released hazard 2 m ahead: held at 1 m/s (braking distance 0.13 m), braked for at 6 m/s
    # (4.5 m). Frames 1 ms apart, so the vehicle barely moves.
    for speed, brakes in ((1.0, False), (6.0, True)):
        memory = HazardMemory(config, dt_s=0.001)
        _release(memory, (FRONT + 2.0, 0.1))
        seen = [memory.update(frame([(FRONT + 2.0, 0.1)]), speed, 0.0, CFG).detected for _ in range(3)]
        assert seen == [False, False, brakes]


def test_a_hazard_beyond_the_side_margin_does_not_brake():
    """Cells are 0.2 m: a hazard whose cell centre lies in the corridor's outer ``hazard_side_margin_m``
    may lie outside it (a roadside bush), and does not brake."""
    assert CORRIDOR.half_width_m == pytest.approx(1.05)
    for margin, y, brakes in ((0.15, 0.9, True), (0.25, 0.9, False), (0.25, 0.7, True), (0.0, 1.1, False)):
        config = TraversabilityConfig(hazard_side_margin_m=margin)
        memory = HazardMemory(HazardMemoryConfig(min_travel_m=0.0, confirm_frames=1))
        assert memory.update(frame([(5.1, y)]), 0.0, 0.0, config).detected is brakes, (margin, y)
