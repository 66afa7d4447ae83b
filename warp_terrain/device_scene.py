"""Per-device copies of a scene: its surface (the mesh's ``wp.Mesh`` or the grid's lookup
tables, each made by its surface kind's ``to_device``), the feature table + grid (packed by
the feature kinds, ``scene.kinds.pack``) and its objects (convex pieces, discs and their grid,
``scene.objects.to_device``).

Built once per (scene, device, BVH constructor) and cached on the scene, so every later call
reuses them ("allocate once, launch many").
"""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass

import numpy as np
import warp as wp

from .kernels.features import FeatureGrid, FeatureParams, Features
from .kernels.ground import Terrain
from .kernels.objects import Walls
from .objects.records import ObjectsHost
from .scene import Scene, kinds
from .scene import objects as scene_objects
from .scene.feature_culvert import culvert_walls, roof_height
from .scene.model import ray_surface
from .warp_init import init as init_warp

#: BVH constructor used when none is given, per device type. Measured on the H100 with the
#: 2.2M-triangle proving_ground (benchmarks/RESULTS.md): cuBQL builds 5x faster than SAH and
#: answers vertical rays 15% faster; LBVH (Warp's CUDA default) builds fastest but queries
#: 2.4x slower. On the CPU, SAH queries 1.5x faster than "median"; cuBQL and LBVH are CUDA-only.
DEFAULT_BVH = {"cuda": "cubql", "cpu": "sah"}
BVH_CONSTRUCTORS = ("sah", "median", "lbvh", "cubql")

_lock = threading.Lock()


@dataclass
class DeviceScene:
    """A scene's device-side objects.

    Attributes:
        device: the Warp device.
        mesh: the terrain ``wp.Mesh`` (``None`` for a surface answered without a BVH: a grid).
        terrain: the kernels' ``Terrain`` struct (what every kernel takes): ray origin height
            and length, the features and their grid, the mesh id or heightfield pointer.
        heightfield_arrays: the device arrays of a surface without a BVH (a grid's: its
            struct holds their pointers, so they live as long as this object).
        objects: the device arrays of the scene's objects (``terrain.objects`` points at
            them; kept alive here), or ``None`` for a scene without objects.
        build_seconds: wall time to build the mesh BVH, the feature and object tables [s].
    """

    device: wp.context.Device
    mesh: wp.Mesh | None
    terrain: object  # kernels.ground.Terrain
    heightfield_arrays: dict  # the device arrays terrain.heightfield points at (kept alive)
    build_seconds: float
    objects: object = None  # the device arrays terrain.objects points at (kept alive)
    walls: object = None  # the Walls record terrain.walls points at and its arrays (kept alive)
    feature_record: object = None  # the Features terrain.features points at (kept alive)

    @property
    def features(self) -> wp.array:
        """``wp.array(dtype=FeatureParams)`` of length F (possibly 0), what
        ``terrain.features`` points at."""
        return self.feature_record[0]


def resolve_device(device: str | wp.context.Device | None) -> wp.context.Device:
    """``None`` -> Warp's preferred device (CUDA if present, else CPU). Initialises Warp
    quietly on first use (:func:`warp_terrain.warp_init.init`)."""
    init_warp()
    try:
        return wp.get_device(device)
    except (RuntimeError, ValueError) as e:
        names = [d.alias for d in wp.get_devices()]
        raise ValueError(f"device {device!r} is not available here; devices: {names}") from e


def device_scene(
    scene: Scene, device: str | wp.context.Device | None = None, bvh: str | None = None
) -> DeviceScene:
    """The cached :class:`DeviceScene` of ``scene`` on ``device`` (built on first use)."""
    dev = resolve_device(device)
    bvh = bvh or DEFAULT_BVH["cuda" if dev.is_cuda else "cpu"]
    if bvh not in BVH_CONSTRUCTORS:
        raise ValueError(f"bvh must be one of {BVH_CONSTRUCTORS}, got {bvh!r}")
    if not dev.is_cuda and bvh in ("lbvh", "cubql"):
        bvh = "sah"  # CUDA-only constructors; the CPU builds SAH
    key = (dev.alias, ray_surface(scene).device_key(bvh))
    with _lock:
        cached = scene._device_cache.get(key)
        if cached is None:
            cached = _build(scene, dev, bvh)
            scene._device_cache[key] = cached
    return cached


def _build(scene: Scene, dev: wp.context.Device, bvh: str) -> DeviceScene:
    start = time.perf_counter()
    # the surface kind's one host -> device step (a mesh's BVH, a grid's lookup tables)
    kind, mesh, pointer, arrays = ray_surface(scene).to_device(scene, dev, bvh, build_feature_grid)
    y_min = scene.y_range[0]
    top = scene.top
    depth = top - y_min + 1.0

    local_features = scene.local_features  # made anew on each access
    features = wp.array(kinds.pack(local_features), dtype=FeatureParams, device=dev)
    boxes = np.array([f.footprint_aabb() for f in local_features], np.float64).reshape(-1, 4)
    feature_grid = build_feature_grid(boxes, dev)
    terrain = Terrain()
    terrain.top, terrain.depth = top, depth
    terrain.features, feature_record = features_on_device(features, feature_grid, dev)
    terrain.kind, terrain.mesh = kind, mesh.id if mesh is not None else 0
    terrain.heightfield = pointer
    # the objects' one host -> device step, moved into the local frame
    terrain.objects, objects = scene_objects.to_device(scene.objects, scene.frame.plan_origin, dev)
    terrain.roofs = int(scene.has_levels)  # SPEC §13: the headroom test runs only then
    walls, roofs = culvert_wall_objects(scene)  # SPEC §13: the tunnels' walls, obstacles
    terrain.walls, wall_record = walls_on_device(walls, roofs, len(scene.objects), scene, dev)
    wp.synchronize_device(dev)
    return DeviceScene(
        device=dev,
        mesh=mesh,
        terrain=terrain,
        heightfield_arrays=arrays,
        build_seconds=time.perf_counter() - start,
        objects=objects,
        walls=wall_record,
        feature_record=feature_record,
    )


def features_on_device(params: wp.array, grid, device) -> tuple[int, tuple]:
    """``Terrain.features``: the device pointer to one ``kernels.features.Features`` record of
    ``params`` (F,) ``FeatureParams`` and their ``grid`` (:func:`build_feature_grid`), and what
    must stay alive while it is used (the arrays the record points at, and the record)."""
    record = Features()
    record.count, record.params_ptr = params.shape[0], params.ptr or 0
    record.grid_nx, record.grid_nz = grid.nx, grid.nz
    record.grid_x0, record.grid_z0, record.grid_inv_cell = grid.x0, grid.z0, grid.inv_cell
    record.grid_offsets_ptr, record.grid_items_ptr = grid.offsets.ptr, grid.items.ptr or 0
    record.grid_item_count = grid.items.shape[0]
    one = wp.array([record], dtype=Features, device=device)
    return one.ptr, (params, grid, one)


def walls_on_device(walls: ObjectsHost, roofs: np.ndarray, first: int, scene: Scene, device):
    """``Terrain.walls``: the device pointer to one ``kernels.objects.Walls`` record of the
    culverts' tunnel walls (:func:`culvert_wall_objects`; 0 for none), numbered from
    object ``first``, and what must stay alive while it is used."""
    objects, keep = scene_objects.to_device(walls, scene.frame.plan_origin, device)
    if objects == 0:
        return 0, None
    record = Walls()
    record.objects, record.first = objects, first
    roof_heights = wp.array(roofs, dtype=float, device=device)
    record.roofs = roof_heights.ptr
    one = wp.array([record], dtype=Walls, device=device)
    return one.ptr, (keep, roof_heights, one)


def culvert_wall_objects(scene: Scene) -> tuple[ObjectsHost, np.ndarray]:
    """The scene's culverts' tunnel walls (SPEC §13: ``feature_culvert.culvert_walls``, two a
    culvert in governing order, world) as obstacles ``roof - y_base`` high, and each wall's
    roof height (local float32 [m]): the kernels test them only for a vehicle below it."""
    culverts = scene.culverts
    rings = [w for c in culverts for w in culvert_walls(c)]
    if not rings:
        return ObjectsHost.from_arrays(), np.zeros(0, np.float32)
    roofs = np.repeat([roof_height(c) for c in culverts], 2)
    base = np.repeat([c.y_base for c in culverts], 2)
    host = ObjectsHost.from_arrays(
        np.arange(len(rings) + 1) * 4, np.concatenate(rings), roofs - base, y_base=base,
        name=lambda i: f"culvert wall {i}",
    )  # fmt: skip
    return host, scene.height_to_local(roofs)


#: At most this many grid cells along each axis of the feature grid.
FEATURE_GRID_MAX_CELLS = 1024


def build_feature_grid(boxes: np.ndarray, device):
    """``FeatureGrid`` over F feature boxes ``(xmin, zmin, xmax, zmax)`` [m], shape (F, 4).

    The cell is the median box size (each feature then overlaps about 4 cells), but no finer
    than ``FEATURE_GRID_MAX_CELLS`` cells per axis; each cell lists its features in ascending
    (governing) order. Measured on the H100: a per-vehicle ``wp.Bvh`` query over 84 boxes took
    half of ``evaluate``'s time (benchmarks/RESULTS.md); a grid cell lookup is one read.
    """
    grid = FeatureGrid()
    if len(boxes) == 0:
        offsets, items = np.zeros(2, np.int32), np.zeros(0, np.int32)
        grid.x0 = grid.z0 = 0.0
        grid.inv_cell, grid.nx, grid.nz = 1.0, 1, 1
    else:
        # pad the boxes so a kernel's float32 cell index never misses a feature's cell
        pad = 1e-5 * float(np.abs(boxes).max()) + 1e-3
        boxes = boxes + np.array([-pad, -pad, pad, pad])
        lo, hi = boxes[:, :2].min(axis=0), boxes[:, 2:].max(axis=0)
        extent = np.maximum(hi - lo, 1e-6)
        size = np.median(np.maximum(boxes[:, 2:] - boxes[:, :2], 1e-6))
        cell = float(max(size, extent.max() / FEATURE_GRID_MAX_CELLS))
        nx, nz = (np.floor(extent / cell).astype(int) + 1).tolist()
        first = np.floor((boxes[:, :2] - lo) / cell).astype(np.int64)
        last = np.minimum(np.floor((boxes[:, 2:] - lo) / cell).astype(np.int64), [nx - 1, nz - 1])
        cells, owners = [], []
        for k, ((ix0, iz0), (ix1, iz1)) in enumerate(zip(first, last, strict=True)):
            ix, iz = np.meshgrid(np.arange(ix0, ix1 + 1), np.arange(iz0, iz1 + 1))
            cells.append((iz * nx + ix).ravel())
            owners.append(np.full(ix.size, k))
        cells, owners = np.concatenate(cells), np.concatenate(owners)
        order = np.lexsort((owners, cells))  # by cell, then ascending feature index
        items = owners[order].astype(np.int32)
        counts = np.bincount(cells, minlength=nx * nz)
        offsets = np.concatenate([[0], np.cumsum(counts)]).astype(np.int32)
        grid.x0, grid.z0 = float(lo[0]), float(lo[1])
        grid.inv_cell, grid.nx, grid.nz = 1.0 / cell, int(nx), int(nz)
    grid.offsets = wp.array(offsets, dtype=wp.int32, device=device)
    grid.items = wp.array(items, dtype=wp.int32, device=device)
    return grid
