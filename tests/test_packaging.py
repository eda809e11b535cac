"""A non-editable wheel carries the assets, scenarios and policies and finds them from anywhere."""

from __future__ import annotations

import subprocess
import sys
import zipfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

CHECK = """
import offroad_sim, offroad_sim.resources as r
from offroad_sim.world import list_scenarios, generate_world
assert offroad_sim.__file__.startswith({site!r}), offroad_sim.__file__
assert str(r.data_dir("envs")).startswith({site!r})
assert (r.data_dir("assets") / "vehicle.xml").is_file()
assert {{"trail_easy", "trail_rough", "shadow_trail", "rock_on_trail"}} <= set(list_scenarios())
generate_world("trail_easy", 0)
print("WHEEL OK")
"""


def test_wheel_ships_data_and_finds_it(tmp_path):
    build = subprocess.run(
        [sys.executable, "-m", "pip", "wheel", "-q", "--no-deps", "--no-build-isolation", "-w", str(tmp_path), str(ROOT)],
        capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert build.returncode == 0, build.stderr[-2000:]
    wheel = next(tmp_path.glob("offroad_sim-*.whl"))
    names = zipfile.ZipFile(wheel).namelist()
    assert "offroad_sim/_data/assets/vehicle.xml" in names
    assert "offroad_sim/_data/envs/trail_easy.yaml" in names
    site = tmp_path / "site"
    zipfile.ZipFile(wheel).extractall(site)
    run = subprocess.run(
        [sys.executable, "-c", CHECK.format(site=str(site))],
        capture_output=True, text=True, timeout=120, cwd=tmp_path, env={"PYTHONPATH": str(site), "PATH": "/usr/bin:/bin"},
    )  # fmt: skip
    assert run.returncode == 0, run.stderr[-2000:]
    assert "WHEEL OK" in run.stdout
