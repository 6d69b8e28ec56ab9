"""Per-maze panorama cache: every free cell's panorama rendered once, in memory and on disk.

In the discrete env every observation is one of the maze's cell panoramas, so rendering them
all once (about 0.3 s for a 21x21 maze) replaces a render per step. The disk cache
is keyed by the maze's content hash, its texture seed and the render settings, and each file
is written atomically, so concurrent processes can share one cache directory.
"""

from __future__ import annotations

import hashlib
import os
import threading
from pathlib import Path

import numpy as np

from roughnav.maze.core import Maze
from roughnav.sim.renderer import PanoramaRenderer
from roughnav.sim.settings import RenderSettings, default_render_settings
from roughnav.storage import atomic_save_npy, cache_dir


def panorama_key(maze: Maze, settings: RenderSettings) -> str:
    """The cache key of a maze's panoramas under some render settings."""
    payload = f"{maze.digest}:{maze.texture_seed}:{settings.digest()}"
    return hashlib.sha256(payload.encode()).hexdigest()[:32]


class PanoramaCache:
    """Cell panoramas of mazes, shared in memory and stored under ``root/panoramas``."""

    def __init__(self, root: str | os.PathLike[str] | None = None, use_disk: bool = True):
        self.root = cache_dir(root)
        self.use_disk = use_disk
        self._memory: dict[str, np.ndarray] = {}
        self._lock = threading.Lock()

    def path(self, maze: Maze, settings: RenderSettings) -> Path:
        """Where the panoramas of this maze and settings live on disk."""
        return self.root / "panoramas" / f"{panorama_key(maze, settings)}.npy"

    def get(self, maze: Maze, settings: RenderSettings | None = None) -> np.ndarray:
        """(n_free, 8, res, res, 3) uint8, read-only, in maze.free_cells order."""
        settings = settings or default_render_settings()
        key = panorama_key(maze, settings)
        with self._lock:
            cached = self._memory.get(key)
        if cached is not None:
            return cached
        panoramas = self._load_or_render(maze, settings)
        panoramas.setflags(write=False)
        with self._lock:
            self._memory[key] = panoramas
        return panoramas

    def _load_or_render(self, maze: Maze, settings: RenderSettings) -> np.ndarray:
        path = self.path(maze, settings)
        expected = (len(maze.free_cells), 8, settings.resolution, settings.resolution, 3)
        if self.use_disk and path.exists():
            try:
                loaded = np.load(path, allow_pickle=False)
                if loaded.shape == expected and loaded.dtype == np.uint8:
                    return loaded
            except (OSError, ValueError):
                pass  # a foreign or damaged file: render again and replace it
        with PanoramaRenderer(maze, settings, cache_root=self.root) as renderer:
            panoramas = renderer.all_cell_panoramas()
        if self.use_disk:
            atomic_save_npy(path, panoramas)
        return panoramas

    def clear_memory(self) -> None:
        """Forget the in-memory copies (disk files stay)."""
        with self._lock:
            self._memory.clear()


_DEFAULT: dict[str, PanoramaCache] = {}


def default_cache(root: str | os.PathLike[str] | None = None) -> PanoramaCache:
    """The process-wide cache for a cache root (the default root when None)."""
    key = str(cache_dir(root))
    if key not in _DEFAULT:
        _DEFAULT[key] = PanoramaCache(root)
    return _DEFAULT[key]
