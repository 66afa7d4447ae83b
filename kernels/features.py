"""Feature records and footprints in kernels: ridge regions (SPEC §5), crater discs (§6), the
feature grid (§7).

The feature record every kind fills (``FeatureParams``, host: ``scene.kinds.pack``) and the
footprint geometry the ground itself reads (a ridge's regions for the heightfield's frusta, a
crater's disc for the other craters' fill), so it sits below the ground. The dispatch on the
kind code (the footprint test, the tables) is kernels/kinds.py; each kind's table its own
module (kernels/ridge.py, kernels/crater.py).
"""

import warp as wp

from ..enums import FeatureKind

wp.set_module_options({"enable_backward": False})

KIND_RIDGE = wp.constant(int(FeatureKind.RIDGE))  # warp_terrain/enums.py
KIND_CRATER = wp.constant(int(FeatureKind.CRATER))
KIND_CULVERT = wp.constant(int(FeatureKind.CULVERT))
REGION_OUTSIDE = wp.constant(-1)
REGION_TOP = wp.constant(0)


@wp.struct
class FeatureParams:
    """One ridge or crater, as the tables read it (host: ``scene.kinds.pack``).

    Attributes:
        kind: ``KIND_RIDGE`` or ``KIND_CRATER``.
        cx, cz: centre [m].
        cos_yaw, sin_yaw: ridge long-axis direction (x') in the (x, z) plane.
        yaw_deg: ridge yaw ψr [deg], for the sector tests.
        half_top_length, half_top_width: Lt/2, Wt/2 [m].
        side_run, end_run: Rs, Re [m].
        top_height: y_base + H [m].
        radius: crater radius Rc [m]; depth: crater depth D [m].
        roof_height: a culvert's tunnel roof, y_base + tunnel_height [m] (SPEC §13; a
            culvert also fills the ridge fields: its embankment).
    """

    kind: int
    cx: float
    cz: float
    cos_yaw: float
    sin_yaw: float
    yaw_deg: float
    half_top_length: float
    half_top_width: float
    side_run: float
    end_run: float
    top_height: float
    radius: float
    depth: float
    roof_height: float


@wp.func
def ridge_region(f: FeatureParams, x: float, z: float) -> int:
    """SPEC §5 region of point (x, z): -1 outside, 0 top, 1 side +z', 2 side -z', 3 end +x', 4 end -x'."""
    dx = x - f.cx
    dz = z - f.cz
    xl = dx * f.cos_yaw + dz * f.sin_yaw
    zl = -dx * f.sin_yaw + dz * f.cos_yaw
    u = (wp.abs(xl) - f.half_top_length) / f.end_run
    v = (wp.abs(zl) - f.half_top_width) / f.side_run
    if u > 1.0 or v > 1.0:
        return REGION_OUTSIDE
    if u <= 0.0 and v <= 0.0:
        return REGION_TOP
    if v >= u:  # v > 0 here
        if zl > 0.0:
            return 1
        return 2
    if xl > 0.0:  # u > v, u > 0
        return 3
    return 4


@wp.func
def ridge_face_angle(f: FeatureParams, region: int) -> float:
    """Outward horizontal normal angle a [deg] of ridge face ``region`` (1..4), SPEC §5 table."""
    if region == 1:
        return f.yaw_deg + 90.0
    if region == 2:
        return f.yaw_deg + 270.0
    if region == 3:
        return f.yaw_deg
    return f.yaw_deg + 180.0


@wp.func
def crater_inside(f: FeatureParams, x: float, z: float) -> bool:
    """SPEC §6: a point is inside when its planar distance to the centre is < Rc."""
    dx = x - f.cx
    dz = z - f.cz
    return dx * dx + dz * dz < f.radius * f.radius


@wp.struct
class FeatureGrid:
    """Uniform grid over the feature footprints' bounding boxes (host: device_scene).

    Cell ``c = iz * nx + ix`` lists the features whose box overlaps it in ``items[offsets[c] :
    offsets[c + 1]]``, in ascending (governing) order.

    Attributes:
        offsets: int32 (nx * nz + 1,) CSR row starts.
        items: int32 feature indices.
        x0, z0: grid origin [m]; inv_cell: 1 / cell size [1/m]; nx, nz: cells along x and z.
    """

    offsets: wp.array(dtype=int)
    items: wp.array(dtype=int)
    x0: float
    z0: float
    inv_cell: float
    nx: int
    nz: int


@wp.func
def grid_cell(x0: float, z0: float, inv_cell: float, nx: int, nz: int, x: float, z: float) -> int:
    """Row-major cell of (x, z) in the nx x nz grid of square cells (1 / ``inv_cell`` [m]) from
    (x0, z0), or -1 off the grid (or NaN)."""
    fx = (x - x0) * inv_cell
    fz = (z - z0) * inv_cell
    if not (fx >= 0.0 and fz >= 0.0 and fx < float(nx) and fz < float(nz)):
        return -1
    return int(fz) * nx + int(fx)


@wp.struct
class Features:
    """The scene's ridges and craters with their :class:`FeatureGrid`: one device record,
    which ``ground.Terrain.features`` points at (host: ``device_scene.features_on_device``).

    Its arrays travel as device pointers with their sizes (the host keeps the arrays), read
    through :func:`feature_at`, :func:`features_cell`, :func:`cell_first` and
    :func:`cell_feature`, as ``heightfield.Heightfield`` does: array headers loaded from a
    record cost registers (the heightfield ray kernel: 71 with them, 64 without).

    Attributes:
        params_ptr: (count,) :class:`FeatureParams` in governing order (SPEC §7).
        count: F.
        grid_nx, grid_nz, grid_x0, grid_z0, grid_inv_cell: the grid's ``nx, nz, x0, z0,
            inv_cell`` (SPEC §7 lookup).
        grid_offsets_ptr: its int32 (nx * nz + 1,) CSR row starts; grid_items_ptr: its int32
            feature indices (grid_item_count).
    """

    count: int
    grid_nx: int
    grid_nz: int
    grid_item_count: int
    grid_x0: float
    grid_z0: float
    grid_inv_cell: float
    params_ptr: wp.uint64
    grid_offsets_ptr: wp.uint64
    grid_items_ptr: wp.uint64


@wp.func
def features_at(features: wp.uint64) -> Features:
    """The one :class:`Features` record at device pointer ``features`` (``Terrain.features``).
    Read where the fields are used: loaded early, they stay live in registers."""
    return wp.array(ptr=features, shape=(1,), dtype=Features)[0]


@wp.func
def feature_at(fs: Features, k: int) -> FeatureParams:
    """Feature k (0 <= k < ``fs.count``)."""
    return wp.array(ptr=fs.params_ptr, shape=(fs.count,), dtype=FeatureParams)[k]


@wp.func
def features_cell(fs: Features, x: float, z: float) -> int:
    """The feature-grid cell of (x, z), or -1 outside every feature's footprint box (or NaN)."""
    return grid_cell(fs.grid_x0, fs.grid_z0, fs.grid_inv_cell, fs.grid_nx, fs.grid_nz, x, z)


@wp.func
def cell_first(fs: Features, cell: int) -> int:
    """Where ``cell``'s list starts in the grid's items (``cell_first(cell + 1)``: its end)."""
    n = fs.grid_nx * fs.grid_nz + 1
    return wp.array(ptr=fs.grid_offsets_ptr, shape=(n,), dtype=int)[cell]


@wp.func
def cell_feature(fs: Features, j: int) -> int:
    """Item j of the grid's cell lists: a feature index (ascending within a cell)."""
    return wp.array(ptr=fs.grid_items_ptr, shape=(fs.grid_item_count,), dtype=int)[j]
