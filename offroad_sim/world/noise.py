"""Deterministic value noise in numpy: 1-D curves and 2-D fractal (multi-octave) fields."""

from __future__ import annotations

import numpy as np

_BLOCK_CELLS = 1 << 20  # grid cells evaluated at once by value_noise_2d


def _smooth(t: np.ndarray) -> np.ndarray:
    return t * t * (3.0 - 2.0 * t)


def value_noise_1d(s: np.ndarray, wavelength: float, rng: np.random.Generator) -> np.ndarray:
    """Smooth noise in [-1, 1] along ``s`` [m] with knots every ``wavelength`` [m]."""
    f = (s - s.min()) / wavelength
    knots = rng.uniform(-1.0, 1.0, int(np.floor(f.max())) + 2)
    i = np.floor(f).astype(int)
    t = _smooth(f - i)
    return knots[i] * (1 - t) + knots[i + 1] * t


def value_noise_2d(xs: np.ndarray, ys: np.ndarray, wavelength: float, rng: np.random.Generator) -> np.ndarray:
    """Smooth noise in [-1, 1] on the grid ``ys x xs`` (1-D coordinate arrays [m]), shape (len(ys), len(xs)).

    Evaluated in blocks of rows, so large grids need little memory beyond the result.
    """
    fx = (xs - xs.min()) / wavelength
    fy = (ys - ys.min()) / wavelength
    knots = rng.uniform(-1.0, 1.0, (int(np.floor(fy.max())) + 2, int(np.floor(fx.max())) + 2))
    ix, iy = np.floor(fx).astype(int), np.floor(fy).astype(int)
    tx, ty = _smooth(fx - ix)[None, :], _smooth(fy - iy)[:, None]
    out = np.empty((len(ys), len(xs)))
    block = max(1, _BLOCK_CELLS // max(len(xs), 1))
    for r0 in range(0, len(ys), block):
        r = slice(r0, r0 + block)
        k00 = knots[np.ix_(iy[r], ix)]
        k01 = knots[np.ix_(iy[r], ix + 1)]
        k10 = knots[np.ix_(iy[r] + 1, ix)]
        k11 = knots[np.ix_(iy[r] + 1, ix + 1)]
        out[r] = (k00 * (1 - tx) + k01 * tx) * (1 - ty[r]) + (k10 * (1 - tx) + k11 * tx) * ty[r]
    return out


def fractal_noise_2d(
    xs: np.ndarray,
    ys: np.ndarray,
    wavelength: float,
    octaves: int,
    persistence: float,
    rng: np.random.Generator,
) -> np.ndarray:
    """Sum of ``octaves`` value-noise layers, wavelength halving and amplitude x ``persistence`` each.

    The first octave has amplitude 1, so the result lies within +-sum(persistence**k).
    """
    out = np.zeros((len(ys), len(xs)))
    amp, lam = 1.0, wavelength
    for _ in range(octaves):
        out += amp * value_noise_2d(xs, ys, lam, rng)
        amp *= persistence
        lam = max(lam / 2.0, 1e-3)
    return out
