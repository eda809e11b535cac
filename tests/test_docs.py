"""The documentation site builds strictly, and the README stays a short page for newcomers."""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
README_MAX_LINES = 250
PROCESS_WORDS = re.compile(r"\b(session|issue)s?\s*#?\s*\d+", re.IGNORECASE)


def test_mkdocs_builds_strictly(tmp_path):
    pytest.importorskip("mkdocs")
    env = {**os.environ, "NO_MKDOCS_2_WARNING": "1"}  # Material's banner about MkDocs 2, not a build warning
    build = subprocess.run(
        [sys.executable, "-m", "mkdocs", "build", "--strict", "--site-dir", str(tmp_path / "site")],
        cwd=ROOT, capture_output=True, text=True, timeout=300, env=env,
    )  # fmt: skip
    assert build.returncode == 0, build.stdout[-3000:] + build.stderr[-3000:]


def test_readme_is_short_and_names_no_process_steps():
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    assert len(text.splitlines()) <= README_MAX_LINES
    assert PROCESS_WORDS.search(text) is None, PROCESS_WORDS.search(text).group(0)


def test_every_result_table_matches_the_summary_it_names():
    from offroad_sim.eval.report.tables import default_files, update

    res = update(default_files(ROOT), check=True)
    assert res["blocks"] >= 4
    assert res["drifted"] == [], f"run `offroad-sim tables` and commit: {res['drifted']}"


def test_a_table_that_differs_from_its_summary_is_caught_and_regenerated(tmp_path):
    import shutil

    from offroad_sim.cli import main
    from offroad_sim.errors import InputError
    from offroad_sim.eval.report.tables import update

    shutil.copytree(ROOT / "docs" / "campaign_default_rig", tmp_path / "run")
    page = tmp_path / "page.md"
    page.write_text(
        "intro\n\n<!-- results: run/summary.json scenarios=trail_rough -->\n<!-- /results -->\ntail\n"
    )
    assert update([page])["drifted"] == [str(page)]  # written
    text = page.read_text()
    first, end, _ = json.loads((tmp_path / "run" / "summary.json").read_text())["provenance"]["seeds"][
        "trail_rough"
    ]
    assert (
        "rig `zed2i`" in text
        and f"world seeds {first}-{end - 1}" in text
        and "| default | trail_rough |" in text
    )
    assert text.startswith("intro\n") and text.endswith("<!-- /results -->\ntail\n")
    assert update([page], check=True)["drifted"] == []
    summary = json.loads((tmp_path / "run" / "summary.json").read_text())
    next(g for g in summary["groups"] if g["scenario"] == "trail_rough")["collisions"] = 7
    (tmp_path / "run" / "summary.json").write_text(json.dumps(summary))
    assert main(["tables", "--check", str(page)]) == 1  # drift: the page says 0
    assert page.read_text() == text  # --check changes nothing
    assert main(["tables", str(page)]) == 0 and "| 7 |" in page.read_text()
    page.write_text("<!-- results: run/summary.json stacks=nobody -->\n<!-- /results -->\n")
    with pytest.raises(InputError, match="nobody"):
        update([page])
    assert main(["tables", str(page)]) == 2


def _seg_record() -> dict:
    """A small per-scenario segmentation record in the layout of ``policies/default/per_scenario.json``."""
    commands = [
        "offroad-sim dataset --scenario S --seeds 700:712 --frames 15 --out DATA",
        "offroad-sim eval-seg --checkpoint default --data DATA --out OUT",
    ]
    return {
        "scenarios": {
            "easy": {"commands": commands, "frames": 120, "labelled_pixels": 1966080, "miou": 0.8775,
                     "pixel_accuracy": 0.98246, "iou": {"sky": 0.99541, "puddle": 0.5049}},
            "hard": {"commands": commands, "frames": 120, "labelled_pixels": 1966080, "miou": 0.89458,
                     "pixel_accuracy": 0.9, "iou": {"sky": 0.98093, "puddle": None}},
        }
    }  # fmt: skip


def _block(tmp_path, record, opts: str = ""):
    (tmp_path / "rec.json").write_text(json.dumps(record))
    page = tmp_path / "page.md"
    page.write_text(f"<!-- results: rec.json{opts} -->\n<!-- /results -->\n")
    return page


def test_the_per_scenario_segmentation_table_shows_miou_and_iou_per_class_rounded(tmp_path):
    from offroad_sim.eval.report.tables import update

    page = _block(tmp_path, _seg_record())
    assert update([page])["drifted"] == [str(page)]
    lines = page.read_text().splitlines()
    assert lines[1] == (
        "Per-scenario segmentation, checkpoint `default` ([rec.json](rec.json)); data set `--seeds 700:712`; "
        "120 frames and 1,966,080 labelled pixels per scenario; "
        "date and offroad-sim version not recorded in this file."
    )
    assert lines[3:8] == [
        "| scenario | mIoU | sky | puddle |",
        "|---|---|---|---|",
        "| easy | **0.877** | 1.00 | 0.50 |",  # 0.8775 is 0.87749... in binary; IoU to 2 decimals
        "| hard | **0.895** | 0.98 | - |",  # an undefined IoU (absent class) is "-"
        "<!-- /results -->",
    ]
    assert update([page], check=True)["drifted"] == []
    record = _seg_record()
    record["provenance"] = {
        "seeds": {"easy": [704, 712, 8], "hard": [704, 712, 8]},
        "measured": "2026-12-17",
        "package_versions": ["0.1.0.dev11"],
        "backfilled": "from the card",
    }
    page = _block(tmp_path, record, " kind=seg_scenarios scenarios=hard,easy classes=puddle columns=miou,iou,pixel_accuracy,frames")  # fmt: skip
    update([page])
    lines = page.read_text().splitlines()
    assert "; test world seeds 704-711 per scenario; " in lines[1]
    assert lines[1].endswith("; measured 2026-12-17; offroad-sim 0.1.0.dev11; provenance from the card.")
    assert lines[3] == "| scenario | mIoU | puddle | pixel accuracy | frames |"
    assert lines[5:7] == [
        "| hard | **0.895** | - | 0.900 | 120 |",
        "| easy | **0.877** | 0.50 | 0.982 | 120 |",
    ]


def test_the_per_class_segmentation_table_of_an_eval_seg_metrics_json(tmp_path):
    import numpy as np

    from offroad_sim.eval.report.tables import update
    from offroad_sim.perception.metrics import SegmentationMetrics

    cm = np.array([[8, 2, 0], [0, 10, 0], [0, 0, 0]])  # rows true, columns predicted; class c absent
    metrics = {
        **SegmentationMetrics.from_confusion(cm).to_dict(["a", "b", "c"]),
        "split": "test", "num_images": 2, "labelled_pixels": 20, "class_set": "toy3", "checkpoint": "runs/x",
    }  # fmt: skip
    (tmp_path / "eval").mkdir()
    (tmp_path / "eval" / "metrics.json").write_text(json.dumps(metrics))
    page = tmp_path / "page.md"
    page.write_text("<!-- results: eval/metrics.json -->\n<!-- /results -->\n")
    update([page])
    lines = page.read_text().splitlines()
    assert lines[1] == (
        "Segmentation, checkpoint `runs/x` on split `test` ([metrics.json](eval/metrics.json)); "
        "world seeds not recorded; 2 frames, 20 labelled pixels (toy3); "
        "date and offroad-sim version not recorded in this file."
    )
    assert lines[3:8] == [
        "| class | accuracy % | IoU % | F1 % |",
        "|---|---|---|---|",
        "| a | 90.0 | 80.0 | 88.9 |",  # (TP + TN) / all = 18/20, 8/10, 16/18 = 0.8889
        "| b | 90.0 | 83.3 | 90.9 |",  # 18/20, 10/12 = 0.8333, 20/22 = 0.9091
        "| c | - | - | - |",
    ]
    page.write_text("<!-- results: eval/metrics.json classes=b columns=iou -->\n<!-- /results -->\n")
    update([page])
    assert page.read_text().splitlines()[3:6] == ["| class | IoU % |", "|---|---|", "| b | 83.3 |"]


@pytest.mark.parametrize(
    ("opts", "message"),
    [
        (" colour=red", r"results option 'colour=red'; allowed: kind= \(driving, seg_scenarios, seg_classes, suite, "
                        r"closed_loop_study, stereo_study, attention_study, augmentation_study, pilot_variants, "
                        r"error_model\).*table=classes\|summary\|distance \(error_model\)"),
        (" stacks=default", r"stacks= does not apply to a seg_scenarios table; allowed: kind=, scenarios=, "
                            r"classes=, columns="),
        (" classes=sky,mud", r"classes: 'mud' is not in rec.json; it has sky, puddle"),
        (" scenarios=easy,nowhere", r"scenarios: 'nowhere' is not in rec.json; it has easy, hard"),
        (" columns=miou,goals", r"columns: 'goals' is not allowed; allowed: frames, miou, iou, pixel_accuracy, "
                                r"ece, path_confidence"),
        (" kind=seg_classes", r"kind=seg_classes but rec.json holds a seg_scenarios record"),
        (" kind=segmentation", r"kind: 'segmentation' is not allowed; allowed: driving, seg_scenarios, seg_classes"),
    ],
)  # fmt: skip
def test_a_bad_segmentation_block_names_the_file_and_the_allowed_values(tmp_path, opts, message):
    from offroad_sim.errors import InputError
    from offroad_sim.eval.report.tables import update

    page = _block(tmp_path, _seg_record(), opts)
    with pytest.raises(InputError, match=message) as err:
        update([page])
    assert str(err.value).startswith(f"{page}: results block 1: ")
    page.write_text("<!-- results: rec.json -->\n<!-- /results -->\n")
    (tmp_path / "rec.json").write_text(json.dumps({"scenarios": {"easy": {"miou": 0.9}}}))
    with pytest.raises(InputError, match=r"rec.json is none of: a campaign summary"):
        update([page])


def test_the_drift_check_covers_the_model_card():
    from offroad_sim.eval.report.tables import default_files, regenerate

    card = ROOT / "policies" / "default" / "MODEL_CARD.md"
    assert card in default_files(ROOT)
    text, blocks = regenerate(card)
    assert blocks >= 1 and "<!-- results: per_scenario.json -->" in text
    assert text == card.read_text(encoding="utf-8"), "run `offroad-sim tables` and commit"


def _suite_results(name: str, failed_no_brake: int, failed_stop: int, rig: str = "zed2i") -> dict:
    """A suite ``results.json`` in the layout ``offroad-sim regress`` writes (42 + 16 cases)."""
    ids = [f"shadow_{i}" for i in range(failed_no_brake)] + [f"rock_{i}" for i in range(failed_stop)]
    return {
        "suite": "braking", "package_version": "0.2.0", "timing": {"wall_s": 54.2, "workers": 2},
        "stack": {"name": name, "perception": "default", "rig": rig, "hazard_needs_rise": None, "key": "abc123"},
        "summary": {"cases": 58, "passed": 58 - len(ids), "failed": len(ids), "failed_ids": ids,
                    "no_brake": {"cases": 42, "failed": failed_no_brake, "wilson_95": [0.0, 0.0838]},
                    "stop": {"cases": 16, "failed": failed_stop, "wilson_95": [0.0, 0.1936]}},
    }  # fmt: skip


def test_a_suite_table_has_a_row_per_results_file_in_the_order_named(tmp_path):
    from offroad_sim.errors import InputError
    from offroad_sim.eval.report.tables import update

    (tmp_path / "a.json").write_text(json.dumps(_suite_results("default", 0, 0)))
    (tmp_path / "b.json").write_text(json.dumps(_suite_results("no_gate", 2, 1, rig="ideal")))
    page = tmp_path / "page.md"
    page.write_text("<!-- results: b.json,a.json -->\n<!-- /results -->\n")
    update([page])
    rows = [line for line in page.read_text().splitlines() if line.startswith("| `")]
    assert rows[0].startswith(
        "| `b.json` | `no_gate`, perception `default`, rig `ideal`, rise gate off | 55/58 |"
    )
    assert (
        "| 2/42 (0.00-0.08) | 1/16 (0.00-0.19) | `shadow_0`, `shadow_1`, `rock_0` | 54 s, 2 workers |"
        in rows[0]
    )
    assert rows[1].startswith(
        "| `a.json` | `default`, perception `default`, rig `zed2i`, rise gate on | 58/58 |"
    )
    assert "Suite `braking` (the files in `./`); stack keys `abc123`, `abc123`" in page.read_text()
    page.write_text("<!-- results: b.json,a.json columns=passed -->\n<!-- /results -->\n")
    with pytest.raises(InputError, match="does not apply to a suite table"):
        update([page])
    (tmp_path / "c.json").write_text(json.dumps({"groups": [], "stacks": []}))
    page.write_text("<!-- results: a.json,c.json -->\n<!-- /results -->\n")
    with pytest.raises(InputError, match="is none of"):
        update([page])


def test_all_only_keeps_the_rows_over_all_scenarios_and_a_bad_value_is_named(tmp_path):
    import shutil

    from offroad_sim.errors import InputError
    from offroad_sim.eval.report.tables import update

    shutil.copytree(ROOT / "docs" / "campaign_default_tuning", tmp_path / "run")
    page = tmp_path / "page.md"
    page.write_text(
        "<!-- results: run/summary.json all=only columns=episodes,phantom -->\n<!-- /results -->\n"
    )
    update([page])
    rows = [line for line in page.read_text().splitlines() if line.startswith("| ") and "---" not in line][1:]
    assert [r.split(" | ")[:3] for r in rows] == [
        ["| default", "all scenarios", "80"],
        ["| gate_0.8", "all scenarios", "80"],
        ["| gate_0.95", "all scenarios", "80"],
        ["| memory_4", "all scenarios", "80"],
    ]
    assert "| 13: 2.48 (1.32-4.25) |" in rows[1]
    page.write_text("<!-- results: run/summary.json all=maybe -->\n<!-- /results -->\n")
    with pytest.raises(InputError, match="all: 'maybe' is not allowed; allowed: yes, no, only"):
        update([page])


def _study() -> dict:
    """A small closed-loop ``study.json`` in the layout ``offroad-sim study closed-loop`` writes."""

    def corr(rho, lo, hi, p):
        return {"rho": rho, "lo": lo, "hi": hi, "p_value": p, "defined_share": 1.0}

    return {
        "study": "closed_loop", "data": "data/test", "split": "test", "scenarios": ["trail_easy", "rock_on_trail"],
        "seeds": [500, 503], "episodes_per_checkpoint": 6, "episode_errors": 0, "bootstrap_reps": 2000,
        "checkpoints": [{"name": n} for n in ("a", "b", "c")],
        "correlations": {
            "phantom_brakes_per_km": {"iou_obstacle": corr(0.5595, 0.2054, 0.6834, 0.00835),
                                      "miou": corr(0.42, -0.07, 0.62, 0.0558)},
            "collisions_per_km": {"iou_obstacle": corr(-0.4723, -0.6656, 0.2044, 0.0306),
                                  "miou": corr(None, None, None, None)},
        },
    }  # fmt: skip


def test_the_closed_loop_study_table_gives_rho_interval_and_p_and_catches_a_changed_number(tmp_path):
    from offroad_sim.cli import main
    from offroad_sim.errors import InputError
    from offroad_sim.eval.report.tables import update

    (tmp_path / "study.json").write_text(json.dumps(_study()))
    page = tmp_path / "page.md"
    page.write_text("<!-- results: study.json offline=miou,iou_obstacle -->\n<!-- /results -->\n")
    update([page])
    lines = page.read_text().splitlines()
    assert lines[1] == (
        "Closed-loop study of 3 checkpoints ([study.json](study.json)); offline: `data/test` split `test`; "
        "closed loop: trail_easy, rock_on_trail on world seeds 500-502, 6 episodes per checkpoint, 0 errors; "
        "Spearman rho over the checkpoints with a hierarchical bootstrap 95 % interval (2,000 replicates) "
        "and scipy's p; rho in bold where p < 0.05; rig, stack keys, date and offroad-sim version not "
        "recorded in this file."
    )
    assert lines[3:8] == [
        "| offline metric | phantom brakes / km: rho [95 %], p | collisions / km: rho [95 %], p |",
        "|---|---|---|",
        "| mIoU | +0.42 [-0.07, +0.62], p = 0.06 | - |",  # rho undefined (null in the JSON)
        "| obstacle IoU | **+0.56** [+0.21, +0.68], p = 0.008 | **-0.47** [-0.67, +0.20], p = 0.03 |",
        "<!-- /results -->",
    ]
    assert main(["tables", "--check", str(page)]) == 0
    study = _study()
    study["correlations"]["collisions_per_km"]["iou_obstacle"]["p_value"] = 0.07  # no longer bold
    (tmp_path / "study.json").write_text(json.dumps(study))
    assert main(["tables", "--check", str(page)]) == 1
    update([page])
    assert "| -0.47 [-0.67, +0.20], p = 0.07 |" in page.read_text()
    page.write_text("<!-- results: study.json closed=goal_rate -->\n<!-- /results -->\n")
    with pytest.raises(InputError, match=r"closed: 'goal_rate' is not in study.json; it has phantom_brakes_per_km, "
                                         r"collisions_per_km"):  # fmt: skip
        update([page])


def _stereo() -> dict:
    """A small ``stereo.json`` in the layout ``offroad-sim study stereo`` writes (two bins)."""

    def row(lo, hi, sgbm, model, sgbm_invalid, model_invalid):
        return {
            "range_m": [lo, hi],
            "sgbm": {"sigma_m": sgbm, "invalid_share": sgbm_invalid, "pixels": 900},
            "model": {"sigma_m": model, "invalid_share": model_invalid, "pixels": 900},
        }

    return {
        "camera_px": 256, "baseline_m": 0.12, "max_disparity_px": 32, "frames": 6, "scenarios": ["trail_easy"],
        "seeds": [11, 12], "positions_m": [5.0, 15.0, 25.0], "sgbm_subpixel_px_per_bin": [0.154, 0.097],
        "sgbm_subpixel_px": 0.14006,
        "bins": {"trail_easy": [row(2.0, 4.0, 0.05083, 0.03724, 0.0075, 0.0024)],
                 "all": [row(2.0, 4.0, 0.05223, 0.03795, 0.0066, 0.041), row(12.0, 20.0, 1.4184, None, 0.0137, 0.0429)]},
    }  # fmt: skip


def test_the_stereo_study_table_gives_error_and_invalid_share_per_range_bin(tmp_path):
    from offroad_sim.cli import main
    from offroad_sim.errors import InputError
    from offroad_sim.eval.report.tables import update

    (tmp_path / "stereo.json").write_text(json.dumps(_stereo()))
    page = tmp_path / "page.md"
    page.write_text("<!-- results: stereo.json -->\n<!-- /results -->\n")
    update([page])
    lines = page.read_text().splitlines()
    assert lines[1] == (
        "Stereo study ([stereo.json](stereo.json)): 6 frames of trail_easy, world seeds 11, 12, at 5, 15, 25 m "
        "along the trail; rows over every frame; a 256 px pair, B = 0.12 m, disparities searched to 32 px; "
        "SGBM's fitted subpixel error 0.140 px (per range bin 0.097-0.154), the model run with it; "
        "date and offroad-sim version not recorded in this file."
    )
    assert lines[3:8] == [
        "| range | SGBM robust RMS error | model | SGBM without depth | model |",
        "|---|---|---|---|---|",
        "| 2-4 m | 0.052 m | 0.038 m | 1 % | 4 % |",
        "| 12-20 m | 1.418 m | - | 1 % | 4 % |",  # too few pixels for an error estimate: null
        "<!-- /results -->",
    ]
    assert main(["tables", "--check", str(page)]) == 0
    stereo = _stereo()
    stereo["bins"]["all"][0]["model"]["invalid_share"] = 0.06
    (tmp_path / "stereo.json").write_text(json.dumps(stereo))
    assert main(["tables", "--check", str(page)]) == 1
    page.write_text("<!-- results: stereo.json scenario=trail_easy -->\n<!-- /results -->\n")
    update([page])
    lines = page.read_text().splitlines()
    assert "; rows over the trail_easy frames only; " in lines[1]
    assert lines[5:7] == ["| 2-4 m | 0.051 m | 0.037 m | 1 % | 0 % |", "<!-- /results -->"]
    page.write_text("<!-- results: stereo.json scenario=mars -->\n<!-- /results -->\n")
    with pytest.raises(
        InputError, match=r"results block 1: scenario: 'mars' is not in stereo.json; it has trail_easy, all"
    ):
        update([page])
    page.write_text("<!-- results: stereo.json -->\n<!-- /results -->\n")
    del stereo["frames"]
    (tmp_path / "stereo.json").write_text(json.dumps(stereo))
    with pytest.raises(
        InputError, match=r"stereo.json has no field 'frames' that a stereo_study table needs"
    ):
        update([page])
    page.write_text("<!-- results: stereo.json offline=miou -->\n<!-- /results -->\n")
    with pytest.raises(
        InputError, match=r"offline= does not apply to a stereo_study table; allowed: kind=, scenario="
    ):
        update([page])


def _budget(**kw) -> dict:
    """The ``budget`` of a paper study's JSON, as ``offroad-sim study attention|augmentation`` writes it."""
    return {"build_options": {"width": 0.125}, "class_set": "fcn6", "epochs": 6, "steps_per_epoch": 50,
            "batch_size": 16, "samples_seen": 4800, "train_images": 3840, "lr": 0.001, "size": None, "seed": 0,
            **kw}  # fmt: skip


def _attention() -> dict:
    """A small ``attention_study.json`` in the layout ``offroad-sim study attention`` writes (three classes)."""

    def run(miou, iou):
        history = [{"epoch": 1, "train_loss": 0.9, "train_miou": 0.4, "test_loss": 1.0, "test_miou": miou}]
        return {"checkpoint": "out/x", "wall_time_s": 420.0, "history": history, "test_miou": miou,
                "test_iou": dict(zip(("sky", "rough_trail", "puddle"), iou, strict=True))}  # fmt: skip

    return {
        "budget": _budget(model="baseline_fcn vs attention_fcn", augment="none"), "data": "sim_v2",
        "test_split": "test", "figure": "figure3_miou.png",
        "models": {"baseline_fcn": run(0.60418, (0.8934, 0.59149, None)),
                   "attention_fcn": run(0.55151, (0.894, 0.3978, 0.0))},
    }  # fmt: skip


def test_the_attention_study_table_gives_iou_per_class_and_model_and_catches_a_changed_number(tmp_path):
    from offroad_sim.cli import main
    from offroad_sim.errors import InputError
    from offroad_sim.eval.report.tables import update

    (tmp_path / "attention_study.json").write_text(json.dumps(_attention()))
    page = tmp_path / "page.md"
    page.write_text("<!-- results: attention_study.json -->\n<!-- /results -->\n")
    update([page])
    lines = page.read_text().splitlines()
    assert lines[1] == (
        "Test IoU (%) per class, baseline_fcn vs attention_fcn ([attention_study.json](attention_study.json)); "
        "6 epochs x 50 steps x batch 16 = 4,800 samples per model, lr 0.001, width 0.125, class set `fcn6`, "
        "augmentation `none`; 3,840 training images of `sim_v2`, scored on split `test`; seed 0; "
        "date and offroad-sim version not recorded in this file."
    )
    assert lines[3:10] == [
        "| class | baseline_fcn IoU % | attention_fcn IoU % |",
        "|---|---|---|",
        "| sky | 89.3 | 89.4 |",
        "| rough_trail | 59.1 | 39.8 |",
        "| puddle | – | 0.0 |",  # no puddle in the test split: IoU undefined (null in the JSON)
        "| **mIoU** | 60.4 | 55.2 |",
        "<!-- /results -->",
    ]
    assert main(["tables", "--check", str(page)]) == 0
    study = _attention()
    study["models"]["attention_fcn"]["test_iou"]["rough_trail"] = 0.4
    (tmp_path / "attention_study.json").write_text(json.dumps(study))
    assert main(["tables", "--check", str(page)]) == 1
    del study["data"]  # a file written before the studies recorded their data folder
    (tmp_path / "attention_study.json").write_text(json.dumps(study))
    update([page])
    lines = page.read_text().splitlines()
    assert lines[1].endswith(
        "3,840 training images, scored on split `test`; seed 0; "
        "data set, date and offroad-sim version not recorded in this file."
    )
    assert lines[6] == "| rough_trail | 59.1 | 40.0 |"
    page.write_text("<!-- results: attention_study.json table=classes -->\n<!-- /results -->\n")
    with pytest.raises(
        InputError, match=r"table= does not apply to a attention_study table; allowed: kind=$"
    ):
        update([page])
    page.write_text("<!-- results: attention_study.json -->\n<!-- /results -->\n")
    del study["models"]["baseline_fcn"]["test_miou"]
    (tmp_path / "attention_study.json").write_text(json.dumps(study))
    with pytest.raises(
        InputError, match=r"attention_study.json has no field 'test_miou' that a attention_study table needs"
    ):
        update([page])


def _augmentation() -> dict:
    """A small ``augmentation_study.json`` in the layout ``offroad-sim study augmentation`` writes (two
    presets, two classes)."""

    def preset(label, miou, median, sky, puddle):
        per_class = {
            "sky": {"accuracy": 0.99, "iou": sky, "f1": 0.95},
            "puddle": {"accuracy": 0.98, "iou": puddle, "f1": None if puddle is None else 0.5},
        }
        return {"label": label, "samples_per_image": 6, "train_samples": 23040, "epochs_over_samples": 1.25,
                "checkpoint": "out/x", "wall_time_s": 372.0, "miou": miou, "per_class": per_class,
                "path_confidence_above_99_7": {"median": median, "per_image": [median, None]}}  # fmt: skip

    presets = {"crop": preset("Cropping", 0.66312, 0.35549, 0.90631, 0.49551),
               "crop_mirror_hsv": preset("Cropping + Mirroring + HSV", 0.6013, 0.0384, 0.9043, None)}  # fmt: skip
    return {
        "budget": _budget(model="deeplabv3plus_resnet18", build_options={"width": 0.5}, class_set="ycor8",
                          epochs=12, steps_per_epoch=150, samples_seen=28800, same_steps_for_every_preset=True),
        "data": "sim_v2", "test_split": "test", "presets": presets,
        "table2": {p: r["per_class"] for p, r in presets.items()},
        "table3": {p: r["path_confidence_above_99_7"]["median"] for p, r in presets.items()},
        "boxplot": "path_confidence_boxplot.png",
    }  # fmt: skip


def test_the_augmentation_study_tables_give_one_run_per_preset_or_per_class(tmp_path):
    from offroad_sim.cli import main
    from offroad_sim.errors import InputError
    from offroad_sim.eval.report.tables import update

    (tmp_path / "augmentation_study.json").write_text(json.dumps(_augmentation()))
    page = tmp_path / "page.md"
    page.write_text("<!-- results: augmentation_study.json -->\n<!-- /results -->\n")
    update([page])
    lines = page.read_text().splitlines()
    budget = (
        "deeplabv3plus_resnet18 ([augmentation_study.json](augmentation_study.json)); 12 epochs x 150 steps x "
        "batch 16 = 28,800 samples per preset, lr 0.001, width 0.5, class set `ycor8`; 3,840 training images "
        "of `sim_v2`, scored on split `test`; seed 0; date and offroad-sim version not recorded in this file."
    )
    assert lines[1] == (
        "Test mIoU (%) and median share (%) of true path pixels per test image above 99.7 % confidence, per "
        "augmentation preset, " + budget
    )
    assert lines[3:8] == [
        "| augmentation | mIoU % | median path pixels > 99.7 % |",
        "|---|---|---|",
        "| Cropping | 66.3 | 35.5 |",
        "| Cropping + Mirroring + HSV | 60.1 | 3.8 |",
        "<!-- /results -->",
    ]
    assert main(["tables", "--check", str(page)]) == 0
    study = _augmentation()
    study["presets"]["crop"]["path_confidence_above_99_7"]["median"] = 0.3556
    (tmp_path / "augmentation_study.json").write_text(json.dumps(study))
    assert main(["tables", "--check", str(page)]) == 1
    page.write_text("<!-- results: augmentation_study.json table=classes -->\n<!-- /results -->\n")
    update([page])
    lines = page.read_text().splitlines()
    assert lines[1] == "Test IoU (%) per class and augmentation preset, " + budget
    assert lines[3:8] == [
        "| class | Cropping | Cropping + Mirroring + HSV |",
        "|---|---|---|",
        "| sky | 90.6 | 90.4 |",
        "| puddle | 49.6 | – |",  # no puddle predicted or labelled: IoU undefined (null in the JSON)
        "<!-- /results -->",
    ]
    assert main(["tables", "--check", str(page)]) == 0
    page.write_text("<!-- results: augmentation_study.json table=boxes -->\n<!-- /results -->\n")
    with pytest.raises(
        InputError,
        match=r"results block 1: table: 'boxes' is not allowed for augmentation_study.json; allowed: presets, "
        r"classes",
    ) as err:
        update([page])
    assert str(err.value).startswith(f"{page}: ")
    page.write_text("<!-- results: augmentation_study.json scenario=all -->\n<!-- /results -->\n")
    with pytest.raises(
        InputError, match=r"scenario= does not apply to a augmentation_study table; allowed: kind=, table="
    ):
        update([page])


def test_pilot_variant_lines_give_one_row_per_variant_over_several_files(tmp_path, capsys):
    from offroad_sim.cli import main

    def line(v, scenario, seed, pb=0, just=0, coll=0, km=0.1):
        return json.dumps({"scenario": scenario, "seed": seed, "v": v, "km": km, "pb": pb, "just": just,
                           "coll": coll, "goal": scenario != "rock_on_trail", "missed": 0})  # fmt: skip

    (tmp_path / "a.jsonl").write_text("\n".join([
        line("arc", "trail_rough", 7100, pb=2), line("arc", "trail_rough", 7101, pb=1, km=0.25),
        line("arc", "rock_on_trail", 7100, just=1), line("arc", "rock_on_trail", 7101, coll=1),
        line("run3", "trail_rough", 7100), line("run3", "rock_on_trail", 7100, just=2),
    ]) + "\n")  # fmt: skip
    (tmp_path / "b.jsonl").write_text(line("mem2", "trail_rough", 7102, pb=4) + "\n")
    page = tmp_path / "page.md"
    page.write_text("<!-- results: a.jsonl,b.jsonl -->\n<!-- /results -->\n")
    assert main(["tables", str(page)]) == 0
    lines = page.read_text().splitlines()
    assert lines[1] == (
        "Pilot variants of `tools/tune_pilot.py` ([a.jsonl](a.jsonl), [b.jsonl](b.jsonl)); 7 episodes on world "
        "seeds 7100-7102; rig `zed2i`; date and offroad-sim version not recorded in these files."
    )
    assert lines[3:9] == [
        "| pilot | trail_rough phantom brakes | rock_on_trail |",
        "|---|---|---|",
        "| `arc` | 3 in 0.35 km (2 worlds) | 1/2 stops, 1 collisions |",
        "| `run3` | 0 in 0.10 km (1 worlds) | 1/1 stops, 0 collisions |",
        "| `mem2` | 4 in 0.10 km (1 worlds) | 0/0 stops, 0 collisions |",
        "<!-- /results -->",
    ]
    assert main(["tables", "--check", str(page)]) == 0
    (tmp_path / "b.jsonl").write_text(line("mem2", "trail_rough", 7102, pb=5) + "\n")
    assert main(["tables", "--check", str(page)]) == 1
    (tmp_path / "b.jsonl").write_text("{not json\n")
    capsys.readouterr()
    assert main(["tables", str(page)]) == 2
    assert "results block 1: b.jsonl is not JSON lines" in capsys.readouterr().err


def test_every_card_names_the_version_it_describes_in_its_header():
    cards = sorted((ROOT / "policies").glob("*/*_CARD.md"))
    assert len(cards) >= 4
    for card in cards:
        head = card.read_text(encoding="utf-8").splitlines()[:5]
        line = next((h for h in head if h.startswith("**Version:**")), None)
        assert line is not None, f"{card}: no **Version:** line in its header"
        assert re.search(r"\d+\.\d+\.\d+", line), f"{card}: {line!r} names no version"
