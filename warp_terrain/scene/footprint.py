"""The frustum footprint (SPEC §5) that more than one feature kind stands on: a ridge, and a
culvert's embankment (SPEC §13). Its rotated-rectangle corners and bounds, its kernel record
fields, its move to the local frame and its ``y_base`` (resolved, checked), so that each
kind's module (``feature_ridge.py``, ``feature_culvert.py``) reaches none of the others
(tests/test_layout.py).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable

import numpy as np

#: Corner signs in (x', z'), counter-clockwise seen from above: (-,-), (+,-), (+,+), (-,+).
SIGNS = np.array([[-1, -1], [1, -1], [1, 1], [-1, 1]], np.float64)


def rect_aabb(
    cx: float, cz: float, yaw_deg: float, hx: float, hz: float
) -> tuple[float, float, float, float]:
    """``(xmin, zmin, xmax, zmax)`` [m] of the rectangle ``|x'| <= hx``, ``|z'| <= hz`` about
    (cx, cz) whose x' axis points ``yaw_deg`` [deg] from +X toward +Z."""
    c, s = math.cos(math.radians(yaw_deg)), math.sin(math.radians(yaw_deg))
    ex, ez = abs(c) * hx + abs(s) * hz, abs(s) * hx + abs(c) * hz
    return cx - ex, cz - ez, cx + ex, cz + ez


def rect_corners(cx: float, cz: float, yaw_deg: float, hx: float, hz: float) -> np.ndarray:
    """(4, 2) float64 world (x, z) corners of that rectangle, counter-clockwise (:data:`SIGNS`)."""
    yaw = math.radians(yaw_deg)
    c, s = math.cos(yaw), math.sin(yaw)
    loc = SIGNS * [hx, hz]
    return np.stack([cx + loc[:, 0] * c - loc[:, 1] * s, cz + loc[:, 0] * s + loc[:, 1] * c], 1)


def pack_frustum(p, f, top_height: float) -> None:
    """Fill the SPEC §5 fields of the kernels' ``FeatureParams`` ``p`` from record ``f`` (its
    ``yaw_deg``, ``top_length``, ``top_width``, ``side_run``, ``end_run``; local frame) and
    the top's height [m]."""
    yaw = math.radians(f.yaw_deg)
    p.cos_yaw, p.sin_yaw, p.yaw_deg = math.cos(yaw), math.sin(yaw), float(f.yaw_deg)
    p.half_top_length, p.half_top_width = f.top_length / 2, f.top_width / 2
    p.side_run, p.end_run = float(f.side_run), float(f.end_run)
    p.top_height = float(top_height)


def check_y_base(
    where: str, kind: str, y_base: float | None, height: float, extent: float, ground
) -> None:
    """ValueError when an explicit ``y_base`` puts a frustum ``height`` high outside the
    ground's heights ``ground`` (lo, hi) widened by the scene's ``extent`` [m]."""
    if y_base is None:
        return
    lo, hi = ground[0] - extent, ground[1] + extent
    if y_base < lo or y_base + height > hi:
        raise ValueError(
            f"{where}: y_base {y_base:g} m puts the {kind} at [{y_base:g}, "
            f"{y_base + height:g}] m, outside [{lo:g}, {hi:g}] m (the ground's "
            f"heights [{ground[0]:g}, {ground[1]:g}] m widened by the scene's extent "
            f"{extent:g} m)"
        )


def frustum_to_local(f, origin: tuple[float, float, float]):
    """Record ``f`` (a frustum kind's: ``cx``, ``cz``, optional ``y_base``) with its centre and
    ``y_base`` in the local frame of world ``origin`` (x0, y0, z0) [m]."""
    x0, y0, z0 = origin
    kw: dict[str, float] = {"cx": f.cx - x0, "cz": f.cz - z0}
    if f.y_base is not None:
        kw["y_base"] = f.y_base - y0
    return dataclasses.replace(f, **kw)


def resolve_y_base(f, ground: Callable, kind: str):
    """Record ``f`` with ``y_base=None`` replaced by ``ground(cx, cz)`` (the base's height [m]);
    ValueError naming the ``kind`` where there is no base terrain at its centre."""
    if f.y_base is not None:
        return f
    y = float(np.asarray(ground(np.array([f.cx]), np.array([f.cz])))[0])
    if not math.isfinite(y):
        raise ValueError(f"{kind} at ({f.cx:g}, {f.cz:g}): no base terrain at its centre")
    return dataclasses.replace(f, y_base=y)


class FrustumKind:
    """The kind-entry methods a frustum kind (a ridge, a culvert's embankment) shares; a
    subclass (``feature_ridge.RidgeKind``, ``feature_culvert.CulvertKind``) sets ``name``,
    ``record``, ``code``, ``levels``, ``height_fields``, ``solid_vertices`` and ``solid``."""

    #: The kind's name (errors name it).
    name: str

    @staticmethod
    def to_local(f, origin: tuple[float, float, float]):
        """``f`` with its centre and ``y_base`` in the local frame of world ``origin``."""
        return frustum_to_local(f, origin)

    @classmethod
    def resolve(cls, f, ground: Callable):
        """``f`` with ``y_base=None`` replaced by ``ground(cx, cz)`` (the base's height)."""
        return resolve_y_base(f, ground, cls.name)

    @classmethod
    def check_heights(cls, where: str, f, extent: float, ground: tuple[float, float]) -> None:
        """ValueError when an explicit ``y_base`` puts the frustum outside the ground's
        heights ``ground`` widened by the scene's ``extent`` [m]."""
        check_y_base(where, cls.name, f.y_base, f.height, extent, ground)
