"""``study``: the papers' studies, offline metrics against closed loop, the stereo check and sensing."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from offroad_sim.cli.args import _seed_range
from offroad_sim.errors import InputError


def _cmd_study(args: argparse.Namespace) -> int:
    from offroad_sim.eval.studies import papers

    if args.which == "stereo":
        from offroad_sim.eval.studies.sensing import study_stereo

        doc = study_stereo(args.out)
        rows = doc["bins"]["all"]
        for r in rows:
            lo, hi = r["range_m"]
            print(f"{lo:4.0f}-{hi:<4.0f} m: sigma sgbm {r['sgbm']['sigma_m']:.3f} m, model {r['model']['sigma_m']:.3f} m; "
                  f"invalid sgbm {r['sgbm']['invalid_share']:.0%}, model {r['model']['invalid_share']:.0%}")  # fmt: skip
        print(
            f"SGBM's subpixel error {doc['sgbm_subpixel_px']:.3f} px; wrote stereo.json, stereo.png to {args.out}"
        )
        return 0
    if args.which == "sensing":
        from offroad_sim.eval.studies.sensing import study_sensing
        from offroad_sim.perception.runtime.resolve import check_perception
        from offroad_sim.rollout.stack import Stack

        seeds = _seed_range(args.seeds)
        try:
            latencies = tuple(float(v) for v in args.latencies_ms.split(",") if v)
        except ValueError:
            raise InputError(
                f"--latencies-ms: expected comma-separated milliseconds, got {args.latencies_ms!r}"
            ) from None
        rigs = tuple(r for r in args.rigs.split(",") if r)
        for rig in rigs:
            Stack("check", rig=rig).sensor_rig()  # a bad rig fails here, naming it
        base = Stack("base", check_perception(args.perception, args.perception_config),
                     hazard_needs_rise=args.hazard_needs_rise, perception_config=args.perception_config)  # fmt: skip
        doc = study_sensing(base, args.out, depth_rigs=rigs, latencies_ms=latencies,
                            scenarios=tuple(s for s in args.scenarios.split(",") if s), seeds=(seeds.start, seeds.stop),
                            quick=args.quick, workers=args.workers, max_steps=args.max_steps)  # fmt: skip
        print((Path(args.out) / "sensing.md").read_text())
        print(f"wrote sensing.json, sensing.md and {doc['figure']} to {args.out}")
        return 0
    if args.data is None:
        raise InputError(f"--data: study {args.which} needs a data folder")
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
