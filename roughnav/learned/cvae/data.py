"""CVAE training data (Appendix B): views a random policy sees, labelled by patch and direction.

Stored compactly: each sample is (maze, cell, direction) indices into the mazes' cached
panoramas, so 22,000 views cost 264 KB of indices instead of 68 MB of pixels.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path

import numpy as np

from roughnav.maze import Maze, maze_from_spec
from roughnav.roughmap import N_DIRECTIONS, RoughMap, direction_one_hot, noisy_patches
from roughnav.sim import default_cache
from roughnav.storage import atomic_write_bytes

#: The paper's data size (Appendix B: about 22,000 32x32 views).
PAPER_VIEWS = 22_000


@dataclass
class ViewDataset:
    """Samples of (maze, cell, direction) over a list of generated mazes."""

    maze_specs: tuple[tuple, ...]
    """(size, seed) of labmaze mazes, or (size, seed, style)."""
    samples: np.ndarray

    @cached_property
    def mazes(self) -> list[Maze]:
        """The mazes, regenerated from their specs."""
        return [maze_from_spec(spec) for spec in self.maze_specs]

    @cached_property
    def _offsets(self) -> np.ndarray:
        counts = [len(m.free_cells) for m in self.mazes]
        return np.concatenate([[0], np.cumsum(counts)]).astype(np.int64)

    @cached_property
    def all_views(self) -> np.ndarray:
        """(total cells, 8, H, W, 3) uint8: every cell panorama of every maze, concatenated."""
        cache = default_cache()
        return np.concatenate([cache.get(m) for m in self.mazes])

    @cached_property
    def all_patches(self) -> np.ndarray:
        """(total cells, 9) uint8: the exact rough map's patch of every cell."""
        rows = []
        for maze in self.mazes:
            patches = RoughMap.from_maze(maze).patches
            rows.append(patches[maze.free_cells[:, 0], maze.free_cells[:, 1]].reshape(-1, 9))
        return np.concatenate(rows)

    def flat_cells(self, idx: np.ndarray | None = None) -> np.ndarray:
        """Row indices into all_views for samples idx (all when None)."""
        s = self.samples if idx is None else self.samples[idx]
        return self._offsets[s[:, 0]] + s[:, 1]

    def batch(
        self, idx: np.ndarray, patch_noise: float = 0.0, rng: np.random.Generator | None = None
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """uint8 views (B, H, W, 3), patches (B, 9) and direction one-hots (B, 8).

        With ``patch_noise`` > 0 each patch entry is flipped with that probability (map-noise
        augmentation): a noisy patch paired with the true view."""
        cells = self.flat_cells(idx)
        directions = self.samples[idx, 2]
        views = self.all_views[cells, directions]
        patches = self.all_patches[cells]
        if patch_noise > 0:
            patches = noisy_patches(patches, patch_noise, rng or np.random.default_rng(0))
        return views, patches, direction_one_hot(directions)

    def __len__(self) -> int:
        return len(self.samples)

    def save(self, path: str | os.PathLike[str]) -> Path:
        """Write the indices and maze list as one .npz, atomically."""
        import io

        buffer = io.BytesIO()
        np.savez(buffer, samples=self.samples, mazes=json.dumps(self.maze_specs))
        return atomic_write_bytes(path, buffer.getvalue())

    @classmethod
    def load(cls, path: str | os.PathLike[str]) -> ViewDataset:
        """Read a dataset written by save."""
        with np.load(path) as data:
            specs = tuple(tuple(s) for s in json.loads(str(data["mazes"])))
            return cls(maze_specs=specs, samples=data["samples"].copy())  # type: ignore[arg-type]


def collect_views(
    maze_specs: tuple[tuple, ...],
    n_views: int = PAPER_VIEWS,
    seed: int = 0,
    episode_length: int = 10,
) -> ViewDataset:
    """Random-policy episodes in each maze; every visited cell gives its 8 views.

    Each maze gets a share of the n_views / 8 steps in proportion to its free cells, in episodes
    of ``episode_length`` steps from uniformly random starts, as an env's reset would give them.
    Repeated visits are kept, as a random policy's data would have them. (One long walk per
    maze covered a third of the cells and cost the reference generator 9 points of fidelity.)
    """
    rng = np.random.default_rng(seed)
    mazes = [maze_from_spec(spec) for spec in maze_specs]
    cells = np.array([len(m.free_cells) for m in mazes], dtype=np.float64)
    budget = np.ceil(n_views / N_DIRECTIONS * cells / cells.sum()).astype(int)
    rows = []
    for m, maze in enumerate(mazes):
        for step in range(max(1, int(budget[m]))):
            if step % episode_length == 0:
                cell = tuple(int(v) for v in maze.free_cells[rng.integers(len(maze.free_cells))])
            index = maze.cell_index[cell]
            rows.extend((m, index, d) for d in range(N_DIRECTIONS))
            cell = maze.step(cell, int(rng.integers(4)))
    samples = np.asarray(rows[:n_views], dtype=np.int32)
    return ViewDataset(maze_specs=tuple(maze_specs), samples=samples)


def all_cell_views(maze_specs: tuple[tuple, ...]) -> ViewDataset:
    """Every cell and direction of the mazes once (for held-out evaluation)."""
    rows = []
    for m, spec in enumerate(maze_specs):
        n = len(maze_from_spec(spec).free_cells)
        rows.extend((m, c, d) for c in range(n) for d in range(N_DIRECTIONS))
    return ViewDataset(maze_specs=tuple(maze_specs), samples=np.asarray(rows, dtype=np.int32))
