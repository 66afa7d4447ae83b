"""Per-vehicle outcomes of :func:`warp_terrain.evaluate` (SPEC §8)."""

from __future__ import annotations

import json
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .enums import Branch, Status

#: Columns of the result table (:meth:`Result.to_pandas`) after the fleet's, with their units
#: (``None``: a code or a count). Parquet files carry them as Arrow field metadata ``unit``.
RESULT_UNITS: dict[str, str | None] = {
    **dict.fromkeys(("h0", "h1", "h2", "h3", "y"), "m"),
    "pitch": "rad",
    "roll": "rad",
    **dict.fromkeys(("status", "branch", "flags", "feature", "rays"), None),
}

#: Columns whose +inf means "off" (SPEC §9 limits): written as null.
OFF_WHEN_INF = ("max_pitch_deg", "max_roll_deg")


@dataclass
class Result:
    """Outcomes for V vehicles, in the fleet's order.

    Attributes:
        heights: (V, 4) float32 corner heights h0..h3 [m] (SPEC §1 ids); the previous pose or
            NaN where ``status`` is not OK.
        y: (V,) float32 centre height (h0+h1+h2+h3)/4 [m].
        pitch: (V,) float32 [rad], nose up positive.
        roll: (V,) float32 [rad], left side up positive.
        status: (V,) int32 :class:`Status` codes.
        branch: (V,) int32 :class:`Branch` codes: which rule and case ran.
        flags: (V,) int32 :class:`Flags` bits.
        feature: (V,) int32 index of the governing feature in ``scene.features``, -1 for none.
        rays: (V,) int32 vertical rays cast for the vehicle.
        provenance: what made it (:func:`provenance`: scene name and hash, options, device,
            version), written into Parquet files.
    """

    heights: np.ndarray
    y: np.ndarray
    pitch: np.ndarray
    roll: np.ndarray
    status: np.ndarray
    branch: np.ndarray
    flags: np.ndarray
    feature: np.ndarray
    rays: np.ndarray
    provenance: dict[str, Any] = field(default_factory=dict, repr=False)

    @classmethod
    def empty(cls, n: int) -> Result:
        f = np.float32
        return cls(
            heights=np.empty((n, 4), f),
            y=np.empty(n, f),
            pitch=np.empty(n, f),
            roll=np.empty(n, f),
            status=np.empty(n, np.int32),
            branch=np.empty(n, np.int32),
            flags=np.empty(n, np.int32),
            feature=np.empty(n, np.int32),
            rays=np.empty(n, np.int32),
        )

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

        With ``fleet`` (a :class:`Fleet`), its columns come first: its pass-through columns
        (ids, labels) and the vehicle fields, a limit that is off (inf) as null (``<NA>``).
        Units: :data:`RESULT_UNITS` and ``fleet.UNITS``.
        """
        import pandas as pd

        cols = {}
        if fleet is not None:
            cols.update(fleet.to_dict())
            for k in OFF_WHEN_INF:
                cols[k] = pd.array(np.where(np.isinf(cols[k]), np.nan, cols[k]), dtype="Float32")
        for k in range(4):
            cols[f"h{k}"] = self.heights[:, k]
        cols.update(y=self.y, pitch=self.pitch, roll=self.roll)
        cols["status"] = pd.Categorical.from_codes(self.status, [s.name for s in Status])
        cols["branch"] = pd.Categorical.from_codes(self.branch, [b.name for b in Branch])
        cols.update(flags=self.flags, feature=self.feature, rays=self.rays)
        return pd.DataFrame(cols)

    def to_parquet(self, path: str | Path, fleet=None, **metadata: Any) -> Path:
        """Write the table (see :meth:`to_pandas`) as Parquet, with units in the Arrow field
        metadata and :attr:`provenance` (plus ``metadata``, e.g. ``seed=``) in the schema
        metadata (:func:`write_parquet`); returns the path."""
        from .fleet import UNITS

        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        units = {**UNITS, **RESULT_UNITS}
        write_parquet(self.to_pandas(fleet), path, units, {**self.provenance, **metadata})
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


def scene_sha256(scene) -> str:
    """SHA-256 of a scene's content (mesh, features, crater refinement), hex; made once per
    scene object."""
    key = ("sha256",)
    if key not in scene._device_cache:
        from .distributed import _scene_digest  # the digest sweep checkpoints are keyed by

        scene._device_cache[key] = _scene_digest(scene)
    return scene._device_cache[key]


def provenance(scene, device, options: Mapping[str, Any], **more: Any) -> dict[str, Any]:
    """What made a result: ``scene`` (name), ``scene_sha256`` (:func:`scene_sha256`),
    ``options``, ``device``, ``version`` (warp_terrain's), ``warp_version`` and ``more``
    (e.g. ``seed``)."""
    import warp as wp

    from . import __version__

    return {
        "scene": scene.name,
        "scene_sha256": scene_sha256(scene),
        "options": dict(options),
        "device": str(device),
        "version": __version__,
        "warp_version": wp.__version__,
        **more,
    }


def write_parquet(
    df, path: str | Path, units: Mapping[str, str | None], metadata: Mapping[str, Any]
) -> None:
    """Write DataFrame ``df`` to Parquet: ``units[column]`` as each Arrow field's ``unit``
    metadata, and each ``metadata`` item as schema metadata ``warp_terrain.<key>`` = its JSON
    (inf and NaN, e.g. a limit that is off, as null)."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    table = pa.Table.from_pandas(df, preserve_index=False)
    fields = [
        f.with_metadata({b"unit": units[f.name].encode()}) if units.get(f.name) else f
        for f in table.schema
    ]
    meta = dict(table.schema.metadata or {})
    for k, v in metadata.items():
        meta[f"warp_terrain.{k}".encode()] = json.dumps(_json_safe(v), allow_nan=False).encode()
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
