"""Mobility maps (issue #17): the lattice fleet, the per-cell layers and reachability.

A map evaluates every lattice point of a region in every one of H evenly spaced headings with
the ordinary evaluator (kernels/evaluate.py, kernels/pipeline.py); these kernels only build
that fleet on the device, fold its results into per-cell layers, and flood-fill the cells a
vehicle can reach. Fleet row ``i`` of a chunk is cell ``first_cell + i // H`` (row-major: row
``r`` along +z, column ``q`` along +x) in heading ``i % H``, so the H poses of a cell are
neighbours in memory and in space.
"""

import warp as wp

from .tables import STATUS_BELLY_STRIKE as BELLY_STRIKE
from .tables import STATUS_COLLISION as COLLISION
from .tables import STATUS_HEADROOM as HEADROOM
from .tables import STATUS_NO_GROUND as NO_GROUND
from .tables import STATUS_OK as OK
from .tables import STATUS_TOO_STEEP as TOO_STEEP

wp.set_module_options({"enable_backward": False})


@wp.kernel
def lattice_fleet_kernel(
    first_cell: int,
    nx: int,
    headings: int,
    xs: wp.array(dtype=float),
    zs: wp.array(dtype=float),
    headings_deg: wp.array(dtype=float),
    cx: wp.array(dtype=float),
    cz: wp.array(dtype=float),
    heading_deg: wp.array(dtype=float),
):
    """Fleet row i: the centre of cell ``first_cell + i // headings`` (``xs[q]``, ``zs[r]``,
    local coordinates [m]) in heading ``headings_deg[i % headings]`` [deg]."""
    i = wp.tid()
    c = first_cell + i / headings
    h = i - (i / headings) * headings
    r = c / nx
    cx[i] = xs[c - r * nx]
    cz[i] = zs[r]
    heading_deg[i] = headings_deg[h]


@wp.kernel
def cell_layers_kernel(
    first_cell: int,
    headings: int,
    status: wp.array(dtype=int),
    pitch: wp.array(dtype=float),
    roll: wp.array(dtype=float),
    feature: wp.array(dtype=int),
    legal_count: wp.array(dtype=int),
    mask: wp.array(dtype=wp.uint64),
    max_pitch_deg: wp.array(dtype=float),
    max_roll_deg: wp.array(dtype=float),
    cause: wp.array(dtype=int),
    governing: wp.array(dtype=int),
):
    """Cell ``first_cell + j`` from its H evaluations (rows ``j * H ..``): legal headings
    (count and bit mask, bit h = heading h), max |pitch| and |roll| over them [deg] (NaN when
    none), the most frequent cause of the illegal ones (ties: COLLISION, BELLY_STRIKE,
    TOO_STEEP, NO_GROUND, HEADROOM; OK when none) and the governing feature (SPEC §7: of the centre, the same in
    every heading)."""
    j = wp.tid()
    c = first_cell + j
    base = j * headings
    m = wp.uint64(0)
    n_ok = int(0)
    n_belly = int(0)
    n_steep = int(0)
    n_ground = int(0)
    n_collision = int(0)
    n_headroom = int(0)
    mp = float(-1.0)
    mr = float(-1.0)
    for h in range(headings):
        s = status[base + h]
        if s == OK:
            m = m | (wp.uint64(1) << wp.uint64(h))
            n_ok += 1
            mp = wp.max(mp, wp.abs(pitch[base + h]))
            mr = wp.max(mr, wp.abs(roll[base + h]))
        elif s == BELLY_STRIKE:
            n_belly += 1
        elif s == TOO_STEEP:
            n_steep += 1
        elif s == COLLISION:
            n_collision += 1
        elif s == HEADROOM:
            n_headroom += 1
        else:
            n_ground += 1
    legal_count[c] = n_ok
    mask[c] = m
    nan = wp.nan
    if n_ok > 0:
        max_pitch_deg[c] = wp.degrees(mp)
        max_roll_deg[c] = wp.degrees(mr)
    else:
        max_pitch_deg[c] = nan
        max_roll_deg[c] = nan
    worst = OK
    most = int(0)
    if n_collision > most:
        worst = COLLISION
        most = n_collision
    if n_belly > most:
        worst = BELLY_STRIKE
        most = n_belly
    if n_steep > most:
        worst = TOO_STEEP
        most = n_steep
    if n_ground > most:
        worst = NO_GROUND
        most = n_ground
    if n_headroom > most:
        worst = HEADROOM
    cause[c] = worst
    governing[c] = feature[base]


@wp.func
def rotate_headings(m: wp.uint64, full: wp.uint64, headings: int) -> wp.uint64:
    """Bits of ``m`` turned one heading either way (a pivot turn), within H bits."""
    up = (m << wp.uint64(1)) | (m >> wp.uint64(headings - 1))
    down = (m >> wp.uint64(1)) | (m << wp.uint64(headings - 1))
    return (up | down) & full


@wp.kernel
def reach_kernel(
    nx: int,
    nz: int,
    headings: int,
    full: wp.uint64,
    reverse: int,
    move_dx: wp.array(dtype=int),
    move_dz: wp.array(dtype=int),
    move_bit: wp.array(dtype=wp.uint64),
    legal: wp.array(dtype=wp.uint64),
    reached: wp.array(dtype=wp.uint64),
    changed: wp.array(dtype=int),
):
    """One relaxation sweep of reachability over the (cell, heading) states.

    State (c, h) is reached when it is legal and (a) the start, or (b) a drive ends there:
    state (c - move k, h) reached and h = ``move_bit[k]``'s heading (the computed heading
    nearest move k's direction), or (c) a pivot turn ends there: (c, h +- 1) reached. Each
    thread updates its own cell from its neighbours' bits; bits are only ever set, so racing
    reads of a neighbour only delay a bit by a sweep and the fixed point is exact.
    ``reverse``: visit cells in the opposite order (on the CPU, which runs a launch in thread
    order, alternating sweeps carry the front across the map in either direction at once).
    """
    t = wp.tid()
    c = t
    if reverse != 0:
        c = nx * nz - 1 - t
    leg = legal[c]
    if leg == wp.uint64(0):
        return
    cur = reached[c]
    r = c / nx
    q = c - r * nx
    inc = cur
    for k in range(8):
        pr = r - move_dz[k]
        pq = q - move_dx[k]
        if pr >= 0 and pr < nz and pq >= 0 and pq < nx:
            inc = inc | (reached[pr * nx + pq] & move_bit[k])
    inc = inc & leg
    for _h in range(headings):
        grown = inc | (rotate_headings(inc, full, headings) & leg)
        if grown == inc:
            break
        inc = grown
    if inc != cur:
        reached[c] = inc
        changed[0] = 1
