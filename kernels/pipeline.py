"""The tables of kernels/evaluate.py as four passes that keep a GPU busy (the CUDA default).

One thread per vehicle with every ray inside it leaves a GPU idle: the < 1% of vehicles on a
ridge or crater cast up to 4 + 4 K rays one after another (a long serial chain while the rest
of the chip waits), and their table code makes every thread heavy. Measured on the H100
(benchmarks/RESULTS.md): 2.2 ms per 1 M vehicles for the table kernel, 1.4 ms of it the special
vehicles. So (host side: ``warp_terrain.evaluate.Evaluator``):

1. :func:`corner_rays_kernel` — SPEC §7 the governing feature, and SPEC §1, §2 the four corner
   rays as the vehicle sees the ground (§6), four threads per vehicle, in the Morton order
   ``order`` (neighbouring threads, neighbouring rays).
2. :func:`ordinary_kernel` — every vehicle, in input order; the vehicles no feature
   governs finish here (SPEC §2 NO_GROUND or §4, then §9, §8). No rays, so no need for spatial
   order, and every read and write is coalesced (on the H100 the same kernel in Morton order
   spent 0.72 ms per 1 M vehicles scattering its nine outputs). The flagged rest is listed in
   Morton order by :func:`flags_in_order_kernel`, a scan and :func:`compact_kernel`.
3. :func:`sample_rays_kernel` — SPEC §3: every obstruction sample of the listed vehicles,
   one ray per thread, into ``sample_heights`` (layout: ``tables.pair_sample_point``).
4. :func:`special_kernel` — SPEC §5, §6, §8, §9 for the listed vehicles, reading the samples.

Passes 3 and 4 read the listed count on the device (:func:`listed_rows_end`), so on CUDA the
host queues them without waiting for it: a fixed number of threads strides over the rays and
rows (on the CPU, where the count costs nothing to read, exactly one thread per ray and row).

Per-vehicle buffers (corner heights, governing feature, flag) are indexed by input index.
Every vehicle runs the same ``wp.func`` steps as in :func:`~.evaluate.evaluate_kernel`: on the
CPU results are bit for bit the same; on CUDA the compiler contracts the same expressions
differently in different kernels, so floats agree to rounding (tests/test_evaluate.py).
"""

from typing import Any

import warp as wp

from .evaluate import (
    FleetArrays,
    Outputs,
    Vehicle,
    ground_of,
    legality_extensions,
    normal_table,
    runs_special_table,
    store_result,
    vehicle_at,
    vehicle_corners,
    vehicle_index,
)
from .ground import (
    Ground,
    LevelGround,
    TableOptions,
    Terrain,
    ground_height,
    level_ground,
    on_a_level,
    with_samples,
)
from .kinds import governing_at, special_table
from .tables import BRANCH_NORMAL, Footprint, TableState, pair_sample_point

wp.set_module_options({"enable_backward": False})


@wp.func
def corners_of(v: Vehicle) -> Footprint:
    """SPEC §1 corners of vehicle ``v`` (corner heights not cast)."""
    return vehicle_corners(v.c, v.heading, v.length, v.width, v.clearance)


@wp.func
def finish_vehicle(
    ground: Any,
    fp: Footprint,
    st: TableState,
    branch: int,
    v: Vehicle,
    i: int,
    previous: wp.array(dtype=wp.vec4),
    out: Outputs,
):
    """SPEC §12 and §9 on the table's state ``st``, then §8: vehicle i's outputs."""
    final, angles, obj = legality_extensions(ground, fp, st, v)  # §12, §9
    # §8
    store_result(i, final, branch, ground.governing, obj, angles, v.length, v.width, previous, out)


@wp.func
def corner_or_sample_height(ground: Ground, x: float, z: float) -> float:
    """The ground at (x, z) [m] as the vehicle reads it: from its level when it is on one
    (``ground.on_a_level``, a :class:`LevelGround`), else from the top."""
    if on_a_level(ground.y_from, ground.hull_height):
        return ground_height(level_ground(ground), x, z)
    return ground_height(ground, x, z)


@wp.func(inline=False)
def finish_on_level(
    ground: LevelGround,
    fp: Footprint,
    st: TableState,
    branch: int,
    v: Vehicle,
    i: int,
    previous: wp.array(dtype=wp.vec4),
    out: Outputs,
):
    """:func:`finish_vehicle` of a vehicle on a level (SPEC §13), out of line (the headroom
    test stays out of the plain path's registers)."""
    finish_vehicle(ground, fp, st, branch, v, i, previous, out)


@wp.func(inline=False)
def special_on_level(
    ground: LevelGround,
    fp: Footprint,
    v: Vehicle,
    i: int,
    previous: wp.array(dtype=wp.vec4),
    out: Outputs,
):
    """Pass 4's tables and :func:`finish_vehicle` for a vehicle on a level, out of line."""
    st, branch = special_table(ground, fp, v.heading)  # §5, §6
    finish_vehicle(ground, fp, st, branch, v, i, previous, out)


@wp.kernel
def corner_rays_kernel(
    terrain: Terrain,
    options: TableOptions,
    # Vehicles:
    fleet: FleetArrays,
    order: wp.array(dtype=int),  # processing order, or empty for identity
    # Out:
    corner_heights_out: wp.array2d(dtype=float),  # (V, 4), row i = vehicle i
    governing_out: wp.array(dtype=int),  # (V,) SPEC §7 governing feature, or -1
):
    """Pass 1: thread ``4 t + k`` casts corner k of vehicle ``order[t]`` (thread k = 0 also
    writes the vehicle's governing feature)."""
    tid = wp.tid()
    t = tid >> 2
    k = tid & 3
    i = vehicle_index(order, t)
    v = vehicle_at(fleet, i)
    feature = governing_at(terrain, v.c, v.y_ref)  # §7
    if k == 0:
        governing_out[i] = feature
    fp = corners_of(v)
    ground = ground_of(terrain, options, feature, v)
    corner_heights_out[i, k] = corner_or_sample_height(ground, fp.px[k], fp.pz[k])  # §2, §6, §13


@wp.kernel
def ordinary_kernel(
    terrain: Terrain,
    options: TableOptions,
    # Vehicles:
    fleet: FleetArrays,
    previous: wp.array(dtype=wp.vec4),
    visit: wp.array(dtype=int),  # the vehicles to run, or empty for all in input order
    corner_heights: wp.array(dtype=wp.vec4),  # (V,) from pass 1
    governing: wp.array(dtype=int),  # (V,) from pass 1
    # Out:
    special_out: wp.array(dtype=int),  # (V,) 1: left to pass 4
    out: Outputs,
):
    """Pass 2: unless a feature governs vehicle i, SPEC §2 NO_GROUND or §4 normal terrain,
    then §9 and §8."""
    i = vehicle_index(visit, wp.tid())
    v = vehicle_at(fleet, i)
    feature = governing[i]
    fp = corners_of(v)
    fp.g = corner_heights[i]
    if runs_special_table(feature, fp.g):  # §5, §6: pass 4
        special_out[i] = 1
        return
    special_out[i] = 0
    ground = ground_of(terrain, options, feature, v)
    st = normal_table(fp)  # §2 NO_GROUND or §4
    if on_a_level(ground.y_from, ground.hull_height):
        finish_on_level(level_ground(ground), fp, st, BRANCH_NORMAL, v, i, previous, out)
    else:
        finish_vehicle(ground, fp, st, BRANCH_NORMAL, v, i, previous, out)


@wp.kernel
def flags_in_order_kernel(
    special: wp.array(dtype=int),  # (V,) flags of pass 2, by vehicle
    order: wp.array(dtype=int),  # processing order (not empty)
    # Out:
    flags_out: wp.array(dtype=int),  # (n,) the flags in processing order
):
    """Pass 2b: the flags in Morton order, so that the list of flagged vehicles is too."""
    t = wp.tid()
    flags_out[t] = special[order[t]]


@wp.kernel
def compact_kernel(
    flags: wp.array(dtype=int),  # (n,) flags in processing order
    rows: wp.array(dtype=int),  # (n,) inclusive scan of ``flags``
    order: wp.array(dtype=int),  # processing order, or empty for identity
    # Out:
    special_list_out: wp.array(dtype=int),  # (S,) the flagged vehicles, in processing order
):
    """Pass 2c: flagged position t lists its vehicle at ``special_list_out[rows[t] - 1]``."""
    t = wp.tid()
    if flags[t] != 0:
        special_list_out[rows[t] - 1] = vehicle_index(order, t)


@wp.func
def listed_rows_end(rows: wp.array(dtype=int), n: int, row_end: int) -> int:
    """End of a launch's listed rows: ``row_end``, or the flagged count if that is smaller. The
    count is read on the device (the scan's last element), so the host need not wait for it."""
    return wp.min(row_end, rows[n - 1])


@wp.func
def sample_row(sample_heights: wp.uint64, r: int, samples: int) -> wp.uint64:
    """Device pointer to row r of pass 3's (>= S, 4 K) float32 array (C order) at
    ``sample_heights``: :attr:`~.ground.Ground.samples` of listed vehicle r."""
    return sample_heights + wp.uint64(r) * wp.uint64(4 * samples * 4)  # 4 K floats, 4 B each


@wp.kernel
def sample_rays_kernel(
    terrain: Terrain,
    options: TableOptions,
    # Vehicles:
    fleet: FleetArrays,
    governing: wp.array(dtype=int),  # (V,) from pass 1
    special_list: wp.array(dtype=int),  # (S,) vehicle indices
    rows: wp.array(dtype=int),  # (n,) inclusive scan of the flags: rows[n - 1] = S
    n: int,
    row_begin: int,  # this launch's rows: [row_begin, min(row_end, S))
    row_end: int,
    threads: int,  # the launch's size (threads stride over the rays)
    # Out:
    sample_heights_out: wp.array2d(dtype=float),  # (>= S, 4 K)
):
    """Pass 3: ray ``q = 4 K (r - row_begin) + K pair + (j - 1)`` casts sample j of ``pair``
    of listed vehicle r; thread tid casts rays q = tid, tid + threads, ..."""
    samples = options.samples
    per_vehicle = 4 * samples
    total = (listed_rows_end(rows, n, row_end) - row_begin) * per_vehicle
    for q in range(wp.tid(), total, threads):
        local_row = q // per_vehicle
        column = q - local_row * per_vehicle
        pair = column // samples
        j = column - pair * samples + 1
        r = row_begin + local_row
        i = special_list[r]
        v = vehicle_at(fleet, i)
        fp = corners_of(v)
        p = pair_sample_point(fp, pair, j, samples)
        ground = ground_of(terrain, options, governing[i], v)
        sample_heights_out[r, column] = corner_or_sample_height(ground, p[0], p[1])  # §3, §6, §13


@wp.kernel
def special_kernel(
    terrain: Terrain,
    options: TableOptions,
    # Vehicles:
    fleet: FleetArrays,
    previous: wp.array(dtype=wp.vec4),
    corner_heights: wp.array(dtype=wp.vec4),  # (V,) from pass 1
    governing: wp.array(dtype=int),  # (V,) from pass 1
    special_list: wp.array(dtype=int),  # (S,) from pass 2
    rows: wp.array(dtype=int),  # (n,) inclusive scan of the flags: rows[n - 1] = S
    n: int,
    row_begin: int,  # this launch's rows: [row_begin, min(row_end, S))
    row_end: int,
    threads: int,  # the launch's size (threads stride over the rows)
    sample_heights: wp.uint64,  # pass 3's (>= S, 4 K) float32 array, C order: its .ptr
    # Out:
    out: Outputs,
):
    """Pass 4: SPEC §5 or §6 for listed vehicles r = row_begin + tid, + threads, ... (samples
    from row r), then §9 and §8."""
    for r in range(row_begin + wp.tid(), listed_rows_end(rows, n, row_end), threads):
        i = special_list[r]
        v = vehicle_at(fleet, i)
        fp = corners_of(v)
        fp.g = corner_heights[i]
        ground = with_samples(
            ground_of(terrain, options, governing[i], v),
            sample_row(sample_heights, r, options.samples),
        )
        if on_a_level(ground.y_from, ground.hull_height):
            special_on_level(level_ground(ground), fp, v, i, previous, out)
        else:
            st, branch = special_table(ground, fp, v.heading)  # §5, §6
            finish_vehicle(ground, fp, st, branch, v, i, previous, out)
