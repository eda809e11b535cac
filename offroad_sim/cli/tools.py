"""``render`` and ``bench``: one frame's pictures, and the speed benchmark."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from offroad_sim.errors import InputError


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
    if args.training:
        result = bench.training_costs(args.scenario, repeats=args.repeats)
        if args.out:
            write_json(args.out, result)
        print(json.dumps(result["summary"], indent=2))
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
