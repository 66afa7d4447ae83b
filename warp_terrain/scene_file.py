"""TOML scene files: load, validate, save (format: ``docs/scene_format.md``).

A scene file has a ``[terrain]`` table (the base ground: ``flat``, ``noise``, ``heightmap`` or
``mesh``) and a ``[[feature]]`` array whose order is the governing order (SPEC §7). Bundled
scenes live in ``warp_terrain.scenes`` and are loaded by name.
"""

from __future__ import annotations

import dataclasses
import importlib.resources
import json
import math
import os
import sys
from pathlib import Path
from typing import Any

import numpy as np

from . import terrain
from .features import Crater, Ridge, feature_from_dict

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

TOP_KEYS = {"name", "description", "crater_cells", "terrain", "feature"}
TERRAIN_KEYS = {
    "flat": ({"kind", "size", "cell"}, {"origin", "height"}),
    "noise": ({"kind", "size", "cell", "amplitude", "wavelength", "seed"}, {"origin", "height"}),
    "heightmap": ({"kind", "path", "cell"}, {"origin", "key"}),
    "mesh": ({"kind", "path"}, {"up", "resample"}),
}
MAX_GRID_VERTICES = 40_000_000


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
        raise TypeError(f"{where} must be a number, got {v!r}")
    if not math.isfinite(float(v)):
        raise ValueError(f"{where} must be finite, got {v!r}")
    return float(v)


def _positive(where: str, v: Any) -> float:
    x = _num(where, v)
    if x <= 0:
        raise ValueError(f"{where} must be > 0, got {v!r}")
    return x


def _pair(where: str, v: Any, positive: bool = False) -> tuple[float, float]:
    if not isinstance(v, list) or len(v) != 2:
        raise TypeError(f"{where} must be a list of two numbers [x, z], got {v!r}")
    f = _positive if positive else _num
    return f(f"{where}[0]", v[0]), f(f"{where}[1]", v[1])


def _str(where: str, v: Any) -> str:
    if not isinstance(v, str):
        raise TypeError(f"{where} must be a string, got {v!r}")
    return v


def _int(where: str, v: Any, lo: int = 0) -> int:
    if isinstance(v, bool) or not isinstance(v, int):
        raise TypeError(f"{where} must be an integer, got {v!r}")
    if v < lo:
        raise ValueError(f"{where} must be >= {lo}, got {v!r}")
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
    if n[0] * n[1] > MAX_GRID_VERTICES:
        raise ValueError(
            f"{where}: a {n[0]} x {n[1]} grid is too large (> {MAX_GRID_VERTICES} vertices)"
        )
    return n[1], n[0]  # (nz, nx)


# ----------------------------------------------------------------------------- load


def parse_toml(text: str, source: str = "<string>") -> dict:
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise ValueError(f"{source}: malformed TOML: {e}") from None


def load_scene(path_or_name: str | os.PathLike):
    """A :class:`Scene` from a TOML scene file path or a bundled scene name."""
    path = resolve(path_or_name)
    try:
        text = path.read_text(encoding="utf-8")
    except UnicodeDecodeError as e:
        raise ValueError(f"{path}: not UTF-8 text: {e}") from None
    return scene_from_dict(
        parse_toml(text, str(path)), base_dir=path.parent, default_name=path.stem
    )


def parse_features(items: Any) -> list:
    """``[[feature]]`` tables -> Ridge/Crater list in file order."""
    if not isinstance(items, list):
        raise TypeError(f"feature must be an array of tables ([[feature]]), got {items!r}")
    out = []
    for i, d in enumerate(items):
        where = f"feature[{i}]"
        if not isinstance(d, dict):
            raise TypeError(f"{where} must be a table, got {d!r}")
        if "kind" not in d:
            raise ValueError(f'{where}: missing key \'kind\' ("ridge" or "crater")')
        kind = d["kind"]
        cls = {"ridge": Ridge, "crater": Crater}.get(kind)
        if cls is None:
            raise ValueError(f'{where}.kind must be "ridge" or "crater", got {kind!r}')
        fields = {f.name: f for f in dataclasses.fields(cls)}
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
        data = np.load(path, allow_pickle=False)
    except Exception as e:  # numpy raises several kinds for bad files
        raise ValueError(f"{where}.path: cannot read {str(path)!r} as .npy/.npz: {e}") from None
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
            return data[key]
    if key is not None:
        raise ValueError(f"{where}.key: only for .npz files, {path.name} is a single array")
    return data


def load_mesh_file(where: str, path: Path, up: str = "y") -> tuple[np.ndarray, np.ndarray]:
    """(vertices float64 (N, 3) Y up, faces int64 (M, 3)) of a file trimesh reads."""
    import trimesh

    if not path.is_file():
        raise FileNotFoundError(f"{where}.path: mesh file not found: {str(path)!r}")
    try:
        mesh = trimesh.load(str(path), force="mesh", process=False)
    except Exception as e:  # trimesh raises many kinds for bad files
        raise ValueError(f"{where}.path: cannot read {str(path)!r} as a mesh: {e}") from None
    if not isinstance(mesh, trimesh.Trimesh) or len(mesh.faces) == 0:
        raise ValueError(f"{where}.path: {str(path)!r} holds no triangles")
    v = np.asarray(mesh.vertices, np.float64)
    if up == "z":  # Z-up right-handed -> Y-up right-handed: (x, y, z) -> (x, z, -y)
        v = np.stack([v[:, 0], v[:, 2], -v[:, 1]], axis=1)
    return v, np.asarray(mesh.faces, np.int64)


def scene_from_dict(doc: dict, base_dir: Path | str = ".", default_name: str = "scene"):
    """A :class:`Scene` from a parsed scene document (see ``docs/scene_format.md``)."""
    from .scene import Scene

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
    crater_cells = _int("crater_cells", doc.get("crater_cells", terrain.DEFAULT_CRATER_CELLS), 1)
    features = parse_features(doc.get("feature", []))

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

    if kind in ("flat", "noise"):
        size = _pair("terrain.size", t["size"], positive=True)
        cell = _positive("terrain.cell", t["cell"])
        nz, nx = _grid_shape("terrain", size, cell)
        height = _num("terrain.height", t.get("height", 0.0))
        if kind == "flat":
            heights = terrain.flat_heights(nz, nx, height)
        else:
            if _num("terrain.amplitude", t["amplitude"]) < 0:
                raise ValueError(f"terrain.amplitude must be >= 0, got {t['amplitude']!r}")
            heights = terrain.noise_heights(
                nz,
                nx,
                cell,
                origin,
                amplitude=_num("terrain.amplitude", t["amplitude"]),
                wavelength=_positive("terrain.wavelength", t["wavelength"]),
                seed=_int("terrain.seed", t["seed"]),
                height=height,
            )
        scene = Scene.from_heightmap(
            heights, cell, origin, features, name=name, crater_cells=crater_cells
        )
    elif kind == "heightmap":
        cell = _positive("terrain.cell", t["cell"])
        path = (base_dir / _str("terrain.path", t["path"])).resolve()
        key = _str("terrain.key", t["key"]) if "key" in t else None
        arr = _load_array("terrain", path, key)
        try:
            heights = terrain.check_heights(arr, f"terrain.path {path.name}")
        except (TypeError, ValueError) as e:
            raise type(e)(str(e)) from None
        spec["path"] = str(path)
        scene = Scene.from_heightmap(
            heights, cell, origin, features, name=name, crater_cells=crater_cells
        )
    else:  # mesh
        up = _str("terrain.up", t.get("up", "y"))
        if up not in ("y", "z"):
            raise ValueError(f'terrain.up must be "y" or "z", got {up!r}')
        path = (base_dir / _str("terrain.path", t["path"])).resolve()
        spec["path"] = str(path)
        v, f = load_mesh_file("terrain", path, up)
        if "resample" in t:
            cell = _positive("terrain.resample", t["resample"])
            scene = _resampled(v, f, cell, features, name, crater_cells)
        else:
            scene = Scene.from_mesh(v, f, features, name=name)
    scene.terrain = spec
    scene.crater_cells = crater_cells
    return scene


def _resampled(v, f, cell, features, name, crater_cells):
    """A heightfield scene sampled from a mesh by vertical rays on a ``cell`` grid."""
    from .scene import Scene

    base = Scene(v, f, name=name)  # validates the mesh
    (x0, z0), (x1, z1) = base.bounds
    nx, nz = int((x1 - x0) / cell + 1e-9) + 1, int((z1 - z0) / cell + 1e-9) + 1
    if nx < 2 or nz < 2:
        raise ValueError(f"terrain.resample: cell {cell:g} m is larger than the mesh")
    if nx * nz > MAX_GRID_VERTICES:
        raise ValueError(f"terrain.resample: a {nx} x {nz} grid is too large")
    xs, zs = x0 + cell * np.arange(nx), z0 + cell * np.arange(nz)
    X, Z = np.meshgrid(xs, zs)
    H = terrain.raycast_down(base.vertices, base.faces, X, Z)
    miss = np.isnan(H)
    if miss.any():
        raise ValueError(
            f"terrain.resample: the mesh does not cover its bounding rectangle "
            f"({int(miss.sum())} of {miss.size} grid points miss); use it without resample"
        )
    return Scene.from_heightmap(H, cell, (x0, z0), features, name=name, crater_cells=crater_cells)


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


def scene_to_toml(scene, path: str | os.PathLike | None = None) -> str:
    """TOML text for ``scene``; relative paths are written relative to ``path``'s folder."""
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
    head = {"name": scene.name}
    if scene.crater_cells != terrain.DEFAULT_CRATER_CELLS:
        head["crater_cells"] = scene.crater_cells
    parts = [_table(head), "\n[terrain]\n", _table(t)]
    for f in scene.features:
        d = f.to_dict()
        parts += ["\n[[feature]]\n", _table(d)]
    return "".join(parts)


def save_scene(scene, path: str | os.PathLike) -> None:
    """Write ``scene`` as a scene file (heights of an unrecorded heightfield go to ``.npz``)."""
    path = Path(path)
    if scene.terrain is None and scene.heightfield is not None:
        heights, cell, origin = scene.heightfield
        npz = path.with_suffix(".npz")
        np.savez(npz, heights=heights)
        scene.terrain = {
            "kind": "heightmap",
            "path": str(npz.resolve()),
            "cell": float(cell),
            "origin": [float(origin[0]), float(origin[1])],
        }
    path.write_text(scene_to_toml(scene, path), encoding="utf-8")
