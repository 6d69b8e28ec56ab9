"""The retrieval landmark generator (beyond the paper): real views by rough-map window."""

import numpy as np
import pytest

from roughnav.errors import RoughnavError
from roughnav.maze import generate_maze
from roughnav.planning.retrieval import RetrievalConfig, RetrievalGenerator, windows
from roughnav.roughmap import RoughMap, add_noise
from roughnav.sim import default_cache


@pytest.fixture(scope="module")
def index():
    mazes = [generate_maze(7, 0), generate_maze(7, 1), generate_maze(9, 0)]
    panoramas = [default_cache().get(m) for m in mazes]
    return mazes, panoramas


def test_windows_count_outside_the_grid_as_occupied():
    maze = generate_maze(7, 0)
    roughmap = RoughMap.from_maze(maze)
    corner = windows(roughmap, np.array([[0, 0]]), 1)[0].reshape(3, 3)
    assert corner[0].tolist() == [1, 1, 1] and corner[:, 0].tolist() == [1, 1, 1]
    cells = maze.free_cells
    three = windows(roughmap, cells, 1).reshape(-1, 3, 3)
    assert np.array_equal(three, roughmap.patches[cells[:, 0], cells[:, 1]])
    assert windows(roughmap, cells, 2).shape == (len(cells), 25)


def test_retrieval_returns_a_real_view_whose_window_matches(index):
    mazes, panoramas = index
    generator = RetrievalGenerator(mazes, panoramas, RetrievalConfig(radius=1))
    maze, roughmap = mazes[0], RoughMap.from_maze(mazes[0])
    every = np.concatenate(panoramas)
    for cell in map(tuple, maze.free_cells[:10]):
        view = generator.landmark(roughmap, cell, rng=np.random.default_rng(0))
        rows = [i for i in range(len(every)) if np.array_equal(every[i], view)]
        assert rows, "a retrieved panorama is one of the indexed true panoramas"
        assert generator.distances(roughmap, cell)[rows[0]] == 0


def test_the_navigated_maze_is_never_retrieved(index):
    mazes, panoramas = index
    generator = RetrievalGenerator(mazes, panoramas).excluding(mazes[0])
    own = {p.tobytes() for p in panoramas[0]}
    roughmap = RoughMap.from_maze(mazes[0])
    rng = np.random.default_rng(1)
    drawn = [generator.landmark(roughmap, tuple(c), rng=rng) for c in mazes[0].free_cells]
    assert not any(v.tobytes() in own for v in drawn)
    with pytest.raises(RoughnavError, match="no maze is left"):
        RetrievalGenerator(mazes[:1], panoramas[:1]).excluding(mazes[0])


def test_draws_are_seeded_and_a_temperature_widens_them(index):
    mazes, panoramas = index
    cold = RetrievalGenerator(mazes, panoramas).excluding(mazes[2])
    warm = RetrievalGenerator(mazes, panoramas, RetrievalConfig(temperature=2.0))
    warm = warm.excluding(mazes[2])
    maze = mazes[2]
    roughmap = add_noise(RoughMap.from_maze(maze), 0.3, "flip", seed=np.random.default_rng(0))
    cell = tuple(maze.free_cells[5])
    one = cold.landmark(roughmap, cell, rng=np.random.default_rng(7))
    assert np.array_equal(one, cold.landmark(roughmap, cell, rng=np.random.default_rng(7)))
    d = cold.distances(roughmap, cell)
    d = np.where(cold._allowed, d, np.inf)
    nearest = {cold.views[i].tobytes() for i in np.flatnonzero(d == d.min())}
    rng = np.random.default_rng(3)
    assert all(cold.landmark(roughmap, cell, rng=rng).tobytes() in nearest for _ in range(30))
    widened = [warm.landmark(roughmap, cell, rng=rng).tobytes() for _ in range(60)]
    assert any(v not in nearest for v in widened)


@pytest.mark.parametrize(
    "changes, message",
    [
        ({"radius": 0}, "retrieval radius 0 must be in 1..4"),
        ({"temperature": -1.0}, "retrieval temperature -1.0 must be >= 0"),
        ({"centre_weight": 0.0}, "retrieval centre_weight 0.0 must be > 0"),
    ],
)
def test_bad_retrieval_settings_are_one_line_errors(changes, message):
    with pytest.raises(RoughnavError, match=message):
        RetrievalConfig(**changes)
