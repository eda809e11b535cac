"""The release: ``python -m build`` makes a wheel and an sdist that ``twine check`` accepts, the wheel
holds the package and its shipped data only, and installed in a fresh venv outside the checkout it
drives and runs the quick braking suite with the shipped assets, envs and policies."""

from __future__ import annotations

import os
import subprocess
import sys
import sysconfig
import tarfile
import zipfile
from pathlib import Path

import pytest

import offroad_sim

ROOT = Path(__file__).resolve().parent.parent
WHEEL_MAX_MB = 30.0  # 13 MB in 0.2.0, 25.7 MB with policy_steer (2026-12-24), 28.8 MB with policy_stop (2026-12-25): most of it weights


@pytest.fixture(scope="module")
def dist(tmp_path_factory) -> Path:
    pytest.importorskip("build")
    out = tmp_path_factory.mktemp("dist")
    done = subprocess.run([sys.executable, "-m", "build", "--no-isolation", "--outdir", str(out), str(ROOT)],
                          capture_output=True, text=True, timeout=600)  # fmt: skip
    assert done.returncode == 0, done.stderr[-3000:]
    return out


def test_wheel_and_sdist_pass_twine_and_hold_only_what_ships(dist: Path):
    pytest.importorskip("twine")
    wheel = next(dist.glob("offroad_sim-*.whl"))
    sdist = next(dist.glob("offroad_sim-*.tar.gz"))
    assert wheel.name.startswith(f"offroad_sim-{offroad_sim.__version__}-")
    done = subprocess.run([sys.executable, "-m", "twine", "check", "--strict", str(wheel), str(sdist)],
                          capture_output=True, text=True, timeout=120)  # fmt: skip
    assert done.returncode == 0, done.stdout + done.stderr
    with zipfile.ZipFile(wheel) as whl:
        names = whl.namelist()
        meta = whl.read(f"offroad_sim-{offroad_sim.__version__}.dist-info/METADATA").decode()
    tops = {n.split("/")[0] for n in names}
    assert tops == {"offroad_sim", f"offroad_sim-{offroad_sim.__version__}.dist-info"}, tops
    for shipped in ("offroad_sim/_data/policies/default/model.safetensors",
                    "offroad_sim/_data/policies/policy_default/model.zip",
                    "offroad_sim/_data/policies/policy_stop/model.zip",
                    "offroad_sim/_data/policies/policy_stop/brake_head.pt",
                    "offroad_sim/_data/policies/policy_steer/model.zip",
                    "offroad_sim/_data/envs/trail_easy.yaml", "offroad_sim/_data/envs/suites/braking.yaml",
                    "offroad_sim/_data/envs/class_maps/rugd.yaml"):  # fmt: skip
        assert shipped in names
    assert not [n for n in names if "/docs/" in n or "/runs/" in n or n.endswith((".pyc", ".parquet"))]
    assert wheel.stat().st_size / 1e6 < WHEEL_MAX_MB
    assert "Requires-Dist: torch<3,>=2.4" in meta  # a range: the exact CPU build is pinned by constraints.txt
    with tarfile.open(sdist) as tar:
        members = tar.getnames()
    assert not [m for m in members if "/docs/" in m or "/.ci/" in m or "/tools/" in m]
    assert any(m.endswith("/constraints.txt") for m in members)


def test_the_wheel_drives_and_runs_the_quick_suite_from_a_fresh_venv(dist: Path, tmp_path: Path):
    wheel = next(dist.glob("offroad_sim-*.whl"))
    venv = tmp_path / "venv"
    subprocess.run([sys.executable, "-m", "venv", str(venv)], check=True, timeout=300)
    py = venv / "bin" / "python"
    site = subprocess.run([str(py), "-c", "import sysconfig; print(sysconfig.get_path('purelib'))"],
                          capture_output=True, text=True, check=True).stdout.strip()  # fmt: skip
    # The dependencies come from this interpreter's site-packages (a path line, so its own .pth files,
    # among them the editable install of the checkout, are not read); offroad-sim itself from the wheel.
    Path(site, "deps.pth").write_text(sysconfig.get_path("purelib") + "\n")
    pip = [str(py), "-m", "pip", "install", "--quiet", "--no-deps", "--no-index", str(wheel)]
    done = subprocess.run(pip, capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr[-2000:]
    work = tmp_path / "elsewhere"
    work.mkdir()
    env = {**os.environ, "MUJOCO_GL": "egl", "PYTHONPATH": ""}
    where = subprocess.run([str(py), "-c", "import offroad_sim.resources as r; print(r.__file__, r.data_dir('policies'))"],
                           capture_output=True, text=True, cwd=work, env=env, check=True).stdout  # fmt: skip
    assert where.startswith(site) and f"{site}/offroad_sim/_data/policies" in where, where
    cli = str(venv / "bin" / "offroad-sim")
    drive = subprocess.run([cli, "drive", "--scenario", "trail_easy", "--seed", "0", "--max-steps", "20",
                            "--no-video", "--out", "demo"], capture_output=True, text=True, cwd=work, env=env,
                           timeout=600)  # fmt: skip
    assert drive.returncode == 0, drive.stderr[-2000:]
    assert (work / "demo" / "score.json").exists()
    regress = subprocess.run([cli, "regress", "--suite", "braking", "--quick", "--workers", "1", "--out", "suite"],
                             capture_output=True, text=True, cwd=work, env=env, timeout=900)  # fmt: skip
    assert regress.returncode == 0, regress.stdout[-2000:] + regress.stderr[-2000:]
    assert (work / "suite" / "results.json").exists() and (work / "suite" / "junit.xml").exists()
