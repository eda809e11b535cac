"""The documentation site builds strictly, and the README stays a short page for newcomers."""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
README_MAX_LINES = 250
PROCESS_WORDS = re.compile(r"\b(session|issue)s?\s*#?\s*\d+", re.IGNORECASE)


def test_mkdocs_builds_strictly(tmp_path):
    pytest.importorskip("mkdocs")
    env = {**os.environ, "NO_MKDOCS_2_WARNING": "1"}  # Material's banner about MkDocs 2, not a build warning
    build = subprocess.run(
        [sys.executable, "-m", "mkdocs", "build", "--strict", "--site-dir", str(tmp_path / "site")],
        cwd=ROOT, capture_output=True, text=True, timeout=300, env=env,
    )  # fmt: skip
    assert build.returncode == 0, build.stdout[-3000:] + build.stderr[-3000:]


def test_readme_is_short_and_names_no_process_steps():
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    assert len(text.splitlines()) <= README_MAX_LINES
    assert PROCESS_WORDS.search(text) is None, PROCESS_WORDS.search(text).group(0)


def test_every_result_table_matches_the_summary_it_names():
    from offroad_sim.eval.report.tables import default_files, update

    res = update(default_files(ROOT), check=True)
    assert res["blocks"] >= 4
    assert res["drifted"] == [], f"run `offroad-sim tables` and commit: {res['drifted']}"


def test_a_table_that_differs_from_its_summary_is_caught_and_regenerated(tmp_path):
    import json
    import shutil

    from offroad_sim.cli import main
    from offroad_sim.errors import InputError
    from offroad_sim.eval.report.tables import update

    shutil.copytree(ROOT / "docs" / "campaign_default_rig", tmp_path / "run")
    page = tmp_path / "page.md"
    page.write_text(
        "intro\n\n<!-- results: run/summary.json scenarios=trail_rough -->\n<!-- /results -->\ntail\n"
    )
    assert update([page])["drifted"] == [str(page)]  # written
    text = page.read_text()
    assert "rig `zed2i`" in text and "world seeds 14000-14059" in text and "| default | trail_rough |" in text
    assert text.startswith("intro\n") and text.endswith("<!-- /results -->\ntail\n")
    assert update([page], check=True)["drifted"] == []
    summary = json.loads((tmp_path / "run" / "summary.json").read_text())
    next(g for g in summary["groups"] if g["scenario"] == "trail_rough")["collisions"] = 7
    (tmp_path / "run" / "summary.json").write_text(json.dumps(summary))
    assert main(["tables", "--check", str(page)]) == 1  # drift: the page says 0
    assert page.read_text() == text  # --check changes nothing
    assert main(["tables", str(page)]) == 0 and "| 7 |" in page.read_text()
    page.write_text("<!-- results: run/summary.json stacks=nobody -->\n<!-- /results -->\n")
    with pytest.raises(InputError, match="nobody"):
        update([page])
    assert main(["tables", str(page)]) == 2
