"""``dataset``, ``merge-datasets``, ``train-seg``, ``eval-seg``, ``export-seg`` and ``fit-errors``: perception
data, models and error models."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from offroad_sim.cli.args import _seed_range
from offroad_sim.errors import InputError


def _cmd_dataset(args: argparse.Namespace) -> int:
    from offroad_sim.rollout.dataset import write_dataset

    scenarios = [s for s in args.scenario.split(",") if s]
    if not scenarios:
        raise InputError("--scenario: expected one or more comma-separated scenario names")
    m = write_dataset(
        scenarios, _seed_range(args.seeds), args.out, frames_per_world=args.frames, size=(args.width, args.height),
        val_fraction=args.val_fraction, test_fraction=args.test_fraction, overwrite=args.overwrite, layout=args.layout,
    )  # fmt: skip
    print(
        f"wrote {sum(m['counts'].values())} frames {m['counts']} from {len(m['worlds'])} worlds "
        f"({args.layout} layout) to {args.out}"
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


def _cmd_fit_errors(args: argparse.Namespace) -> int:
    from offroad_sim.learn.perception_errors import FitConfig, fit_errors
    from offroad_sim.perception.runtime.resolve import check_perception
    from offroad_sim.sensors import load_rig

    check_perception(args.perception)
    load_rig(args.rig)
    seeds, held = _seed_range(args.seeds), _seed_range(args.held_out, "--held-out")
    scenarios = tuple(s for s in args.scenarios.split(",") if s)
    cfg = FitConfig(out=Path(args.out), perception=args.perception, rig=args.rig, scenarios=scenarios,
                    seeds=(seeds.start, seeds.stop), held_out=(held.start, held.stop), max_steps=args.max_steps,
                    workers=args.workers, cells=args.cells, command=" ".join(["offroad-sim", *sys.argv[1:]]))  # fmt: skip
    model = fit_errors(cfg)
    check = model.held_out
    print(f"fitted on {model.fit['frames']} frames: sigma {model.sigma_px:g} px, rho {model.rho:g}")
    print(f"held-out worlds {check['seeds']} ({check['frames']} frames): largest class-row total variation "
          f"{check['max_total_variation']:.3f} (tolerance {check['tolerance_total_variation']}); pixel accuracy "
          f"{check['real']['pixel_accuracy']:.3f} (segmenter) vs {check['model']['pixel_accuracy']:.3f} (model)")  # fmt: skip
    print(f"wrote {args.out}")
    return 0
