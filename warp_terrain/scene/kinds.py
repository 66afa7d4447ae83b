"""The one table of feature kinds on the host, and what every feature goes through by it.

:data:`FEATURE_KINDS` maps a kind's name (a scene file's ``kind = "..."``) to its entry (the
``*Kind`` class of its ``feature_*.py`` module: record, kernel code, packing, mesh share, frame
shift, base resolution, height checks). The file reader, the builders, the device packing,
``describe`` and the plots find a kind here; adding a kind is its module plus one line below
(and its kernel module, ``kernels/``; see docs/notes.md "The scene model and kinds").
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Callable, Sequence

import numpy as np

from ..checks import record_from_table, shown
from ..kernels.features import FeatureParams
from .feature_crater import Crater, CraterKind
from .feature_culvert import Culvert, CulvertKind
from .feature_ridge import Ridge, RidgeKind

#: Every feature kind, by the name its records carry (``record.kind``) and files spell.
FEATURE_KINDS = {k.name: k for k in (RidgeKind, CraterKind, CulvertKind)}
#: The feature records (for ``isinstance``).
RECORDS = tuple(k.record for k in FEATURE_KINDS.values())

Feature = Ridge | Crater | Culvert

_NAMES = " or ".join(repr(n) for n in FEATURE_KINDS)


def kind_of(f: Feature):
    """The :data:`FEATURE_KINDS` entry of feature record ``f``."""
    return FEATURE_KINDS[f.kind]


def feature_from_dict(d: dict) -> Feature:
    """Build a feature from a mapping with a ``kind`` key (a name of :data:`FEATURE_KINDS`)."""
    d = dict(d)
    kind = d.pop("kind", None)
    entry = FEATURE_KINDS.get(kind) if isinstance(kind, str) else None
    if entry is None:
        raise ValueError(f"feature kind must be {_NAMES}, got {shown(kind)}")
    cls = entry.record
    return record_from_table(cls, kind, d)


def as_features(features: Sequence[Feature]) -> list[Feature]:
    """``features`` as a list of feature records, else TypeError naming the first stray."""
    if isinstance(features, (*RECORDS, str, bytes, dict)):
        raise TypeError(
            f"features must be a sequence of Ridge/Crater/Culvert, got {type(features).__name__}"
        )
    out = list(features)
    for i, f in enumerate(out):
        if not isinstance(f, RECORDS):
            raise TypeError(
                f"features[{i}] must be a Ridge, Crater or Culvert, got {type(f).__name__}"
            )
    return out


def to_local(features: Sequence[Feature], origin: tuple[float, float, float]) -> list[Feature]:
    """``features`` in the local frame of world ``origin`` (what the device tables hold)."""
    if not any(origin):
        return list(features)
    return [kind_of(f).to_local(f, origin) for f in features]


def resolve(features: Sequence[Feature], ground: Callable) -> list[Feature]:
    """Features with what they take from the base resolved (a ridge's ``y_base=None`` becomes
    ``ground(cx, cz)``, the base's height at its centre)."""
    return [kind_of(f).resolve(f, ground) for f in features]


def append_solids(vertices: np.ndarray, faces: np.ndarray, features) -> tuple:
    """Append every feature's closed solid (a ridge's frustum; ``y_base`` resolved) to a float64
    mesh: ``(vertices (N, 3) float64, faces (M, 3) int64)``."""
    vs, fs, n = [vertices], [faces], len(vertices)
    for f in features:
        solid = kind_of(f).solid(f)
        if solid is not None:
            v, t = solid
            vs.append(v)
            fs.append(t + n)
            n += len(v)
    return np.concatenate(vs), np.concatenate(fs)


def solid_vertex_count(features) -> int:
    """Vertices :func:`append_solids` adds (8 a ridge, 16 a culvert), from the records alone."""
    return sum(kind_of(f).solid_vertices for f in features)


def pack(features: Sequence[Feature]) -> list:
    """The kernels' ``FeatureParams`` of local-frame ``features``, in governing order."""
    out = []
    for k, f in enumerate(features):
        p = FeatureParams()
        p.cx, p.cz = float(f.cx), float(f.cz)
        entry = kind_of(f)
        p.kind = int(entry.code)
        entry.pack(k, f, p)
        out.append(p)
    return out


def check_feature_heights(
    features: Sequence[Feature], bounds, ground_range: tuple[float, float]
) -> None:
    """ValueError when a feature's heights are absurd against the scene's extent.

    With ``E`` the larger side of ``bounds`` and ``[g0, g1]`` the base ground's height range
    (``ground_range``): a ridge's ``height``, a crater's ``depth`` and ``rim_height`` must be
    <= E, and an explicit ridge ``y_base`` must keep the frustum within ``[g0 - E, g1 + E]``.
    (A ridge 1e20 m high would put every ray's origin so high that float32 loses the ground.)
    """
    (x0, z0), (x1, z1) = bounds
    extent = max(x1 - x0, z1 - z0)
    for i, f in enumerate(features):
        where = f"features[{i}] ({f.kind} at cx={f.cx:g}, cz={f.cz:g})"
        entry = kind_of(f)
        for name in entry.height_fields:
            h = getattr(f, name)
            if h > extent:
                raise ValueError(
                    f"{where}: {name} {h:g} m is more than the scene's extent ({extent:g} m, "
                    f"the larger side of its bounds); feature heights must be <= {extent:g} m"
                )
        entry.check_heights(where, f, extent, ground_range)


def check_inside(features: Sequence[Feature], bounds, tol: float = 1e-9) -> None:
    """ValueError unless every feature's footprint lies inside ``bounds`` ((x0, z0), (x1, z1))."""
    (x0, z0), (x1, z1) = bounds
    for i, f in enumerate(features):
        a = f.footprint_aabb()
        if a[0] < x0 - tol or a[1] < z0 - tol or a[2] > x1 + tol or a[3] > z1 + tol:
            raise ValueError(
                f"features[{i}] ({f.kind} at cx={f.cx:g}, cz={f.cz:g}): footprint "
                f"x [{a[0]:g}, {a[2]:g}] z [{a[1]:g}, {a[3]:g}] is not inside the terrain "
                f"bounds x [{x0:g}, {x1:g}] z [{z0:g}, {z1:g}]"
            )


class FeatureOverlapWarning(UserWarning):
    """A ridge's footprint overlaps a crater's disc (SPEC §6 allows it; see :func:`warn_overlaps`)."""


def warn_overlaps(features: Sequence[Feature], where: str = "scene") -> None:
    """FeatureOverlapWarning naming the ridges whose footprint overlaps a crater's disc: SPEC §6
    fills a crater's bowl back, under whatever the ray hits, for every vehicle the crater does
    not govern, so a ridge laid over the disc is lifted with it there ("scenes should not
    overlap the two")."""
    ridges = [(i, f) for i, f in enumerate(features) if isinstance(f, Ridge)]
    craters = [(j, f) for j, f in enumerate(features) if isinstance(f, Crater)]
    if not ridges or not craters:
        return
    c = np.array([[f.cx, f.cz, f.radius] for _, f in craters], np.float64)
    pairs = []
    for i, r in ridges:
        yaw = math.radians(r.yaw_deg)
        dx, dz = c[:, 0] - r.cx, c[:, 1] - r.cz
        xl = dx * math.cos(yaw) + dz * math.sin(yaw)
        zl = -dx * math.sin(yaw) + dz * math.cos(yaw)
        hx, hz = r.top_length / 2 + r.end_run, r.top_width / 2 + r.side_run
        gap2 = np.maximum(np.abs(xl) - hx, 0) ** 2 + np.maximum(np.abs(zl) - hz, 0) ** 2
        pairs += [(i, craters[k][0]) for k in np.flatnonzero(gap2 < c[:, 2] ** 2)]
    if pairs:
        shown = ", ".join(f"features[{i}] over features[{j}]" for i, j in pairs[:5])
        more = f" and {len(pairs) - 5} more" if len(pairs) > 5 else ""
        warnings.warn(
            f"{where}: {len(pairs)} ridge footprint(s) overlap a crater's disc ({shown}{more}): "
            "for the vehicles a crater does not govern, SPEC §6 fills its bowl back under the "
            "ridge too, lifting the ridge there; move them apart unless that is meant",
            FeatureOverlapWarning,
            stacklevel=4,
        )
