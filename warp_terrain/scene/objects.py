"""The scene's objects (SPEC §12: obstacles and trees), plugged in beside the feature kinds.

One place for what a scene does with its objects: the kinds a scene file names
(:data:`OBJECT_KINDS`), the objects a builder takes (:func:`as_objects`: records or an
:class:`~warp_terrain.objects.ObjectsHost`), the bounds check, the scene file's forms
(``[[object]]`` tables, an ``objects = "file.gpkg"`` key), the digest, the one host -> device
step (:func:`to_device`: convex pieces, discs and their grid, moved into the scene's local
frame) and the counts ``describe`` and ``scene show`` print. A scene holds its objects as one
``ObjectsHost`` in world coordinates, in scene order (the order ``object`` indices count).
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
import warp as wp

from ..checks import shown
from ..kernels.objects import Objects
from ..objects import io as objects_io
from ..objects import pack as objects_pack
from ..objects.records import KINDS, ObjectKind, ObjectsHost, Obstacle, Tree, objects_from_dicts

#: The object kinds, by the name a record carries (``record.kind``) and a scene file spells
#: (``kind = "obstacle"`` / ``"tree"``).
OBJECT_KINDS = KINDS
#: No objects.
NO_OBJECTS = ObjectsHost.from_objects([])
#: Keys of a scene file's ``objects = {path = ..., ...}`` table: the path and
#: :func:`~warp_terrain.objects.read_objects`' keyword options.
FILE_KEYS = {
    "path", "crs", "height_attribute", "levels_attribute", "level_height", "default_height",
    "stem_attribute", "default_stem_diameter", "layer", "repair",
}  # fmt: skip


def as_objects(objects: Any) -> ObjectsHost:
    """A builder's ``objects=``: ``None`` or ``()`` (none), an :class:`ObjectsHost`, or a
    sequence of :class:`Obstacle` / :class:`Tree` records (world coordinates, scene order);
    TypeError naming the first stray."""
    if objects is None:
        return NO_OBJECTS
    if isinstance(objects, ObjectsHost):
        return objects
    if isinstance(objects, (Obstacle, Tree, str, bytes, Mapping)):
        raise TypeError(
            "objects must be a sequence of Obstacle/Tree records or an ObjectsHost, got "
            f"{type(objects).__name__}"
        )
    return ObjectsHost.from_objects(list(objects))


def concat(first: ObjectsHost, second: ObjectsHost) -> ObjectsHost:
    """``first``'s objects, then ``second``'s (scene order)."""
    if len(second) == 0:
        return first
    if len(first) == 0:
        return second
    return ObjectsHost(
        kind=np.concatenate([first.kind, second.kind]),
        ring_start=np.concatenate([first.ring_start, second.ring_start[1:] + first.ring_start[-1]]),
        ring_xz=np.concatenate([first.ring_xz, second.ring_xz]),
        height=np.concatenate([first.height, second.height]),
        y_base=np.concatenate([first.y_base, second.y_base]),
        tree_xz=np.concatenate([first.tree_xz, second.tree_xz]),
        stem_diameter=np.concatenate([first.stem_diameter, second.stem_diameter]),
        tree_height=np.concatenate([first.tree_height, second.tree_height]),
    )


def object_boxes(host: ObjectsHost) -> np.ndarray:
    """(N, 4) float64 plan boxes ``(xmin, zmin, xmax, zmax)`` [m] of every object, scene order."""
    boxes = np.empty((len(host), 4))
    obstacles = np.flatnonzero(host.kind == ObjectKind.OBSTACLE)
    trees = np.flatnonzero(host.kind == ObjectKind.TREE)
    if len(obstacles):
        s = host.ring_start[:-1]
        for axis in (0, 1):
            boxes[obstacles, axis] = np.minimum.reduceat(host.ring_xz[:, axis], s)
            boxes[obstacles, axis + 2] = np.maximum.reduceat(host.ring_xz[:, axis], s)
    r = 0.5 * host.stem_diameter[:, None]
    boxes[trees, :2] = host.tree_xz - r
    boxes[trees, 2:] = host.tree_xz + r
    return boxes


def check_inside(host: ObjectsHost, bounds, where: str = "objects", tol: float = 1e-9) -> None:
    """ValueError naming the first object (``where[i]``, its kind and box) whose footprint is
    not inside the scene's ``bounds`` ``((xmin, zmin), (xmax, zmax))`` [m], world."""
    if len(host) == 0:
        return
    (x0, z0), (x1, z1) = bounds
    b = object_boxes(host)
    out = (b[:, 0] < x0 - tol) | (b[:, 1] < z0 - tol) | (b[:, 2] > x1 + tol) | (b[:, 3] > z1 + tol)
    if out.any():
        i = int(np.argmax(out))
        kind = ObjectKind(host.kind[i]).name.lower()
        raise ValueError(
            f"{where}[{i}] ({kind}): footprint x [{b[i, 0]:g}, {b[i, 2]:g}] z [{b[i, 1]:g}, "
            f"{b[i, 3]:g}] is not inside the scene's bounds x [{x0:g}, {x1:g}] z [{z0:g}, "
            f"{z1:g}] m; move it or drop it ({int(out.sum()):,} object(s) outside)"
        )


def update_digest(h: Any, host: ObjectsHost) -> None:
    """Feed the objects' columns (kinds, rings, heights, tree discs) to the hashlib ``h``."""
    h.update(f"objects {len(host)}".encode())
    for name in ("kind", "ring_start", "ring_xz", "height", "y_base", "tree_xz",
                 "stem_diameter", "tree_height"):  # fmt: skip
        a = getattr(host, name)
        h.update(name.encode())
        h.update(np.ascontiguousarray(a, np.int64 if a.dtype.kind in "iu" else np.float64))


def counts(host: ObjectsHost) -> dict[str, int]:
    """How many objects of each kind: ``{"obstacle": P, "tree": T}``."""
    return {k.name.lower(): int(np.count_nonzero(host.kind == k)) for k in ObjectKind}


def describe(host: ObjectsHost) -> str:
    """``"12 obstacles, 300 trees"`` (``"no objects"``)."""
    if len(host) == 0:
        return "no objects"
    return ", ".join(f"{n:,} {k}{'' if n == 1 else 's'}" for k, n in counts(host).items())


def from_tables(items: Any) -> ObjectsHost:
    """A scene file's ``[[object]]`` tables -> objects in file order; errors name
    ``object[i]``."""
    if not isinstance(items, list) or not all(isinstance(d, dict) for d in items):
        raise TypeError(f"object must be an array of tables ([[object]]), got {shown(items)}")
    return ObjectsHost.from_objects(objects_from_dicts(items, where="object"))


def file_spec(value: Any, base_dir: Path) -> dict:
    """A scene file's ``objects`` key (``"file.gpkg"`` or ``{path = ..., options}``) as a
    table with an absolute path."""
    spec = {"path": value} if isinstance(value, str) else value
    if not isinstance(spec, dict) or not isinstance(spec.get("path"), str):
        raise TypeError(
            f'objects must be a path ("buildings.gpkg") or a table with a path, got {shown(value)}'
        )
    unknown = set(spec) - FILE_KEYS
    if unknown:
        raise ValueError(f"objects: unknown key(s) {sorted(unknown)}; allowed: {sorted(FILE_KEYS)}")
    return {**spec, "path": str((base_dir / spec["path"]).resolve())}


def read_file(spec: Mapping[str, Any], crs: str | None) -> ObjectsHost:
    """The objects of a file spec (:func:`file_spec`), reprojected into ``crs`` (the scene's
    CRS; ``None``: the file's own)."""
    options = {k: v for k, v in spec.items() if k != "path"}
    try:
        return objects_io.read_objects(spec["path"], target_crs=crs, **options)
    except TypeError as e:
        raise TypeError(f"objects: {e}") from None


def to_tables(host: ObjectsHost) -> list[dict]:
    """The objects as ``[[object]]`` tables (:meth:`Obstacle.to_dict` / :meth:`Tree.to_dict`)."""
    return [o.to_dict() for o in host.objects()]


def to_device(host: ObjectsHost, plan_origin: tuple[float, float], device) -> tuple[int, Any]:
    """The one host -> device step of a scene's objects: ``(pointer, keep)``, the device
    address of one kernels' :class:`Objects` (the ``Terrain.objects`` field; 0 for none) and
    what must live as long as it (the struct's arrays). Objects are moved by
    ``-plan_origin`` [m] into the scene's local frame (in float64) before float32."""
    if len(host) == 0:
        return 0, None
    struct = objects_pack.pack(host, device, offset=plan_origin)
    holder = wp.array([struct], dtype=Objects, device=device)
    return int(holder.ptr), (struct, holder)
