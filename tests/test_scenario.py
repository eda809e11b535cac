from __future__ import annotations

import pytest

from offroad_sim.world import ScenarioError, list_scenarios, load_scenario
from offroad_sim.world.scenario import scenario_from_dict

REQUIRED = {"trail_easy", "trail_rough", "shadow_trail", "rock_on_trail"}


def test_shipped_scenarios_load():
    names = set(list_scenarios())
    assert names >= REQUIRED
    for name in names:
        sc = load_scenario(name)
        assert sc.name == name
        assert sc.description


def test_shipped_scenarios_express_their_purpose():
    assert load_scenario("rock_on_trail").obstacles.rocks_on_trail > 0
    shadow = load_scenario("shadow_trail")
    assert shadow.confounders.shadow_trees > 0
    assert shadow.obstacles.rocks_on_trail == 0 and shadow.obstacles.logs_on_trail == 0
    assert load_scenario("trail_rough").terrain.amplitude_m > load_scenario("trail_easy").terrain.amplitude_m


def _write(tmp_path, text):
    path = tmp_path / "bad.yaml"
    path.write_text(text)
    return path


def test_unknown_key_names_file_key_and_allowed(tmp_path):
    path = _write(tmp_path, "trail:\n  lenght_m: 50\n")
    with pytest.raises(ScenarioError) as err:
        load_scenario(path)
    msg = str(err.value)
    assert str(path) in msg and "trail.lenght_m" in msg and "length_m" in msg


def test_wrong_type_and_range(tmp_path):
    with pytest.raises(ScenarioError, match=r"trail\.width_m: expected a number"):
        load_scenario(_write(tmp_path, "trail:\n  width_m: wide\n"))
    with pytest.raises(ScenarioError, match=r"trail\.width_m: 50 is out of range; allowed: \[1.8, 10.0\]"):
        load_scenario(_write(tmp_path, "trail:\n  width_m: 50\n"))
    with pytest.raises(ScenarioError, match=r"obstacles\.rocks_on_trail: expected an integer"):
        load_scenario(_write(tmp_path, "obstacles:\n  rocks_on_trail: 1.5\n"))
    with pytest.raises(
        ScenarioError, match=r"sun\.shadows: 'soft' is not allowed; allowed: baked, realtime, off"
    ):
        load_scenario(_write(tmp_path, "sun:\n  shadows: soft\n"))
    with pytest.raises(ScenarioError, match=r"sun\.shadows: expected a string"):
        load_scenario(_write(tmp_path, "sun:\n  shadows: true\n"))


def test_bad_yaml_and_missing_file(tmp_path):
    with pytest.raises(ScenarioError, match="not valid YAML"):
        load_scenario(_write(tmp_path, "trail: [unclosed\n"))
    with pytest.raises(ScenarioError, match="not found"):
        load_scenario(tmp_path / "missing.yaml")
    with pytest.raises(ScenarioError, match="unknown scenario 'nowhere'; shipped: .*trail_easy"):
        load_scenario("nowhere")
    with pytest.raises(ScenarioError, match="expected a mapping"):
        scenario_from_dict({"trail": 3})
