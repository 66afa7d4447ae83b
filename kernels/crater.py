"""The crater kind's kernels: the SPEC §6 table (all four corners inside, one, two, three).

A crater's footprint test (``crater_inside``) sits with the feature records in
kernels/features.py, below the ground (the other craters' fill and the footprint test read it);
this module is the table above the ground, which ``kinds.special_table`` dispatches to by
the feature's kind code. Host side: warp_terrain/scene/feature_crater.py.
"""

from typing import Any

import warp as wp

from ..enums import Branch
from .features import FeatureParams, crater_inside
from .tables import (
    FLAG_UNRESOLVED,
    STATUS_OK,
    Footprint,
    TableState,
    below_terrain,
    compute_corner,
    obstructed,
    pivot_if_obstructed,
    sample_pair,
    set_height,
    settle,
    strike_test,
)

wp.set_module_options({"enable_backward": False})

# Branch codes: warp_terrain/enums.py is their one definition (SPEC §8).
BRANCH_CRATER_ALL_IN = wp.constant(int(Branch.CRATER_ALL_IN))
BRANCH_CRATER_IN_0 = wp.constant(int(Branch.CRATER_IN_0))
BRANCH_CRATER_IN_1 = wp.constant(int(Branch.CRATER_IN_1))
BRANCH_CRATER_IN_2_SAME_TRACK = wp.constant(int(Branch.CRATER_IN_2_SAME_TRACK))
BRANCH_CRATER_IN_2_OTHER = wp.constant(int(Branch.CRATER_IN_2_OTHER))
BRANCH_CRATER_IN_3 = wp.constant(int(Branch.CRATER_IN_3))


@wp.func
def crater_all_inside(ground: Any, fp: Footprint, st: TableState) -> TableState:
    """SPEC §6.2: all four corners inside the rim."""
    g = fp.g
    # a. T = the corner with the highest ground (tie: lowest id); keep the three lower points.
    t = int(0)
    for k in range(1, 4):
        if g[k] > g[t]:
            t = k
    out = st
    # b. compute T.
    out.h = compute_corner(g, t)
    # c. if T is below the terrain: h_T = g_T, and compute instead the neighbour of T
    #    (track or edge) with the higher ground (tie: the track neighbour).
    if below_terrain(ground, fp, out.h, t):
        track = t ^ 2
        edge = t ^ 1
        other = edge
        if g[track] >= g[edge]:
            other = track
        out.h = compute_corner(g, other)
    return out


@wp.func
def crater_one_inside(ground: Any, fp: Footprint, st: TableState, v: int) -> TableState:
    """SPEC §6.3, |I| = 1 with corner v inside (v takes its ray height)."""
    out = st
    out.h = fp.g
    # 1. m = v's track neighbour by ray; if obstruction(v, m): pivot-raise m about v.
    out = pivot_if_obstructed(ground, fp, out, v, v ^ 2)
    # 2. n = v's edge neighbour by ray; strike test on (v, n).
    out = strike_test(ground, fp, out, v, v ^ 1)
    if out.status != STATUS_OK:
        return out
    # 3. compute the remaining corner (v's diagonal).
    out.h = compute_corner(out.h, 3 - v)
    return out


@wp.func
def crater_two_same_track_try(ground: Any, fp: Footprint, st: TableState, o: int) -> TableState:
    """One try of SPEC §6.3 |I| = 2 same track, starting at outside corner o."""
    out = st
    # 1. h_o by ray; strike test on (o, its edge neighbour, inside).
    out.h = set_height(out.h, o, fp.g[o])
    out = strike_test(ground, fp, out, o, o ^ 1)
    if out.status != STATUS_OK:
        return out
    # 2. compute the remaining corner q (o's track neighbour).
    out.h = compute_corner(out.h, o ^ 2)
    return out


@wp.func
def crater_two_same_track(ground: Any, fp: Footprint, st: TableState, o: int) -> TableState:
    """SPEC §6.3 |I| = 2 on one track; ``o`` is the lower-id outside corner."""
    out = st
    out.h = fp.g  # inside corners take ray heights
    out = crater_two_same_track_try(ground, fp, out, o)
    if out.status != STATUS_OK:
        return out
    q = o ^ 2
    if below_terrain(ground, fp, out.h, q):
        # 2. q below the terrain: start again at 1 with q.
        out = crater_two_same_track_try(ground, fp, out, q)
        if out.status != STATUS_OK:
            return out
        if below_terrain(ground, fp, out.h, o):  # second failure: keep it, flag [gap]
            out.flags = out.flags | FLAG_UNRESOLVED
    return out


@wp.func
def crater_two_other_try(ground: Any, fp: Footprint, st: TableState, o: int, q: int):
    """One try of SPEC §6.3 |I| = 2 not on one track: ray at outside corner o, compute q.

    Returns (state, whether q then has an obstruction with its track neighbour).
    """
    out = st
    # 1. h_o by ray; if obstruction(t, o), t its (inside) track neighbour: pivot-raise o about t.
    out.h = set_height(out.h, o, fp.g[o])
    out = pivot_if_obstructed(ground, fp, out, o ^ 2, o)
    # 2. compute the remaining corner q; does it have an obstruction with its track neighbour?
    out.h = compute_corner(out.h, q)
    out, fails = obstructed(ground, fp, out, q ^ 2, q)
    return out, fails


@wp.func
def crater_two_other(ground: Any, fp: Footprint, st: TableState, o: int, q: int) -> TableState:
    """SPEC §6.3 |I| = 2 front pair, rear pair or diagonal; outside corners o < q."""
    out = st
    out.h = fp.g  # inside corners take ray heights
    out, fails = crater_two_other_try(ground, fp, out, o, q)
    if fails:
        # 2. obstruction(q's track neighbour, q): start again at 1 with q.
        out, fails_again = crater_two_other_try(ground, fp, out, q, o)
        if fails_again:  # second failure: keep the second try, flag [gap]
            out.flags = out.flags | FLAG_UNRESOLVED
    return out


@wp.func
def crater_three_inside(ground: Any, fp: Footprint, st: TableState, p: int) -> TableState:
    """SPEC §6.3 |I| = 3 with P = ``p`` outside, S its track and X its edge neighbour."""
    s = p ^ 2
    x = p ^ 1
    out = st
    # 1. the three inside corners by ray; 2. compute P.
    out.h = compute_corner(fp.g, p)
    # 3. if obstruction(S, P): if h_S < h_X raise P and X by the amount pivot-raising P about
    #    S needs; otherwise lift P and S.
    out, o, pivot_hp = sample_pair(ground, fp, out, s, p)
    if o > ground.options.tol:
        h = out.h
        if h[s] < h[x]:
            raise_by = wp.max(pivot_hp - h[p], 0.0)
            h[p] = h[p] + raise_by
            h[x] = h[x] + raise_by
        else:
            h[p] = h[p] + o
            h[s] = h[s] + o
        out.h = h
    return out


@wp.func
def crater_table(ground: Any, fp: Footprint, st: TableState, f: FeatureParams):
    """SPEC §6: the crater table for a vehicle whose centre is inside crater ``f``.
    Returns (state, branch)."""
    inside_count = int(0)
    inside_mask = int(0)
    for k in range(4):
        if crater_inside(f, fp.px[k], fp.pz[k]):
            inside_count += 1
            inside_mask = inside_mask | (1 << k)
    # lowest-id outside corners o < q (when there are any)
    o = int(-1)
    q = int(-1)
    for k in range(4):
        if (inside_mask & (1 << k)) == 0:
            if o < 0:
                o = k
            elif q < 0:
                q = k
    if inside_count == 4:  # §6.2
        return crater_all_inside(ground, fp, st), BRANCH_CRATER_ALL_IN
    if inside_count == 0:  # §6.3 |I| = 0 [gap]: normal terrain
        return settle(fp, st), BRANCH_CRATER_IN_0
    if inside_count == 1:
        v = int(0)
        for k in range(4):
            if (inside_mask & (1 << k)) != 0:
                v = k
        return crater_one_inside(ground, fp, st, v), BRANCH_CRATER_IN_1
    if inside_count == 2:
        if inside_mask == 5 or inside_mask == 10:  # {0, 2} or {1, 3}: one track
            return crater_two_same_track(ground, fp, st, o), BRANCH_CRATER_IN_2_SAME_TRACK
        return crater_two_other(ground, fp, st, o, q), BRANCH_CRATER_IN_2_OTHER
    return crater_three_inside(ground, fp, st, o), BRANCH_CRATER_IN_3
