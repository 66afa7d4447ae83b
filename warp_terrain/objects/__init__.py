"""Objects of SPEC §12: obstacles and trees, their files, and their device tables.

* :mod:`.records`: :class:`Obstacle`, :class:`Tree` (checked records, the scene file's
  ``[[object]]`` tables) and :class:`ObjectsHost` (many objects as columns).
* :mod:`.pack`: convex pieces, discs and one grid -> the kernels' ``Objects``
  (kernels/objects.py: ``first_collision``).
* :mod:`.io`: :func:`read_objects` (GeoJSON, GeoPackage, Shapefile; the ``[geo]`` extra).
"""

from .io import read_objects
from .records import ObjectKind, ObjectsHost, Obstacle, Tree, object_from_dict, shifted

__all__ = [
    "ObjectKind",
    "ObjectsHost",
    "Obstacle",
    "Tree",
    "object_from_dict",
    "read_objects",
    "shifted",
]
