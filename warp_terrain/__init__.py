"""warp_terrain: GPU-parallel batch terrain matching for tracked vehicles on NVIDIA Warp."""

from .enums import Branch, Flags, Status
from .evaluate import Evaluator, evaluate
from .features import Crater, Ridge
from .fleet import Fleet
from .rays import ray_heights, ray_heights_device
from .result import Result
from .scene import Scene
from .sweep import Routes, SweepResult, Trajectory, sweep

__version__ = "0.1.0"

__all__ = [
    "Branch",
    "Crater",
    "Evaluator",
    "Flags",
    "Fleet",
    "Result",
    "Ridge",
    "Routes",
    "Scene",
    "Status",
    "SweepResult",
    "Trajectory",
    "__version__",
    "evaluate",
    "ray_heights",
    "ray_heights_device",
    "sweep",
]
