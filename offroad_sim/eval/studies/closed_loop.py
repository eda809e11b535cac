"""``offroad-sim study closed-loop``: which offline segmentation metric predicts closed-loop driving?

For every checkpoint (a list, or every epoch of a ``train-seg --keep-epochs`` run):

1. offline: ``eval-seg`` on a data split: mIoU, per-class IoU, pixel accuracy, ECE, and the median
   share of path pixels above 99.7 % softmax confidence (the augmentation paper's measure);
2. closed loop: a campaign, one stack per checkpoint (the default pilot), on the same scenarios
   and world seeds for all: phantom brakes per km, collisions per km and goal rate.

Then, for every pair (offline metric, closed-loop metric): Spearman's rank correlation over the
checkpoints, with a hierarchical bootstrap 95 % interval (resample the checkpoints, and within each
the episodes) and scipy's p-value. ``OUT/study.json`` holds every number, ``OUT/study.md`` the
tables, ``OUT/*.png`` the scatter plots and the correlations. The offline scores
(``OUT/offline/<name>/metrics.json``) and the campaign run (``OUT/campaign``) are kept, so a rerun
with more checkpoints or seeds only does the new work.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from offroad_sim.errors import InputError
from offroad_sim.io import atomic_write, save_figure, write_json

CLOSED_LOOP_METRICS = ("phantom_brakes_per_km", "collisions_per_km", "goal_rate")
BOOTSTRAP_REPS = 2000


def checkpoints_of(items: list[str], train_runs: list[str]) -> list[tuple[str, str]]:
    """(name, source) of each segmenter compared: ``default``, checkpoint folders, model files
    (``.onnx``, TorchScript) and ``package.module:factory`` entry points, then every
    ``epochs/epoch_*`` of the training runs, in order.

    Raises:
        InputError: a folder without ``model.json``, a run without kept epochs, fewer than 3 in all,
            or a name used twice.
    """
    from offroad_sim.perception.runtime.resolve import perception_kind

    out: list[tuple[str, str]] = []
    for item in items:
        if item == "default":
            out.append(("default", "default"))
            continue
        kind = perception_kind(item)  # an InputError names a bad value
        if kind == "checkpoint" and not (Path(item) / "model.json").is_file():
            raise InputError(f"--checkpoints: {item} is not a checkpoint folder (no model.json)")
        if kind == "entry_point":
            name = item.partition(":")[2]  # package.module:factory -> factory
        else:
            name = Path(item).stem if kind == "file" else Path(item).name
        out.append((name, str(item)))
    for run in train_runs:
        epochs = sorted((Path(run) / "epochs").glob("epoch_*"))
        if not epochs:
            raise InputError(
                f"--train-run: {run} has no epochs/epoch_*/ (train it with train-seg --keep-epochs)"
            )
        out.extend((f"{Path(run).name}/{e.name}", str(e)) for e in epochs)
    names = [n for n, _ in out]
    dup = next((n for n in names if names.count(n) > 1), None)
    if dup:
        raise InputError(f"--checkpoints: the name {dup!r} is used twice")
    if len(out) < 3:
        raise InputError(
            f"--checkpoints/--train-run: a rank correlation needs at least 3 checkpoints, got {len(out)}"
        )
    return out


def _offline_job(job: dict[str, Any]) -> dict[str, Any]:
    from offroad_sim.perception.metrics.evaluate import evaluate_perception, evaluate_segmenter
    from offroad_sim.perception.runtime.resolve import perception_kind

    if perception_kind(job["path"]) in ("default", "checkpoint"):
        m = evaluate_segmenter(job["path"], job["data"], job["out"], split=job["split"], progress=False)
    else:  # a model file or an entry point: scored through its Segmentation (no temperature fit)
        m = evaluate_perception(job["path"], job["data"], job["out"], split=job["split"], progress=False)
    return {"metrics_file": str(Path(job["out"]) / "metrics.json"), "miou": m["miou"]}


def offline_metrics(metrics: dict[str, Any]) -> dict[str, float]:
    """The offline numbers of one ``metrics.json``: mIoU, pixel accuracy, ECE, path confidence
    median, and ``iou_<class>`` per class (nan where a class is absent)."""
    out = {
        "miou": metrics["miou"],
        "pixel_accuracy": metrics["pixel_accuracy"],
        "ece": metrics["ece"],
        "path_confidence_above_99_7": metrics["path_confidence_above_99_7"]["median"],
    }
    for name, scores in metrics["per_class"].items():
        out[f"iou_{name}"] = scores["iou"]
    return {k: math.nan if v is None else float(v) for k, v in out.items()}


def _closed_loop(rows: list[dict[str, Any]]) -> dict[str, float]:
    km = sum(r["distance_m"] for r in rows) / 1000.0
    return {
        "phantom_brakes_per_km": sum(r["phantom_brakes"] for r in rows) / km if km > 0 else math.nan,
        "collisions_per_km": sum(r["collisions"] for r in rows) / km if km > 0 else math.nan,
        "goal_rate": sum(bool(r["success"]) for r in rows) / len(rows) if rows else math.nan,
    }


def _spearman(x: np.ndarray, y: np.ndarray) -> float:
    from scipy.stats import spearmanr

    ok = np.isfinite(x) & np.isfinite(y)
    if ok.sum() < 3 or np.ptp(x[ok]) == 0 or np.ptp(y[ok]) == 0:
        return math.nan
    return float(spearmanr(x[ok], y[ok]).statistic)


def correlations(
    offline: dict[str, dict[str, float]],
    episodes: dict[str, list[dict[str, Any]]],
    reps: int = BOOTSTRAP_REPS,
    seed: int = 0,
) -> dict[str, dict[str, dict[str, float]]]:
    """Spearman's rho of every offline metric against every closed-loop metric over the checkpoints,
    with scipy's p-value and a hierarchical bootstrap 95 % interval (checkpoints resampled, and
    each one's episodes); ``{closed_metric: {offline_metric: {rho, lo, hi, p_value, defined_share}}}``."""
    from scipy.stats import spearmanr

    names = list(offline)
    rng = np.random.default_rng(seed)
    closed = {n: _closed_loop(episodes[n]) for n in names}
    off_keys = sorted({k for m in offline.values() for k in m})
    off = {k: np.array([offline[n].get(k, math.nan) for n in names]) for k in off_keys}
    boot_closed = np.full((reps, len(names), len(CLOSED_LOOP_METRICS)), math.nan)
    picks = rng.integers(0, len(names), size=(reps, len(names)))
    for b in range(reps):
        for j, i in enumerate(picks[b]):
            rows = episodes[names[i]]
            sample = [rows[k] for k in rng.integers(0, len(rows), len(rows))] if rows else []
            boot_closed[b, j] = list(_closed_loop(sample).values())
    out: dict[str, dict[str, dict[str, float]]] = {}
    for c, cname in enumerate(CLOSED_LOOP_METRICS):
        y = np.array([closed[n][cname] for n in names])
        out[cname] = {}
        for key in off_keys:
            x = off[key]
            rho = _spearman(x, y)
            p = math.nan
            if math.isfinite(rho):
                ok = np.isfinite(x) & np.isfinite(y)
                p = float(spearmanr(x[ok], y[ok]).pvalue)
            boots = np.array([_spearman(x[picks[b]], boot_closed[b, :, c]) for b in range(reps)])
            finite = boots[np.isfinite(boots)]
            lo, hi = np.percentile(finite, [2.5, 97.5]) if len(finite) else (math.nan, math.nan)
            out[cname][key] = {"rho": rho, "lo": float(lo), "hi": float(hi), "p_value": p,
                               "defined_share": len(finite) / reps}  # fmt: skip
    return out


def _plots(out: Path, table: list[dict[str, Any]], corr: dict, offline_keys: list[str]) -> list[str]:
    import matplotlib.pyplot as plt

    from offroad_sim.viz import plots  # noqa: F401  (sets the Agg backend)

    shown = ["miou", "ece", "path_confidence_above_99_7", "iou_obstacle"]
    shown = [k for k in shown if k in offline_keys]
    fig, axes = plt.subplots(
        len(CLOSED_LOOP_METRICS), len(shown), figsize=(3.3 * len(shown), 8.2), squeeze=False
    )
    for r, cname in enumerate(CLOSED_LOOP_METRICS):
        for c, key in enumerate(shown):
            ax = axes[r, c]
            x = [row["offline"][key] for row in table]
            y = [row["closed_loop"][cname]["value"] for row in table]
            lo = [row["closed_loop"][cname]["lo"] for row in table]
            hi = [row["closed_loop"][cname]["hi"] for row in table]
            ax.errorbar(
                x, y, yerr=[np.subtract(y, lo), np.subtract(hi, y)], fmt="o", ms=4, capsize=2, alpha=0.8
            )
            for row, xi, yi in zip(table, x, y, strict=True):
                ax.annotate(
                    row["name"].split("/")[-1].replace("epoch_", "e"), (xi, yi), fontsize=6, alpha=0.7
                )
            k = corr[cname][key]
            ax.set_title(f"rho {k['rho']:+.2f} [{k['lo']:+.2f}, {k['hi']:+.2f}]", fontsize=8)
            ax.set_xlabel(key, fontsize=8)
            if c == 0:
                ax.set_ylabel(cname, fontsize=8)
    fig.suptitle("Offline metrics vs closed loop, one point per checkpoint (95 % intervals)", fontsize=10)
    fig.tight_layout()
    save_figure(out / "scatter.png", fig)
    fig, axes = plt.subplots(1, len(CLOSED_LOOP_METRICS), figsize=(13, 4.6), sharey=True)
    for ax, cname in zip(axes, CLOSED_LOOP_METRICS, strict=True):
        keys = offline_keys
        rho = np.array([corr[cname][k]["rho"] for k in keys])
        lo = np.array([corr[cname][k]["lo"] for k in keys])
        hi = np.array([corr[cname][k]["hi"] for k in keys])
        ypos = np.arange(len(keys))
        ax.errorbar(rho, ypos, xerr=[np.nan_to_num(rho - lo), np.nan_to_num(hi - rho)], fmt="o", capsize=2)
        ax.axvline(0.0, color="grey", lw=0.8)
        ax.set_yticks(ypos, keys, fontsize=7)
        ax.set_xlim(-1.05, 1.05)
        ax.set_title(cname, fontsize=9)
        ax.set_xlabel("Spearman rho (bootstrap 95 %)", fontsize=8)
    fig.tight_layout()
    save_figure(out / "correlations.png", fig)
    return ["scatter.png", "correlations.png"]


def _markdown(doc: dict[str, Any]) -> str:
    t = doc["checkpoints"]
    lines = [f"# Closed-loop study: {len(t)} checkpoints", "",
             f"Offline: `{doc['data']}` split `{doc['split']}`. Closed loop: {', '.join(doc['scenarios'])}, "
             f"world seeds {doc['seeds'][0]}-{doc['seeds'][1] - 1}, {doc['episodes_per_checkpoint']} episodes per "
             "checkpoint, the default pilot.", "",
             "| checkpoint | mIoU | ECE | path px > 99.7 % | obstacle IoU | km | phantom/km [95 %] | collisions/km [95 %] | goals [95 %] |",
             "|---|---|---|---|---|---|---|---|---|"]  # fmt: skip

    def cell(v: dict[str, float]) -> str:
        return f"{v['value']:.2f} [{v['lo']:.2f}, {v['hi']:.2f}]"

    for row in t:
        o, c = row["offline"], row["closed_loop"]
        lines.append(f"| {row['name']} | {o['miou']:.3f} | {o['ece']:.3f} | {o['path_confidence_above_99_7']:.1%} | "
                     f"{o.get('iou_obstacle', math.nan):.3f} | {row['km']:.2f} | {cell(c['phantom_brakes_per_km'])} | "
                     f"{cell(c['collisions_per_km'])} | {cell(c['goal_rate'])} |")  # fmt: skip
    lines += [
        "",
        "Spearman rho over the checkpoints (hierarchical bootstrap 95 % interval; p from scipy). A",
        "closed-loop metric that is the same for every checkpoint in a bootstrap sample ranks nothing;",
        "'reps defined' is the share of replicates where rho exists, and the interval is over those.",
        "",
    ]
    for cname, per in doc["correlations"].items():
        lines += [
            f"**{cname}**",
            "",
            "| offline metric | rho | 95 % | p | reps defined |",
            "|---|---|---|---|---|",
        ]
        for key, v in sorted(
            per.items(), key=lambda kv: -abs(kv[1]["rho"]) if math.isfinite(kv[1]["rho"]) else 0
        ):
            lines.append(
                f"| {key} | {v['rho']:+.2f} | [{v['lo']:+.2f}, {v['hi']:+.2f}] | {v['p_value']:.3g} "
                f"| {v['defined_share']:.0%} |"
            )
        lines.append("")
    lines.append("![scatter](scatter.png)\n\n![correlations](correlations.png)\n")
    return "\n".join(lines)


def study_closed_loop(
    checkpoints: list[tuple[str, str]],
    data: str | Path,
    out: str | Path,
    *,
    scenarios: tuple[str, ...],
    seeds: tuple[int, int],
    split: str = "test",
    workers: int = 2,
    max_steps: int | None = None,
    reps: int = BOOTSTRAP_REPS,
    progress: bool = True,
) -> dict[str, Any]:
    """Runs (or completes) the study into ``out`` and returns ``study.json``'s content."""
    from offroad_sim.eval.campaign.runner import read_run, run_campaign_dir
    from offroad_sim.eval.campaign.spec import CampaignSpec
    from offroad_sim.eval.report.stats import poisson_rate, wilson
    from offroad_sim.rollout import Stack, run_jobs
    from offroad_sim.world import load_scenario

    out = Path(out)
    if not (Path(data) / split).is_dir():
        raise InputError(f"--data: {data} has no {split}/ split")
    for s in scenarios:
        load_scenario(s)
    a, b = seeds
    if not 0 <= a < b:
        raise InputError(f"--seeds: expected 0 <= A < B, got {a}:{b}")
    slug = {name: name.replace("/", "__") for name, _ in checkpoints}
    jobs = [{"path": path, "data": str(data), "split": split, "out": str(out / "offline" / slug[name])}
            for name, path in checkpoints if not (out / "offline" / slug[name] / "metrics.json").is_file()]  # fmt: skip
    for _, res in run_jobs(
        _offline_job, jobs, workers=workers, progress=progress, desc="eval-seg", unit="checkpoint"
    ):
        if "error" in res:
            raise RuntimeError(f"eval-seg failed: {res['error']}")
    import json

    offline = {name: offline_metrics(json.loads((out / "offline" / slug[name] / "metrics.json").read_text()))
               for name, _ in checkpoints}  # fmt: skip
    # Exact sensing: the segmenter is the only thing that varies between the stacks compared.
    stacks = tuple(Stack(slug[name], perception=path, rig="ideal") for name, path in checkpoints)
    spec = CampaignSpec("closed_loop_study", tuple(scenarios), tuple(range(a, b)), stacks, max_steps, "study")
    run_campaign_dir(spec, out / "campaign", workers=workers, resume=True, progress=progress)
    episodes_table, _ = read_run(out / "campaign")
    rows = [r for r in episodes_table.to_pylist() if r["error"] is None]
    errors = len(episodes_table) - len(rows)
    by_stack = {name: [r for r in rows if r["stack"] == slug[name]] for name, _ in checkpoints}
    corr = correlations(offline, by_stack, reps=reps)
    table = []
    for name, path in checkpoints:
        eps = by_stack[name]
        km = sum(r["distance_m"] for r in eps) / 1000.0
        phantom, coll = sum(r["phantom_brakes"] for r in eps), sum(r["collisions"] for r in eps)
        goals = sum(bool(r["success"]) for r in eps)
        pr, cr = poisson_rate(phantom, km), poisson_rate(coll, km)
        glo, ghi = wilson(goals, len(eps))
        table.append({
            "name": name, "checkpoint": path, "offline": offline[name], "episodes": len(eps), "km": km,
            "closed_loop": {
                "phantom_brakes_per_km": {"value": pr["rate"], "lo": pr["lo"], "hi": pr["hi"], "count": phantom},
                "collisions_per_km": {"value": cr["rate"], "lo": cr["lo"], "hi": cr["hi"], "count": coll},
                "goal_rate": {"value": goals / len(eps) if eps else math.nan, "lo": glo, "hi": ghi, "count": goals},
            },
        })  # fmt: skip
    best = {}
    for cname, per in corr.items():
        finite = {k: v for k, v in per.items() if math.isfinite(v["rho"])}
        if finite:
            key = max(finite, key=lambda k: abs(finite[k]["rho"]))
            best[cname] = {"offline_metric": key, **finite[key]}
    doc = {
        "study": "closed_loop",
        "data": str(data),
        "split": split,
        "scenarios": list(scenarios),
        "seeds": [a, b],
        "episodes_per_checkpoint": len(scenarios) * (b - a),
        "episode_errors": errors,
        "bootstrap_reps": reps,
        "checkpoints": table,
        "correlations": corr,
        "best_predictor": best,
    }
    doc["figures"] = _plots(out, table, corr, sorted(next(iter(offline.values()))))
    atomic_write(out / "study.md", lambda p: p.write_text(_markdown(doc)))
    write_json(out / "study.json", doc)
    return doc
