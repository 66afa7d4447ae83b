"""Made-up grounds and feature layouts for the bundled scenes and the ``flat`` / ``noise`` bases.

:func:`noise_heights` is the scene files' ``noise`` base, :func:`flat_heights` their ``flat``
base; :func:`scatter_features` wrote ``scenes/proving_ground.toml``. Deterministic (numpy's
``default_rng(seed)`` only), so the same on every machine.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from .feature_crater import Crater
from .feature_ridge import Ridge


def flat_heights(nz: int, nx: int, height: float = 0.0) -> np.ndarray:
    """A constant heightfield."""
    return np.full((nz, nx), float(height), np.float64)


def noise_heights(
    nz: int,
    nx: int,
    cell: float,
    origin: tuple[float, float],
    *,
    amplitude: float,
    wavelength: float,
    seed: int,
    height: float = 0.0,
) -> np.ndarray:
    """Deterministic rolling ground: a seeded sum of plane waves, ``|h - height| <= amplitude``.

    Three octaves (wavelength, /2, /4; weights 1, 1/2, 1/4) of four waves each, with random
    directions, phases and wavelengths jittered by x[0.8, 1.25]. Only numpy's ``default_rng(seed)``
    is used, so the result is the same on every machine.
    """
    rng = np.random.default_rng(int(seed))
    xs = origin[0] + cell * np.arange(nx, dtype=np.float64)
    zs = origin[1] + cell * np.arange(nz, dtype=np.float64)
    h = np.zeros((nz, nx), np.float64)
    total = 0.0
    for octave in range(3):
        weight = 0.5**octave
        for _ in range(4):
            theta = rng.uniform(0, 2 * np.pi)
            lam = wavelength / 2**octave * rng.uniform(0.8, 1.25)
            phase = rng.uniform(0, 2 * np.pi)
            k = 2 * np.pi / lam
            # sin(a + b) separably: an outer product instead of a full (nz, nx) argument.
            ax = k * np.cos(theta) * xs
            az = k * np.sin(theta) * zs + phase
            h += weight * (np.outer(np.cos(az), np.sin(ax)) + np.outer(np.sin(az), np.cos(ax)))
            total += weight
    return height + amplitude * h / total


def scatter_features(
    bounds: tuple[tuple[float, float], tuple[float, float]],
    n_ridges: int,
    n_craters: int,
    *,
    seed: int = 0,
    margin: float = 10.0,
    gap: float = 5.0,
    yaws: Sequence[float] = (0, 15, 30, 45, 60, 90, 120, 135, 150),
    max_tries: int = 100_000,
) -> list[Ridge | Crater]:
    """Deterministically place non-overlapping ridges then craters inside ``bounds``.

    Footprints (their bounding circles, rims included, plus ``gap``) never overlap and stay
    ``margin`` inside the bounds. Ridges: top 10-40 x 2-5 m, height 0.8-2.5 m, runs 2-8 m,
    yaws from ``yaws``, ``y_base=None``. Craters: radius 2-7 m, depth 0.15-0.35 Rc, every second
    one with a rim (0.1-0.4 m high, 0.8-2 m wide). Used to write ``scenes/proving_ground.toml``.
    """
    rng = np.random.default_rng(seed)
    (x0, z0), (x1, z1) = bounds
    placed: list[tuple[float, float, float]] = []  # (x, z, radius)
    out: list[Ridge | Crater] = []

    def fits(x: float, z: float, r: float) -> bool:
        if x - r < x0 + margin or x + r > x1 - margin or z - r < z0 + margin or z + r > z1 - margin:
            return False
        return all(math.hypot(x - px, z - pz) > r + pr + gap for px, pz, pr in placed)

    def r3(v: float) -> float:
        return round(float(v), 3)

    tries = 0
    while len(out) < n_ridges + n_craters:
        tries += 1
        if tries > max_tries:
            raise ValueError(f"scatter_features: could not place {n_ridges + n_craters} features")
        x, z = rng.uniform(x0, x1), rng.uniform(z0, z1)
        if len(out) < n_ridges:
            i = len(out)
            f = Ridge(
                cx=r3(x),
                cz=r3(z),
                yaw_deg=float(yaws[i % len(yaws)]),
                top_length=r3(rng.uniform(10, 40)),
                top_width=r3(rng.uniform(2, 5)),
                height=r3(rng.uniform(0.8, 2.5)),
                side_run=r3(rng.uniform(2, 5)),
                end_run=r3(rng.uniform(3, 8)),
            )
            hx, hz = f.half_extents()
            r = math.hypot(hx, hz)
        else:
            i = len(out) - n_ridges
            rc = rng.uniform(2, 7)
            rim = i % 2 == 1
            f = Crater(
                cx=r3(x),
                cz=r3(z),
                radius=r3(rc),
                depth=r3(rc * rng.uniform(0.15, 0.35)),
                rim_height=r3(rng.uniform(0.1, 0.4)) if rim else 0.0,
                rim_width=r3(rng.uniform(0.8, 2.0)) if rim else 0.0,
            )
            r = f.radius + f.rim_width
        if fits(f.cx, f.cz, r):
            placed.append((f.cx, f.cz, r))
            out.append(f)
    return out
