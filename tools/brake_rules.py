"""When should a brake head brake? Its per-step hazard probability recorded on rock worlds, trails
and the braking suite, and decision rules over that probability's recent history compared offline.

    MUJOCO_GL=egl python tools/brake_rules.py record POLICY OUT.jsonl [--rocks A:B[,C:D]] [--trails A:B] [--suite]
    python tools/brake_rules.py sweep OUT_DIR TRACES.jsonl [TRACES.jsonl ...]
    python tools/brake_rules.py plot OUT.png TRACES.jsonl [TRACES.jsonl ...] [--seed S]

``record`` drives the policy folder (its ``brake_head`` as written; perception ``default``, the
default rig) and writes one JSON line per episode or suite case: per control step the time [s],
speed [m/s], the scorer's ``hazard_ahead`` and ``hazard_distance_m`` at the frame the head saw, the
head's probability, whether its rule braked and the command sent.

``sweep`` replays rules on those traces. Up to a rule's first braking onset the vehicle drives
exactly as recorded (the head's probability does not depend on the rule, only the command does),
so the first onset of any rule is exact: where and how fast the vehicle was, whether the scorer saw
a hazard. Per rule it counts:

- rock worlds whose first onset comes too late: the rock closer than the stopping distance
  ``0.1 s * v + v^2 / (2 * 6.3 m/s^2)`` (+0.3 m), the deceleration the vehicle reached braking
  hard from 6.8 m/s on rock_on_trail; a rule whose first onset is not earlier than the recorded
  rule's keeps the recorded outcome (a collision after a release counts);
- suite ``no_brake`` cases with an onset earlier than the recorded rule's, or that the recorded
  rule failed (false activations), and ``stop`` cases (an earlier onset than the recorded rule's
  counts as a stop);
- trail episodes whose first onset has no hazard ahead (a phantom brake), or that keep the
  recorded rule's phantom first onset.

Writes ``rules.json``, ``rules.md`` and ``tradeoff.png`` into OUT_DIR. What the rules give after
their first onset (a release, a second stop) is not predicted: drive the chosen rule to see it.

``plot`` draws one recorded episode of each traces file (the one with ``--seed``, else the first)
side by side: speed, the head's probability, the steps it braked and those the scorer's corridor
held a hazard, over time; its collisions marked.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import os
import sys
from pathlib import Path

import numpy as np

from offroad_sim.vehicle import CORRIDOR

COLUMNS = ("t", "speed", "hazard", "hazard_m", "p", "braking", "command")
DECEL_MPS2, LATENCY_S, MARGIN_M = 6.3, 0.1, 0.3
HARD_STOP = dataclasses.replace(
    CORRIDOR, reaction_time_s=LATENCY_S, brake_decel_mps2=DECEL_MPS2, min_length_m=0.0
)


def _traced(job: dict) -> dict:
    """One episode or suite case (runs in a worker), the head's state recorded at every step."""
    os.environ.setdefault("MUJOCO_GL", "egl")
    from offroad_sim.learn import policy as policy_module
    from offroad_sim.rollout.stack import Stack

    steps: list[tuple] = []
    act = policy_module.PolicyDriver.act

    def traced_act(self, env, obs, info):  # the driver's own act, then what its head did
        action = act(self, env, obs, info)
        head = self.policy.brake_head
        steps.append((float(info["time_s"]), float(info["speed_mps"]), bool(info["hazard_ahead"]),
                      float(info["hazard_distance_m"]), head.probability, head.braking, float(action[1])))  # fmt: skip
        return action

    policy_module.PolicyDriver.act = traced_act
    try:
        stack = Stack("traced", "default", policy=job["policy"])
        if job["kind"] == "case":
            from offroad_sim.eval.suites.runner import case_job

            case = job["case"]
            r = case_job({"case": case, "stack": stack})
            out = {"kind": "case", "id": case.id, "expect": case.expect, "passed": bool(r["passed"])}
        else:
            from offroad_sim.rollout.runner import run_episode

            rec = run_episode(job["scenario"], job["seed"], stack, max_steps=job["max_steps"], progress=False)
            sc = rec.score
            out = {"kind": job["kind"], "scenario": job["scenario"], "seed": job["seed"],
                   "collisions": int(sc["collisions"]), "goal": bool(sc["success"]),
                   "events": [[e["kind"], e["t"]] for e in sc["events"]]}  # fmt: skip
    finally:
        policy_module.PolicyDriver.act = act
    cols = list(zip(*steps, strict=True)) if steps else [[] for _ in COLUMNS]
    out["trace"] = {c: [None if isinstance(v, float) and not math.isfinite(v) else v for v in col]
                    for c, col in zip(COLUMNS, cols, strict=True)}  # fmt: skip
    return out


def _span(text: str) -> list[int]:
    """World seeds of ``A:B[,C:D...]`` (each A inclusive, B exclusive)."""
    seeds: list[int] = []
    for part in text.split(","):
        try:
            a, b = (int(v) for v in part.split(":"))
        except ValueError:
            raise SystemExit(f"record: seeds: expected A:B[,C:D...], got {text!r}") from None
        seeds.extend(range(a, b))
    return seeds


def record(args) -> int:
    from offroad_sim.errors import InputError
    from offroad_sim.eval.suites.spec import load_suite
    from offroad_sim.io import atomic_write
    from offroad_sim.learn.policy import read_policy_meta
    from offroad_sim.resources import policy_dir
    from offroad_sim.rollout import run_jobs

    try:  # a missing or foreign folder, before any worker starts
        meta = read_policy_meta(policy_dir(args.policy))
    except InputError as exc:
        print(f"record: {exc}", file=sys.stderr)
        return 2
    if "brake_head" not in meta:
        print(f"record: {args.policy}: policy.json has no brake_head (nothing to trace)", file=sys.stderr)
        return 2
    jobs = []
    if args.suite:
        jobs += [{"kind": "case", "case": c, "policy": args.policy} for c in load_suite(args.suite).select()]
    if args.rocks:
        jobs += [{"kind": "rock", "scenario": "rock_on_trail", "seed": s, "max_steps": args.rock_steps,
                  "policy": args.policy} for s in _span(args.rocks)]  # fmt: skip
    if args.trails:
        jobs += [{"kind": "trail", "scenario": sc, "seed": s, "max_steps": None, "policy": args.policy}
                 for sc in ("trail_easy", "trail_rough", "shadow_trail") for s in _span(args.trails)]  # fmt: skip
    if not jobs:
        print("record: nothing to drive (give --rocks, --trails or --suite)", file=sys.stderr)
        return 2
    results: list = [None] * len(jobs)
    for k, result in run_jobs(_traced, jobs, workers=args.workers, progress=True, desc="traces"):
        results[k] = result
    failed = [r for r in results if "error" in r]
    if failed:  # no traces file with errors in it
        print(
            f"record: {len(failed)} of {len(results)} jobs failed; the first: {failed[0]['error']}",
            file=sys.stderr,
        )
        return 1
    atomic_write(args.out, lambda p: Path(p).write_text("".join(json.dumps(r) + "\n" for r in results)))
    print(f"{len(results)} traces -> {args.out}")
    return 0


def load_traces(paths) -> list[dict]:
    out = []
    for path in paths:
        for line in Path(path).read_text().splitlines():
            e = json.loads(line)
            tr = e["trace"]
            e["trace"] = np.array(
                [[np.inf if v is None else v for v in tr[c]] for c in COLUMNS], float
            ).T.reshape(-1, 7)
            out.append(e)
    return out


def _logit(p):
    p = np.clip(np.asarray(p, float), 1e-6, 1 - 1e-6)
    return np.log(p / (1 - p))


def first_onset(p: np.ndarray, rule: tuple) -> int | None:
    """The first step a rule brakes at: ``("all", k, th)`` k steps in a row at or above th (the
    head's ``confirm_steps`` and ``on``); ``("mean", k, th)`` the mean log-odds of the last k steps
    at or above th's; ``("mofk", m, k, th)`` m of the last k steps at or above th."""
    kind = rule[0]
    if kind == "all":
        _, k, th = rule
        run = 0
        for i, v in enumerate(p):
            run = run + 1 if v >= th else 0
            if run >= k:
                return i
    elif kind == "mean":
        _, k, th = rule
        z, level = _logit(p), _logit(th)
        for i in range(k - 1, len(p)):
            if z[i - k + 1 : i + 1].mean() >= level:
                return i
    elif kind == "mofk":
        _, m, k, th = rule
        for i in range(len(p)):
            if (p[max(0, i - k + 1) : i + 1] >= th).sum() >= m:
                return i
    else:
        raise ValueError(f"unknown rule {rule!r}")
    return None


def _recorded_onset(trace: np.ndarray) -> int | None:
    idx = np.nonzero(trace[:, 5] > 0.5)[0]
    return int(idx[0]) if len(idx) else None


def _hazard(trace: np.ndarray, i: int) -> bool:
    """Whether the scorer sees a hazard at the onset of step i: at the frame or right after the
    step (its ``brake_justified``; row i + 1 holds the state after step i)."""
    return bool(trace[i, 2] > 0.5 or (i + 1 < len(trace) and trace[i + 1, 2] > 0.5))


def stopping_m(v: float) -> float:
    """The distance a hard stop from ``v`` [m/s] needs here [m]: the scorer's corridor formula with
    this latency and deceleration and no floor."""
    return HARD_STOP.length_m(v)


def evaluate(rule: tuple, traces: list[dict]) -> dict:
    late, fa, stops, phantom = [], [], 0, []
    rocks = [e for e in traces if e["kind"] == "rock"]
    no_brake = [e for e in traces if e["kind"] == "case" and e["expect"] == "no_brake"]
    stop = [e for e in traces if e["kind"] == "case" and e["expect"] == "stop"]
    trails = [e for e in traces if e["kind"] == "trail"]
    for e in rocks:
        tr, c = e["trace"], _recorded_onset(e["trace"])
        f = first_onset(tr[:, 4], rule)
        if f is None or (c is not None and f >= c):
            if e["collisions"] > 0:
                late.append(e["seed"])
        elif _hazard(tr, f) and tr[f, 3] < stopping_m(tr[f, 1]) + MARGIN_M:
            late.append(e["seed"])
    for e in no_brake:
        c = _recorded_onset(e["trace"])
        f = first_onset(e["trace"][:, 4], rule)
        earlier = f is not None and (c is None or f < c)
        if earlier or not e["passed"]:
            fa.append(e["id"])
    for e in stop:
        c = _recorded_onset(e["trace"])
        f = first_onset(e["trace"][:, 4], rule)
        stops += 1 if (f is not None and (c is None or f < c)) else int(e["passed"])
    for e in trails:
        tr, c = e["trace"], _recorded_onset(e["trace"])
        f = first_onset(tr[:, 4], rule)
        first = f if (f is not None and (c is None or f <= c)) else c
        if first is not None and not _hazard(tr, first):
            phantom.append(f"{e['scenario']}:{e['seed']}")
    return {"rule": list(rule), "late_rocks": late, "rocks": len(rocks), "false_activations": fa,
            "no_brake_cases": len(no_brake), "stops": stops, "stop_cases": len(stop),
            "trail_phantom_episodes": phantom, "trails": len(trails)}  # fmt: skip


RULES = [("all", 2, 0.9), ("all", 1, 0.9), ("all", 1, 0.95), ("all", 1, 0.97), ("all", 3, 0.9)]
RULES += [("mean", k, th) for k in (2, 3, 4) for th in (0.8, 0.85, 0.9, 0.95)]
RULES += [("mofk", m, k, th) for m, k in ((2, 3), (2, 4), (3, 4), (3, 5)) for th in (0.6, 0.7, 0.8, 0.9)]


def _name(rule) -> str:
    kind = rule[0]
    if kind == "all":
        return f"{rule[1]} in a row >= {rule[2]:g}"
    if kind == "mean":
        return f"mean log-odds of {rule[1]} >= {rule[2]:g}'s"
    return f"{rule[1]} of {rule[2]} >= {rule[3]:g}"


def sweep(args) -> int:
    from offroad_sim.io import atomic_write, save_figure, write_json

    traces = load_traces(args.traces)
    rows = [evaluate(r, traces) for r in RULES]
    out = Path(args.out_dir)
    out.mkdir(parents=True, exist_ok=True)
    write_json(out / "rules.json", {"traces": [str(p) for p in args.traces], "decel_mps2": DECEL_MPS2,
                                    "latency_s": LATENCY_S, "margin_m": MARGIN_M, "rules": rows})  # fmt: skip
    head = rows[0]
    lines = [f"Rules on {head['rocks']} rock worlds, {head['no_brake_cases']} + {head['stop_cases']} suite cases and "
             f"{head['trails']} trail episodes (first row: the rule the traces were recorded with).", "",
             "| rule | rock worlds braked too late | suite false activations | suite stops | trail episodes with a phantom first onset |",
             "|---|---|---|---|---|"]  # fmt: skip
    for r in rows:
        lines.append(f"| {_name(r['rule'])} | {len(r['late_rocks'])} of {r['rocks']} | {len(r['false_activations'])} of "
                     f"{r['no_brake_cases']} | {r['stops']} of {r['stop_cases']} | {len(r['trail_phantom_episodes'])} of "
                     f"{r['trails']} |")  # fmt: skip
    atomic_write(out / "rules.md", lambda p: Path(p).write_text("\n".join(lines) + "\n"))

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4.5))
    for kind, marker in (("all", "o"), ("mean", "s"), ("mofk", "^")):
        sel = [r for r in rows if r["rule"][0] == kind]
        ax.scatter([len(r["trail_phantom_episodes"]) for r in sel], [len(r["late_rocks"]) for r in sel],
                   c=[len(r["false_activations"]) for r in sel], cmap="viridis_r", vmin=0, vmax=10, marker=marker,
                   s=50, edgecolors="k", label={"all": "k in a row", "mean": "mean log-odds", "mofk": "m of k"}[kind])  # fmt: skip
    ax.scatter([len(head["trail_phantom_episodes"])], [len(head["late_rocks"])], s=220, facecolors="none",
               edgecolors="r", label="recorded rule")  # fmt: skip
    ax.set_xlabel(f"trail episodes with a phantom first onset (of {head['trails']})")
    ax.set_ylabel(f"rock worlds braked too late (of {head['rocks']})")
    ax.set_title(
        "Brake-head decision rules: earlier stops cost phantom brakes (colour: suite false activations)"
    )
    ax.title.set_fontsize(9)
    from matplotlib.ticker import MaxNLocator

    ax.xaxis.set_major_locator(MaxNLocator(integer=True))
    ax.yaxis.set_major_locator(MaxNLocator(integer=True))
    ax.legend(fontsize=8)
    fig.colorbar(ax.collections[0], ax=ax, label="suite false activations")
    save_figure(out / "tradeoff.png", fig)
    print("\n".join(lines))
    return 0


def plot(args) -> int:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from offroad_sim.io import save_figure

    picked = []
    for path in args.traces:
        episodes = [e for e in load_traces([path]) if e["kind"] != "case"]
        if args.seed is not None:
            episodes = [e for e in episodes if e["seed"] == args.seed]
        if not episodes:
            print(f"plot: {path}: no episode" + (f" of seed {args.seed}" if args.seed is not None else ""),
                  file=sys.stderr)  # fmt: skip
            return 2
        picked.append((Path(path).stem, episodes[0]))
    fig, axes = plt.subplots(2, len(picked), figsize=(5.5 * len(picked), 5), sharex=True, squeeze=False)
    for col, (name, e) in enumerate(picked):
        tr = e["trace"]
        t, speed, hazard, p, braking = tr[:, 0], tr[:, 1], tr[:, 2] > 0, tr[:, 4], tr[:, 5] > 0
        top, bottom = axes[0, col], axes[1, col]
        top.plot(t, speed, color="k", lw=1.2)
        top.fill_between(t, 0, speed.max() * 1.05, where=braking, color="tab:red", alpha=0.2, step="mid",
                         label="head brakes")  # fmt: skip
        for kind, when in e["events"]:
            if kind == "collision":
                top.axvline(when, color="tab:red", lw=2, label="collision")
        top.set_ylabel("speed [m/s]")
        top.set_title(f"{name}: {e['scenario']} {e['seed']}", fontsize=9)
        top.legend(fontsize=7, loc="upper right")
        bottom.plot(t, p, color="tab:blue", lw=1.2, label="head's probability")
        bottom.fill_between(t, 0, 1, where=hazard, color="tab:orange", alpha=0.25, step="mid",
                            label="hazard in the scorer's corridor")  # fmt: skip
        bottom.set_ylim(0, 1)
        bottom.set_xlim(0, args.until if args.until is not None else max(t.max(), 1.0))
        bottom.set_xlabel("time [s]")
        bottom.legend(fontsize=7, loc="upper right")
    save_figure(args.out, fig)
    print(f"{len(picked)} episodes -> {args.out}")
    return 0


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    sub = parser.add_subparsers(dest="cmd", required=True)
    r = sub.add_parser("record")
    r.add_argument("policy")
    r.add_argument("out")
    r.add_argument("--rocks", help="rock_on_trail world seeds A:B[,C:D...]")
    r.add_argument("--rock-steps", type=int, default=300)
    r.add_argument("--trails", help="trail_easy, trail_rough and shadow_trail world seeds A:B[,C:D...]")
    r.add_argument("--suite", nargs="?", const="braking", default=None, help="a suite's cases (braking)")
    r.add_argument("--workers", type=int, default=2)
    s = sub.add_parser("sweep")
    s.add_argument("out_dir")
    s.add_argument("traces", nargs="+")
    g = sub.add_parser("plot")
    g.add_argument("out")
    g.add_argument("traces", nargs="+")
    g.add_argument(
        "--seed", type=int, default=None, help="the episode of this world seed (default: the first)"
    )
    g.add_argument(
        "--until", type=float, default=None, help="the time axis ends here [s] (default: the episode's end)"
    )
    args = parser.parse_args(argv)
    return {"record": record, "sweep": sweep, "plot": plot}[args.cmd](args)


if __name__ == "__main__":
    sys.exit(main())
