"""Batched vertical rays (SPEC §2): heights under many (x, z) points in one launch."""

from __future__ import annotations

from typing import Any

import numpy as np
import warp as wp

from .blocks import block_dim
from .device_arrays import as_float32, device_array
from .device_scene import device_scene, resolve_device
from .kernels.rays import ray_heights_kernel
from .ordering import morton_order, sort_pays
from .scene import Scene


def ray_heights(
    scene: Scene,
    xz: np.ndarray,
    *,
    device: str | None = None,
    sort: bool | None = None,
    bvh: str | None = None,
) -> np.ndarray:
    """Height of the highest terrain surface under each point.

    Args:
        scene: the terrain.
        xz: (Q, 2) float, query points (x, z) [m], world coordinates (float64 kept until
            ``scene.to_local``).
        device: Warp device (``"cpu"``, ``"cuda:0"``); ``None`` = CUDA if present, else CPU.
        sort: process queries in Morton order (``None``: where it pays, ``ordering.sort_pays``).
            Results always come back in input order.
        bvh: BVH constructor of the terrain mesh (``"sah"`` default, ``"median"``,
            CUDA-only ``"lbvh"``, ``"cubql"``).

    Returns:
        (Q,) float32 world heights [m]; NaN where the ray misses the terrain.
    """
    pts = _as_points(xz)
    dev = resolve_device(device)
    if len(pts) == 0:
        return np.zeros(0, np.float32)
    local = np.stack(scene.to_local(pts[:, 0], pts[:, 1]), axis=1)  # world -> local (#15)
    arr = wp.array(local, dtype=float, device=dev)
    return scene.height_to_world(ray_heights_device(scene, arr, sort=sort, bvh=bvh).numpy())


def ray_heights_device(
    scene: Scene,
    xz: Any,
    *,
    out: wp.array | None = None,
    sort: bool | None = None,
    bvh: str | None = None,
) -> wp.array:
    """:func:`ray_heights` on device arrays, without host copies.

    Args:
        xz: (Q, 2) ``wp.array``, or any DLPack tensor (torch, JAX, NumPy) of that shape;
            the device is the array's own. float32 is read in place; another numeric dtype
            (float64) is cast to a float32 copy on that device. Works as the first Warp call
            of a process. In the scene's local coordinates (world minus
            ``scene.local_origin``), as are the heights returned.
        out: optional (Q,) float32 ``wp.array`` on the same device to write into.

    Returns:
        (Q,) float32 ``wp.array`` of heights [m] (``out`` if given), NaN on a miss.
    """
    xz = device_array("xz", xz)
    if xz.ndim != 2 or xz.shape[1] != 2:
        raise ValueError(f"xz must be a (Q, 2) array, got shape {xz.shape}")
    xz = as_float32("xz", xz)
    dev = xz.device
    n = xz.shape[0]
    if out is None:
        out = wp.empty(n, dtype=float, device=dev)
    elif out.shape != (n,) or out.dtype != wp.float32 or out.device != dev:
        raise ValueError(f"out must be a ({n},) float32 array on {dev}")
    ds = device_scene(scene, dev, bvh)
    x, z = xz[:, 0], xz[:, 1]
    use_sort = sort_pays(n, sort, dev, ds.mesh is None)
    order = morton_order(x, z, scene.local_bounds) if use_sort else _no_order(dev)
    wp.launch(
        ray_heights_kernel,
        dim=n,
        inputs=[ds.terrain, x, z, order],
        outputs=[out],
        device=dev,
        block_dim=block_dim("rays", dev),
    )
    return out


def _no_order(dev: wp.context.Device) -> wp.array:
    return wp.empty(0, dtype=int, device=dev)


def _as_points(xz: np.ndarray) -> np.ndarray:
    pts = np.asarray(xz)
    if pts.ndim != 2 or pts.shape[1] != 2:
        raise ValueError(f"xz must have shape (Q, 2), got {pts.shape}")
    if not np.issubdtype(pts.dtype, np.number):
        raise TypeError(f"xz must be numeric, got dtype {pts.dtype}")
    pts = np.ascontiguousarray(pts, np.float64)
    bad = ~np.isfinite(pts).all(axis=1)
    if bad.any():
        raise ValueError(
            f"xz has {int(bad.sum())} point(s) with NaN or inf coordinates, first at row "
            f"{int(np.argmax(bad))}"
        )
    return pts
