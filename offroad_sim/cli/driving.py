"""``drive``, ``evaluate``, ``regress``, ``report`` and ``train-policy``: closed-loop driving and its evaluation."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from offroad_sim.cli.args import _seed_range
from offroad_sim.errors import InputError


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
    default_name = Path(args.perception).name.replace(":", "-")
    if args.policy is not None:
        default_name = f"policy-{Path(args.policy).name}-on-{default_name}" + (
            "-shield" if args.shield else ""
        )
    raw = {"name": args.stack_name or default_name, "perception": args.perception,
           "perception_config": args.perception_config, "camera_px": args.camera_px, "hazard_memory": args.hazard_memory,
           "hazard_min_confidence": args.hazard_min_confidence, "policy": args.policy,
           "shield": args.shield, "hazard_needs_rise": args.hazard_needs_rise, "rig": args.rig,
           "latency_ms": args.latency_ms, "driver": args.driver, "rise_sigmas": args.rise_sigmas,
           "trail_run_sigmas": args.trail_run_sigmas}  # fmt: skip
    stack = stack_from_dict(raw, "regress")
    _load_user_perception(args.perception, args.perception_config)
    baseline = None
    if args.baseline and not (args.update_baseline and not Path(args.baseline).exists()):
        baseline = load_results(args.baseline)
    doc, frames = run_suite(spec, stack, quick=args.quick, workers=args.workers)
    comparison = None if baseline is None else compare(doc, baseline)
    if comparison is not None:
        doc["baseline"] = {"file": str(args.baseline), **comparison}
        theirs = baseline.get("stack", {})
        if theirs.get("key") != stack.key:  # e.g. a baseline measured under another rig
            doc["baseline"]["stack_key_differs"] = {"baseline": theirs.get("key"), "this_run": stack.key}
            print(
                f"warning: --baseline {args.baseline} was measured with another stack (key {theirs.get('key')}, "
                f"rig {theirs.get('rig', 'ideal')}) than this run (key {stack.key}, rig {stack.rig}); "
                "the comparison is of different stacks",
                file=sys.stderr,
            )
        other = {k: (v, doc["libraries"].get(k)) for k, v in baseline.get("libraries", {}).items()
                 if v != doc["libraries"].get(k)}  # fmt: skip
        if other:  # none where the baseline records no libraries (0.2.1 and older)
            doc["baseline"]["libraries_differ"] = {
                k: {"baseline": a, "this_run": b} for k, (a, b) in other.items()
            }
            print(
                f"note: --baseline {args.baseline} was measured with other libraries ("
                + ", ".join(f"{k} {a} here {b}" for k, (a, b) in sorted(other.items()))
                + "): its measurements may differ a little from this run's",
                file=sys.stderr,
            )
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


def _cmd_report(args: argparse.Namespace) -> int:
    from offroad_sim.eval.report import build_report

    summary = build_report(args.run_dir, args.out)
    print(f"wrote report.md, report.html, summary.json and {len(summary['plots'])} plots to {args.out}")
    return 0


def _cmd_tables(args: argparse.Namespace) -> int:
    from offroad_sim.eval.report.tables import default_files, update

    files = [Path(f) for f in args.files] or default_files(Path.cwd())
    missing = [str(f) for f in files if not f.is_file()]
    if missing:
        raise InputError(f"tables: {missing[0]} does not exist")
    res = update(files, check=args.check)
    verb = "differ from their summaries" if args.check else "regenerated"
    print(f"{res['blocks']} result tables in {res['files']} files; {len(res['drifted'])} files {verb}")
    for f in res["drifted"]:
        print(f"  {f}")
    return 1 if args.check and res["drifted"] else 0


def _cmd_train_policy(args: argparse.Namespace) -> int:
    from offroad_sim.envs.segmentation_obs import ObservationSpec
    from offroad_sim.learn.train import TrainConfig, train_policy
    from offroad_sim.perception.runtime.resolve import check_perception

    seeds, evals = _seed_range(args.seeds), _seed_range(args.eval_seeds, "--eval-seeds")
    from offroad_sim.learn.mix import ScenarioMix
    from offroad_sim.sensors import load_rig

    mix = ScenarioMix.parse(args.mix or args.scenarios)  # an unknown scenario fails here, naming it
    load_rig(args.rig)
    check_perception(args.perception, args.perception_config)  # before any worker starts
    _load_user_perception(args.perception, args.perception_config)
    cfg = TrainConfig(
        out=Path(args.out), algo=args.algo, perception=args.perception,
        perception_config=args.perception_config, mix=mix, reward=args.reward, rig=args.rig,
        dagger_hazard_weight=args.dagger_hazard_weight, stop_patience_s=args.stop_patience_s,
        critic_warmup_steps=args.critic_warmup_steps,
        seeds=(seeds.start, seeds.stop), eval_seeds=(evals.start, evals.stop), timesteps=args.timesteps,
        n_envs=args.n_envs, bc_episodes=args.bc_episodes, dagger_rounds=args.dagger_rounds,
        bc_epochs=args.bc_epochs, eval_every=args.eval_every, checkpoint_every=args.checkpoint_every,
        seed=args.seed, spec=ObservationSpec(args.size_px, args.frames, args.confidence, args.depth), workers=args.workers,
        bc_brake_weight=args.bc_brake_weight, bc_anchor_batches=args.bc_anchor_batches,
        bc_coast=args.bc_coast, brake_deadband=args.brake_deadband,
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


def _stack(args: argparse.Namespace):
    """The stack the driver flags of ``drive`` and ``evaluate`` describe (checked where it is made
    into a driver, naming the flag)."""
    from offroad_sim.rollout.stack import Stack

    stack = Stack(
        "cli", args.perception, args.hazard_memory, args.hazard_min_confidence,
        getattr(args, "camera_px", 128), args.policy, args.shield, args.hazard_needs_rise, args.rig, args.latency_ms,
        args.driver, args.perception_config, args.rise_sigmas, args.trail_run_sigmas,
    )  # fmt: skip
    stack.sensor_rig()  # a bad --rig or --latency-ms fails here, naming it
    _load_user_perception(args.perception, args.perception_config)
    return stack


def _load_user_perception(perception: str, config: str | None) -> None:
    """Loads a model file or entry point once, before any worker starts, so that a broken one fails
    here (exit 2, naming the file and field) rather than in every episode."""
    from offroad_sim.perception.runtime.resolve import make_segmenter, perception_kind

    if perception_kind(perception) in ("file", "entry_point"):
        make_segmenter(perception, lambda: None, config)


def _cmd_train_brake(args: argparse.Namespace) -> int:
    from offroad_sim.learn.brake_head import BrakeHeadConfig
    from offroad_sim.learn.brake_training import BrakeTrainConfig, train_brake
    from offroad_sim.learn.policy import read_policy_meta
    from offroad_sim.perception.runtime.resolve import check_perception
    from offroad_sim.resources import policy_dir
    from offroad_sim.sensors import load_rig

    seeds = _seed_range(args.seeds)
    load_rig(args.rig)  # an unknown rig or a bad rig file fails here, naming it, before any worker starts
    check_perception(args.perception, args.perception_config)
    read_policy_meta(policy_dir(args.policy))
    out = Path(args.out)
    if (out / "frames").exists() and not args.resume:
        raise InputError(f"--out: {out} holds recorded frames already; add --resume or choose another folder")
    head = BrakeHeadConfig(
        on=args.on,
        off=args.off,
        confirm_steps=args.confirm_steps,
        release_steps=args.release_steps,
        caution=args.caution,
        max_speed_mps=args.max_speed,
        over_speed_command=args.over_speed_command,
        hold_still_mps=args.hold_still,
        hold_lead_steps=args.hold_lead,
        release_coast_steps=args.release_coast,
    )
    cfg = BrakeTrainConfig(
        out=out, policy=args.policy, perception=args.perception, perception_config=args.perception_config,
        rig=args.rig, mix=args.mix,
        seeds=(seeds.start, seeds.stop), episodes=args.episodes, rounds=args.rounds, epochs=args.epochs,
        warm_epochs=args.warm_epochs, draft_epochs=args.draft_epochs, workers=args.workers, camera_px=args.camera_px, seed=args.seed, layout=args.layout, label_margin_m=args.label_margin, label_latch=args.label_latch, label_path=args.label_path, head=head, command="offroad-sim " + " ".join(args.argv),
    )  # fmt: skip
    result = train_brake(cfg)
    print(f"wrote {result['out']} ({result['rounds'][-1]['frames']} frames)")
    return 0


def _cmd_train_steer(args: argparse.Namespace) -> int:
    from offroad_sim.learn.policy import read_policy_meta
    from offroad_sim.learn.steer_training import SteerTrainConfig, train_steer
    from offroad_sim.perception.runtime.resolve import check_perception
    from offroad_sim.resources import policy_dir
    from offroad_sim.sensors import load_rig

    seeds = _seed_range(args.seeds)
    load_rig(args.rig)  # an unknown rig or a bad rig file fails here, naming it, before any worker starts
    check_perception(args.perception, args.perception_config)
    read_policy_meta(policy_dir(args.policy))
    out = Path(args.out)
    if (out / "demos").exists() and not args.resume:
        raise InputError(f"--out: {out} holds recorded rounds already; add --resume or choose another folder")
    cfg = SteerTrainConfig(
        out=out, policy=args.policy, perception=args.perception, perception_config=args.perception_config,
        rig=args.rig, mix=args.mix,
        seeds=(seeds.start, seeds.stop), episodes=args.episodes, rounds=args.rounds, epochs=args.epochs,
        lr=args.lr, workers=args.workers, camera_px=args.camera_px, seed=args.seed,
        command="offroad-sim " + " ".join(args.argv),
    )  # fmt: skip
    result = train_steer(cfg)
    print(f"wrote {result['out']} ({result['rounds'][-1]['pairs']} pairs)")
    return 0
