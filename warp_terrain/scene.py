"""The public scene, :class:`Scene`: the scene model and its entry points.

Build one from arrays (:meth:`Scene.from_arrays`, mesh used as given), from a heightfield
(:meth:`Scene.from_heightmap`: ridges laid as frusta, craters carved with local refinement), from
a base mesh (:meth:`Scene.from_mesh`: ridges only), from a ``trimesh`` mesh
(:meth:`Scene.from_trimesh`), or from a file (:meth:`Scene.load`: a TOML scene file, a mesh
file, a DEM raster, or a bundled scene name; format in ``docs/scene_format.md``).

Layout (the arrows run one way): ``scene_model.py`` holds the state, the world <-> local frame
and the checks (:class:`~warp_terrain.scene_model.SceneModel`, the class to test with
``isinstance``); ``scene_build.py`` the builders and ``scene_file.py`` the files, both above the
model; this face above all three, each of its constructors and writers the builder or I/O
function itself (they take the class to build, ``cls``). The model's names (frames, limits,
:class:`CoordinatePrecisionWarning`) are importable from here as before.
"""

from __future__ import annotations

from . import scene_build, scene_file
from .scene_model import (
    AUTO_ORIGIN_STEP,
    FLOAT32_TOLERANCE,
    MAX_LOCAL_COORDINATE,
    MAX_WORLD_COORDINATE,
    CoordinatePrecisionWarning,
    OriginSpec,
    SceneModel,
    check_coordinates,
    float32_error,
    local32,
    resolve_origin,
    shift_into,
    validate_mesh,
)

__all__ = [
    "AUTO_ORIGIN_STEP",
    "FLOAT32_TOLERANCE",
    "MAX_LOCAL_COORDINATE",
    "MAX_WORLD_COORDINATE",
    "CoordinatePrecisionWarning",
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

    from_arrays = classmethod(scene_build.from_arrays)
    from_heightmap = classmethod(scene_build.from_heightmap)
    from_mesh = classmethod(scene_build.from_mesh)
    from_trimesh = classmethod(scene_file.trimesh_scene)
    load = classmethod(scene_file.load_scene)
    to_toml = scene_file.scene_to_toml
    save_toml = scene_file.save_scene
    export = scene_file.export_mesh
