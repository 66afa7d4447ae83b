"""The scene package; its face is the public :class:`Scene`: the scene model and its entry points.

Build one from arrays (:meth:`Scene.from_arrays`, mesh used as given), from a heightfield
(:meth:`Scene.from_heightmap`: ridges laid as frusta, craters carved with local refinement), from
a base mesh (:meth:`Scene.from_mesh`: ridges only), from a ``trimesh`` mesh
(:meth:`Scene.from_trimesh`), or from a file (:meth:`Scene.load`: a TOML scene file, a mesh
file, a DEM raster, or a bundled scene name; format in ``docs/scene_format.md``).

Layout (the arrows run one way, tests/test_layout.py):

* bottom: ``frame.py`` (the world <-> local float64 -> float32 rules), ``limits.py`` (sizes),
  ``grid.py`` (height-grid geometry), the feature kinds ``feature_ridge.py`` /
  ``feature_crater.py`` (record, file form, kernel packing, mesh share; each paired with
  ``kernels/ridge.py`` / ``kernels/crater.py``) and their one table ``kinds.py``
  (:data:`~warp_terrain.scene.kinds.FEATURE_KINDS`), the surface kinds ``surface_mesh.py`` /
  ``surface_grid.py`` (bounds, digest, description, the host -> device step);
* ``model.py``: :class:`~warp_terrain.scene.model.SceneModel` (the class to test with
  ``isinstance``), the state and checks, :data:`~warp_terrain.scene.model.SURFACE_KINDS`;
* above the model: ``build.py`` (the builders), ``io.py`` (scene files, DEMs, mesh files),
  ``bundled.py`` (made-up grounds and the bundled scenes' feature scatterer);
* this face: each of :class:`Scene`'s constructors and writers is the builder or I/O
  function itself (they take the class to build, ``cls``).

The frame's names (limits, :class:`CoordinatePrecisionWarning`) are importable from here as
before.
"""

from __future__ import annotations

from . import build, io
from .frame import (
    AUTO_ORIGIN_STEP,
    FLOAT32_TOLERANCE,
    MAX_LOCAL_COORDINATE,
    MAX_WORLD_COORDINATE,
    CoordinatePrecisionWarning,
    Frame,
    OriginSpec,
    check_coordinates,
    float32_error,
    local32,
    resolve_origin,
    shift_into,
)
from .model import SceneModel
from .surface_mesh import validate_mesh

__all__ = [
    "AUTO_ORIGIN_STEP",
    "FLOAT32_TOLERANCE",
    "MAX_LOCAL_COORDINATE",
    "MAX_WORLD_COORDINATE",
    "CoordinatePrecisionWarning",
    "Frame",
    "OriginSpec",
    "Scene",
    "SceneModel",
    "check_coordinates",
    "float32_error",
    "local32",
    "resolve_origin",
    "shift_into",
    "validate_mesh",
]


class Scene(SceneModel):
    # the model's docstring and constructor, with the builders and files as entry points
    __doc__ = SceneModel.__doc__

    from_arrays = classmethod(build.from_arrays)
    from_heightmap = classmethod(build.from_heightmap)
    from_mesh = classmethod(build.from_mesh)
    from_trimesh = classmethod(io.trimesh_scene)
    load = classmethod(io.load_scene)
    to_toml = io.scene_to_toml
    save_toml = io.save_scene
    export = io.export_mesh
