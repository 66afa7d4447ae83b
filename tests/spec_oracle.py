"""Plain numpy float64 reference implementation of SPEC §1-§9 (the test oracle).

Written from the SPEC text alone, independently of the GPU kernels, so that the two can
catch each other's bugs. Clarity over speed: the decision tables run per vehicle in Python;
only the vertical rays are vectorised (``RayOracle``, a uniform 2D grid over the triangles'
xz bounding boxes).

Public API::

    ray_heights_oracle(vertices, faces, xz) -> (Q,) float64, NaN on a miss
    RayOracle(vertices, faces)(xz) -> (Q,) float64
    evaluate_oracle(vertices, faces, features, vehicles, *, samples=16, tol=1e-4,
                    previous=None, hull_check=False, hull_grid=4, ray=None) -> dict

``margin`` (per vehicle) is the smallest |lhs - rhs| over every decision the evaluation
passed through, in metres (angles converted by ``angle_rad * max(L, W) / 2``). It is also
split into ``margin_tol`` (only the decisions against ``tol``: "below the terrain" and
"has an obstruction") and ``margin_other`` (all the rest), because an exact geometric tie
such as ``h == ray(p)`` on a planar face gives ``|x - tol| == tol`` there, which is far
above float32 noise yet below a 1e-3 m set-aside threshold.
"""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np

try:
    from warp_terrain.enums import Branch, Flags, Status
except ImportError:  # running from a checkout without an install: use the repo root
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
    from warp_terrain.enums import Branch, Flags, Status

# ---------------------------------------------------------------------------------------
# §1 corner topology
# ---------------------------------------------------------------------------------------
TRACK_NB = {0: 2, 2: 0, 1: 3, 3: 1}  # same side (同侧): left {0,2}, right {1,3}
EDGE_NB = {0: 1, 1: 0, 2: 3, 3: 2}  # across: front {0,1}, rear {2,3}
DIAG = {0: 3, 3: 0, 1: 2, 2: 1}
PAIRS = [(0, 1), (0, 2), (0, 3), (1, 2), (1, 3), (2, 3)]
PAIR_INDEX = {p: i for i, p in enumerate(PAIRS)}

BARY_EPS = 1e-9  # inclusive triangle edges (relative barycentric slack)
#: A settle or crater tie-break whose alternatives' heights differ by less than this [m]
#: gives the same pose within the tests' tolerances, so it is no decision threshold.
CHOICE_SPREAD = 1e-3


def compute_corner(h: np.ndarray, k: int) -> None:
    """§1 rectangle condition h0 + h3 = h1 + h2, solved for h_k in place."""
    if k == 0:
        h[0] = h[1] + h[2] - h[3]
    elif k == 1:
        h[1] = h[0] + h[3] - h[2]
    elif k == 2:
        h[2] = h[0] + h[3] - h[1]
    else:
        h[3] = h[1] + h[2] - h[0]


# ---------------------------------------------------------------------------------------
# §2 vertical ray
# ---------------------------------------------------------------------------------------
def _triangle_table(vertices, faces):
    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64).reshape(-1, 3)
    tri = v[f]  # (M, 3, 3)
    x0, z0, y0 = tri[:, 0, 0], tri[:, 0, 2], tri[:, 0, 1]
    ex1, ez1, ey1 = tri[:, 1, 0] - x0, tri[:, 1, 2] - z0, tri[:, 1, 1] - y0
    ex2, ez2, ey2 = tri[:, 2, 0] - x0, tri[:, 2, 2] - z0, tri[:, 2, 1] - y0
    det = ex1 * ez2 - ex2 * ez1
    scale = np.maximum(np.abs(ex1) + np.abs(ez1), np.abs(ex2) + np.abs(ez2))
    keep = np.abs(det) > 1e-12 * np.maximum(scale * scale, 1e-300)  # skip zero xz-area
    cols = [x0, z0, y0, ex1, ez1, ey1, ex2, ez2, ey2, det]
    return np.stack([c[keep] for c in cols], axis=1), tri[keep]


def _hit_heights(t: np.ndarray, px: np.ndarray, pz: np.ndarray):
    """Barycentric point-in-triangle (xz) and surface height; t rows from _triangle_table."""
    dx = px - t[:, 0]
    dz = pz - t[:, 1]
    inv = 1.0 / t[:, 9]
    l1 = (dx * t[:, 7] - t[:, 6] * dz) * inv
    l2 = (t[:, 3] * dz - dx * t[:, 4]) * inv
    l0 = 1.0 - l1 - l2
    inside = (l0 >= -BARY_EPS) & (l1 >= -BARY_EPS) & (l2 >= -BARY_EPS)
    y = t[:, 2] + l1 * t[:, 5] + l2 * t[:, 8]
    return inside, y


def ray_heights_bruteforce(vertices, faces, xz) -> np.ndarray:
    """Highest surface under each xz point by testing every triangle (for small meshes)."""
    t, _ = _triangle_table(vertices, faces)
    xz = np.asarray(xz, dtype=np.float64).reshape(-1, 2)
    out = np.full(len(xz), np.nan)
    for q, (px, pz) in enumerate(xz):
        inside, y = _hit_heights(t, px, pz)
        if inside.any():
            out[q] = y[inside].max()
    return out


class RayOracle:
    """§2 vertical ray from above: height of the highest triangle whose xz-projection
    contains the point (float64 barycentric, inclusive edges), NaN where none."""

    def __init__(self, vertices, faces, max_cells: int = 4_000_000):
        self.tri, tri_xyz = _triangle_table(vertices, faces)
        m = len(self.tri)
        if m == 0:
            self.empty = True
            return
        self.empty = False
        xs, zs = tri_xyz[:, :, 0], tri_xyz[:, :, 2]
        span = max(float(xs.max() - xs.min()), float(zs.max() - zs.min()), 1e-9)
        pad = 1e-9 * span
        bx0, bx1 = xs.min(1) - pad, xs.max(1) + pad
        bz0, bz1 = zs.min(1) - pad, zs.max(1) + pad
        self.x0, self.z0 = float(bx0.min()), float(bz0.min())
        ext_x, ext_z = float(bx1.max()) - self.x0, float(bz1.max()) - self.z0
        cell = float(np.median(np.maximum(bx1 - bx0, bz1 - bz0)))
        cell = max(cell, math.sqrt(max(ext_x * ext_z, 1e-18) / max_cells), 1e-9)
        self.cell = cell
        self.nx = int(ext_x // cell) + 1
        self.nz = int(ext_z // cell) + 1
        ix0 = np.clip(((bx0 - self.x0) // cell).astype(np.int64), 0, self.nx - 1)
        ix1 = np.clip(((bx1 - self.x0) // cell).astype(np.int64), 0, self.nx - 1)
        iz0 = np.clip(((bz0 - self.z0) // cell).astype(np.int64), 0, self.nz - 1)
        iz1 = np.clip(((bz1 - self.z0) // cell).astype(np.int64), 0, self.nz - 1)
        wx = ix1 - ix0 + 1
        wz = iz1 - iz0 + 1
        cnt = wx * wz
        tid = np.repeat(np.arange(m), cnt)
        start = np.cumsum(cnt) - cnt
        local = np.arange(len(tid)) - np.repeat(start, cnt)
        cx = ix0[tid] + local % wx[tid]
        cz = iz0[tid] + local // wx[tid]
        cid = cz * self.nx + cx
        order = np.argsort(cid, kind="stable")
        self.cell_tris = tid[order]
        counts = np.bincount(cid, minlength=self.nx * self.nz)
        self.cell_start = np.concatenate([[0], np.cumsum(counts)])

    def __call__(self, xz) -> np.ndarray:
        xz = np.asarray(xz, dtype=np.float64).reshape(-1, 2)
        out = np.full(len(xz), np.nan)
        if self.empty or len(xz) == 0:
            return out
        chunk = 65536
        for s in range(0, len(xz), chunk):
            out[s : s + chunk] = self._query(xz[s : s + chunk])
        return out

    def _query(self, xz: np.ndarray) -> np.ndarray:
        q = len(xz)
        best = np.full(q, -np.inf)
        fx = (xz[:, 0] - self.x0) / self.cell
        fz = (xz[:, 1] - self.z0) / self.cell
        ok = np.isfinite(fx) & np.isfinite(fz) & (fx >= 0) & (fz >= 0)
        ok &= (fx < self.nx) & (fz < self.nz)
        qi = np.nonzero(ok)[0]
        cid = np.floor(fz[qi]).astype(np.int64) * self.nx + np.floor(fx[qi]).astype(np.int64)
        st = self.cell_start[cid]
        n = self.cell_start[cid + 1] - st
        pq = np.repeat(qi, n)
        off = np.arange(len(pq)) - np.repeat(np.cumsum(n) - n, n)
        pt = self.cell_tris[np.repeat(st, n) + off]
        inside, y = _hit_heights(self.tri[pt], xz[pq, 0], xz[pq, 1])
        np.maximum.at(best, pq[inside], y[inside])
        best[~np.isfinite(best)] = np.nan
        return best


def ray_heights_oracle(vertices, faces, xz) -> np.ndarray:
    """(Q,) float64 highest surface under each xz point, NaN on a miss (SPEC §2)."""
    return RayOracle(vertices, faces)(xz)


# ---------------------------------------------------------------------------------------
# Per-vehicle evaluation state
# ---------------------------------------------------------------------------------------
class _Illegal(Exception):
    """A strike test failed (§3): the table stops."""


def _angle_margin(deg: float, L: float, W: float) -> float:
    """Degrees -> metres arc-length proxy for margins."""
    return math.radians(abs(deg)) * max(L, W) / 2.0


class _Vehicle:
    def __init__(self, corners, g, seg, L, W, clearance, samples, tol):
        self.p = corners  # (4, 2) xz
        self.g = g  # (4,) corner rays g0..g3 (cast once)
        self.seg = seg  # (6, K) ground samples along PAIRS, s_k measured from the lower id
        self.L, self.W, self.clearance = L, W, clearance
        self.K, self.tol = samples, tol
        self.s = np.arange(1, samples + 1, dtype=np.float64) / (samples + 1)
        self.h = np.full(4, np.nan)
        self.rays = 4
        self.margin_tol = math.inf
        self.margin_other = math.inf
        self.margin_label = ""
        self.flags = 0
        self.branch = Branch.NORMAL
        self.region_cache: dict[int, int] = {}

    # -- margins --------------------------------------------------------------------------
    def note(self, lhs: float, rhs: float, label: str = "") -> None:
        d = abs(float(lhs) - float(rhs))
        if not math.isnan(d) and d < self.margin_other:
            self.margin_other = d
            if d < self.margin_tol:
                self.margin_label = label

    def note_tol(self, lhs: float, rhs: float, label: str = "") -> None:
        d = abs(float(lhs) - float(rhs))
        if not math.isnan(d) and d < self.margin_tol:
            self.margin_tol = d
            if d < self.margin_other:
                self.margin_label = label

    def note_choice(self, lhs: float, rhs: float, spread: float, label: str = "") -> None:
        """A tie-break whose alternatives give heights that differ by at most ``spread``:
        only a decision that matters when the alternatives differ by more than
        ``CHOICE_SPREAD`` (or tol); e.g. on exactly planar ground every settle choice gives
        the same heights, and on ground within a millimetre of a plane (a triangulated crater
        bowl filled back by SPEC §6) either choice gives the same pose to the tests'
        tolerance (1e-3 m, 1e-4 rad)."""
        if abs(float(spread)) > max(self.tol, CHOICE_SPREAD):
            self.note(lhs, rhs, label)

    # -- §2 ------------------------------------------------------------------------------
    def ray_corner(self, k: int) -> None:
        """h_k = ray(p_k), using the corner ray cast once at the start."""
        self.h[k] = self.g[k]

    def below(self, k: int) -> bool:
        """§2 "below the terrain": h < ray(p) - tol."""
        thr = self.g[k] - self.tol
        self.note_tol(self.h[k], thr, f"below-terrain {k}")
        return bool(self.h[k] < thr)

    # -- §3 ------------------------------------------------------------------------------
    def samples_from(self, a: int, b: int):
        """Ground g_k along a->b at s_k = k/(K+1) measured from a."""
        i, j = (a, b) if a < b else (b, a)
        gk = self.seg[PAIR_INDEX[(i, j)]]
        if a > b:
            gk = gk[::-1]
        return gk

    def obstruction(self, a: int, b: int) -> float:
        """§3 o = max_k (g_k - l_k), -inf if no sample hits. Counts K rays."""
        self.rays += self.K
        gk = self.samples_from(a, b)
        lk = self.h[a] + self.s * (self.h[b] - self.h[a])
        d = gk - lk
        d = d[~np.isnan(d)]
        return float(d.max()) if len(d) else -math.inf

    def has_obstruction(self, a: int, b: int) -> tuple[bool, float]:
        """§3 "has an obstruction": o > tol."""
        o = self.obstruction(a, b)
        self.note_tol(o, self.tol, f"obstruction ({a},{b}) vs tol")
        return o > self.tol, o

    def pivot_height(self, b: int, a: int) -> float:
        """§3 pivot-raise b about a: max(h_b, max_k [h_a + (g_k - h_a)/s_k])."""
        gk = self.samples_from(a, b)
        m = ~np.isnan(gk)
        cand = self.h[a] + (gk[m] - self.h[a]) / self.s[m]
        return float(max(self.h[b], cand.max())) if m.any() else float(self.h[b])

    def pivot_raise(self, b: int, a: int) -> None:
        self.h[b] = self.pivot_height(b, a)

    def lift(self, a: int, b: int, o: float) -> None:
        """§3 lift a and b by o."""
        self.h[a] += o
        self.h[b] += o

    def strike_test(self, a: int, b: int) -> None:
        """§3 strike test on edge pair (a, b): o > clearance -> BELLY_STRIKE, stop."""
        o = self.obstruction(a, b)
        self.note(o, self.clearance, f"strike ({a},{b}) vs clearance")
        if o > self.clearance:
            raise _Illegal()


# ---------------------------------------------------------------------------------------
# §4 normal terrain: settle rule
# ---------------------------------------------------------------------------------------
def settle(v: _Vehicle) -> None:
    g = v.g
    # Both diagonal choices give heights within |excess| of each other (continuous), and
    # the tie-breaks below pick corners whose results differ by |excess|.
    excess = (g[0] + g[3]) - (g[1] + g[2])
    v.note_choice(g[0] + g[3], g[1] + g[2], excess, "settle diagonal")
    if g[0] + g[3] >= g[1] + g[2]:
        # high diagonal {0,3}: keep h0, h3; keep the higher of {1,2} (tie: 1)
        v.h[0], v.h[3] = g[0], g[3]
        v.note_choice(g[1], g[2], excess, "settle 1 vs 2")
        if g[1] >= g[2]:
            v.h[1] = g[1]
            compute_corner(v.h, 2)
        else:
            v.h[2] = g[2]
            compute_corner(v.h, 1)
    else:
        # high diagonal {1,2}: keep h1, h2; keep the higher of {0,3} (tie: 0)
        v.h[1], v.h[2] = g[1], g[2]
        v.note_choice(g[0], g[3], excess, "settle 0 vs 3")
        if g[0] >= g[3]:
            v.h[0] = g[0]
            compute_corner(v.h, 3)
        else:
            v.h[3] = g[3]
            compute_corner(v.h, 0)


# ---------------------------------------------------------------------------------------
# §5 earth ridge
# ---------------------------------------------------------------------------------------
def ridge_local(feat, x, z):
    psi = math.radians(feat["yaw_deg"])
    dx, dz = x - feat["cx"], z - feat["cz"]
    xp = dx * math.cos(psi) + dz * math.sin(psi)
    zp = -dx * math.sin(psi) + dz * math.cos(psi)
    u = (abs(xp) - feat["top_length"] / 2.0) / feat["end_run"]
    w = (abs(zp) - feat["top_width"] / 2.0) / feat["side_run"]
    return xp, zp, u, w


def ridge_region(feat, x, z, note=None) -> int:
    """§5 region table (-1 outside, 0 top, 1..4 faces), recording decision margins."""
    xp, zp, u, v = ridge_local(feat, x, z)
    re, rs = feat["end_run"], feat["side_run"]
    note = note or (lambda a, b, label="": None)
    # outside: u > 1 or v > 1 (short-circuit)
    note(u * re, re, "ridge region u vs 1")
    if u > 1:
        return -1
    note(v * rs, rs, "ridge region v vs 1")
    if v > 1:
        return -1
    # top: u <= 0 and v <= 0
    note(u * re, 0.0, "ridge region u vs 0")
    if u <= 0:
        note(v * rs, 0.0, "ridge region v vs 0")
        if v <= 0:
            return 0
    # sides: v >= u (then v > 0 is implied) / ends: u > v (then u > 0 is implied)
    note(v * min(re, rs), u * min(re, rs), "ridge region v vs u")
    if v >= u:
        note(zp, 0.0, "ridge region sign z'")
        return 1 if zp > 0 else 2
    note(xp, 0.0, "ridge region sign x'")
    return 3 if xp > 0 else 4


def ridge_face_angle(feat, region: int) -> float:
    """§5 outward horizontal normal angle (degrees) of faces 1..4."""
    return feat["yaw_deg"] + {1: 90.0, 2: 270.0, 3: 0.0, 4: 180.0}[region]


def _sector_note(v: _Vehicle, r: float, bounds, label: str) -> None:
    v.note(_angle_margin(min(abs(r - b) for b in bounds), v.L, v.W), 0.0, label)


def ridge_table(v: _Vehicle, feat, centre_region: int, psi_deg: float) -> None:
    def R(k):
        if k not in v.region_cache:
            v.region_cache[k] = ridge_region(feat, v.p[k, 0], v.p[k, 1], v.note)
        return v.region_cache[k]

    if centre_region == 0:
        ridge_top(v, feat, psi_deg)
        return
    a = ridge_face_angle(feat, centre_region)
    r = (a - psi_deg) % 360.0
    _sector_note(v, r, (45.0, 135.0, 225.0, 315.0), "ridge side sector")
    if 225.0 <= r < 315.0:
        v.branch = Branch.RIDGE_A
        ridge_case_ab(v, centre_region, R, up=(1, 3), down=(0, 2))
    elif 45.0 <= r < 135.0:
        v.branch = Branch.RIDGE_B
        ridge_case_ab(v, centre_region, R, up=(0, 2), down=(1, 3))
    elif 135.0 <= r < 225.0:
        v.branch = Branch.RIDGE_C
        ridge_case_cd(v, R, up=(0, 1), down=(2, 3), tracks=((0, 2), (1, 3)))
    else:
        v.branch = Branch.RIDGE_D
        ridge_case_cd(v, R, up=(2, 3), down=(0, 1), tracks=((1, 3), (0, 2)))


def ridge_top(v: _Vehicle, feat, psi_deg: float) -> None:
    """§5 top face: along the long axis (within 45° of face 3/4) -> rays + settle."""
    along = False
    for face in (3, 4):
        r = (ridge_face_angle(feat, face) - psi_deg) % 360.0
        _sector_note(v, r, (45.0, 315.0), "ridge top heading")
        if r < 45.0 or r >= 315.0:
            along = True
            break
    if along:
        v.branch = Branch.RIDGE_TOP_ALONG
        settle(v)
    else:
        v.branch = Branch.RIDGE_TOP_FLAT
        v.h[:] = feat["y_base"] + feat["height"]


def ridge_case_ab(v: _Vehicle, k: int, R, up, down) -> None:
    """§5 case a (up=(1,3), down=(0,2)) and its mirror case b (up=(0,2), down=(1,3)).

    up = (front, rear) of the uphill track, down likewise for the downhill track.
    """
    uf, ur = up
    df, dr = down
    # 1. uphill track by ray
    v.ray_corner(uf)
    v.ray_corner(ur)
    # 2. if on different faces and obstructed: raise the points not on face k
    if R(uf) != R(ur):
        obstructed, o = v.has_obstruction(uf, ur)
        if obstructed:
            off = [c for c in (uf, ur) if R(c) != k]
            if len(off) == 2:
                v.lift(uf, ur, o)
            else:
                b = off[0]
                a = uf if b == ur else ur
                v.pivot_raise(b, a)
    # 3. downhill front by ray  4. compute downhill rear
    v.ray_corner(df)
    compute_corner(v.h, dr)
    # 5. if below the terrain: ray it, compute the downhill front
    if v.below(dr):
        v.ray_corner(dr)
        compute_corner(v.h, df)
    # 6. if on different faces and obstructed: lift the downhill track
    if R(df) != R(dr):
        obstructed, o = v.has_obstruction(df, dr)
        if obstructed:
            v.lift(df, dr, o)


def ridge_case_cd(v: _Vehicle, R, up, down, tracks) -> None:
    """§5 case c (up=(0,1) front, down=(2,3)) and case d (up=(2,3) rear, down=(0,1)).

    In case c the ray order of step 3-5 is: h2 by ray, compute 3, (3 below) ray 3 and
    compute 2; in case d: h0 by ray, compute 1, (1 below) ray 1 and compute 0. I.e. the
    left corner of the downhill edge is cast first.
    """
    ul, ur = up
    dl, dr = down
    # 1. uphill edge by ray  2. strike test if the edge crosses faces
    v.ray_corner(ul)
    v.ray_corner(ur)
    if R(ul) != R(ur):
        v.strike_test(ul, ur)
    # 3. downhill-left by ray  4. compute downhill-right
    v.ray_corner(dl)
    compute_corner(v.h, dr)
    # 5. if below the terrain: ray it, compute downhill-left
    if v.below(dr):
        v.ray_corner(dr)
        compute_corner(v.h, dl)
    # 6, 7. the tracks in the SPEC's order (c: {0,2} then {1,3}; d: {1,3} then {0,2})
    for a, b in tracks:
        obstructed, o = v.has_obstruction(a, b)
        if obstructed:
            v.lift(a, b, o)
    # 8. strike test on the downhill edge
    v.strike_test(dl, dr)


# ---------------------------------------------------------------------------------------
# §6 shell crater
# ---------------------------------------------------------------------------------------
def crater_table(v: _Vehicle, feat) -> None:
    rc = feat["radius"]
    inside = []
    for k in range(4):
        d = math.hypot(v.p[k, 0] - feat["cx"], v.p[k, 1] - feat["cz"])
        v.note(d, rc, f"crater inside {k}")
        if d < rc:
            inside.append(k)
    n = len(inside)
    if n == 4:
        v.branch = Branch.CRATER_ALL_IN
        crater_all_in(v)
    elif n == 0:
        v.branch = Branch.CRATER_IN_0
        settle(v)  # §6.3 |I| = 0 [gap]: normal terrain
    elif n == 1:
        v.branch = Branch.CRATER_IN_1
        crater_in_1(v, inside[0])
    elif n == 2:
        i, j = inside
        if TRACK_NB[i] == j:
            v.branch = Branch.CRATER_IN_2_SAME_TRACK
            crater_in_2_same(v, inside)
        else:
            v.branch = Branch.CRATER_IN_2_OTHER
            crater_in_2_other(v, inside)
    else:
        v.branch = Branch.CRATER_IN_3
        crater_in_3(v, inside)


def crater_all_in(v: _Vehicle) -> None:
    """§6.2 all four corners inside."""
    g = v.g
    # a. T = highest g (tie: lowest id); keep the three lower points
    t = int(np.argmax(g))  # argmax returns the first maximum = lowest id
    others = sorted((float(g[k]) for k in range(4) if k != t), reverse=True)
    excess = (g[0] + g[3]) - (g[1] + g[2])
    v.note_choice(g[t], others[0], excess, "crater all-in highest T")
    for k in range(4):
        if k != t:
            v.ray_corner(k)
    # b. compute T
    compute_corner(v.h, t)
    # c. if T below: h_T = g_T, compute the higher-g neighbour (tie: track neighbour)
    if v.below(t):
        v.h[t] = g[t]
        tn, en = TRACK_NB[t], EDGE_NB[t]
        v.note_choice(g[tn], g[en], excess, "crater all-in neighbour")
        compute_corner(v.h, tn if g[tn] >= g[en] else en)


def crater_in_1(v: _Vehicle, c: int) -> None:
    """§6.3 |I| = 1, corner c inside."""
    v.ray_corner(c)
    # 1. track neighbour m: ray; if obstructed, pivot-raise m about c
    m = TRACK_NB[c]
    v.ray_corner(m)
    obstructed, _ = v.has_obstruction(c, m)
    if obstructed:
        v.pivot_raise(m, c)
    # 2. edge neighbour n: ray; strike test on (c, n)
    n = EDGE_NB[c]
    v.ray_corner(n)
    v.strike_test(c, n)
    # 3. compute the diagonal corner
    compute_corner(v.h, DIAG[c])


def crater_in_2_same(v: _Vehicle, inside) -> None:
    """§6.3 |I| = 2 on one track."""
    for k in inside:
        v.ray_corner(k)
    outside = sorted(k for k in range(4) if k not in inside)
    for attempt, o in enumerate(outside):
        q = outside[1 - attempt]
        # 1. outside corner o by ray; strike test with its (inside) edge neighbour
        v.ray_corner(o)
        v.strike_test(o, EDGE_NB[o])
        # 2. compute the remaining corner q; if below, retry with q
        compute_corner(v.h, q)
        if not v.below(q):
            return
    v.flags |= int(Flags.UNRESOLVED)  # second try also below: keep it [gap]


def crater_in_2_other(v: _Vehicle, inside) -> None:
    """§6.3 |I| = 2, front pair, rear pair or a diagonal."""
    for k in inside:
        v.ray_corner(k)
    outside = sorted(k for k in range(4) if k not in inside)
    for attempt, o in enumerate(outside):
        q = outside[1 - attempt]
        # 1. o by ray; if obstruction(t, o) with t its (inside) track neighbour: pivot-raise
        v.ray_corner(o)
        t = TRACK_NB[o]
        obstructed, _ = v.has_obstruction(t, o)
        if obstructed:
            v.pivot_raise(o, t)
        # 2. compute q; if obstruction(q's track neighbour, q), retry with q
        compute_corner(v.h, q)
        obstructed, _ = v.has_obstruction(TRACK_NB[q], q)
        if not obstructed:
            return
    v.flags |= int(Flags.UNRESOLVED)  # second failure: keep the second try [gap]


def crater_in_3(v: _Vehicle, inside) -> None:
    """§6.3 |I| = 3, P outside, S its track neighbour, X its edge neighbour."""
    p = next(k for k in range(4) if k not in inside)
    s, x = TRACK_NB[p], EDGE_NB[p]
    # 1. the three inside corners by ray  2. compute P
    for k in inside:
        v.ray_corner(k)
    compute_corner(v.h, p)
    # 3. if obstruction(S, P): raise P and X by the pivot amount, or lift P and S
    obstructed, o = v.has_obstruction(s, p)
    if obstructed:
        v.note(v.h[s], v.h[x], "crater 3-in h_S vs h_X")
        if v.h[s] < v.h[x]:
            delta = max(0.0, v.pivot_height(p, s) - v.h[p])
            v.h[p] += delta
            v.h[x] += delta
        else:
            v.lift(p, s, o)


# ---------------------------------------------------------------------------------------
# §7 governing feature (vectorised over vehicles, features in scene order)
# ---------------------------------------------------------------------------------------
def governing_features(features, cx, cz):
    """Index of the first feature whose footprint contains each centre (-1: none), and
    the margin of the containment tests made on the way (metres)."""
    n = len(cx)
    gov = np.full(n, -1, dtype=np.int64)
    margin = np.full(n, np.inf)
    for fi, feat in enumerate(features):
        todo = gov < 0
        if not todo.any():
            break
        if feat["kind"] == "ridge":
            psi = math.radians(feat["yaw_deg"])
            dx, dz = cx - feat["cx"], cz - feat["cz"]
            xp = dx * math.cos(psi) + dz * math.sin(psi)
            zp = -dx * math.sin(psi) + dz * math.cos(psi)
            eu = np.abs(xp) - feat["top_length"] / 2.0 - feat["end_run"]  # (u - 1) * Re
            ev = np.abs(zp) - feat["top_width"] / 2.0 - feat["side_run"]  # (v - 1) * Rs
            contains = (eu <= 0) & (ev <= 0)
            m = np.where(eu > 0, np.abs(eu), np.minimum(np.abs(eu), np.abs(ev)))
        elif feat["kind"] == "crater":
            d = np.hypot(cx - feat["cx"], cz - feat["cz"])
            contains = d < feat["radius"]
            m = np.abs(d - feat["radius"])
        else:
            raise ValueError(f"unknown feature kind {feat['kind']!r}")
        margin = np.where(todo, np.minimum(margin, m), margin)
        gov = np.where(todo & contains, fi, gov)
    return gov, margin


def crater_fill(features, governing, points) -> np.ndarray:
    """§6 the bowl filled back: ``sum D (1 - (d/Rc)^2)`` over the craters whose open disc
    holds each point and that do not govern its vehicle.

    ``points`` (..., 2) xz; ``governing`` the vehicle's governing feature index, broadcast
    against ``points[..., 0]``. Returns the height [m] to add to ``ray(p)`` there.
    """
    points = np.asarray(points, dtype=np.float64)
    fill = np.zeros(points.shape[:-1])
    for fi, feat in enumerate(features):
        if feat["kind"] != "crater":
            continue
        d2 = (points[..., 0] - feat["cx"]) ** 2 + (points[..., 1] - feat["cz"]) ** 2
        r2 = feat["radius"] ** 2
        seen_filled = (d2 < r2) & (np.asarray(governing) != fi)
        fill += np.where(seen_filled, feat["depth"] * (1.0 - d2 / r2), 0.0)
    return fill


# ---------------------------------------------------------------------------------------
# §9 extensions
# ---------------------------------------------------------------------------------------
def hull_params(n: int):
    t = np.arange(1, n + 1, dtype=np.float64) / (n + 1)
    a, b = np.meshgrid(t, t, indexing="ij")
    return a.ravel(), b.ravel()


def hull_plane(h, a, b):
    """Bilinear contact plane: h0 at (a=1,b=0), h1 (1,1), h2 (0,0), h3 (0,1)."""
    return (1 - a) * (1 - b) * h[2] + (1 - a) * b * h[3] + a * (1 - b) * h[0] + a * b * h[1]


# ---------------------------------------------------------------------------------------
# Batch driver
# ---------------------------------------------------------------------------------------
def _vehicle_arrays(vehicles):
    keys = ["cx", "cz", "heading_deg", "length", "width", "clearance"]
    vals = [np.asarray(vehicles[k], dtype=np.float64) for k in keys]
    vals.append(np.asarray(vehicles.get("max_pitch_deg", np.inf), dtype=np.float64))
    vals.append(np.asarray(vehicles.get("max_roll_deg", np.inf), dtype=np.float64))
    vals = np.broadcast_arrays(*[np.atleast_1d(x) for x in vals])
    return [np.array(x, dtype=np.float64).ravel() for x in vals]


def corner_points(cx, cz, psi_deg, L, W):
    """§1 corner positions, (V, 4, 2)."""
    psi = np.radians(psi_deg)
    f = np.stack([np.cos(psi), np.sin(psi)], -1)
    s = np.stack([-np.sin(psi), np.cos(psi)], -1)
    c = np.stack([cx, cz], -1)
    hl, hw = (L / 2.0)[:, None], (W / 2.0)[:, None]
    return np.stack(
        [c + hl * f - hw * s, c + hl * f + hw * s, c - hl * f - hw * s, c - hl * f + hw * s], 1
    )


def evaluate_oracle(
    vertices,
    faces,
    features,
    vehicles,
    *,
    samples=16,
    tol=1e-4,
    previous=None,
    hull_check=False,
    hull_grid=4,
    ray=None,
) -> dict:
    """Evaluate every vehicle by SPEC §1-§9 in float64. See the module docstring."""
    ray = ray if ray is not None else RayOracle(vertices, faces)
    cx, cz, psi_deg, L, W, clr, max_pitch, max_roll = _vehicle_arrays(vehicles)
    nv = len(cx)
    K = int(samples)
    features = list(features)

    # §2 corner rays g0..g3, cast once; §3 ground samples along every corner pair
    P = corner_points(cx, cz, psi_deg, L, W)  # (V, 4, 2)
    g_corner = ray(P.reshape(-1, 2)).reshape(nv, 4)
    s = np.arange(1, K + 1, dtype=np.float64) / (K + 1)
    seg_pts = np.stack(
        [
            P[:, i, None, :] + s[None, :, None] * (P[:, j, None, :] - P[:, i, None, :])
            for i, j in PAIRS
        ],
        1,
    )  # (V, 6, K, 2)
    g_seg = ray(seg_pts.reshape(-1, 2)).reshape(nv, 6, K)

    gov, gov_margin = governing_features(features, cx, cz)
    # §6: a crater is seen only by the vehicles it governs; the others read its bowl filled
    g_corner = g_corner + crater_fill(features, gov[:, None], P)
    g_seg = g_seg + crater_fill(features, gov[:, None, None], seg_pts)

    heights = np.full((nv, 4), np.nan)
    status = np.zeros(nv, dtype=np.int64)
    branch = np.zeros(nv, dtype=np.int64)
    flags = np.zeros(nv, dtype=np.int64)
    m_tol = np.full(nv, np.inf)
    m_other = np.full(nv, np.inf)
    rays = np.zeros(nv, dtype=np.int64)
    labels = np.empty(nv, dtype=object)
    ha, hb = hull_params(int(hull_grid))

    for i in range(nv):
        v = _Vehicle(P[i], g_corner[i], g_seg[i], L[i], W[i], clr[i], K, tol)
        v.note(gov_margin[i], 0.0, "governing footprint")
        st = Status.OK
        if np.isnan(v.g).any():
            st = Status.NO_GROUND  # §2: no table runs
        else:
            try:
                fi = gov[i]
                if fi < 0:
                    settle(v)  # §4
                elif features[fi]["kind"] == "ridge":
                    feat = features[fi]
                    creg = ridge_region(feat, cx[i], cz[i], v.note)
                    ridge_table(v, feat, creg, psi_deg[i])
                else:
                    crater_table(v, features[fi])
            except _Illegal:
                st = Status.BELLY_STRIKE
        h = v.h
        if st == Status.OK and hull_check:
            st = _hull_check(v, ray, features, gov[i], cx[i], cz[i], psi_deg[i], ha, hb)
        if st == Status.OK:
            pitch, roll = _pitch_roll(h, L[i], W[i])
            mp, mr = math.radians(max_pitch[i]), math.radians(max_roll[i])
            for ang, lim in ((pitch, mp), (roll, mr)):
                if math.isfinite(lim):
                    v.note(
                        _angle_margin(math.degrees(abs(ang) - lim), L[i], W[i]), 0.0, "too steep"
                    )
            if abs(pitch) > mp or abs(roll) > mr:
                st = Status.TOO_STEEP
        heights[i] = h
        status[i] = int(st)
        branch[i] = int(v.branch)
        flags[i] = v.flags
        m_tol[i] = v.margin_tol
        m_other[i] = v.margin_other
        rays[i] = v.rays
        labels[i] = v.margin_label

    # §8 illegal positions report the previous pose (or NaN)
    illegal = status != int(Status.OK)
    if previous is not None:
        prev = np.broadcast_to(np.asarray(previous, dtype=np.float64), (nv, 4))
        heights[illegal] = prev[illegal]
    else:
        heights[illegal] = np.nan
    y = heights.mean(axis=1)
    pitch = np.arctan2(((heights[:, 0] + heights[:, 1]) - (heights[:, 2] + heights[:, 3])) / 2, L)
    roll = np.arctan2(((heights[:, 0] + heights[:, 2]) - (heights[:, 1] + heights[:, 3])) / 2, W)
    return {
        "heights": heights,
        "y": y,
        "pitch": pitch,
        "roll": roll,
        "status": status,
        "branch": branch,
        "flags": flags,
        "feature": gov.astype(np.int64),
        "margin": np.minimum(m_tol, m_other),
        "margin_tol": m_tol,
        "margin_other": m_other,
        "rays": rays,
        "margin_label": labels,
    }


def _pitch_roll(h, L, W):
    """§8 pitch (nose up +) and roll (left side up +), radians."""
    pitch = math.atan2(((h[0] + h[1]) - (h[2] + h[3])) / 2.0, L)
    roll = math.atan2(((h[0] + h[2]) - (h[1] + h[3])) / 2.0, W)
    return pitch, roll


def _hull_check(v: _Vehicle, ray, features, governing, cx, cz, psi_deg, ha, hb):
    """§9 hull check: ground (as the vehicle sees it, §6) more than clearance above the
    contact plane -> BELLY_STRIKE."""
    psi = math.radians(psi_deg)
    f = np.array([math.cos(psi), math.sin(psi)])
    s = np.array([-math.sin(psi), math.cos(psi)])
    c = np.array([cx, cz])
    lon = -v.L / 2.0 + ha * v.L
    lat = -v.W / 2.0 + hb * v.W
    pts = c[None, :] + lon[:, None] * f[None, :] + lat[:, None] * s[None, :]
    ground = ray(pts) + crater_fill(features, governing, pts)
    plane = hull_plane(v.h, ha, hb)
    rise = ground - plane
    hit = ~np.isnan(rise)
    for r in rise[hit]:
        v.note(r, v.clearance, "hull check")
    if np.any(rise[hit] > v.clearance):
        return Status.BELLY_STRIKE
    return Status.OK
