"""Result tables in Markdown generated from the committed JSON of the run that measured them
(``offroad-sim tables``), so that the docs and cards cannot drift from what was measured.

A table is a marked block in a Markdown file::

    <!-- results: ../docs/campaign_default_rig/summary.json stacks=default scenarios=trail_easy,trail_rough -->
    (generated: the provenance line and the table)
    <!-- /results -->

The path is relative to the Markdown file. The kind of table follows from the JSON's content, or
from the option ``kind=`` (one of :data:`KINDS`; a kind the content does not fit is an error):

* ``driving``: a campaign's ``summary.json`` (it has ``groups``). Options: ``stacks=`` and
  ``scenarios=`` (comma-separated, in that order; default all), ``all=no`` (drop the rows over all
  scenarios) or ``all=only`` (only those), ``columns=`` (comma-separated from :data:`COLUMNS`; default :data:`DEFAULT_COLUMNS`).
* ``seg_scenarios``: a per-scenario segmentation record such as ``policies/default/per_scenario.json``
  (``scenarios: {name: {miou, iou: {class: IoU}, frames, labelled_pixels, ...}}``): one row per
  scenario with its mIoU and per-class IoU (fractions, 0-1). Options: ``scenarios=``, ``classes=``
  (comma-separated, in that order; default all), ``columns=`` (from :data:`SCENARIO_COLUMNS`, where
  ``iou`` is one column per class; default :data:`DEFAULT_SCENARIO_COLUMNS`).
* ``seg_classes``: a ``metrics.json`` written by ``offroad-sim eval-seg`` (it has ``per_class:
  {class: {accuracy, iou, f1}}``): one row per class, in percent. Options: ``classes=``,
  ``columns=`` (from :data:`CLASS_COLUMNS`; default all).
* ``suite``: one or more ``results.json`` of ``offroad-sim regress`` (a suite baseline), the paths
  separated by commas: one row per file with its stack, cases passed, false activations and missed
  stops (Wilson 95 %) and the failed cases. No options.
* ``closed_loop_study``: the ``study.json`` of ``offroad-sim study closed-loop`` (``study:
  closed_loop``): one row per offline metric, one column per closed-loop metric, each cell
  Spearman's rho with its bootstrap 95 % interval and p (rho in bold where p < 0.05). Options:
  ``offline=`` and ``closed=`` (the metrics' keys, comma-separated, in that order; default all).
* ``stereo_study``: the ``stereo.json`` of ``offroad-sim study stereo`` (``bins``,
  ``sgbm_subpixel_px``): per range bin, SGBM's and the stereo model's robust RMS depth error and
  share without depth. Option: ``scenario=`` (one key of ``bins``; default ``all``, every frame).
* ``attention_study``: the ``attention_study.json`` of ``offroad-sim study attention`` (``budget``,
  ``models``): one row per class and a last row **mIoU**, one column per model, test IoU in percent.
  No options.
* ``augmentation_study``: the ``augmentation_study.json`` of ``offroad-sim study augmentation``
  (``budget``, ``presets``), one run. Option ``table=``: ``presets`` (default; per preset the test
  mIoU and the median share of path pixels above 99.7 % confidence, in percent) or ``classes`` (test
  IoU per class in percent, one column per preset).

* ``error_model``: an error model file of ``offroad-sim fit-errors`` (``format:
  offroad-sim-error-model``), its check on held-out worlds. Option ``table=``: ``classes`` (default;
  per true class its share of the pixels, the share the segmenter and the model label right, and the
  total variation distance of their confusion rows) or ``summary`` (pixel accuracy, mIoU, confident
  pixels, the persistence of errors and the per-episode error rate, segmenter against model).
* ``pilot_variants``: one or more ``.jsonl`` files of ``tools/tune_pilot.py`` (one episode a line:
  ``scenario``, ``seed``, ``v``, ``km``, ``pb``, ``just``, ``coll``), the paths separated by commas:
  one row per variant, in the order they first appear, with its trail_rough phantom brakes and km
  and its rock_on_trail stops and collisions. No options.

Every table starts with a provenance line: what was measured, on which world seeds and frames,
when and with which version, as far as the JSON records it (an optional top-level ``provenance``
object with ``seeds`` ``{scenario: [first, stop, count]}``, ``measured`` (a date),
``package_versions`` and ``backfilled``: where fields added afterwards came from). A segmentation
line says so where the date or version is not recorded.

``offroad-sim tables`` rewrites every block from its JSON; ``--check`` only reports the blocks
that differ (exit 1), which is what the tests run.
"""

from __future__ import annotations

import json
import math
import re
import shlex
from collections.abc import Callable
from pathlib import Path
from typing import Any

from offroad_sim.errors import InputError
from offroad_sim.io import atomic_write

BLOCK = re.compile(r"(<!-- results: (?P<src>\S+)(?P<opts>[^>]*?)-->\n)(?P<body>.*?)(<!-- /results -->)", re.S)
ALL = "all scenarios"
KINDS = ("driving", "seg_scenarios", "seg_classes", "suite", "closed_loop_study", "stereo_study",
         "attention_study", "augmentation_study", "pilot_variants", "error_model")  # fmt: skip
VARIANT_KEYS = {"scenario", "seed", "v", "km", "pb", "just", "coll"}  # of a tools/tune_pilot.py episode line


def _f(x: float, digits: int = 2) -> str:
    return "-" if x is None or (isinstance(x, float) and math.isnan(x)) else f"{x:.{digits}f}"


def _pct(x: float | None, digits: int = 1) -> str:
    """A fraction (0-1) as a percentage with ``digits`` decimals; ``-`` where undefined."""
    return "-" if x is None or (isinstance(x, float) and math.isnan(x)) else f"{100.0 * x:.{digits}f}"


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

# Per-scenario segmentation columns: header and cell from one scenario's entry. "iou" is not here:
# it stands for one column per class (IoU, 2 decimals).
SCENARIO_COLUMNS: dict[str, tuple[str, Callable[[dict], str]]] = {
    "frames": ("frames", lambda e: str(e["frames"]) if e.get("frames") is not None else "-"),
    "miou": ("mIoU", lambda e: f"**{_f(e.get('miou'), 3)}**"),
    "iou": ("(IoU per class)", lambda e: ""),
    "pixel_accuracy": ("pixel accuracy", lambda e: _f(e.get("pixel_accuracy"), 3)),
    "ece": ("ECE (15 bins)", lambda e: _f(e.get("ece"), 4)),
    "path_confidence": (
        "path pixels > 99.7 % confidence, median %",
        lambda e: _pct(e.get("path_confidence_above_99_7_median")),
    ),
}
DEFAULT_SCENARIO_COLUMNS = ("miou", "iou")
# Per-class columns of an eval-seg metrics.json: header and key in ``per_class[class]`` (percent, 1 decimal).
CLASS_COLUMNS: dict[str, tuple[str, str]] = {
    "accuracy": ("accuracy %", "accuracy"),
    "iou": ("IoU %", "iou"),
    "f1": ("F1 %", "f1"),
}
OPTIONS = {
    "driving": ("stacks", "scenarios", "all", "columns"),
    "seg_scenarios": ("scenarios", "classes", "columns"),
    "seg_classes": ("classes", "columns"),
    "suite": (),
    "closed_loop_study": ("offline", "closed"),
    "stereo_study": ("scenario",),
    "attention_study": (),
    "augmentation_study": ("table",),
    "pilot_variants": (),
    "error_model": ("table",),
}
# Row and column labels of a closed-loop study table; an offline ``iou_<class>`` is "<class> IoU".
OFFLINE_LABELS = {"miou": "mIoU", "pixel_accuracy": "pixel accuracy", "ece": "ECE",
                  "path_confidence_above_99_7": "path pixels > 99.7 %"}  # fmt: skip
CLOSED_LOOP_LABELS = {"phantom_brakes_per_km": "phantom brakes / km", "collisions_per_km": "collisions / km",
                      "goal_rate": "goal rate"}  # fmt: skip


def _options(text: str, where: str) -> dict[str, str]:
    """``key=value`` words of a block's marker, keys not yet checked (see :func:`_check_options`)."""
    out = {}
    for part in text.split():
        key, eq, value = part.partition("=")
        if not eq or key not in ("kind", *{k for keys in OPTIONS.values() for k in keys}):
            raise InputError(
                f"{where}: results option {part!r}; allowed: kind= ({', '.join(KINDS)}), stacks=, "
                "scenarios=, all=no|only, columns= (driving); scenarios=, classes=, columns= (seg_scenarios); "
                "classes=, columns= (seg_classes); offline=, closed= (closed_loop_study); scenario= (stereo_study); "
                "table=presets|classes (augmentation_study); table=classes|summary|distance (error_model)"
            )
        out[key] = value
    return out


def _check_options(options: dict[str, str], kind: str, where: str) -> None:
    """Raises InputError for an option that ``kind`` tables do not take (naming those they take)."""
    allowed = OPTIONS[kind]
    for key in options:
        if key != "kind" and key not in allowed:
            raise InputError(
                f"{where}: results option {key}= does not apply to a {kind} table; "
                f"allowed: {', '.join(k + '=' for k in ('kind', *allowed))}"
            )


def source_kind(data: Any, source: str, where: str, wanted: str | None = None) -> str:
    """The kind of table (one of :data:`KINDS`) the JSON ``data`` of ``source`` gives.

    Raises:
        InputError: ``wanted`` is no kind, or the content fits no kind, or not ``wanted``.
    """
    if wanted is not None and wanted not in KINDS:
        raise InputError(f"{where}: kind: {wanted!r} is not allowed; allowed: {', '.join(KINDS)}")
    kind = None
    if _variant_episodes(data) is not None:
        kind = "pilot_variants"
    elif isinstance(data, dict) and data.get("format") == "offroad-sim-error-model":
        kind = "error_model"
    elif isinstance(data, list) or (isinstance(data, dict) and "suite" in data and "summary" in data):
        parts = data if isinstance(data, list) else [data]
        if parts and all(isinstance(d, dict) and "suite" in d and "summary" in d for d in parts):
            kind = "suite"
    elif isinstance(data, dict) and "groups" in data and "stacks" in data:
        kind = "driving"
    elif isinstance(data, dict) and isinstance(data.get("scenarios"), dict) and data["scenarios"]:
        if all(isinstance(e, dict) and "iou" in e for e in data["scenarios"].values()):
            kind = "seg_scenarios"
    elif isinstance(data, dict) and isinstance(data.get("per_class"), dict):
        kind = "seg_classes"
    elif (
        isinstance(data, dict)
        and data.get("study") == "closed_loop"
        and isinstance(data.get("correlations"), dict)
    ):
        kind = "closed_loop_study"
    elif isinstance(data, dict) and isinstance(data.get("bins"), dict) and "sgbm_subpixel_px" in data:
        kind = "stereo_study"
    elif isinstance(data, dict) and isinstance(data.get("budget"), dict):
        for key, name in (("models", "attention_study"), ("presets", "augmentation_study")):
            if isinstance(data.get(key), dict) and data[key]:
                kind = name
    if kind is None:
        raise InputError(
            f"{where}: {source} is none of: a campaign summary (groups, stacks), a per-scenario "
            "segmentation record (scenarios: {name: {miou, iou}}), an eval-seg metrics.json (per_class), "
            "suite results (suite, summary; several separated by commas), a closed-loop study.json "
            "(study: closed_loop, correlations), a stereo study's stereo.json (bins, sgbm_subpixel_px), an "
            "attention_study.json (budget, models), an augmentation_study.json (budget, presets), "
            "tools/tune_pilot.py episode lines (.jsonl: scenario, seed, v, km, pb, just, coll), an error "
            "model (format: offroad-sim-error-model)"
        )
    if wanted is not None and wanted != kind:
        raise InputError(f"{where}: kind={wanted} but {source} holds a {kind} record")
    return kind


def _seed_ranges(seeds: dict[str, list[int]]) -> str:
    """``{scenario: [first, stop, count]}`` as ``first-last`` ranges, with the count where seeds were skipped."""
    ranges = sorted({(a, b, n) for a, b, n in seeds.values()})
    return ", ".join(f"{a}-{b - 1}" + ("" if n == b - a else f" ({n} of them)") for a, b, n in ranges)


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
    if prov.get("seeds"):
        parts.append("world seeds " + _seed_ranges(prov["seeds"]))
    if prov.get("measured"):
        parts.append(f"measured {prov['measured']}")
    if prov.get("package_versions"):
        parts.append("offroad-sim " + ", ".join(prov["package_versions"]))
    if prov.get("backfilled"):
        parts.append(f"provenance {prov['backfilled']}")
    return "; ".join(parts) + "."


def _when(prov: dict[str, Any], unrecorded: tuple[str, ...] = ()) -> list[str]:
    """Date, version and backfill note of a record; says which of ``unrecorded``, date and version
    are missing."""
    missing = [*unrecorded, *(name for name, key in (("date", "measured"), ("offroad-sim version", "package_versions"))
                              if not prov.get(key))]  # fmt: skip
    parts = [f"measured {prov['measured']}"] if prov.get("measured") else []
    if prov.get("package_versions"):
        parts.append("offroad-sim " + ", ".join(prov["package_versions"]))
    if missing:
        named = ", ".join(missing[:-1]) + " and " + missing[-1] if len(missing) > 1 else missing[0]
        parts.append(named + " not recorded in this file")
    if prov.get("backfilled"):
        parts.append(f"provenance {prov['backfilled']}")
    return parts


def _flag_values(commands: list[str], flag: str) -> list[str]:
    """The distinct values of ``flag`` over shell command lines, in order of appearance."""
    out: list[str] = []
    for command in commands:
        argv = shlex.split(command)
        for i, arg in enumerate(argv[:-1]):
            if arg == flag and argv[i + 1] not in out:
                out.append(argv[i + 1])
    return out


def _count(entries: list[dict], key: str, unit: str) -> str | None:
    """``"120 frames"`` where every entry has the same ``key``, ``"120-240 frames"`` where not; None if absent."""
    values = sorted({e[key] for e in entries if e.get(key) is not None})
    if not values:
        return None
    span = f"{values[0]:,}" if len(values) == 1 else f"{values[0]:,}-{values[-1]:,}"
    return f"{span} {unit}"


def scenario_provenance_line(record: dict[str, Any], scenarios: list[str], source: str) -> str:
    """What was measured (eval-seg of which checkpoint, per scenario), seeds, frames and labelled
    pixels per scenario, date and version of the rows shown."""
    prov = record.get("provenance") or {}
    entries = [record["scenarios"][s] for s in scenarios]
    commands = [c for e in entries for c in e.get("commands", [])]
    checkpoints = [prov["checkpoint"]] if prov.get("checkpoint") else _flag_values(commands, "--checkpoint")
    what = (
        "checkpoint " + ", ".join(f"`{c}`" for c in checkpoints) if checkpoints else "checkpoint not recorded"
    )
    parts = [f"Per-scenario segmentation, {what} ([{Path(source).name}]({source}))"]
    seeds = {s: prov["seeds"][s] for s in scenarios if s in prov.get("seeds", {})}
    if seeds:
        parts.append("test world seeds " + _seed_ranges(seeds) + " per scenario")
    else:
        given = _flag_values(commands, "--seeds")
        parts.append("data set `--seeds " + "`, `".join(given) + "`" if given else "world seeds not recorded")
    counts = [c for c in (_count(entries, "frames", "frames"), _count(entries, "labelled_pixels",
                                                                      "labelled pixels")) if c]  # fmt: skip
    if counts:
        parts.append(" and ".join(counts) + " per scenario")
    return "; ".join(parts + _when(prov)) + "."


def class_provenance_line(metrics: dict[str, Any], source: str) -> str:
    """What was measured (eval-seg of which checkpoint on which split), seeds, frames, labelled
    pixels, date and version of an eval-seg ``metrics.json``."""
    prov = metrics.get("provenance") or {}
    checkpoint = prov.get("checkpoint") or metrics.get("checkpoint")
    what = f"checkpoint `{checkpoint}`" if checkpoint else "checkpoint not recorded"
    split = f" on split `{metrics['split']}`" if metrics.get("split") else ""
    parts = [f"Segmentation, {what}{split} ([{Path(source).name}]({source}))"]
    parts.append(
        "world seeds " + _seed_ranges(prov["seeds"]) if prov.get("seeds") else "world seeds not recorded"
    )
    counts = [c for c in (_count([metrics], "num_images", "frames"),
                          _count([metrics], "labelled_pixels", "labelled pixels")) if c]  # fmt: skip
    if counts:
        parts.append(", ".join(counts) + (f" ({metrics['class_set']})" if metrics.get("class_set") else ""))
    return "; ".join(parts + _when(prov)) + "."


def _names(options: dict[str, str], key: str, have: list[str], source: str, where: str) -> list[str]:
    """The comma-separated names of option ``key`` (default ``have``), each checked against ``have``."""
    names = options[key].split(",") if options.get(key) else list(have)
    for n in names:
        if n not in have:
            raise InputError(f"{where}: {key}: {n!r} is not in {source}; it has {', '.join(have)}")
    return names


def _columns(options: dict[str, str], allowed: dict, default: tuple[str, ...], where: str) -> list[str]:
    """The ``columns=`` option (default ``default``), each checked against ``allowed``."""
    columns = options["columns"].split(",") if options.get("columns") else list(default)
    for c in columns:
        if c not in allowed:
            raise InputError(f"{where}: columns: {c!r} is not allowed; allowed: {', '.join(allowed)}")
    return columns


def _table(head: list[str], rows: list[list[str]]) -> list[str]:
    return [
        "| " + " | ".join(head) + " |",
        "|" + "---|" * len(head),
        *("| " + " | ".join(r) + " |" for r in rows),
    ]


def render_scenarios(
    record: dict[str, Any], options: dict[str, str], source: str, where: str = "table"
) -> str:
    """The Markdown of a per-scenario segmentation block: provenance line, blank line, one row per
    scenario (mIoU bold, 3 decimals; IoU per class, 2 decimals; fractions 0-1), newline.

    Raises:
        InputError: a scenario, class or column the record or :data:`SCENARIO_COLUMNS` does not have.
    """
    scenarios = _names(options, "scenarios", list(record["scenarios"]), source, where)
    have: list[str] = []
    for entry in record["scenarios"].values():
        have += [c for c in entry["iou"] if c not in have]
    classes = _names(options, "classes", have, source, where)
    columns = _columns(options, SCENARIO_COLUMNS, DEFAULT_SCENARIO_COLUMNS, where)
    head = ["scenario"]
    for c in columns:
        head += classes if c == "iou" else [SCENARIO_COLUMNS[c][0]]
    rows = []
    for s in scenarios:
        e, row = record["scenarios"][s], [s]
        for c in columns:
            row += [_f(e["iou"].get(k)) for k in classes] if c == "iou" else [SCENARIO_COLUMNS[c][1](e)]
        rows.append(row)
    lines = [scenario_provenance_line(record, scenarios, source), "", *_table(head, rows)]
    return "\n".join(lines) + "\n"


def render_classes(
    metrics: dict[str, Any], options: dict[str, str], source: str, where: str = "table"
) -> str:
    """The Markdown of a per-class segmentation block: provenance line, blank line, one row per class
    (accuracy, IoU and F1 in percent, 1 decimal; ``-`` where undefined), newline.

    Raises:
        InputError: a class or column the metrics or :data:`CLASS_COLUMNS` does not have.
    """
    per_class = metrics["per_class"]
    classes = _names(options, "classes", list(per_class), source, where)
    columns = _columns(options, CLASS_COLUMNS, tuple(CLASS_COLUMNS), where)
    head = ["class", *(CLASS_COLUMNS[c][0] for c in columns)]
    rows = [[k, *(_pct(per_class[k].get(CLASS_COLUMNS[c][1])) for c in columns)] for k in classes]
    lines = [class_provenance_line(metrics, source), "", *_table(head, rows)]
    return "\n".join(lines) + "\n"


def render(summary: dict[str, Any], options: dict[str, str], source: str, where: str = "table") -> str:
    """The Markdown of one driving block (provenance line, blank line, table, newline).

    Raises:
        InputError: a stack, scenario or column the summary or :data:`COLUMNS` does not have.
    """
    stacks = options["stacks"].split(",") if options.get("stacks") else list(summary["stacks"])
    scenarios = options["scenarios"].split(",") if options.get("scenarios") else list(summary["scenarios"])
    pooled = options.get("all", "yes")
    if pooled not in ("yes", "no", "only"):
        raise InputError(f"{where}: all: {pooled!r} is not allowed; allowed: yes, no, only")
    if pooled == "only":  # the rows over all scenarios alone
        scenarios = []
    if pooled != "no":
        scenarios.append(ALL)
    columns = _columns(options, COLUMNS, DEFAULT_COLUMNS, where)
    index = {(g["stack"], g["scenario"]): g for g in summary["groups"]}
    for s in stacks:
        if s not in summary["stacks"]:
            raise InputError(
                f"{where}: stacks: {s!r} is not in {source}; it has {', '.join(summary['stacks'])}"
            )
    head = ["stack", "scenario", *(COLUMNS[c][0] for c in columns)]
    rows = []
    for stack in stacks:
        for scenario in scenarios:
            g = index.get((stack, scenario))
            if g is None:
                if scenario != ALL:
                    raise InputError(f"{where}: no rows for stack {stack!r} on {scenario!r} in {source}")
                continue
            rows.append([stack, scenario, *(COLUMNS[c][1](g) for c in columns)])
    lines = [provenance_line(summary, stacks, source), "", *_table(head, rows)]
    return "\n".join(lines) + "\n"


def _stack_words(stack: dict[str, Any]) -> str:
    """A suite stack in a few words: its name, perception, policy and shield, rig and rise gate."""
    words = [f"`{stack.get('name')}`", f"perception `{stack.get('perception')}`"]
    if stack.get("policy"):
        words.append(f"policy `{stack['policy']}`" + (" + shield" if stack.get("shield") else ""))
    # A results file written before stacks named their rig has rig None: exact sensing then. So the
    # stored dict is read as it was measured, not through Stack (whose None is today's default rig).
    rig = stack.get("rig") or "ideal"
    words.append(f"rig `{rig}`")
    gate = stack.get("hazard_needs_rise")
    if gate is None:  # the stack default: on where the rig measures depth, off with exact depth
        gate = rig != "ideal"
    words.append("rise gate " + ("on" if gate else "off"))
    return ", ".join(words)


def _share(part: dict[str, Any]) -> str:
    lo, hi = part["wilson_95"]
    return f"{part['failed']}/{part['cases']} ({_f(lo)}-{_f(hi)})"


def _suite_dates(parts: list[dict[str, Any]]) -> str:
    dates = sorted({d["measured"] for d in parts if d.get("measured")})
    if not dates:
        return "measurement date not recorded in these files"
    return (
        "measured "
        + ", ".join(dates)
        + ("" if len(dates) == len(parts) or len(parts) == 1 else " (some files record no date)")
    )


def render_suite(data: Any, options: dict[str, str], source: str, where: str = "table") -> str:
    """Suite results (one ``results.json`` or a list of them, from the comma-separated ``source``):
    a provenance line and one row per file."""
    parts, names = (data if isinstance(data, list) else [data]), source.split(",")
    # folders as text, not links: a results file may lie outside the docs site (a baseline in envs/)
    folders = ", ".join(f"`{d}/`" for d in dict.fromkeys(Path(n).parent.as_posix() for n in names))
    suites = sorted({d["suite"] for d in parts})
    versions = sorted({str(d.get("package_version")) for d in parts})
    keys = ", ".join(f"`{d['stack'].get('key') or 'not recorded'}`" for d in parts)
    line = (f"Suite {', '.join(f'`{x}`' for x in suites)} (the files in {folders}); stack keys {keys}; "
            f"offroad-sim {', '.join(versions)}; " + _suite_dates(parts) + ".")  # fmt: skip
    rows = []
    for name, d in zip(names, parts, strict=True):
        sm = d["summary"]
        failed = ", ".join(f"`{c}`" for c in sm.get("failed_ids", [])) or "-"
        timing = d.get("timing") or {}
        wall = (
            f"{timing['wall_s']:.0f} s, {timing.get('workers', '?')} workers" if timing.get("wall_s") else "-"
        )
        rows.append([f"`{Path(name).name}`", _stack_words(d["stack"]), f"{sm['passed']}/{sm['cases']}",
                     _share(sm["no_brake"]), _share(sm["stop"]), failed, wall])  # fmt: skip
    head = ["file", "stack", "passed", "false activations (Wilson 95 %)", "missed stops (Wilson 95 %)",
            "failed cases", "wall time"]  # fmt: skip
    return "\n".join([line, "", *_table(head, rows)]) + "\n"


def _p(p: float | None) -> str:
    """``p = 0.008`` (3 decimals below 0.01, else 2), ``p < 0.001``; ``p -`` where undefined."""
    if p is None or math.isnan(p):
        return "p -"
    return "p < 0.001" if p < 0.001 else f"p = {p:.3f}" if p < 0.01 else f"p = {p:.2f}"


def _signed(x: float | None) -> str:
    return "-" if x is None or math.isnan(x) else f"{x:+.2f}"


def _rho(v: dict[str, Any] | None) -> str:
    """One correlation as ``rho [lo, hi], p``, rho in bold where p < 0.05; ``-`` where rho is undefined."""
    if v is None or v.get("rho") is None or math.isnan(v["rho"]):
        return "-"
    p = v.get("p_value")
    rho = f"**{v['rho']:+.2f}**" if p is not None and p < 0.05 else f"{v['rho']:+.2f}"
    return f"{rho} [{_signed(v.get('lo'))}, {_signed(v.get('hi'))}], {_p(p)}"


def study_provenance_line(doc: dict[str, Any], source: str) -> str:
    """What the closed-loop study compared: checkpoints, offline split, closed-loop worlds and episodes,
    the statistics, and which of rig, stack keys, date and version the file records."""
    a, b = doc["seeds"]
    parts = [
        f"Closed-loop study of {len(doc['checkpoints'])} checkpoints ([{Path(source).name}]({source}))",
        f"offline: `{doc['data']}` split `{doc['split']}`",
        f"closed loop: {', '.join(doc['scenarios'])} on world seeds {a}-{b - 1}, "
        f"{doc['episodes_per_checkpoint']} episodes per checkpoint, {doc['episode_errors']} errors",
        "Spearman rho over the checkpoints with a hierarchical bootstrap 95 % interval "
        f"({doc['bootstrap_reps']:,} replicates) and scipy's p; rho in bold where p < 0.05",
    ]
    return "; ".join(parts + _when(doc.get("provenance") or {}, ("rig", "stack keys"))) + "."


def render_study(doc: dict[str, Any], options: dict[str, str], source: str, where: str = "table") -> str:
    """The Markdown of a closed-loop study block: provenance line, blank line, one row per offline
    metric and one column per closed-loop metric (rho, interval and p, 2 decimals), newline.

    Raises:
        InputError: an offline or closed-loop metric the study does not have.
    """
    corr = doc["correlations"]
    closed = _names(options, "closed", list(corr), source, where)
    have: list[str] = []
    for per in corr.values():
        have += [k for k in per if k not in have]
    offline = _names(options, "offline", have, source, where)

    def label(key: str) -> str:
        return OFFLINE_LABELS.get(key) or (f"{key[4:]} IoU" if key.startswith("iou_") else key)

    head = ["offline metric", *(f"{CLOSED_LOOP_LABELS.get(c, c)}: rho [95 %], p" for c in closed)]
    rows = [[label(k), *(_rho(corr[c].get(k)) for c in closed)] for k in offline]
    return "\n".join([study_provenance_line(doc, source), "", *_table(head, rows)]) + "\n"


def stereo_provenance_line(doc: dict[str, Any], scenario: str, source: str) -> str:
    """Frames, worlds, pair and fitted subpixel error of a stereo study, and the rows shown."""
    per_bin = doc.get("sgbm_subpixel_px_per_bin") or []
    spread = f" (per range bin {min(per_bin):.3f}-{max(per_bin):.3f})" if per_bin else ""
    rows = "rows over every frame" if scenario == "all" else f"rows over the {scenario} frames only"
    parts = [
        f"Stereo study ([{Path(source).name}]({source})): {doc['frames']} frames of "
        f"{', '.join(doc['scenarios'])}, world seeds {', '.join(str(s) for s in doc['seeds'])}, "
        f"at {', '.join(f'{p:g}' for p in doc['positions_m'])} m along the trail; {rows}",
        f"a {doc['camera_px']} px pair, B = {doc['baseline_m']:g} m, disparities searched to "
        f"{doc['max_disparity_px']} px",
        f"SGBM's fitted subpixel error {doc['sgbm_subpixel_px']:.3f} px{spread}, the model run with it",
    ]
    return "; ".join(parts + _when(doc.get("provenance") or {})) + "."


def _unit(text: str, unit: str) -> str:
    return text if text == "-" else f"{text} {unit}"


def render_stereo(doc: dict[str, Any], options: dict[str, str], source: str, where: str = "table") -> str:
    """The Markdown of a stereo study block: provenance line, blank line, one row per range bin
    (robust RMS error in m, 3 decimals; share without depth in percent, no decimals), newline.

    Raises:
        InputError: a ``scenario=`` that is not a key of the file's ``bins``.
    """
    scenario = options.get("scenario", "all")
    if scenario not in doc["bins"]:
        raise InputError(
            f"{where}: scenario: {scenario!r} is not in {source}; it has {', '.join(doc['bins'])}"
        )
    head = ["range", "SGBM robust RMS error", "model", "SGBM without depth", "model"]
    rows = []
    for r in doc["bins"][scenario]:
        lo, hi = r["range_m"]
        sgbm, model = r["sgbm"], r["model"]
        rows.append([f"{lo:g}-{hi:g} m", _unit(_f(sgbm["sigma_m"], 3), "m"), _unit(_f(model["sigma_m"], 3), "m"),
                     _unit(_pct(sgbm["invalid_share"], 0), "%"), _unit(_pct(model["invalid_share"], 0), "%")])  # fmt: skip
    return "\n".join([stereo_provenance_line(doc, scenario, source), "", *_table(head, rows)]) + "\n"


def paper_study_provenance_line(doc: dict[str, Any], what: str, per: str, source: str) -> str:
    """``what`` was measured, the budget per ``per`` (epochs x steps x batch, lr, model, width, class
    set, augmentation, sample side), the data, split and seed of a paper study, and what the file does
    not record."""
    b = doc["budget"]
    width = (b.get("build_options") or {}).get("width")
    train = [f"{b['epochs']} epochs x {b['steps_per_epoch']} steps x batch {b['batch_size']} = "
             f"{b['samples_seen']:,} samples per {per}", f"lr {b['lr']:g}"]  # fmt: skip
    train += [f"width {width:g}"] if width is not None else []
    train += [f"class set `{b['class_set']}`"]
    train += [f"augmentation `{b['augment']}`"] if b.get("augment") else []
    train += [f"{b['size']} px samples"] if b.get("size") else []
    data = f" of `{doc['data']}`" if doc.get("data") else ""
    parts = [
        f"{what}, {b['model']} ([{Path(source).name}]({source}))",
        ", ".join(train),
        f"{b['train_images']:,} training images{data}, scored on split `{doc['test_split']}`",
        f"seed {b['seed']}",
    ]
    unrecorded = () if doc.get("data") else ("data set",)
    return "; ".join(parts + _when(doc.get("provenance") or {}, unrecorded)) + "."


def render_attention(doc: dict[str, Any], options: dict[str, str], source: str, where: str = "table") -> str:
    """The Markdown of an attention study block: provenance line, blank line, one row per class and
    **mIoU**, one column per model (test IoU in percent, 1 decimal), newline."""
    from offroad_sim.eval.studies.papers import attention_table  # torch: only for this kind

    line = paper_study_provenance_line(doc, "Test IoU (%) per class", "model", source)
    return "\n".join([line, "", *_table(*attention_table(doc))]) + "\n"


AUGMENTATION_TABLES = ("presets", "classes")


def render_augmentation(
    doc: dict[str, Any], options: dict[str, str], source: str, where: str = "table"
) -> str:
    """The Markdown of an augmentation study block: provenance line, blank line, the ``table=`` of
    :data:`AUGMENTATION_TABLES` (percent, 1 decimal), newline.

    Raises:
        InputError: a ``table=`` that is not one of :data:`AUGMENTATION_TABLES`.
    """
    from offroad_sim.eval.studies.papers import augmentation_class_table, augmentation_preset_table

    table = options.get("table", "presets")
    if table not in AUGMENTATION_TABLES:
        raise InputError(
            f"{where}: table: {table!r} is not allowed for {source}; allowed: {', '.join(AUGMENTATION_TABLES)}"
        )
    if table == "presets":
        what = ("Test mIoU (%) and median share (%) of true path pixels per test image above 99.7 % "
                "confidence, per augmentation preset")  # fmt: skip
        head, rows = augmentation_preset_table(doc, miou=True)
    else:
        what = "Test IoU (%) per class and augmentation preset"
        head, rows = augmentation_class_table(doc, ("iou",))
    line = paper_study_provenance_line(doc, what, "preset", source)
    return "\n".join([line, "", *_table(head, rows)]) + "\n"


def _variant_episodes(data: Any) -> list[dict[str, Any]] | None:
    """The episode lines of one ``.jsonl`` file (a list of dicts) or of several (a list of such lists),
    as one list, when every line has :data:`VARIANT_KEYS`; else None."""
    if not isinstance(data, list) or not data:
        return None
    rows = [r for part in data for r in part] if all(isinstance(d, list) for d in data) else data
    ok = rows and all(isinstance(r, dict) and r.keys() >= VARIANT_KEYS for r in rows)
    return rows if ok else None


def render_variants(data: Any, options: dict[str, str], source: str, where: str = "table") -> str:
    """The Markdown of a pilot-variants block: provenance line, blank line, one row per variant
    (trail_rough phantom brakes in km driven; rock_on_trail stops and collisions), newline."""
    rows = _variant_episodes(data)
    order = list(dict.fromkeys(r["v"] for r in rows))
    table = []
    for v in order:
        trail = [r for r in rows if r["v"] == v and r["scenario"] == "trail_rough"]
        rocks = [r for r in rows if r["v"] == v and r["scenario"] == "rock_on_trail"]
        table.append([
            f"`{v}`",
            f"{sum(r['pb'] for r in trail)} in {_f(sum(r['km'] for r in trail))} km ({len(trail)} worlds)",
            f"{sum(r['just'] > 0 for r in rocks)}/{len(rocks)} stops, {sum(r['coll'] for r in rocks)} collisions",
        ])  # fmt: skip
    seeds = sorted({r["seed"] for r in rows})
    files = ", ".join(f"[{Path(n).name}]({n})" for n in source.split(","))
    line = (f"Pilot variants of `tools/tune_pilot.py` ({files}); {len(rows)} episodes on world seeds "
            f"{seeds[0]}-{seeds[-1]}; rig `zed2i`; date and offroad-sim version not recorded in these files.")  # fmt: skip
    head = ["pilot", "trail_rough phantom brakes", "rock_on_trail"]
    return "\n".join([line, "", *_table(head, table)]) + "\n"


ERROR_MODEL_TABLES = ("classes", "summary", "distance")


def render_error_model(
    doc: dict[str, Any], options: dict[str, str], source: str, where: str = "table"
) -> str:
    """The Markdown of an error model's held-out check: provenance line, blank line, the ``table=``
    of :data:`ERROR_MODEL_TABLES`, newline.

    Raises:
        InputError: a ``table=`` not in :data:`ERROR_MODEL_TABLES`, a model without a check, or
            ``table=distance`` of a check without the distance bins (a version-1 file, offroad-sim 0.2.2).
    """
    table = options.get("table", "classes")
    if table not in ERROR_MODEL_TABLES:
        raise InputError(
            f"{where}: table: {table!r} is not allowed for {source}; allowed: {', '.join(ERROR_MODEL_TABLES)}"
        )
    held, src, fit = doc.get("held_out"), doc["source"], doc["fit"]
    if not held:
        raise InputError(f"{where}: {source} has no held_out check (fit it with offroad-sim fit-errors)")
    # the file is named, not linked: a model beside the segmenter lies outside the docs' tree
    line = (f"Error model `{Path(source).name}` of `{src['perception']}` under rig `{src['rig']}`: "
            f"fitted on {fit['frames']:,} frames of world seeds {src['seeds']} "
            f"({', '.join(src['scenarios'])}), checked on {held['frames']:,} frames of held-out seeds "
            f"{held['seeds']}; segmenter and model on the same ground-truth frames")  # fmt: skip
    when = [f"measured {src['measured']}"] if src.get("measured") else ["date not recorded"]
    line = "; ".join([line, *when, f"offroad-sim {src.get('offroad_sim', '(version not recorded)')}"]) + "."
    if table == "classes":
        head = ["true class", "pixels %", "segmenter right %", "model right %", "total variation"]
        rows = []
        for name, c in held["per_class"].items():
            counted = name in held["counted_classes"]
            rows.append([name if counted else f"{name} (rare, not counted)", _pct(c["pixel_share"]),
                         _pct(c["real_right"]), _pct(c["model_right"]), _f(c["total_variation"], 3)])  # fmt: skip
        rows.append([f"**largest counted** (tolerance {held['tolerance_total_variation']})", "", "", "",
                     f"**{_f(held['max_total_variation'], 3)}**"])  # fmt: skip
    elif table == "distance":
        if not held.get("by_distance"):
            raise InputError(
                f"{where}: {source}: its check has no distance bins (a version-1 file, fitted by offroad-sim 0.2.2)"
            )
        head = ["distance to a class boundary", "pixels %", "wrong %: segmenter", "wrong %: model",
                "false obstacle %: segmenter", "false obstacle %: model"]  # fmt: skip
        rows = []
        for b in held["by_distance"]:
            lo, hi = b["px"]
            span = f"{lo}+ px" if hi is None else (f"{lo} px" if lo == hi else f"{lo}-{hi} px")
            rows.append([span, _pct(b["pixel_share"]), _pct(b["real_wrong"], 2), _pct(b["model_wrong"], 2),
                         _pct(b["real_false_obstacle"], 3), _pct(b["model_false_obstacle"], 3)])  # fmt: skip
    else:
        real, model = held["real"], held["model"]
        head = ["", "segmenter", "error model"]
        rows = [["pixel accuracy %", _pct(real["pixel_accuracy"], 2), _pct(model["pixel_accuracy"], 2)],
                ["mIoU %", _pct(real["miou"]), _pct(model["miou"])],
                ["pixels at confidence >= 0.95 %", _pct(real["share_confidence_ge_0_95"]),
                 _pct(model["share_confidence_ge_0_95"])]]  # fmt: skip
        for key, what in (("false_obstacle_share", ""), ("false_obstacle_share_beside_obstacle", ": beside an obstacle"),
                          ("false_obstacle_share_elsewhere", ": elsewhere")):  # fmt: skip
            if key in real:
                rows.append([f"pixels not of an obstacle labelled one{what} %", _pct(real[key], 3),
                             _pct(model[key], 3)])  # fmt: skip
        for lag, r, m in zip(fit["spatial_lags_px"], real["p_wrong_given_wrong_at_lag"],
                             model["p_wrong_given_wrong_at_lag"], strict=True):  # fmt: skip
            rows.append([f"P(wrong \\| wrong {lag} px away)", _f(r), _f(m)])
        rows.append(["P(wrong \\| wrong in the previous frame)", _f(real["p_wrong_given_wrong_next_frame"]),
                     _f(model["p_wrong_given_wrong_next_frame"])])  # fmt: skip
        ep = held.get("episode_pixel_error")
        if ep:
            rows.append([f"pixels wrong per episode %, median (p10-p90, {ep['real']['episodes']} episodes)",
                         *(f"{_pct(e['median'], 2)} ({_pct(e['p10'], 2)}-{_pct(e['p90'], 2)})"
                           for e in (ep["real"], ep["model"]))])  # fmt: skip
    return "\n".join([line, "", *_table(head, rows)]) + "\n"


RENDERERS = {"driving": render, "seg_scenarios": render_scenarios, "seg_classes": render_classes,
             "suite": render_suite, "closed_loop_study": render_study, "stereo_study": render_stereo,
             "attention_study": render_attention, "augmentation_study": render_augmentation,
             "pilot_variants": render_variants, "error_model": render_error_model}  # fmt: skip


def render_block(data: Any, options: dict[str, str], source: str, where: str = "table") -> str:
    """The Markdown of one block of any kind: the kind from ``options["kind"]`` or the content.

    Raises:
        InputError: the content fits no kind (or not the one asked), lacks a field its kind needs, or an
            option, name or column is wrong.
    """
    kind = source_kind(data, source, where, options.get("kind"))
    _check_options(options, kind, where)
    try:
        return RENDERERS[kind](data, {k: v for k, v in options.items() if k != "kind"}, source, where)
    except KeyError as e:
        raise InputError(f"{where}: {source} has no field {e.args[0]!r} that a {kind} table needs") from None


def _load(markdown: Path, name: str, where: str) -> Any:
    """The JSON that a block of ``markdown`` names (``name``, relative to the file); InputError naming
    it where it is missing or no JSON."""
    src = (markdown.parent / name).resolve()
    if not src.is_file():
        raise InputError(f"{where}: {name} does not exist (relative to {markdown.parent})")
    text = src.read_text(encoding="utf-8")
    try:
        if src.suffix == ".jsonl":  # one JSON document a line
            return [json.loads(line) for line in text.splitlines() if line.strip()]
        return json.loads(text)
    except json.JSONDecodeError as e:
        raise InputError(
            f"{where}: {name} is not JSON{' lines' if src.suffix == '.jsonl' else ''}: {e}"
        ) from None


def regenerate(markdown: Path) -> tuple[str, int]:
    """The file's text with every results block regenerated, and the number of blocks."""
    text = markdown.read_text(encoding="utf-8")
    count = 0

    def one(m: re.Match) -> str:
        nonlocal count
        count += 1
        where = f"{markdown}: results block {count}"
        names = m.group("src").split(",")
        data = (
            _load(markdown, names[0], where)
            if len(names) == 1
            else [_load(markdown, n, where) for n in names]
        )
        body = render_block(data, _options(m.group("opts"), where), m.group("src"), where)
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
