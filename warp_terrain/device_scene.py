"""Per-device copies of a scene: the terrain ``wp.Mesh`` (BVH) and the feature table + BVH.

Built once per (scene, device, BVH constructor) and cached on the scene, so every later call
reuses them ("allocate once, launch many").
"""

from __future__ import annotations

import math
import threading
import time
from dataclasses import dataclass

import numpy as np
import warp as wp

from .enums import FeatureKind
from .features import Crater, Ridge
from .scene import Scene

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
        mesh: the terrain ``wp.Mesh``; ``mesh.id`` goes to kernels.
        top: ray origin height [m]; depth: ray length [m].
        features: ``wp.array(dtype=FeatureParams)`` of length F (possibly 0).
        feature_bvh: ``wp.Bvh`` over feature footprints, or ``None`` without features.
        build_seconds: wall time to build the mesh BVH and the feature tables [s].
    """

    device: wp.context.Device
    mesh: wp.Mesh
    top: float
    depth: float
    features: wp.array
    feature_bvh: wp.Bvh | None
    build_seconds: float

    @property
    def feature_bvh_id(self) -> int:
        return 0 if self.feature_bvh is None else self.feature_bvh.id


def resolve_device(device: str | wp.context.Device | None) -> wp.context.Device:
    """``None`` -> Warp's preferred device (CUDA if present, else CPU)."""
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
    key = (dev.alias, bvh)
    with _lock:
        cached = scene._device_cache.get(key)
        if cached is None:
            cached = _build(scene, dev, bvh)
            scene._device_cache[key] = cached
    return cached


def _build(scene: Scene, dev: wp.context.Device, bvh: str) -> DeviceScene:
    from warp_terrain.kernels.features import FeatureParams

    start = time.perf_counter()
    points = wp.array(scene.vertices, dtype=wp.vec3, device=dev)
    indices = wp.array(scene.faces.ravel(), dtype=wp.int32, device=dev)
    mesh = wp.Mesh(points=points, indices=indices, bvh_constructor=bvh)
    y_min = float(scene.vertices[:, 1].min())
    top = scene.top
    depth = top - y_min + 1.0

    params = []
    lowers = np.zeros((len(scene.features), 3), np.float32)
    uppers = np.zeros((len(scene.features), 3), np.float32)
    for k, f in enumerate(scene.features):
        p = FeatureParams()
        p.cx, p.cz = float(f.cx), float(f.cz)
        if isinstance(f, Ridge):
            if f.y_base is None:
                raise ValueError(
                    f"features[{k}]: Ridge.y_base is None; build the scene with "
                    "Scene.from_heightmap/Scene.load (which resolve it) or give it explicitly"
                )
            p.kind = int(FeatureKind.RIDGE)
            yaw = math.radians(f.yaw_deg)
            p.cos_yaw, p.sin_yaw, p.yaw_deg = math.cos(yaw), math.sin(yaw), float(f.yaw_deg)
            p.half_top_length, p.half_top_width = f.top_length / 2, f.top_width / 2
            p.side_run, p.end_run = float(f.side_run), float(f.end_run)
            p.top_height = float(f.y_base + f.height)
        elif isinstance(f, Crater):
            p.kind = int(FeatureKind.CRATER)
            p.radius = float(f.radius)
        params.append(p)
        x0, z0, x1, z1 = f.footprint_aabb()
        lowers[k] = (x0, -1.0, z0)
        uppers[k] = (x1, 1.0, z1)
    features = wp.array(params, dtype=FeatureParams, device=dev)
    feature_bvh = None
    if params:
        feature_bvh = wp.Bvh(
            wp.array(lowers, dtype=wp.vec3, device=dev),
            wp.array(uppers, dtype=wp.vec3, device=dev),
        )
    wp.synchronize_device(dev)
    return DeviceScene(
        device=dev,
        mesh=mesh,
        top=top,
        depth=depth,
        features=features,
        feature_bvh=feature_bvh,
        build_seconds=time.perf_counter() - start,
    )
