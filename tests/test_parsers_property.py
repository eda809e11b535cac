"""Property-based tests (hypothesis) of every file parser and the CLI's number arguments: a mutated
or random document either loads or raises an ``InputError`` that names the file; never another
exception (a traceback). The CLI turns ``InputError`` into exit 2."""

from __future__ import annotations

import argparse
import copy
from pathlib import Path
from typing import Any

import pytest
import yaml

hypothesis = pytest.importorskip("hypothesis")
from hypothesis import HealthCheck, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

from offroad_sim.cli import args as cli_args  # noqa: E402
from offroad_sim.errors import InputError  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
SETTINGS = settings(
    max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)


def _suite_doc() -> dict:
    doc = yaml.safe_load((ROOT / "envs" / "suites" / "braking.yaml").read_text())
    doc["cases"] = doc["cases"][:2] + [c for c in doc["cases"] if c["expect"] != "no_brake"][:1]
    return doc


def _load(kind: str, path: Path) -> Any:
    if kind == "scenario":
        from offroad_sim.world import load_scenario

        return load_scenario(path)
    if kind == "suite":
        from offroad_sim.eval.suites.spec import load_suite

        return load_suite(path)
    if kind == "campaign":
        from offroad_sim.eval.campaign.spec import load_campaign

        return load_campaign(path)
    if kind == "rig":
        from offroad_sim.sensors import load_rig

        return load_rig(path)
    from offroad_sim.perception.runtime.external import load_perception_config

    return load_perception_config(path)


BASES = {
    "scenario": lambda: yaml.safe_load((ROOT / "envs" / "rock_on_trail.yaml").read_text()),
    "suite": _suite_doc,
    "campaign": lambda: yaml.safe_load((ROOT / "envs" / "campaigns" / "default_rig.yaml").read_text()),
    "rig": lambda: yaml.safe_load((ROOT / "envs" / "rigs" / "zed2i.yaml").read_text()),
    "perception": lambda: yaml.safe_load(
        (ROOT / "examples" / "evaluate_your_segmenter" / "perception.yaml").read_text()
    ),
}

junk = st.one_of(
    st.none(),
    st.booleans(),
    st.integers(-(10**9), 10**9),
    st.floats(allow_nan=True, allow_infinity=True),
    st.text(max_size=8),
    st.lists(st.one_of(st.integers(-5, 5), st.text(max_size=3)), max_size=4),
    st.dictionaries(st.text(max_size=5), st.integers(-5, 5), max_size=2),
)


def _paths(doc: Any, prefix: tuple = ()) -> list[tuple]:
    """Every key path (dict keys and list indices) in ``doc``."""
    out = []
    items = doc.items() if isinstance(doc, dict) else enumerate(doc) if isinstance(doc, list) else []
    for k, v in items:
        out.append((*prefix, k))
        out += _paths(v, (*prefix, k))
    return out


def _mutate(doc: Any, path: tuple, op: str, value: Any) -> Any:
    doc = copy.deepcopy(doc)
    parent = doc
    for k in path[:-1]:
        parent = parent[k]
    key = path[-1]
    if op == "delete":
        del parent[key]
    elif op == "replace":
        parent[key] = value
    elif isinstance(parent, dict):  # "add": an unknown key beside it
        parent["zz_unknown_key"] = value
    else:
        parent.append(value)
    return doc


def _check_loads_or_names_the_file(kind: str, path: Path) -> None:
    try:
        _load(kind, path)
    except InputError as err:
        assert path.name in str(err), f"{kind}: the message does not name {path.name}: {err}"


@pytest.mark.parametrize("kind", sorted(BASES))
@SETTINGS
@given(data=st.data())
def test_a_mutated_document_loads_or_names_the_file(kind, data, tmp_path):
    base = BASES[kind]()
    path_choice = data.draw(st.sampled_from(_paths(base)), label="path")
    op = data.draw(st.sampled_from(("delete", "replace", "add")), label="op")
    doc = _mutate(base, path_choice, op, data.draw(junk, label="value"))
    file = tmp_path / f"mutated_{kind}.yaml"
    file.write_text(yaml.safe_dump(doc, sort_keys=False))
    _check_loads_or_names_the_file(kind, file)


@pytest.mark.parametrize("kind", sorted(BASES))
@SETTINGS
@given(text=st.one_of(st.text(max_size=60), st.builds(yaml.safe_dump, junk)))
def test_a_random_document_loads_or_names_the_file(kind, text, tmp_path):
    file = tmp_path / f"random_{kind}.yaml"
    file.write_text(text)
    _check_loads_or_names_the_file(kind, file)


@settings(max_examples=200, deadline=None)
@given(text=st.one_of(st.text(max_size=12), st.from_regex(r"-?\d{1,6}(:-?\d{1,6})?(\.\d)?", fullmatch=True)))
def test_number_and_seed_arguments_return_a_valid_value_or_a_clear_error(text):
    for parse, check in (
        (cli_args._seed_range, lambda r: isinstance(r, range) and 0 <= r.start < r.stop),
        (cli_args._positive_int, lambda v: isinstance(v, int) and v >= 1),
        (cli_args._non_negative_int, lambda v: isinstance(v, int) and v >= 0),
        (cli_args._camera_px, lambda v: isinstance(v, int) and 16 <= v <= 1024),
        (cli_args._latency, lambda v: v == "measured" or (isinstance(v, float) and 0 <= v < float("inf"))),
    ):
        try:
            value = parse(text)
        except argparse.ArgumentTypeError as err:  # argparse exits 2 with it
            assert "expected" in str(err), parse.__name__
        except InputError as err:  # --seeds is parsed in the command: exit 2 naming the flag
            assert parse is cli_args._seed_range and "--seeds" in str(err)
        else:
            assert check(value), (parse.__name__, text, value)


def test_a_suite_whose_default_scenario_is_null_names_the_file_and_key(tmp_path):
    # found by test_a_mutated_document_loads_or_names_the_file: a TypeError from pathlib before
    doc = _suite_doc()
    doc["defaults"]["scenario"] = None
    file = tmp_path / "null_scenario.yaml"
    file.write_text(yaml.safe_dump(doc))
    with pytest.raises(InputError, match=r"null_scenario\.yaml.*scenario.*expected a scenario name"):
        _load("suite", file)
