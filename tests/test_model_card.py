"""The shipped segmenter's model card: its per-scenario numbers reproduce from the commands it gives.

``policies/default/per_scenario.json`` holds each scenario's commands (with ``DATA`` and ``OUT`` for
folders) and the metrics they gave; ``MODEL_CARD.md`` shows them. This test reruns one scenario's
commands (shadow_trail, the hardest: low sun) and checks the numbers, and checks the card's table.
"""

from __future__ import annotations

import json
import shlex

import pytest

from offroad_sim.cli import main
from offroad_sim.resources import data_dir

CARD = data_dir("policies") / "default"
RECORD = json.loads((CARD / "per_scenario.json").read_text())


def test_the_card_table_shows_every_scenario_measured():
    card = (CARD / "MODEL_CARD.md").read_text()
    assert set(RECORD["scenarios"]) >= {
        "trail_easy",
        "trail_rough",
        "shadow_trail",
        "rock_on_trail",
        "trail_long",
    }
    for name, entry in RECORD["scenarios"].items():
        assert entry["miou"] >= 0.80, name  # the goal: at least 0.80 on each scenario's unseen worlds
        assert f"| {name} | **{entry['miou']:.3f}** |" in card, name


def test_shadow_trail_numbers_reproduce_from_the_card_commands(tmp_path):
    entry = RECORD["scenarios"]["shadow_trail"]
    folders = {"DATA": str(tmp_path / "data"), "OUT": str(tmp_path / "eval")}
    for command in entry["commands"]:
        argv = [folders.get(a, a) for a in shlex.split(command)]
        assert argv[0] == "offroad-sim"
        assert main(argv[1:]) == 0, command
    got = json.loads((tmp_path / "eval" / "metrics.json").read_text())
    assert got["num_images"] == entry["frames"] and got["labelled_pixels"] == entry["labelled_pixels"]
    assert got["miou"] == pytest.approx(entry["miou"], abs=1e-4)
    for name, iou in entry["iou"].items():
        assert got["per_class"][name]["iou"] == pytest.approx(iou, abs=1e-3), name
