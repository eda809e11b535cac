"""Locates the shipped data folders (``assets/``, ``envs/``, ``policies/``).

In a wheel they live under ``offroad_sim/_data/`` (mapped at build time, see pyproject.toml); in a
source checkout or editable install they are the top-level folders of the repository.
"""

from __future__ import annotations

from importlib import resources
from pathlib import Path

_DATA_DIRS = ("assets", "envs", "policies")


def data_dir(name: str) -> Path:
    """Returns the folder of shipped data ``name`` (one of assets, envs, policies)."""
    if name not in _DATA_DIRS:
        raise ValueError(f"unknown data folder {name!r}; allowed: {', '.join(_DATA_DIRS)}")
    packaged = Path(str(resources.files("offroad_sim"))) / "_data" / name
    if packaged.is_dir():
        return packaged
    source = Path(__file__).resolve().parent.parent / name
    if source.is_dir():
        return source
    raise FileNotFoundError(f"offroad-sim data folder {name!r} not found (looked in {packaged} and {source})")


DEFAULT_POLICY = "policy_stop"  # folder of the shipped policy under policies/
POLICY_MODEL_FILE = "model.zip"  # the stable-baselines3 save in a policy folder
POLICY_META_FILE = "policy.json"  # what a policy folder holds and how it was made
POLICY_HEAD_FILE = "brake_head.pt"  # a learned brake head's weights (``policy.json``'s ``brake_head.file``)


def policy_dir(path_or_default: str | Path) -> Path:
    """The folder named by ``--policy`` (``default``: the shipped policy)."""
    if str(path_or_default) == "default":
        return data_dir("policies") / DEFAULT_POLICY
    return Path(path_or_default)


def policy_record(path_or_default: str | Path) -> str:
    """``--policy`` as a training record keeps it: ``default`` with the shipped folder it named then
    (``default`` moves between releases), any other path as given."""
    if str(path_or_default) == "default":
        return f"default (policies/{DEFAULT_POLICY})"
    return str(path_or_default)
