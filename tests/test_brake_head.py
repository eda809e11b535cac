"""The learned brake head: its inputs, its on/off hysteresis, a policy folder with a head, and
``train-brake`` end to end."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
import torch

from offroad_sim.classes import SKY
from offroad_sim.cli import main
from offroad_sim.envs.segmentation_obs import ObservationSpec
from offroad_sim.errors import InputError
from offroad_sim.learn.brake_head import (
    FRAMES,
    GRID_CHANNELS,
    BrakeHead,
    BrakeHeadConfig,
    BrakeInputs,
    BrakeNet,
    GridBrakeNet,
    GridInputs,
    crop_box,
    load_net,
    save_net,
)
from offroad_sim.learn.brake_training import BrakeFrames, brake_labels, fit
from offroad_sim.learn.policy import META_FILE, PolicyDriver, PolicyError, load_policy
from offroad_sim.perception.runtime.segmenter import Segmentation
from offroad_sim.rollout import run_driver
from offroad_sim.vehicle import CORRIDOR
from tests.test_policy import constant_policy, dict_env


def camera(px: int) -> tuple:
    return (px, px, 60.0, 12.0, 1.6)  # the shipped scenarios' camera at px x px


def fixed_net(px: int, probability: float) -> BrakeNet:
    """A real BrakeNet for a ``px`` camera whose output is ``probability`` whatever it sees (its score
    layer's weights zeroed, its bias set)."""
    rows, cols = crop_box(px, px)
    net = BrakeNet(rows.stop - rows.start, cols.stop - cols.start, camera(px))
    set_probability(net, probability)
    return net.eval()


def set_probability(net: BrakeNet, probability: float) -> None:
    with torch.no_grad():
        net.score.weight.zero_()
        net.score.bias.fill_(math.log(probability / (1.0 - probability)))


def with_head(folder, probability: float, camera_px: int = 128, **config) -> object:
    """Adds a head of constant ``probability`` to a policy folder, for a ``camera_px`` camera."""
    save_net(fixed_net(camera_px, probability), folder / "brake_head.pt")
    meta = json.loads((folder / META_FILE).read_text())
    meta["brake_head"] = BrakeHeadConfig(**config).to_dict()
    (folder / META_FILE).write_text(json.dumps(meta))
    return folder


def inputs_of(h: int = 24, w: int = 24, speed: float = 3.0) -> dict[str, np.ndarray]:
    return {"labels": np.zeros((FRAMES, h, w), np.uint8), "confidence": np.zeros((1, h, w), np.uint8),
            "depth": np.zeros((1, h, w), np.uint8), "speed": np.array([speed], np.float32)}  # fmt: skip


@pytest.mark.parametrize(
    ("raw", "needle"),
    [
        ({"on": 1.5}, "brake_head.on"),
        ({"on": 0.4, "off": 0.6}, "brake_head.off"),
        ({"confirm_steps": 0}, "brake_head.confirm_steps"),
        ({"brake": 0.5}, "brake_head.brake"),
        ({"on": 0.6, "caution": 0.7}, "brake_head.caution"),
        ({"caution": True}, "brake_head.caution"),
        ({"max_speed_mps": 0.5}, "brake_head.max_speed_mps"),
        ({"over_speed_command": -0.1}, "brake_head.over_speed_command"),
        ({"over_speed_command": 0.2}, "brake_head.over_speed_command"),
        ({"hold_still_mps": 0.0}, "brake_head.hold_still_mps"),
        ({"hold_still_mps": "0.3"}, "brake_head.hold_still_mps"),
        ({"hold_lead_steps": -1}, "brake_head.hold_lead_steps"),
        ({"hold_lead_steps": True}, "brake_head.hold_lead_steps"),
        ({"release_coast_steps": -1}, "brake_head.release_coast_steps"),
        ({"release_coast_steps": 2.5}, "brake_head.release_coast_steps"),
        ({"threshold": 0.5}, "brake_head.threshold: unknown key"),
        ("yes", "expected a mapping"),
    ],
)
def test_bad_head_settings_name_the_file_and_key(raw, needle):
    with pytest.raises(InputError, match=needle) as err:
        BrakeHeadConfig.from_dict(raw, "p/policy.json")
    assert "p/policy.json" in str(err.value)


def test_the_head_brakes_after_confirm_steps_and_releases_after_release_steps():
    net = fixed_net(32, 0.5)
    head = BrakeHead(net, BrakeHeadConfig(on=0.6, off=0.3, confirm_steps=2, release_steps=3))

    def at(p: float) -> bool:
        set_probability(net, p)
        return head.step(inputs_of())

    assert [at(0.9), at(0.5), at(0.9), at(0.9)] == [False, False, False, True]  # two in a row above `on`
    assert head.probability == pytest.approx(0.9, abs=1e-5)
    assert [at(0.5), at(0.2), at(0.2), at(0.5), at(0.2), at(0.2), at(0.2)] == [True] * 6 + [False]
    head.reset()
    assert not head.braking and at(0.9) is False


def test_a_stop_held_at_a_standstill_is_not_released_and_one_in_motion_is():
    net = fixed_net(32, 0.5)
    head = BrakeHead(
        net, BrakeHeadConfig(on=0.6, off=0.3, confirm_steps=1, release_steps=2, hold_still_mps=0.3)
    )

    def at(p: float, speed: float) -> bool:
        set_probability(net, p)
        return head.step(inputs_of(speed=speed))

    assert at(0.9, 5.0) and at(0.1, 2.0)  # braking; one step below `off` in motion
    assert [at(0.1, 0.2) for _ in range(10)] == [True] * 10  # standing: the stop holds however low p is
    assert at(0.1, 0.5) and not at(0.1, 0.6)  # moving again (rolled back downhill, pushed): released
    plain = BrakeHead(net, BrakeHeadConfig(on=0.6, off=0.3, confirm_steps=1, release_steps=2))
    set_probability(net, 0.9)
    assert plain.step(inputs_of(speed=5.0))
    set_probability(net, 0.1)
    assert [plain.step(inputs_of(speed=0.0)) for _ in range(2)] == [True, False]  # without: released


def test_the_hold_with_a_lead_holds_a_stop_whose_command_acts_at_a_standstill():
    net = fixed_net(32, 0.5)

    def drive(lead: float) -> list[bool]:
        head = BrakeHead(net, BrakeHeadConfig(on=0.6, off=0.3, confirm_steps=1, release_steps=2,
                                              hold_still_mps=0.3, hold_lead_steps=lead))  # fmt: skip
        out = []
        # braking hard from 3 m/s: the frames' speeds fall 0.6 m/s a step; the rock leaves the view
        # (p falls) while the frame's speed is still 1.2 and 0.6 m/s
        for p, speed in [(0.9, 3.0), (0.9, 2.4), (0.9, 1.8), (0.1, 1.2), (0.1, 0.6), (0.1, 0.1), (0.1, 0.0)]:
            set_probability(net, p)
            out.append(head.step(inputs_of(speed=speed)))
        return out

    assert drive(0.0) == [True] * 4 + [False, False, False]  # the frame's speed: released mid-stop
    assert drive(2.0) == [True] * 7  # 1.2 - 2 * 0.6 < 0.3: its command acts at a standstill, held
    assert drive(0.5) == [True] * 4 + [False, False, False]  # 0.9 then 0.3: not yet still, released
    head = BrakeHead(net, BrakeHeadConfig(on=0.6, off=0.3, confirm_steps=1, release_steps=2,
                                          hold_still_mps=0.3, hold_lead_steps=2.0))  # fmt: skip
    set_probability(net, 0.9)
    assert head.step(inputs_of(speed=5.0))
    set_probability(net, 0.1)
    assert [head.step(inputs_of(speed=v)) for v in (4.9, 4.8)] == [True, False]  # steady: as without


def test_after_a_release_the_vehicle_coasts_for_release_coast_steps():
    net = fixed_net(32, 0.5)

    def drive(coast: int) -> list[tuple[bool, float]]:
        head = BrakeHead(net, BrakeHeadConfig(on=0.6, off=0.3, confirm_steps=1, release_steps=2,
                                              release_coast_steps=coast))  # fmt: skip
        out = []
        for p in [0.9, 0.9, 0.1, 0.1, 0.1, 0.1, 0.1, 0.1, 0.9, 0.1, 0.1, 0.1]:
            set_probability(net, p)
            head.step(inputs_of(speed=2.0))
            out.append((head.braking, head.command(0.7)))
        return out

    braked, released = (True, -1.0), (False, 0.7)
    # braking, one step below `off`, released on the second: the policy's throttle at once
    assert drive(0) == [braked] * 3 + [released] * 5 + [braked] * 2 + [released] * 2
    # with 3: the release step and two more coast (command at most 0), then the policy's throttle;
    # a new stop ends the coast, and its release starts another
    assert drive(3) == [braked] * 3 + [(False, 0.0)] * 3 + [released] * 2 + [braked] * 2 + [(False, 0.0)] * 2


def test_caution_coasts_below_braking_and_leaves_the_command_alone_elsewhere():
    net = fixed_net(32, 0.5)
    head = BrakeHead(net, BrakeHeadConfig(on=0.8, off=0.5, confirm_steps=2, release_steps=1, caution=0.4))

    def at(p: float, command: float = 0.7) -> tuple[bool, bool, float]:
        set_probability(net, p)
        braking = head.step(inputs_of())
        return braking, head.coasting, head.command(command)

    assert at(0.2) == (False, False, 0.7)
    assert at(0.5) == (False, True, 0.0)  # unsure: coast
    assert at(0.5, -0.3) == (False, True, -0.3)  # a brake of the policy's own stands
    assert at(0.9) == (False, True, 0.0)  # first step above `on`: not yet confirmed
    assert at(0.9) == (True, False, -1.0)
    plain = BrakeHead(net, BrakeHeadConfig(on=0.8, off=0.5))
    set_probability(net, 0.7)
    plain.step(inputs_of())
    assert not plain.coasting and plain.command(0.7) == 0.7  # no caution: nothing changes
    limited = BrakeHead(net, BrakeHeadConfig(on=0.8, off=0.5, max_speed_mps=5.0))
    set_probability(net, 0.1)
    limited.step(inputs_of(speed=4.9))
    assert limited.command(0.7) == 0.7
    limited.step(inputs_of(speed=5.1))
    assert limited.coasting and limited.command(0.7) == 0.0  # above the limit: coast
    dragging = BrakeHead(net, BrakeHeadConfig(on=0.8, off=0.5, max_speed_mps=5.0, over_speed_command=-0.08))
    dragging.step(inputs_of(speed=5.1))
    assert dragging.command(0.7) == -0.08  # a light drag
    assert dragging.command(-0.5) == -0.5  # the policy's own brake stands
    dragging.step(inputs_of(speed=4.9))
    assert dragging.command(0.7) == 0.7


def test_the_net_sees_the_point_the_depth_puts_in_each_pixel():
    rows, cols = crop_box(128, 128)
    net = BrakeNet(rows.stop - rows.start, cols.stop - cols.start, camera(128))
    # the crop's bottom centre pixel at the flat-ground depth lies on the ground: height ~0
    f = 64 / math.tan(math.radians(30))
    v = (127.5 - 64) / f
    th = math.radians(12)
    down_per_m = math.sin(th) + v * math.cos(th)
    assert net.ray[0, 2, -1, 48].item() == pytest.approx(down_per_m, rel=1e-5)
    ground_depth = 1.6 / down_per_m  # planar depth of the ground seen there [m]
    assert 1.6 - ground_depth * net.ray[0, 2, -1, 48].item() == pytest.approx(0.0, abs=1e-6)
    with pytest.raises(InputError, match="does not come from"):
        BrakeNet(10, 10, camera(128))


def test_layout_2_reads_every_pixel_and_layout_1_every_second_one(tmp_path):
    rows, cols = crop_box(32, 32)
    h, w = rows.stop - rows.start, cols.stop - cols.start
    torch.manual_seed(0)
    nets = {layout: BrakeNet(h, w, camera(32), layout=layout).eval() for layout in (1, 2)}
    clear = inputs_of(h, w)
    clear["labels"][:] = 1
    clear["depth"][:] = 80
    rock = {k: v.copy() for k, v in clear.items()}
    rock["labels"][:, 9, 11] = 7  # one obstacle pixel at an odd row and column (3 m ahead, a few cm)
    for layout, net in nets.items():
        p_clear, p_rock = net.probability(clear), net.probability(rock)
        assert (p_clear != p_rock) == (layout == 2), layout
        again = load_net(save_net(net, tmp_path / f"l{layout}.pt"))
        assert again.layout == layout and again.probability(rock) == p_rock
    with pytest.raises(InputError, match="layout"):
        BrakeNet(h, w, camera(32), layout=3)


def test_inputs_are_the_corridor_band_at_full_resolution_with_a_frame_history():
    h = w = 32
    inputs = BrakeInputs((h, w))
    rows, cols = crop_box(h, w)
    labels = np.arange(h * w).reshape(h, w) % 8
    obs = {"depth_dm": np.full((h, w, 1), 42, np.uint8), "state": np.array([2.5, 0, 0, 0, 0, 0], np.float32)}
    first = inputs.observe(Segmentation(labels=labels), obs)
    assert first["labels"].shape == (FRAMES, rows.stop - rows.start, cols.stop - cols.start)
    np.testing.assert_array_equal(first["labels"][0], labels[rows, cols])  # the history starts filled
    assert (first["confidence"] == 255).all() and (first["depth"] == 42).all() and first["speed"][0] == 2.5
    probs = np.full((h, w, 8), 0.5 / 7, np.float32)
    probs[..., 0] = 0.5
    second = inputs.observe(Segmentation(labels=(labels + 1) % 8, probabilities=probs), obs)
    np.testing.assert_array_equal(second["labels"][0], labels[rows, cols])  # oldest first
    np.testing.assert_array_equal(second["labels"][-1], ((labels + 1) % 8)[rows, cols])
    assert (second["confidence"] == 128).all()


def test_a_head_that_sees_a_hazard_stops_the_policy_and_one_that_does_not_changes_nothing(tmp_path):
    spec = ObservationSpec(size_px=16, frames=1)
    plain = constant_policy(tmp_path / "plain", spec, steer=0.0, throttle=0.6)
    never = with_head(constant_policy(tmp_path / "never", spec, steer=0.0, throttle=0.6), 0.01, camera_px=64)
    always = with_head(
        constant_policy(tmp_path / "always", spec, steer=0.0, throttle=0.6), 0.99, camera_px=64
    )
    env = dict_env(px=64)
    runs = {
        f.name: run_driver(env, PolicyDriver(f, "oracle"), seed=3, max_steps=40)
        for f in (plain, never, always)
    }
    np.testing.assert_array_equal(runs["plain"].trajectory, runs["never"].trajectory)
    assert runs["plain"].score["distance_m"] > 5.0
    assert runs["always"].score["distance_m"] < 0.5  # full braking from the first step
    unsure = with_head(constant_policy(tmp_path / "unsure", spec, steer=0.0, throttle=0.6), 0.6, camera_px=64,
                       on=0.9, off=0.5, caution=0.5)  # fmt: skip
    coast = run_driver(env, PolicyDriver(unsure, "oracle"), seed=3, max_steps=40)
    assert coast.score["distance_m"] < runs["plain"].score["distance_m"] - 1.0  # it never speeds up
    assert coast.score["phantom_brakes"] + coast.score["justified_brakes"] == 0  # a coast is no onset
    env.close()
    loaded = load_policy(always)
    assert loaded.brake_head is not None and loaded.brake_head.config.on == 0.5


def test_bad_head_folders_are_refused_naming_the_problem(tmp_path):
    spec = ObservationSpec(size_px=16, frames=1)
    folder = with_head(constant_policy(tmp_path / "p", spec, steer=0.0, throttle=0.6), 0.5)
    meta = json.loads((folder / META_FILE).read_text())
    (folder / META_FILE).write_text(json.dumps({**meta, "brake_head": {**meta["brake_head"], "on": 2}}))
    with pytest.raises(PolicyError, match="brake_head.on"):
        load_policy(folder)
    (folder / META_FILE).write_text(json.dumps(meta))
    (folder / "brake_head.pt").write_bytes(b"garbage")
    with pytest.raises(InputError, match="not a brake head"):
        load_policy(folder)
    (folder / "brake_head.pt").unlink()
    with pytest.raises(PolicyError, match="brake_head.file"):
        load_policy(folder)
    small = with_head(constant_policy(tmp_path / "small", spec, steer=0.0, throttle=0.6), 0.5, camera_px=64)
    env = dict_env(px=32)
    with pytest.raises(InputError, match="trained on a 64x64 px camera"):
        run_driver(env, PolicyDriver(small, "oracle"), max_steps=2)
    env.close()


def test_fitting_separates_frames_that_differ_in_what_lies_ahead():
    rng = np.random.default_rng(0)
    n, h, w = 256, 24, 24
    labels = np.full((n, FRAMES, h, w), 1, np.uint8)  # trail everywhere
    hazard = rng.random(n) < 0.3
    labels[hazard, :, 10:16, 9:15] = 7  # an obstacle blob ahead in the hazard frames
    frames = BrakeFrames({"labels": labels, "confidence": np.full((n, 1, h, w), 255, np.uint8),
                          "depth": np.full((n, 1, h, w), 50, np.uint8), "speed": np.full((n, 1), 4.0, np.float32)},
                         hazard, np.where(hazard, 5.0, np.inf).astype(np.float32), np.arange(n, dtype=np.int32))  # fmt: skip
    net, history = fit(frames, camera=camera(32), epochs=15, batch_size=32, lr=3e-3, progress=False)
    assert history[-1]["train_loss"] < history[0]["train_loss"]
    kept = [h for h in history if h.get("kept")]
    assert len(kept) == 1 and kept[0]["val_loss"] == min(h["val_loss"] for h in history)
    at_half = kept[0]["val"][0]
    assert at_half["recall"] == 1.0 and at_half["false_positive_rate"] == 0.0


def test_train_brake_end_to_end_records_stops_and_resumes(tmp_path, capsys):
    base = constant_policy(tmp_path / "gas", ObservationSpec(size_px=16, frames=1), steer=0.0, throttle=0.6)
    out = tmp_path / "braking"
    args = ["train-brake", "--policy", str(base), "--perception", "oracle", "--mix", "rock_on_trail",
            "--seeds", "30000:30010", "--episodes", "1", "--rounds", "2", "--epochs", "1", "--workers", "1",
            "--camera-px", "64", "--out", str(out)]  # fmt: skip
    assert main(args) == 0
    first = BrakeFrames.load(out / "frames" / "round_0.npz")
    scores = json.loads((out / "frames" / "round_0.scores.json").read_text())
    assert first.hazard.any() and scores[0]["collisions"] == 0  # the teacher stopped for the rock
    assert first.inputs["speed"][first.hazard].min() < 0.3
    meta = json.loads((out / META_FILE).read_text())
    assert meta["brake_head"]["file"] == "brake_head.pt" and meta["base_policy"] == str(base)
    assert len(meta["brake_training"]["rounds"]) == 2 and "train-brake" in meta["brake_training"]["command"]
    assert load_policy(out).brake_head is not None
    stamp = (out / "frames" / "round_1.npz").stat().st_mtime_ns
    assert main(args) == 2 and "--resume" in capsys.readouterr().err
    head_stamp = (out / "brake_head.pt").stat().st_mtime_ns
    assert main([*args, "--resume"]) == 0
    assert (out / "frames" / "round_1.npz").stat().st_mtime_ns == stamp  # not recorded again
    assert (out / "brake_head.pt").stat().st_mtime_ns == head_stamp  # nor fit again
    more = [*args, "--resume", "--rounds", "3"]
    assert main(more) == 0
    assert (out / "frames" / "round_2.npz").exists() and (
        out / "brake_head.pt"
    ).stat().st_mtime_ns != head_stamp
    resumed = json.loads((out / META_FILE).read_text())["brake_training"]
    assert len(resumed["rounds"]) == 3 and resumed["rounds"][2]["layout"] == 2
    assert resumed["wall_s"] > meta["brake_training"]["wall_s"]  # the runs add up
    assert resumed["cpu_s"] > meta["brake_training"]["cpu_s"] > 0  # and so does their CPU time
    assert (
        resumed["earlier_commands"] == [meta["brake_training"]["command"]]
        and "--rounds 3" in resumed["command"]
    )


def test_train_brake_refuses_bad_input_before_recording(tmp_path, capsys):
    out = tmp_path / "o"
    assert main(["train-brake", "--policy", str(tmp_path / "absent"), "--out", str(out)]) == 2
    assert "is not a folder" in capsys.readouterr().err
    assert main(["train-brake", "--perception", str(tmp_path / "nope.onnx"), "--out", str(out)]) == 2
    assert "nope.onnx" in capsys.readouterr().err
    assert main(["train-brake", "--on", "0.3", "--off", "0.5", "--out", str(out)]) == 2
    assert "brake_head.off" in capsys.readouterr().err
    assert main(["train-brake", "--rig", "zed3", "--out", str(out)]) == 2  # before any worker starts
    assert "'zed3' is neither a shipped rig" in capsys.readouterr().err
    assert not out.exists()


@pytest.mark.parametrize(("flag", "field"), [("--label-latch", "ahead_m"), ("--label-path", "path_m")])
def test_a_resume_refuses_frames_recorded_without_what_its_labels_need(tmp_path, capsys, flag, field):
    out = tmp_path / "o"
    old = BrakeFrames({"speed": np.zeros((3, 1), np.float32)}, np.zeros(3, bool), np.full(3, np.inf, np.float32),
                      np.zeros(3, np.int32))  # fmt: skip
    old.save(out / "frames" / "round_0.npz")
    assert main(["train-brake", flag, "--resume", "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "round_0.npz" in err and field in err and flag in err
    assert sorted(p.name for p in (out / "frames").iterdir()) == ["round_0.npz"]  # nothing written


def test_grid_inputs_put_a_rock_on_the_ground_and_remember_it_below_the_image():
    env = dict_env("rock_on_trail", px=64)
    obs, info = env.reset(seed=30001)
    inputs = GridInputs(env.unwrapped.camera, dt_s=env.unwrapped.control_dt)
    front = CORRIDOR.front_offset_m
    seen = []
    for _ in range(200):
        x = inputs.observe(Segmentation(labels=env.unwrapped.frame.labels), obs, env.unwrapped.sensed.depth)
        seen.append((float(info["hazard_distance_m"]), x))
        if 0.0 < info["hazard_distance_m"] < 0.8:
            break
        obs, _, term, trunc, info = env.step(np.array([0.0, 0.3], np.float32))
        assert not (term or trunc)
    env.close()
    grid = seen[-1][1]["grid"]
    assert grid.shape == (len(GRID_CHANNELS), 75, 30) and grid.dtype == np.uint8
    cells_x = (np.arange(75) + 0.5) * 0.2
    band = np.abs(-3.0 + (np.arange(30) + 0.5) * 0.2) < CORRIDOR.half_width_m
    far = next(x for d, x in seen if 5.0 <= d <= 7.0)  # the rock 5-7 m ahead of the bumper
    rock_row = np.flatnonzero(far["grid"][0][:, band].max(axis=1) > 0)
    assert len(rock_row) and cells_x[rock_row].min() > front + 4.0  # labelled there, not nearer
    assert far["grid"][4][:, band].max() >= 2  # and remembered over views already
    near = (cells_x > front - 0.2) & (cells_x < front + 1.4)  # the rock 0.8 m ahead of the bumper
    assert grid[4][np.ix_(near, band)].max() >= 3
    # a frame that sees none of it (all sky: nothing on the ground) leaves what the memory holds
    obs["state"][0] = 1.5  # moving, so the frame counts as a new view
    blind = inputs.observe(Segmentation(labels=np.full((64, 64), SKY, np.uint8)), obs, None)
    assert blind["grid"][0].max() == 0 and blind["grid"][4][np.ix_(near, band)].max() >= 3


def test_the_grid_net_learns_where_the_corridor_ends_and_survives_a_mirror(tmp_path):
    rng = np.random.default_rng(0)
    n = 320
    grid = np.zeros((n, len(GRID_CHANNELS), 75, 30), np.uint8)
    grid[:, 1] = 20  # traversable ground everywhere
    hazard = rng.random(n) < 0.4
    speed = np.full((n, 1), 4.0, np.float32)  # corridor 4 m ahead of the bumper
    row = np.where(
        hazard, int((CORRIDOR.front_offset_m + 2.0) / 0.2), int((CORRIDOR.front_offset_m + 8.0) / 0.2)
    )
    for i, r in enumerate(row):  # evidence 2 m ahead (inside) or 8 m ahead (beyond): the same pattern
        col = 14 + rng.integers(-2, 3)
        grid[i, 0, r : r + 2, col : col + 2] = 30
        grid[i, 4, r : r + 2, col : col + 2] = 5
    frames = BrakeFrames({"grid": grid, "speed": speed, "yaw_rate": rng.normal(0, 0.1, (n, 1)).astype(np.float32)},
                         hazard, np.where(hazard, 2.0, np.inf).astype(np.float32), np.arange(n, dtype=np.int32))  # fmt: skip
    net, history = fit(frames, camera=camera(64), epochs=4, batch_size=32, lr=3e-3, progress=False, layout=3)
    assert isinstance(net, GridBrakeNet)
    at_half = next(h for h in history if h.get("kept"))["val"][0]
    assert at_half["recall"] == 1.0 and at_half["false_positive_rate"] == 0.0
    one = {"grid": grid[0], "speed": speed[0], "yaw_rate": np.array([0.2], np.float32)}
    again = load_net(save_net(net, tmp_path / "grid.pt"))
    assert again.layout == 3 and again.probability(one) == net.probability(one)
    batch = {k: torch.as_tensor(v)[None] for k, v in one.items()}
    mirrored = GridBrakeNet.mirror(batch)
    assert torch.equal(mirrored["grid"][0, :, :, 0], batch["grid"][0, :, :, -1])
    assert float(mirrored["yaw_rate"]) == pytest.approx(-0.2)
    with pytest.raises(InputError, match="layout-3 head needs inputs"):
        fit(BrakeFrames({"speed": speed}, hazard, frames.distance_m, frames.episode), layout=3, epochs=1,
            progress=False)  # fmt: skip


def test_train_brake_with_the_grid_layout_records_grids_and_its_head_drives(tmp_path):
    base = constant_policy(tmp_path / "gas", ObservationSpec(size_px=16, frames=1), steer=0.0, throttle=0.6)
    out = tmp_path / "grid"
    assert main(["train-brake", "--policy", str(base), "--perception", "oracle", "--mix", "rock_on_trail",
                 "--seeds", "30000:30010", "--episodes", "1", "--rounds", "2", "--epochs", "1", "--workers", "1",
                 "--camera-px", "64", "--rig", "ideal", "--layout", "3", "--label-latch", "--label-path",
                 "--hold-still", "0.3", "--out", str(out)]) == 0  # fmt: skip
    teacher = BrakeFrames.load(out / "frames" / "round_0.npz")
    assert set(teacher.inputs) == {"grid", "speed", "yaw_rate"} and teacher.hazard.any()
    assert teacher.ahead_m is not None and np.isfinite(teacher.ahead_m[teacher.hazard]).all()
    # driving straight at the rock, the driven corridor finds it as the straight one does
    assert teacher.path_m is not None and np.isfinite(teacher.path_m[teacher.hazard]).mean() > 0.9
    braking = brake_labels(teacher, 0, latched=True)  # the latched teacher stopped before its 4 m corridor
    assert (
        braking.sum() > teacher.hazard.sum() and teacher.inputs["grid"][braking, 4].max() >= 3
    )  # remembered
    assert set(BrakeFrames.load(out / "frames" / "round_1.npz").inputs) == {"grid", "speed", "yaw_rate"}
    meta = json.loads((out / META_FILE).read_text())
    assert [r["layout"] for r in meta["brake_training"]["rounds"]] == [3, 3]
    assert meta["brake_training"]["label_latch"] is True and meta["brake_training"]["label_path"] is True
    teacher_drove = meta["brake_training"]["rounds"][0]["driving"]
    assert teacher_drove["hazard_episodes"] == 1 and teacher_drove["hazard_stops"] == 1  # the teacher stopped
    assert (out / "rounds.png").stat().st_size > 0
    policy = load_policy(out)
    assert policy.brake_head.net.layout == 3 and policy.brake_head.config.hold_still_mps == 0.3
    env = dict_env("rock_on_trail", px=64, rig="ideal")
    rec = run_driver(env, PolicyDriver(out, "oracle"), seed=30003, max_steps=20)
    env.close()
    assert rec.steps == 20 and rec.score["collisions"] == 0


def test_round_driving_counts_hazard_stops_collisions_and_clear_driving_by_episode_kind():
    from offroad_sim.learn.brake_training import round_driving

    jobs = [{"scenario": "rock_on_trail", "case": None}, {"scenario": "trail_easy", "case": {"place": {"kind": "log"}}},
            {"scenario": "trail_rough", "case": None}, {"scenario": "trail_easy", "case": {"place": {"kind": "mud"}}}]  # fmt: skip
    score = {
        "collisions": 0,
        "justified_brakes": 0,
        "distance_m": 500.0,
        "phantom_brakes": 0,
        "success": False,
    }
    scores = [{**score, "justified_brakes": 1}, {**score, "collisions": 1, "justified_brakes": 1},
              {**score, "phantom_brakes": 2, "success": True}, {**score, "phantom_brakes": 1}]  # fmt: skip
    assert round_driving(jobs, scores) == {
        "hazard_episodes": 2, "hazard_collisions": 1, "hazard_stops": 1, "clear_episodes": 2, "clear_km": 1.0,
        "phantom_brakes": 3, "trail_episodes": 1, "trail_goals": 1,
    }  # fmt: skip


def test_the_label_margin_sets_the_corridor_the_labels_and_the_teacher_use(tmp_path, capsys):
    from offroad_sim.learn.brake_training import record_job

    base = constant_policy(tmp_path / "gas", ObservationSpec(size_px=16, frames=1), steer=0.0, throttle=0.6)
    job = {"scenario": "rock_on_trail", "seed": 30002, "case": None, "policy": str(base), "perception": "oracle",
           "rig": "ideal", "camera_px": 64, "head": None, "head_config": {}, "layout": 3, "stop_patience_s": 2.0}  # fmt: skip
    first = {}
    for margin in (None, 0.0, 1.0):
        rec = record_job({**job, "label_margin_m": margin})
        assert rec["hazard"].any() and rec["score"]["collisions"] == 0  # the teacher stops on its own label
        first[margin] = int(np.argmax(rec["hazard"]))
    assert first[1.0] <= first[None] <= first[0.0]  # a wider corridor reaches the rock no later
    out = tmp_path / "o"
    assert main(["train-brake", "--label-margin", "2", "--out", str(out)]) == 2
    assert "--label-margin" in capsys.readouterr().err and not out.exists()


def test_the_latch_follows_the_hazard_braked_for_and_lets_go_when_it_leaves():
    from offroad_sim.learn.brake_training import LATCH_TOLERANCE_M, latch

    inf = math.inf
    justified = np.array([0, 1, 1, 0, 0, 0, 0, 1, 0, 0, 0, 1, 0], bool)
    ahead = np.array([9, 8, 7, 6.5, 6.5, inf, 5, 4, 9, 3, 3, 3, 3 + 2 * LATCH_TOLERANCE_M])
    # 3-4 follow the rock (nearer, then standing), 5 it left the corridor; 8 a farther one is nearest;
    # 12 the distance jumped by more than the tolerance (another hazard)
    expected = np.array([0, 1, 1, 1, 1, 0, 0, 1, 0, 0, 0, 1, 0], bool)
    moving = np.full(len(ahead), 5.0)
    assert (latch(justified, ahead, moving) == expected).all()
    assert (
        latch(np.array([1, 0], bool), np.array([inf, 5.0]), moving[:2]) == [True, False]
    ).all()  # nothing to follow
    stopped = np.array([5.0, 5.0, 5.0, 0.0, 0.0])  # at a standstill the corridor of the moment decides
    assert (latch(justified[:5], ahead[:5], stopped) == [False, True, True, False, False]).all()
    frames = BrakeFrames(
        {"speed": np.zeros((len(ahead), 1), np.float32)}, justified, ahead, np.zeros(len(ahead), np.int32)
    )
    with pytest.raises(InputError, match="ahead_m"):
        brake_labels(frames, 0, latched=True)
    assert (brake_labels(frames, 0)[:-1] == justified[:-1] | justified[1:]).all()  # this step's or the next's


def test_the_latched_teacher_brakes_to_a_standstill_without_releasing_in_front_of_the_rock(tmp_path):
    from offroad_sim.learn.brake_training import record_job

    base = constant_policy(tmp_path / "gas", ObservationSpec(size_px=16, frames=1), steer=0.0, throttle=0.6)
    job = {"scenario": "rock_on_trail", "seed": 30002, "case": None, "policy": str(base), "perception": "oracle",
           "rig": "zed2i", "camera_px": 64, "head": None, "head_config": {}, "layout": 3, "stop_patience_s": 2.0}  # fmt: skip
    final = {}
    for latched in (False, True):
        rec = record_job({**job, "label_latch": latched})
        n = len(rec["hazard"])
        frames = BrakeFrames(
            rec["inputs"], rec["hazard"], rec["distance_m"], np.zeros(n, np.int32), rec["ahead_m"]
        )
        assert rec["score"]["collisions"] == 0
        assert (rec["ahead_m"] <= rec["distance_m"]).all()  # the latch's corridor: wider and longer
        first = int(np.argmax(rec["hazard"]))
        assert not rec["hazard"][first:].all()  # the stopping corridor loses the rock while slowing
        assert not brake_labels(frames, 1)[first:].all()  # and so does the plain label
        assert brake_labels(frames, 1, latched=True)[first:].all()  # the latched one holds to the end
        final[latched] = float(rec["ahead_m"][-1])
    assert final[True] > final[False]  # the latched teacher did not release: it stopped further away


def test_a_policy_stack_key_names_its_brake_head_weights_and_settings(tmp_path):
    from offroad_sim.rollout.stack import Stack

    folder = constant_policy(tmp_path / "p", ObservationSpec(size_px=16, frames=1), steer=0.0, throttle=0.6)
    key = lambda: Stack("s", "oracle", policy=str(folder)).key  # noqa: E731
    plain = key()
    with_head(folder, 0.5, on=0.6, off=0.4)
    headed = key()
    meta = json.loads((folder / META_FILE).read_text())
    (folder / META_FILE).write_text(json.dumps({**meta, "brake_head": {**meta["brake_head"], "on": 0.7}}))
    retuned = key()
    save_net(fixed_net(128, 0.2), folder / "brake_head.pt")
    retrained = key()
    assert len({plain, headed, retuned, retrained}) == 4  # the same model.zip each time


def test_the_driven_corridor_follows_the_poses_and_is_the_straight_one_without_them():
    from offroad_sim.envs.ground_truth import GroundTruth
    from tests.worlds import make_world, rock

    gt = GroundTruth(make_world(props=(rock(0.0, 0.0), rock(8.0, 3.0))))
    x0 = -10.0
    straight = gt.corridor_status(x0, 0.0, 0.0, 0.0, length_m=15.0).hazard_distance_m
    assert 7.0 < straight < 9.0  # the rock on the line, its near edge ahead of the bumper
    one = gt.driven_hazard_distance(np.array([x0]), np.array([0.0]), np.array([0.0]), 15.0)
    assert one == straight  # no poses ahead: straight on, the scorer's corridor
    # a lane change to y = 3 m that passes the first rock: the straight corridor hits it, the path does
    # not (within 8 m of the bumper), and finds the second rock on its new line instead
    xs = np.arange(x0, 12.0, 0.5)
    ys = 3.0 / (1.0 + np.exp(-(xs + 6.0) / 0.8))
    yaws = np.arctan(np.gradient(ys, xs))
    swerve = gt.driven_hazard_distance(xs, ys, yaws, 15.0)
    assert math.isinf(gt.driven_hazard_distance(xs, ys, yaws, 8.0)) and swerve > 12.0
    # standing still (repeated poses) adds no length: the corridor goes straight on from the stop
    still = gt.driven_hazard_distance(np.full(5, x0), np.zeros(5), np.zeros(5), 15.0)
    assert still == straight


def test_path_labels_come_from_the_driven_corridor_and_need_it_recorded():
    inf = math.inf
    hazard = np.array([0, 1, 1, 0, 0], bool)  # the straight corridor's
    path = np.array([inf, inf, 6.0, 5.0, inf], np.float32)  # the driven one's
    frames = BrakeFrames({"speed": np.zeros((5, 1), np.float32)}, hazard, np.full(5, inf, np.float32),
                         np.zeros(5, np.int32))  # fmt: skip
    with pytest.raises(InputError, match="path_m"):
        brake_labels(frames, 0, path=True)
    frames.path_m = path
    assert (brake_labels(frames, 0, path=True) == [False, True, True, True, False]).all()  # now or next step
    assert (brake_labels(frames, 0) == [True, True, True, False, False]).all()


def test_resumed_cost_adds_cpu_time_and_is_none_after_a_run_that_kept_none(tmp_path):
    from offroad_sim.learn.brake_training import _earlier_runs
    from offroad_sim.learn.steer_training import _earlier_cost

    assert _earlier_runs(tmp_path) == {"wall_s": 0.0, "cpu_s": 0.0, "commands": []}  # nothing yet
    record = {"wall_s": 10.0, "command": "offroad-sim train-brake A"}
    (tmp_path / META_FILE).write_text(json.dumps({"brake_training": record}))
    # a run from before cpu_s was recorded: its CPU time is unknown, not 0
    assert _earlier_runs(tmp_path)["cpu_s"] is None
    (tmp_path / META_FILE).write_text(json.dumps({"brake_training": {**record, "cpu_s": 19.5}}))
    assert _earlier_runs(tmp_path) == {
        "wall_s": 10.0,
        "cpu_s": 19.5,
        "commands": ["offroad-sim train-brake A"],
    }
    assert _earlier_cost(tmp_path) == (0.0, 0.0)  # no steering round yet
    round_0 = tmp_path / "rounds" / "round_0"
    round_0.mkdir(parents=True)
    (round_0 / META_FILE).write_text(json.dumps({"steer_training": {"wall_s": 5.0}}))
    assert _earlier_cost(tmp_path) == (5.0, None)
    (round_0 / META_FILE).write_text(json.dumps({"steer_training": {"wall_s": 5.0, "cpu_s": 9.0}}))
    assert _earlier_cost(tmp_path) == (5.0, 9.0)


def test_warm_epochs_start_each_later_fit_from_the_previous_head(tmp_path, monkeypatch):
    from offroad_sim.learn import brake_training

    loaded = []
    real = brake_training.load_net
    monkeypatch.setattr(brake_training, "load_net", lambda p: loaded.append(Path(p)) or real(p))
    base = constant_policy(tmp_path / "gas", ObservationSpec(size_px=16, frames=1), steer=0.0, throttle=0.6)
    out = tmp_path / "warm"
    assert main(["train-brake", "--policy", str(base), "--perception", "oracle", "--mix", "rock_on_trail",
                 "--seeds", "30000:30010", "--episodes", "1", "--rounds", "2", "--epochs", "2",
                 "--warm-epochs", "1", "--workers", "1", "--camera-px", "64", "--out", str(out)]) == 0  # fmt: skip
    training = json.loads((out / META_FILE).read_text())["brake_training"]
    assert training["warm_epochs"] == 1
    assert [len(r["history"]) for r in training["rounds"]] == [2, 1]  # round 0 from scratch, --epochs
    assert [r["warm_start"] for r in training["rounds"]] == [False, True]
    assert loaded == [out / "brake_head.pt"]  # round 1 began from round 0's head
    with pytest.raises(SystemExit) as refused:
        main(["train-brake", "--policy", str(base), "--warm-epochs", "0", "--out", str(tmp_path / "x")])
    assert refused.value.code == 2 and not (tmp_path / "x").exists()


def test_draft_epochs_shorten_every_fit_but_the_last(tmp_path):
    base = constant_policy(tmp_path / "gas", ObservationSpec(size_px=16, frames=1), steer=0.0, throttle=0.6)
    out = tmp_path / "draft"
    assert main(["train-brake", "--policy", str(base), "--perception", "oracle", "--mix", "rock_on_trail",
                 "--seeds", "30000:30010", "--episodes", "1", "--rounds", "3", "--epochs", "2",
                 "--draft-epochs", "1", "--workers", "1", "--camera-px", "64", "--out", str(out)]) == 0  # fmt: skip
    training = json.loads((out / META_FILE).read_text())["brake_training"]
    assert training["draft_epochs"] == 1
    # rounds 0 and 1 only drive the next recording; round 2's head is the one written, with --epochs
    assert [len(r["history"]) for r in training["rounds"]] == [1, 1, 2]
    assert [r["epochs"] for r in training["rounds"]] == [1, 1, 2]
    assert [r["warm_start"] for r in training["rounds"]] == [False, False, False]
    refused = main(["train-brake", "--policy", str(base), "--warm-epochs", "1", "--draft-epochs", "1",
                    "--out", str(tmp_path / "x")])  # fmt: skip
    assert refused == 2 and not (tmp_path / "x").exists()
