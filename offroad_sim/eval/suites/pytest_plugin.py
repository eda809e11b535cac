"""pytest plugin (entry point ``pytest11``): a braking suite's cases as tests in your own test run.

    pytest --offroad-suite braking --offroad-perception runs/my_model [--offroad-baseline FILE]
           [--offroad-workers 2] [--offroad-quick] [--offroad-out DIR] --junitxml report.xml

collects one test per case, ``offroad_suite.<suite>::<case id>``. The cases run once, in parallel
worker processes, when the first of them runs; each test then passes or fails with the case's
verdict (expected vs measured). With a baseline, a case that fails there too is an expected
failure (xfail), so only regressions fail the run. Without ``--offroad-suite`` the plugin does
nothing.
"""

from __future__ import annotations

import argparse
from typing import Any

import pytest

from offroad_sim.sensors.rig import DEFAULT_RIG

_RESULTS = pytest.StashKey[dict]()


def pytest_addoption(parser: pytest.Parser) -> None:
    group = parser.getgroup("offroad-sim", "offroad-sim braking regression suite")
    group.addoption("--offroad-suite", default=None, help="suite name (braking) or a suite .yaml file")
    group.addoption(
        "--offroad-perception",
        default="default",
        help="oracle, default, a checkpoint folder, FILE.onnx, FILE.pt or package.module:factory",
    )
    group.addoption(
        "--offroad-perception-config", default=None, help="a model file's or entry point's perception.yaml"
    )
    group.addoption("--offroad-hazard-memory", type=int, default=None, help="pilot hazard memory [frames]")
    group.addoption("--offroad-hazard-min-confidence", type=float, default=None, help="pilot confidence gate")
    group.addoption("--offroad-hazard-needs-rise", action=argparse.BooleanOptionalAction, default=None,
                    help="pilot: predicted hazards brake only where depth shows them rising (default: "
                    "on under rigs that measure depth)")  # fmt: skip
    group.addoption("--offroad-rig", default=DEFAULT_RIG, help="sensor rig: a preset (ideal, d435, zed2i, "
                    f"multisense_s21) or a rig file (default: {DEFAULT_RIG})")  # fmt: skip
    group.addoption("--offroad-baseline", default=None, help="an earlier results.json: only regressions fail")
    group.addoption("--offroad-workers", type=int, default=1, help="worker processes for the cases")
    group.addoption("--offroad-quick", action="store_true", help="only the suite's quick cases")
    group.addoption("--offroad-out", default=None, help="also write results.json, junit.xml, failures/ here")


class BrakingCaseFailure(AssertionError):
    """A case's verdict: expected vs measured."""


class BrakingSuite(pytest.Collector):
    """The suite file's cases, one :class:`BrakingCase` each."""

    def __init__(self, *, spec, **kwargs: Any) -> None:
        super().__init__(**kwargs)
        self.spec = spec

    def collect(self):
        quick = self.config.getoption("offroad_quick")
        for case in self.spec.select(quick):
            yield BrakingCase.from_parent(self, name=case.id, nodeid=f"{self.nodeid}::{case.id}", case=case)


class BrakingCase(pytest.Item):
    """One case; runs the whole suite on first use (all cases in parallel) and reads its entry."""

    def __init__(self, *, case, **kwargs: Any) -> None:
        super().__init__(**kwargs)
        self.case = case

    def runtest(self) -> None:
        results = _suite_results(self.config, self.parent.spec)
        entry = results["cases"][self.case.id]
        if entry["passed"]:
            return
        if self.case.id in results["known_failures"]:
            pytest.xfail(f"fails in the baseline too: {entry['message']}")
        raise BrakingCaseFailure(entry["message"])

    def repr_failure(self, excinfo, style=None):
        if isinstance(excinfo.value, BrakingCaseFailure):
            return f"{self.case.id} ({self.case.expect}, {self.case.place.kind} at {self.case.place.at_m} m, {self.case.speed_mps} m/s): {excinfo.value}"
        return super().repr_failure(excinfo, style)

    def reportinfo(self):
        return self.parent.spec.source, None, f"{self.parent.spec.name}::{self.case.id}"


def _stack(config: pytest.Config):
    from offroad_sim.rollout.stack import stack_from_dict

    raw = {"name": "pytest", "perception": config.getoption("offroad_perception"),
           "perception_config": config.getoption("offroad_perception_config"),
           "hazard_memory": config.getoption("offroad_hazard_memory"),
           "hazard_min_confidence": config.getoption("offroad_hazard_min_confidence"),
           "hazard_needs_rise": config.getoption("offroad_hazard_needs_rise"),
           "rig": config.getoption("offroad_rig")}  # fmt: skip
    return stack_from_dict(raw, "--offroad-perception")


def _suite_results(config: pytest.Config, spec) -> dict[str, Any]:
    if _RESULTS in config.stash:
        return config.stash[_RESULTS]
    from offroad_sim.eval.suites.runner import compare, load_results, run_suite, write_outputs

    doc, frames = run_suite(spec, _stack(config), quick=config.getoption("offroad_quick"),
                            workers=config.getoption("offroad_workers"), progress=False)  # fmt: skip
    comparison = None
    if config.getoption("offroad_baseline"):
        comparison = compare(doc, load_results(config.getoption("offroad_baseline")))
    if config.getoption("offroad_out"):
        write_outputs(config.getoption("offroad_out"), doc, frames, comparison)
    config.stash[_RESULTS] = {
        "cases": {c["id"]: c for c in doc["cases"]},
        "known_failures": set(comparison["still_failing"]) if comparison else set(),
    }
    return config.stash[_RESULTS]


def pytest_collection_modifyitems(session: pytest.Session, config: pytest.Config, items: list) -> None:
    name = config.getoption("offroad_suite")
    if not name:
        return
    from offroad_sim.errors import InputError
    from offroad_sim.eval.suites.spec import load_suite

    try:
        spec = load_suite(name)
    except InputError as err:
        raise pytest.UsageError(f"--offroad-suite: {err}") from None
    node = f"offroad_suite.{spec.name}"
    suite = BrakingSuite.from_parent(session, name=node, nodeid=node, spec=spec)
    items.extend(suite.collect())
