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
    noise_function,
    noisy_patches,
    parse_noise_kind,
    plugin_module,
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
    "noise_function",
    "noisy_patches",
    "plugin_module",
    "direction_index",
    "direction_one_hot",
    "parse_noise_kind",
]
