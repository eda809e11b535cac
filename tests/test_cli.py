"""The command line: outputs, exit codes and messages."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from offroad_sim.cli import main


def test_render_writes_every_picture_and_frame_json(tmp_path):
    out = tmp_path / "r"
    assert (
        main(
            [
                "render",
                "--scenario",
                "trail_easy",
                "--seed",
                "1",
                "--out",
                str(out),
                "--width",
                "64",
                "--height",
                "48",
            ]
        )
        == 0
    )
    for name in ("rgb.png", "labels.png", "overlay.png", "depth.png", "depth.npy", "world.png", "frame.json"):
        assert (out / name).stat().st_size > 0, name
    info = json.loads((out / "frame.json").read_text())
    assert info["camera"]["width"] == 64 and info["camera"]["height"] == 48
    assert sum(info["class_histogram"].values()) == pytest.approx(1.0)
    assert info["class_histogram"]["sky"] > 0 and info["class_histogram"]["smooth_trail"] > 0
    depth = np.load(out / "depth.npy")
    assert depth.shape == (48, 64) and depth.dtype == np.float32
    assert not list(out.glob(".*"))  # no temporary files left behind


def test_render_is_deterministic(tmp_path):
    for name in ("a", "b"):
        main(["render", "--seed", "2", "--out", str(tmp_path / name), "--width", "32", "--height", "32"])
    assert (tmp_path / "a" / "labels.png").read_bytes() == (tmp_path / "b" / "labels.png").read_bytes()
    assert (tmp_path / "a" / "rgb.png").read_bytes() == (tmp_path / "b" / "rgb.png").read_bytes()


@pytest.mark.parametrize(
    "args,needle",
    [
        (["render", "--scenario", "nowhere", "--out", "X"], "unknown scenario 'nowhere'"),
        (["render", "--width", "5", "--out", "X"], "--width/--height"),
        (["render", "--at-m", "5000", "--out", "X"], "--at-m"),
        (["evaluate", "--seeds", "3", "--out", "X"], "--seeds"),
    ],
)
def test_bad_input_exits_2_with_a_one_line_message(tmp_path, capsys, args, needle):
    args = [a if a != "X" else str(tmp_path / "o") for a in args]
    assert main(args) == 2
    err = capsys.readouterr().err.strip()
    assert needle in err and len(err.splitlines()) == 1
    assert not (tmp_path / "o").exists()


def test_bad_scenario_file_names_file_and_key(tmp_path, capsys):
    bad = tmp_path / "bad.yaml"
    bad.write_text("trail:\n  width_m: -1\n")
    assert main(["render", "--scenario", str(bad), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert str(bad) in err and "trail.width_m" in err and "allowed" in err


def test_drive_writes_score_trajectory_and_video(tmp_path):
    out = tmp_path / "d"
    assert (
        main(["drive", "--scenario", "trail_easy", "--seed", "0", "--out", str(out), "--max-steps", "30"])
        == 0
    )
    score = json.loads((out / "score.json").read_text())
    for key in ("success", "route_completion", "distance_m", "phantom_brakes", "phantom_brakes_per_km",
                "phantom_brake_causes", "justified_brakes", "collisions", "missed_hazards", "mean_speed_mps",
                "driving_score", "events"):  # fmt: skip
        assert key in score
    assert score["distance_m"] > 5.0 and score["steps"] == 30
    assert (out / "trajectory.png").stat().st_size > 0
    video = [p for p in out.iterdir() if p.suffix in (".mp4", ".gif")]
    assert len(video) == 1 and video[0].stat().st_size > 0


def test_the_hazard_confidence_gate_reaches_the_pilot_and_is_checked(tmp_path, capsys):
    out = tmp_path / "g"
    args = ["drive", "--scenario", "trail_easy", "--seed", "0", "--max-steps", "5", "--no-video"]
    assert main([*args, "--out", str(out), "--hazard-min-confidence", "0"]) == 0
    assert json.loads((out / "score.json").read_text())["hazard_min_confidence"] == 0.0
    capsys.readouterr()
    assert main(["evaluate", "--seeds", "0:1", "--hazard-min-confidence", "1.5"]) == 2
    err = capsys.readouterr().err
    assert "--hazard-min-confidence" in err and "[0, 1]" in err


def test_hazard_needs_rise_reaches_the_pilot(tmp_path):
    from offroad_sim.rollout import Stack, make_driver

    args = ["drive", "--scenario", "trail_easy", "--seed", "0", "--max-steps", "5", "--no-video"]
    cases = (
        (["--rig", "ideal"], False),  # off with exact depth
        (["--rig", "ideal", "--hazard-needs-rise"], True),
        ([], True),  # on under the default rig, which measures depth
        (["--no-hazard-needs-rise"], False),
    )
    for i, (flag, on) in enumerate(cases):
        out = tmp_path / f"r{i}"
        assert main([*args, "--out", str(out), *flag]) == 0
        assert json.loads((out / "score.json").read_text())["hazard_needs_rise"] is on
    assert make_driver(Stack("s", hazard_needs_rise=True, rig="ideal")).config.hazard_needs_rise
    assert not make_driver(Stack("s", rig="ideal")).config.hazard_needs_rise


def test_the_hazard_memory_reaches_the_pilot_and_is_checked(tmp_path, capsys):
    args = ["drive", "--scenario", "trail_easy", "--seed", "0", "--max-steps", "5", "--no-video"]
    cases = (
        (["--hazard-memory", "0"], 0),
        ([], 2),  # two views under the default rig (zed2i, the rise gate on)
        (["--rig", "ideal"], 3),  # three with exact depth
        (["--hazard-memory", "5"], 5),
    )
    for flag, frames in cases:
        out = tmp_path / f"m{frames}"
        assert main([*args, "--out", str(out), *flag]) == 0
        assert json.loads((out / "score.json").read_text())["hazard_memory_frames"] == frames
    capsys.readouterr()
    with pytest.raises(SystemExit) as exc:
        main(["evaluate", "--seeds", "0:1", "--hazard-memory", "-1"])
    assert exc.value.code == 2
    assert "--hazard-memory" in capsys.readouterr().err


def test_console_script_help_lists_the_commands():
    out = subprocess.run(
        [sys.executable, "-m", "offroad_sim.cli", "--help"], capture_output=True, text=True, check=True
    )
    for cmd in ("render", "drive", "evaluate", "bench"):
        assert cmd in out.stdout


def test_train_seg_then_eval_seg_through_the_cli(tmp_path):
    from tests.test_train import write_dataset

    data = write_dataset(tmp_path / "data", {"train": 4, "val": 2, "test": 2}, size=32)
    run = tmp_path / "run"
    args = ["train-seg", "--model", "psp_fcn", "--width", "0.0625", "--data", str(data), "--epochs", "1"]
    assert main([*args, "--out", str(run), "--batch-size", "4", "--threads", "1"]) == 0
    assert (run / "model.safetensors").is_file() and (run / "model.json").is_file()
    out = tmp_path / "eval"
    assert (
        main(["eval-seg", "--checkpoint", str(run), "--data", str(data), "--out", str(out), "--threads", "1"])
        == 0
    )
    half = tmp_path / "half"
    assert main(["export-seg", "--checkpoint", str(run), "--out", str(half), "--onnx"]) == 0
    assert (half / "model.onnx").is_file()
    from offroad_sim.perception.runtime import load_segmenter

    assert load_segmenter(half, runtime="onnx").onnx_path == half / "model.onnx"  # found, not re-exported
    metrics = json.loads((out / "metrics.json").read_text())
    for key in (
        "miou",
        "per_class",
        "confusion",
        "ece",
        "ece_after_temperature",
        "temperature",
        "path_confidence_above_99_7",
    ):
        assert key in metrics
    assert main(["train-seg", "--model", "nope", "--data", str(data), "--out", str(tmp_path / "x")]) == 2

    # Fine-tuning with the schedule, class weights and a step budget reaches the checkpoint's metadata.
    tuned = tmp_path / "tuned"
    extra = ["--init", str(run), "--lr-schedule", "cosine", "--class-weight", "puddle=2.5"]
    extra += ["--steps-per-epoch", "2", "--epochs", "2", "--batch-size", "2", "--threads", "1"]
    assert main([*args[:-2], *extra, "--out", str(tuned)]) == 0
    training = json.loads((tuned / "model.json").read_text())["training"]
    assert training["init"] == str(run) and training["lr_schedule"] == "cosine"
    assert training["class_weights"]["puddle"] == 2.5 and training["class_weights"]["rough_trail"] == 1.5
    assert training["steps_per_epoch"] == 2
    for bad in (
        ["--class-weight", "puddle"],
        ["--class-weight", "mud=2"],
        ["--init", str(tmp_path / "none")],
    ):
        assert main([*args, *bad, "--out", str(tmp_path / "bad")]) == 2
    assert not (tmp_path / "bad" / "model.json").exists()
    assert (
        main(["eval-seg", "--checkpoint", str(tmp_path / "missing"), "--data", str(data), "--out", str(out)])
        == 2
    )


def test_quick_bench_writes_every_measurement(tmp_path, capsys):
    out = tmp_path / "bench.json"
    assert main(["bench", "--quick", "--out", str(out)]) == 0
    result = json.loads(out.read_text())
    assert result["physics"]["steps_per_s"] > 0
    assert [(r["size_px"], r["shadows"]) for r in result["render"]] == [(128, "baked")]
    row = result["render"][0]
    assert (
        row["labels_ms"] > 0 and row["rgb_ms"] > 0 and row["rgb_depth_labels_ms"] > 0
    )  # no timing comparison: the machine is shared
    assert result["segmenter"]["predict_ms_median"] > 0
    assert result["segmenter"]["checkpoint"].endswith("default")
    assert (
        result["error_model"]["perception"] == "oracle+errors"
        and result["error_model"]["predict_ms_median"] > 0
    )
    for key in ("closed_loop", "closed_loop_default"):
        assert result[key]["steps"] == 30 and result[key]["steps_per_s_median"] > 0
    assert result["closed_loop_default"]["perception"] == "default"
    assert result["env_labels_64px"]["steps_per_s_median"] > 0 and result["env_dict_128px"]["px"] == 128
    assert result["reference"]["numpy_ms"] > 0
    assert result["ppo"] is None and result["long_world"] is None  # left out of --quick
    summary = result["summary"]
    assert {t["metric"] for t in summary["targets"]} >= {"closed_loop_oracle_128px_steps_per_s"}
    printed = capsys.readouterr().out
    assert (
        "segmenter_default_128px_ms" in printed and "target closed_loop_oracle_128px_steps_per_s" in printed
    )

    # --compare: the same run as its own baseline gains exactly 1x on every metric.
    again = tmp_path / "again.json"
    assert main(["bench", "--quick", "--out", str(again), "--compare", str(out)]) == 0
    assert "gain/ref" in capsys.readouterr().out
    from offroad_sim.eval.bench import compare

    table = compare(result, result)
    assert table["rows"] and all(r["speedup"] == 1.0 for r in table["rows"])
    assert all(r["speedup_vs_reference"] == 1.0 for r in table["rows"])


def test_bench_compare_rejects_a_file_that_is_not_a_bench_json(tmp_path, capsys):
    bad = tmp_path / "bad.json"
    bad.write_text("{}")
    assert main(["bench", "--quick", "--compare", str(bad), "--out", str(tmp_path / "b.json")]) == 2
    assert "--compare" in capsys.readouterr().err
    assert not (tmp_path / "b.json").exists()


def test_a_scenario_scaled_to_another_length_keeps_its_content_per_metre():
    from offroad_sim.eval.bench import scaled_to_length
    from offroad_sim.world import load_scenario

    full, short = load_scenario("trail_long"), scaled_to_length("trail_long", 150.0)
    assert short.trail.length_m == 150.0 and full.trail.length_m == 1000.0
    assert short.confounders.shadow_trees == round(full.confounders.shadow_trees * 0.15)
    assert short.obstacles.rocks_beside_trail == round(full.obstacles.rocks_beside_trail * 0.15)
    assert short.vegetation == full.vegetation and short.sun == full.sun  # densities stay


def test_frame_cost_by_world_times_every_world_and_seed():
    from offroad_sim.eval.bench import frame_cost_by_world, scaled_to_length

    worlds = {"easy": "trail_easy", "long_60m": scaled_to_length("trail_long", 60.0), "bare": "trail_easy"}
    costs = frame_cost_by_world(worlds, seeds=(0, 1), px=32, points=2, repeats=1, without_props=("bare",))
    assert set(costs) == {"easy", "long_60m", "bare"}
    for c in costs.values():
        assert len(c["per_seed_ms"]) == 2 and all(0.0 < t < 10_000 for t in c["per_seed_ms"])
        assert c["frame_ms_median"] > 0.0 and len(c["ngeom"]) == 2


def test_camera_px_error_names_the_range(capsys):
    import pytest

    with pytest.raises(SystemExit) as exc:
        main(["drive", "--camera-px", "5", "--out", "x"])
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert "16..1024" in err and "17" not in err.replace("16..1024", "")
