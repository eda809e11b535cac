"""Sensing studies: the stereo depth model checked against a real matcher (``offroad-sim study
stereo``), and a stack under depth model x latency (``offroad-sim study sensing``).

**stereo.**
On the same rendered frames of every scenario: the renderer's exact depth, OpenCV's ``StereoSGBM``
on the rendered pair (the second view ``baseline_m`` to the right) and the single-view ``stereo``
model with the pair at the camera's own resolution. Per range bin: the robust RMS depth error
(1.4826 x the median absolute deviation, so that a matcher's gross mismatches do not swamp it) and
the share of pixels without depth, both outside the left band a matcher cannot search (as wide as
its disparity range). SGBM's own subpixel error is fitted from its errors
(``sigma_d = sigma_Z * f * B / Z^2``, the median over bins), and the model is run with it, so what
is compared is the *shape*: error growing as Z^2, holes at edges and in low texture.

**sensing.** One stack, driven under every (depth model, latency): exact depth (``ideal`` with the
latency) or a stereo preset (its depth, camera effects and actuator lags, with the latency), on the
braking suite (whose cases run at 3, 5 and 7 m/s) and on scenario worlds. Per condition: the
suite's passes, false activations and missed stops (Wilson 95 %), stop gaps, and the scenarios'
phantom brakes and collisions per km (exact Poisson 95 %) and goals; by speed for the suite.
"""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path
from typing import Any

import numpy as np
from tqdm import tqdm

from offroad_sim.io import atomic_write, save_figure, write_json
from offroad_sim.rollout.stack import Stack
from offroad_sim.sensors.rig import DepthSpec
from offroad_sim.sensors.stereo import sgbm_depth, stereo_depth
from offroad_sim.sim.simulation import Simulation, camera_spec_for
from offroad_sim.world import Pose2, generate_world

RANGE_BINS_M = ((2.0, 4.0), (4.0, 7.0), (7.0, 12.0), (12.0, 20.0))
SCENARIOS = ("trail_easy", "trail_rough", "shadow_trail", "rock_on_trail")
MIN_PIXELS = 50  # a bin with fewer valid pixels has no error estimate
MIN_TEXTURE = 0.25  # the presets' texture threshold


def _robust_sigma(errors: np.ndarray) -> float:
    e = errors[np.isfinite(errors)]
    if len(e) < MIN_PIXELS:
        return math.nan
    return float(1.4826 * np.median(np.abs(e - np.median(e))))


def _frames(scenarios, seeds, positions_m, px: int, baseline_m: float, progress: bool):
    jobs = [(s, seed, at) for s in scenarios for seed in seeds for at in positions_m]
    sims: dict[tuple[str, int], Simulation] = {}
    try:
        for scenario, seed, at in tqdm(jobs, desc="stereo check", unit="frame", disable=not progress):
            if (scenario, seed) not in sims:
                world = generate_world(scenario, seed)
                sims[(scenario, seed)] = Simulation(world, camera_spec_for(world, px, px))
            sim = sims[(scenario, seed)]
            sim.reset(Pose2(*sim.world.trail.point_at(min(at, sim.world.trail.length_m - 1.0))))
            frame = sim.render_front(labels=False)
            yield scenario, sim.camera, frame.rgb, sim.render_front_shifted(baseline_m), frame.depth
    finally:
        for sim in sims.values():
            sim.close()


def compare_stereo_models(
    scenarios=SCENARIOS, seeds=(11, 12), positions_m=(5.0, 15.0, 25.0), *, px: int = 256, baseline_m: float = 0.12,
    max_disparity_px: int = 32, max_range_m: float = 30.0, progress: bool = True,
) -> dict[str, Any]:  # fmt: skip
    """Per scenario and range bin, SGBM's and the model's robust depth error and invalid share (see
    the module docstring); also SGBM's fitted subpixel error."""
    frames = list(_frames(scenarios, seeds, positions_m, px, baseline_m, progress))
    camera = frames[0][1]
    fb = camera.focal_px * baseline_m
    band = max_disparity_px  # columns left of this have no disparity to search
    sgbm = [sgbm_depth(left, right, camera, baseline_m, max_disparity_px=max_disparity_px, max_range_m=max_range_m)
            for _, _, left, right, _ in frames]  # fmt: skip
    # SGBM's subpixel error: sigma_Z f B / Z^2 in each bin, pooled over every frame
    sigma_d = []
    for lo, hi in RANGE_BINS_M:
        errs = np.concatenate([(z - exact)[:, band:][((exact >= lo) & (exact < hi))[:, band:]]
                               for z, (_, _, _, _, exact) in zip(sgbm, frames, strict=True)])  # fmt: skip
        s = _robust_sigma(errs)
        if math.isfinite(s):
            sigma_d.append(s * fb / ((lo + hi) / 2.0) ** 2)
    fitted = float(np.median(sigma_d))
    spec = DepthSpec(
        "stereo", baseline_m, px, camera.fovx_deg, fitted, 1.0 / 16.0, 5.0, 0.0, max_range_m, MIN_TEXTURE, 5
    )
    rng = np.random.default_rng(0)
    model = [stereo_depth(exact, left, camera, spec, rng) for _, _, left, _, exact in frames]
    table: dict[str, list[dict[str, Any]]] = {}
    for name in (*scenarios, "all"):
        rows = []
        picked = [i for i, f in enumerate(frames) if name in ("all", f[0])]
        for lo, hi in RANGE_BINS_M:
            row: dict[str, Any] = {"range_m": [lo, hi], "z_mid_m": (lo + hi) / 2.0,
                                   "formula_sigma_m": ((lo + hi) / 2.0) ** 2 * spec.disparity_sigma_px / fb}  # fmt: skip
            for label, depths in (("sgbm", sgbm), ("model", model)):
                errs, invalid, n = [], 0, 0
                for i in picked:
                    exact = frames[i][4][:, band:]
                    sel = (exact >= lo) & (exact < hi)
                    z = depths[i][:, band:][sel]
                    errs.append(z - exact[sel])
                    invalid += int(np.isnan(z).sum())
                    n += int(sel.sum())
                row[label] = {"sigma_m": _robust_sigma(np.concatenate(errs)), "invalid_share": invalid / max(n, 1),
                              "pixels": n}  # fmt: skip
            rows.append(row)
        table[name] = rows
    return {
        "camera_px": px,
        "baseline_m": baseline_m,
        "focal_px": camera.focal_px,
        "max_disparity_px": max_disparity_px,
        "frames": len(frames),
        "scenarios": list(scenarios),
        "seeds": list(seeds),
        "positions_m": list(positions_m),
        "sgbm_subpixel_px_per_bin": sigma_d,
        "sgbm_subpixel_px": fitted,
        "bins": table,
    }


def plot_comparison(doc: dict[str, Any], path: str | Path) -> Path:
    """Error versus range (log scale, with the formula) and invalid share, SGBM against the model."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(11, 4))
    colours = dict(zip(doc["bins"], plt.rcParams["axes.prop_cycle"].by_key()["color"], strict=False))
    for name, rows in doc["bins"].items():
        z = [r["z_mid_m"] for r in rows]
        c = colours[name]
        width = 2.5 if name == "all" else 1.0
        axes[0].plot(z, [r["sgbm"]["sigma_m"] for r in rows], "o-", color=c, lw=width, label=f"{name} sgbm")
        axes[0].plot(
            z, [r["model"]["sigma_m"] for r in rows], "s--", color=c, lw=width, label=f"{name} model"
        )
        axes[1].plot(z, [r["sgbm"]["invalid_share"] for r in rows], "o-", color=c, lw=width)
        axes[1].plot(z, [r["model"]["invalid_share"] for r in rows], "s--", color=c, lw=width)
    rows = doc["bins"]["all"]
    axes[0].plot([r["z_mid_m"] for r in rows], [r["formula_sigma_m"] for r in rows], "k:", lw=2,
                 label=f"Z^2 sigma_d / fB, sigma_d = {doc['sgbm_subpixel_px']:.3f} px")  # fmt: skip
    axes[0].set(xscale="log", yscale="log", xlabel="planar depth Z [m]", ylabel="robust RMS depth error [m]",
                title=f"{doc['camera_px']} px pair, B = {doc['baseline_m']} m: SGBM (o) vs stereo model (s)")  # fmt: skip
    axes[0].legend(fontsize=6, ncol=2)
    axes[1].set(xlabel="planar depth Z [m]", ylabel="share without depth", ylim=(0, 1),
                title="invalid pixels outside the search band")  # fmt: skip
    fig.tight_layout()
    return save_figure(Path(path), fig)


def study_stereo(out: str | Path, **kwargs: Any) -> dict[str, Any]:
    """Runs :func:`compare_stereo_models` and writes ``stereo.json`` and ``stereo.png`` to ``out``."""
    out = Path(out)
    doc = compare_stereo_models(**kwargs)
    doc["figure"] = plot_comparison(doc, out / "stereo.png").name
    write_json(out / "stereo.json", doc)
    return doc


LATENCIES_MS = (0.0, 100.0, 200.0, 300.0)
DEPTH_RIGS = ("ideal", "zed2i")  # exact depth, and a stereo preset


def sensing_stacks(base: Stack, depth_rigs=DEPTH_RIGS, latencies_ms=LATENCIES_MS) -> list[Stack]:
    """The base stack under every (depth rig, latency), named ``<rig>_<latency>ms``."""
    return [dataclasses.replace(base, name=f"{rig}_{int(lat)}ms", rig=rig, latency_ms=float(lat))
            for rig in depth_rigs for lat in latencies_ms]  # fmt: skip


def study_sensing(
    base: Stack, out: str | Path, *, depth_rigs=DEPTH_RIGS, latencies_ms=LATENCIES_MS, scenarios=SCENARIOS,
    seeds: tuple[int, int] = (8000, 8005), suite: str = "braking", quick: bool = False, workers: int = 2,
    max_steps: int | None = None, progress: bool = True,
) -> dict[str, Any]:  # fmt: skip
    """Runs (or completes: the campaign resumes) the study into ``out``; writes ``sensing.json``,
    ``sensing.md`` and ``sensing.png``; returns the JSON's content."""
    from offroad_sim.eval.campaign.runner import read_run, run_campaign_dir
    from offroad_sim.eval.campaign.spec import CampaignSpec
    from offroad_sim.eval.report.stats import poisson_rate, wilson
    from offroad_sim.eval.suites.runner import run_suite
    from offroad_sim.eval.suites.spec import load_suite

    out = Path(out)
    stacks = sensing_stacks(base, depth_rigs, latencies_ms)
    spec = load_suite(suite)
    conditions = []
    for stack in tqdm(stacks, desc="suite per condition", unit="condition", disable=not progress):
        path = out / "suite" / f"{stack.name}.json"
        if path.is_file():
            doc = json.loads(path.read_text())
        else:
            doc, _ = run_suite(spec, stack, quick=quick, workers=workers, progress=False)
            write_json(path, doc)
        conditions.append(_suite_summary(stack, doc, wilson))
    campaign = CampaignSpec(
        "sensing_study", tuple(scenarios), tuple(range(*seeds)), tuple(stacks), max_steps, "study"
    )
    run_campaign_dir(campaign, out / "campaign", workers=workers, resume=True, progress=progress)
    rows = [r for r in read_run(out / "campaign")[0].to_pylist() if r["error"] is None]
    for cond in conditions:
        eps = [r for r in rows if r["stack"] == cond["condition"]]
        km = sum(r["distance_m"] for r in eps) / 1000.0
        phantom, coll = sum(r["phantom_brakes"] for r in eps), sum(r["collisions"] for r in eps)
        goals = sum(bool(r["success"]) for r in eps)
        cond["scenarios"] = {
            "episodes": len(eps), "km": km,
            "phantom_brakes": {"count": phantom, **poisson_rate(phantom, km)},
            "collisions": {"count": coll, **poisson_rate(coll, km)},
            "goals": {"count": goals, "wilson_95": list(wilson(goals, len(eps)))},
            "missed_hazards": sum(r["missed_hazards"] for r in eps),
        }  # fmt: skip
    doc = {
        "study": "sensing",
        "stack": {k: v for k, v in dataclasses.asdict(base).items() if k not in ("rig", "latency_ms")},
        "depth_rigs": list(depth_rigs),
        "latencies_ms": list(latencies_ms),
        "suite": spec.name,
        "quick": quick,
        "scenarios": list(scenarios),
        "seeds": list(seeds),
        "conditions": conditions,
    }
    doc["figure"] = _plot_sensing(doc, out / "sensing.png").name
    atomic_write(out / "sensing.md", lambda p: p.write_text(_sensing_markdown(doc)))
    write_json(out / "sensing.json", doc)
    return doc


def _suite_summary(stack: Stack, doc: dict[str, Any], wilson) -> dict[str, Any]:
    cases = doc["cases"]
    gaps = [
        c["measured"]["stop_gap_m"]
        for c in cases
        if c["expect"] == "stop" and c["measured"].get("stop_gap_m") is not None
    ]
    by_speed = {}
    for speed in sorted({c["speed_mps"] for c in cases}):
        at = [c for c in cases if c["speed_mps"] == speed]
        by_speed[f"{speed:g}"] = {"cases": len(at), "passed": sum(c["passed"] for c in at),
                                  "false_activations": sum(not c["passed"] for c in at if c["expect"] == "no_brake"),
                                  "missed_stops": sum(not c["passed"] for c in at if c["expect"] == "stop")}  # fmt: skip
    s = doc["summary"]
    return {
        "condition": stack.name,
        "rig": stack.rig,
        "latency_ms": stack.latency_ms,
        "stack_key": stack.key,
        "suite": {
            "cases": s["cases"], "passed": s["passed"],
            "false_activations": {"count": s["no_brake"]["failed"], "of": s["no_brake"]["cases"],
                                  "wilson_95": s["no_brake"]["wilson_95"]},
            "missed_stops": {"count": s["stop"]["failed"], "of": s["stop"]["cases"],
                             "wilson_95": list(wilson(s["stop"]["failed"], s["stop"]["cases"]))},
            "stop_gap_m": {"min": min(gaps) if gaps else None, "median": float(np.median(gaps)) if gaps else None},
            "by_speed_mps": by_speed,
        },
    }  # fmt: skip


def _plot_sensing(doc: dict[str, Any], path: Path) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 4, figsize=(17, 3.8))
    for rig in doc["depth_rigs"]:
        conds = [c for c in doc["conditions"] if c["rig"] == rig]
        lat = [c["latency_ms"] for c in conds]
        pb = [c["scenarios"]["phantom_brakes"] for c in conds]
        axes[0].errorbar(lat, [p["rate"] for p in pb], yerr=[[p["rate"] - p["lo"] for p in pb], [p["hi"] - p["rate"] for p in pb]],
                         marker="o", capsize=3, label=rig)  # fmt: skip
        axes[1].plot(lat, [c["suite"]["false_activations"]["count"] for c in conds], "o-", label=rig)
        axes[2].plot(lat, [c["suite"]["missed_stops"]["count"] + c["scenarios"]["collisions"]["count"] for c in conds],
                     "o-", label=rig)  # fmt: skip
        axes[3].plot(lat, [c["suite"]["stop_gap_m"]["min"] for c in conds], "o-", label=rig)
    axes[0].set(title="scenarios: phantom brakes per km (95 %)", xlabel="latency [ms]")
    axes[1].set(title="suite: false activations", xlabel="latency [ms]")
    axes[2].set(title="suite missed stops + scenario collisions", xlabel="latency [ms]")
    axes[3].set(title="suite: smallest stop gap to the hazard [m]", xlabel="latency [ms]")
    for ax in axes:
        ax.legend(fontsize=8)
    fig.tight_layout()
    return save_figure(path, fig)


def _sensing_markdown(doc: dict[str, Any]) -> str:
    lines = [
        f"# Sensing study: suite {doc['suite']}{' (quick)' if doc['quick'] else ''}, scenarios {', '.join(doc['scenarios'])}, "
        f"world seeds {doc['seeds'][0]}-{doc['seeds'][1] - 1}",
        "",
        "| condition | suite passed | false activations (Wilson 95 %) | missed stops | min stop gap [m] | km | "
        "phantom brakes/km (exact 95 %) | collisions | goals |",
        "|---|---|---|---|---|---|---|---|---|",
    ]  # fmt: skip
    for c in doc["conditions"]:
        s, sc = c["suite"], c["scenarios"]
        fa, pb = s["false_activations"], sc["phantom_brakes"]
        gap = s["stop_gap_m"]["min"]
        lines.append(
            f"| {c['condition']} | {s['passed']}/{s['cases']} | {fa['count']}/{fa['of']} ({fa['wilson_95'][0]:.2f}-{fa['wilson_95'][1]:.2f}) | "
            f"{s['missed_stops']['count']}/{s['missed_stops']['of']} | {'-' if gap is None else f'{gap:.2f}'} | {sc['km']:.2f} | "
            f"{pb['rate']:.2f} ({pb['lo']:.2f}-{pb['hi']:.2f}) | {sc['collisions']['count']} | {sc['goals']['count']}/{sc['episodes']} |"
        )  # fmt: skip
    return "\n".join(lines) + "\n"
