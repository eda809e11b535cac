"""Argument types and parsing helpers shared by the command groups."""

from __future__ import annotations

import argparse

from offroad_sim.errors import InputError


def _seed_range(text: str, flag: str = "--seeds") -> range:
    try:
        a, b = (int(v) for v in text.split(":"))
    except ValueError:
        raise InputError(f"{flag}: expected A:B (A inclusive, B exclusive), got {text!r}") from None
    if not 0 <= a < b:
        raise InputError(f"{flag}: expected 0 <= A < B, got {text!r}")
    return range(a, b)


def _latency(text: str) -> float | str:
    if text == "measured":
        return text
    try:
        value = float(text)
    except ValueError:
        value = -1.0
    if not 0.0 <= value <= 5000.0:
        raise argparse.ArgumentTypeError(f"expected milliseconds in 0..5000 or 'measured', got {text!r}")
    return value


def _positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {text!r}")
    return value


def _non_negative_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a non-negative integer, got {text!r}") from None
    if value < 0:
        raise argparse.ArgumentTypeError(f"expected a non-negative integer, got {text!r}")
    return value


def _camera_px(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        value = None
    if value is None or not 16 <= value <= 1024:
        raise argparse.ArgumentTypeError(f"expected a whole number of pixels in 16..1024, got {text!r}")
    return value
