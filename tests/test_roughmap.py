import numpy as np
import pytest

from roughnav.errors import RoughnavError
from roughnav.maze import generate_maze
from roughnav.roughmap import (
    DIRECTIONS,
    NoiseKind,
    RoughMap,
    add_noise,
    direction_index,
    direction_one_hot,
)


def test_rough_map_is_occupancy_with_one_for_walls():
    maze = generate_maze(9, 2)
    rough = RoughMap.from_maze(maze)
    assert rough.occupancy.dtype == np.uint8
    assert np.array_equal(rough.occupancy == 1, maze.walls)


def test_patches_treat_outside_as_occupied():
    grid = np.zeros((3, 4), dtype=np.uint8)
    rough = RoughMap(grid)
    corner = rough.patch((0, 0))
    assert corner.tolist() == [[1, 1, 1], [1, 0, 0], [1, 0, 0]]
    assert rough.patches.shape == (3, 4, 3, 3)
    grid[1, 2] = 1
    middle = RoughMap(grid).patch((1, 1))
    assert middle.tolist() == [[0, 0, 0], [0, 0, 1], [0, 0, 0]]


def test_direction_order_is_counter_clockwise_from_east():
    assert DIRECTIONS == ("E", "NE", "N", "NW", "W", "SW", "S", "SE")
    assert direction_index("nw") == 3
    hot = direction_one_hot(np.array([0, 7]))
    assert hot.shape == (2, 8) and hot[0, 0] == 1 and hot[1, 7] == 1 and hot.sum() == 2


def _interior(grid: np.ndarray) -> np.ndarray:
    return grid[1:-1, 1:-1]


def test_flip_noise_changes_half_the_sampled_proportion():
    maze = generate_maze(21, 0)
    rough = RoughMap.from_maze(maze)
    q = 0.3
    changed = []
    for seed in range(40):
        noisy = add_noise(rough, q, NoiseKind.FLIP, seed=seed)
        changed.append((_interior(noisy.occupancy) != _interior(rough.occupancy)).mean())
        assert np.array_equal(noisy.occupancy[0], rough.occupancy[0])  # border untouched
    # Each sampled position flips with probability 0.5: expect q / 2 of the interior.
    assert abs(np.mean(changed) - q / 2) < 0.01


@pytest.mark.parametrize(
    ("kind", "from_value"),
    [(NoiseKind.WALL_TO_CORRIDOR, 1), (NoiseKind.CORRIDOR_TO_WALL, 0)],
)
def test_one_way_noise_converts_the_proportion_of_its_kind(kind, from_value):
    rough = RoughMap.from_maze(generate_maze(17, 3))
    inner = _interior(rough.occupancy)
    noisy = _interior(add_noise(rough, 0.2, kind, seed=1).occupancy)
    changed = noisy != inner
    assert (inner[changed] == from_value).all()
    assert changed.sum() == round(0.2 * (inner == from_value).sum())


def test_mixed_noise_flips_both_kinds():
    rough = RoughMap.from_maze(generate_maze(17, 3))
    inner = _interior(rough.occupancy)
    noisy = _interior(add_noise(rough, 0.1, NoiseKind.MIXED, seed=5).occupancy)
    assert ((inner == 1) & (noisy == 0)).sum() == round(0.1 * (inner == 1).sum())
    assert ((inner == 0) & (noisy == 1)).sum() == round(0.1 * (inner == 0).sum())


def test_noise_is_seeded():
    rough = RoughMap.from_maze(generate_maze(13, 0))
    a = add_noise(rough, 0.2, "flip", seed=3).occupancy
    b = add_noise(rough, 0.2, "flip", seed=3).occupancy
    c = add_noise(rough, 0.2, "flip", seed=4).occupancy
    assert np.array_equal(a, b) and not np.array_equal(a, c)


@pytest.mark.parametrize("q", [-0.1, 1.5])
def test_noise_proportion_outside_unit_interval_is_rejected(q):
    rough = RoughMap.from_maze(generate_maze(7, 0))
    with pytest.raises(RoughnavError, match=r"outside \[0, 1\]"):
        add_noise(rough, q)


def test_unknown_noise_kind_is_rejected():
    rough = RoughMap.from_maze(generate_maze(7, 0))
    with pytest.raises(RoughnavError, match="unknown noise kind 'salt'.*mixed"):
        add_noise(rough, 0.1, "salt")


# -- a user's own noise kind -------------------------------------------------------------------
PLUGIN = '''
import numpy as np

from roughnav.plugins import noise_plugin


@noise_plugin
def columns(grid, q, rng):
    """Walls across a proportion q of the interior columns (a plug-in kind)."""
    out = grid.copy()
    inner = np.arange(1, grid.shape[1] - 1)
    picked = rng.choice(inner, size=int(round(q * len(inner))), replace=False)
    out[1:-1, picked] = 1
    return out


@noise_plugin
def holes(grid, q, rng):
    out = grid.copy()
    out[0, :] = 0  # opens the border
    return out


@noise_plugin
def halves(grid, q, rng):
    return grid * 0.5


def undeclared(grid, q, rng):
    return grid


not_a_function = noise_plugin(type("Three", (), {})())
'''


@pytest.fixture
def plugin_module(tmp_path, monkeypatch):
    (tmp_path / "my_noise.py").write_text(PLUGIN)
    monkeypatch.syspath_prepend(str(tmp_path))
    return tmp_path


def test_a_plugged_in_noise_kind_runs_seeded_like_the_built_in_ones(plugin_module):
    rough = RoughMap.from_maze(generate_maze(13, 0))
    first = add_noise(rough, 0.4, "my_noise:columns", seed=3)
    assert np.array_equal(first.occupancy, add_noise(rough, 0.4, "my_noise:columns", 3).occupancy)
    changed = set(np.flatnonzero((first.occupancy != rough.occupancy).any(axis=0)))
    walled = set(np.flatnonzero(first.occupancy[1:-1, 1:-1].all(axis=0)) + 1)
    before = set(np.flatnonzero(rough.occupancy[1:-1, 1:-1].all(axis=0)) + 1)
    assert changed and changed <= walled and len(walled - before) <= 4  # round(0.4 * 11)
    other = add_noise(rough, 0.4, "my_noise:columns", seed=4)
    assert not np.array_equal(first.occupancy, other.occupancy)


@pytest.mark.parametrize(
    ("kind", "message"),
    [
        ("my_noise:holes", "noise kind 'my_noise:holes' changed the map's border"),
        ("my_noise:halves", "returned values other than 0 and 1"),
        ("my_noise:not_a_function", r"is not a function \(grid, q, rng\) -> grid"),
        ("my_noise:undeclared", "is not a declared roughnav noise plug-in: .*@roughnav"),
        ("subprocess:getoutput", "is not a declared roughnav noise plug-in"),
        ("my_noise:absent", "'my_noise' has no 'absent'"),
        ("nowhere:columns", "cannot import 'nowhere'"),
        ("fog", "unknown noise kind 'fog': use one of flip, .*a declared 'module:function'"),
    ],
)
def test_a_broken_noise_plug_in_gets_a_one_line_error(plugin_module, kind, message):
    rough = RoughMap.from_maze(generate_maze(7, 0))
    with pytest.raises(RoughnavError, match=message):
        add_noise(rough, 0.1, kind)


def test_a_package_registers_a_noise_kind_by_name(plugin_module):
    from roughnav.roughmap import parse_noise_kind
    from roughnav.roughmap import plugin_module as module_of

    info = plugin_module / "my_noise-1.0.dist-info"  # what `pip install` writes
    info.mkdir()
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: my-noise\nVersion: 1.0\n")
    (info / "entry_points.txt").write_text("[roughnav.noise]\ncolumns = my_noise:columns\n")
    rough = RoughMap.from_maze(generate_maze(13, 0))
    named = add_noise(rough, 0.4, "columns", seed=3)
    assert np.array_equal(named.occupancy, add_noise(rough, 0.4, "my_noise:columns", 3).occupancy)
    assert parse_noise_kind("columns") == "columns" and module_of("columns") == "my_noise"
    assert parse_noise_kind("flip") is NoiseKind.FLIP and module_of("flip") is None
    with pytest.raises(
        RoughnavError, match="use one of flip, .*, columns, or a declared 'module:function'"
    ):
        add_noise(rough, 0.1, "fog")
