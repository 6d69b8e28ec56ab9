"""The rough 2-D map: occupancy grid, local patches, directions and map noise."""

from roughnav.roughmap.directions import (
    DIRECTIONS,
    N_DIRECTIONS,
    YAWS_DEG,
    direction_index,
    direction_one_hot,
)
from roughnav.roughmap.noise import (
    NOISE_FUNCTIONS,
    NoiseKind,
    add_noise,
    check_proportion,
    noisy_patches,
    parse_noise_kind,
)
from roughnav.roughmap.roughmap import FREE, OCCUPIED, RoughMap

__all__ = [
    "DIRECTIONS",
    "FREE",
    "NOISE_FUNCTIONS",
    "N_DIRECTIONS",
    "OCCUPIED",
    "YAWS_DEG",
    "NoiseKind",
    "RoughMap",
    "add_noise",
    "check_proportion",
    "noisy_patches",
    "direction_index",
    "direction_one_hot",
    "parse_noise_kind",
]
