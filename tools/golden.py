"""Golden outputs of a tree, to show that a refactor changed nothing.

    python tools/golden.py record OUT [--only frames,drive,campaign,suite,policy] [--rig ideal]
    python tools/golden.py compare A B

``record`` drives only public entry points (``gymnasium.make`` and the ``offroad-sim`` command line),
so the same script runs on the tree before and after a change of module layout:

- ``frames``: 120 arrays, RGB, labels and exact depth [m] of 40 frames (5 scenarios x 2 seeds x 4
  frames a drive, every other control step of a fixed command), in ``frames.npz``;
- ``drive``: ``score.json`` of four ``offroad-sim drive`` runs (oracle and shipped model, a policy
  with the shield);
- ``campaign``: a 12-episode campaign (3 stacks x 2 scenarios x 2 seeds), ``episodes.parquet`` and
  ``events.parquet``;
- ``suite``: the braking suite's ``results.json`` on the shipped model;
- ``policy``: a ``train-policy`` smoke run's evaluations (after behaviour cloning, periodic, final).

``--rig NAME`` gives every drive, campaign stack and suite run that rig (``--rig ideal`` on a tree
whose default rig is another one, to show that exact sensing changed nothing).

``compare`` checks every array bit for bit and every row and field of A for equality in B, leaving
out only what measures time (wall clock, CPU seconds, dates) and the output folder's own path; it
prints each difference and exits 1 if there is one. Fields that only B has are listed as new.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")

import numpy as np  # noqa: E402

PARTS = ("frames", "drive", "campaign", "suite", "policy")
SCENARIOS = ("trail_easy", "trail_rough", "shadow_trail", "rock_on_trail", "trail_long")
# Keys whose values are timings or the folder a run was written to, never behaviour.
VOLATILE = {"wall_s", "cpu_s", "timing", "files", "out", "date", "started", "finished", "created",
            "time_wall_s", "wall_time_s", "elapsed_s", "source", "command", "run_dir", "baseline"}  # fmt: skip

CAMPAIGN = """campaign: golden
scenarios: [trail_easy, rock_on_trail]
seeds: "0:2"
max_steps: 160
stacks:
  - {name: pilot_oracle, perception: oracle}
  - {name: pilot_default, perception: default}
  - {name: policy_shield, perception: default, policy: default, shield: true}
"""


RIG: list[str] = []  # ["--rig", NAME] with record --rig


def cli(*args: str) -> None:
    cmd = [sys.executable, "-m", "offroad_sim.cli", *args]
    print("$ offroad-sim", " ".join(args), flush=True)
    done = subprocess.run(cmd, env={**os.environ, "MUJOCO_GL": "egl"})
    if done.returncode not in (0, 1):  # regress exits 1 when a case fails, which is a result
        raise SystemExit(f"{' '.join(cmd)} exited {done.returncode}")


def record_frames(out: Path) -> None:
    import gymnasium as gym

    import offroad_sim

    arrays = {}
    for scenario in SCENARIOS:
        for seed in (0, 7):
            env = gym.make(
                offroad_sim.ENV_ID, scenario=scenario, obs_type="dict", camera_width=96, camera_height=72
            )
            env.reset(seed=seed)
            for step in range(8):
                env.step(np.array([0.15 * np.sin(step), 0.6], np.float32))
                if step % 2:
                    f = env.unwrapped.frame
                    name = f"{scenario}_{seed}_{step}"
                    arrays[f"{name}_rgb"] = f.rgb
                    arrays[f"{name}_labels"] = f.labels
                    arrays[f"{name}_depth"] = f.depth
            env.close()
    np.savez_compressed(out / "frames.npz", **arrays)
    print(f"frames: {len(arrays)} arrays")


def record_drive(out: Path) -> None:
    runs = {
        "oracle_easy": ["--scenario", "trail_easy", "--seed", "0", "--perception", "oracle"],
        "default_rock": ["--scenario", "rock_on_trail", "--seed", "3", "--perception", "default"],
        "default_shadow": ["--scenario", "shadow_trail", "--seed", "1", "--perception", "default",
                           "--max-steps", "200"],
        "policy_shield": ["--scenario", "rock_on_trail", "--seed", "2", "--perception", "default", "--policy",
                          "default", "--shield", "--max-steps", "200"],
    }  # fmt: skip
    for name, args in runs.items():
        cli("drive", *args, *RIG, "--no-video", "--out", str(out / "drive" / name))


def record_campaign(out: Path) -> None:
    spec = out / "campaign.yaml"
    spec.write_text(CAMPAIGN if not RIG else CAMPAIGN.replace("}\n", f", rig: {RIG[1]}}}\n"))
    cli("evaluate", "--campaign", str(spec), "--out", str(out / "campaign"), "--workers", "2")


def record_suite(out: Path) -> None:
    cli(
        "regress",
        "--suite",
        "braking",
        "--perception",
        "default",
        "--workers",
        "2",
        "--out",
        str(out / "suite"),
        *RIG,
    )


def record_policy(out: Path) -> None:
    cli("train-policy", "--perception", "oracle", "--scenarios", "trail_easy", "--seeds", "0:4",
        "--eval-seeds", "10:12", "--bc-episodes", "2", "--bc-epochs", "1", "--timesteps", "256", "--n-envs", "1",
        "--eval-every", "128", "--checkpoint-every", "128", "--size-px", "16", "--workers", "1",
        "--out", str(out / "policy"))  # fmt: skip


def record(out: Path, parts: list[str]) -> None:
    out.mkdir(parents=True, exist_ok=True)
    for part in parts:
        globals()[f"record_{part}"](out)


def _strip(doc):
    if isinstance(doc, dict):
        return {k: _strip(v) for k, v in doc.items() if k not in VOLATILE}
    if isinstance(doc, list):
        return [_strip(v) for v in doc]
    return doc


NEW: set[str] = set()  # fields only B has (reported, not differences)


def _diff(a, b, where: str, out: list[str]) -> None:
    if isinstance(a, dict) and isinstance(b, dict):
        for k in sorted(set(a) | set(b)):
            if k not in b:
                out.append(f"{where}.{k}: only in A")
            elif k not in a:
                NEW.add(k)  # a field B adds is not a change of what A had
            else:
                _diff(a[k], b[k], f"{where}.{k}", out)
    elif isinstance(a, list) and isinstance(b, list) and len(a) == len(b):
        for i, (x, y) in enumerate(zip(a, b, strict=True)):
            _diff(x, y, f"{where}[{i}]", out)
    elif a != b and not (isinstance(a, float) and isinstance(b, float) and np.isnan(a) and np.isnan(b)):
        out.append(f"{where}: {a!r} != {b!r}")


def _json(path: Path):
    return _strip(json.loads(path.read_text()))


def _jsonl(path: Path):
    return [_strip(json.loads(line)) for line in path.read_text().splitlines()] if path.exists() else []


def _table(path: Path) -> list[dict]:
    import pyarrow.parquet as pq

    rows = pq.read_table(path).to_pylist()
    return [_strip({k: v for k, v in r.items() if not k.endswith("_s") or k in ("time_s",)}) for r in rows]


def compare(a: Path, b: Path, parts: list[str]) -> int:
    diffs: list[str] = []
    checked = []
    if "frames" in parts:
        fa, fb = np.load(a / "frames.npz"), np.load(b / "frames.npz")
        if set(fa.files) != set(fb.files):
            diffs.append(f"frames: array names differ ({sorted(set(fa.files) ^ set(fb.files))[:5]})")
        for name in sorted(set(fa.files) & set(fb.files)):
            if fa[name].shape != fb[name].shape or fa[name].dtype != fb[name].dtype:
                diffs.append(f"frames/{name}: shape or dtype differs")
            elif not np.array_equal(fa[name], fb[name], equal_nan=fa[name].dtype.kind == "f"):
                diffs.append(f"frames/{name}: {int(np.sum(fa[name] != fb[name]))} values differ")
        checked.append(f"{len(fa.files)} frame arrays")
    for score in sorted((a / "drive").glob("*/score.json")) if "drive" in parts else []:
        rel = score.relative_to(a)
        _diff(_json(score), _json(b / rel), str(rel), diffs)
        checked.append(str(rel))
    for name in ("episodes.parquet", "events.parquet") if "campaign" in parts else ():
        if True:
            ra, rb = _table(a / "campaign" / name), _table(b / "campaign" / name)
            if len(ra) != len(rb):
                diffs.append(f"campaign/{name}: {len(ra)} rows != {len(rb)}")
            key = ("stack_key", "scenario", "seed", "t")
            ra, rb = (sorted(r, key=lambda x: tuple(str(x.get(k)) for k in key)) for r in (ra, rb))
            for i, (x, y) in enumerate(zip(ra, rb, strict=False)):
                _diff(x, y, f"campaign/{name}[{i}]", diffs)
            checked.append(f"campaign/{name} ({len(ra)} rows)")
    if "suite" in parts:
        _diff(_json(a / "suite" / "results.json"), _json(b / "suite" / "results.json"), "suite", diffs)
        checked.append("suite/results.json")
    if "policy" in parts:
        sa, sb = _json(a / "policy" / "train_state.json"), _json(b / "policy" / "train_state.json")
        for key in ("bc", "final", "best", "env_steps", "demo_steps"):
            _diff(sa.get(key), sb.get(key), f"policy/train_state.{key}", diffs)
        _diff(
            _jsonl(a / "policy" / "evals.jsonl"), _jsonl(b / "policy" / "evals.jsonl"), "policy/evals", diffs
        )
        checked.append("policy evaluations")
    print("checked: " + ", ".join(checked))
    if NEW:
        print("fields only in B (new, not compared): " + ", ".join(sorted(NEW)))
    for d in diffs:
        print("DIFF", d)
    print(f"{len(diffs)} differences")
    return 1 if diffs or not checked else 0


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    sub = parser.add_subparsers(dest="cmd", required=True)
    p = sub.add_parser("record")
    p.add_argument("out", type=Path)
    p.add_argument("--only", default=",".join(PARTS), help="comma-separated parts: " + ", ".join(PARTS))
    p.add_argument("--rig", default=None, help="the rig of every drive, campaign stack and suite run")
    p = sub.add_parser("compare")
    p.add_argument("a", type=Path)
    p.add_argument("b", type=Path)
    p.add_argument("--only", default=",".join(PARTS), help="comma-separated parts: " + ", ".join(PARTS))
    args = parser.parse_args()
    parts = [p for p in args.only.split(",") if p]
    bad = sorted(set(parts) - set(PARTS))
    if bad:
        parser.error(f"--only: unknown parts {bad}; allowed: {', '.join(PARTS)}")
    if args.cmd == "record":
        if args.rig:
            RIG[:] = ["--rig", args.rig]
        record(args.out, parts)
        return 0
    return compare(args.a, args.b, parts)


if __name__ == "__main__":
    sys.exit(main())
