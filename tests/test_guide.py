"""The guide "Evaluate your segmenter" (docs/evaluate_your_segmenter.md), end to end at a small
size: simulator data in RUGD's layout, a RUGD network trained and exported to ONNX by the example
script, its perception.yaml, drive, the braking suite's quick cases, a campaign against the shipped
segmenter, and the report."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import yaml

from offroad_sim.cli import main

EXAMPLE = Path(__file__).resolve().parent.parent / "examples" / "evaluate_your_segmenter"


def test_the_guide_runs_end_to_end(tmp_path, capsys):
    data, net = tmp_path / "rugd_sim", tmp_path / "rugd_net"
    args = ["dataset", "--layout", "rugd", "--scenario", "trail_easy,rock_on_trail", "--seeds", "100:106"]
    assert main([*args, "--frames", "4", "--out", str(data)]) == 0
    assert (data / "RUGD_annotations" / "RUGD_annotation-colormap.txt").is_file()
    train = [
        sys.executable,
        str(EXAMPLE / "train_rugd.py"),
        "--data",
        str(data),
        "--out",
        str(net),
        "--steps",
        "60",
    ]
    done = subprocess.run(train, capture_output=True, text=True, check=False)
    assert done.returncode == 0, done.stderr[-2000:]
    assert "test pixel accuracy" in done.stdout and (net / "model.onnx").is_file()
    shutil.copy(EXAMPLE / "perception.yaml", net / "perception.yaml")
    model = str(net / "model.onnx")

    out = tmp_path / "drive_rugd"
    assert main(["drive", "--perception", model, "--scenario", "trail_easy", "--seed", "3", "--max-steps", "60",
                 "--no-video", "--out", str(out)]) == 0  # fmt: skip
    score = json.loads((out / "score.json").read_text())
    assert score["perception"] == model and score["rig"] == "zed2i" and score["hazard_needs_rise"] is True

    suite = tmp_path / "suite_rugd"
    code = main(["regress", "--suite", "braking", "--quick", "--perception", model, "--out", str(suite)])
    assert code in (0, 1)  # a network this small may fail cases; the suite must run them all
    results = json.loads((suite / "results.json").read_text())
    assert results["summary"]["cases"] == 8 and (suite / "junit.xml").is_file()

    campaign = yaml.safe_load((EXAMPLE / "campaign.yaml").read_text())
    campaign.update(seeds="700:702", scenarios=["trail_easy"], max_steps=40)
    campaign["stacks"][0]["perception"] = (
        model  # the file says rugd_net/model.onnx, relative to where it runs
    )
    (tmp_path / "campaign.yaml").write_text(yaml.safe_dump(campaign))
    run = tmp_path / "runs" / "rugd_vs_shipped"
    assert (
        main(["evaluate", "--campaign", str(tmp_path / "campaign.yaml"), "--out", str(run), "--workers", "2"])
        == 0
    )
    report = tmp_path / "report_rugd"
    assert main(["report", str(run), "--out", str(report)]) == 0
    summary = json.loads((report / "summary.json").read_text())
    assert set(summary["stacks"]) == {"rugd_net", "shipped"}
    assert (report / "report.html").is_file() and (report / "report.md").is_file()
