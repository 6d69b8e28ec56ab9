import hashlib
import subprocess
import sys

import numpy as np
import pytest

from roughnav.maze import generate_maze
from roughnav.sim import PanoramaCache, PanoramaRenderer, RenderSettings, cell_centre

DIGEST_SCRIPT = """
import hashlib, sys
from roughnav.maze import generate_maze
from roughnav.sim import PanoramaRenderer
maze = generate_maze(9, 3)
with PanoramaRenderer(maze, cache_root=sys.argv[1]) as r:
    pano = r.cell_panorama(tuple(maze.free_cells[5]))
print(hashlib.sha256(pano.tobytes()).hexdigest())
"""


def test_panorama_bytes_are_identical_across_processes(tmp_path):
    digests = {
        subprocess.run(
            [sys.executable, "-c", DIGEST_SCRIPT, str(tmp_path / f"c{i}")],
            check=True,
            capture_output=True,
            text=True,
        ).stdout.split()[-1]
        for i in range(2)
    }
    maze = generate_maze(9, 3)
    with PanoramaRenderer(maze) as renderer:
        here = renderer.cell_panorama(tuple(maze.free_cells[5]))
    digests.add(hashlib.sha256(here.tobytes()).hexdigest())
    assert len(digests) == 1


def test_panorama_shape_and_content():
    maze = generate_maze(7, 1)
    with PanoramaRenderer(maze) as renderer:
        pano = renderer.cell_panorama(tuple(maze.free_cells[0]))
    assert pano.shape == (8, 32, 32, 3) and pano.dtype == np.uint8
    assert not (pano.sum(-1) == 0).any()  # no black (unlit or unmapped) faces
    assert len({v.tobytes() for v in pano}) == 8  # 8 different views


def test_resolution_is_configurable():
    maze = generate_maze(5, 0)
    with PanoramaRenderer(maze, RenderSettings(resolution=16)) as renderer:
        assert renderer.cell_panorama(tuple(maze.free_cells[0])).shape == (8, 16, 16, 3)


def _jittered(renderer, maze, rng, jitter):
    cells = [tuple(c) for c in maze.free_cells]
    out = []
    for cell in cells:
        x, y = cell_centre(maze, cell)
        dx, dy = rng.uniform(-jitter, jitter, size=2)
        out.append(renderer.panorama(x + dx, y + dy))
    return np.stack(out)


@pytest.mark.parametrize("mode", ["theme", "per-face"])
def test_adjacent_cells_differ_more_than_a_jittered_cell(mode):
    maze = generate_maze(13, 2)
    rng = np.random.default_rng(0)
    cache = PanoramaCache(use_disk=False)
    settings = RenderSettings(wall_textures=mode)
    exact = cache.get(maze, settings).astype(np.float32)
    with PanoramaRenderer(maze, settings) as renderer:
        jittered = _jittered(renderer, maze, rng, 0.05).astype(np.float32)
    self_dist = np.linalg.norm((exact - jittered).reshape(len(exact), -1), axis=1)
    neighbour = []
    for i, (r, c) in enumerate(maze.free_cells):
        for dr, dc in ((0, 1), (1, 0)):
            j = maze.cell_index[r + dr, c + dc]
            if j >= 0:
                neighbour.append(np.linalg.norm(exact[i] - exact[j]))
    assert np.median(self_dist) < 0.5 * np.median(neighbour)
    if mode == "per-face":  # every neighbour differs: each wall face has its own texture
        assert np.mean(self_dist) < np.min(neighbour)
    else:  # one theme: a step along a straight corridor can look like a jitter
        assert np.mean(self_dist) > np.min(neighbour)


@pytest.mark.slow
def test_nearest_panorama_retrieval_survives_jitter_on_21x21_with_per_face_textures():
    maze = generate_maze(21, 0)
    settings = RenderSettings(
        wall_textures="per-face"
    )  # the theme aliases places (docs/findings.md)
    exact = PanoramaCache(use_disk=False).get(maze, settings).reshape(len(maze.free_cells), -1)
    exact = exact.astype(np.float32)
    with PanoramaRenderer(maze, settings) as renderer:
        query = _jittered(renderer, maze, np.random.default_rng(1), 0.15)
    query = query.reshape(len(query), -1).astype(np.float32)
    d2 = (query**2).sum(1)[:, None] - 2 * query @ exact.T + (exact**2).sum(1)[None, :]
    accuracy = (d2.argmin(axis=1) == np.arange(len(query))).mean()
    assert accuracy >= 0.95


def test_cache_stores_atomically_and_reloads(tmp_path):
    maze = generate_maze(7, 5)
    cache = PanoramaCache(tmp_path)
    first = cache.get(maze)
    path = cache.path(maze, RenderSettings())
    assert path.exists()
    assert not [p for p in path.parent.iterdir() if p.name.endswith(".tmp")]
    assert not first.flags.writeable
    again = PanoramaCache(tmp_path).get(maze)  # a fresh cache reads the file
    assert np.array_equal(first, again)
    assert cache.get(maze) is first  # the in-memory copy is reused
    other = cache.path(maze, RenderSettings(resolution=16))
    assert other != path


def test_texture_seed_changes_the_walls_not_the_geometry(tmp_path):
    maze = generate_maze(7, 5)
    retextured = type(maze)(walls=maze.walls, name="same", texture_seed=maze.texture_seed + 1)
    cache = PanoramaCache(tmp_path)
    for mode in ("per-face", "per-maze"):
        settings = RenderSettings(wall_textures=mode)
        assert not np.array_equal(cache.get(maze, settings), cache.get(retextured, settings))
        assert cache.path(maze, settings) != cache.path(retextured, settings)
    # The default theme gives every maze the same look: the texture seed changes nothing.
    assert np.array_equal(cache.get(maze), cache.get(retextured))


def test_wall_textures_theme_per_maze_and_per_face(tmp_path):
    from roughnav.sim import default_render_settings, render_defaults
    from roughnav.sim.mesh import build_maze_mesh
    from roughnav.sim.textures import texture_atlas

    maze, other = generate_maze(9, 0), generate_maze(9, 1)
    atlas = texture_atlas(RenderSettings().texture_px)

    def wall_uvs(m, mode):  # the texture rectangle of each wall quad
        mesh = build_maze_mesh(m, atlas, 1.0, mode)
        walls = np.abs(mesh.normals[::4, 2]) < 0.5
        return {tuple(np.round(q.min(axis=0), 4)) for q in mesh.uvs.reshape(-1, 4, 2)[walls]}

    theme = wall_uvs(maze, "theme")
    assert len(theme) == 1 and wall_uvs(other, "theme") == theme
    per_maze = wall_uvs(maze, "per-maze")
    assert len(per_maze) == 1
    assert len(wall_uvs(maze, "per-face")) > 3
    with pytest.raises(ValueError, match="wall_textures 'plain': allowed are 'theme'"):
        RenderSettings(wall_textures="plain")
    cache = PanoramaCache(tmp_path)
    per_face = cache.get(maze, RenderSettings(wall_textures="per-face"))
    assert not np.array_equal(per_face, cache.get(maze))
    with render_defaults(RenderSettings(wall_textures="per-face")):  # one unit's world
        assert np.array_equal(PanoramaCache(tmp_path).get(maze), per_face)  # given no settings
        with PanoramaRenderer(maze) as renderer:
            assert renderer.settings.wall_textures == "per-face"
    assert default_render_settings().wall_textures == "theme"
