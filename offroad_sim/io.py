"""File I/O: atomic output (every file is written to a temporary sibling, then renamed into place)
and the one YAML reader of the strict input files."""

from __future__ import annotations

import datetime
import importlib
import json
import os
import uuid
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np


def temp_sibling(path: str | Path) -> Path:
    """Creates an empty temporary file next to ``path`` (mode 0666 minus the umask) and returns it."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp_path = path.with_name(f".{path.name}.{uuid.uuid4().hex[:12]}.tmp{path.suffix}")
    os.close(os.open(tmp_path, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o666))
    return tmp_path


def is_temporary(path: str | Path) -> bool:
    """Whether ``path`` is a temporary of ``temp_sibling`` (hidden, so globs of finished files skip
    it; one left behind is a write that a kill interrupted, never renamed into place)."""
    name = Path(path).name
    return name.startswith(".") and ".tmp" in name


def read_yaml(path: str | Path, error: Callable[[str], Exception], what: str) -> Any:
    """The parsed YAML of ``path``; ``error(message)`` (naming the file) if unreadable or invalid."""
    import yaml

    path = Path(path)
    try:
        return yaml.safe_load(path.read_text())
    except OSError as err:
        raise error(f"{path}: cannot read the {what} ({err.strerror})") from None
    except yaml.YAMLError as err:
        raise error(f"{path}: not valid YAML: {err}") from None


def atomic_write(path: str | Path, write: Callable[[Path], None]) -> Path:
    """Calls ``write(tmp_path)`` and renames the result to ``path``; no partial file on failure.

    The temporary file is created with mode 0666 minus the umask (as ``open`` would), in the same
    folder, so the rename is atomic.
    """
    path = Path(path)
    tmp_path = temp_sibling(path)
    try:
        write(tmp_path)
        with open(tmp_path, "rb+") as fh:
            os.fsync(fh.fileno())
        os.replace(tmp_path, path)
    except BaseException:
        tmp_path.unlink(missing_ok=True)
        raise
    return path


def jsonable(value: Any) -> Any:
    if isinstance(value, dict):
        return {str(k): jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [jsonable(v) for v in value]
    if isinstance(value, np.ndarray):
        return jsonable(value.tolist())
    if isinstance(value, (np.integer,)):
        return int(value)
    if isinstance(value, (np.floating, float)):
        v = float(value)
        return v if np.isfinite(v) else None
    if isinstance(value, np.bool_):
        return bool(value)
    return value


def write_json(path: str | Path, data: Any) -> Path:
    """Writes ``data`` as indented JSON (numpy values converted, NaN/inf as null)."""
    text = json.dumps(jsonable(data), indent=2, sort_keys=False) + "\n"
    return atomic_write(path, lambda p: p.write_text(text))


def write_png(path: str | Path, image: np.ndarray) -> Path:
    """Writes an RGB (H, W, 3) or grey (H, W) uint8 image as PNG."""
    import cv2

    img = np.ascontiguousarray(image)
    if img.ndim == 3:
        img = img[..., ::-1]  # OpenCV writes BGR

    def write(p: Path) -> None:
        ok, buf = cv2.imencode(".png", img)
        if not ok:
            raise OSError(f"could not encode {path} as PNG")
        p.write_bytes(buf.tobytes())

    return atomic_write(path, write)


def write_npy(path: str | Path, array: np.ndarray) -> Path:
    """Writes a numpy array (.npy)."""

    def write(p: Path) -> None:
        with open(p, "wb") as fh:
            np.save(fh, array)

    return atomic_write(path, write)


def save_figure(path: str | Path, fig: Any, dpi: int = 120) -> Path:
    """Saves a matplotlib figure as PNG atomically and closes it."""
    import matplotlib.pyplot as plt

    try:
        return atomic_write(path, lambda p: fig.savefig(p, dpi=dpi, bbox_inches="tight", format="png"))
    finally:
        plt.close(fig)


def load_entry_point(entry_point: str, flag: str, error: type[Exception] = ValueError) -> Any:
    """The object ``package.module:name`` names (a user's driver or segmenter factory).

    Raises:
        error: a malformed name, a module that does not import, or no such attribute (each
            naming ``flag`` and the entry point).
    """
    module, sep, attr = entry_point.partition(":")
    if not sep or not module or not attr:
        raise error(f"{flag}: expected package.module:factory, got {entry_point!r}")
    try:
        mod = importlib.import_module(module)
    except Exception as exc:  # the user's module: any error in it is bad input
        raise error(
            f"{flag}: cannot import {module!r} of {entry_point!r} ({type(exc).__name__}: {exc})"
        ) from None
    try:
        return getattr(mod, attr)
    except AttributeError:
        raise error(f"{flag}: {module!r} has no {attr!r} ({entry_point!r})") from None


def utc_date() -> str:
    """Today's UTC date, ``YYYY-MM-DD``: when a run was measured."""
    return datetime.datetime.now(datetime.timezone.utc).date().isoformat()


# The distributions whose versions can change a measurement: physics, rendering, arrays, the
# segmenter, the stereo matcher.
MEASURING_DISTRIBUTIONS = ("mujoco", "numpy", "torch", "opencv-python-headless")


def library_versions() -> dict[str, str | None]:
    """Python's version and those of :data:`MEASURING_DISTRIBUTIONS` (None: not installed): two
    machines with other versions may measure the same stack a little differently."""
    import importlib.metadata
    import platform

    out: dict[str, str | None] = {"python": platform.python_version()}
    for name in MEASURING_DISTRIBUTIONS:
        try:
            out[name] = importlib.metadata.version(name)
        except importlib.metadata.PackageNotFoundError:
            out[name] = None
    return out
