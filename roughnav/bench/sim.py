"""``roughnav bench sim``: rendering and env stepping speeds (the targets are in
docs/benchmarks.md)."""

from __future__ import annotations

import tempfile
import time
from typing import Any

import numpy as np

from roughnav.envs import ContinuousMazeEnv, DiscreteMazeEnv
from roughnav.maze import generate_maze
from roughnav.sim import PanoramaCache, PanoramaRenderer, RenderSettings

#: Targets: (key, kind, value). "min" is an absolute floor, "ratio" a floor on a speed-up.
TARGETS: tuple[tuple[str, str, float], ...] = (
    ("render_images_per_s", "min", 2500.0),
    ("discrete_speedup_vs_naive", "min", 100.0),
    ("continuous_steps_per_s", "min", 300.0),
)


def _random_steps(env: Any, n: int, rng: np.random.Generator) -> float:
    env.reset(seed=0)
    actions = rng.integers(0, 4, size=n)
    start = time.perf_counter()
    for action in actions:
        _, _, terminated, truncated, _ = env.step(int(action))
        if terminated or truncated:
            env.reset()
    return n / (time.perf_counter() - start)


def bench_sim(quick: bool = False) -> dict[str, Any]:
    """Measure the simulator on labmaze mazes; returns the benchmark's keys and targets."""
    scale = 0.25 if quick else 1.0
    rng = np.random.default_rng(0)
    settings = RenderSettings()
    with tempfile.TemporaryDirectory(prefix="roughnav-bench-") as root:
        maze13 = generate_maze(13, 0)
        with PanoramaRenderer(maze13, settings, cache_root=root) as renderer:
            renderer.cell_panorama(tuple(maze13.free_cells[0]))  # warm-up
            cells = [tuple(c) for c in maze13.free_cells]
            rounds = max(1, int(3 * scale))
            start = time.perf_counter()
            for _ in range(rounds):
                for cell in cells:
                    renderer.cell_panorama(cell)
            render_rate = rounds * len(cells) * 8 / (time.perf_counter() - start)

        maze21 = generate_maze(21, 0)
        start = time.perf_counter()
        PanoramaCache(root, use_disk=False).get(maze21, settings)
        cache_build = time.perf_counter() - start

        cache = PanoramaCache(root)
        env = DiscreteMazeEnv(maze=maze13, panoramas=cache.get(maze13, settings))
        discrete = _random_steps(env, int(40_000 * scale), rng)
        naive_env = DiscreteMazeEnv(
            maze=maze13, panoramas=cache.get(maze13, settings), naive_render=True
        )
        naive = _random_steps(naive_env, int(400 * scale), rng)
        naive_env.close()
        cont_env = ContinuousMazeEnv(maze=maze13, cache_root=root)
        continuous = _random_steps(cont_env, int(1_000 * scale), rng)
        cont_env.close()

    result: dict[str, Any] = {
        "render_images_per_s": round(render_rate, 1),
        "discrete_steps_per_s": round(discrete, 1),
        "naive_discrete_steps_per_s": round(naive, 1),
        "discrete_speedup_vs_naive": round(discrete / naive, 1),
        "continuous_steps_per_s": round(continuous, 1),
        "cache_build_s_21": round(cache_build, 3),
        "resolution": settings.resolution,
        "maze": "labmaze 13x13 seed 0 (cache build: 21x21 seed 0)",
    }
    result["targets"] = {
        key: {"target": f">= {value:g}", "met": bool(result[key] >= value)}
        for key, _, value in TARGETS
    }
    return result
