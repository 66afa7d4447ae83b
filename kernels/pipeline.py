"""The tables of kernels/evaluate.py as five passes that keep a GPU busy (the CUDA default).

One thread per vehicle with every ray inside it leaves a GPU idle: the < 1% of vehicles on a
ridge or crater cast up to 4 + 4 K rays one after another (a long serial chain while the rest
of the chip waits), and their table code makes every thread heavy. Measured on the H100
(benchmarks/RESULTS.md): 2.2 ms per 1 M vehicles for the table kernel, 1.4 ms of it the special
vehicles. So (host side: ``warp_terrain.evaluate.Evaluator``; thread t handles vehicle
``order[t]``, the Morton order):

1. :func:`corner_rays_kernel` — SPEC §1, §2: the four corner rays, four threads per vehicle.
2. :func:`special_flags_kernel` — SPEC §7: each vehicle's governing feature, and which run a
   table; a scan and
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
    FleetArrays,
    Outputs,
    Vehicle,
    legality_extensions,
    missed_ground,
    special_table,
    start_state,
    store_result,
    vehicle_at,
    vehicle_corners,
    vehicle_index,
)
from .features import FeatureGrid, FeatureParams, governing_feature
from .ground import make_ground, ray_height, with_sample_heights
from .tables import BRANCH_NORMAL, STATUS_NO_GROUND, Footprint, pair_sample_point, settle

wp.set_module_options({"enable_backward": False})


@wp.func
def corners_of(v: Vehicle) -> Footprint:
    """SPEC §1 corners of vehicle ``v`` (corner heights not cast)."""
    return vehicle_corners(v.c, v.heading, v.length, v.width, v.clearance)


@wp.kernel
def corner_rays_kernel(
    # Terrain:
    mesh: wp.uint64,
    top: float,
    depth: float,
    # Vehicles:
    fleet: FleetArrays,
    order: wp.array(dtype=int),  # processing order, or empty for identity
    # Out:
    corner_heights_out: wp.array2d(dtype=float),  # (V, 4), row t = vehicle order[t]
):
    """Pass 1: thread ``4 t + k`` casts corner k of vehicle ``order[t]`` into row t."""
    tid = wp.tid()
    t = tid >> 2
    k = tid & 3
    fp = corners_of(vehicle_at(fleet, vehicle_index(order, t)))
    ground = make_ground(mesh, top, depth, 0.0, 0)
    corner_heights_out[t, k] = ray_height(ground, fp.px[k], fp.pz[k])


@wp.kernel
def special_flags_kernel(
    features: wp.array(dtype=FeatureParams),
    feature_grid: FeatureGrid,
    fleet: FleetArrays,
    order: wp.array(dtype=int),
    corner_heights: wp.array(dtype=wp.vec4),  # (V,) from pass 1
    # Out (row t = vehicle order[t]):
    governing_out: wp.array(dtype=int),  # (V,) SPEC §7 governing feature, or -1
    special_out: wp.array(dtype=int),  # (V,) 1: governed and on the ground (runs a table)
):
    """Pass 2: SPEC §7 per processing position (§2 NO_GROUND vehicles run no table)."""
    t = wp.tid()
    c = vehicle_at(fleet, vehicle_index(order, t)).c
    feature = governing_feature(features, feature_grid, c[0], c[1])
    g = corner_heights[t]
    special = 0
    if feature >= 0 and not (wp.isnan(g[0]) or wp.isnan(g[1]) or wp.isnan(g[2]) or wp.isnan(g[3])):
        special = 1
    governing_out[t] = feature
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
    # Vehicles:
    fleet: FleetArrays,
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
    pair = column // samples
    j = column - pair * samples + 1
    r = first_row + local_row
    fp = corners_of(vehicle_at(fleet, vehicle_index(order, special_list[r])))
    p = pair_sample_point(fp, pair, j, samples)
    ground = make_ground(mesh, top, depth, 0.0, 0)
    sample_heights_out[r, column] = ray_height(ground, p[0], p[1])


@wp.kernel
def ordinary_kernel(
    # Terrain:
    mesh: wp.uint64,
    top: float,
    depth: float,
    # Options:
    tol: float,
    samples: int,
    hull_grid: int,
    # Vehicles:
    fleet: FleetArrays,
    previous: wp.array(dtype=wp.vec4),
    order: wp.array(dtype=int),
    corner_heights: wp.array(dtype=wp.vec4),  # (V,) from pass 1
    governing: wp.array(dtype=int),  # (V,) from pass 2
    special: wp.array(dtype=int),  # (V,) flags of pass 2: those are left to pass 5
    # Out:
    out: Outputs,
):
    """Pass 4: SPEC §2 NO_GROUND or §4 normal terrain, then §9 and §8, for unflagged vehicles."""
    t = wp.tid()
    if special[t] != 0:
        return
    i = vehicle_index(order, t)
    v = vehicle_at(fleet, i)
    fp = corners_of(v)
    fp.g = corner_heights[t]
    ground = make_ground(mesh, top, depth, tol, samples)
    st = start_state()
    if missed_ground(fp):  # §2
        st.status = STATUS_NO_GROUND
    else:  # §4
        st = settle(fp, st)
    st, angles = legality_extensions(
        ground, fp, st, hull_grid, v.length, v.width, v.max_pitch, v.max_roll
    )  # §9
    store_result(i, st, BRANCH_NORMAL, governing[t], angles, v.length, v.width, previous, out)


@wp.kernel
def special_kernel(
    # Terrain:
    mesh: wp.uint64,
    top: float,
    depth: float,
    features: wp.array(dtype=FeatureParams),
    # Options:
    tol: float,
    samples: int,
    hull_grid: int,
    # Vehicles:
    fleet: FleetArrays,
    previous: wp.array(dtype=wp.vec4),
    order: wp.array(dtype=int),
    corner_heights: wp.array(dtype=wp.vec4),  # (V,) from pass 1
    governing: wp.array(dtype=int),  # (V,) from pass 2
    special_list: wp.array(dtype=int),  # (S,) from pass 2
    sample_heights: wp.array2d(dtype=float),  # (S, 4 K) from pass 3
    # Out:
    out: Outputs,
):
    """Pass 5: SPEC §5 or §6 for listed vehicle r (samples from row r), then §9 and §8."""
    r = wp.tid()
    t = special_list[r]
    i = vehicle_index(order, t)
    v = vehicle_at(fleet, i)
    fp = corners_of(v)
    fp.g = corner_heights[t]
    ground = with_sample_heights(make_ground(mesh, top, depth, tol, samples), sample_heights, r)
    feature = governing[t]  # §7, pass 2
    st, branch = special_table(ground, features, fp, feature, v.heading)  # §5, §6
    st, angles = legality_extensions(
        ground, fp, st, hull_grid, v.length, v.width, v.max_pitch, v.max_roll
    )  # §9
    store_result(i, st, branch, feature, angles, v.length, v.width, previous, out)
