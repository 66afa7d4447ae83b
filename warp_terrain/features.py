"""Parametric special-terrain features: earth ridges (SPEC §5) and shell craters (SPEC §6).

Features are metadata for the decision tables; the terrain mesh carries their surfaces.
The numpy helpers here give the exact SPEC surfaces (float64) for the scene builder and tests.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields

import numpy as np

from .checks import shown


def _check_finite(obj: object, name: str, value: float | None) -> None:
    if value is None:
        return
    if not isinstance(value, (int, float, np.floating, np.integer)) or isinstance(value, bool):
        raise TypeError(f"{type(obj).__name__}.{name} must be a number, got {shown(value)}")
    if not math.isfinite(float(value)):
        raise ValueError(f"{type(obj).__name__}.{name} must be finite, got {shown(value)}")


def _check_positive(obj: object, name: str, value: float) -> None:
    if value <= 0:
        raise ValueError(f"{type(obj).__name__}.{name} must be > 0 m, got {shown(value)}")


@dataclass(frozen=True)
class Ridge:
    """An earth ridge: a frustum whose flat top is ``top_length`` x ``top_width`` (SPEC §5).

    Attributes:
        cx, cz: centre [m] in the (x, z) ground plane.
        yaw_deg: direction of the long axis x' [deg], measured from +X toward +Z.
        top_length: length of the flat top along x' [m], >= 0.
        top_width: width of the flat top along z' [m], >= 0.
        height: height of the top above ``y_base`` [m], > 0.
        side_run: horizontal run of the long side faces 1, 2 [m], > 0.
        end_run: horizontal run of the end faces 3, 4 [m], > 0.
        y_base: base height [m]; ``None`` means the base terrain's height at the centre.
    """

    cx: float
    cz: float
    yaw_deg: float
    top_length: float
    top_width: float
    height: float
    side_run: float
    end_run: float
    y_base: float | None = None

    kind = "ridge"

    def __post_init__(self) -> None:
        for f in fields(self):
            _check_finite(self, f.name, getattr(self, f.name))
        for name in ("height", "side_run", "end_run"):
            _check_positive(self, name, getattr(self, name))
        for name in ("top_length", "top_width"):
            if getattr(self, name) < 0:
                raise ValueError(f"Ridge.{name} must be >= 0 m, got {shown(getattr(self, name))}")

    def to_dict(self) -> dict:
        return {"kind": "ridge", **asdict(self)}

    def half_extents(self) -> tuple[float, float]:
        """Half size of the footprint along x' and z' [m]."""
        return self.top_length / 2 + self.end_run, self.top_width / 2 + self.side_run

    def footprint_aabb(self) -> tuple[float, float, float, float]:
        """Axis-aligned bounds of the footprint ``(xmin, zmin, xmax, zmax)`` [m]."""
        hx, hz = self.half_extents()
        c, s = math.cos(math.radians(self.yaw_deg)), math.sin(math.radians(self.yaw_deg))
        ex, ez = abs(c) * hx + abs(s) * hz, abs(s) * hx + abs(c) * hz
        return self.cx - ex, self.cz - ez, self.cx + ex, self.cz + ez

    def local_uv(self, x: np.ndarray, z: np.ndarray) -> tuple[np.ndarray, ...]:
        """Local coordinates and normalised face distances (SPEC §5).

        Returns ``(xl, zl, u, v)``, each shaped like ``x``: ``u = (|x'|-Lt/2)/Re``,
        ``v = (|z'|-Wt/2)/Rs``.
        """
        yaw = math.radians(self.yaw_deg)
        dx, dz = np.asarray(x, np.float64) - self.cx, np.asarray(z, np.float64) - self.cz
        xl = dx * math.cos(yaw) + dz * math.sin(yaw)
        zl = -dx * math.sin(yaw) + dz * math.cos(yaw)
        u = (np.abs(xl) - self.top_length / 2) / self.end_run
        v = (np.abs(zl) - self.top_width / 2) / self.side_run
        return xl, zl, u, v

    def region(self, x: np.ndarray, z: np.ndarray) -> np.ndarray:
        """SPEC §5 region code per point: -1 outside, 0 top, 1..4 faces. int32."""
        xl, zl, u, v = self.local_uv(x, z)
        r = np.full(np.shape(u), -1, np.int32)
        inside = (u <= 1) & (v <= 1)
        side = inside & (v >= u) & (v > 0)
        end = inside & (u > v) & (u > 0)
        r[side & (zl > 0)] = 1
        r[side & (zl < 0)] = 2
        r[end & (xl > 0)] = 3
        r[end & (xl < 0)] = 4
        r[inside & (u <= 0) & (v <= 0)] = 0
        return r

    def surface(self, x: np.ndarray, z: np.ndarray, y_base: float) -> np.ndarray:
        """Frustum height [m] per point, NaN outside the footprint (SPEC §5)."""
        _, _, u, v = self.local_uv(x, z)
        y = y_base + self.height * (1.0 - np.maximum(np.maximum(u, v), 0.0))
        return np.where((u <= 1) & (v <= 1), y, np.nan)


@dataclass(frozen=True)
class Crater:
    """A shell crater: a parabolic bowl of ``radius`` and ``depth`` with an optional rim (SPEC §6).

    Attributes:
        cx, cz: centre [m].
        radius: where the bowl meets the ground, Rc [m], > 0.
        depth: depth of the bowl below the ground at the centre, D [m], > 0.
        rim_height: height of the raised lip, hr [m], >= 0 (0: no rim).
        rim_width: radial width of the lip beyond ``radius``, wr [m], >= 0.
    """

    cx: float
    cz: float
    radius: float
    depth: float
    rim_height: float = 0.0
    rim_width: float = 0.0

    kind = "crater"

    def __post_init__(self) -> None:
        for f in fields(self):
            _check_finite(self, f.name, getattr(self, f.name))
        _check_positive(self, "radius", self.radius)
        _check_positive(self, "depth", self.depth)
        for name in ("rim_height", "rim_width"):
            if getattr(self, name) < 0:
                raise ValueError(f"Crater.{name} must be >= 0 m, got {shown(getattr(self, name))}")
        if self.rim_height > 0 and self.rim_width <= 0:
            raise ValueError("Crater.rim_width must be > 0 m when rim_height > 0")

    def to_dict(self) -> dict:
        return {"kind": "crater", **asdict(self)}

    def footprint_aabb(self) -> tuple[float, float, float, float]:
        """Bounds of the governing disc ``d < radius`` as ``(xmin, zmin, xmax, zmax)`` [m]."""
        r = self.radius
        return self.cx - r, self.cz - r, self.cx + r, self.cz + r

    def offset(self, x: np.ndarray, z: np.ndarray) -> np.ndarray:
        """Height offset [m] the crater adds to the base ground at each point (SPEC §6)."""
        d = np.hypot(np.asarray(x, np.float64) - self.cx, np.asarray(z, np.float64) - self.cz)
        out = np.zeros_like(d)
        bowl = d < self.radius
        out[bowl] = -self.depth * (1.0 - (d[bowl] / self.radius) ** 2)
        if self.rim_height > 0:
            rim = (d >= self.radius) & (d <= self.radius + self.rim_width)
            out[rim] = self.rim_height * np.sin(np.pi * (d[rim] - self.radius) / self.rim_width)
        return out


Feature = Ridge | Crater


def feature_from_dict(d: dict) -> Feature:
    """Build a feature from a mapping with a ``kind`` key ("ridge" or "crater")."""
    d = dict(d)
    kind = d.pop("kind", None)
    cls = {"ridge": Ridge, "crater": Crater}.get(kind)
    if cls is None:
        raise ValueError(f"feature kind must be 'ridge' or 'crater', got {shown(kind)}")
    names = {f.name for f in fields(cls)}
    unknown = set(d) - names
    if unknown:
        raise ValueError(f"unknown {kind} field(s) {sorted(unknown)}; allowed: {sorted(names)}")
    try:
        return cls(**d)
    except TypeError as e:
        raise ValueError(f"{kind}: {e}") from None
