"""Result tables in Markdown generated from a run's ``summary.json`` (``offroad-sim tables``), so that
the docs and cards cannot drift from what was measured.

A table is a marked block in a Markdown file::

    <!-- results: ../docs/campaign_default_rig/summary.json stacks=default scenarios=trail_easy,trail_rough -->
    (generated: the provenance line and the table)
    <!-- /results -->

The path is relative to the Markdown file. Options (all optional): ``stacks=`` and ``scenarios=``
(comma-separated, in that order; default all), ``all=no`` (drop the rows over all scenarios),
``columns=`` (comma-separated from :data:`COLUMNS`; default :data:`DEFAULT_COLUMNS`).
``offroad-sim tables`` rewrites every block from its summary; ``--check`` only reports the blocks
that differ (exit 1), which is what the tests run.
"""

from __future__ import annotations

import json
import math
import re
from collections.abc import Callable
from pathlib import Path
from typing import Any

from offroad_sim.errors import InputError
from offroad_sim.io import atomic_write

BLOCK = re.compile(r"(<!-- results: (?P<src>\S+)(?P<opts>[^>]*?)-->\n)(?P<body>.*?)(<!-- /results -->)", re.S)
ALL = "all scenarios"


def _f(x: float, digits: int = 2) -> str:
    return "-" if x is None or (isinstance(x, float) and math.isnan(x)) else f"{x:.{digits}f}"


def _goals(g: dict) -> str:
    lo, hi = g["goal_rate_ci95"]
    return f"{g['goals']}/{g['episodes']} ({_f(lo)}-{_f(hi)})"


def _phantom(g: dict) -> str:
    r = g["phantom_brakes_per_km"]
    return f"{g['phantom_brakes']}: {_f(r['rate'])} ({_f(r['lo'])}-{_f(r['hi'])})"


COLUMNS: dict[str, tuple[str, Callable[[dict], str]]] = {
    "episodes": ("episodes", lambda g: str(g["episodes"])),
    "goals": ("goals (Wilson 95 %)", _goals),
    "route": ("route", lambda g: _f(g["route_completion_mean"])),
    "km": ("km", lambda g: _f(g["distance_km"])),
    "phantom": ("phantom brakes: per km (exact 95 %)", _phantom),
    "causes": (
        "causes",
        lambda g: ", ".join(f"{k} {v}" for k, v in g["phantom_brake_causes"].items()) or "-",
    ),
    "justified": ("justified", lambda g: str(g["justified_brakes"])),
    "collisions": ("collisions", lambda g: str(g["collisions"])),
    "missed": ("missed hazards", lambda g: str(g["missed_hazards"])),
    "shield": ("shield brakes", lambda g: str(g["shield_brakes"])),
    "speed": ("mean speed m/s", lambda g: _f(g["mean_speed_mps"])),
}
DEFAULT_COLUMNS = ("episodes", "goals", "km", "phantom", "collisions", "missed", "speed")


def _options(text: str, where: str) -> dict[str, str]:
    out = {}
    for part in text.split():
        key, eq, value = part.partition("=")
        if not eq or key not in ("stacks", "scenarios", "all", "columns"):
            raise InputError(
                f"{where}: results option {part!r}; allowed: stacks=, scenarios=, all=no, columns="
            )
        out[key] = value
    return out


def provenance_line(summary: dict[str, Any], stacks: list[str], source: str) -> str:
    """Run, rig, stack keys, seeds, date and version of the rows shown."""
    prov = summary.get("provenance") or {}
    run = summary.get("campaign") or Path(summary.get("run_dir", "?")).name
    parts = [f"Run `{run}` ([summary]({source}))"]
    info = prov.get("stacks", {})
    if info:
        rigs = sorted({info[s]["rig"] for s in stacks if s in info})
        parts.append("rig " + ", ".join(f"`{r}`" for r in rigs))
        keys = [f"{s} `{info[s]['stack_key']}`" for s in stacks if info.get(s, {}).get("stack_key")]
        parts.append("stack key " + ", ".join(keys) if keys else "stack key not recorded")
    else:
        parts.append("rig and stack key not recorded in this summary")
    seeds = prov.get("seeds", {})
    if seeds:
        ranges = sorted({(a, b, n) for a, b, n in seeds.values()})
        parts.append("world seeds " + ", ".join(f"{a}-{b - 1}" + ("" if n == b - a else f" ({n} of them)")
                                               for a, b, n in ranges))  # fmt: skip
    if prov.get("measured"):
        parts.append(f"measured {prov['measured']}")
    if prov.get("package_versions"):
        parts.append("offroad-sim " + ", ".join(prov["package_versions"]))
    if prov.get("backfilled"):
        parts.append(f"provenance {prov['backfilled']}")
    return "; ".join(parts) + "."


def render(summary: dict[str, Any], options: dict[str, str], source: str, where: str = "table") -> str:
    """The Markdown of one block (provenance line, blank line, table, newline).

    Raises:
        InputError: a stack, scenario or column the summary or :data:`COLUMNS` does not have.
    """
    stacks = options["stacks"].split(",") if options.get("stacks") else list(summary["stacks"])
    scenarios = options["scenarios"].split(",") if options.get("scenarios") else list(summary["scenarios"])
    if options.get("all", "yes") != "no":
        scenarios.append(ALL)
    columns = options["columns"].split(",") if options.get("columns") else list(DEFAULT_COLUMNS)
    for c in columns:
        if c not in COLUMNS:
            raise InputError(f"{where}: columns: {c!r} is not allowed; allowed: {', '.join(COLUMNS)}")
    index = {(g["stack"], g["scenario"]): g for g in summary["groups"]}
    for s in stacks:
        if s not in summary["stacks"]:
            raise InputError(
                f"{where}: stacks: {s!r} is not in {source}; it has {', '.join(summary['stacks'])}"
            )
    head = ["stack", "scenario", *(COLUMNS[c][0] for c in columns)]
    lines = [provenance_line(summary, stacks, source), "", "| " + " | ".join(head) + " |",
             "|" + "---|" * len(head)]  # fmt: skip
    for stack in stacks:
        for scenario in scenarios:
            g = index.get((stack, scenario))
            if g is None:
                if scenario != ALL:
                    raise InputError(f"{where}: no rows for stack {stack!r} on {scenario!r} in {source}")
                continue
            lines.append("| " + " | ".join([stack, scenario, *(COLUMNS[c][1](g) for c in columns)]) + " |")
    return "\n".join(lines) + "\n"


def regenerate(markdown: Path) -> tuple[str, int]:
    """The file's text with every results block regenerated, and the number of blocks."""
    text = markdown.read_text(encoding="utf-8")
    count = 0

    def one(m: re.Match) -> str:
        nonlocal count
        count += 1
        where = f"{markdown}: results block {count}"
        src = (markdown.parent / m.group("src")).resolve()
        if not src.is_file():
            raise InputError(f"{where}: {m.group('src')} does not exist (relative to {markdown.parent})")
        summary = json.loads(src.read_text())
        body = render(summary, _options(m.group("opts"), where), m.group("src"), where)
        return m.group(1) + body + m.group(5)

    return BLOCK.sub(one, text), count


def default_files(root: Path) -> list[Path]:
    """The Markdown files under ``root`` that may hold results blocks: README, docs, policy cards."""
    files = [
        root / "README.md",
        *sorted((root / "docs").rglob("*.md")),
        *sorted((root / "policies").glob("*/*.md")),
    ]
    return [f for f in files if f.is_file()]


def update(files: list[Path], check: bool = False) -> dict[str, Any]:
    """Regenerates the blocks of ``files`` (or, with ``check``, only compares); returns
    ``{"files": n, "blocks": n, "drifted": [paths]}``."""
    drifted, blocks = [], 0
    for f in files:
        new, n = regenerate(f)
        blocks += n
        if new != f.read_text(encoding="utf-8"):
            drifted.append(str(f))
            if not check:
                atomic_write(f, lambda p, new=new: p.write_text(new, encoding="utf-8"))
    return {"files": len(files), "blocks": blocks, "drifted": drifted}
