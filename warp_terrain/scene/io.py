"""TOML scene files: load, validate, save (format: ``docs/scene_format.md``).

A scene file has a ``[terrain]`` table (the base ground: ``flat``, ``noise``, ``heightmap``,
``mesh`` or ``dem``) and a ``[[feature]]`` array whose order is the governing order (SPEC §7).
Bundled scenes live in ``warp_terrain.scenes`` and are loaded by name. :func:`load_scene` also
reads a mesh file, a DEM raster or a heightmap array directly (by suffix), as the one-base
scene file it stands for.
"""

from __future__ import annotations

import dataclasses
import importlib.resources
import json
import math
import os
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ..checks import shown
from . import build, limits
from . import objects as scene_objects
from .bundled import flat_heights, noise_heights
from .feature_crater import DEFAULT_CRATER_CELLS
from .frame import OriginSpec, resolve_origin
from .grid import check_heights
from .kinds import FEATURE_KINDS, RECORDS, Feature, feature_from_dict
from .model import S, SceneModel, building
from .surface_mesh import raycast_down, validate_mesh

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

TOP_KEYS = {
    "name", "description", "crater_cells", "local_origin", "terrain", "feature", "object",
    "objects",
}  # fmt: skip
TERRAIN_KEYS = {
    "flat": ({"kind", "size", "cell"}, {"origin", "height"}),
    "noise": ({"kind", "size", "cell", "amplitude", "wavelength", "seed"}, {"origin", "height"}),
    "heightmap": ({"kind", "path", "cell"}, {"origin", "key", "holes"}),
    "mesh": ({"kind", "path"}, {"up", "resample"}),
    "dem": ({"kind", "path"}, {"cell", "resampling", "band"}),
}
#: File suffixes :func:`load_scene` reads as a DEM raster (through rasterio) / a heightmap.
RASTER_SUFFIXES = (".tif", ".tiff", ".asc", ".img", ".vrt")
ARRAY_SUFFIXES = (".npy", ".npz")
#: trimesh formats that are not triangle meshes (archives, point clouds, 2-D drawings).
_NOT_MESH_FORMATS = {"bz2", "zip", "tar.gz", "tar.bz2", "xyz", "dxf", "stl_ascii"}
GEO_EXTRA = 'pip install "warp-terrain[geo]"'


# ----------------------------------------------------------------------------- lookup


def bundled_scenes() -> list[str]:
    """Names of the scenes shipped in ``warp_terrain.scenes``."""
    root = importlib.resources.files("warp_terrain.scenes")
    return sorted(p.name[:-5] for p in root.iterdir() if p.name.endswith(".toml"))


def resolve(path_or_name: str | os.PathLike) -> Path:
    """The TOML file for a path or a bundled scene name; FileNotFoundError if there is none."""
    if not isinstance(path_or_name, (str, os.PathLike)):
        raise TypeError(f"scene must be a path or a bundled scene name, got {path_or_name!r}")
    s = os.fspath(path_or_name)
    p = Path(s)
    if p.is_file():
        return p
    if p.suffix or os.sep in s or "/" in s:
        raise FileNotFoundError(f"scene file not found: {s!r}")
    root = importlib.resources.files("warp_terrain.scenes")
    cand = root / f"{s}.toml"
    if cand.is_file():
        return Path(str(cand))
    raise FileNotFoundError(
        f"no scene file {s!r} and no bundled scene of that name; "
        f"bundled scenes: {', '.join(bundled_scenes())}"
    )


# ----------------------------------------------------------------------------- checks


def _num(where: str, v: Any) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise TypeError(f"{where} must be a number, got {shown(v)}")
    if not math.isfinite(float(v)):
        raise ValueError(f"{where} must be finite, got {shown(v)}")
    return float(v)


def _positive(where: str, v: Any) -> float:
    x = _num(where, v)
    if x <= 0:
        raise ValueError(f"{where} must be > 0, got {shown(v)}")
    return x


def _pair(where: str, v: Any, positive: bool = False) -> tuple[float, float]:
    if not isinstance(v, list) or len(v) != 2:
        raise TypeError(f"{where} must be a list of two numbers [x, z], got {shown(v)}")
    f = _positive if positive else _num
    return f(f"{where}[0]", v[0]), f(f"{where}[1]", v[1])


def _str(where: str, v: Any) -> str:
    if not isinstance(v, str):
        raise TypeError(f"{where} must be a string, got {v!r}")
    return v


def _int(where: str, v: Any, lo: int = 0) -> int:
    if isinstance(v, bool) or not isinstance(v, int):
        raise TypeError(f"{where} must be an integer, got {shown(v)}")
    if v < lo:
        raise ValueError(f"{where} must be >= {lo}, got {shown(v)}")
    return v


def _keys(where: str, table: dict, required: set, optional: set, hint: str = "") -> None:
    unknown = set(table) - required - optional
    if unknown:
        raise ValueError(
            f"{where}: unknown key(s) {sorted(unknown)}; allowed: {sorted(required | optional)}"
            + hint
        )
    missing = required - set(table)
    if missing:
        raise ValueError(f"{where}: missing key(s) {sorted(missing)}")


def _grid_shape(where: str, size: tuple[float, float], cell: float) -> tuple[int, int]:
    n = []
    for axis, s in zip("xz", size, strict=True):
        k = s / cell
        if abs(k - round(k)) > 1e-6 * max(1.0, k) or round(k) < 1:
            raise ValueError(
                f"{where}.size: {axis} size {s:g} m is not a multiple of cell {cell:g}"
            )
        n.append(round(k) + 1)
    _check_grid(where, n[1], n[0], "use a coarser cell or a smaller size")
    return n[1], n[0]  # (nz, nx)


def _check_grid(where: str, nz: int, nx: int, advice: str) -> None:
    """The cap on a base grid, from its shape alone (before it is allocated): a grid too
    large for a mesh still makes a scene (the heightfield lookup alone, #16), up to
    :data:`~warp_terrain.scene.limits.MAX_GRID_VERTICES`."""
    if nz * nx > limits.MAX_GRID_VERTICES:
        gib = nz * nx * 12 / 2**30
        raise ValueError(
            f"{where}: scene too large: a {nx} x {nz} grid has {nz * nx:,} vertices, more than "
            f"warp_terrain.scene.limits.MAX_GRID_VERTICES = {limits.MAX_GRID_VERTICES:,} (about "
            f"{gib:,.1f} GiB as float64 on the host and float32 on a device); {advice}"
        )


def mesh_suffixes() -> list[str]:
    """Suffixes of the triangle-mesh formats this trimesh reads (``.obj``, ``.ply`` ...)."""
    import trimesh

    return sorted("." + f for f in trimesh.available_formats() if f not in _NOT_MESH_FORMATS)


# ----------------------------------------------------------------------------- load


def parse_toml(text: str, source: str = "<string>") -> dict:
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise ValueError(f"{source}: malformed TOML: {e}") from None


def load_scene(cls: type[S], path_or_name: str | os.PathLike, **options: Any) -> S:
    """A scene from a file or a bundled scene name (``warp_terrain.scenes``), by suffix:

    * ``.toml``: a scene file (``docs/scene_format.md``);
    * a mesh file trimesh reads (``.obj .ply .stl .glb .gltf .off`` ...): a ``mesh`` base;
    * a raster (``.tif .tiff .asc .img .vrt``): a ``dem`` base (``pip install
      "warp-terrain[geo]"``);
    * ``.npy`` / ``.npz``: a ``heightmap`` base (``cell=`` required).

    ``options`` (not for ``.toml``) are that base's scene-file keys (``up="z"``,
    ``resample=2.0``, ``cell=2.0``, ``resampling="cubic"``, ``band=1``, ``origin=[x, z]``,
    ``key=``) and the top-level ones: ``name``, ``crater_cells``, ``local_origin`` and
    ``features`` (a sequence of ``Ridge``/``Crater``, world coordinates). ``objects=`` (any
    file, ``.toml`` too: records or an ``ObjectsHost``, world coordinates) are added after
    the file's own objects (SPEC §12).

    Unknown names raise ``FileNotFoundError`` listing the bundled scenes; an unknown suffix
    or unreadable file ``ValueError``; bad content ``ValueError``/``TypeError`` naming the
    field.
    """
    extra = options.pop("objects", None)
    scene = _load_file(cls, resolve(path_or_name), options)
    if extra is None:
        return scene
    return build.with_objects(
        scene, scene_objects.concat(scene.objects, scene_objects.as_objects(extra))
    )


def _load_file(cls: type[S], path: Path, options: dict[str, Any]) -> S:
    """:func:`load_scene` of a resolved ``path`` (its objects from the file alone)."""
    suffix = path.suffix.lower()
    if suffix == ".toml":
        if options:
            raise TypeError(
                f"{path.name}: keyword options {sorted(options)} are for mesh, raster and "
                "array files; a .toml scene file holds its own"
            )
        try:
            text = path.read_text(encoding="utf-8")
        except UnicodeDecodeError as e:
            raise ValueError(f"{path}: not UTF-8 text: {e}") from None
        return scene_from_dict(
            cls, parse_toml(text, str(path)), base_dir=path.parent, default_name=path.stem
        )
    if suffix in RASTER_SUFFIXES:
        kind = "dem"
    elif suffix in ARRAY_SUFFIXES:
        kind = "heightmap"
    elif suffix in mesh_suffixes():
        kind = "mesh"
    else:
        raise ValueError(
            f"{str(path)!r}: unknown scene file type {suffix or '(no suffix)'!r}; Scene.load "
            f"reads .toml scene files, meshes ({' '.join(mesh_suffixes())}), DEM rasters "
            f"({' '.join(RASTER_SUFFIXES)}) and heightmaps ({' '.join(ARRAY_SUFFIXES)})"
        )
    try:
        return scene_from_dict(
            cls, file_document(path, kind, options), base_dir=path.parent, default_name=path.stem
        )
    except (ValueError, TypeError) as e:  # name the file where the message does not
        if path.name in str(e) or str(path) in str(e):
            raise
        raise type(e)(f"{str(path)!r}: {e}") from None


def file_document(path: Path, kind: str, options: dict[str, Any]) -> dict:
    """The scene document a mesh/raster/array file loaded with ``options`` stands for: the
    top-level keys (``name``, ``crater_cells``, ``local_origin``, ``features`` as Ridge/Crater
    objects or tables) and a ``[terrain]`` table of ``kind`` with the rest."""
    doc: dict[str, Any] = {}
    table: dict[str, Any] = {"kind": kind, "path": path.name}
    for key, value in options.items():
        if key == "features":
            doc["feature"] = [_feature_table(i, f) for i, f in enumerate(value)]
        elif key in TOP_KEYS - {"terrain", "feature"}:
            doc[key] = (
                list(value) if key == "local_origin" and not isinstance(value, str) else value
            )
        elif key in ("kind", "path"):
            raise TypeError(f"Scene.load: {key!r} is given by the file itself")
        else:
            required, optional = TERRAIN_KEYS[kind]
            if key not in required | optional:
                raise TypeError(
                    f"Scene.load: unknown option {key!r} for a {kind} file; options: "
                    f"{sorted((required | optional) - {'kind', 'path'})} and "
                    "name, crater_cells, local_origin, features"
                )
            table[key] = list(value) if isinstance(value, tuple) else value
    doc["terrain"] = table
    return doc


def _feature_table(i: int, f: Any) -> dict:
    if isinstance(f, RECORDS):
        return {k: v for k, v in f.to_dict().items() if v is not None}
    if isinstance(f, dict):
        return f
    raise TypeError(f"features[{i}] must be a Ridge, a Crater or a table, got {type(f).__name__}")


def parse_features(items: Any) -> list:
    """``[[feature]]`` tables -> Ridge/Crater list in file order."""
    if not isinstance(items, list):
        raise TypeError(f"feature must be an array of tables ([[feature]]), got {items!r}")
    out = []
    for i, d in enumerate(items):
        where = f"feature[{i}]"
        if not isinstance(d, dict):
            raise TypeError(f"{where} must be a table, got {d!r}")
        names = " or ".join(f'"{n}"' for n in FEATURE_KINDS)
        if "kind" not in d:
            raise ValueError(f"{where}: missing key 'kind' ({names})")
        kind = d["kind"]
        entry = FEATURE_KINDS.get(kind) if isinstance(kind, str) else None
        if entry is None:
            raise ValueError(f"{where}.kind must be {names}, got {kind!r}")
        fields = {f.name: f for f in dataclasses.fields(entry.record)}
        required = {n for n, f in fields.items() if f.default is dataclasses.MISSING}
        _keys(where, d, required | {"kind"}, set(fields) - required)
        for k, v in d.items():
            if k != "kind":
                _num(f"{where}.{k}", v)
        try:
            out.append(feature_from_dict(d))
        except (TypeError, ValueError) as e:
            raise type(e)(f"{where}: {e}") from None
    return out


def _load_array(where: str, path: Path, key: str | None) -> np.ndarray:
    if not path.is_file():
        raise FileNotFoundError(f"{where}.path: heightmap file not found: {str(path)!r}")
    try:
        data = np.load(path, allow_pickle=False, mmap_mode="r")  # .npy: nothing read yet
    except Exception as e:  # numpy raises several kinds for bad files
        raise ValueError(f"{where}.path: cannot read {str(path)!r} as .npy/.npz: {e}") from None
    if isinstance(data, np.ndarray):
        _check_array_size(where, path.name, data.shape)
        return np.array(data)
    if isinstance(data, np.lib.npyio.NpzFile):
        with data:
            names = list(data.keys())
            if key is None:
                if "heights" in names:
                    key = "heights"
                elif len(names) == 1:
                    key = names[0]
                else:
                    raise ValueError(
                        f'{where}: {path.name} holds {names}; name one with key = "..."'
                    )
            if key not in names:
                raise ValueError(f"{where}.key: {key!r} not in {path.name} (holds {names})")
            _check_array_size(where, f"{path.name}[{key!r}]", _npz_shape(data, key))
            return data[key]
    if key is not None:
        raise ValueError(f"{where}.key: only for .npz files, {path.name} is a single array")
    return data


def _npz_shape(data: Any, key: str) -> tuple[int, ...] | None:
    """The shape of array ``key`` of an open .npz from its header (nothing read), or None."""
    try:
        with data.zip.open(key + ".npy") as f:
            version = np.lib.format.read_magic(f)
            read = {(1, 0): np.lib.format.read_array_header_1_0}.get(
                version, np.lib.format.read_array_header_2_0
            )
            return tuple(read(f)[0])
    except Exception:  # an odd member: numpy's own load reports it
        return None


def _check_array_size(where: str, name: str, shape: tuple[int, ...] | None) -> None:
    if shape is not None and len(shape) == 2:
        _check_grid(
            f"{where}.path {name}", shape[0], shape[1],
            "downsample the array (e.g. heights[::2, ::2] with twice the cell)",
        )  # fmt: skip


def load_mesh_file(where: str, path: Path) -> tuple[np.ndarray, np.ndarray]:
    """(vertices float64 (N, 3) as stored, faces int64 (M, 3)) of a file trimesh reads."""
    import trimesh

    if not path.is_file():
        raise FileNotFoundError(f"{where}.path: mesh file not found: {str(path)!r}")
    try:
        mesh = trimesh.load(str(path), force="mesh", process=False)
    except Exception as e:  # trimesh raises many kinds for bad files
        raise ValueError(f"{where}.path: cannot read {str(path)!r} as a mesh: {e}") from None
    return trimesh_arrays(f"{where}.path {str(path)!r}", mesh)


def trimesh_arrays(where: str, mesh: Any) -> tuple[np.ndarray, np.ndarray]:
    """(vertices float64 (N, 3), faces int64 (M, 3)) of a ``trimesh.Trimesh`` or of a
    ``trimesh.Scene``'s geometry joined into one mesh."""
    import trimesh

    if isinstance(mesh, trimesh.Scene):
        mesh = mesh.to_geometry() if hasattr(mesh, "to_geometry") else mesh.dump(concatenate=True)
    if not isinstance(mesh, trimesh.Trimesh):
        raise TypeError(f"{where}: expected a trimesh.Trimesh, got {type(mesh).__name__}")
    if len(mesh.faces) == 0:
        raise ValueError(f"{where}: holds no triangles")
    return np.asarray(mesh.vertices, np.float64), np.asarray(mesh.faces, np.int64)


def check_up(up: Any) -> str | None:
    """``up`` if it is "y", "z" or None (not given), else ValueError."""
    if up not in ("y", "z", None):
        raise ValueError(f'terrain.up must be "y" or "z", got {up!r}')
    return up


#: A mesh loaded without ``up`` whose height (Y extent) is more than this many times its
#: narrower horizontal extent looks Z-up (a terrain read as a wall, seen from above) and is
#: refused: terrains are wider than they are high.
Z_UP_RATIO = 2.0


def check_orientation(where: str, vertices: np.ndarray) -> None:
    """ValueError when Y-up ``vertices`` (N, 3) look like a Z-up terrain read as Y-up (see
    :data:`Z_UP_RATIO`), naming the extents and the fix."""
    x, y, z = (vertices.max(axis=0) - vertices.min(axis=0)).tolist()
    if y > Z_UP_RATIO * min(x, z):
        raise ValueError(
            f"{where}: the mesh looks Z-up: read Y-up it spans {x:.6g} m in x, {z:.6g} m in z "
            f"and {y:.6g} m in height y (a wall, seen from above); load it with up='z' "
            "(scene file: up = \"z\"; CLI: --up z), or up='y' if it is Y-up"
        )


def y_up(vertices: np.ndarray, up: str) -> np.ndarray:
    """Vertices of a mesh whose up axis is ``up`` ("y" or "z") in the Y-up frame: a Z-up
    right-handed ``(x, y, z)`` becomes ``(x, z, -y)`` (still right-handed)."""
    v = vertices
    return np.stack([v[:, 0], v[:, 2], -v[:, 1]], axis=1) if up == "z" else v


def mesh_base_scene(
    cls: type[S],
    vertices: np.ndarray,
    faces: np.ndarray,
    features,
    *,
    up: str | None = None,
    resample: float | None = None,
    name: str = "mesh",
    crater_cells: int = DEFAULT_CRATER_CELLS,
    local_origin: Any = "auto",
    where: str | None = None,
) -> S:
    """A scene on a mesh base (what ``kind = "mesh"`` and ``Scene.from_trimesh`` build):
    ``up`` mapped, then resampled to a heightfield (``resample`` = cell [m]) or used as given
    with ridges appended. ``up=None`` (not given) is "y", but a mesh that looks Z-up then
    (:func:`check_orientation`; ``where`` names the mesh there) is refused."""
    up = check_up(up)
    v = y_up(np.asarray(vertices, np.float64), up or "y")
    if up is None:
        check_orientation(where or f"mesh {name!r}", v)
    if resample is not None:
        cell = _positive("terrain.resample", resample)
        return _resampled(cls, v, faces, cell, features, name, crater_cells, local_origin)
    return build.from_mesh(cls, v, faces, features, name=name, local_origin=local_origin)


def trimesh_scene(
    cls: type[S],
    mesh: Any,
    features: Sequence[Feature] = (),
    *,
    up: str | None = None,
    resample: float | None = None,
    name: str = "mesh",
    crater_cells: int = DEFAULT_CRATER_CELLS,
    local_origin: OriginSpec = "auto",
    objects: Any = None,
) -> S:
    """A scene from a ``trimesh.Trimesh`` (or a ``trimesh.Scene``, its geometry joined), as
    a scene file's ``mesh`` base: ``up="z"`` maps a Z-up mesh ``(x, y, z)`` to
    ``(x, z, -y)``, ``up="y"`` takes it as it is, and ``up=None`` (default) does too but
    refuses a mesh that looks Z-up (higher than ``warp_terrain.scene.io.Z_UP_RATIO`` times its
    narrower width); ``resample=CELL`` samples it on a heightfield grid (then craters may
    be carved); otherwise ridges only (:meth:`from_mesh`). ``objects``: SPEC §12 obstacles and
    trees (see ``build.with_objects``)."""
    v, f = trimesh_arrays("mesh", mesh)
    scene = mesh_base_scene(
        cls, v, f, features, up=up, resample=resample, name=name, crater_cells=crater_cells,
        local_origin=local_origin,
    )  # fmt: skip
    return build.with_objects(scene, objects)


def scene_from_dict(
    cls: type[S], doc: dict, base_dir: Path | str = ".", default_name: str = "scene"
) -> S:
    """A ``cls`` scene from a parsed scene document (see ``docs/scene_format.md``)."""
    base_dir = Path(base_dir)
    if not isinstance(doc, dict):
        raise TypeError(f"scene document must be a table, got {type(doc).__name__}")
    hint = ""
    if {"ridge", "crater", "features"} & set(doc):
        hint = '; features go in one [[feature]] array with kind = "ridge" | "crater"'
    _keys("scene", doc, {"terrain"}, TOP_KEYS - {"terrain"}, hint)
    name = _str("name", doc.get("name", default_name))
    if "description" in doc:
        _str("description", doc["description"])
    crater_cells = _int("crater_cells", doc.get("crater_cells", DEFAULT_CRATER_CELLS), 1)
    local_origin = _origin("local_origin", doc.get("local_origin", "auto"))
    features = parse_features(doc.get("feature", []))
    object_file = scene_objects.file_spec(doc["objects"], base_dir) if "objects" in doc else None
    object_tables = scene_objects.from_tables(doc.get("object", []))
    common = dict(name=name, crater_cells=crater_cells, local_origin=local_origin)

    t = doc["terrain"]
    if not isinstance(t, dict):
        raise TypeError(f"terrain must be a table ([terrain]), got {t!r}")
    kind = t.get("kind")
    if kind not in TERRAIN_KEYS:
        raise ValueError(f"terrain.kind must be one of {sorted(TERRAIN_KEYS)}, got {kind!r}")
    required, optional = TERRAIN_KEYS[kind]
    where = f"terrain ({kind})"
    _keys(where, t, required, optional)
    spec = dict(t)
    origin = _pair("terrain.origin", t.get("origin", [0.0, 0.0]))
    georef = None

    if kind in ("flat", "noise"):
        size = _pair("terrain.size", t["size"], positive=True)
        cell = _positive("terrain.cell", t["cell"])
        nz, nx = _grid_shape("terrain", size, cell)
        height = _num("terrain.height", t.get("height", 0.0))
        if kind == "flat":
            heights = flat_heights(nz, nx, height)
        else:
            if _num("terrain.amplitude", t["amplitude"]) < 0:
                raise ValueError(f"terrain.amplitude must be >= 0, got {shown(t['amplitude'])}")
            heights = noise_heights(
                nz,
                nx,
                cell,
                origin,
                amplitude=_num("terrain.amplitude", t["amplitude"]),
                wavelength=_positive("terrain.wavelength", t["wavelength"]),
                seed=_int("terrain.seed", t["seed"]),
                height=height,
            )
        scene = build.from_heightmap(cls, heights, cell, origin, features, **common)
    elif kind == "heightmap":
        cell = _positive("terrain.cell", t["cell"])
        path = (base_dir / _str("terrain.path", t["path"])).resolve()
        key = _str("terrain.key", t["key"]) if "key" in t else None
        holes = t.get("holes", False)
        if not isinstance(holes, bool):
            raise TypeError(f"terrain.holes must be true or false, got {holes!r}")
        arr = _load_array("terrain", path, key)
        try:
            heights = check_heights(arr, f"terrain.path {path.name}", holes=holes)
        except (TypeError, ValueError) as e:
            raise type(e)(str(e)) from None
        spec["path"] = str(path)
        scene = build.from_heightmap(cls, heights, cell, origin, features, holes=holes, **common)
    elif kind == "mesh":
        up = check_up(_str("terrain.up", t["up"])) if "up" in t else None
        path = (base_dir / _str("terrain.path", t["path"])).resolve()
        spec["path"] = str(path)
        v, f = load_mesh_file("terrain", path)
        resample = _positive("terrain.resample", t["resample"]) if "resample" in t else None
        scene = mesh_base_scene(cls, v, f, features, up=up, resample=resample,
                                where=f"terrain.path {str(path)!r}", **common)  # fmt: skip
    else:  # dem
        path = (base_dir / _str("terrain.path", t["path"])).resolve()
        spec["path"] = str(path)
        cell = _positive("terrain.cell", t["cell"]) if "cell" in t else None
        resampling = _str("terrain.resampling", t.get("resampling", "bilinear"))
        band = _int("terrain.band", t.get("band", 1), 1)
        dem = read_dem("terrain", path, cell, resampling, band)
        scene = build.from_heightmap(
            cls, dem.heights, dem.cell, dem.origin, features, holes=True, **common
        )
        georef = dem
    with building(scene):
        scene.terrain = spec
        scene.crater_cells = crater_cells
        if georef is not None:
            scene.crs, scene.transform = georef.crs, georef.transform
            scene.crs_unit_m = georef.unit_m
        objects = object_tables
        if object_file is not None:  # the file's objects first, then the [[object]] tables
            objects = scene_objects.concat(scene_objects.read_file(object_file, scene.crs),
                                           object_tables)  # fmt: skip
            scene.object_file = object_file
    return build.with_objects(scene, objects)


def _origin(where: str, v: Any) -> Any:
    """``local_origin``: "auto" or [x0, y0, z0] (checked again by Scene)."""
    if v == "auto":
        return v
    if not isinstance(v, list) or len(v) != 3:
        raise TypeError(
            f'{where} must be "auto" or a list of three numbers [x0, y0, z0], got {shown(v)}'
        )
    return [_num(f"{where}[{i}]", c) for i, c in enumerate(v)]


def _resampled(cls, v, f, cell, features, name, crater_cells, local_origin="auto"):
    """A heightfield ``cls`` scene sampled from a (world, float64) mesh by vertical rays on a
    ``cell`` grid."""
    v, f = validate_mesh(v, f)
    (x0, z0), (x1, z1) = v[:, [0, 2]].min(axis=0), v[:, [0, 2]].max(axis=0)
    nx, nz = int((x1 - x0) / cell + 1e-9) + 1, int((z1 - z0) / cell + 1e-9) + 1
    if nx < 2 or nz < 2:
        raise ValueError(f"terrain.resample: cell {cell:g} m is larger than the mesh")
    _check_grid("terrain.resample", nz, nx, "use a larger resample cell")
    xs, zs = x0 + cell * np.arange(nx), z0 + cell * np.arange(nz)
    X, Z = np.meshgrid(xs, zs)
    H = raycast_down(v, f, X, Z)
    miss = np.isnan(H)
    if miss.any():
        raise ValueError(
            f"terrain.resample: the mesh does not cover its bounding rectangle "
            f"({int(miss.sum())} of {miss.size} grid points miss); use it without resample"
        )
    return build.from_heightmap(
        cls, H, cell, (float(x0), float(z0)), features, name=name, crater_cells=crater_cells,
        local_origin=local_origin,
    )  # fmt: skip


# ----------------------------------------------------------------------------- DEM rasters

#: Metres per unit of the length units a DEM's CRS (PROJ ``units``/``vunits``) or its band
#: (GDAL's unit type) may name, lower-cased. Any other unit is refused.
LENGTH_UNITS_M = {
    "m": 1.0, "metre": 1.0, "meter": 1.0, "metres": 1.0, "meters": 1.0,
    "ft": 0.3048, "foot": 0.3048, "feet": 0.3048, "international foot": 0.3048,
    "us-ft": 1200 / 3937, "us survey foot": 1200 / 3937, "us_survey_foot": 1200 / 3937,
    "ftus": 1200 / 3937, "foot_us": 1200 / 3937,
}  # fmt: skip
#: Resampling methods that interpolate the raster at each new pixel centre (no antialiasing
#: kernel widened to the scale, GDAL's XSCALE = YSCALE = 1: bilinear is exact on a plane);
#: the others (average, min, max, med, mode, ...) aggregate the pixels a new pixel covers.
POINT_RESAMPLING = ("nearest", "bilinear", "cubic", "cubic_spline", "lanczos")
#: The CRS a raster without one is warped in (source and target alike: nothing reprojected).
NO_CRS_STAND_IN = "EPSG:3857"
#: A ``cell=`` divides a raster's extent when ``extent / cell`` is this close to an integer
#: (relative): the far edge is then misplaced by far less than a float32 height's noise.
DIVIDES_RTOL = 1e-9


@dataclasses.dataclass(frozen=True)
class DemGrid:
    """A DEM raster read as a heightfield (what :func:`read_dem` returns).

    Attributes:
        heights: (nz, nx) float64 [m], north-up (row 0 north, column 0 west), NaN at nodata.
        cell: the square cell [m] (world).
        origin: world ``(x, z)`` of ``heights[0, 0]``'s centre [m] (x = easting, z =
            -northing, in metres).
        crs: the CRS string (``"EPSG:32633"``, or WKT), or ``None``.
        transform: the north-up affine ``(a, 0, c, 0, e, f)`` of ``heights`` in the CRS's
            units (``a > 0 > e``): pixel (row r, column q) has its centre at easting
            ``c + (q + 0.5) a``, northing ``f + (r + 0.5) e``.
        unit_m: metres per CRS unit (1 for metres; 0.3048006096... for US survey feet).
        vertical_m: metres per unit of the raster's values.
    """

    heights: np.ndarray
    cell: float
    origin: tuple[float, float]
    crs: str | None
    transform: tuple[float, float, float, float, float, float]
    unit_m: float
    vertical_m: float


def read_dem(
    where: str,
    path: Path,
    cell: float | None = None,
    resampling: str = "bilinear",
    band: int = 1,
) -> DemGrid:
    """A DEM raster (GeoTIFF, ASCII grid, ... anything GDAL reads) as a heightfield, via rasterio.

    Each pixel's value is the height at its centre. World ``x`` = easting, ``z`` = -northing
    (right-handed, Y up), both in metres: a CRS in feet or US survey feet is converted, and so
    are the heights (in the unit of the band's GDAL unit type, else of the CRS's vertical
    part, else of its horizontal unit). A raster without a CRS is taken to be in metres.

    Args:
        cell: resample to square cells of this size [m] with rasterio's warp machinery
            (``rasterio.warp.reproject``) onto the exact transform that keeps the raster's
            extent: origin at its north-west corner, ``extent / cell`` cells per side. A cell
            that does not divide both sides is refused, naming the nearest cells that do.
            ``None`` keeps the raster's pixels, which must then be square.
        resampling: a ``rasterio.enums.Resampling`` name ("bilinear", "cubic", "average"...).
        band: the 1-based band holding the heights.

    Raises:
        ValueError naming the file: unreadable, truncated or corrupt; geographic, rotated or in
        a unit other than metres and feet; non-square pixels without ``cell``; a non-dividing
        cell. FileNotFoundError; ImportError without rasterio.
    """
    try:
        import rasterio
        from rasterio.enums import Resampling
    except ImportError:
        raise ImportError(
            f"{where}: reading DEM rasters needs rasterio, an optional extra: {GEO_EXTRA}"
        ) from None
    if not path.is_file():
        raise FileNotFoundError(f"{where}.path: raster file not found: {str(path)!r}")
    try:
        method = Resampling[resampling]
    except KeyError:
        names = ", ".join(m.name for m in Resampling)
        raise ValueError(f"{where}.resampling must be one of {names}; got {resampling!r}") from None
    try:
        src = rasterio.open(path)
    except Exception as e:  # rasterio raises RasterioIOError and others for bad files
        raise ValueError(f"{where}.path: cannot read {str(path)!r} as a raster: {e}") from None
    with src:
        if band > src.count:
            raise ValueError(f"{where}.band {band}: {path.name} has {src.count} band(s)")
        crs = src.crs.to_string() if src.crs else None
        unit_m, vertical_m = _dem_units(where, path, src, band)
        t = src.transform
        if t.b != 0 or t.d != 0:
            raise ValueError(
                f"{where}.path: {path.name} has a rotated or sheared transform {tuple(t)[:6]}; "
                "warp it north-up first (gdalwarp)"
            )
        px, py = abs(t.a), abs(t.e)
        west, north = min(t.c, t.c + src.width * t.a), max(t.f, t.f + src.height * t.e)
        native = cell is None or (
            math.isclose(px, py, rel_tol=1e-9) and math.isclose(cell, px * unit_m, rel_tol=1e-9)
        )
        if cell is None and not math.isclose(px, py, rel_tol=1e-9):
            raise ValueError(
                f"{where}: {path.name} has non-square pixels {px:g} x {py:g}; give cell "
                "= a square cell size to resample to"
            )
        if native:
            step, shape = px, (src.height, src.width)
        else:
            step = cell / unit_m
            shape = _dividing_shape(where, path.name, src.width * px, src.height * py, step,
                                    unit_m)  # fmt: skip
        _check_grid(f"{where}.path {path.name}", shape[0], shape[1], "pass a larger cell")
        target = rasterio.Affine(step, 0.0, west, 0.0, -step, north)
        try:
            data = _read_band(src, band, shape, target, method, native)
        except _read_errors() as e:
            raise ValueError(
                f"{where}.path: cannot read {str(path)!r}: the raster is truncated or corrupt "
                f"({_gdal_reason(e)})"
            ) from None
    heights = data * vertical_m if vertical_m != 1.0 else data
    transform = tuple(float(v) for v in tuple(target)[:6])
    cell_m = float(step * unit_m)
    # pixel centres: easting west + (q + 0.5) step, northing north - (r + 0.5) step; z = -northing
    origin = (float((west + 0.5 * step) * unit_m), float(-(north - 0.5 * step) * unit_m))
    return DemGrid(heights, cell_m, origin, crs, transform, unit_m, vertical_m)


def _read_band(src, band: int, shape, target, method, native: bool) -> np.ndarray:
    """(nz, nx) float64 heights of ``band`` on the north-up grid ``target`` of ``shape``, NaN
    where the raster has no value: the pixels as stored (flipped north-up) when ``native``,
    else resampled by ``rasterio.warp.reproject`` (:data:`POINT_RESAMPLING` at the pixel
    centres)."""
    import rasterio
    from rasterio.warp import reproject

    if native:
        data = src.read(band, masked=True)
        heights = np.asarray(np.ma.filled(data.astype(np.float64), np.nan))
        if src.transform.a < 0:
            heights = heights[:, ::-1]
        if src.transform.e > 0:
            heights = heights[::-1, :]
    else:
        heights = np.full(shape, np.nan, np.float64)
        # rasterio's warp needs a CRS: a raster without one is warped within a stand-in (the
        # same on both sides, so no reprojection: the transforms alone place the pixels)
        crs = src.crs or NO_CRS_STAND_IN
        reproject(
            source=rasterio.band(src, band), destination=heights, src_transform=src.transform,
            src_crs=crs, src_nodata=src.nodata, dst_transform=target, dst_crs=crs,
            dst_nodata=np.nan, resampling=method,
            **({"XSCALE": 1, "YSCALE": 1} if method.name in POINT_RESAMPLING else {}),
        )  # fmt: skip
    heights[~np.isfinite(heights)] = np.nan
    return np.ascontiguousarray(heights)


def _read_errors() -> tuple[type[BaseException], ...]:
    """The exceptions rasterio raises when a raster's data cannot be read (a truncated or
    corrupt file): its I/O and warp errors and GDAL's own (``CPLE_*``)."""
    from rasterio.errors import RasterioIOError, WarpOperationError

    try:
        from rasterio._err import CPLE_BaseError
    except ImportError:  # pragma: no cover (rasterio moved it)
        return RasterioIOError, WarpOperationError
    return RasterioIOError, WarpOperationError, CPLE_BaseError


def _dem_units(where: str, path: Path, src, band: int) -> tuple[float, float]:
    """(metres per horizontal CRS unit, metres per unit of the band's values) of an open
    raster; ValueError for a geographic CRS or a unit that is not a known length."""
    crs = src.crs
    if crs is None:
        horizontal, vunits = 1.0, None  # no CRS: metres (docs/scene_format.md)
    else:
        if crs.is_geographic:
            raise ValueError(
                f"{where}.path: {path.name} is in a geographic CRS ({crs.to_string()}, "
                "degrees); reproject it to a projected CRS in metres first (e.g. gdalwarp "
                "-t_srs EPSG:326NN for UTM zone NN)"
            )
        try:
            _, horizontal = crs.linear_units_factor
        except Exception:  # rasterio's CRSError: no linear unit
            raise ValueError(
                f"{where}.path: {path.name}'s CRS ({crs.to_string()}) states no linear unit; "
                "reproject it to a projected CRS in metres (gdalwarp -t_srs EPSG:...)"
            ) from None
        vunits = crs.to_dict().get("vunits")
    unit = (src.units[band - 1] or "").strip() if src.units else ""
    if unit:
        vertical = LENGTH_UNITS_M.get(unit.lower())
        if vertical is None:
            raise ValueError(
                f"{where}.band {band}: {path.name}'s heights are in {unit!r}, not a length "
                f"unit warp_terrain converts ({', '.join(sorted(LENGTH_UNITS_M))}); set the "
                "band's unit (gdal_edit.py -units m) or convert the heights"
            )
    elif vunits:
        vertical = LENGTH_UNITS_M.get(str(vunits).lower())
        if vertical is None:
            raise ValueError(
                f"{where}.path: {path.name}'s vertical CRS unit {vunits!r} is not one "
                f"warp_terrain converts ({', '.join(sorted(LENGTH_UNITS_M))})"
            )
    else:  # heights in the horizontal unit (docs/scene_format.md)
        vertical = horizontal
    return float(horizontal), float(vertical)


def _dividing_shape(
    where: str, name: str, width: float, height: float, step: float, unit_m: float
) -> tuple[int, int]:
    """``(nz, nx)`` cells of ``step`` (CRS units) covering a ``width`` x ``height`` extent
    exactly; ValueError naming the nearest cells [m] that do when ``step`` does not divide
    both sides."""
    from fractions import Fraction

    nx, nz = width / step, height / step
    if all(abs(n - round(n)) <= DIVIDES_RTOL * n and round(n) >= 1 for n in (nx, nz)):
        return round(nz), round(nx)
    m = unit_m
    head = (
        f"{where}.cell {step * m:g} m does not divide {name}'s extent {width * m:g} x "
        f"{height * m:g} m ({nx:.6g} x {nz:.6g} cells)"
    )
    ratio = Fraction(width / height).limit_denominator(10**6)
    p, q = ratio.numerator, ratio.denominator
    if not math.isclose(p / q, width / height, rel_tol=DIVIDES_RTOL):
        raise ValueError(f"{head}, and no square cell divides both sides: crop the raster")
    k = width / (p * step)  # cells = width / (p k) for whole k
    options = sorted({max(1, math.floor(k)), max(1, math.ceil(k))})
    near = " or ".join(f"{width * m / (p * j):.12g} m ({p * j} x {q * j} cells)" for j in options)
    raise ValueError(f"{head}: give a cell that does, the nearest being {near}")


def _gdal_reason(e: BaseException) -> str:
    """The innermost message of a rasterio/GDAL exception chain, on one line."""
    reason = str(e)
    seen = set()
    while e is not None and id(e) not in seen:
        seen.add(id(e))
        if str(e):
            reason = str(e)
        e = e.__cause__ or e.__context__
    return " ".join(reason.split())


# ----------------------------------------------------------------------------- save


def _value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (int, np.integer)):
        return str(int(v))
    if isinstance(v, (float, np.floating)):
        r = repr(float(v))
        return r if ("." in r or "e" in r or "n" in r) else r + ".0"
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_value(x) for x in v) + "]"
    raise TypeError(f"cannot write {v!r} to TOML")


def _table(d: dict) -> str:
    return "".join(f"{k} = {_value(v)}\n" for k, v in d.items() if v is not None)


def scene_to_toml(scene: SceneModel, path: str | os.PathLike | None = None) -> str:
    """The scene as TOML text (terrain table + features in order + every object as an
    ``[[object]]`` table, in scene order), see ``save_toml``;
    relative paths are written relative to ``path``'s folder."""
    if scene.terrain is None:
        raise ValueError(
            f"scene {scene.name!r} has no recorded base terrain (built from arrays); "
            "save a Scene.from_heightmap scene or one loaded from a file"
        )
    t = dict(scene.terrain)
    if "path" in t:
        here = Path(path).resolve().parent if path is not None else Path.cwd()
        try:
            t["path"] = Path(os.path.relpath(t["path"], here)).as_posix()
        except ValueError:  # another drive
            pass
    head: dict[str, Any] = {"name": scene.name}
    if scene.crater_cells != DEFAULT_CRATER_CELLS:
        head["crater_cells"] = scene.crater_cells
    if tuple(scene.local_origin) != _auto_origin(scene):
        head["local_origin"] = [float(c) for c in scene.local_origin]
    parts = [_table(head), "\n[terrain]\n", _table(t)]
    for f in scene.features:
        d = f.to_dict()
        parts += ["\n[[feature]]\n", _table(d)]
    for d in scene_objects.to_tables(scene.objects):  # every object, in scene order
        parts += ["\n[[object]]\n", _table(d)]
    return "".join(parts)


def _auto_origin(scene) -> tuple[float, float, float]:
    """The origin ``local_origin = "auto"`` would pick for ``scene``: from its world extent
    (what ``resolve_origin`` reads of the vertices; a scene without a mesh has one too)."""
    (x0, z0), (x1, z1) = scene.bounds
    y0 = scene.local_origin[1]
    lo, hi = scene.y_range
    return resolve_origin("auto", np.array([[x0, lo + y0, z0], [x1, hi + y0, z1]], np.float64))


def save_scene(scene: SceneModel, path: str | os.PathLike) -> None:
    """Write ``scene`` as a scene file that ``Scene.load`` turns back into this scene.

    A scene loaded from a file re-uses its ``[terrain]`` table (paths made relative to the
    new file); a ``from_heightmap`` scene writes its heights to ``<stem>.npz`` beside it.
    Scenes built ``from_arrays``/``from_mesh`` without a file have no recorded base: ValueError.
    """
    path = Path(path)
    if scene.terrain is None and scene.heightfield is not None:
        heights, cell, origin = scene.heightfield
        npz = path.with_suffix(".npz")
        np.savez(npz, heights=heights)
        table = {
            "kind": "heightmap",
            "path": str(npz.resolve()),
            "cell": float(cell),
            "origin": [float(origin[0]), float(origin[1])],
        }
        if np.isnan(heights).any():
            table["holes"] = True
        with building(scene):  # the scene now has its file's base (a second save re-uses it)
            scene.terrain = table
    path.write_text(scene_to_toml(scene, path), encoding="utf-8")


def export_mesh(scene: SceneModel, path: str | os.PathLike) -> None:
    """Write the mesh in any format trimesh writes, chosen by the extension (Y up, world
    coordinates)."""
    import trimesh
    from trimesh.exchange.export import _mesh_exporters

    mesh = trimesh.Trimesh(scene.world_vertices(), scene.faces, process=False)
    ext = os.path.splitext(os.fspath(path))[1].lower().lstrip(".")
    if not ext:
        raise ValueError(f"export path {os.fspath(path)!r} needs an extension (obj, ply, ...)")
    if ext not in _mesh_exporters:
        raise ValueError(
            f"export: unsupported mesh format {ext!r}; trimesh writes "
            f"{', '.join(sorted(_mesh_exporters))}"
        )
    mesh.export(os.fspath(path), file_type=ext)
