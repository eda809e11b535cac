"""``offroad-sim`` command line: thin wrappers that parse, call the library and print.

Exit codes: 0 success, 2 bad input (the message names the field), 1 failure.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable, Sequence

from offroad_sim.cli.args import _camera_px, _latency, _non_negative_int, _positive_int
from offroad_sim.cli.driving import (
    _cmd_drive,
    _cmd_evaluate,
    _cmd_regress,
    _cmd_report,
    _cmd_tables,
    _cmd_train_brake,
    _cmd_train_policy,
    _cmd_train_steer,
)
from offroad_sim.cli.perception import (
    _cmd_dataset,
    _cmd_eval_seg,
    _cmd_export_seg,
    _cmd_fit_errors,
    _cmd_merge_datasets,
    _cmd_train_seg,
)
from offroad_sim.cli.studies import _cmd_study
from offroad_sim.cli.tools import _cmd_bench, _cmd_render
from offroad_sim.errors import InputError
from offroad_sim.sensors.rig import DEFAULT_RIG
from offroad_sim.world.scenario import SHADOW_MODES


def _add_perception_arguments(p: argparse.ArgumentParser, default: str, what: str = "the segmenter") -> None:
    """``--perception`` and ``--perception-config``, the same in every command that drives or trains."""
    p.add_argument(
        "--perception",
        default=default,
        metavar="SOURCE",
        help=f"{what}: oracle (ground truth), default (the shipped model), oracle+errors (ground truth through "
        f"the shipped model's error model), a checkpoint folder, FILE.onnx, FILE.pt (TorchScript), an error "
        f"model FILE.json (fit-errors) or package.module:factory (default: {default})",
    )
    p.add_argument(
        "--perception-config",
        default=None,
        metavar="FILE",
        help="a model file's or entry point's perception.yaml: input size, colour order, normalisation, "
        "layout, output kind, classes and class map (default: perception.yaml beside the model file)",
    )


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
        "--driver",
        default=None,
        metavar="package.module:factory",
        help="drive with your own planner or controller: factory(stack) returns a Driver "
        "(name, reset(env), act(env, obs, info)) instead of the pilot",
    )
    p.add_argument(
        "--rig",
        default=DEFAULT_RIG,
        metavar="NAME|FILE",
        help="sensor rig: ideal (exact depth, no latency), d435, zed2i, multisense_s21 or a rig YAML "
        f"(depth model, camera effects, latency, actuator lag; default: {DEFAULT_RIG})",
    )
    p.add_argument(
        "--latency-ms",
        type=_latency,
        default=None,
        metavar="MS|measured",
        help="override the rig's perception-to-actuation latency [ms], or 'measured' (the driver's compute time)",
    )
    p.add_argument(
        "--rise-sigmas",
        type=float,
        default=None,
        metavar="N",
        help="pilot: a rise must clear N standard deviations of the rig's depth noise (default 3)",
    )
    p.add_argument(
        "--trail-run-sigmas",
        type=float,
        default=None,
        metavar="N",
        help="pilot: on trail-labelled pixels the slope test allows N standard deviations of the rig's "
        "run noise (default 0; 3 removes phantom brakes on rough trail but can delay a stop, see docs/sensing.md)",
    )
    p.add_argument(
        "--hazard-needs-rise",
        action=argparse.BooleanOptionalAction,
        default=None,
        help="pilot: a predicted hazard brakes only where depth shows it rising from the ground, so flat "
        "look-alikes (shadows, mud, puddles taken for obstacles) never do (default: on under a rig that "
        "measures depth, off with --rig ideal)",
    )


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
    _add_perception_arguments(p, "oracle")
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
    _add_perception_arguments(p, "oracle")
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

    p = sub.add_parser(
        "tables",
        help="regenerate the result tables in Markdown files from the JSON each names (a campaign summary.json, per_scenario.json, metrics.json, suite results, a study.json, stereo.json, attention_study.json or augmentation_study.json)",
    )
    p.add_argument(
        "files", nargs="*", help="Markdown files (default: README.md, docs/**/*.md, policies/*/*.md)"
    )
    p.add_argument("--check", action="store_true", help="change nothing; exit 1 if a table differs")
    p.set_defaults(func=_cmd_tables)

    p = sub.add_parser(
        "dataset", help="record a segmentation dataset (YCOR or RUGD layout) with the oracle pilot"
    )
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
    p.add_argument(
        "--layout",
        choices=("ycor", "rugd"),
        default="ycor",
        help="ycor: <split>/iid*/rgb.png + labels.png; rugd: RUGD's folders and palette (default: ycor)",
    )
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
        "fit-errors",
        help="fit a segmenter's error model in closed loop (train policies on oracle+errors at the oracle's cost)",
    )
    p.add_argument(
        "--perception", default="default", metavar="SOURCE", help="the segmenter (default: default)"
    )
    p.add_argument(
        "--rig", default=DEFAULT_RIG, metavar="NAME|FILE", help=f"sensor rig (default: {DEFAULT_RIG})"
    )
    p.add_argument(
        "--scenarios",
        default="trail_easy,trail_rough,shadow_trail,rock_on_trail",
        help="comma-separated scenarios the oracle pilot drives",
    )
    p.add_argument("--seeds", default="28000:28006", help="fit world seeds A:B (per scenario)")
    p.add_argument("--held-out", default="28100:28103", help="check world seeds A:B (per scenario)")
    p.add_argument("--max-steps", type=_positive_int, default=400, help="steps of an episode (10 Hz)")
    p.add_argument("--workers", type=_positive_int, default=2)
    p.add_argument(
        "--cells",
        choices=("neighbour", "distance", "bands"),
        default="neighbour",
        help="the model's table cells beside row band and class: boundary distance and the class across "
        "it (default), distance only, or neither (version 1's)",
    )
    p.add_argument("--out", required=True, help="the error model file (.json); its figure goes beside it")
    p.set_defaults(func=_cmd_fit_errors)

    p = sub.add_parser(
        "study",
        help="reproduce the papers' studies on simulator data; closed-loop: offline metrics vs driving",
    )
    p.add_argument("which", choices=("augmentation", "attention", "closed-loop", "stereo", "sensing"))
    p.add_argument("--data", default=None, help="data folder (every study but stereo)")
    p.add_argument("--out", required=True)
    p.add_argument("--epochs", type=_positive_int, default=4)
    p.add_argument("--steps-per-epoch", type=_positive_int, default=None, help="same budget for every run")
    p.add_argument("--threads", type=_positive_int, default=2)
    p.add_argument(
        "--checkpoints",
        default=None,
        help="closed-loop: comma-separated segmenters: default, checkpoint folders, FILE.onnx/.pt or package.module:factory",
    )
    p.add_argument(
        "--train-run",
        action="append",
        default=[],
        help="closed-loop: every epoch of a train-seg --keep-epochs run",
    )
    p.add_argument(
        "--scenarios",
        default="trail_easy,shadow_trail,rock_on_trail,trail_rough",
        help="closed-loop, sensing",
    )
    p.add_argument("--seeds", default="500:506", help="closed-loop, sensing: world seeds A:B of the campaign")
    p.add_argument("--split", default="test", help="closed-loop: data split eval-seg scores")
    p.add_argument("--workers", type=_positive_int, default=2, help="closed-loop: worker processes")
    p.add_argument("--max-steps", type=_positive_int, default=None, help="closed-loop: cap on each episode")
    p.add_argument("--bootstrap", type=_positive_int, default=2000, help="closed-loop: bootstrap replicates")
    _add_perception_arguments(p, "default", "sensing: the stack's perception")
    p.add_argument(
        "--hazard-needs-rise",
        action=argparse.BooleanOptionalAction,
        default=None,
        help="sensing: the stack's pilot option (default: on under rigs that measure depth)",
    )
    p.add_argument(
        "--rigs", default="ideal,zed2i", help="sensing: depth models, as rigs (ideal: exact depth)"
    )
    p.add_argument("--latencies-ms", default="0,100,200,300", help="sensing: latencies, comma-separated [ms]")
    p.add_argument("--quick", action="store_true", help="sensing: only the suite's quick cases")
    p.set_defaults(func=_cmd_study, extra_input_errors=(ValueError, FileNotFoundError))

    p = sub.add_parser(
        "regress",
        help="braking regression suite: must-not-brake and must-stop cases, results.json, junit.xml, baselines",
    )
    p.add_argument("--suite", required=True, help="shipped suite name (braking) or a suite .yaml path")
    _add_perception_arguments(p, "default")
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
    p.add_argument(
        "--algo",
        choices=("ppo", "recurrent_ppo", "sac"),
        default="ppo",
        help="recurrent_ppo: sb3-contrib's RecurrentPPO (an LSTM; RL alone, no --bc-episodes)",
    )
    _add_perception_arguments(p, "default", "the labels the policy sees")
    p.add_argument(
        "--scenarios", default="trail_easy,trail_rough", help="comma-separated, equal weights (see --mix)"
    )
    p.add_argument(
        "--mix",
        default=None,
        metavar="NAME=W,...",
        help="weighted training mix drawn at every reset, e.g. trail_rough=2,rock_on_trail=1,cases=1 "
        "(cases: braking-style case worlds of our own); replaces --scenarios",
    )
    p.add_argument(
        "--reward", choices=("env", "shaped"), default="env",
        help="env: the env's documented reward; shaped: plus the stop shaping of offroad_sim.learn.reward",
    )  # fmt: skip
    p.add_argument(
        "--rig", default="ideal", metavar="NAME|FILE",
        help="sensor rig of the training envs, demonstrations and evaluations (default: ideal)",
    )  # fmt: skip
    p.add_argument(
        "--dagger-hazard-weight", type=float, default=1.0,
        help="DAgger rounds weigh the mix's hazard entries (rock_on_trail, cases) this many times more",
    )  # fmt: skip
    p.add_argument(
        "--critic-warmup-steps", type=_non_negative_int, default=0,
        help="PPO: RL env steps with the actor frozen while the value head learns the training reward",
    )  # fmt: skip
    p.add_argument(
        "--stop-patience-s", type=float, default=4.0,
        help="end a training episode after standing still this long [s] (0: never)",
    )  # fmt: skip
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
    p.add_argument(
        "--depth", action="store_true", help="add the rig's sensed depth image (what the pilot sees)"
    )
    p.add_argument(
        "--bc-brake-weight",
        type=float,
        default=1.0,
        help="behaviour cloning: weight of the pairs where the expert brakes now or within the next second",
    )
    p.add_argument(
        "--bc-anchor-batches",
        type=_non_negative_int,
        default=0,
        help="PPO: minibatches of behaviour cloning on the demonstrations after each update (0: none)",
    )
    p.add_argument(
        "--bc-coast",
        action="store_true",
        help="behaviour cloning: the pilot's light brakes (above the -0.1 onset threshold) as coasting",
    )
    p.add_argument(
        "--brake-deadband",
        type=float,
        default=0.0,
        help="a policy throttle_brake in (-D, 0) coasts, in training and driving (0: none)",
    )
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
        "train-brake",
        help="train a learned brake head beside a policy (predicts the ground-truth hazard in the corridor)",
    )
    p.add_argument(
        "--policy", default="default", metavar="DIR|default", help="the base policy (steer, throttle)"
    )
    _add_perception_arguments(p, "default", "the labels the head and the policy see")
    p.add_argument(
        "--rig", default=DEFAULT_RIG, metavar="NAME|FILE", help=f"sensor rig (default: {DEFAULT_RIG})"
    )
    p.add_argument(
        "--mix", default="rock_on_trail=3,cases=3,trail_rough=1,shadow_trail=1,trail_easy=1", metavar="NAME=W,...",
        help="scenario mix the recorded episodes are drawn from (cases: braking-style case worlds of our own)",
    )  # fmt: skip
    p.add_argument("--seeds", default="23000:24000", help="training world seeds A:B")
    p.add_argument("--episodes", type=_positive_int, default=120, help="episodes recorded per round")
    p.add_argument("--rounds", type=_positive_int, default=2, help="round 0: teacher brakes; later: the head")
    p.add_argument("--epochs", type=_positive_int, default=8, help="training epochs per round")
    p.add_argument(
        "--warm-epochs", type=_positive_int, default=None, metavar="E",
        help="from round 1 on, start each fit from the previous round's head and train E epochs on all "
        "rounds' frames (default: every round's head from scratch, --epochs epochs; the fits then grow "
        "with every round)",
    )  # fmt: skip
    p.add_argument(
        "--draft-epochs", type=_positive_int, default=None, metavar="E",
        help="train the fits before the last round's E epochs from scratch (their heads only drive the "
        "next round's recording); the last round's fit, the head the run writes, trains --epochs "
        "(default: every fit --epochs; not with --warm-epochs)",
    )  # fmt: skip
    p.add_argument(
        "--layout", type=int, choices=(1, 2, 3), default=2,
        help="the head's network: 2 (image crops, the default), 1 (the first head's), 3 (the ground grid "
        "and hazard-memory evidence the pilot's hazard test builds)",
    )  # fmt: skip
    p.add_argument(
        "--label-margin", type=float, default=None, metavar="M",
        help="the label's corridor: the vehicle's width plus M metres each side (default: the scorer's "
        "stopping corridor, 0.3 m); a narrower one does not teach braking for what the vehicle passes",
    )  # fmt: skip
    p.add_argument(
        "--label-latch", action="store_true",
        help="a brake once justified stays the label (and the teacher's brake) while its hazard stays ahead "
        "in the corridor, which shrinks as the vehicle slows (default: the corridor of each step's speed)",
    )  # fmt: skip
    p.add_argument(
        "--label-path", action="store_true",
        help="the label's corridor follows the path the vehicle then drove (swept by its front bumper, "
        "straight on past the episode's end or a stop) instead of the straight one the scorer tests",
    )  # fmt: skip
    p.add_argument("--on", type=float, default=0.5, help="brake at a hazard probability of at least this")
    p.add_argument("--off", type=float, default=0.3, help="release below this")
    p.add_argument(
        "--confirm-steps", type=_positive_int, default=1, help="steps at or above --on before braking"
    )
    p.add_argument(
        "--release-steps", type=_positive_int, default=3, help="steps below --off before releasing"
    )
    p.add_argument(
        "--caution",
        type=float,
        default=None,
        help="coast (throttle at most 0) at a probability of at least this",
    )
    p.add_argument(
        "--max-speed", type=float, default=None, help="coast above this speed [m/s] (the head's limit)"
    )
    p.add_argument(
        "--over-speed-command", type=float, default=0.0, metavar="TB",
        help="throttle_brake at most above --max-speed: 0 coasts (default), a value in (-0.1, 0) drags "
        "the brakes lightly, less than the scorer counts as braking",
    )  # fmt: skip
    p.add_argument(
        "--hold-still", type=float, default=None, metavar="MPS",
        help="hold a stop the head has brought below this speed [m/s] (no release at a standstill)",
    )  # fmt: skip
    p.add_argument(
        "--hold-lead", type=float, default=0.0, metavar="STEPS",
        help="--hold-still compares the speed extrapolated this many control steps ahead (the command "
        "acts a latency after its frame's speed); 0: the frame's speed",
    )  # fmt: skip
    p.add_argument(
        "--release-coast", type=int, default=0, metavar="STEPS",
        help="after the head releases a stop, coast (throttle at most 0) this many control steps; 0: none",
    )  # fmt: skip
    p.add_argument("--workers", type=_positive_int, default=2, help="recording worker processes")
    p.add_argument(
        "--camera-px", type=_camera_px, default=128, help="camera size [px]; the head drives at this size"
    )
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", required=True, help="the policy folder to write (with the head)")
    p.add_argument("--resume", action="store_true", help="reuse the rounds already recorded in OUT/frames")
    p.set_defaults(func=_cmd_train_brake)

    p = sub.add_parser(
        "train-steer",
        help="steering DAgger on a policy: it drives (with its brake head), the oracle pilot labels its steering",
    )
    p.add_argument(
        "--policy", required=True, metavar="DIR|default", help="the policy to fine-tune (it drives round 0)"
    )
    _add_perception_arguments(p, "default", "the labels the policy sees")
    p.add_argument(
        "--rig", default=DEFAULT_RIG, metavar="NAME|FILE", help=f"sensor rig (default: {DEFAULT_RIG})"
    )
    p.add_argument(
        "--mix", default="trail_rough=3,trail_easy=1,shadow_trail=1,rock_on_trail=1", metavar="NAME=W,...",
        help="scenario mix the recorded episodes are drawn from",
    )  # fmt: skip
    p.add_argument("--seeds", default="23000:24000", help="training world seeds A:B")
    p.add_argument("--episodes", type=_positive_int, default=60, help="episodes recorded per round")
    p.add_argument(
        "--rounds", type=_positive_int, default=3, help="round 0: the policy drives; later: round k - 1's"
    )
    p.add_argument("--epochs", type=_positive_int, default=4, help="cloning epochs per round")
    p.add_argument("--lr", type=float, default=1e-4, help="cloning learning rate")
    p.add_argument("--workers", type=_positive_int, default=2, help="recording worker processes")
    p.add_argument("--camera-px", type=_camera_px, default=128, help="camera size [px]")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", required=True, help="the policy folder to write")
    p.add_argument("--resume", action="store_true", help="reuse the rounds already recorded and fit in OUT")
    p.set_defaults(func=_cmd_train_steer)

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
    p.add_argument(
        "--training",
        action="store_true",
        help="only train-policy's env steps/s on each perception (oracle, oracle+errors, the segmenter) "
        "and the per-frame cost of the segmenter and of its error model",
    )
    p.set_defaults(func=_cmd_bench)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    args.argv = list(sys.argv[1:] if argv is None else argv)  # the command line, for the records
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
