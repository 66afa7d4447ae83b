"""Checks shared by the feature records' fields (``feature_*.py``): finite numbers, > 0."""

from __future__ import annotations

import math

import numpy as np

from ..checks import shown


def check_finite(obj: object, name: str, value: float | None) -> None:
    """TypeError/ValueError unless ``value`` (field ``name`` of ``obj``) is a finite number or
    None."""
    if value is None:
        return
    if not isinstance(value, (int, float, np.floating, np.integer)) or isinstance(value, bool):
        raise TypeError(f"{type(obj).__name__}.{name} must be a number, got {shown(value)}")
    if not math.isfinite(float(value)):
        raise ValueError(f"{type(obj).__name__}.{name} must be finite, got {shown(value)}")


def check_positive(obj: object, name: str, value: float) -> None:
    """ValueError unless field ``name`` of ``obj`` is > 0 m."""
    if value <= 0:
        raise ValueError(f"{type(obj).__name__}.{name} must be > 0 m, got {shown(value)}")


def check_not_negative(obj: object, name: str) -> None:
    """ValueError unless field ``name`` of ``obj`` is >= 0 m."""
    if getattr(obj, name) < 0:
        raise ValueError(
            f"{type(obj).__name__}.{name} must be >= 0 m, got {shown(getattr(obj, name))}"
        )
