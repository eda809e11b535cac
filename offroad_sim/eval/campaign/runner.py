"""Runs a campaign into a run folder: one Parquet shard per finished episode, resumable.

``RUN_DIR/campaign.json``: the parsed campaign. ``RUN_DIR/shards/<id>.parquet`` and
``<id>.events.parquet``: one episode's row and its events, written atomically by the main process
as each episode finishes. A run killed at any moment (even ``kill -9``) therefore loses at most the
episodes in flight. ``RUN_DIR/episodes.parquet`` and ``events.parquet`` are the consolidated
tables, rewritten atomically at the end of every run. ``--resume`` skips every episode whose shard
is there, keyed by stack name, stack settings (``stack_key``), scenario and seed.
"""

from __future__ import annotations

import hashlib
import json
import time
from dataclasses import asdict
from pathlib import Path
from typing import Any

import numpy as np

from offroad_sim import __version__
from offroad_sim.errors import InputError
from offroad_sim.eval.campaign.spec import CampaignSpec
from offroad_sim.io import atomic_write, is_temporary, library_versions, write_json
from offroad_sim.rollout import Stack, run_episode, run_jobs

# Episode table columns and their Arrow types (scores as the TraversalScore wrapper gives them).
EPISODE_COLUMNS = {
    "episode_id": "string",
    "campaign": "string",
    "stack": "string",
    "stack_key": "string",
    "scenario": "string",
    "seed": "int64",
    "perception": "string",
    "policy": "string",  # a policy folder or default; null for the pilot
    "shield": "bool",
    "hazard_memory_frames": "int64",
    "hazard_min_confidence": "float64",
    "camera_px": "int64",
    "rig": "string",  # the sensor rig's name (null in runs before rigs: the ideal one)
    "world_fingerprint": "string",
    "package_version": "string",
    "libraries": "string",  # JSON: the versions of Python and the measuring libraries (io.library_versions; null in older runs)
    "success": "bool",
    "truncated": "bool",
    "termination": "string",
    "route_completion": "float64",
    "distance_m": "float64",
    "time_s": "float64",
    "steps": "int64",
    "phantom_brakes": "int64",
    "phantom_brakes_per_km": "float64",
    "phantom_brake_causes": "string",  # JSON object cause -> count
    "justified_brakes": "int64",
    "brake_bursts": "int64",  # onsets within 1 s of the previous braking's end (null in older runs)
    "collisions": "int64",
    "missed_hazards": "int64",
    "shield_brakes": "int64",
    "mean_speed_mps": "float64",
    "driving_score": "float64",
    "wall_s": "float64",
    "error": "string",
    "trajectory_x": "list<float32>",  # the driven path [m], every TRAJECTORY_STEP-th step and the last
    "trajectory_y": "list<float32>",
}
TRAJECTORY_STEP = 5
EVENT_COLUMNS = {
    "episode_id": "string",
    "stack": "string",
    "scenario": "string",
    "seed": "int64",
    "kind": "string",
    "t": "float64",
    "x": "float64",
    "y": "float64",
    "speed_mps": "float64",
    "cause": "string",
    "what": "string",
    "burst": "bool",
}
# Score fields that are driving results (compared across workers and backends; wall time and the
# library versions of the machine that drove it are not).
RESULT_COLUMNS = tuple(c for c in EPISODE_COLUMNS if c not in ("wall_s", "libraries"))


def _arrow_type(kind: str):
    import pyarrow as pa

    return pa.list_(pa.float32()) if kind == "list<float32>" else pa.type_for_alias(kind)


def episode_id(stack: Stack, scenario: str, seed: int) -> str:
    """Stable id of one episode of a stack: a hash of the stack's name and settings, scenario, seed."""
    text = f"{stack.name}|{stack.key}|{scenario}|{seed}"
    return hashlib.sha256(text.encode()).hexdigest()[:20]


def drive_job(job: dict[str, Any]) -> dict[str, Any]:
    """One episode (runs in a worker): the stack's pilot through the episode runner."""
    stack: Stack = job["stack"]
    t0 = time.perf_counter()
    rec = run_episode(job["scenario"], job["seed"], stack, max_steps=job["max_steps"], progress=False)
    path = rec.trajectory[
        np.r_[np.arange(0, len(rec.trajectory) - 1, TRAJECTORY_STEP), len(rec.trajectory) - 1]
    ]
    return {"score": rec.score, "steps": rec.steps, "events": rec.events, "wall_s": time.perf_counter() - t0,
            "package_version": __version__, "libraries": library_versions(), "trajectory": path.astype(np.float32).tolist()}  # fmt: skip


def _row(spec: CampaignSpec, job: dict[str, Any], result: dict[str, Any]) -> dict[str, Any]:
    stack: Stack = job["stack"]
    row: dict[str, Any] = dict.fromkeys(EPISODE_COLUMNS)
    row.update(
        episode_id=episode_id(stack, job["scenario"], job["seed"]),
        campaign=spec.name,
        stack=stack.name,
        stack_key=stack.key,
        scenario=job["scenario"],
        seed=int(job["seed"]),
        perception=stack.perception,
        policy=stack.policy,
        shield=stack.shield,
        camera_px=stack.camera_px,
        rig=stack.sensor_rig().name,
        error=result.get("error"),
    )
    if row["error"] is None:
        score = result["score"]
        for key in EPISODE_COLUMNS:
            if key in score and key not in ("phantom_brake_causes", "seed", "scenario", "perception"):
                row[key] = score[key]
        row["phantom_brake_causes"] = json.dumps(score.get("phantom_brake_causes", {}), sort_keys=True)
        row.update(steps=result["steps"], wall_s=result["wall_s"], package_version=result["package_version"],
                   libraries=json.dumps(result["libraries"], sort_keys=True))  # fmt: skip
        row["trajectory_x"] = [p[0] for p in result["trajectory"]]
        row["trajectory_y"] = [p[1] for p in result["trajectory"]]
    return row


def _tables(rows: list[dict[str, Any]], events: list[dict[str, Any]]):
    import pyarrow as pa

    def table(records, columns):
        schema = pa.schema([(name, _arrow_type(kind)) for name, kind in columns.items()])
        return pa.Table.from_pylist([{c: r.get(c) for c in columns} for r in records], schema=schema)

    return table(rows, EPISODE_COLUMNS), table(events, EVENT_COLUMNS)


def _write_parquet(path: Path, table) -> None:
    import pyarrow.parquet as pq

    atomic_write(path, lambda p: pq.write_table(table, p))


def _events(row: dict[str, Any], result: dict[str, Any]) -> list[dict[str, Any]]:
    out = []
    for ev in result.get("events", []) if row["error"] is None else []:
        out.append({**{k: ev.get(k) for k in EVENT_COLUMNS}, "episode_id": row["episode_id"], "stack": row["stack"],
                    "scenario": row["scenario"], "seed": row["seed"]})  # fmt: skip
    return out


def _shard_files(shards: Path) -> list[Path]:
    """The finished shard files of a run (sorted): not the hidden temporaries of writes under way
    or killed (see ``io.temp_sibling``)."""
    if not shards.is_dir():
        return []
    return sorted(p for p in shards.glob("*.parquet") if not is_temporary(p))


def read_run(run_dir: str | Path):
    """The run's episodes and events as pyarrow tables (the consolidated files, else the shards).

    Raises:
        InputError: a folder that holds no campaign run.
    """
    import pyarrow as pa
    import pyarrow.parquet as pq

    run_dir = Path(run_dir)
    if (run_dir / "episodes.parquet").is_file():
        return pq.read_table(run_dir / "episodes.parquet"), pq.read_table(run_dir / "events.parquet")
    shards = _shard_files(run_dir / "shards")
    episodes = [pq.read_table(p) for p in shards if not p.name.endswith(".events.parquet")]
    if not episodes:
        raise InputError(f"{run_dir}: no campaign run here (no episodes.parquet, no shards/)")
    events = [pq.read_table(p) for p in shards if p.name.endswith(".events.parquet")]
    return pa.concat_tables(episodes), pa.concat_tables(events) if events else _tables([], [])[1]


def run_campaign_dir(
    spec: CampaignSpec,
    run_dir: str | Path,
    *,
    workers: int = 1,
    backend: str = "local",
    ray_address: str | None = None,
    resume: bool = False,
    progress: bool = True,
) -> dict[str, Any]:
    """Drives every episode of ``spec`` not yet in ``run_dir`` and consolidates the tables.

    Returns ``{"run_dir", "episodes", "ran", "skipped", "errors"}``.

    Raises:
        InputError: ``run_dir`` holds a run and ``resume`` is off, or it holds a different campaign.
    """
    import pyarrow.parquet as pq

    run_dir = Path(run_dir)
    shards = run_dir / "shards"
    described = {"campaign": spec.name, "source": spec.source, "scenarios": list(spec.scenarios),
                 "seeds": [spec.seeds[0], spec.seeds[-1] + 1], "max_steps": spec.max_steps,
                 "stacks": [{**asdict(s), "key": s.key} for s in spec.stacks]}  # fmt: skip
    if shards.is_dir() and any(shards.iterdir()) and not resume:
        raise InputError(f"--out: {run_dir} already holds a run; pass --resume to finish it, or a new folder")
    if resume and (run_dir / "campaign.json").is_file():
        before = json.loads((run_dir / "campaign.json").read_text())
        if before.get("campaign") != spec.name:
            raise InputError(
                f"--resume: {run_dir} holds campaign {before.get('campaign')!r}, not {spec.name!r}"
            )
    shards.mkdir(parents=True, exist_ok=True)
    for stale in (p for p in shards.iterdir() if is_temporary(p)):  # writes a kill interrupted
        stale.unlink(missing_ok=True)
    write_json(run_dir / "campaign.json", described)

    jobs = spec.jobs()
    ids = [episode_id(j["stack"], j["scenario"], j["seed"]) for j in jobs]
    done = {
        p.name.removesuffix(".parquet")
        for p in _shard_files(shards)
        if not p.name.endswith(".events.parquet")
    }
    todo = [i for i, eid in enumerate(ids) if eid not in done]
    errors = 0
    for k, result in run_jobs(drive_job, [jobs[i] for i in todo], workers=workers, backend=backend,
                              ray_address=ray_address, progress=progress, desc=f"campaign {spec.name}"):  # fmt: skip
        job = jobs[todo[k]]
        row = _row(spec, job, result)
        errors += row["error"] is not None
        episodes, events = _tables([row], _events(row, result))
        _write_parquet(shards / f"{row['episode_id']}.events.parquet", events)
        _write_parquet(shards / f"{row['episode_id']}.parquet", episodes)  # last: marks the episode done

    # Consolidate: the spec's episodes in the spec's order (stacks, scenarios, seeds).
    order = {eid: n for n, eid in enumerate(ids)}
    rows, events = [], []
    for eid in ids:
        path = shards / f"{eid}.parquet"
        if path.is_file():
            rows.extend(pq.read_table(path).to_pylist())
            ev = shards / f"{eid}.events.parquet"
            if ev.is_file():
                events.extend(pq.read_table(ev).to_pylist())
    rows.sort(key=lambda r: order[r["episode_id"]])
    episodes_table, events_table = _tables(rows, events)
    _write_parquet(run_dir / "events.parquet", events_table)
    _write_parquet(run_dir / "episodes.parquet", episodes_table)
    return {
        "run_dir": str(run_dir),
        "episodes": len(rows),
        "ran": len(todo),
        "skipped": len(jobs) - len(todo),
        "errors": int(sum(r["error"] is not None for r in rows)),
        "errors_this_run": errors,
        "distance_km": float(np.nansum([r["distance_m"] or 0.0 for r in rows]) / 1000.0),
    }
