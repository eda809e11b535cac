"""Sensor rigs: the stereo depth model against its formula, occlusion and texture holes, camera
effects, the command delay line and actuator lag, determinism, rig files, and the ideal rig."""

from __future__ import annotations

import dataclasses
import json
import math

import gymnasium as gym
import numpy as np
import pytest

import offroad_sim
from offroad_sim.cli import main
from offroad_sim.geometry import CameraSpec
from offroad_sim.sensors import IDEAL, CommandPipe, RigError, load_rig
from offroad_sim.sensors.effects import AutoExposure, motion_blur
from offroad_sim.sensors.stereo import occluded, stereo_depth

CAMERA = CameraSpec(width=128, height=128)


def textured(h: int = 128, w: int = 128, seed: int = 0) -> np.ndarray:
    return np.random.default_rng(seed).integers(0, 256, (h, w, 3), dtype=np.uint8)


@pytest.mark.parametrize("name", ["zed2i", "d435"])
@pytest.mark.parametrize("z_m", [3.0, 5.0])
def test_stereo_noise_matches_its_formula(name, z_m):
    """RMS depth error = Z^2 * sqrt(subpixel^2 + step^2 / 12) / (f * B), within 10 %, on a textured
    wall at Z (a frontal plane: no occlusion), over 8 frames of 16 k pixels."""
    spec = dataclasses.replace(load_rig(name).depth, min_range_m=0.0)
    depth = np.full((128, 128), z_m, np.float32)
    rng = np.random.default_rng(1)
    errors = np.concatenate(
        [(stereo_depth(depth, textured(), CAMERA, spec, rng) - z_m).ravel() for _ in range(8)]
    )
    assert np.isnan(errors).mean() < 0.06  # only the band the second camera cannot see
    measured = float(np.sqrt(np.nanmean(errors**2)))
    assert measured == pytest.approx(spec.depth_sigma_m(z_m), rel=0.10)
    assert abs(float(np.nanmean(errors))) < 0.25 * measured  # no bias to speak of


def test_the_two_rigs_differ_as_their_baselines_and_focal_lengths_say():
    zed, d435 = load_rig("zed2i").depth, load_rig("d435").depth
    ratio = d435.depth_sigma_m(4.0) / zed.depth_sigma_m(4.0)
    expected = (d435.disparity_sigma_px / (d435.focal_px * 0.05)) / (
        zed.disparity_sigma_px / (zed.focal_px * 0.12)
    )
    assert ratio == pytest.approx(expected) and ratio > 2


def test_occlusion_holes_sit_left_of_a_foreground_edge():
    """A box at 2 m before a wall at 10 m: the second camera (to the right) cannot see the wall just
    left of the box, a band as wide as the disparity difference."""
    f, b = CAMERA.focal_px, 0.12
    depth = np.full((64, 128), 10.0, np.float32)
    depth[:, 60:90] = 2.0
    d = f * b / depth
    hole = occluded(d)
    band = d[0, 60] - d[0, 0]  # camera pixels the box shifts over the wall
    row = hole[10]
    assert not row[60:90].any()  # the box itself is seen
    left = row[int(d[0, 0]) + 1 : 60]  # the wall between the border band and the box
    assert left[-3:].all() and abs(int(left.sum()) - band) <= 1.5 and not left[:-6].any()
    assert row[: int(d[0, 0])].all()  # the left border band: outside the second image
    assert not row[95:].any()


def test_textureless_regions_and_out_of_range_pixels_are_nan():
    spec = load_rig("zed2i").depth
    rgb = textured()
    rgb[:, 80:] = 128  # flat grey: no match
    depth = np.full((128, 128), 4.0, np.float32)
    depth[:10] = 500.0  # far beyond max_range_m
    out = stereo_depth(depth, rgb, CAMERA, spec, np.random.default_rng(0))
    assert np.isnan(out[20:, 85:]).all()
    assert np.isnan(out[:10]).all()
    assert np.isfinite(out[20:, 20:70]).mean() > 0.99


def test_command_latency_and_actuator_lag():
    pipe = CommandPipe(latency_s=0.15, steer_tau_s=0.0, throttle_brake_tau_s=0.0)
    pipe.push(0.0, [0.5, 1.0])
    assert list(pipe.advance(0.145, 0.005)) == [0.0, 0.0]
    assert list(pipe.advance(0.150, 0.005)) == [0.5, 1.0]
    lag = CommandPipe(latency_s=0.0, steer_tau_s=0.2, throttle_brake_tau_s=0.0)
    lag.push(0.0, [1.0, -1.0])
    t, out = 0.0, None
    for _ in range(40):  # 0.2 s in 5 ms steps: one time constant
        out = lag.advance(t, 0.005)
        t += 0.005
    assert out[0] == pytest.approx(1 - math.exp(-1.0), abs=1e-9) and out[1] == -1.0
    assert CommandPipe.step_response(0.2, 0.2) == pytest.approx(1 - math.exp(-1.0))


def _first_brake_step(rig) -> int:
    """The step whose info first reports braking, driving 3 steps of throttle then full brake; the
    scorer reports its braking onset at the same step."""
    env = gym.make(offroad_sim.ENV_ID, scenario="trail_easy", obs_type="labels", camera_width=32, camera_height=32,
                   rig=rig)  # fmt: skip
    env.reset(seed=0, options={"speed_mps": 4.0})
    for k in range(12):
        _, _, _, _, info = env.step(np.array([0.0, 0.5 if k < 3 else -1.0], np.float32))
        onsets = [e for e in info["events"] if e["kind"] in ("phantom_brake", "justified_brake")]
        assert bool(onsets) == info["braking"], (k, info["events"])
        if info["braking"]:
            env.close()
            return k
    env.close()
    raise AssertionError("never braked")


@pytest.mark.parametrize("steps", [1, 3])
def test_a_fixed_latency_of_k_control_steps_shifts_the_brake_onset_by_k(steps):
    base = _first_brake_step(IDEAL)
    delayed = dataclasses.replace(IDEAL, name="late", latency_ms=100.0 * steps)
    assert _first_brake_step(delayed) == base + steps


def test_actuator_lag_slows_the_speed_response():
    def speeds(rig) -> list[float]:
        env = gym.make(offroad_sim.ENV_ID, scenario="trail_easy", obs_type="labels", camera_width=32,
                       camera_height=32, rig=rig)  # fmt: skip
        env.reset(seed=0)
        out = [env.step(np.array([0.0, 1.0], np.float32))[4]["speed_mps"] for _ in range(5)]
        env.close()
        return out

    fast, slow = speeds(IDEAL), speeds(dataclasses.replace(IDEAL, name="lag", throttle_brake_lag_s=0.5))
    assert all(s < f for s, f in zip(slow, fast, strict=True)) and slow[-1] > 0.3 * fast[-1]


def test_every_effect_on_is_deterministic_per_seed_and_the_depth_observation_marks_invalid_with_0():
    def run(seed: int):
        env = gym.make(offroad_sim.ENV_ID, scenario="shadow_trail", obs_type="dict", camera_width=64,
                       camera_height=64, rig="zed2i")  # fmt: skip
        obs, _ = env.reset(seed=seed)
        frames = [obs]
        for _ in range(4):
            frames.append(env.step(np.array([0.1, 0.6], np.float32))[0])
        depth = env.unwrapped.sensed.depth.copy()
        env.close()
        return frames, depth

    (a, da), (b, db), (c, _) = run(3), run(3), run(4)
    for x, y in zip(a, b, strict=True):
        for key in ("rgb", "depth_dm", "state"):
            np.testing.assert_array_equal(x[key], y[key])
    np.testing.assert_array_equal(da, db)
    assert not np.array_equal(a[-1]["rgb"], c[-1]["rgb"])
    assert np.isnan(da).any() and np.all(a[-1]["depth_dm"][np.isnan(da)] == 0)


def test_motion_blur_streaks_the_near_ground_and_auto_exposure_lags():
    rgb = textured(64, 64)
    depth = np.full((64, 64), 50.0, np.float32)
    depth[40:] = 2.0
    cam = CameraSpec(width=64, height=64)
    out = motion_blur(rgb, depth, cam, speed_mps=10.0, yaw_rate_rps=0.0, exposure_s=0.02)
    near = np.abs(out[50:].astype(int) - rgb[50:]).mean()
    far = np.abs(out[5:25, 20:44].astype(int) - rgb[5:25, 20:44]).mean()
    assert near > 10 and far < near / 3
    ae = AutoExposure(target=0.45, tau_s=0.3)
    dark, bright = np.full((8, 8, 3), 40, np.uint8), np.full((8, 8, 3), 160, np.uint8)
    ae.apply(dark, 0.1)
    first = ae.apply(bright, 0.1).mean()
    for _ in range(30):
        settled = ae.apply(bright, 0.1).mean()
    assert first > settled + 40 and settled == pytest.approx(0.45 * 255, abs=3)


def test_nan_depth_reaches_the_pilot_handled(tmp_path):
    """The pilot, the rise test, the hazard memory and the video on a rig whose depth is mostly NaN."""
    from offroad_sim.eval.drive import drive
    from offroad_sim.rollout import Stack

    rigfile = tmp_path / "holes.yaml"
    rigfile.write_text("rig: holes\ndepth: {model: stereo, baseline_m: 0.05, width_px: 256, hfov_deg: 90, "
                       "subpixel_px: 0.3, max_range_m: 6.0, min_texture: 2.0}\n")  # fmt: skip
    assert np.isnan(
        stereo_depth(np.full((32, 32), 7.0, np.float32), textured(32, 32), CAMERA, load_rig(rigfile).depth,
                     np.random.default_rng(0))
    ).all()  # fmt: skip
    with np.errstate(all="raise"):  # a NaN that reaches arithmetic unhandled raises
        s = drive(
            "rock_on_trail", 3, tmp_path / "out", Stack("s", rig=str(rigfile)), video=True, max_steps=60
        )
    assert s["rig"] == "holes" and s["steps"] == 60 and "drive.mp4" in s["files"]


def test_the_ideal_rig_changes_nothing():
    def frames(**kw):
        env = gym.make(offroad_sim.ENV_ID, scenario="rock_on_trail", obs_type="dict", camera_width=48,
                       camera_height=48, **kw)  # fmt: skip
        out = [env.reset(seed=2)[0]]
        out += [env.step(np.array([0.2, 0.7], np.float32))[0] for _ in range(3)]
        env.close()
        return out

    for x, y in zip(frames(), frames(rig="ideal"), strict=True):
        for key in x:
            np.testing.assert_array_equal(x[key], y[key])
    assert IDEAL.is_ideal and load_rig("ideal") == IDEAL


def test_bad_rig_files_name_the_file_and_key(tmp_path, capsys):
    bad = tmp_path / "bad.yaml"
    bad.write_text("rig: r\ndepth: {model: stereo, baseline: 0.1}\n")
    with pytest.raises(RigError, match=r"bad.yaml: depth.baseline: unknown key"):
        load_rig(bad)
    bad.write_text("rig: r\ndepth: {model: lidar}\n")
    with pytest.raises(RigError, match=r"depth.model: expected one of exact, stereo"):
        load_rig(bad)
    bad.write_text("rig: r\ndepth: {model: stereo, width_px: 640, hfov_deg: 90}\n")
    with pytest.raises(RigError, match=r"depth.baseline_m: the stereo model needs it"):
        load_rig(bad)
    bad.write_text("rig: r\nlatency: 100\n")
    args = ["drive", "--max-steps", "2", "--no-video", "--out", str(tmp_path / "o"), "--rig", str(bad)]
    assert main(args) == 2
    err = capsys.readouterr().err
    assert "bad.yaml: latency: unknown key" in err and not (tmp_path / "o").exists()
    assert (
        main(["drive", "--max-steps", "2", "--no-video", "--out", str(tmp_path / "o"), "--rig", "lidar9"])
        == 2
    )
    assert "d435" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["drive", "--out", str(tmp_path / "o"), "--latency-ms", "-5"])


def test_a_rig_is_part_of_the_stack_and_its_score(tmp_path):
    from offroad_sim.rollout.stack import Stack, stack_from_dict

    ideal = stack_from_dict({"name": "a", "perception": "oracle"}, default_rig="ideal")
    assert ideal.key == stack_from_dict({"name": "a", "perception": "oracle", "rig": "ideal"}).key
    zed = stack_from_dict({"name": "a", "perception": "oracle", "rig": "zed2i"})
    late = stack_from_dict({"name": "a", "perception": "oracle", "rig": "zed2i", "latency_ms": 250})
    assert len({ideal.key, zed.key, late.key}) == 3
    assert late.sensor_rig().latency_ms == 250.0
    with pytest.raises(Exception, match=r"stack.rig"):
        stack_from_dict({"name": "a", "rig": "nonesuch"})
    out = tmp_path / "d"
    assert main(["drive", "--scenario", "trail_easy", "--max-steps", "5", "--no-video", "--rig", "zed2i",
                 "--latency-ms", "200", "--out", str(out)]) == 0  # fmt: skip
    assert json.loads((out / "score.json").read_text())["rig"] == "zed2i@200.0ms"
    assert Stack("b", rig="ideal").record()["rig"] == "ideal"
    assert Stack("b").record()["rig"] == "zed2i"  # the default rig


def test_the_stereo_model_agrees_with_a_real_matcher_within_stated_bounds(tmp_path):
    """OpenCV's StereoSGBM on rendered pairs against the single-view model with SGBM's fitted
    subpixel error: SGBM's error grows as Z^2 (its per-bin subpixel estimates within 2x of each
    other), the model's robust error is within 1.6x of SGBM's in every bin from 4 m, and the
    shares without depth differ by at most 0.15."""
    from offroad_sim.eval.studies.sensing import study_stereo

    doc = study_stereo(tmp_path, scenarios=("trail_easy", "rock_on_trail"), seeds=(11,), positions_m=(5.0, 20.0),
                       progress=False)  # fmt: skip
    per_bin = doc["sgbm_subpixel_px_per_bin"]
    assert len(per_bin) >= 3 and max(per_bin) / min(per_bin) < 2.0
    assert 0.05 < doc["sgbm_subpixel_px"] < 0.4
    for row in doc["bins"]["all"]:
        if row["range_m"][0] >= 4.0:
            assert 1 / 1.6 < row["model"]["sigma_m"] / row["sgbm"]["sigma_m"] < 1.6, row
        assert abs(row["model"]["invalid_share"] - row["sgbm"]["invalid_share"]) <= 0.15, row
    assert (tmp_path / "stereo.png").stat().st_size > 10_000 and (tmp_path / "stereo.json").exists()


def test_the_sgbm_rig_matches_a_rendered_second_view_in_the_loop():
    env = gym.make(offroad_sim.ENV_ID, scenario="trail_easy", obs_type="dict", camera_width=96, camera_height=96,
                   rig="zed2i_sgbm")  # fmt: skip
    env.reset(seed=1)
    for _ in range(3):
        env.step(np.array([0.0, 0.5], np.float32))
    u = env.unwrapped
    exact, sensed = u.frame.depth, u.sensed.depth
    near = np.isfinite(sensed) & (exact < 10.0)
    assert near.mean() > 0.3 and np.isnan(sensed).any()
    assert float(np.median(np.abs(sensed[near] - exact[near]) / exact[near])) < 0.05
    env.close()


def test_a_measured_latency_takes_the_drivers_compute_time():
    """``latency_ms: measured``: each command acts after the compute time the runner reports."""
    rig = dataclasses.replace(IDEAL, name="measured", latency_ms="measured")
    env = gym.make(offroad_sim.ENV_ID, scenario="trail_easy", obs_type="labels", camera_width=32, camera_height=32,
                   rig=rig)  # fmt: skip
    env.reset(seed=0, options={"speed_mps": 4.0})
    env.unwrapped.compute_latency_s = 0.2  # what run_driver sets from the time `act` took
    braking = [env.step(np.array([0.0, -1.0], np.float32))[4]["braking"] for _ in range(3)]
    assert braking == [False, False, True]
    env.close()
    from offroad_sim.rollout import ScriptedDriver, run_driver

    env = gym.make(offroad_sim.ENV_ID, scenario="trail_easy", obs_type="labels", camera_width=32, camera_height=32,
                   rig=rig)  # fmt: skip
    run_driver(env, ScriptedDriver(lambda k: [0.0, 0.5]), seed=0, max_steps=2)
    assert 0.0 < env.unwrapped.compute_latency_s < 0.5
    env.close()


def test_the_sensing_study_writes_each_condition_with_intervals(tmp_path, capsys):
    suite = tmp_path / "tiny.yaml"
    suite.write_text(
        "suite: tiny\ndefaults: {scenario: trail_easy, window_after_m: 5.0}\ncases:\n"
        "  - {id: shadow, expect: no_brake, seed: 8, speed_mps: 5.0, place: {kind: shadow, at_m: 12.0, width_m: 3.0}}\n"
        "  - {id: rock, expect: stop, seed: 30, speed_mps: 5.0, place: {kind: rock, at_m: 12.0, size_m: 0.4}}\n"
    )
    from offroad_sim.eval.studies.sensing import study_sensing
    from offroad_sim.rollout import Stack

    doc = study_sensing(Stack("base", "oracle", camera_px=64), tmp_path / "study", depth_rigs=("ideal", "zed2i"),
                        latencies_ms=(0.0, 300.0), scenarios=("trail_easy",), seeds=(3, 4), suite=str(suite),
                        workers=1, max_steps=30, progress=False)  # fmt: skip
    names = [c["condition"] for c in doc["conditions"]]
    assert names == ["ideal_0ms", "ideal_300ms", "zed2i_0ms", "zed2i_300ms"]
    for c in doc["conditions"]:
        assert c["suite"]["cases"] == 2 and c["scenarios"]["episodes"] == 1
        assert c["scenarios"]["phantom_brakes"]["hi"] > 0 and set(c["suite"]["by_speed_mps"]) == {"5"}
    gaps = {c["condition"]: c["suite"]["stop_gap_m"]["min"] for c in doc["conditions"]}
    assert gaps["ideal_300ms"] < gaps["ideal_0ms"]  # the same stop, 0.3 s later: nearer the rock
    for name in ("sensing.json", "sensing.md", "sensing.png"):
        assert (tmp_path / "study" / name).stat().st_size > 200


def test_stacks_are_judged_under_the_default_rig_with_the_rise_gate_and_ideal_keeps_its_keys():
    from offroad_sim.rollout.stack import Stack, stack_from_dict
    from offroad_sim.sensors import DEFAULT_RIG

    default = Stack("d", perception="default")
    assert default.rig == DEFAULT_RIG == "zed2i"
    assert default.needs_rise() and default.traversability().hazard_needs_rise
    assert default.traversability().depth_sigma_per_m2 > 0 and default.traversability().latency_s == 0.15
    # The behaviour, not how it was asked for: the explicit stack is the same stack.
    explicit = Stack("e", perception="default", rig="zed2i", hazard_needs_rise=True)
    assert default.key == explicit.key
    plain = Stack("p", perception="default", rig="zed2i", hazard_needs_rise=False)
    assert not plain.needs_rise() and plain.key == "60ec1550334527f9"  # the key of the zed2i baseline
    ideal = Stack("i", perception="default", rig="ideal")
    assert not ideal.needs_rise() and "rig" not in ideal.settings()
    assert ideal.key == "88bed3ba2db0a647"  # the key the default stack had before rigs existed
    assert stack_from_dict({"name": "x", "perception": "default"}).key == default.key
    assert stack_from_dict({"name": "x", "perception": "default"}, default_rig="ideal").key == ideal.key
