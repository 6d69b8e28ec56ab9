"""The 8 view directions, in the one order used everywhere in roughnav.

Order: E, NE, N, NW, W, SW, S, SE, i.e. yaw 0, 45, ..., 315 degrees counter-clockwise from east,
which is the panorama order of the authors' code (docs/field-notes.md). The CVAE's direction
one-hot uses
this same order (the authors' CVAE used [NW, N, NE, W, E, SW, S, SE]; we do not).
"""

from __future__ import annotations

import numpy as np

DIRECTIONS: tuple[str, ...] = ("E", "NE", "N", "NW", "W", "SW", "S", "SE")
N_DIRECTIONS = len(DIRECTIONS)
#: Yaw of each view in degrees, counter-clockwise from east (+x).
YAWS_DEG: tuple[float, ...] = tuple(45.0 * i for i in range(N_DIRECTIONS))


def direction_index(name: str) -> int:
    """Index of a direction name in DIRECTIONS."""
    return DIRECTIONS.index(name.upper())


def direction_one_hot(index: int | np.ndarray) -> np.ndarray:
    """One-hot float32 vector(s) of length 8 for direction index(es)."""
    index = np.asarray(index, dtype=np.int64)
    return np.eye(N_DIRECTIONS, dtype=np.float32)[index]
