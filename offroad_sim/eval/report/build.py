"""``offroad-sim report RUN_DIR --out DIR``: per stack and scenario rates with intervals, stack
against stack tests, plots, as ``report.md``, a self-contained ``report.html`` and ``summary.json``."""

from __future__ import annotations

import base64
import html
import json
import math
from collections import Counter
from pathlib import Path
from typing import Any

from offroad_sim.eval.report.stats import poisson_rate, proportion_difference, rate_ratio, wilson
from offroad_sim.io import atomic_write, save_figure, write_json

ALL = "all scenarios"
MAX_FAILED_PATHS = 6


def _group(rows: list[dict[str, Any]]) -> dict[str, Any]:
    ok = [r for r in rows if r["error"] is None]
    n, goals = len(ok), sum(bool(r["success"]) for r in ok)
    km = sum(r["distance_m"] for r in ok) / 1000.0
    phantom = sum(r["phantom_brakes"] for r in ok)
    time_s = sum(r["time_s"] for r in ok)
    causes: Counter = Counter()
    for r in ok:
        causes.update({k: v for k, v in json.loads(r["phantom_brake_causes"] or "{}").items() if v})
    lo, hi = wilson(goals, n)
    return {
        "episodes": n,
        "errors": len(rows) - n,
        "goals": goals,
        "goal_rate": goals / n if n else math.nan,
        "goal_rate_ci95": [lo, hi],
        "route_completion_mean": sum(r["route_completion"] for r in ok) / n if n else math.nan,
        "distance_km": km,
        "phantom_brakes": phantom,
        "phantom_brakes_per_km": poisson_rate(phantom, km),
        "phantom_brake_causes": dict(sorted(causes.items())),
        "justified_brakes": sum(r["justified_brakes"] for r in ok),
        "brake_bursts": sum(r.get("brake_bursts") or 0 for r in ok),  # runs before bursts: none
        "collisions": sum(r["collisions"] for r in ok),
        "missed_hazards": sum(r["missed_hazards"] for r in ok),
        "shield_brakes": sum(r.get("shield_brakes") or 0 for r in ok),  # runs before policies: none
        "mean_speed_mps": 1000.0 * km / time_s if time_s > 0 else math.nan,
    }


def provenance(run_dir: Path, rows: list[dict[str, Any]]) -> dict[str, Any]:
    """What a table from this run must say: per stack its key and rig, per scenario its world seeds
    (first, last + 1, count), the package versions, the library versions the episodes were driven
    with (each distinct set once; none for runs before they were recorded), and the date the newest
    episode was written."""
    import datetime

    stacks: dict[str, dict[str, Any]] = {}
    for r in rows:
        stacks.setdefault(r["stack"], {"stack_key": r["stack_key"], "rig": r.get("rig") or "ideal"})
    seeds: dict[str, list[int]] = {}
    for r in rows:
        seeds.setdefault(r["scenario"], []).append(int(r["seed"]))
    files = [p for p in [run_dir / "episodes.parquet", *run_dir.glob("shards/*")] if p.is_file()]
    newest = max((p.stat().st_mtime for p in files), default=None)
    return {
        "stacks": stacks,
        "seeds": {k: [min(v), max(v) + 1, len(set(v))] for k, v in seeds.items()},
        "package_versions": sorted({r["package_version"] for r in rows if r.get("package_version")}),
        "libraries": [json.loads(v) for v in sorted({r["libraries"] for r in rows if r.get("libraries")})],
        "measured": datetime.date.fromtimestamp(newest).isoformat() if newest else None,
    }


def summarize_run(rows: list[dict[str, Any]], stack_order: list[str] | None = None) -> dict[str, Any]:
    """Per (stack, scenario) and per stack over all scenarios; every stack against the first."""
    stacks = stack_order or list(dict.fromkeys(r["stack"] for r in rows))
    scenarios = list(dict.fromkeys(r["scenario"] for r in rows))
    groups = []
    for stack in stacks:
        mine = [r for r in rows if r["stack"] == stack]
        for scenario in [*scenarios, ALL]:
            sel = mine if scenario == ALL else [r for r in mine if r["scenario"] == scenario]
            if sel:
                groups.append({"stack": stack, "scenario": scenario, **_group(sel)})
    index = {(g["stack"], g["scenario"]): g for g in groups}
    comparisons = []
    base = stacks[0]
    for stack in stacks[1:]:
        for scenario in [*scenarios, ALL]:
            a, b = index.get((stack, scenario)), index.get((base, scenario))
            if a is None or b is None:
                continue
            comparisons.append(
                {
                    "stack": stack,
                    "baseline": base,
                    "scenario": scenario,
                    "phantom_brake_rate_ratio": rate_ratio(
                        a["phantom_brakes"], a["distance_km"], b["phantom_brakes"], b["distance_km"]
                    ),
                    "goal_rate_difference": proportion_difference(
                        a["goals"], a["episodes"], b["goals"], b["episodes"]
                    ),
                }
            )
    return {"stacks": stacks, "scenarios": scenarios, "groups": groups, "comparisons": comparisons}


def _fmt(x: float, digits: int = 2) -> str:
    return "n/a" if x is None or (isinstance(x, float) and math.isnan(x)) else f"{x:.{digits}f}"


def _ci(lo: float, hi: float) -> str:
    return f"{_fmt(lo)} to {_fmt(hi)}"


def _tables(summary: dict[str, Any]) -> list[tuple[str, list[str], list[list[str]]]]:
    per = []
    for g in summary["groups"]:
        r = g["phantom_brakes_per_km"]
        lo, hi = g["goal_rate_ci95"]
        causes = ", ".join(f"{k} {v}" for k, v in g["phantom_brake_causes"].items()) or "-"
        per.append([g["stack"], g["scenario"], str(g["episodes"]) + (f" (+{g['errors']} errors)" if g["errors"] else ""),
                    f"{g['goals']} ({_fmt(g['goal_rate'])}; {_ci(lo, hi)})", _fmt(g["route_completion_mean"]),
                    _fmt(g["distance_km"]), f"{g['phantom_brakes']}: {_fmt(r['rate'])} ({_ci(r['lo'], r['hi'])})",
                    causes, str(g["justified_brakes"]), str(g["brake_bursts"]), str(g["collisions"]), str(g["missed_hazards"]),
                    str(g["shield_brakes"]), _fmt(g["mean_speed_mps"])])  # fmt: skip
    cmp_rows = []
    for c in summary["comparisons"]:
        rr, gd = c["phantom_brake_rate_ratio"], c["goal_rate_difference"]
        cmp_rows.append([f"{c['stack']} vs {c['baseline']}", c["scenario"],
                         f"{_fmt(rr['ratio'])} ({_ci(rr['lo'], rr['hi'])})", _fmt(rr["p_value"], 3),
                         f"{_fmt(gd['difference'])} ({_ci(gd['lo'], gd['hi'])})", _fmt(gd["p_value"], 3)])  # fmt: skip
    tables = [
        ("Per stack and scenario (95 % intervals: Wilson for goals, exact Poisson for phantom brakes per km)",
         ["stack", "scenario", "episodes", "goals (rate, CI)", "route", "km", "phantom brakes: per km (CI)",
          "causes", "justified", "bursts", "collisions", "missed", "shield brakes", "speed m/s"], per),
        ("Stack against the first stack (phantom brakes: rate ratio, exact conditional test; goals: difference, score test)",
         ["stacks", "scenario", "phantom rate ratio (CI)", "p", "goal rate difference (CI)", "p"], cmp_rows),
    ]  # fmt: skip
    return [t for t in tables if t[2]]  # a one-stack run has nothing to compare: no empty table


def _plots(
    summary: dict[str, Any], rows: list[dict[str, Any]], events: list[dict[str, Any]]
) -> dict[str, Any]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    figs = {}
    groups = [g for g in summary["groups"] if g["scenario"] != ALL]
    labels = [f"{g['stack']}\n{g['scenario']}" for g in groups]
    x = np.arange(len(groups))
    for name, value, lo_hi, ylabel in (
        ("phantom_brakes_per_km", lambda g: g["phantom_brakes_per_km"]["rate"],
         lambda g: (g["phantom_brakes_per_km"]["lo"], g["phantom_brakes_per_km"]["hi"]), "phantom brakes per km"),
        ("goal_rate", lambda g: g["goal_rate"], lambda g: tuple(g["goal_rate_ci95"]), "goal rate"),
    ):  # fmt: skip
        fig, ax = plt.subplots(figsize=(max(5, 1.1 * len(groups)), 3.6))
        v = np.array([value(g) for g in groups], float)
        lo, hi = np.array([lo_hi(g) for g in groups], float).T if groups else (np.zeros(0), np.zeros(0))
        ax.bar(x, v, color="#4c78a8")
        ax.errorbar(
            x, v, yerr=[np.maximum(v - lo, 0), np.maximum(hi - v, 0)], fmt="none", ecolor="k", capsize=4
        )
        ax.set_xticks(x, labels, fontsize=7)
        ax.set_ylabel(ylabel)
        ax.set_title(f"{ylabel}, 95 % intervals")
        fig.tight_layout()
        figs[name] = fig
    fig, ax = plt.subplots(figsize=(max(5, 1.1 * len(groups)), 3.6))
    kinds = sorted({k for g in groups for k in g["phantom_brake_causes"]})
    bottom = np.zeros(len(groups))
    for kind in kinds:
        h = np.array([g["phantom_brake_causes"].get(kind, 0) for g in groups], float)
        ax.bar(x, h, bottom=bottom, label=kind)
        bottom += h
    ax.set_xticks(x, labels, fontsize=7)
    ax.set_ylabel("phantom brakes")
    ax.set_title("phantom brakes by cause")
    if kinds:
        ax.legend(fontsize=7)
    fig.tight_layout()
    figs["phantom_brake_causes"] = fig

    failed = [r for r in rows if r["error"] is None and not r["success"]][:MAX_FAILED_PATHS]
    if failed:
        from offroad_sim.world import generate_world

        fig, axes = plt.subplots(1, len(failed), figsize=(3.2 * len(failed), 3.4), squeeze=False)
        for ax, r in zip(axes[0], failed, strict=True):
            trail = generate_world(r["scenario"], r["seed"]).trail.points
            ax.plot(trail[:, 0], trail[:, 1], color="0.7", lw=4, label="trail")
            ax.plot(r["trajectory_x"], r["trajectory_y"], color="#4c78a8", lw=1.5, label="driven")
            for ev in (e for e in events if e["episode_id"] == r["episode_id"]):
                marker = {"collision": "x", "phantom_brake": "o", "missed_hazard": "s"}.get(ev["kind"])
                if marker:
                    ax.plot(ev["x"], ev["y"], marker, color="r", ms=6)
            ax.set_aspect("equal")
            ax.set_title(f"{r['stack']} {r['scenario']} {r['seed']}\n{r['termination']}", fontsize=7)
            ax.tick_params(labelsize=6)
        fig.tight_layout()
        figs["failed_paths"] = fig
    return figs


def shown_path(run_dir: Path) -> str:
    """How a report names its run folder: relative to the working directory when inside it, else
    the folder's name (an absolute path of the machine that ran it means nothing to a reader)."""
    try:
        return run_dir.resolve().relative_to(Path.cwd().resolve()).as_posix()
    except ValueError:
        return run_dir.name


def build_report(run_dir: str | Path, out_dir: str | Path) -> dict[str, Any]:
    """Writes ``summary.json``, ``report.md``, ``report.html`` and the PNG plots; returns the summary.

    Raises:
        InputError: ``run_dir`` holds no campaign run.
    """
    import io

    from offroad_sim.eval.campaign.runner import read_run

    run_dir, out_dir = Path(run_dir), Path(out_dir)
    episodes, events = read_run(run_dir)
    rows, evs = episodes.to_pylist(), events.to_pylist()
    order = None
    if (run_dir / "campaign.json").is_file():
        meta = json.loads((run_dir / "campaign.json").read_text())
        order = [s["name"] for s in meta.get("stacks", [])] or None
    else:
        meta = {}
    order = [s for s in (order or []) if any(r["stack"] == s for r in rows)] or None
    summary = {"campaign": meta.get("campaign"), "run_dir": shown_path(run_dir), "provenance": provenance(run_dir, rows),
               **summarize_run(rows, order)}  # fmt: skip
    figs = _plots(summary, rows, evs)
    images = {}
    for name, fig in figs.items():
        save_figure(out_dir / f"{name}.png", fig)
        images[name] = base64.b64encode((out_dir / f"{name}.png").read_bytes()).decode()
    tables = _tables(summary)
    title = f"Campaign {summary['campaign'] or run_dir.name}"
    md = [f"# {title}", "", f"{len(rows)} episodes from `{summary['run_dir']}`.", ""]
    page = [f"<!doctype html><html><head><meta charset='utf-8'><title>{html.escape(title)}</title>",
            "<style>body{font-family:sans-serif;margin:2em}table{border-collapse:collapse;font-size:13px}"
            "td,th{border:1px solid #bbb;padding:3px 6px}th{background:#eee}</style></head><body>",
            f"<h1>{html.escape(title)}</h1><p>{len(rows)} episodes from <code>{html.escape(summary['run_dir'])}</code>.</p>"]  # fmt: skip
    for caption, head, body in tables:
        md += [f"## {caption}", "", "| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
        md += ["| " + " | ".join(row) + " |" for row in body] + [""]
        page.append(
            f"<h2>{html.escape(caption)}</h2><table><tr>"
            + "".join(f"<th>{html.escape(h)}</th>" for h in head)
            + "</tr>"
        )
        page += ["<tr>" + "".join(f"<td>{html.escape(c)}</td>" for c in row) + "</tr>" for row in body]
        page.append("</table>")
    md.append("## Plots\n")
    for name in images:
        md.append(f"![{name}]({name}.png)\n")
        page.append(
            f"<h3>{html.escape(name)}</h3><img alt='{name}' src='data:image/png;base64,{images[name]}'>"
        )
    page.append("</body></html>")
    summary["plots"] = [f"{name}.png" for name in images]
    write_json(out_dir / "summary.json", summary)
    atomic_write(out_dir / "report.md", lambda p: p.write_text("\n".join(md)))
    buf = io.StringIO("\n".join(page))
    atomic_write(out_dir / "report.html", lambda p: p.write_text(buf.getvalue()))
    return summary
