"""A texture atlas of DeepMind Lab's wall and floor textures, as shipped by labmaze."""

from __future__ import annotations

import hashlib
import io
import math
import os
from dataclasses import dataclass
from pathlib import Path

import labmaze.assets
import numpy as np
from PIL import Image

from roughnav.storage import atomic_write_bytes, cache_dir

ATLAS_COLUMNS = 8


def _asset_paths(prefix: str) -> list[Path]:
    root = Path(labmaze.assets.ROOT_DIR)
    # Sorted, so that texture ids (and so rendered bytes) are the same in every process.
    return sorted(root.glob(f"style_*/{prefix}_*_d.png"))


@dataclass(frozen=True)
class TextureAtlas:
    """The atlas image on disk and the UV rectangle of each texture."""

    path: Path
    wall_slots: tuple[int, ...]
    floor_slots: tuple[int, ...]
    rows: int

    def uv_rect(self, slot: int, inset: float = 0.02) -> tuple[float, float, float, float]:
        """(u0, v0, u1, v1) of a slot, inset to avoid bleeding into neighbours."""
        col, row = slot % ATLAS_COLUMNS, slot // ATLAS_COLUMNS
        du, dv = 1.0 / ATLAS_COLUMNS, 1.0 / self.rows
        pad_u, pad_v = inset * du, inset * dv
        return (
            col * du + pad_u,
            row * dv + pad_v,
            (col + 1) * du - pad_u,
            (row + 1) * dv - pad_v,
        )


def build_atlas_image(texture_px: int) -> tuple[np.ndarray, int, int]:
    """The atlas as an RGB array, and the counts of wall and floor textures in it."""
    walls, floors = _asset_paths("wall"), _asset_paths("floor")
    paths = walls + floors
    rows = math.ceil(len(paths) / ATLAS_COLUMNS)
    atlas = np.zeros((rows * texture_px, ATLAS_COLUMNS * texture_px, 3), dtype=np.uint8)
    for slot, path in enumerate(paths):
        with Image.open(path) as image:
            small = (
                image.convert("RGBA")
                .convert("RGB")
                .resize((texture_px, texture_px), Image.Resampling.BOX)
            )
        col, row = slot % ATLAS_COLUMNS, slot // ATLAS_COLUMNS
        atlas[
            row * texture_px : (row + 1) * texture_px, col * texture_px : (col + 1) * texture_px
        ] = np.asarray(small)
    return atlas, len(walls), len(floors)


def texture_atlas(texture_px: int, root: str | os.PathLike[str] | None = None) -> TextureAtlas:
    """The atlas for this texture size, built once and stored atomically under the cache."""
    atlas, n_walls, n_floors = build_atlas_image(texture_px)
    digest = hashlib.sha256(atlas.tobytes()).hexdigest()[:16]
    path = cache_dir(root) / "textures" / f"atlas-{texture_px}-{digest}.png"
    if not path.exists():
        buffer = io.BytesIO()
        Image.fromarray(atlas).save(buffer, format="PNG")
        atomic_write_bytes(path, buffer.getvalue())
    return TextureAtlas(
        path=path,
        wall_slots=tuple(range(n_walls)),
        floor_slots=tuple(range(n_walls, n_walls + n_floors)),
        rows=atlas.shape[0] // texture_px,
    )
