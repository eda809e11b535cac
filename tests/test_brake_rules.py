"""tools/brake_rules.py: the head's traces, and the offline first-onset sweep of decision rules."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tools"))
import brake_rules  # noqa: E402


def trace(p, hazard_from=None, hazard_m=None, speed=6.8, braking_from=None):
    """Rows t, speed, hazard, hazard_m, p, braking, command: a vehicle at ``speed`` closing on a hazard
    that enters the corridor at step ``hazard_from`` ``hazard_m`` metres ahead (0.68 m a step)."""
    n = len(p)
    rows = []
    for i, v in enumerate(p):
        on = hazard_from is not None and i >= hazard_from
        d = hazard_m - 0.68 * (i - hazard_from) if on else np.inf
        braking = braking_from is not None and i >= braking_from
        rows.append([0.1 * i, speed, float(on), d, v, float(braking), -1.0 if braking else 0.0])
    return np.array(rows).reshape(n, 7)


def test_first_onset_of_each_kind_of_rule():
    p = np.array([0.1, 0.92, 0.5, 0.96, 0.91, 0.2])
    assert brake_rules.first_onset(p, ("all", 2, 0.9)) == 4
    assert brake_rules.first_onset(p, ("all", 1, 0.95)) == 3
    assert brake_rules.first_onset(p, ("all", 3, 0.9)) is None
    assert brake_rules.first_onset(p, ("mofk", 2, 3, 0.9)) == 3  # 0.92 and 0.96 within three steps
    # mean log-odds of 0.92 and 0.5 is below 0.9's; of 0.96 and 0.91 above
    assert brake_rules.first_onset(p, ("mean", 2, 0.9)) == 4
    with pytest.raises(ValueError, match="unknown rule"):
        brake_rules.first_onset(p, ("any", 1, 0.5))


def test_an_earlier_rule_saves_a_late_rock_and_costs_a_phantom_on_a_spiky_trail():
    # the recorded rule (two in a row >= 0.9) brakes at step 6, 3.9 m before the rock at 6.8 m/s:
    # too late (stopping needs 0.68 + 3.67 m); one step >= 0.95 would have braked at step 2, 6.6 m before
    rock_p = [0.1, 0.5, 0.96, 0.7, 0.8, 0.93, 0.99, 0.99]
    rock = {"kind": "rock", "seed": 1, "collisions": 1, "trace": trace(rock_p, 1, 7.3, braking_from=6)}
    safe = {
        "kind": "rock",
        "seed": 2,
        "collisions": 0,
        "trace": trace([0.1, 0.95, 0.99], 1, 9.0, braking_from=2),
    }
    trail_p = [0.1, 0.97, 0.2, 0.1]
    trail = {"kind": "trail", "scenario": "trail_rough", "seed": 3, "trace": trace(trail_p)}
    # the hazard enters the corridor right after the step that brakes: justified, as the scorer has it
    edge = {"kind": "trail", "scenario": "trail_easy", "seed": 4, "trace": trace([0.1, 0.97, 0.99], 2, 9.0)}
    cases = [
        {"kind": "case", "id": "shadow", "expect": "no_brake", "passed": True, "trace": trace([0.1, 0.96, 0.1])},
        {"kind": "case", "id": "rock", "expect": "stop", "passed": False,
         "trace": trace([0.2, 0.96, 0.5, 0.99, 0.99], 0, 12.0, braking_from=4)},
    ]  # fmt: skip
    traces = [rock, safe, trail, edge, *cases]
    recorded = brake_rules.evaluate(("all", 2, 0.9), traces)
    assert recorded["late_rocks"] == [1] and recorded["trail_phantom_episodes"] == []
    assert recorded["false_activations"] == [] and recorded["stops"] == 0
    early = brake_rules.evaluate(("all", 1, 0.95), traces)
    assert early["late_rocks"] == [] and early["trail_phantom_episodes"] == ["trail_rough:3"]
    assert early["false_activations"] == ["shadow"] and early["stops"] == 1


def test_seed_spans_join_ranges_and_refuse_anything_else():
    assert brake_rules._span("5:7,10:11") == [5, 6, 10]
    with pytest.raises(SystemExit, match="A:B"):
        brake_rules._span("5-7")


def test_record_refuses_a_folder_that_is_no_policy_with_a_head_and_writes_nothing(tmp_path, capsys):
    out = tmp_path / "t.jsonl"
    assert brake_rules.main(["record", str(tmp_path / "nope"), str(out), "--rocks", "30003:30004"]) == 2
    assert "nope" in capsys.readouterr().err and not out.exists()
    assert (
        brake_rules.main(
            ["record", str(ROOT / "policies" / "policy_default"), str(out), "--rocks", "30003:30004"]
        )
        == 2
    )
    assert "no brake_head" in capsys.readouterr().err and not out.exists()


def test_record_then_sweep_write_traces_a_table_and_a_plot(tmp_path):
    out = tmp_path / "t.jsonl"
    assert brake_rules.main(["record", str(ROOT / "policies" / "policy_grid"), str(out), "--rocks", "30003:30004",
                             "--rock-steps", "12", "--workers", "1"]) == 0  # fmt: skip
    (line,) = out.read_text().splitlines()
    rec = json.loads(line)
    assert rec["kind"] == "rock" and rec["seed"] == 30003
    assert set(rec["trace"]) == set(brake_rules.COLUMNS) and len(rec["trace"]["p"]) == 12
    assert all(0.0 <= v <= 1.0 for v in rec["trace"]["p"]) and rec["trace"]["speed"][-1] > 0
    assert brake_rules.main(["sweep", str(tmp_path / "sweep"), str(out)]) == 0
    rules = json.loads((tmp_path / "sweep" / "rules.json").read_text())["rules"]
    assert len(rules) == len(brake_rules.RULES) and all(r["rocks"] == 1 for r in rules)
    assert (tmp_path / "sweep" / "tradeoff.png").stat().st_size > 0
    assert "| 2 in a row >= 0.9 |" in (tmp_path / "sweep" / "rules.md").read_text()
    assert (
        brake_rules.main(["plot", str(tmp_path / "one.png"), str(out), "--seed", "30003", "--until", "2"])
        == 0
    )
    assert (tmp_path / "one.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert brake_rules.main(["plot", str(tmp_path / "none.png"), str(out), "--seed", "1"]) == 2
    assert not (tmp_path / "none.png").exists()
