"""World generation (pure numpy): scenario + seed -> terrain, trail, class raster, props, confounders."""

from offroad_sim.world.generate import generate_world
from offroad_sim.world.scenario import Scenario, ScenarioError, list_scenarios, load_scenario
from offroad_sim.world.types import (
    CONFOUNDER_BITS,
    CONFOUNDER_KINDS,
    Confounder,
    Pose2,
    Prop,
    PropPart,
    Trail,
    World,
)

__all__ = [
    "CONFOUNDER_BITS",
    "CONFOUNDER_KINDS",
    "Confounder",
    "Pose2",
    "Prop",
    "PropPart",
    "Scenario",
    "ScenarioError",
    "Trail",
    "World",
    "generate_world",
    "list_scenarios",
    "load_scenario",
]
