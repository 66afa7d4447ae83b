"""warp_terrain: GPU-parallel batch terrain matching for tracked vehicles on NVIDIA Warp."""

from pathlib import Path as _Path

# An installed wheel holds kernels/ and scenes/ inside this package. In a source checkout they
# sit beside it (the design card's layout), so let the package find them there too; then code
# run from the checkout's root (``python -m pytest``) imports the same modules as the wheel.
if not (_Path(__file__).parent / "kernels").is_dir():
    _root = _Path(__file__).resolve().parent.parent
    if (_root / "kernels" / "evaluate.py").is_file():
        __path__.append(str(_root))

# first: Warp quiet unless WARP_TERRAIN_VERBOSE=1 (configured on import, warp_init.py)
from . import warp_init as _warp_init  # noqa: F401, I001
from ._version import __version__
from .enums import Branch, Flags, Status
from .evaluate import evaluate, evaluate_device
from .evaluator import Evaluator
from .scene.feature_crater import Crater
from .scene.feature_culvert import Culvert
from .scene.feature_ridge import Ridge
from .fleet import Fleet
from .mobility import MapClass, MobilityMap, mobility_map
from .objects import Obstacle, Tree, read_objects
from .rays import ray_heights, ray_heights_device
from .result import DeviceResult, Result
from .scene import Scene
from .sweep import Routes, SweepResult, Trajectory, sweep
from .vehicle import Vehicle

__all__ = [
    "Branch",
    "Crater",
    "Culvert",
    "DeviceResult",
    "Evaluator",
    "Flags",
    "Fleet",
    "MapClass",
    "MobilityMap",
    "Obstacle",
    "Result",
    "Ridge",
    "Routes",
    "Scene",
    "Status",
    "SweepResult",
    "Trajectory",
    "Tree",
    "Vehicle",
    "__version__",
    "evaluate",
    "evaluate_device",
    "mobility_map",
    "ray_heights",
    "ray_heights_device",
    "read_objects",
    "sweep",
]
