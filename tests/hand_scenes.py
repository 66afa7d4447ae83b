"""Exact hand-built terrain meshes for tests/test_tables_hand.py.

Every surface here is piecewise planar with known planes, so the height a vertical ray returns
at any point is exact linear arithmetic that a test can write down by hand:

* :meth:`MeshBuilder.plane`: one planar rectangle ``y = a*x + b*z + c`` (two triangles).
* :meth:`MeshBuilder.plateau`: a flat-topped bump raised ``h`` above such a plane: a top
  rectangle at ``plane + h`` with four planar skirts down to the plane ``skirt`` metres further
  out. A ray inside the top rectangle returns ``plane + h``; a ray more than ``skirt`` outside it
  returns the plane.
* :meth:`MeshBuilder.frustum`: the SPEC §5 ridge frustum of a :class:`warp_terrain.Ridge` with
  ``yaw_deg = 0``: the top rectangle at ``y_base + H`` and four planar faces down to ``y_base``.

Triangles may overlap (a plateau sits on top of the plane's triangles); the vertical ray returns
the highest surface (SPEC §2).
"""

from __future__ import annotations

import numpy as np


class MeshBuilder:
    """Collects triangles; :meth:`build` returns ``(vertices float32 (N,3), faces int32 (M,3))``."""

    def __init__(self) -> None:
        self._v: list[tuple[float, float, float]] = []
        self._f: list[tuple[int, int, int]] = []

    def _quad(self, a, b, c, d) -> None:
        """Planar quad a-b-c-d (in order around its boundary) as two triangles."""
        i = len(self._v)
        self._v.extend([a, b, c, d])
        self._f.extend([(i, i + 1, i + 2), (i, i + 2, i + 3)])

    def plane(self, x0, x1, z0, z1, a=0.0, b=0.0, c=0.0) -> MeshBuilder:
        """The rectangle [x0, x1] x [z0, z1] of the plane y = a*x + b*z + c."""

        def p(x, z):
            return (x, a * x + b * z + c, z)

        self._quad(p(x0, z0), p(x1, z0), p(x1, z1), p(x0, z1))
        return self

    def plateau(self, cx, cz, hx, hz, h, skirt=0.1, a=0.0, b=0.0, c=0.0) -> MeshBuilder:
        """A flat-topped bump on the plane y = a*x + b*z + c.

        Top: [cx-hx, cx+hx] x [cz-hz, cz+hz] at ``plane + h``; skirts reach the plane at
        ``skirt`` further out. Footprint: [cx-hx-skirt, cx+hx+skirt] x [cz-hz-skirt, cz+hz+skirt].
        """

        def p(x, z, dy):
            return (x, a * x + b * z + c + dy, z)

        tx0, tx1, tz0, tz1 = cx - hx, cx + hx, cz - hz, cz + hz
        bx0, bx1, bz0, bz1 = tx0 - skirt, tx1 + skirt, tz0 - skirt, tz1 + skirt
        top = [p(tx0, tz0, h), p(tx1, tz0, h), p(tx1, tz1, h), p(tx0, tz1, h)]
        base = [p(bx0, bz0, 0.0), p(bx1, bz0, 0.0), p(bx1, bz1, 0.0), p(bx0, bz1, 0.0)]
        self._quad(*top)
        for k in range(4):
            n = (k + 1) % 4
            self._quad(base[k], base[n], top[n], top[k])
        return self

    def frustum(self, ridge) -> MeshBuilder:
        """The SPEC §5 frustum of ``ridge`` (yaw 0; ``y_base`` must be set)."""
        assert ridge.yaw_deg == 0 and ridge.y_base is not None
        cx, cz, yb, H = ridge.cx, ridge.cz, ridge.y_base, ridge.height
        tx, tz = ridge.top_length / 2, ridge.top_width / 2
        bx, bz = tx + ridge.end_run, tz + ridge.side_run
        t = [(cx - tx, yb + H, cz - tz), (cx + tx, yb + H, cz - tz)]
        t += [(cx + tx, yb + H, cz + tz), (cx - tx, yb + H, cz + tz)]
        g = [(cx - bx, yb, cz - bz), (cx + bx, yb, cz - bz)]
        g += [(cx + bx, yb, cz + bz), (cx - bx, yb, cz + bz)]
        self._quad(*t)
        for k in range(4):
            n = (k + 1) % 4
            self._quad(g[k], g[n], t[n], t[k])
        return self

    def build(self) -> tuple[np.ndarray, np.ndarray]:
        return np.asarray(self._v, np.float32), np.asarray(self._f, np.int32)
