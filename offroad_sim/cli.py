"""``offroad-sim`` command line: thin wrappers that parse, call the library and print.

Exit codes: 0 success, 2 bad input (the message names the field), 1 failure.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Callable, Sequence
from pathlib import Path

from offroad_sim.errors import InputError
from offroad_sim.world.scenario import SHADOW_MODES


def _cmd_render(args: argparse.Namespace) -> int:
    from offroad_sim.viz.snapshot import render_snapshot

    info = render_snapshot(
        args.scenario,
        args.seed,
        args.out,
        width=args.width,
        height=args.height,
        at_m=args.at_m,
        shadows=args.shadows,
    )
    hist = ", ".join(f"{k} {v:.0%}" for k, v in info["class_histogram"].items() if v > 0)
    print(f"wrote {', '.join(info['files'])} to {args.out} ({hist})")
    return 0


def _cmd_drive(args: argparse.Namespace) -> int:
    from offroad_sim.eval.drive import drive

    s = drive(
        args.scenario, args.seed, args.out, _stack(args), video=not args.no_video, max_steps=args.max_steps
    )
    outcome = "goal reached" if s["success"] else f"stopped: {s['termination']}"
    print(
        f"{s['scenario']} seed {s['seed']} ({s['perception']}): {outcome}; {s['distance_m']:.1f} m in {s['time_s']:.1f} s, "
        f"route {s['route_completion']:.0%}, phantom brakes {s['phantom_brakes']}, justified brakes {s['justified_brakes']}, "
        f"collisions {s['collisions']}, missed hazards {s['missed_hazards']}, driving score {s['driving_score']:.2f}"
        + (f", shield brakes {s['shield_brakes']}" if s["shield"] else "")
    )
    print(f"wrote {', '.join(s['files'])} to {args.out}")
    return 0


def _cmd_report(args: argparse.Namespace) -> int:
    from offroad_sim.eval.report import build_report

    summary = build_report(args.run_dir, args.out)
    print(f"wrote report.md, report.html, summary.json and {len(summary['plots'])} plots to {args.out}")
    return 0


def _cmd_evaluate(args: argparse.Namespace) -> int:
    if args.campaign:
        from offroad_sim.eval.campaign import load_campaign, run_campaign_dir

        if not args.out:
            raise InputError("--out: a run folder is required with --campaign")
        result = run_campaign_dir(
            load_campaign(args.campaign),
            args.out,
            workers=args.workers,
            backend=args.backend,
            ray_address=args.ray_address,
            resume=args.resume,
        )
        print(json.dumps(result, indent=2))
        return 0
    from offroad_sim.eval.seed_sweep import run_campaign

    result = run_campaign(args.scenario, _seed_range(args.seeds), _stack(args), out=args.out)
    print(json.dumps(result["summary"], indent=2))
    return 0


def _cmd_regress(args: argparse.Namespace) -> int:
    from offroad_sim.eval.suites.runner import compare, load_results, run_suite, write_outputs
    from offroad_sim.eval.suites.spec import load_suite
    from offroad_sim.io import write_json
    from offroad_sim.rollout.stack import stack_from_dict

    if args.update_baseline and not args.baseline:
        raise InputError("--update-baseline: give the baseline file to write with --baseline FILE")
    spec = load_suite(args.suite)
    if args.policy is not None:  # checked here, before any worker starts
        from offroad_sim.learn.policy import load_policy

        load_policy(args.policy)
    elif args.shield:
        raise InputError("--shield: the braking shield guards a policy; give --policy DIR|default")
    default_name = Path(args.perception).name
    if args.policy is not None:
        default_name = f"policy-{Path(args.policy).name}-on-{default_name}" + (
            "-shield" if args.shield else ""
        )
    raw = {"name": args.stack_name or default_name, "perception": args.perception,
           "camera_px": args.camera_px, "hazard_memory": args.hazard_memory,
           "hazard_min_confidence": args.hazard_min_confidence, "policy": args.policy,
           "shield": args.shield, "hazard_needs_rise": args.hazard_needs_rise, "rig": args.rig,
           "latency_ms": args.latency_ms}  # fmt: skip
    stack = stack_from_dict(raw, "regress")
    baseline = None
    if args.baseline and not (args.update_baseline and not Path(args.baseline).exists()):
        baseline = load_results(args.baseline)
    doc, frames = run_suite(spec, stack, quick=args.quick, workers=args.workers)
    comparison = None if baseline is None else compare(doc, baseline)
    if comparison is not None:
        doc["baseline"] = {"file": str(args.baseline), **comparison}
    write_outputs(args.out, doc, frames, comparison)
    s = doc["summary"]
    nb = s["no_brake"]
    lo, hi = nb["wilson_95"]
    print(
        f"suite {doc['suite']} ({'quick, ' if args.quick else ''}{s['cases']} cases, stack {stack.name}): "
        f"{s['passed']} passed, {s['failed']} failed in {doc['timing']['wall_s']:.0f} s; false activations "
        f"{nb['failed']}/{nb['cases']} (Wilson 95 % {lo:.2f}-{hi:.2f}); missed stops {s['stop']['failed']}/{s['stop']['cases']}"
    )
    messages = {c["id"]: c["message"] for c in doc["cases"]}
    for case_id in s["failed_ids"]:
        print(f"  FAILED {case_id}: {messages[case_id]}")
    print(f"wrote results.json, junit.xml{' and failures/' if frames else ''} to {args.out}")
    if args.update_baseline:
        write_json(args.baseline, doc)
        print(f"updated the baseline {args.baseline}")
        return 0
    if comparison is None:
        return 1 if s["failed"] else 0
    for key in ("regressions", "improvements", "new", "missing"):
        if comparison[key]:
            print(f"{key} against {args.baseline}: {', '.join(comparison[key])}")
    if not comparison["regressions"]:
        print(f"no regression against {args.baseline}")
    return 1 if comparison["regressions"] else 0


def _stack(args: argparse.Namespace):
    """The stack the driver flags of ``drive`` and ``evaluate`` describe (checked where it is made
    into a driver, naming the flag)."""
    from offroad_sim.rollout.stack import Stack

    stack = Stack(
        "cli", args.perception, args.hazard_memory, args.hazard_min_confidence,
        getattr(args, "camera_px", 128), args.policy, args.shield, args.hazard_needs_rise, args.rig, args.latency_ms,
    )  # fmt: skip
    stack.sensor_rig()  # a bad --rig or --latency-ms fails here, naming it
    return stack


def _seed_range(text: str) -> range:
    try:
        a, b = (int(v) for v in text.split(":"))
    except ValueError:
        raise InputError(f"--seeds: expected A:B (A inclusive, B exclusive), got {text!r}") from None
    if not 0 <= a < b:
        raise InputError(f"--seeds: expected 0 <= A < B, got {text!r}")
    return range(a, b)


def _cmd_dataset(args: argparse.Namespace) -> int:
    from offroad_sim.rollout.dataset import write_dataset

    scenarios = [s for s in args.scenario.split(",") if s]
    if not scenarios:
        raise InputError("--scenario: expected one or more comma-separated scenario names")
    m = write_dataset(
        scenarios, _seed_range(args.seeds), args.out, frames_per_world=args.frames, size=(args.width, args.height),
        val_fraction=args.val_fraction, test_fraction=args.test_fraction, overwrite=args.overwrite,
    )  # fmt: skip
    print(
        f"wrote {sum(m['counts'].values())} frames {m['counts']} from {len(m['worlds'])} worlds to {args.out}"
    )
    return 0


def _cmd_merge_datasets(args: argparse.Namespace) -> int:
    from offroad_sim.perception.data.layout import merge_datasets

    m = merge_datasets(args.sources, args.out, overwrite=args.overwrite)
    print(
        f"wrote {sum(m['counts'].values())} frames {m['counts']} from {len(m['merged_from'])} data sets to {args.out}"
    )
    return 0


def _cmd_train_seg(args: argparse.Namespace) -> int:
    from pathlib import Path

    from offroad_sim.perception.training.train import DEFAULT_CLASS_WEIGHTS, TrainConfig, train_segmenter

    weights = dict(DEFAULT_CLASS_WEIGHTS)
    for item in args.class_weight:
        name, sep, value = item.partition("=")
        try:
            weights[name] = float(value)
        except ValueError:
            sep = ""
        if not sep:
            raise InputError(f"--class-weight: expected NAME=WEIGHT (e.g. puddle=2.0), got {item!r}")
    cfg = TrainConfig(
        model=args.model, data=Path(args.data), out=Path(args.out), epochs=args.epochs, augment=args.augment,
        resume=args.resume, width=args.width, batch_size=args.batch_size, lr=args.lr, size=args.size,
        class_set=args.class_set, seed=args.seed, threads=args.threads, weight_decay=args.weight_decay,
        lr_schedule=args.lr_schedule, init=None if args.init is None else Path(args.init),
        keep_epochs=args.keep_epochs,
        class_weights=tuple(weights.items()), steps_per_epoch=args.steps_per_epoch,
        options={} if args.fine_channels is None else {"fine_channels": args.fine_channels},
    )  # fmt: skip
    res = train_segmenter(cfg)
    print(
        f"trained {args.model} for {res.epochs} epochs in {res.wall_time_s:.0f} s; val mIoU {res.val_metrics['miou']:.3f}"
    )
    print(f"wrote {Path(args.out) / 'model.safetensors'} and model.json")
    return 0


def _cmd_eval_seg(args: argparse.Namespace) -> int:
    from offroad_sim.perception.metrics.evaluate import evaluate_segmenter

    m = evaluate_segmenter(args.checkpoint, args.data, args.out, split=args.split, threads=args.threads)
    print(
        f"{m['checkpoint']}: mIoU {m['miou']:.3f} on {m['num_images']} {args.split} images; ECE {m['ece']:.4f} -> "
        f"{m['ece_after_temperature']:.4f} (T={m['temperature']:.2f}); path pixels > 99.7 %: median "
        f"{m['path_confidence_above_99_7']['median']:.1%}; {m['latency_ms_median']:.1f} ms/frame"
    )
    print(f"wrote metrics.json and figures to {args.out}")
    return 0


def _cmd_export_seg(args: argparse.Namespace) -> int:
    from offroad_sim.perception.runtime.checkpoint import export_half

    out = export_half(args.checkpoint, args.out)
    print(f"wrote {out} with float16 weights")
    if args.onnx:
        from offroad_sim.perception.runtime.onnx_runtime import export_onnx

        print(f"wrote {export_onnx(out)} (the ONNX Runtime graph load_segmenter uses)")
    return 0


def _cmd_study(args: argparse.Namespace) -> int:
    from offroad_sim.eval.studies import papers

    if args.which == "closed-loop":
        from offroad_sim.eval.studies.closed_loop import checkpoints_of, study_closed_loop

        items = [c for c in (args.checkpoints or "").split(",") if c]
        seeds = _seed_range(args.seeds)
        doc = study_closed_loop(
            checkpoints_of(items, args.train_run), args.data, args.out,
            scenarios=tuple(s for s in args.scenarios.split(",") if s), seeds=(seeds.start, seeds.stop),
            split=args.split, workers=args.workers, max_steps=args.max_steps, reps=args.bootstrap,
        )  # fmt: skip
        for cname, best in doc["best_predictor"].items():
            print(
                f"{cname}: best predictor {best['offline_metric']} (rho {best['rho']:+.2f}, 95 % {best['lo']:+.2f} to {best['hi']:+.2f})"
            )
        print(f"wrote study.json, study.md and {', '.join(doc['figures'])} to {args.out}")
        return 0
    if args.which == "augmentation":
        result = papers.study_augmentation(
            args.data,
            args.out,
            epochs=args.epochs,
            steps_per_epoch=args.steps_per_epoch,
            threads=args.threads,
        )
    else:
        result = papers.study_attention(
            args.data,
            args.out,
            epochs=args.epochs,
            steps_per_epoch=args.steps_per_epoch,
            threads=args.threads,
        )
    print(
        json.dumps(
            result.get("summary", {k: v for k, v in result.items() if k in ("budget", "files")}), indent=2
        )
    )
    return 0


def _cmd_train_policy(args: argparse.Namespace) -> int:
    from offroad_sim.envs.segmentation_obs import ObservationSpec
    from offroad_sim.learn.train import TrainConfig, train_policy
    from offroad_sim.perception.runtime.resolve import check_perception

    seeds, evals = _seed_range(args.seeds), _seed_range(args.eval_seeds)
    scenarios = tuple(s for s in args.scenarios.split(",") if s)
    from offroad_sim.world import load_scenario

    for name in scenarios:
        load_scenario(name)  # an unknown scenario fails here, naming it
    check_perception(args.perception)  # before any worker starts
    cfg = TrainConfig(
        out=Path(args.out), algo=args.algo, perception=args.perception, scenarios=scenarios,
        seeds=(seeds.start, seeds.stop), eval_seeds=(evals.start, evals.stop), timesteps=args.timesteps,
        n_envs=args.n_envs, bc_episodes=args.bc_episodes, dagger_rounds=args.dagger_rounds,
        bc_epochs=args.bc_epochs, eval_every=args.eval_every, checkpoint_every=args.checkpoint_every,
        seed=args.seed, spec=ObservationSpec(args.size_px, args.frames, args.confidence), workers=args.workers,
        batched_segmentation=args.segmentation == "batched", resume=args.resume, command="offroad-sim " + " ".join(sys.argv[1:]) if args.command_line is None else args.command_line,
    )  # fmt: skip
    meta = train_policy(cfg)
    m = meta["metrics"]
    print(
        f"trained {cfg.algo} on {cfg.perception} labels: {meta['training']['env_steps']} RL env steps, "
        f"{meta['training']['demo_steps']} demonstration steps, {meta['training']['wall_s'] / 60:.1f} min, "
        f"{meta['training']['cpu_s'] / 3600:.2f} CPU h; held-out seeds {meta['eval_seeds']}: goals "
        f"{m['successes']}/{m['episodes']}, collisions {m['collisions']}, phantom brakes/km {m['phantom_brakes_per_km']:.2f}"
    )
    print(f"wrote the policy to {cfg.out} (model.zip, policy.json, curves.png)")
    return 0


def _cmd_bench(args: argparse.Namespace) -> int:
    from offroad_sim.eval import bench
    from offroad_sim.io import write_json

    before = None
    if args.compare:
        try:
            before = json.loads(Path(args.compare).read_text())
            before["summary"]  # noqa: B018 (a bench JSON has one)
        except (OSError, ValueError, KeyError, TypeError) as err:
            raise InputError(f"--compare: {args.compare} is not a readable bench JSON ({err})") from None
    if args.soak:
        result = bench.soak(args.soak_steps, out=args.out)
        print(
            json.dumps(
                {k: {m: v for m, v in r.items() if m != "rss_mb"} for k, r in result.items()}, indent=2
            )
        )
        return 0
    if args.long_world:
        result = bench.long_world_costs()
        write_json(args.out, result)
        print(json.dumps(result, indent=2))
        return 0
    result = bench.run_benchmark(args.scenario, repeats=args.repeats, out=args.out, quick=args.quick)
    print(json.dumps({k: v for k, v in result["summary"].items() if k != "targets"}, indent=2))
    for t in result["summary"]["targets"]:
        state = "n/a" if t["met"] is None else "met" if t["met"] else "MISSED"
        print(f"target {t['metric']} {t['target']}: {t['measured']} ({state})")
    if before is not None:
        print(bench.format_comparison(bench.compare(before, result)))
    return 0


def _add_pilot_arguments(p: argparse.ArgumentParser) -> None:
    """The driver: the pilot's hazard confidence gate and hazard memory, or a policy and its shield;
    shared by ``drive``, ``evaluate`` and ``regress``."""
    p.add_argument(
        "--policy",
        default=None,
        metavar="DIR|default",
        help="drive with a trained policy (a policy folder, or default: the shipped one) instead of the pilot",
    )
    p.add_argument(
        "--shield",
        action="store_true",
        help="with --policy: the pilot's hazard memory brakes over the policy while a confirmed hazard "
        "is in the corridor (events shield_brake)",
    )
    p.add_argument(
        "--hazard-min-confidence",
        type=float,
        default=None,
        metavar="0..1",
        help="pilot: hazard pixels count only at this max-softmax or above (default 0.95; 0: every one)",
    )
    p.add_argument(
        "--hazard-memory",
        type=_non_negative_int,
        default=None,
        metavar="FRAMES",
        help="pilot: brake for a hazard once it was seen in this many views, kept on the ground by "
        "dead reckoning (default 3; 0: no memory, brake on each frame's hazard test)",
    )
    p.add_argument(
        "--rig",
        default="ideal",
        metavar="NAME|FILE",
        help="sensor rig: ideal (exact depth, no latency), d435, zed2i, multisense_s21 or a rig YAML "
        "(depth model, camera effects, latency, actuator lag; default: ideal)",
    )
    p.add_argument(
        "--latency-ms",
        type=_latency,
        default=None,
        metavar="MS|measured",
        help="override the rig's perception-to-actuation latency [ms], or 'measured' (the driver's compute time)",
    )
    p.add_argument(
        "--hazard-needs-rise",
        action="store_true",
        help="pilot: a predicted hazard brakes only where depth shows it rising from the ground, so flat "
        "look-alikes (shadows, mud, puddles taken for obstacles) never do (default: off)",
    )


def _latency(text: str) -> float | str:
    if text == "measured":
        return text
    try:
        value = float(text)
    except ValueError:
        value = -1.0
    if not 0.0 <= value <= 5000.0:
        raise argparse.ArgumentTypeError(f"expected milliseconds in 0..5000 or 'measured', got {text!r}")
    return value


def _positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {text!r}")
    return value


def _non_negative_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a non-negative integer, got {text!r}") from None
    if value < 0:
        raise argparse.ArgumentTypeError(f"expected a non-negative integer, got {text!r}")
    return value


def _camera_px(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        value = None
    if value is None or not 16 <= value <= 1024:
        raise argparse.ArgumentTypeError(f"expected a whole number of pixels in 16..1024, got {text!r}")
    return value


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="offroad-sim",
        description="Closed-loop, headless MuJoCo test bed for camera-based off-road navigation.",
    )
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    p = sub.add_parser("render", help="render one frame of a world and write its pictures")
    p.add_argument("--scenario", default="trail_easy", help="shipped scenario name or a .yaml path")
    p.add_argument("--seed", type=_non_negative_int, default=0, help="world seed (non-negative integer)")
    p.add_argument("--out", required=True, help="output folder")
    p.add_argument("--width", type=int, default=256, help="image width [px] (16..2048)")
    p.add_argument("--height", type=int, default=256, help="image height [px] (16..2048)")
    p.add_argument(
        "--at-m", type=float, default=None, help="camera position along the trail [m] (default: start)"
    )
    p.add_argument(
        "--shadows", choices=SHADOW_MODES, default=None, help="override the scenario's shadow mode"
    )
    p.set_defaults(func=_cmd_render)

    p = sub.add_parser(
        "drive", help="drive one closed-loop episode; write score.json, trajectory.png, drive.mp4"
    )
    p.add_argument("--scenario", default="trail_easy", help="shipped scenario name or a .yaml path")
    p.add_argument("--seed", type=_non_negative_int, default=0, help="world seed")
    p.add_argument(
        "--perception", default="oracle", help="oracle, default (shipped model) or a checkpoint folder"
    )
    p.add_argument("--out", required=True, help="output folder")
    _add_pilot_arguments(p)
    p.add_argument(
        "--camera-px",
        type=_camera_px,
        default=128,
        metavar="16..1024",
        help="forward camera size [px]",
    )
    p.add_argument("--max-steps", type=_positive_int, default=None, help="stop after this many control steps")
    p.add_argument("--no-video", action="store_true", help="skip drive.mp4")
    p.set_defaults(func=_cmd_drive)

    p = sub.add_parser(
        "evaluate",
        help="drive a scenario over a range of seeds (summary JSON), or a campaign file into a run folder",
    )
    p.add_argument("--scenario", default="trail_easy")
    p.add_argument("--seeds", default="0:10", help="world seeds A:B (A inclusive, B exclusive)")
    p.add_argument("--perception", default="oracle")
    p.add_argument("--out", default=None, help="JSON output path (with --campaign: the run folder)")
    _add_pilot_arguments(p)
    p.add_argument(
        "--campaign", default=None, metavar="FILE", help="campaign YAML: stacks x scenarios x seeds"
    )
    p.add_argument(
        "--workers", type=_positive_int, default=1, help="campaign worker processes (or Ray tasks)"
    )
    p.add_argument("--backend", default="local", choices=("local", "ray"), help="campaign worker pool")
    p.add_argument("--ray-address", default=None, help="an existing Ray cluster (default: start a local one)")
    p.add_argument("--resume", action="store_true", help="campaign: run only the episodes not yet in --out")
    p.set_defaults(func=_cmd_evaluate)

    p = sub.add_parser(
        "report", help="a campaign run's rates, intervals and tests: report.md/.html, summary.json"
    )
    p.add_argument("run_dir", help="the run folder of `evaluate --campaign`")
    p.add_argument("--out", required=True, help="output folder")
    p.set_defaults(func=_cmd_report)

    p = sub.add_parser("dataset", help="record a segmentation dataset (YCOR layout) with the oracle pilot")
    p.add_argument(
        "--scenario", default="trail_easy,trail_rough,shadow_trail,rock_on_trail", help="comma-separated"
    )
    p.add_argument("--seeds", default="100:140", help="world seeds A:B, cut into train/val/test blocks")
    p.add_argument("--frames", type=_positive_int, default=20, help="frames recorded per world")
    p.add_argument("--out", required=True, help="output folder")
    p.add_argument("--width", type=int, default=128)
    p.add_argument("--height", type=int, default=128)
    p.add_argument("--val-fraction", type=float, default=0.15)
    p.add_argument("--test-fraction", type=float, default=0.15)
    p.add_argument("--overwrite", action="store_true")
    p.set_defaults(func=_cmd_dataset)

    p = sub.add_parser("merge-datasets", help="concatenate recorded data sets split by split")
    p.add_argument("sources", nargs="+", help="data set folders written by `dataset`, in order")
    p.add_argument("--out", required=True, help="output folder")
    p.add_argument("--overwrite", action="store_true")
    p.set_defaults(func=_cmd_merge_datasets)

    p = sub.add_parser("train-seg", help="train a segmentation model on a YCOR-layout data set")
    p.add_argument(
        "--model", required=True, help="baseline_fcn, attention_fcn, psp_fcn or deeplabv3plus_resnet18"
    )
    p.add_argument("--data", required=True, help="data folder with train/ and val/ splits")
    p.add_argument("--epochs", type=_positive_int, default=10)
    p.add_argument("--out", required=True, help="output folder (checkpoint, history, TensorBoard)")
    p.add_argument(
        "--augment",
        default="none",
        help="augmentation preset: none, one of the paper's five, mirror_hsv or mirror_hsv_shadow",
    )
    p.add_argument("--resume", action="store_true", help="continue from <out>/train_state.pt")
    p.add_argument("--width", type=float, default=None, help="channel width multiplier")
    p.add_argument("--batch-size", type=_positive_int, default=16)
    p.add_argument("--lr", type=float, default=1e-3)
    p.add_argument(
        "--lr-schedule", default="constant", help="constant or cosine (per epoch, to 1 %% of --lr)"
    )
    p.add_argument("--weight-decay", type=float, default=1e-4)
    p.add_argument(
        "--class-weight",
        action="append",
        default=[],
        metavar="NAME=W",
        help="loss weight of a class (repeatable); unlisted: the FCN paper's weights, else 1.0",
    )
    p.add_argument("--init", default=None, help="checkpoint folder to start from (fine-tuning)")
    p.add_argument(
        "--keep-epochs",
        action="store_true",
        help="also keep every epoch's checkpoint in OUT/epochs/epoch_NNN/",
    )
    p.add_argument(
        "--fine-channels",
        type=_positive_int,
        default=None,
        help="deeplabv3plus_resnet18: channels of the stride-2 border refinement (default: none)",
    )
    p.add_argument(
        "--steps-per-epoch", type=_positive_int, default=None, help="default: one pass over the samples"
    )
    p.add_argument("--size", type=_positive_int, default=None, help="training sample side [px]")
    p.add_argument("--class-set", default="ycor8", choices=("ycor8", "fcn6"))
    p.add_argument("--seed", type=_non_negative_int, default=0)
    p.add_argument("--threads", type=_positive_int, default=2)
    p.set_defaults(func=_cmd_train_seg, extra_input_errors=(ValueError, FileNotFoundError))

    p = sub.add_parser(
        "eval-seg", help="evaluate a checkpoint: metrics.json, confusion, confidence, calibration"
    )
    p.add_argument(
        "--checkpoint", default="default", help="checkpoint folder or 'default' (the shipped model)"
    )
    p.add_argument("--data", required=True)
    p.add_argument("--out", required=True)
    p.add_argument("--split", default="test")
    p.add_argument("--threads", type=_positive_int, default=None)
    p.set_defaults(func=_cmd_eval_seg, extra_input_errors=(ValueError, FileNotFoundError))

    p = sub.add_parser(
        "export-seg", help="copy a checkpoint with float16 weights (how policies/default was made)"
    )
    p.add_argument("--checkpoint", required=True)
    p.add_argument("--out", required=True)
    p.add_argument(
        "--onnx", action="store_true", help="also write OUT/model.onnx (else made and cached at first load)"
    )
    p.set_defaults(func=_cmd_export_seg)

    p = sub.add_parser(
        "study",
        help="reproduce the papers' studies on simulator data; closed-loop: offline metrics vs driving",
    )
    p.add_argument("which", choices=("augmentation", "attention", "closed-loop"))
    p.add_argument("--data", required=True)
    p.add_argument("--out", required=True)
    p.add_argument("--epochs", type=_positive_int, default=4)
    p.add_argument("--steps-per-epoch", type=_positive_int, default=None, help="same budget for every run")
    p.add_argument("--threads", type=_positive_int, default=2)
    p.add_argument(
        "--checkpoints", default=None, help="closed-loop: comma-separated checkpoint folders or default"
    )
    p.add_argument(
        "--train-run",
        action="append",
        default=[],
        help="closed-loop: every epoch of a train-seg --keep-epochs run",
    )
    p.add_argument(
        "--scenarios", default="trail_easy,shadow_trail,rock_on_trail,trail_rough", help="closed-loop"
    )
    p.add_argument("--seeds", default="500:506", help="closed-loop: world seeds A:B of the campaign")
    p.add_argument("--split", default="test", help="closed-loop: data split eval-seg scores")
    p.add_argument("--workers", type=_positive_int, default=2, help="closed-loop: worker processes")
    p.add_argument("--max-steps", type=_positive_int, default=None, help="closed-loop: cap on each episode")
    p.add_argument("--bootstrap", type=_positive_int, default=2000, help="closed-loop: bootstrap replicates")
    p.set_defaults(func=_cmd_study, extra_input_errors=(ValueError, FileNotFoundError))

    p = sub.add_parser(
        "regress",
        help="braking regression suite: must-not-brake and must-stop cases, results.json, junit.xml, baselines",
    )
    p.add_argument("--suite", required=True, help="shipped suite name (braking) or a suite .yaml path")
    p.add_argument("--perception", default="default", help="oracle, default or a checkpoint folder")
    _add_pilot_arguments(p)
    p.add_argument("--camera-px", type=_camera_px, default=128, help="forward camera size [px]")
    p.add_argument(
        "--stack-name", default=None, help="name of the stack in the results (default: perception)"
    )
    p.add_argument("--out", required=True, help="output folder: results.json, junit.xml, failures/")
    p.add_argument("--baseline", default=None, help="an earlier results.json: exit 1 only on regressions")
    p.add_argument(
        "--update-baseline", action="store_true", help="write these results as the --baseline file"
    )
    p.add_argument("--workers", type=_positive_int, default=2, help="worker processes (default 2)")
    p.add_argument(
        "--quick", action="store_true", help="only the cases marked quick (a representative subset)"
    )
    p.set_defaults(func=_cmd_regress)

    p = sub.add_parser(
        "train-policy",
        help="train a driving policy on segmentation observations: behaviour cloning from the pilot, then PPO/SAC",
    )
    p.add_argument("--algo", choices=("ppo", "sac"), default="ppo")
    p.add_argument(
        "--perception", default="default", help="labels the policy sees: oracle, default or a checkpoint"
    )
    p.add_argument(
        "--scenarios", default="trail_easy,trail_rough", help="comma-separated; env i drives scenario i mod n"
    )
    p.add_argument("--seeds", default="1000:1100", help="training world seeds A:B")
    p.add_argument(
        "--eval-seeds", default="1100:1103", help="held-out world seeds of the evaluations (disjoint)"
    )
    p.add_argument("--timesteps", type=_non_negative_int, default=100_000, help="RL env steps in all")
    p.add_argument("--n-envs", type=_positive_int, default=2, help="SubprocVecEnv workers")
    p.add_argument("--out", required=True, help="run folder (also the policy folder at the end)")
    p.add_argument("--resume", action="store_true", help="go on from the run in --out")
    p.add_argument(
        "--bc-episodes",
        type=_non_negative_int,
        default=0,
        help="pilot demonstrations per imitation round (0: no warm start)",
    )
    p.add_argument(
        "--dagger-rounds", type=_non_negative_int, default=0, help="DAgger rounds after the first cloning"
    )
    p.add_argument(
        "--bc-epochs", type=_non_negative_int, default=10, help="behaviour cloning epochs per round"
    )
    p.add_argument(
        "--eval-every",
        type=_non_negative_int,
        default=20_000,
        help="env steps between held-out evaluations (0: none)",
    )
    p.add_argument(
        "--checkpoint-every", type=_positive_int, default=10_000, help="env steps between checkpoints"
    )
    p.add_argument("--seed", type=_non_negative_int, default=0)
    p.add_argument("--size-px", type=_positive_int, default=64, help="policy label maps [px] (8..256)")
    p.add_argument("--frames", type=_positive_int, default=2, help="label maps of history (1..8)")
    p.add_argument("--confidence", action="store_true", help="add the segmenter's confidence image")
    p.add_argument("--workers", type=_positive_int, default=2, help="demonstration worker processes")
    p.add_argument(
        "--segmentation",
        choices=("per-env", "batched"),
        default="per-env",
        help="RL: each env worker segments its frames, or the main process segments all of a step at once",
    )
    p.add_argument("--command-line", default=None, help=argparse.SUPPRESS)
    p.set_defaults(func=_cmd_train_policy)

    p = sub.add_parser(
        "bench", help="measure env, closed-loop, render, segmenter and PPO speed; print and write JSON"
    )
    p.add_argument("--scenario", default="trail_easy")
    p.add_argument("--repeats", type=_positive_int, default=30, help="frames timed per configuration")
    p.add_argument("--out", default="bench.json", help="JSON output path")
    p.add_argument(
        "--quick",
        action="store_true",
        help="fewer configurations and repeats, no PPO or trail_long (smoke test)",
    )
    p.add_argument(
        "--compare",
        metavar="BEFORE.json",
        default=None,
        help="an earlier bench JSON: print before/after gains, raw and relative to the reference workload",
    )
    p.add_argument(
        "--soak",
        action="store_true",
        help="memory soak instead: closed-loop steps with resets, then trail_long",
    )
    p.add_argument("--soak-steps", type=_positive_int, default=10_000, help="closed-loop steps of the soak")
    p.add_argument(
        "--long-world",
        action="store_true",
        help="only the frame cost of trail_long against trail_easy and against a 150 m trail_long",
    )
    p.set_defaults(func=_cmd_bench)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    func: Callable[[argparse.Namespace], int] = args.func
    try:
        return func(args)
    except (InputError, *getattr(args, "extra_input_errors", ())) as err:
        print(f"offroad-sim {args.command}: error: {err}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130
    except Exception as err:  # a failure, not bad input
        print(f"offroad-sim {args.command}: failed: {type(err).__name__}: {err}", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
