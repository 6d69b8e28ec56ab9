"""The conditional-mean reference generator: a named, non-learned bar for any generator.

It returns the mean training view of each (patch, direction); a patch never seen in training
falls back to the mean view of that direction. It serves the same interface as the CVAE.
It reaches a high patch fidelity where the paper's CVAE, trained as specified at CPU scale,
stays near chance (docs/findings.md).
"""

from __future__ import annotations

import numpy as np

from roughnav.learned.cvae.data import ViewDataset
from roughnav.roughmap import N_DIRECTIONS, RoughMap


def patch_key(patch: np.ndarray) -> int:
    """A 9-bit integer for a 3x3 binary patch."""
    bits = np.asarray(patch, dtype=np.int64).reshape(-1)
    return int((bits << np.arange(9)).sum())


class ReferenceGenerator:
    """Mean training view per (patch, direction)."""

    name = "reference"
    deterministic = True
    """The mean view of a (patch, direction) is one image."""

    def __init__(self, dataset: ViewDataset) -> None:
        views, patches, _ = dataset.batch(np.arange(len(dataset)))
        directions = dataset.samples[:, 2]
        keys = np.array([patch_key(p) for p in patches])
        sums: dict[tuple[int, int], np.ndarray] = {}
        counts: dict[tuple[int, int], int] = {}
        for key, d, view in zip(keys, directions, views, strict=True):
            k = (int(key), int(d))
            sums[k] = sums.get(k, 0) + view.astype(np.float64)
            counts[k] = counts.get(k, 0) + 1
        self._means = {k: (s / counts[k]).round().astype(np.uint8) for k, s in sums.items()}
        self._fallback = [
            views[directions == d].mean(axis=0).round().astype(np.uint8)
            for d in range(N_DIRECTIONS)
        ]

    def view(self, patch: np.ndarray, direction: int) -> np.ndarray:
        """The mean training view for (patch, direction)."""
        mean = self._means.get((patch_key(patch), int(direction)))
        return self._fallback[int(direction)] if mean is None else mean

    def panorama(self, patch: np.ndarray) -> np.ndarray:
        """The 8 mean views of a patch."""
        return np.stack([self.view(patch, d) for d in range(N_DIRECTIONS)])

    def landmark(self, roughmap: RoughMap, cell: tuple[int, int]) -> np.ndarray:
        """The panorama of the landmark's patch."""
        return self.panorama(roughmap.patch(cell))
