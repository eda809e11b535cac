"""The shipped default stack (segmenter + pilot) on fixed worlds where it used to fail.

trail_rough world 623 has a mud patch on its rough trail. Up to 0.1.0.dev6 the default stack (and the
pilot on oracle labels) braked there at 15.2 s for roadside vegetation grazing the corridor's edge,
a phantom brake with cause "mud" (docs/campaign_every_scenario). The pilot now tests hazards
``hazard_side_margin_m`` inside the corridor's sides. The same world with a rock placed on the trail
there must still stop.

0.1.0.dev7's report worlds left two failures, both fixed in the hazard memory: rock_on_trail world
1437 (a rock confirmed from afar, missed close up, released 2.8 m before it: a collision) and
trail_rough world 1415 (a mud patch taken for an obstacle braked again 1.0 s after its release: a
burst).

0.1.0.dev8's report worlds left rock_on_trail world 1730: a rock the colour of the trail, which the
segmenter labels trail; the pilot never braked and hit it. Since 0.1.0.dev9 the pilot also counts
trail-labelled pixels whose depth rises from the ground like an object's face.
"""

from __future__ import annotations

import dataclasses

import gymnasium as gym
import numpy as np
import pytest

from offroad_sim.envs import ENV_ID
from offroad_sim.rollout import PilotDriver, run_driver
from offroad_sim.world import generate_world, load_scenario
from tests.worlds import rock

SEED = 623
ONSET_XY = (-14.92, 13.60)  # where the old stack braked, 15.2 s into the drive [m]


def _drive(world, until_s: float, scenario: str = "trail_rough", seed: int = SEED, wait: bool = False):
    """Drives the default stack until ``until_s``, a collision, or (unless ``wait``) 1 s stopped."""
    env = gym.make(ENV_ID, scenario=scenario, obs_type="dict", camera_width=128, camera_height=128)
    stopped = []

    def until(view) -> bool:
        stopped.append(view.info["speed_mps"] < 0.2)
        return (
            view.info["time_s"] >= until_s
            or view.info["collision"]
            or not wait
            and len(stopped) > 10
            and all(stopped[-10:])
        )

    try:
        options = None if world is None else {"world": world}
        return run_driver(env, PilotDriver("default"), seed=seed, options=options, until=until)
    finally:
        env.close()


@pytest.fixture(scope="module")
def world():
    return generate_world(load_scenario("trail_rough"), SEED)


def test_the_mud_world_gives_no_phantom_brake(world):
    s, _ = world.trail.project(*ONSET_XY)
    assert any(c.kind == "mud" for c in world.confounders)
    rec = _drive(None, until_s=20.0)
    score = rec.score
    assert score["collisions"] == 0 and score["missed_hazards"] == 0
    assert score["phantom_brakes"] == 0, score["events"]
    assert world.trail.project(*rec.trajectory[-1])[0] > s + 10.0  # it drove past the old onset


def test_the_same_world_with_a_rock_there_still_stops(world):
    s, _ = world.trail.project(*ONSET_XY)
    x, y, _ = world.trail.point_at(s + 8.0)
    ground = float(world.height_at(x, y))
    placed = dataclasses.replace(world, props=(*world.props, rock(x, y, 0.45, ground)))
    rec = _drive(placed, until_s=30.0)
    score = rec.score
    assert score["collisions"] == 0 and score["missed_hazards"] == 0
    assert score["justified_brakes"] >= 1 and score["phantom_brakes"] == 0, score["events"]
    gap = float(np.hypot(*(rec.trajectory[-1] - np.array([x, y]))))
    assert 1.0 < gap < 6.0  # stopped in front of the rock (rear axle to rock centre) [m]


def test_a_rock_confirmed_from_afar_and_missed_close_up_still_stops_the_vehicle():
    rec = _drive(None, until_s=12.0, scenario="rock_on_trail", seed=1437)
    score = rec.score
    assert score["collisions"] == 0 and score["missed_hazards"] == 0, score["events"]
    assert score["justified_brakes"] >= 1 and score["phantom_brakes"] == 0, score["events"]
    assert score["time_s"] < 11.0  # it came to a stop in front of the rock


def test_a_rock_the_segmenter_takes_for_trail_stops_the_vehicle():
    rec = _drive(None, until_s=6.0, scenario="rock_on_trail", seed=1730, wait=True)
    score = rec.score
    assert score["collisions"] == 0 and score["missed_hazards"] == 0, score["events"]
    assert score["justified_brakes"] >= 1 and score["phantom_brakes"] == 0, score["events"]
    assert np.hypot(*(rec.trajectory[-1] - rec.trajectory[-2])) < 0.01  # standing in front of it


def test_a_released_mud_patch_does_not_brake_again_within_a_second():
    # The vehicle waits about 40 s in front of the patch before it drives on (see the module notes).
    rec = _drive(None, until_s=50.0, seed=1415, wait=True)
    score = rec.score
    assert score["collisions"] == 0 and score["missed_hazards"] == 0
    assert score["brake_bursts"] == 0, score["events"]
    assert score["distance_m"] > 20.0  # it drove on past the patch
