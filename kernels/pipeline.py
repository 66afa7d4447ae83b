"""The tables of kernels/evaluate.py as five passes that keep a GPU busy (the CUDA default).

One thread per vehicle with every ray inside it leaves a GPU idle: the < 1% of vehicles on a
ridge or crater cast up to 4 + 4 K rays one after another (a long serial chain while the rest
of the chip waits), and their table code makes every thread heavy. Measured on the H100
(benchmarks/RESULTS.md): 2.2 ms per 1 M vehicles for the table kernel, 1.4 ms of it the special
vehicles. So (host side: ``warp_terrain.evaluate.Evaluator``; thread t handles vehicle
``order[t]``, the Morton order):

1. :func:`corner_rays_kernel` — SPEC §1, §2: the four corner rays, four threads per vehicle.
2. :func:`special_flags_kernel` — SPEC §7: which vehicles a feature governs; a scan and
   :func:`compact_kernel` list them (in processing order, so still spatially coherent).
3. :func:`sample_rays_kernel` — SPEC §3: every obstruction sample of the listed vehicles,
   one thread per ray, into ``sample_heights`` (layout: ``tables.pair_sample_point``).
4. :func:`ordinary_kernel` — SPEC §4, §8, §9 for the vehicles no feature governs.
5. :func:`special_kernel` — SPEC §5, §6, §8, §9 for the listed vehicles, reading the samples.

Every vehicle runs the same ``wp.func`` steps as in :func:`~.evaluate.evaluate_kernel`, so
results are bit for bit the same (tests/test_evaluate.py).
"""

import warp as wp

from .evaluate import (
    Outputs,
    broadcast,
    legality_extensions,
    missed_ground,
    special_table,
    start_state,
    store_result,
    vehicle_corners,
)
from .features import FeatureGrid, FeatureParams, governing_feature
from .ground import make_ground, ray_height, with_sample_heights
from .tables import BRANCH_NORMAL, STATUS_NO_GROUND, pair_sample_point, settle

wp.set_module_options({"enable_backward": False})


@wp.func
def vehicle_index(order: wp.array(dtype=int), t: int) -> int:
    """Input index of the vehicle at processing position t (identity when ``order`` is empty)."""
    if order.shape[0] > 0:
        return order[t]
    return t


@wp.kernel
def corner_rays_kernel(
    # Terrain:
    mesh: wp.uint64,
    top: float,
    depth: float,
    # Fleet (length V, or 1 = shared):
    cx: wp.array(dtype=float),
    cz: wp.array(dtype=float),
    heading_deg: wp.array(dtype=float),
    length: wp.array(dtype=float),
    width: wp.array(dtype=float),
    order: wp.array(dtype=int),  # processing order, or empty for identity
    # Out:
    corner_heights_out: wp.array2d(dtype=float),  # (V, 4), row t = vehicle order[t]
):
    """Pass 1: thread ``4 t + k`` casts corner k of vehicle ``order[t]`` into row t."""
    tid = wp.tid()
    t = tid >> 2
    k = tid & 3
    i = vehicle_index(order, t)
    ground = make_ground(mesh, top, depth, 0.0, 0)
    fp = vehicle_corners(
        wp.vec2(broadcast(cx, i), broadcast(cz, i)),
        broadcast(heading_deg, i),
        broadcast(length, i),
        broadcast(width, i),
        0.0,
    )
    corner_heights_out[t, k] = ray_height(ground, fp.px[k], fp.pz[k])


@wp.kernel
def special_flags_kernel(
    features: wp.array(dtype=FeatureParams),
    feature_grid: FeatureGrid,
    cx: wp.array(dtype=float),
    cz: wp.array(dtype=float),
    order: wp.array(dtype=int),
    corner_heights: wp.array(dtype=wp.vec4),  # (V,) from pass 1
    # Out:
    special_out: wp.array(
        dtype=int
    ),  # (V,) 1: a feature governs vehicle order[t] (and it has ground)
):
    """Pass 2: SPEC §7 flag per processing position (§2 NO_GROUND vehicles run no table)."""
    t = wp.tid()
    i = vehicle_index(order, t)
    g = corner_heights[t]
    special = 0
    if not (wp.isnan(g[0]) or wp.isnan(g[1]) or wp.isnan(g[2]) or wp.isnan(g[3])):
        if governing_feature(features, feature_grid, broadcast(cx, i), broadcast(cz, i)) >= 0:
            special = 1
    special_out[t] = special


@wp.kernel
def compact_kernel(
    special: wp.array(dtype=int),  # (V,) flags of pass 2
    rows: wp.array(dtype=int),  # (V,) inclusive scan of ``special``
    # Out:
    special_list_out: wp.array(dtype=int),  # (S,) processing positions of the flagged vehicles
):
    """Pass 2b: flagged position t goes to ``special_list_out[rows[t] - 1]`` (order kept)."""
    t = wp.tid()
    if special[t] != 0:
        special_list_out[rows[t] - 1] = t


@wp.kernel
def sample_rays_kernel(
    # Terrain:
    mesh: wp.uint64,
    top: float,
    depth: float,
    samples: int,  # K
    # Fleet:
    cx: wp.array(dtype=float),
    cz: wp.array(dtype=float),
    heading_deg: wp.array(dtype=float),
    length: wp.array(dtype=float),
    width: wp.array(dtype=float),
    order: wp.array(dtype=int),
    special_list: wp.array(dtype=int),  # (S,) processing positions
    first_row: int,  # launches of more than 2^31 threads are split by rows
    # Out:
    sample_heights_out: wp.array2d(dtype=float),  # (S, 4 K)
):
    """Pass 3: thread ``4 K (r - first_row) + K pair + (j - 1)`` casts sample j of ``pair`` of
    listed vehicle r."""
    tid = wp.tid()
    per_vehicle = 4 * samples
    local_row = tid // per_vehicle
    column = tid - local_row * per_vehicle
    r = first_row + local_row
    pair = column // samples
    j = column - pair * samples + 1
    i = vehicle_index(order, special_list[r])
    ground = make_ground(mesh, top, depth, 0.0, 0)
    fp = vehicle_corners(
        wp.vec2(broadcast(cx, i), broadcast(cz, i)),
        broadcast(heading_deg, i),
        broadcast(length, i),
        broadcast(width, i),
        0.0,
    )
    p = pair_sample_point(fp, pair, j, samples)
    sample_heights_out[r, column] = ray_height(ground, p[0], p[1])


@wp.kernel
def ordinary_kernel(
    # Terrain:
    mesh: wp.uint64,
    top: float,
    depth: float,
    features: wp.array(dtype=FeatureParams),
    feature_grid: FeatureGrid,
    # Options:
    tol: float,
    samples: int,
    hull_grid: int,
    # Fleet (length V, or 1 = shared):
    cx: wp.array(dtype=float),
    cz: wp.array(dtype=float),
    heading_deg: wp.array(dtype=float),
    length: wp.array(dtype=float),
    width: wp.array(dtype=float),
    clearance: wp.array(dtype=float),
    max_pitch: wp.array(dtype=float),
    max_roll: wp.array(dtype=float),
    previous: wp.array(dtype=wp.vec4),
    order: wp.array(dtype=int),
    corner_heights: wp.array(dtype=wp.vec4),  # (V,) from pass 1
    special: wp.array(dtype=int),  # (V,) flags of pass 2: those are left to pass 5
    # Out:
    out: Outputs,
):
    """Pass 4: SPEC §2 NO_GROUND or §4 normal terrain, then §9 and §8, for unflagged vehicles.

    An unflagged vehicle with ground has no governing feature (pass 2); one without ground
    still reports its feature, as in the one-kernel path.
    """
    t = wp.tid()
    if special[t] != 0:
        return
    i = vehicle_index(order, t)
    ground = make_ground(mesh, top, depth, tol, samples)
    c = wp.vec2(broadcast(cx, i), broadcast(cz, i))
    length_i = broadcast(length, i)
    width_i = broadcast(width, i)
    fp = vehicle_corners(c, broadcast(heading_deg, i), length_i, width_i, broadcast(clearance, i))
    fp.g = corner_heights[t]
    st = start_state()
    feature = int(-1)
    if missed_ground(fp):  # §2
        st.status = STATUS_NO_GROUND
        feature = governing_feature(features, feature_grid, c[0], c[1])  # §7
    else:  # §4
        st = settle(fp, st)
    st, angles = legality_extensions(
        ground,
        fp,
        st,
        hull_grid,
        length_i,
        width_i,
        broadcast(max_pitch, i),
        broadcast(max_roll, i),
    )  # §9
    store_result(i, st, BRANCH_NORMAL, feature, angles, length_i, width_i, previous, out)


@wp.kernel
def special_kernel(
    # Terrain:
    mesh: wp.uint64,
    top: float,
    depth: float,
    features: wp.array(dtype=FeatureParams),
    feature_grid: FeatureGrid,
    # Options:
    tol: float,
    samples: int,
    hull_grid: int,
    # Fleet (length V, or 1 = shared):
    cx: wp.array(dtype=float),
    cz: wp.array(dtype=float),
    heading_deg: wp.array(dtype=float),
    length: wp.array(dtype=float),
    width: wp.array(dtype=float),
    clearance: wp.array(dtype=float),
    max_pitch: wp.array(dtype=float),
    max_roll: wp.array(dtype=float),
    previous: wp.array(dtype=wp.vec4),
    order: wp.array(dtype=int),
    corner_heights: wp.array(dtype=wp.vec4),  # (V,) from pass 1
    special_list: wp.array(dtype=int),  # (S,) from pass 2
    sample_heights: wp.array2d(dtype=float),  # (S, 4 K) from pass 3
    # Out:
    out: Outputs,
):
    """Pass 5: SPEC §5 or §6 for listed vehicle r (samples from row r), then §9 and §8."""
    r = wp.tid()
    t = special_list[r]
    i = vehicle_index(order, t)
    ground = with_sample_heights(make_ground(mesh, top, depth, tol, samples), sample_heights, r)
    c = wp.vec2(broadcast(cx, i), broadcast(cz, i))
    heading_i = broadcast(heading_deg, i)
    length_i = broadcast(length, i)
    width_i = broadcast(width, i)
    fp = vehicle_corners(c, heading_i, length_i, width_i, broadcast(clearance, i))
    fp.g = corner_heights[t]
    feature = governing_feature(features, feature_grid, c[0], c[1])  # §7
    st, branch = special_table(ground, features, fp, feature, heading_i)  # §5, §6
    st, angles = legality_extensions(
        ground,
        fp,
        st,
        hull_grid,
        length_i,
        width_i,
        broadcast(max_pitch, i),
        broadcast(max_roll, i),
    )  # §9
    store_result(i, st, branch, feature, angles, length_i, width_i, previous, out)
