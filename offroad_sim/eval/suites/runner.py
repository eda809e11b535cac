"""Runs a braking suite: every case through the one episode runner, in the shared worker pool.

``run_suite`` gives the results document (``results.json``): one entry per case with its
verdict and measurements, and a summary with the false-activation rate and its Wilson 95 %
interval. ``compare`` checks it against a baseline (any earlier ``results.json``);
``write_outputs`` writes ``results.json``, ``junit.xml`` and a picture of each failed case.

Each case runs in a worker process that keeps one env and one driver per stack between cases
(the segmenter loads once per worker); the pilot's state is cleared at every reset, and the
numbers a case measures are the same with 1 or N workers and from run to run.
"""

from __future__ import annotations

import math
import time
import xml.etree.ElementTree as ET
from dataclasses import asdict
from pathlib import Path
from typing import Any

import numpy as np

from offroad_sim.errors import InputError
from offroad_sim.eval.suites import criteria
from offroad_sim.eval.suites.spec import Case, SuiteSpec
from offroad_sim.io import atomic_write, library_versions, utc_date, write_json, write_png
from offroad_sim.rollout import Stack, make_driver, run_driver, run_jobs

SIGHT_MIN_PX = 2.0  # an element is in sight once it spans this many pixels across [px]
_WORKER: dict[str, Any] = {}  # per process: env per camera size, driver per stack key


def _env(stack: Stack):
    """The worker's env for a stack's camera size and rig (kept between cases)."""
    import gymnasium as gym

    from offroad_sim.envs import ENV_ID

    rig = stack.sensor_rig()
    key = f"env/{stack.camera_px}/{rig}"
    if key not in _WORKER:
        _WORKER[key] = gym.make(ENV_ID, obs_type="dict", camera_width=stack.camera_px,
                                camera_height=stack.camera_px, rig=rig)  # fmt: skip
    return _WORKER[key]


def _driver(stack: Stack):
    key = f"driver/{stack.key}"
    if key not in _WORKER:
        _WORKER[key] = make_driver(stack)
    return _WORKER[key]


def _span_m(case: Case) -> float:
    """The element's extent across the line of sight [m]: a shadow's band, a puddle's width, a rock's
    diameter (a log: its thickness, the smallest)."""
    kind, size = case.place.kind, case.place.size_m
    if kind == "shadow":
        return 3.0
    return 2.0 * float(size) if kind in ("rock", "log", "gap") else float(size)


def _in_sight(camera, span_m: float, centre: tuple[float, float], info: dict[str, Any]) -> bool:
    """The element's centre within the horizontal field of view, spanning >= SIGHT_MIN_PX across."""
    dx, dy = centre[0] - info["x"], centre[1] - info["y"]
    c, s = math.cos(info["yaw"]), math.sin(info["yaw"])
    ahead = c * dx + s * dy - camera.forward_m
    left = -s * dx + c * dy
    if ahead <= 0.5:
        return False
    in_fov = abs(math.atan2(left, ahead)) <= math.radians(camera.fovx_deg) / 2.0
    return in_fov and span_m / math.hypot(ahead, left) * camera.focal_px >= SIGHT_MIN_PX


def case_job(job: dict[str, Any]) -> dict[str, Any]:
    """One case (runs in a worker): builds its world, drives it with the stack, measures it."""
    from offroad_sim.control.trail_controller import ControllerConfig
    from offroad_sim.envs.scoring import DecelerationMeter
    from offroad_sim.vehicle import CORRIDOR
    from offroad_sim.world.placement import START_FRONT_S_M, case_world, element_span_s

    case: Case = job["case"]
    stack: Stack = job["stack"]
    t0 = time.perf_counter()
    world = case_world(case.scenario, case.seed, case.place, sun_elevation_deg=case.sun_elevation_deg,
                       sun_azimuth_deg=case.sun_azimuth_deg)  # fmt: skip
    env = _env(stack)
    driver = _driver(stack)
    driver.controller_config = ControllerConfig(cruise_speed_mps=case.speed_mps)
    near_s, far_s = (s - START_FRONT_S_M for s in element_span_s(case.place))
    window_end = far_s + case.window_after_m
    limit = criteria.time_limit_s(case.place.at_m, case.place.depth_m, case.window_after_m, case.speed_mps)
    cx, cy, _ = world.trail.point_at(START_FRONT_S_M + (near_s + far_s) / 2)
    camera, span = env.unwrapped.camera, _span_m(case)
    trace: list[criteria.TraceStep] = []
    frames: dict[str, dict[str, np.ndarray]] = {}
    meter = DecelerationMeter()

    def on_step(view) -> None:
        info = view.info
        s_rear, _ = world.trail.project(info["x"], info["y"])
        if view.index == 0:
            meter.reset(0.0, case.speed_mps, float(view.obs_before["state"][2]))
        decel = meter.update(info["time_s"], info["speed_mps"], info["pitch_rad"])
        trace.append(criteria.TraceStep(
            t=round(float(info["time_s"]), 4), front_s_m=s_rear + CORRIDOR.front_offset_m - START_FRONT_S_M,
            speed_mps=float(info["speed_mps"]), decel_mps2=float(decel), events=tuple(info["events"]),
            collision=bool(info["collision"]), in_sight=_in_sight(camera, span, (cx, cy), info),
        ))  # fmt: skip
        onset = any(ev["kind"] in criteria.ONSET_KINDS for ev in info["events"])
        step = getattr(driver, "last_step", None)
        if step is not None:  # the frame the driver acted on, what it predicted, the truth
            shot = {"rgb": view.obs_before["rgb"], "predicted": step.segmentation.labels,
                    "truth": view.obs_before["labels"][..., 0], "t": float(info["time_s"])}  # fmt: skip
            if onset and "onset" not in frames:
                frames["onset"] = shot
            frames["last"] = shot

    rec = run_driver(env, driver, options={"world": world, "speed_mps": case.speed_mps}, on_step=on_step,
                     until=lambda _view: criteria.should_end(trace, window_end, limit))  # fmt: skip
    measured = criteria.measure(trace, near_s, far_s, window_end)
    passed, message = criteria.verdict(case.expect, measured)
    return {"id": case.id, "passed": passed, "message": message, "measured": measured, "steps": rec.steps,
            "world_fingerprint": world.fingerprint(), "wall_s": time.perf_counter() - t0,
            "frames": frames if not passed else {}}  # fmt: skip


def run_suite(
    spec: SuiteSpec,
    stack: Stack,
    *,
    quick: bool = False,
    workers: int = 1,
    progress: bool = True,
) -> tuple[dict[str, Any], dict[str, dict]]:
    """Runs the suite's cases (or its quick subset) with ``stack``.

    Returns the results document and, per failed case id, the frames to draw.
    """
    from offroad_sim import __version__
    from offroad_sim.eval.report.stats import wilson

    cases = spec.select(quick)
    if not cases:
        raise InputError(f"{spec.source}: --quick: no case is marked quick: true")
    t0 = time.perf_counter()
    results: list[dict[str, Any] | None] = [None] * len(cases)
    jobs = [{"case": c, "stack": stack} for c in cases]
    for i, res in run_jobs(
        case_job, jobs, workers=workers, progress=progress, desc=f"suite {spec.name}", unit="case"
    ):
        results[i] = res
    entries, frames = [], {}
    for case, res in zip(cases, results, strict=True):
        entry = {**case.to_dict(), "passed": False, "message": "", "measured": None}
        if res is None or "error" in res:
            entry["message"] = f"error: {(res or {}).get('error', 'no result')}"
            entry["error"] = (res or {}).get("traceback")
        else:
            entry.update(passed=res["passed"], message=res["message"], measured=res["measured"],
                         world_fingerprint=res["world_fingerprint"], steps=res["steps"])  # fmt: skip
            if res["frames"]:
                frames[case.id] = res["frames"]
        entries.append(entry)
    no_brake = [e for e in entries if e["expect"] == "no_brake"]
    stops = [e for e in entries if e["expect"] == "stop"]
    false_act = sum(not e["passed"] for e in no_brake)
    lo, hi = wilson(false_act, len(no_brake))
    summary = {
        "cases": len(entries),
        "passed": sum(e["passed"] for e in entries),
        "failed": sum(not e["passed"] for e in entries),
        "failed_ids": [e["id"] for e in entries if not e["passed"]],
        "no_brake": {
            "cases": len(no_brake),
            "failed": false_act,
            "false_activation_rate": false_act / len(no_brake) if no_brake else None,
            "wilson_95": [lo, hi],
        },  # fmt: skip
        "stop": {
            "cases": len(stops),
            "failed": sum(not e["passed"] for e in stops),
            "missed_stop_rate": sum(not e["passed"] for e in stops) / len(stops) if stops else None,
            "wilson_95": list(wilson(sum(not e["passed"] for e in stops), len(stops))),
        },  # fmt: skip
    }
    doc = {
        "suite": spec.name,
        "source": _shown_source(spec.source),
        "quick": quick,
        "stack": {**asdict(stack), "key": stack.key},
        "package_version": __version__,
        "measured": utc_date(),  # UTC date of the run
        "libraries": library_versions(),  # what measured it: other versions may move measurements a little
        "criteria": {
            "standstill_mps": criteria.STANDSTILL_MPS,
            "standstill_hold_s": criteria.STANDSTILL_HOLD_S,
            "definitions": "offroad_sim.eval.suites.criteria",
        },  # fmt: skip
        "summary": summary,
        "cases": entries,
        "timing": {"wall_s": time.perf_counter() - t0, "workers": workers},
    }
    return doc, frames


def _shown_source(source: str) -> str:
    """A shipped suite as ``envs/suites/NAME.yaml`` (wherever the package lies), else the path given."""
    from offroad_sim.resources import data_dir

    try:
        return str(Path("envs") / Path(source).resolve().relative_to(data_dir("envs").resolve()))
    except ValueError:
        return source


def load_results(path: str | Path) -> dict[str, Any]:
    """Reads a ``results.json`` (a baseline).

    Raises:
        InputError: missing, unreadable or not a suite results file.
    """
    import json

    path = Path(path)
    try:
        doc = json.loads(path.read_text())
    except OSError as err:
        raise InputError(f"--baseline: cannot read {path} ({err.strerror})") from None
    except json.JSONDecodeError as err:
        raise InputError(f"--baseline: {path} is not JSON ({err})") from None
    if (
        not isinstance(doc, dict)
        or not isinstance(doc.get("cases"), list)
        or not all(isinstance(c, dict) and "id" in c and "passed" in c for c in doc["cases"])
    ):
        raise InputError(f"--baseline: {path} is not a regress results.json (needs cases[].id and .passed)")
    return doc


def compare(current: dict[str, Any], baseline: dict[str, Any]) -> dict[str, list[str]]:
    """Case ids by change against a baseline: regressions (passed there, fail now), improvements,
    unchanged passes and failures, and cases new here or missing here."""
    before = {c["id"]: bool(c["passed"]) for c in baseline["cases"]}
    now = {c["id"]: bool(c["passed"]) for c in current["cases"]}
    return {
        "regressions": [i for i, ok in now.items() if i in before and before[i] and not ok],
        "improvements": [i for i, ok in now.items() if i in before and not before[i] and ok],
        "still_passing": [i for i, ok in now.items() if i in before and before[i] and ok],
        "still_failing": [i for i, ok in now.items() if i in before and not before[i] and not ok],
        "new": [i for i in now if i not in before],
        "missing": [i for i in before if i not in now],
    }


def junit_xml(doc: dict[str, Any], comparison: dict[str, list[str]] | None = None) -> str:
    """JUnit XML: one testcase per case (its id as the name). With a baseline comparison, a case
    that also failed in the baseline is reported as skipped, so that CI fails on regressions only."""
    known = set(comparison["still_failing"]) if comparison else set()
    cases = doc["cases"]
    failures = sum(1 for c in cases if not c["passed"] and c["id"] not in known and "error" not in c)
    errors = sum(1 for c in cases if "error" in c)
    suite = ET.Element("testsuite", name=f"offroad_sim.{doc['suite']}", tests=str(len(cases)),
                       failures=str(failures), errors=str(errors), skipped=str(len(known)),
                       time=f"{doc['timing']['wall_s']:.3f}")  # fmt: skip
    props = ET.SubElement(suite, "properties")
    for key, value in doc["stack"].items():
        ET.SubElement(props, "property", name=f"stack.{key}", value=str(value))
    for c in cases:
        tc = ET.SubElement(
            suite, "testcase", classname=f"offroad_sim.{doc['suite']}.{c['expect']}", name=c["id"]
        )
        if "error" in c:
            ET.SubElement(tc, "error", message=c["message"]).text = c.get("error") or ""
        elif not c["passed"] and c["id"] in known:
            ET.SubElement(tc, "skipped", message=f"fails in the baseline too: {c['message']}")
        elif not c["passed"]:
            ET.SubElement(tc, "failure", message=c["message"], type="BrakingCaseFailure").text = c["message"]
    ET.indent(suite)
    return '<?xml version="1.0" encoding="utf-8"?>\n' + ET.tostring(suite, encoding="unicode") + "\n"


def failure_picture(case_id: str, message: str, frames: dict[str, dict]) -> np.ndarray:
    """RGB, predicted labels, overlay and ground-truth labels at the first onset (else the last
    frame), 3x enlarged, with the verdict written above."""
    import cv2

    from offroad_sim.classes import colorize
    from offroad_sim.viz.plots import overlay

    shot = frames.get("onset") or frames["last"]
    which = "first braking onset" if "onset" in frames else "last frame"
    panels = [shot["rgb"], colorize(shot["predicted"]), overlay(shot["rgb"], shot["predicted"], 0.45),
              colorize(shot["truth"])]  # fmt: skip
    h, w = shot["rgb"].shape[:2]
    row = np.concatenate([cv2.resize(p, (3 * w, 3 * h), interpolation=cv2.INTER_NEAREST) for p in panels], 1)
    band = np.full((54, row.shape[1], 3), 255, np.uint8)
    lines = [f"{case_id}: {which}, t={shot['t']:.1f} s   (camera | predicted | overlay | ground truth)",
             message[:150]]  # fmt: skip
    for k, text in enumerate(lines):
        cv2.putText(band, text, (6, 20 + 24 * k), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (0, 0, 0), 1, cv2.LINE_AA)
    return np.concatenate([band, row], 0)


def write_outputs(out_dir: str | Path, doc: dict[str, Any], frames: dict[str, dict],
                  comparison: dict[str, list[str]] | None = None) -> list[Path]:  # fmt: skip
    """Writes ``results.json``, ``junit.xml`` and ``failures/<id>.png``, each atomically."""
    out = Path(out_dir)
    written = []
    messages = {c["id"]: c["message"] for c in doc["cases"]}
    for case_id, shots in frames.items():
        written.append(
            write_png(out / "failures" / f"{case_id}.png", failure_picture(case_id, messages[case_id], shots))
        )
    written.append(atomic_write(out / "junit.xml", lambda p: p.write_text(junit_xml(doc, comparison))))
    written.append(write_json(out / "results.json", doc))
    return written
