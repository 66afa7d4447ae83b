"""Per-vehicle outcomes of :func:`warp_terrain.evaluate` (SPEC §8)."""

from __future__ import annotations

import hashlib
import json
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, ClassVar

import numpy as np
import warp as wp

from ._version import __version__
from .enums import Branch, Status
from .fleet import UNITS, Fleet
from .gis import (
    GEOMETRY_COLUMN,
    GIS_UNITS,
    Geometry,
    check_free,
    crs_of,
    crs_unit_of,
    geo_metadata,
    gis_columns,
    gis_units,
)
from .kernels.evaluate import Outputs
from .outputs import OUTPUT_FIELDS, OUTPUTS, RESULT_UNITS, Output  # noqa: F401 (re-exported)
from .scene import objects as scene_objects
from .vehicle import FIELDS, OFF_FIELDS


def _output_fields(array_type: str, describe: bool):
    """Class decorator (under ``@dataclass``): one field per :data:`OUTPUTS` entry, first, of
    type ``array_type``; with ``describe``, ``{outputs}`` in the docstring lists them."""

    def decorate(cls):
        own = dict(cls.__dict__.get("__annotations__", {}))
        cls.__annotations__ = {**dict.fromkeys(OUTPUT_FIELDS, array_type), **own}
        if describe and cls.__doc__:
            lines = "\n".join(f"        {o.name}: {o.describe()}" for o in OUTPUTS)
            cls.__doc__ = cls.__doc__.replace("{outputs}", lines.lstrip())
        return cls

    return decorate


@dataclass
@_output_fields("np.ndarray", describe=True)
class Result:
    """Outcomes for V vehicles, in the fleet's order; one NumPy array per output.

    Attributes:
        {outputs}
        provenance: what made it (:func:`provenance`: scene name and hash, options, device,
            version), written into Parquet files.
    """

    provenance: dict[str, Any] = field(default_factory=dict, repr=False)

    @classmethod
    def empty(cls, n: int) -> Result:
        return cls(**{o.name: np.empty((n, *o.shape), o.dtype) for o in OUTPUTS})

    def __len__(self) -> int:
        return len(self.y)

    def __repr__(self) -> str:
        counts = ", ".join(f"{k} {v:,}" for k, v in self.counts()["status"].items())
        return f"Result({len(self):,} vehicles: {counts})"

    @property
    def legal(self) -> np.ndarray:
        """(V,) bool: status OK."""
        return self.status == Status.OK

    def to_pandas(self, fleet=None):
        """A DataFrame with one row per vehicle; ``status``/``branch`` as category names.

        With ``fleet`` (a :class:`Fleet`, or what :meth:`Fleet.from_any` takes) of this
        result's length (ValueError naming both otherwise), its columns come first: its
        pass-through columns (ids, labels) and the vehicle fields, a limit that is off (inf)
        as null (``<NA>``).
        On a georeferenced scene (:attr:`provenance` ``crs``) the table with a fleet ends
        with ``easting``, ``northing`` [m] and ``azimuth_deg`` [deg clockwise from north]
        (:mod:`warp_terrain.gis`), kept beside ``cx``, ``cz`` and ``heading_deg``.
        Units: :data:`RESULT_UNITS`, ``fleet.UNITS`` and ``gis.GIS_UNITS``.
        """
        import pandas as pd

        cols = {}
        if fleet is not None:
            fleet = Fleet.from_any(fleet)
            if len(fleet) != len(self):
                raise ValueError(
                    f"fleet has {len(fleet):,} vehicles, this result {len(self):,}: pass the "
                    "fleet the result was evaluated for"
                )
            cols.update(fleet.to_dict())
            for k in OFF_FIELDS:  # a field that is off (a limit: inf) as null (vehicle.py)
                off = FIELDS[k].is_off(cols[k])
                cols[k] = pd.array(np.where(off, np.nan, cols[k]), dtype="Float32")
        for o in OUTPUTS:
            a = getattr(self, o.name)
            if o.codes is not None:
                cols[o.name] = pd.Categorical.from_codes(a, [c.name for c in o.codes])
            elif o.shape:
                cols.update({c: a[:, k] for k, c in enumerate(o.table_columns)})
            else:
                cols[o.name] = a
        if fleet is not None and crs_of(self) is not None:
            check_free(cols, (*GIS_UNITS, GEOMETRY_COLUMN), "result table")
            unit = crs_unit_of(self)
            cols.update(gis_columns("", cols["cx"], cols["cz"], cols["heading_deg"], unit))
        return pd.DataFrame(cols)

    def to_parquet(self, path: str | Path, fleet=None, **metadata: Any) -> Path:
        """Write the table (see :meth:`to_pandas`) as Parquet, with units in the Arrow field
        metadata and :attr:`provenance` (plus ``metadata``, e.g. ``seed=``) in the schema
        metadata (:func:`write_parquet`); returns the path. On a georeferenced scene, with a
        fleet, the file is GeoParquet: a ``geometry`` column of the vehicles' centres as
        points (easting, northing) in the scene's CRS."""
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        units = {**UNITS, **RESULT_UNITS, **gis_units(crs_unit_of(self))}
        df = self.to_pandas(fleet)
        crs = crs_of(self)
        geometry = None
        if fleet is not None and crs is not None:
            geometry = Geometry.points(crs, df["easting"].to_numpy(), df["northing"].to_numpy())
        write_parquet(df, path, units, {**self.provenance, **metadata}, geometry)
        return path

    def to_csv(self, path: str | Path, fleet=None) -> Path:
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        self.to_pandas(fleet).to_csv(path, index=False)
        return path

    def counts(self) -> dict[str, dict[str, int]]:
        """How many vehicles ended in each status and ran each branch."""
        return {
            "status": {s.name: int((self.status == s).sum()) for s in Status},
            "branch": {b.name: int((self.branch == b).sum()) for b in Branch},
        }


@dataclass(repr=False)
@_output_fields("wp.array", describe=False)
class DeviceResult:
    """Device output arrays of one launch, each of length n, one per :data:`OUTPUTS` entry
    (see :class:`Result`), of :attr:`DTYPES` (``heights``: vec4)."""

    #: dtype of each array: the kernels' ``Outputs``.
    DTYPES: ClassVar[dict[str, Any]] = {o.name: o.warp_dtype for o in OUTPUTS}

    @classmethod
    def allocate(cls, n: int, device) -> DeviceResult:
        return cls(**{k: wp.empty(n, dtype=t, device=device) for k, t in cls.DTYPES.items()})

    @classmethod
    def wrap(cls, result: Result, start: int, stop: int, device) -> DeviceResult:
        """Zero-copy CPU ``wp.array`` views of ``result``'s rows [start, stop)."""
        return cls(**{
            k: wp.array(getattr(result, k)[start:stop], dtype=t, device=device, copy=False)
            for k, t in cls.DTYPES.items()
        })  # fmt: skip

    def check(self, n: int, device) -> None:
        """Raise ``ValueError`` naming the first array that is not (n,) of its dtype on
        ``device`` (a longer one would be read and written past the fleet's end)."""
        for k, t in self.DTYPES.items():
            a = getattr(self, k)
            if not isinstance(a, wp.array) or a.shape != (n,) or a.dtype != t or a.device != device:
                got = (
                    f"shape {a.shape} {wp.types.type_repr(a.dtype)} on {a.device}"
                    if isinstance(a, wp.array)
                    else type(a).__name__
                )
                raise ValueError(
                    f"out.{k} must be a ({n},) {wp.types.type_repr(t)} array on {device} "
                    f"(the fleet's length and device), got {got}"
                )

    def __len__(self) -> int:
        return self.y.shape[0]

    def __repr__(self) -> str:
        return f"DeviceResult({len(self):,} vehicles on {self.y.device})"

    def view(self, start: int, stop: int) -> DeviceResult:
        return DeviceResult(**{k: getattr(self, k)[start:stop] for k in OUTPUT_FIELDS})

    def copy_to(self, other: DeviceResult) -> None:
        """Copy every array into ``other``'s (same lengths; any devices)."""
        for k in OUTPUT_FIELDS:
            wp.copy(getattr(other, k), getattr(self, k))

    def kernel_outputs(self):
        """The same arrays as the kernels' ``Outputs`` struct."""
        outputs = Outputs()
        for k in OUTPUT_FIELDS:
            setattr(outputs, k, getattr(self, k))
        return outputs


def scene_sha256(scene) -> str:
    """SHA-256 of a scene's content (mesh, features, crater refinement), hex; made once per
    scene object."""
    key = ("sha256",)
    if key not in scene._device_cache:  # also the key of sweep checkpoints (distributed.py)
        scene._device_cache[key] = _scene_digest(scene)
    return scene._device_cache[key]


def _scene_digest(scene) -> str:
    """SHA-256 of what a scene's tables read: its mesh (or, for a scene without one, its
    height grid), features, crater refinement, local origin and objects."""
    h = hashlib.sha256()
    scene.update_digest(h)  # the surface kind's part
    h.update(repr(scene.features).encode())
    h.update(str(getattr(scene, "crater_cells", "")).encode())
    h.update(repr(tuple(scene.local_origin)).encode())
    if len(scene.objects):  # a scene without objects keeps the digest it had before #24
        scene_objects.update_digest(h, scene.objects)
    return h.hexdigest()


def provenance(scene, device, options: Mapping[str, Any], **more: Any) -> dict[str, Any]:
    """What made a result: ``scene`` (name), ``scene_sha256`` (:func:`scene_sha256`),
    ``options``, ``device``, ``version`` (warp_terrain's), ``warp_version``, ``crs`` (the
    scene's, only for a georeferenced scene: the tables' easting/northing and GeoParquet read
    it) and ``more`` (e.g. ``seed``)."""
    return {
        "scene": scene.name,
        "scene_sha256": scene_sha256(scene),
        "options": dict(options),
        "device": str(device),
        "version": __version__,
        "warp_version": wp.__version__,
        **({"crs": scene.crs} if getattr(scene, "crs", None) is not None else {}),
        **({"crs_unit_m": scene.crs_unit_m} if getattr(scene, "crs_unit_m", 1.0) != 1.0 else {}),
        **({"objects": scene_objects.counts(scene.objects)} if len(scene.objects) else {}),
        **more,
    }


def write_parquet(
    df,
    path: str | Path,
    units: Mapping[str, str | None],
    metadata: Mapping[str, Any],
    geometry=None,
) -> None:
    """Write DataFrame ``df`` to Parquet: ``units[column]`` as each Arrow field's ``unit``
    metadata, and each ``metadata`` item as schema metadata ``warp_terrain.<key>`` = its JSON
    (inf and NaN, e.g. a limit that is off, as null). With ``geometry`` (a
    :class:`warp_terrain.gis.Geometry`, one per row, or a dict of them by column name, the
    primary one ``"geometry"``) the file is GeoParquet: those columns last and the ``geo``
    file metadata."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    table = pa.Table.from_pandas(df, preserve_index=False)
    if geometry is not None and not isinstance(geometry, Mapping):
        geometry = {GEOMETRY_COLUMN: geometry}
    for name, g in (geometry or {}).items():
        table = table.append_column(name, g.wkb)
    fields = [
        f.with_metadata({b"unit": units[f.name].encode()}) if units.get(f.name) else f
        for f in table.schema
    ]
    meta = dict(table.schema.metadata or {})
    for k, v in metadata.items():
        meta[f"warp_terrain.{k}".encode()] = json.dumps(_json_safe(v), allow_nan=False).encode()
    if geometry is not None:
        meta[b"geo"] = geo_metadata(geometry)
    schema = pa.schema(fields, metadata=meta)
    pq.write_table(pa.Table.from_arrays(table.columns, schema=schema), str(path))


def _json_safe(v: Any) -> Any:
    """``v`` with NumPy scalars as Python numbers and inf/NaN as ``None``."""
    if isinstance(v, Mapping):
        return {str(k): _json_safe(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_json_safe(x) for x in v]
    if isinstance(v, np.generic):
        v = v.item()
    if isinstance(v, float) and not math.isfinite(v):
        return None
    return v
