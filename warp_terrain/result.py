"""Per-vehicle outcomes of :func:`warp_terrain.evaluate` (SPEC §8)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .enums import Branch, Status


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

    @property
    def legal(self) -> np.ndarray:
        """(V,) bool: status OK."""
        return self.status == Status.OK

    def to_pandas(self, fleet=None):
        """A DataFrame with one row per vehicle; ``status``/``branch`` as category names.

        With ``fleet`` (a :class:`Fleet`), its columns come first.
        """
        import pandas as pd

        cols = {}
        if fleet is not None:
            cols.update(fleet.to_dict())
        for k in range(4):
            cols[f"h{k}"] = self.heights[:, k]
        cols.update(y=self.y, pitch=self.pitch, roll=self.roll)
        cols["status"] = pd.Categorical.from_codes(self.status, [s.name for s in Status])
        cols["branch"] = pd.Categorical.from_codes(self.branch, [b.name for b in Branch])
        cols.update(flags=self.flags, feature=self.feature, rays=self.rays)
        return pd.DataFrame(cols)

    def to_parquet(self, path: str | Path, fleet=None) -> Path:
        """Write the table (see :meth:`to_pandas`) as Parquet; returns the path."""
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        self.to_pandas(fleet).to_parquet(path, index=False)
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
