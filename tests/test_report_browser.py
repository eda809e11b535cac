"""The report check in headless Chromium (tools/check_report.py, ``make check-report``): a shipped
report loads every image with no console message; a broken image and a script error are caught."""

from __future__ import annotations

import importlib.util
import shutil
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
REPORT = ROOT / "docs" / "campaign_default_rig"


def load_tool():
    spec = importlib.util.spec_from_file_location("check_report", ROOT / "tools" / "check_report.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.fixture(scope="module")
def tool():
    if not (shutil.which("chromium") or shutil.which("chromium-browser")):
        pytest.skip("chromium is not installed (make check-report installs it)")
    return load_tool()


def test_a_shipped_report_loads_in_chromium_without_errors(tool, tmp_path):
    res = tool.check(REPORT, tmp_path / "shot.png")
    assert res["images"] >= 3 and res["broken"] == [] and res["console"] == []
    assert (tmp_path / "shot.png").stat().st_size > 10_000
    assert not list(REPORT.glob(".check_*"))  # the probe page is removed again


def test_a_broken_image_and_a_script_error_fail_the_check(tool, tmp_path):
    bad = tmp_path / "bad"
    shutil.copytree(REPORT, bad)
    page = bad / "report.html"
    page.write_text(
        page.read_text().replace("</body>", "<img src='missing.png'><script>nope()</script></body>")
    )
    res = tool.check(bad)
    assert len(res["broken"]) == 1 and "missing.png" in res["broken"][0]
    assert any("nope is not defined" in m for m in res["console"])
    assert tool.main([str(bad)]) == 1
    assert tool.main([str(tmp_path / "none")]) == 2
