"""Outcome codes of the decision tables (SPEC §8), shared by kernels and host code.

The integer values are part of the contract: kernels write them into int32 arrays and
``Result`` converts them back. Zero always means "ok" / "nothing special".
"""

from __future__ import annotations

from enum import IntEnum, IntFlag


class Status(IntEnum):
    """Legality of a vehicle's position (SPEC §8, §9). Non-OK is an *illegal position*."""

    OK = 0
    BELLY_STRIKE = 1  # a strike test (SPEC §3) or the hull check (§9) failed
    NO_GROUND = 2  # a corner ray missed the terrain (SPEC §2)
    TOO_STEEP = 3  # |pitch| > max_pitch or |roll| > max_roll (SPEC §9)
    COLLISION = 4  # the footprint enters an obstacle, a tree or another route by > tol (SPEC §12)
    HEADROOM = 5  # a roof within hull_height over a corner or a sample (SPEC §13)


class Branch(IntEnum):
    """Which rule and case of the tables ran (SPEC §8), for auditing runs."""

    NORMAL = 0  # ordinary ground, settle rule (§4)
    RIDGE_TOP_FLAT = 1  # §5 top face, across the ridge: all four at the top height
    RIDGE_TOP_ALONG = 2  # §5 top face, within 45° of the long axis: rays + settle
    RIDGE_A = 3  # §5 case a: right track uphill
    RIDGE_B = 4  # §5 case b: left track uphill
    RIDGE_C = 5  # §5 case c: facing into the slope
    RIDGE_D = 6  # §5 case d: facing down the slope
    CRATER_ALL_IN = 7  # §6.2 all four corners inside the rim
    CRATER_IN_0 = 8  # §6.3 centre inside, no corner inside
    CRATER_IN_1 = 9  # §6.3 one corner inside
    CRATER_IN_2_SAME_TRACK = 10  # §6.3 two inside, on one track
    CRATER_IN_2_OTHER = 11  # §6.3 two inside: front, rear or diagonal pair
    CRATER_IN_3 = 12  # §6.3 three inside


class Flags(IntFlag):
    """Bit set of notes on how a table ended (SPEC §6, §8)."""

    NONE = 0
    UNRESOLVED = 1  # the crater 2-inside retry failed twice; the second try is kept


class FeatureKind(IntEnum):
    """Kind code of a feature in the kernels' feature table."""

    RIDGE = 0
    CRATER = 1
    CULVERT = 2
