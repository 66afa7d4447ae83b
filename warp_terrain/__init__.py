"""warp_terrain: GPU-parallel batch terrain matching for tracked vehicles on NVIDIA Warp."""

from .enums import Branch, Flags, Status
from .features import Crater, Ridge
from .evaluate import Evaluator, evaluate
from .fleet import Fleet
from .rays import ray_heights, ray_heights_device
from .result import Result
from .scene import Scene

__version__ = "0.1.0"

__all__ = [
    "Branch",
    "Crater",
    "Evaluator",
    "Flags",
    "Fleet",
    "Result",
    "Ridge",
    "Scene",
    "Status",
    "__version__",
    "evaluate",
    "ray_heights",
    "ray_heights_device",
]
