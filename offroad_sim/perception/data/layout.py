"""The layout of recorded segmentation data sets (YCOR's): ``<out>/<split>/iid000000/rgb.png +
labels.png`` (YCOR palette colours) and ``<out>/manifest.json``; splitting world seeds into train /
val / test blocks, writing a data set in a temporary sibling folder and renaming it into place, and
merging data sets (``offroad-sim merge-datasets``). :mod:`.palettes` and :mod:`.datasets` read them.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import tempfile
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
from tqdm import tqdm

from offroad_sim.classes import NUM_CLASSES
from offroad_sim.errors import InputError
from offroad_sim.io import write_json

SPLITS = ("train", "val", "test")


def split_seeds(seeds: Sequence[int], val_fraction: float, test_fraction: float) -> dict[str, list[int]]:
    """Cuts a seed list into disjoint train / val / test blocks (val and test at least one seed each)."""
    n = len(seeds)
    if n < 3:
        raise InputError(f"--seeds: need at least 3 world seeds for train/val/test, got {n}")
    n_test = max(1, round(n * test_fraction))
    n_val = max(1, round(n * val_fraction))
    n_train = n - n_val - n_test
    if n_train < 1:
        raise InputError(f"--seeds: {n} seeds leave no training world with these fractions")
    seeds = list(seeds)
    return {
        "train": seeds[:n_train],
        "val": seeds[n_train : n_train + n_val],
        "test": seeds[n_train + n_val :],
    }


def temporary_sibling(out: Path) -> Path:
    """An empty folder next to ``out`` (made with the umask's permissions) to build a data set in."""
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.", dir=out.parent))
    umask = os.umask(0o022)
    os.umask(umask)
    os.chmod(tmp, 0o777 & ~umask)  # mkdtemp makes 0700
    return tmp


def put_in_place(tmp: Path, out: Path) -> None:
    """Renames the finished ``tmp`` to ``out``, replacing an old ``out`` only once ``tmp`` is whole."""
    old = out.with_name(f".{out.name}.old")
    if out.exists():
        os.replace(out, old)  # keep the old data set until the new one is in place
    os.replace(tmp, out)
    shutil.rmtree(old, ignore_errors=True)


def merge_datasets(
    sources: Sequence[str | Path], out_dir: str | Path, *, overwrite: bool = False
) -> dict[str, Any]:
    """Concatenates recorded data sets split by split into ``out_dir``; returns the new manifest.

    Each split takes the sources' samples in the order given (each source's in its own order),
    renumbered from ``iid000000``. The manifest lists the sources (path, manifest SHA-256, counts,
    where their samples start) and their worlds.

    Raises:
        InputError: fewer than two sources, a source without ``manifest.json``, sources of another
            frame size or class set, a world (scenario and seed) in two different splits, or an
            existing ``out_dir`` without ``overwrite``.
    """
    out = Path(out_dir)
    if len(sources) < 2:
        raise InputError(f"merge-datasets: expected at least two source folders, got {len(sources)}")
    if out.exists() and not overwrite:
        raise InputError(f"--out: {out} exists; pass --overwrite to replace it")
    manifests = []
    for src in map(Path, sources):
        path = src / "manifest.json"
        if not path.is_file():
            raise InputError(
                f"{path}: no manifest.json; merge-datasets takes folders written by `offroad-sim dataset`"
            )
        manifests.append((src, path.read_bytes()))
    first = json.loads(manifests[0][1])
    split_of: dict[tuple[str, int], tuple[str, Path]] = {}
    for src, raw in manifests:
        m = json.loads(raw)
        for key in ("camera", "class_set"):
            if m.get(key) != first.get(key):
                raise InputError(
                    f"{src / 'manifest.json'}: {key} {m.get(key)} differs from {first.get(key)} of {manifests[0][0]}"
                )
        for world in m.get("worlds", []):
            seen = split_of.setdefault((world["scenario"], world["seed"]), (world["split"], src))
            if seen[0] != world["split"]:
                raise InputError(f"{src / 'manifest.json'}: world {world['scenario']} seed {world['seed']} is in "
                                 f"{world['split']} there and in {seen[0]} in {seen[1]}; a world may be in one split only")  # fmt: skip
    tmp = temporary_sibling(out)
    counts = {s: 0 for s in SPLITS}
    pixels = np.zeros(NUM_CLASSES)
    listed, worlds, scenarios = [], [], []
    try:
        for src, raw in tqdm(manifests, desc="merging data sets", unit="set"):
            m = json.loads(raw)
            start = dict(counts)
            for split in SPLITS:
                folder = src / split
                samples = sorted(p for p in folder.iterdir() if p.is_dir() and p.name.startswith("iid")) if folder.is_dir() else []  # fmt: skip
                for sample in samples:
                    shutil.copytree(sample, tmp / split / f"iid{counts[split]:06d}")
                    counts[split] += 1
            frames = sum(counts.values()) - sum(start.values())
            pixels += frames * np.asarray(m.get("class_pixel_share", np.zeros(NUM_CLASSES)), dtype=float)
            worlds += [
                {**w, "first_index": w["first_index"] + start[w["split"]]} for w in m.get("worlds", [])
            ]
            scenarios += [sc for sc in m.get("scenarios", []) if sc not in scenarios]
            listed.append({"path": str(src), "manifest_sha256": hashlib.sha256(raw).hexdigest(),
                           "counts": m.get("counts"), "first_index": start})  # fmt: skip
        manifest = {
            "format": first["format"],
            "layout": first["layout"],
            "scenarios": scenarios,
            "seeds": {s: sorted({w["seed"] for w in worlds if w["split"] == s}) for s in SPLITS},
            "camera": first["camera"],
            "class_set": first["class_set"],
            "palette": first["palette"],
            "counts": counts,
            "class_pixel_share": (pixels / max(pixels.sum(), 1e-12)).tolist(),
            "merged_from": listed,
            "worlds": worlds,
        }
        write_json(tmp / "manifest.json", manifest)
        put_in_place(tmp, out)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return manifest
