"""Campaigns: the spec, the worker pool (1 and 2 workers, Ray), resume after kill -9, error rows,
the statistics against hand-computed values, and the report."""

from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pyarrow.parquet as pq
import pytest
import yaml
from scipy import stats

from offroad_sim.cli import main
from offroad_sim.eval.campaign import load_campaign, run_campaign_dir
from offroad_sim.eval.campaign.runner import RESULT_COLUMNS, read_run
from offroad_sim.eval.campaign.spec import CampaignError, campaign_from_dict
from offroad_sim.eval.report import build_report
from offroad_sim.eval.report.stats import poisson_rate, proportion_difference, rate_ratio, wilson
from offroad_sim.io import library_versions

TINY = {
    "campaign": "tiny",
    "scenarios": ["trail_easy"],
    "seeds": "0:2",
    "max_steps": 12,
    "rig": "ideal",  # the keys and rows asserted below are those of exact sensing
    "stacks": [
        {"name": "oracle", "perception": "oracle", "camera_px": 48},
        {"name": "no_memory", "perception": "oracle", "hazard_memory": 0, "camera_px": 48},
    ],
}


def _write(path: Path, spec: dict) -> Path:
    path.write_text(yaml.safe_dump(spec))
    return path


def _results(run: Path) -> list[dict]:
    rows = pq.read_table(run / "episodes.parquet").to_pylist()
    return [{k: r[k] for k in RESULT_COLUMNS} for r in rows]


@pytest.mark.parametrize(
    ("change", "key"),
    [
        ({"stackz": []}, "stackz"),
        ({"seeds": "5:2"}, "seeds"),
        ({"scenarios": ["no_such_scenario"]}, "scenarios[0]"),
        ({"stacks": [{"name": "a", "perceptoin": "oracle"}]}, "stacks[0].perceptoin"),
        ({"stacks": [{"name": "a"}, {"name": "a"}]}, "stacks"),
        ({"stacks": [{"name": "a", "perception": "/no/such/folder"}]}, "stacks[0].perception"),
        ({"stacks": [{"name": "a", "hazard_memory": -1}]}, "stacks[0].hazard_memory"),
        ({"stacks": [{"name": "a", "hazard_needs_rise": "yes"}]}, "stacks[0].hazard_needs_rise"),
        ({"stacks": [{"name": "a", "hazard_min_confidence": 2}]}, "stacks[0].hazard_min_confidence"),
        ({"max_steps": 0}, "max_steps"),
    ],
)
def test_spec_errors_name_the_file_and_key(tmp_path, change, key):
    path = _write(tmp_path / "bad.yaml", {**TINY, **change})
    with pytest.raises(CampaignError) as err:
        load_campaign(path)
    assert str(path) in str(err.value) and f": {key}:" in str(err.value)


def test_stack_key_hashes_settings_not_the_name():
    spec = campaign_from_dict(TINY)
    a, b = spec.stacks
    assert a.key != b.key
    renamed = campaign_from_dict({**TINY, "stacks": [{**TINY["stacks"][0], "name": "other"}]}).stacks[0]
    assert renamed.key == a.key
    assert len(spec.jobs()) == 4
    # A setting added later leaves the key of every stack without it as it was (runs on disk resume).
    assert "hazard_needs_rise" not in a.settings()
    rising = campaign_from_dict(
        {**TINY, "stacks": [{**TINY["stacks"][0], "hazard_needs_rise": True}]}
    ).stacks[0]
    assert rising.hazard_needs_rise and rising.settings()["hazard_needs_rise"] is True and rising.key != a.key


def test_statistics_against_hand_computed_values():
    # Wilson 8/10: (p + z^2/2n -+ z sqrt(p(1-p)/n + z^2/4n^2)) / (1 + z^2/n)
    z = stats.norm.ppf(0.975)
    p, n = 0.8, 10
    centre, half = p + z**2 / (2 * n), z * math.sqrt(p * (1 - p) / n + z**2 / (4 * n**2))
    lo, hi = wilson(8, 10)
    assert lo == pytest.approx((centre - half) / (1 + z**2 / n)) and hi == pytest.approx(
        (centre + half) / (1 + z**2 / n)
    )
    # Exact Poisson (Garwood): [chi2(0.025, 2k) / 2, chi2(0.975, 2k + 2) / 2] / exposure.
    r = poisson_rate(3, 2.0)
    assert r["rate"] == 1.5
    assert r["lo"] == pytest.approx(stats.chi2.ppf(0.025, 6) / 4) and r["hi"] == pytest.approx(
        stats.chi2.ppf(0.975, 8) / 4
    )
    zero = poisson_rate(0, 2.0)
    assert zero["lo"] == 0.0 and zero["hi"] == pytest.approx(stats.chi2.ppf(0.975, 2) / 4)  # an upper bound
    # Rate ratio: given 6 events, the first stack's count is Binomial(6, e1 / (e1 + e2)).
    rr = rate_ratio(5, 2.0, 1, 2.0)
    assert rr["ratio"] == 5.0 and rr["p_value"] == pytest.approx(stats.binomtest(5, 6, 0.5).pvalue)
    uneven = rate_ratio(2, 1.0, 4, 3.0)
    assert uneven["p_value"] == pytest.approx(stats.binomtest(2, 6, 0.25).pvalue)
    assert uneven["lo"] < 1.5 < uneven["hi"]
    assert rate_ratio(0, 1.0, 0, 1.0)["p_value"] == 1.0
    diff = proportion_difference(9, 10, 3, 10)
    assert diff["difference"] == pytest.approx(0.6) and diff["p_value"] < 0.05 and diff["lo"] > 0
    assert proportion_difference(5, 5, 5, 5)["p_value"] == 1.0


def test_one_and_two_workers_give_the_same_rows_and_the_report_has_every_part(tmp_path):
    spec = campaign_from_dict(TINY)
    one = run_campaign_dir(spec, tmp_path / "one", workers=1, progress=False)
    two = run_campaign_dir(spec, tmp_path / "two", workers=2, progress=False)
    assert one["episodes"] == two["episodes"] == 4 and one["errors"] == 0
    assert _results(tmp_path / "one") == _results(tmp_path / "two")
    row = pq.read_table(tmp_path / "one" / "episodes.parquet").to_pylist()[0]
    assert row["stack"] == "oracle" and row["steps"] == 12 and len(row["world_fingerprint"]) == 64
    assert row["package_version"] and row["wall_s"] > 0 and len(row["trajectory_x"]) >= 3
    assert json.loads(row["libraries"]) == library_versions() and json.loads(row["libraries"])["mujoco"]

    summary = build_report(tmp_path / "one", tmp_path / "report")
    assert summary["provenance"]["libraries"] == [library_versions()]  # one machine: one set
    files = {p.name for p in (tmp_path / "report").iterdir()}
    assert {"report.md", "report.html", "summary.json", "phantom_brakes_per_km.png", "goal_rate.png"} <= files
    assert "phantom_brake_causes.png" in files and "failed_paths.png" in files  # 12 steps: no goal
    md = (tmp_path / "report" / "report.md").read_text()
    assert (
        "Per stack and scenario" in md
        and "Stack against the first stack" in md
        and "no_memory vs oracle" in md
    )
    page = (tmp_path / "report" / "report.html").read_text()
    assert page.count("data:image/png;base64,") == len(summary["plots"]) == 4
    # a run outside the working directory is named by its folder, never by this machine's path
    assert summary["run_dir"] == "one" and str(tmp_path) not in md and str(tmp_path) not in page
    saved = json.loads((tmp_path / "report" / "summary.json").read_text())
    assert {(g["stack"], g["scenario"]) for g in saved["groups"]} >= {
        ("oracle", "trail_easy"),
        ("no_memory", "all scenarios"),
    }


def test_an_episode_that_raises_becomes_an_error_row(tmp_path):
    broken = tmp_path / "empty_checkpoint"
    broken.mkdir()
    spec = campaign_from_dict(
        {
            **TINY,
            "seeds": "0:1",
            "stacks": [*TINY["stacks"][:1], {"name": "broken", "perception": str(broken)}],
        }
    )
    result = run_campaign_dir(spec, tmp_path / "run", workers=1, progress=False)
    rows = pq.read_table(tmp_path / "run" / "episodes.parquet").to_pylist()
    assert result["errors"] == 1 and len(rows) == 2
    bad = next(r for r in rows if r["stack"] == "broken")
    assert "checkpoint" in bad["error"].lower() and bad["success"] is None
    assert next(r for r in rows if r["stack"] == "oracle")["error"] is None


def test_resume_after_kill_9_loses_nothing_and_duplicates_nothing(tmp_path):
    spec_path = _write(tmp_path / "c.yaml", {**TINY, "seeds": "0:4", "max_steps": 20})
    run = tmp_path / "run"
    cmd = [
        sys.executable,
        "-m",
        "offroad_sim.cli",
        "evaluate",
        "--campaign",
        str(spec_path),
        "--out",
        str(run),
    ]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
    deadline = time.time() + 120
    while (
        time.time() < deadline
        and len([p for p in (run / "shards").glob("[!.]*.parquet") if ".events." not in p.name]) < 2
    ):
        time.sleep(0.2)
    os.killpg(proc.pid, signal.SIGKILL)  # the main process and its worker
    proc.wait()
    shards = [p for p in (run / "shards").glob("[!.]*.parquet") if ".events." not in p.name]
    assert 2 <= len(shards) < 8
    # Atomic: every shard in place is whole (a write the kill interrupted stays a hidden
    # temporary, which the resume below clears).
    for p in (run / "shards").glob("[!.]*.parquet"):
        pq.read_table(p)

    assert main(["evaluate", "--campaign", str(spec_path), "--out", str(run)]) == 2  # a run is there
    assert main(["evaluate", "--campaign", str(spec_path), "--out", str(run), "--resume"]) == 0
    resumed = _results(run)
    assert len(resumed) == 8 and len({(r["stack"], r["seed"]) for r in resumed}) == 8
    assert not list((run / "shards").glob(".*tmp*"))
    fresh = run_campaign_dir(load_campaign(spec_path), tmp_path / "fresh", progress=False)
    assert fresh["episodes"] == 8 and _results(tmp_path / "fresh") == resumed


def test_a_killed_write_left_in_the_shards_is_ignored_and_cleared(tmp_path):
    # A kill between writing a shard's temporary and renaming it leaves the temporary behind:
    # reading the run skips it, a resume removes it, and the episode it held is driven again.
    spec = campaign_from_dict({**TINY, "stacks": TINY["stacks"][:1]})
    run = tmp_path / "run"
    run_campaign_dir(spec, run, progress=False)
    complete = _results(run)
    shards = run / "shards"
    one = sorted(p for p in shards.glob("*.parquet") if ".events." not in p.name)[0]
    stale = shards / f".{one.name}.0123456789ab.tmp.parquet"
    stale.write_bytes(one.read_bytes()[:40])  # a partial write
    one.unlink()
    for consolidated in ("episodes.parquet", "events.parquet"):
        (run / consolidated).unlink()
    episodes, _ = read_run(run)
    assert episodes.num_rows == len(complete) - 1  # the finished shards; the partial one is skipped
    run_campaign_dir(spec, run, resume=True, progress=False)
    assert not stale.exists()
    assert _results(run) == complete


def test_ray_backend_gives_the_same_rows_as_the_local_pool(tmp_path):
    pytest.importorskip("ray")
    spec = campaign_from_dict({**TINY, "stacks": TINY["stacks"][:1]})
    run_campaign_dir(spec, tmp_path / "local", workers=2, progress=False)
    result = run_campaign_dir(spec, tmp_path / "ray", workers=2, backend="ray", progress=False)
    assert result["episodes"] == 2 and result["errors"] == 0
    assert _results(tmp_path / "ray") == _results(tmp_path / "local")


def test_stacks_without_a_rig_take_the_campaigns_or_the_default_rig():
    from offroad_sim.sensors.rig import DEFAULT_RIG

    plain = {k: v for k, v in TINY.items() if k != "rig"}
    assert campaign_from_dict(plain).stacks[0].rig == DEFAULT_RIG
    assert campaign_from_dict(TINY).stacks[0].rig == "ideal"
    mixed = {**TINY, "stacks": [{"name": "a", "rig": "d435"}, {"name": "b"}]}
    assert [s.rig for s in campaign_from_dict(mixed).stacks] == ["d435", "ideal"]
    with pytest.raises(CampaignError, match="rig"):
        campaign_from_dict({**TINY, "rig": ""})
    with pytest.raises(CampaignError, match=r"stacks\[0\].rig"):
        campaign_from_dict({**TINY, "rig": "no_such_rig"})
