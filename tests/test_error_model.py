"""The perception error model: fitting, sampling, files, the resolver, the env without colour, and
training and driving on ``oracle+errors``."""

from __future__ import annotations

import dataclasses
import json

import cv2
import gymnasium as gym
import numpy as np
import pytest

from offroad_sim.cli import main
from offroad_sim.envs import ENV_ID
from offroad_sim.errors import InputError
from offroad_sim.perception.runtime.error_model import (
    BANDS,
    CELLS_V1,
    Cells,
    ErrorModel,
    ErrorModelError,
    ErrorModelSegmenter,
    ErrorStats,
    boundary_fields,
    compare,
    confusion_rows,
    fit_error_model,
    load_error_model,
    model_stats,
    save_error_model,
)
from offroad_sim.perception.runtime.resolve import (
    check_perception,
    error_model_path,
    make_segmenter,
    perception_identity,
    perception_kind,
)

H = W = 64


def truth_frame(shift: int = 0) -> np.ndarray:
    """Sky on top, grass below, a trail band and a rock: four classes, their areas known."""
    t = np.full((H, W), 3, np.uint8)  # traversable grass
    t[: H // 3] = 0  # sky
    t[H // 3 :, 20 + shift : 44 + shift] = 1  # rough trail
    t[40:48, 28:36] = 6  # obstacle
    return t


def synthetic_stats(sigma: float, rho: float, episodes: int = 4, frames: int = 12) -> ErrorStats:
    """A synthetic segmenter that errs in blobs of ``sigma`` px persisting with ``rho``: trail taken
    for grass where its field is above 1.0, grass for low vegetation above 1.4."""
    stats = ErrorStats(keep_every=2)
    for ep in range(episodes):
        stats.new_episode()
        rng = np.random.default_rng(ep)
        noise = rng.standard_normal((H, W)).astype(np.float32)
        for i in range(frames):
            noise = rho * noise + np.sqrt(1 - rho**2) * rng.standard_normal((H, W)).astype(np.float32)
            z = cv2.GaussianBlur(noise, (0, 0), sigma)
            z /= z.std()
            t = truth_frame(i % 3)
            p = t.copy()
            p[(z > 1.0) & (t == 1)] = 3
            p[(z > 1.4) & (t == 3)] = 5
            conf = np.where(p == t, 0.99, 0.7).astype(np.float32)
            stats.add(t, p, conf)
    return stats


@pytest.fixture(scope="module")
def fitted() -> tuple[ErrorModel, ErrorStats]:
    stats = synthetic_stats(sigma=3.0, rho=0.9)
    source = {"perception": "synthetic", "rig": "ideal", "seeds": "0:4", "scenarios": ["synthetic"]}
    return fit_error_model(stats, source), stats


def test_the_fit_recovers_a_synthetic_segmenters_blob_size_and_persistence(fitted):
    model, stats = fitted
    assert model.sigma_px == 3.0 and model.rho == 0.9
    rows = confusion_rows(stats.class_confusion())
    assert 0.08 < rows[1, 3] < 0.3  # P(z > 1) = 0.16 of the synthetic field, on few frames
    # the fitted table, weighted by each (band, distance) cell's pixels, is the measured confusion
    table = (model.confusion * stats.confusion.sum(axis=-1, keepdims=True)).sum(axis=(0, 1, 2))
    np.testing.assert_allclose(confusion_rows(table)[[0, 1, 3, 6]], rows[[0, 1, 3, 6]], atol=0.01)
    # measured and modelled persistence of errors, 1 px apart and one frame apart
    lag = model.fit["p_wrong_given_wrong_at_lag"]
    assert abs(lag["measured"][0] - lag["model"][0]) < 0.05 and lag["measured"][0] > 0.6
    nxt = model.fit["p_wrong_given_wrong_next_frame"]
    assert abs(nxt["measured"] - nxt["model"]) < 0.05


def test_the_model_reproduces_its_fitted_confusion_on_held_out_frames(fitted):
    """Per-pixel marginals are the fitted confusion: on 160 frames it has not seen (other seeds,
    shifted scenes, 80 episodes), each class row lies within 0.02 total variation of the fitted
    row (the errors' blobs and persistence make the sample's spread much wider than independent
    pixels would)."""
    model, _ = fitted
    frames = [[truth_frame((e + s) % 5) for s in range(2)] for e in range(80)]
    sampled = model_stats(model, frames, seed=99)
    # the fitted rows, weighted by each (band, distance) cell's share of the held-out pixels
    expected = (model.confusion * sampled.confusion.sum(axis=-1, keepdims=True)).sum(axis=(0, 1, 2))
    want, got = confusion_rows(expected), confusion_rows(sampled.class_confusion())
    for c in (0, 1, 3, 6):
        assert 0.5 * np.abs(want[c] - got[c]).sum() < 0.02, c
    # the confidence is drawn from the fitted bins: right pixels near 0.99, wrong ones near 0.7
    seg = ErrorModelSegmenter(model)
    seg.start_episode(1)
    t = truth_frame()
    s = seg.predict_truth(t)
    right = s.labels == t
    assert np.median(s.confidence[right]) > 0.98 and np.median(s.confidence[~right]) < 0.8


def boundary_stats(cells: Cells, episodes: int = 4, frames: int = 6, first: int = 0):
    """A synthetic segmenter that errs only on class boundaries, as a network does: a trail pixel
    beside the rock (class 6) takes the rock's class where its field is above 0 (half of them), one
    beside grass takes grass where the field is above 1 (a sixth)."""
    stats = ErrorStats(keep_every=2, cells=cells)
    for ep in range(first, first + episodes):
        stats.new_episode()
        rng = np.random.default_rng(ep)
        for i in range(frames):
            t = truth_frame((ep + i) % 5)
            z = cv2.GaussianBlur(rng.standard_normal((H, W)).astype(np.float32), (0, 0), 1.0)
            z /= z.std()
            distance, across = boundary_fields(t)
            rim = (distance == 0) & (t == 1)
            p = t.copy()
            p[rim & (across == 6) & (z > 0)] = 6
            p[rim & (across == 3) & (z > 1)] = 3
            stats.add(t, p, np.where(p == t, 0.99, 0.6).astype(np.float32))
    return stats


def rim_errors(model: ErrorModel, frames) -> dict[str, float]:
    """On ``frames``, the share of trail pixels beside grass that ``model`` labels as the rock, and
    of trail pixels 4 px or more inside the trail it labels wrong."""
    beside_grass = inside = n_beside = n_inside = 0
    seg = ErrorModelSegmenter(model)
    for i, t in enumerate(frames):
        seg.start_episode([3, i])
        p = seg.predict_truth(t).labels
        distance, across = boundary_fields(t)
        g = (t == 1) & (distance <= 1) & (across == 3)
        deep = (t == 1) & (distance >= 4)
        beside_grass += int((p[g] == 6).sum())
        inside += int((p[deep] != 1).sum())
        n_beside, n_inside = n_beside + int(g.sum()), n_inside + int(deep.sum())
    return {"rock_beside_grass": beside_grass / n_beside, "wrong_inside": inside / n_inside}


def test_errors_on_class_boundaries_stay_on_them_and_take_the_neighbours_class():
    """Fitted with distance and neighbour cells, the model puts a boundary-only segmenter's errors
    on boundaries (held-out frames: the share wrong in each distance bin within 0.05 of the
    segmenter's) and takes a rim pixel for the class across it: no rock labels on the trail's
    edge with grass. Without neighbour cells the rock's bleed spreads to every trail edge; with
    neither, errors spread into the trail's interior."""
    from offroad_sim.perception.runtime.error_model import EDGE_PX

    model = fit_error_model(boundary_stats(Cells()))
    held = boundary_stats(Cells(), episodes=20, first=10)
    frames = [f for _, f in held.kept]  # 60 frames, each on its own stream
    rows = compare(held, model_stats(model, [[f] for f in frames], seed=3))["by_distance"]
    assert rows[0]["real_wrong"] > 0.05
    for row in rows:
        assert abs(row["real_wrong"] - row["model_wrong"]) < 0.05, row
    full = rim_errors(model, frames)
    no_neighbours = rim_errors(fit_error_model(boundary_stats(Cells(EDGE_PX, False))), frames)
    fine = boundary_stats(Cells())
    for cells in (CELLS_V1, Cells(EDGE_PX, False)):  # recorded coarse, or recorded fine and summed
        np.testing.assert_array_equal(fine.coarsened(cells).confusion, boundary_stats(cells).confusion)
    flat = fit_error_model(boundary_stats(CELLS_V1))
    assert flat.cells == CELLS_V1 and flat.confusion.shape[:3] == (BANDS, 1, 1)
    banded = rim_errors(flat, frames)
    assert full["rock_beside_grass"] < 0.01 < no_neighbours["rock_beside_grass"]
    assert full["wrong_inside"] < 0.005 < banded["wrong_inside"]


def test_errors_come_in_blobs_that_persist_and_the_stream_is_per_episode(fitted):
    model, _ = fitted
    blobs = model_stats(model, [[truth_frame()] * 6])
    speckle = model_stats(
        ErrorModel(model.confusion, model.confidence, 0.0, 0.0, W, H, cells=model.cells),
        [[truth_frame()] * 6],
    )
    lag = compare(blobs, speckle)  # persistence: the blob model's and the independent model's
    assert lag["real"]["p_wrong_given_wrong_at_lag"][0] > 2 * lag["model"]["p_wrong_given_wrong_at_lag"][0]
    assert lag["real"]["p_wrong_given_wrong_next_frame"] > 2 * lag["model"]["p_wrong_given_wrong_next_frame"]
    seg = ErrorModelSegmenter(model)
    seg.start_episode(5)
    first = [seg.predict_truth(truth_frame()).labels for _ in range(3)]
    seg.start_episode(5)
    again = [seg.predict_truth(truth_frame()).labels for _ in range(3)]
    seg.start_episode(6)
    other = seg.predict_truth(truth_frame()).labels
    for a, b in zip(first, again, strict=True):
        np.testing.assert_array_equal(a, b)
    assert not np.array_equal(first[0], other)
    assert not np.array_equal(first[0], first[1])  # frames differ, but mostly alike (rho 0.9)
    assert np.mean(first[0] == first[1]) > 0.95


def test_a_model_round_trips_and_bad_files_name_the_file_and_field(fitted, tmp_path):
    model, _ = fitted
    path = save_error_model(model, tmp_path / "em.json")
    back = load_error_model(path)
    np.testing.assert_allclose(back.confusion, model.confusion, atol=1e-6)
    assert (back.sigma_px, back.rho, back.width_px) == (model.sigma_px, model.rho, model.width_px)
    raw = json.loads(path.read_text())
    cases = [
        ({**raw, "format": "x"}, "format"),
        ({**raw, "bands": 4}, "bands"),
        ({**raw, "rho": 1.5}, "rho"),
        ({**raw, "confusion": raw["confusion"][:2]}, "confusion"),
        ({**raw, "confusion": (np.asarray(raw["confusion"]) * 2).tolist()}, "confusion: every row"),
        ({**raw, "width_px": "64"}, "width_px"),
        ({**raw, "version": 3}, "version"),
        ({**raw, "edge_px": [3.5, 1.5, 7.5, 9.5]}, "edge_px"),
        ({**raw, "edge_px": [0.5]}, "confusion"),  # 2 distance bins, the tables hold 5
        ({**raw, "neighbour_classes": "yes"}, "neighbour_classes"),
    ]
    for i, (bad, field) in enumerate(cases):
        p = tmp_path / f"bad{i}.json"
        p.write_text(json.dumps(bad))
        with pytest.raises(ErrorModelError, match=field) as err:
            load_error_model(p)
        assert str(p) in str(err.value)
    # a version-1 file (no distance bins) loads as one bin
    v1 = {k: v for k, v in raw.items() if k not in ("edge_px", "neighbour_classes")}
    v1.update(version=1, confusion=np.asarray(raw["confusion"])[:, -1, 1].tolist(),
              confidence=np.asarray(raw["confidence"])[:, -1, 1].tolist())  # fmt: skip
    (tmp_path / "v1.json").write_text(json.dumps(v1))
    old = load_error_model(tmp_path / "v1.json")
    assert old.cells == CELLS_V1 and old.confusion.shape == (BANDS, 1, 1, 8, 8)
    np.testing.assert_allclose(old.confusion[:, 0, 0], model.confusion[:, -1, 1], atol=1e-6)
    (tmp_path / "text.json").write_text("{not json")
    with pytest.raises(ErrorModelError, match="not a JSON"):
        load_error_model(tmp_path / "text.json")


def test_the_resolver_knows_error_models_and_the_cli_rejects_a_bad_one(fitted, tmp_path, capsys):
    model, _ = fitted
    path = save_error_model(model, tmp_path / "em.json")
    assert perception_kind("oracle+errors") == perception_kind(str(path)) == "error_model"
    assert error_model_path("oracle+errors").is_file()  # shipped beside the default segmenter
    shipped = load_error_model(error_model_path("oracle+errors"))
    assert shipped.source["perception"] == "default" and shipped.held_out is not None
    ident = perception_identity(str(path))
    assert ident["kind"] == "error_model" and len(ident["sha256"]) == 16
    rechecked = save_error_model(model.with_held_out({"frames": 1}), tmp_path / "rechecked.json")
    assert perception_identity(str(rechecked)) == ident  # a new check is the same perception
    other = save_error_model(dataclasses.replace(model, rho=0.5), tmp_path / "other.json")
    assert perception_identity(str(other)) != ident
    with pytest.raises(InputError, match="not found"):
        check_perception(str(tmp_path / "missing.json"))
    (tmp_path / "bad.json").write_text(json.dumps({"format": "offroad-sim-error-model", "version": 9}))
    with pytest.raises(InputError, match="version"):
        check_perception(str(tmp_path / "bad.json"))
    assert main(["drive", "--perception", str(tmp_path / "bad.json"), "--max-steps", "2",
                 "--out", str(tmp_path / "d")]) == 2  # fmt: skip
    assert "version" in capsys.readouterr().err and not (tmp_path / "d").exists()
    truth = {"labels": truth_frame()}
    seg = make_segmenter(str(path), lambda: truth["labels"])
    s = seg.predict(np.zeros((H, W, 3), np.uint8))
    assert s.labels.shape == (H, W) and s.confidence.dtype == np.float32


def test_without_colour_the_env_gives_the_same_labels_and_a_black_frame():
    kw = dict(obs_type="dict", camera_width=32, camera_height=32, rig="zed2i")
    a, b = gym.make(ENV_ID, **kw), gym.make(ENV_ID, **kw, render_rgb=False)
    oa, _ = a.reset(seed=4)
    ob, _ = b.reset(seed=4)
    for _ in range(5):
        np.testing.assert_array_equal(oa["labels"], ob["labels"])
        np.testing.assert_array_equal(oa["state"], ob["state"])
        assert ob["rgb"].shape == oa["rgb"].shape and not ob["rgb"].any() and oa["rgb"].any()
        oa, *_ = a.step(np.array([0.1, 0.6], np.float32))
        ob, *_ = b.step(np.array([0.1, 0.6], np.float32))
    a.close()
    b.close()
    with pytest.raises(InputError, match="render_rgb"):
        gym.make(ENV_ID, obs_type="rgb", render_rgb=False)


def test_the_pilot_on_oracle_plus_errors_drives_deterministically_per_world():
    from offroad_sim.rollout import Stack, run_episode

    stack = Stack("errors", perception="oracle+errors", rig="zed2i", camera_px=64)
    a = run_episode("trail_easy", 7, stack, max_steps=40, progress=False)
    b = run_episode("trail_easy", 7, stack, max_steps=40, progress=False)
    assert a.score["distance_m"] == b.score["distance_m"] > 1.0
    np.testing.assert_array_equal(a.trajectory, b.trajectory)
    assert a.score["perception"] == "oracle+errors"


def test_ppo_trains_on_oracle_plus_errors_without_colour_and_resumes(tmp_path):
    out = tmp_path / "run"
    args = ["train-policy", "--perception", "oracle+errors", "--mix", "trail_easy=1,rock_on_trail=1",
            "--seeds", "0:4", "--eval-seeds", "10:11", "--timesteps", "256", "--n-envs", "2",
            "--eval-every", "0", "--checkpoint-every", "128", "--size-px", "16", "--workers", "1",
            "--out", str(out)]  # fmt: skip
    assert main(args) == 0
    meta = json.loads((out / "policy.json").read_text())
    assert meta["perception"] == "oracle+errors" and meta["training"]["env_steps"] >= 256
    assert main([*[a if a != "256" else "512" for a in args], "--resume"]) == 0
    assert json.loads((out / "policy.json").read_text())["training"]["env_steps"] >= 512


def test_fit_errors_cli_writes_a_checked_model_and_its_figure(tmp_path, capsys):
    out = tmp_path / "em" / "errors.json"
    base = ["fit-errors", "--scenarios", "rock_on_trail", "--seeds", "0:1", "--held-out", "5:6",
            "--max-steps", "12", "--workers", "1", "--out", str(out)]  # fmt: skip
    assert main(base) == 0
    model = load_error_model(out)
    assert model.fit["frames"] == 12 and model.source["rig"] == "zed2i" and model.source["seeds"] == "0:1"
    held = model.held_out
    assert held["frames"] == 12 and held["seeds"] == "5:6" and 0.5 < held["real"]["pixel_accuracy"] <= 1.0
    assert set(held["counted_classes"]) <= set(held["per_class"])
    assert held["max_total_variation"] == max(
        held["per_class"][c]["total_variation"] for c in held["counted_classes"]
    )
    assert (tmp_path / "em" / "errors_confusion.png").stat().st_size > 1000
    assert (tmp_path / "em" / "errors_frames.png").stat().st_size > 1000
    assert "held-out worlds 5:6" in capsys.readouterr().out
    assert model.cells == Cells() and model.source["cells"] == "neighbour" and len(held["by_distance"]) == 5
    # the same recording fitted into version 1's cells: the same frames, a coarser table
    assert main([*base[:-1], str(tmp_path / "bands.json"), "--cells", "bands"]) == 0
    bands = load_error_model(tmp_path / "bands.json")
    assert bands.cells == CELLS_V1 and bands.fit["frames"] == 12
    np.testing.assert_allclose(bands.confusion.sum(axis=-1), 1.0, atol=1e-9)
    capsys.readouterr()
    bad = [
        (["--held-out", "0:1"], "overlaps"),
        (["--held-out", "9:3"], "--held-out: expected 0 <= A < B"),
        (["--out", str(tmp_path / "x.yaml")], ".json"),
        (["--perception", "nope.onnx"], "not found"),
        (["--rig", "nosuchrig"], "nosuchrig"),
    ]
    for extra, needle in bad:
        assert main([*base, *extra]) == 2
        assert needle in capsys.readouterr().err
    assert not (tmp_path / "x.yaml").exists()


def test_the_error_model_table_shows_its_held_out_check_and_catches_a_change(fitted, tmp_path):
    from offroad_sim.eval.report.tables import update

    model, stats = fitted
    check = compare(stats, model_stats(model, [[truth_frame(s % 3) for s in range(6)] for _ in range(4)]))
    check.update(seeds="90:92", tolerance_total_variation=0.05, passed=True)
    path = save_error_model(model.with_held_out(check), tmp_path / "em.json")
    page = tmp_path / "page.md"
    page.write_text(
        "<!-- results: em.json -->\n<!-- /results -->\n\n<!-- results: em.json table=summary -->\n<!-- /results -->\n"
    )
    update([page])
    text = page.read_text()
    assert "Error model `em.json` of `synthetic`" in text and "held-out seeds 90:92" in text
    assert "| true class | pixels % | segmenter right % | model right % | total variation |" in text
    sky = check["per_class"]["sky"]
    assert f"| sky | {100 * sky['pixel_share']:.1f} | 100.0 | 100.0 | 0.000 |" in text
    assert "| P(wrong \\| wrong 1 px away) |" in text
    assert main(["tables", "--check", str(page)]) == 0
    raw = json.loads(path.read_text())
    raw["held_out"]["per_class"]["sky"]["total_variation"] = 0.5
    path.write_text(json.dumps(raw))
    assert main(["tables", "--check", str(page)]) == 1
    page.write_text("<!-- results: em.json table=nope -->\n<!-- /results -->\n")
    assert main(["tables", str(page)]) == 2


def test_boundary_fields_give_the_distance_and_the_class_across():
    t = truth_frame()  # trail columns 20-43 below row 21, grass beside it, the rock at 40-47 x 28-35
    distance, across = boundary_fields(t)
    assert (distance[50, 19], across[50, 19]) == (0, 1)  # grass on the trail's edge: trail across
    assert (distance[50, 20], across[50, 20]) == (0, 3)  # trail on its edge: grass across
    assert (distance[56, 23], across[56, 23]) == (3, 3)  # 3 px inside the trail, nearest edge grass
    assert (distance[44, 26], across[44, 26]) == (1, 6)  # beside the rock
    uniform = np.full((8, 8), 2, np.uint8)
    d, a = boundary_fields(uniform)
    assert (d > 100).all() and (a == 2).all()
