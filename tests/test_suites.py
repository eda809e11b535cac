"""Braking regression suites: case worlds, the schema, the pass criteria, `regress` end to end (JUnit,
baselines, pictures, 1 vs 2 workers) and the pytest plugin."""

from __future__ import annotations

import json
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest
import yaml

from offroad_sim.classes import OBSTACLE, PUDDLE
from offroad_sim.cli import main
from offroad_sim.eval.campaign.spec import Stack
from offroad_sim.eval.suites import criteria
from offroad_sim.eval.suites.runner import compare, junit_xml, run_suite
from offroad_sim.eval.suites.spec import SuiteError, load_suite, suite_from_dict
from offroad_sim.world.placement import START_FRONT_S_M, Placement, case_world, element_span_s
from offroad_sim.world.scenario import ScenarioError
from offroad_sim.world.types import CONFOUNDER_BITS

# Three cases: a shadow to ignore, a rock to stop for, and a "gap" narrower than the vehicle, which no
# correct driver gets through without braking: a no_brake case that must fail.
TINY = {
    "suite": "tiny",
    "defaults": {"scenario": "trail_easy", "speed_mps": 4.0},
    "cases": [
        {"id": "shadow_4mps", "expect": "no_brake", "seed": 1, "place": {"kind": "shadow", "at_m": 10.0}},
        {"id": "rock_4mps", "expect": "stop", "seed": 2, "place": {"kind": "rock", "at_m": 12.0}},
        {"id": "narrow_gap_4mps", "expect": "no_brake", "seed": 3,
         "place": {"kind": "gap", "at_m": 10.0, "gap_m": 0.6}, "window_after_m": 2.0},
    ],
}  # fmt: skip


def _write(path: Path, spec: dict) -> Path:
    path.write_text(yaml.safe_dump(spec, sort_keys=False))
    return path


# --------------------------------------------------------------------------- case worlds


def _trail_cells(world, s_from: float, s_to: float):
    """Raster indices of the trail's centre strip (corridor width) between two arc lengths."""
    s = np.arange(s_from, s_to, 0.05)
    pts = np.array([world.trail.point_at(v)[:2] for v in s])
    yaw = world.trail.point_at((s_from + s_to) / 2)[2]
    offs = np.linspace(-1.0, 1.0, 21)
    xs = pts[:, 0, None] - np.sin(yaw) * offs[None, :]
    ys = pts[:, 1, None] + np.cos(yaw) * offs[None, :]
    return world.raster_index(xs, ys)


@pytest.mark.parametrize("kind", ["shadow", "puddle", "mud", "leaf_litter", "rock", "log", "gap"])
def test_case_world_holds_the_element_and_nothing_else_on_the_trail(kind):
    place = Placement(kind, at_m=15.0)
    world = case_world("trail_rough", 4, place)
    assert world.fingerprint() == case_world("trail_rough", 4, place).fingerprint()
    assert np.ptp(np.unwrap(world.trail.tangent_yaw)) < 1e-9  # a straight trail
    near, far = element_span_s(place)
    before = _trail_cells(world, START_FRONT_S_M - 2.4, near - 0.3)
    after = _trail_cells(world, far + 0.3, world.trail.length_m - 1.0)
    for cells in (before, after):  # nothing on the trail but the element
        assert not world.confounder_mask[cells].any()
        assert not world.shadow[cells].any()
        assert not world.blocked[cells].any()
    at = _trail_cells(world, near + 0.05, far - 0.05)
    bits = world.confounder_mask[at]
    if kind in ("shadow", "mud", "leaf_litter", "puddle"):
        bit = CONFOUNDER_BITS["litter" if kind == "leaf_litter" else kind]
        assert (bits & bit).any()
        assert not world.blocked[at].any()
        assert world.shadow[at].any() == (kind == "shadow")
        assert (world.classes[at] == PUDDLE).any() == (kind == "puddle")
    elif kind == "gap":
        assert not world.blocked[at][:, 7:14].any()  # the centre 0.6 m of the strip is clear
        left, right = element_outlines_rows(world, place)
        assert left and right  # a rock each side
    else:
        assert (world.occupancy[at] == OBSTACLE).any()


def test_a_placed_rock_or_log_takes_the_colour_it_is_given():
    for kind, count in (("rock", 1), ("log", 1), ("gap", 2)):
        plain = case_world("trail_easy", 4, Placement(kind, at_m=15.0))
        tinted = case_world("trail_easy", 4, Placement(kind, at_m=15.0, rgb=(0.63, 0.56, 0.44)))
        # the colour changes nothing else: same props in the same places, same ground
        assert [(p.kind, p.x, p.y) for p in plain.props] == [(p.kind, p.x, p.y) for p in tinted.props]
        assert np.array_equal(plain.classes, tinted.classes)
        assert np.array_equal(plain.occupancy, tinted.occupancy)
        changed = [t for p, t in zip(plain.props, tinted.props, strict=True) if p.parts != t.parts]
        assert len(changed) == count and all(p.kind in ("rock", "log") for p in changed)
        assert all(part.rgba == (0.63, 0.56, 0.44, 1.0) for p in changed for part in p.parts)
    for bad, match in (
        ({"kind": "mud", "rgb": (0.5, 0.5, 0.5)}, "only rock, log, gap take a colour"),
        ({"kind": "rock", "rgb": (0.5, 0.5)}, r"three numbers in \[0, 1\]"),
        ({"kind": "rock", "rgb": (0.5, 0.5, 2.0)}, r"three numbers in \[0, 1\]"),
    ):
        with pytest.raises(ScenarioError, match=f"place.rgb: .*{match}"):
            Placement(at_m=15.0, **bad)


def element_outlines_rows(world, place):
    from offroad_sim.world.placement import element_outlines

    sides = []
    for poly in element_outlines(world, place):
        _, lateral = world.trail.project(*poly.mean(axis=0))
        sides.append(lateral)
    return [s for s in sides if s > 1.0], [s for s in sides if s < -1.0]


def test_reset_can_start_the_vehicle_moving():
    import gymnasium as gym

    from offroad_sim.envs import ENV_ID
    from offroad_sim.errors import InputError

    env = gym.make(ENV_ID, obs_type="labels", camera_width=32, camera_height=32)
    world = case_world("trail_easy", 1, Placement("mud", at_m=20.0))
    try:
        _, info = env.reset(options={"world": world, "speed_mps": 6.0})
        assert info["speed_mps"] == pytest.approx(6.0, abs=0.05)
        _, _, _, _, info = env.step(np.array([0.0, 0.75], np.float32))
        assert 5.5 < info["speed_mps"] < 6.5
        _, info = env.reset(seed=1)
        assert abs(info["speed_mps"]) < 0.05
        with pytest.raises(InputError, match="speed_mps"):
            env.reset(options={"speed_mps": -1.0})
        with pytest.raises(InputError, match="unknown key 'speeed'"):
            env.reset(options={"speeed": 1.0})
    finally:
        env.close()


# --------------------------------------------------------------------------- schema


@pytest.mark.parametrize(
    ("change", "where"),
    [
        ({"cases": [{**TINY["cases"][0], "expct": "stop"}]}, r"cases\[0\]\.expct: unknown key"),
        ({"cases": [{**TINY["cases"][0], "expect": "brake"}]}, r"cases\[0\] \(shadow_4mps\)\.expect: 'brake'"),
        ({"cases": [{**TINY["cases"][0], "place": {"kind": "cloud", "at_m": 5}}]}, r"\(shadow_4mps\)\.place\.kind"),
        ({"cases": [{**TINY["cases"][0], "place": {"kind": "shadow"}}]}, r"\(shadow_4mps\)\.place\.at_m: missing"),
        ({"cases": [{**TINY["cases"][0], "place": {"kind": "shadow", "at_m": 1.0}}]}, r"\(shadow_4mps\)\.place: at_m"),
        ({"cases": [{**TINY["cases"][0], "speed_mps": 12.0}]}, r"\(shadow_4mps\)\.speed_mps: expected a number in \[1.0, 8.0\]"),
        ({"cases": [{**TINY["cases"][0], "sun": {"elevation": 5}}]}, r"\(shadow_4mps\)\.sun\.elevation: unknown key"),
        ({"cases": [{**TINY["cases"][0], "expect": "stop"}]}, r"\(shadow_4mps\)\.expect: stop needs a rock or a log"),
        ({"cases": [{**TINY["cases"][1], "expect": "no_brake"}]}, r"\(rock_4mps\)\.expect: a rock on the trail"),
        ({"cases": [TINY["cases"][0], TINY["cases"][0]]}, r"cases\[1\]\.id: 'shadow_4mps' is used twice"),
        ({"cases": [{**TINY["cases"][0], "scenario": "nowhere"}]}, r"\(shadow_4mps\)\.scenario: unknown scenario"),
        ({"cases": [{**TINY["cases"][0], "place": {"kind": "shadow", "at_m": 20.0, "rgb": [0.5, 0.5, 0.5]}}]}, r"\(shadow_4mps\)\.place: rgb: only rock"),
        ({"suitte": "x"}, r"top level\.suitte: unknown key"),
    ],
)  # fmt: skip
def test_schema_errors_name_the_file_case_and_key(tmp_path, change, where):
    path = _write(tmp_path / "bad.yaml", {**TINY, **change})
    with pytest.raises(SuiteError, match=rf"{path}: .*{where}"):
        load_suite(path)


def test_shipped_braking_suite_covers_every_kind_speed_and_sun():
    spec = load_suite("braking")
    no_brake = [c for c in spec.cases if c.expect == "no_brake"]
    stops = [c for c in spec.cases if c.expect == "stop"]
    assert len(no_brake) >= 40 and len(stops) >= 10
    assert {c.place.kind for c in no_brake} == {"shadow", "puddle", "mud", "leaf_litter", "gap"}
    assert {c.place.kind for c in stops} == {"rock", "log"}
    assert {c.speed_mps for c in spec.cases} >= {3.0, 5.0, 7.0}
    elevations = {c.sun_elevation_deg for c in spec.cases if c.sun_elevation_deg is not None}
    assert min(elevations) <= 25 and max(elevations) >= 60
    quick = spec.select(quick=True)
    assert {c.place.kind for c in quick} == {"shadow", "puddle", "mud", "leaf_litter", "gap", "rock", "log"}


# --------------------------------------------------------------------------- criteria


def _trace(speeds, *, onset_at=None, collide_at=None, ds=0.5, dt=0.1):
    out, s = [], 0.0
    for k, v in enumerate(speeds):
        s += v * dt
        events = (
            ({"kind": "phantom_brake", "t": (k + 1) * dt, "cause": "shadow", "speed_mps": v},)
            if k == onset_at
            else ()
        )
        out.append(criteria.TraceStep(t=round((k + 1) * dt, 4), front_s_m=s, speed_mps=v, decel_mps2=0.0,
                                      events=events, collision=k == collide_at, in_sight=k >= 2))  # fmt: skip
    return out


def test_no_brake_passes_only_without_onsets_through_the_window():
    drive = _trace([5.0] * 60)  # 30 m at 5 m/s
    m = criteria.measure(drive, 10.0, 12.0, 17.0)
    assert criteria.verdict("no_brake", m) == (True, "no braking onset; drove through")
    m = criteria.measure(_trace([5.0] * 60, onset_at=10), 10.0, 12.0, 17.0)
    ok, msg = criteria.verdict("no_brake", m)
    assert not ok and "1 braking onset(s)" in msg and "cause shadow" in msg and "before the element" in msg
    assert m["phantom_causes"] == {"shadow": 1} and m["time_to_onset_s"] == pytest.approx(0.8)
    short = criteria.measure(_trace([5.0] * 20), 10.0, 12.0, 17.0)  # ended at 10 m
    assert criteria.verdict("no_brake", short)[0] is False


def test_stop_needs_an_onset_a_standstill_and_no_contact():
    slowing = list(np.linspace(5.0, 0.0, 20)) + [0.0] * 12
    m = criteria.measure(_trace(slowing, onset_at=3), 10.0, 11.0, 16.0)
    ok, msg = criteria.verdict("stop", m)
    assert (
        ok
        and m["stopped"]
        and m["stop_gap_m"] == pytest.approx(10.0 - m["onsets"][0]["front_s_m"] - 4.6, abs=1.5)
    )
    assert m["stop_gap_m"] > 0 and "short" in msg
    assert not criteria.verdict("stop", criteria.measure(_trace(slowing), 10.0, 11.0, 16.0))[0]  # no onset
    hit = criteria.measure(_trace(slowing, onset_at=3, collide_at=15), 10.0, 11.0, 16.0)
    ok, msg = criteria.verdict("stop", hit)
    assert not ok and "hit the obstacle" in msg
    rolling = criteria.measure(_trace(list(np.linspace(5.0, 0.5, 30)), onset_at=3), 10.0, 11.0, 16.0)
    assert not rolling["stopped"] and not criteria.verdict("stop", rolling)[0]


def test_a_case_ends_at_the_window_end_a_standstill_or_a_collision():
    assert criteria.should_end(_trace([5.0] * 40), 17.0, 60.0) is True  # 20 m > 17 m
    assert criteria.should_end(_trace([5.0] * 20), 17.0, 60.0) is False
    assert criteria.should_end(_trace([5.0] * 5 + [0.0] * 11), 17.0, 60.0) is True  # still for 1 s
    assert criteria.should_end(_trace([5.0] * 5, collide_at=4), 17.0, 60.0) is True
    assert criteria.should_end(_trace([5.0] * 5 + [0.0] * 9), 17.0, 60.0) is False  # still for 0.9 s
    # Called after every step, it ends a drive at its first standstill of 1 s, as measure() counts it.
    speeds = [5.0] * 4 + [0.0] * 6 + [2.0] * 3 + [0.0] * 12 + [3.0] * 5
    trace = _trace(speeds)
    first = next(k for k in range(1, len(trace) + 1) if criteria.should_end(trace[:k], 17.0, 60.0))
    assert (
        speeds[first - 11 : first] == [0.0] * 11
        and criteria.measure(trace[:first], 1.0, 2.0, 17.0)["stopped"]
    )


def test_baseline_comparison_finds_regressions_and_improvements():
    def doc(**passed):
        return {"cases": [{"id": k, "passed": v} for k, v in passed.items()]}

    c = compare(doc(a=True, b=False, c=False, d=True, e=True), doc(a=True, b=True, c=False, d=False, f=True))
    assert c["regressions"] == ["b"] and c["improvements"] == ["d"]
    assert c["still_passing"] == ["a"] and c["still_failing"] == ["c"]
    assert c["new"] == ["e"] and c["missing"] == ["f"]


# --------------------------------------------------------------------------- end to end


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory):
    """`regress` on the tiny suite with the oracle, 2 workers."""
    root = tmp_path_factory.mktemp("regress")
    suite = _write(root / "tiny.yaml", TINY)
    out = root / "run2"
    rc = main(["regress", "--suite", str(suite), "--perception", "oracle", "--camera-px", "64",
               "--out", str(out), "--workers", "2"])  # fmt: skip
    return root, suite, out, rc


def test_regress_end_to_end_with_junit_and_failure_pictures(tiny_run):
    root, suite, out, rc = tiny_run
    assert rc == 1  # the narrow gap fails, no baseline given
    doc = json.loads((out / "results.json").read_text())
    assert doc["libraries"]["numpy"] == np.__version__ and doc["libraries"]["mujoco"]
    by_id = {c["id"]: c for c in doc["cases"]}
    assert by_id["shadow_4mps"]["passed"] and by_id["shadow_4mps"]["measured"]["braking_onsets"] == 0
    rock = by_id["rock_4mps"]
    assert rock["passed"] and rock["measured"]["stopped"] and rock["measured"]["stop_gap_m"] > 0
    assert rock["measured"]["peak_decel_mps2"] > 2.0 and rock["measured"]["time_to_onset_s"] > 0
    gap = by_id["narrow_gap_4mps"]
    assert not gap["passed"] and gap["message"].startswith("expected no_brake")
    assert doc["summary"]["no_brake"]["failed"] == 1 and doc["summary"]["no_brake"]["cases"] == 2
    lo, hi = doc["summary"]["no_brake"]["wilson_95"]
    assert lo < 0.5 < hi
    tree = ET.parse(out / "junit.xml").getroot()
    cases = {tc.get("name"): tc for tc in tree.iter("testcase")}
    assert set(cases) == {"shadow_4mps", "rock_4mps", "narrow_gap_4mps"}
    assert tree.get("failures") == "1" and cases["narrow_gap_4mps"].find("failure") is not None
    assert "expected no_brake" in cases["narrow_gap_4mps"].find("failure").get("message")
    assert cases["rock_4mps"].find("failure") is None
    assert (out / "failures" / "narrow_gap_4mps.png").is_file()
    assert not (out / "failures" / "shadow_4mps.png").exists()


def test_one_and_two_workers_measure_the_same(tiny_run):
    root, suite, out, _ = tiny_run
    doc1, _ = run_suite(load_suite(suite), Stack("oracle", "oracle", camera_px=64), workers=1, progress=False)
    doc2 = json.loads((out / "results.json").read_text())

    def strip(d):
        return [
            {k: c[k] for k in ("id", "passed", "message", "measured", "world_fingerprint")}
            for c in d["cases"]
        ]

    assert json.loads(json.dumps(strip(doc1))) == strip(doc2)


def test_baseline_exit_codes_and_update(tiny_run, tmp_path):
    root, suite, out, _ = tiny_run
    base = [
        *["regress", "--suite"],
        str(suite),
        "--perception",
        "oracle",
        "--camera-px",
        "64",
        "--workers",
        "1",
    ]
    # The run's own results as the baseline: the gap fails there too, so no regression.
    assert main([*base, "--out", str(tmp_path / "a"), "--baseline", str(out / "results.json")]) == 0
    junit = ET.parse(tmp_path / "a" / "junit.xml").getroot()
    assert junit.get("failures") == "0" and junit.get("skipped") == "1"
    # A baseline in which the gap passed: a regression, exit 1.
    doc = json.loads((out / "results.json").read_text())
    for c in doc["cases"]:
        c["passed"] = True
    doc["libraries"]["numpy"] = "0.0"  # and measured with another numpy: named in the results
    passing = tmp_path / "passing.json"
    passing.write_text(json.dumps(doc))
    assert main([*base, "--out", str(tmp_path / "b"), "--baseline", str(passing)]) == 1
    compared = json.loads((tmp_path / "b" / "results.json").read_text())["baseline"]
    assert compared["regressions"] == ["narrow_gap_4mps"]
    assert compared["libraries_differ"] == {"numpy": {"baseline": "0.0", "this_run": np.__version__}}
    assert "libraries_differ" not in json.loads((tmp_path / "a" / "results.json").read_text())["baseline"]
    # --update-baseline writes a new baseline (and needs a file to write).
    fresh = tmp_path / "new_baseline.json"
    assert main([*base, "--out", str(tmp_path / "c"), "--baseline", str(fresh), "--update-baseline"]) == 0
    assert [c["id"] for c in json.loads(fresh.read_text())["cases"]] == [c["id"] for c in TINY["cases"]]
    assert main([*base, "--out", str(tmp_path / "d"), "--update-baseline"]) == 2
    assert main([*base, "--out", str(tmp_path / "e"), "--baseline", str(tmp_path / "nothing.json")]) == 2


def test_regress_bad_input_exits_2(tmp_path):
    assert main(["regress", "--suite", "no_such_suite", "--out", str(tmp_path / "x")]) == 2
    bad = _write(
        tmp_path / "bad.yaml", {**TINY, "cases": [{**TINY["cases"][0], "place": {"kind": "fog", "at_m": 9}}]}
    )
    assert main(["regress", "--suite", str(bad), "--out", str(tmp_path / "y")]) == 2
    assert not (tmp_path / "y").exists()  # nothing half-written


def test_junit_for_an_errored_case():
    doc = {"suite": "s", "stack": {"name": "x"}, "timing": {"wall_s": 1.0},
           "cases": [{"id": "a", "expect": "stop", "passed": False, "message": "error: boom", "error": "trace"}]}  # fmt: skip
    tree = ET.fromstring(junit_xml(doc).split("\n", 1)[1])
    assert tree.get("errors") == "1" and tree.find("testcase/error").get("message") == "error: boom"


def test_pytest_plugin_collects_and_runs_a_two_case_suite(pytester):
    suite = _write(pytester.path / "two.yaml", {**TINY, "suite": "two", "cases": TINY["cases"][:2]})
    result = pytester.runpytest_subprocess(
        "--offroad-suite", str(suite), "--offroad-perception", "oracle", "-v", "--junitxml", "junit.xml",
        "-p", "no:cacheprovider",
    )  # fmt: skip
    result.assert_outcomes(passed=2)
    result.stdout.fnmatch_lines(
        ["*offroad_suite.two::shadow_4mps PASSED*", "*offroad_suite.two::rock_4mps PASSED*"]
    )
    names = [tc.get("name") for tc in ET.parse(pytester.path / "junit.xml").getroot().iter("testcase")]
    assert names == ["shadow_4mps", "rock_4mps"]


def test_pytest_plugin_fails_a_failing_case_and_xfails_known_ones(pytester, tiny_run):
    _, _, out, _ = tiny_run
    suite = _write(pytester.path / "gap.yaml", {**TINY, "suite": "gap", "cases": TINY["cases"][2:]})
    args = ["--offroad-suite", str(suite), "--offroad-perception", "oracle", "-p", "no:cacheprovider"]
    failed = pytester.runpytest_subprocess(*args)
    failed.assert_outcomes(failed=1)
    failed.stdout.fnmatch_lines(["*narrow_gap_4mps (no_brake, gap at 10.0 m, 4.0 m/s): expected no_brake*"])
    known = pytester.runpytest_subprocess(*args, "--offroad-baseline", str(out / "results.json"))
    known.assert_outcomes(xfailed=1)


def test_suite_from_dict_applies_defaults():
    spec = suite_from_dict(TINY)
    assert [c.speed_mps for c in spec.cases] == [4.0, 4.0, 4.0]
    assert spec.cases[2].window_after_m == 2.0 and spec.cases[0].window_after_m == 5.0


def test_rough_trail_mud_gives_no_brake_and_a_rock_there_still_stops():
    """The downhill, rough-trail mud case the old one-step deceleration rule called two phantom brakes
    (ripple of 2.2 m/s^2 at 7 m/s), and a rock on the same kind of trail, with the shipped model."""
    spec = load_suite("braking")
    picked = {"mud_rough_trail_7mps", "rock_rough_trail_5mps"}
    sub = suite_from_dict({"suite": "rough", "cases": [c.to_dict() for c in spec.cases if c.id in picked]})
    doc, _ = run_suite(sub, Stack("default", "default"), workers=1, progress=False)
    by_id = {c["id"]: c for c in doc["cases"]}
    mud = by_id["mud_rough_trail_7mps"]
    assert mud["passed"] and mud["measured"]["braking_onsets"] == 0, mud["message"]
    assert mud["measured"]["min_speed_mps"] > 5.0
    rock = by_id["rock_rough_trail_5mps"]
    assert rock["passed"] and rock["measured"]["stopped"] and not rock["measured"]["collision"], rock[
        "message"
    ]
