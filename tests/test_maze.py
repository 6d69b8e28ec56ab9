from collections import deque

import numpy as np
import pytest

from roughnav.errors import RoughnavError
from roughnav.maze import (
    UNREACHABLE,
    Maze,
    cvae_suite,
    evaluation_suite,
    generate_maze,
    parse_dmlab,
    read_dmlab,
    write_dmlab,
)


def bfs(maze: Maze, start: tuple[int, int]) -> dict[tuple[int, int], int]:
    dist = {start: 0}
    queue = deque([start])
    while queue:
        cell = queue.popleft()
        for action in range(4):
            nxt = maze.step(cell, action)
            if nxt not in dist:
                dist[nxt] = dist[cell] + 1
                queue.append(nxt)
    return dist


@pytest.mark.parametrize("size", [5, 7, 9, 11, 13, 15, 17, 19, 21])
def test_generated_mazes_are_deterministic_and_connected(size):
    for seed in range(3):
        a, b = generate_maze(size, seed), generate_maze(size, seed)
        assert a.shape == (size, size)
        assert np.array_equal(a.walls, b.walls)
        assert a.walls[0].all() and a.walls[-1].all() and a.walls[:, 0].all()
        assert (a.distances != UNREACHABLE).all()  # connected: every pair has a path
    if size > 5:  # every 5x5 labmaze maze is one 3x3 room; only its textures differ
        assert not np.array_equal(generate_maze(size, 0).walls, generate_maze(size, 1).walls)
    assert generate_maze(size, 0).texture_seed != generate_maze(size, 1).texture_seed


def test_suites_have_the_papers_counts():
    suite = evaluation_suite()
    assert len(suite) == 100
    assert sorted({m.height for m in suite}) == [13, 15, 17, 19, 21]
    assert len({m.digest for m in suite}) == 100
    cvae = cvae_suite()
    assert len(cvae) == 50 and max(m.height for m in cvae) == 13


def test_distances_match_breadth_first_search():
    maze = generate_maze(11, 4)
    start = tuple(int(v) for v in maze.free_cells[3])
    expected = bfs(maze, start)
    for cell, d in expected.items():
        assert maze.distance(start, cell) == d
    assert len(expected) == len(maze.free_cells)
    assert np.array_equal(maze.distances, maze.distances.T)


@pytest.mark.parametrize("size", [4, 12, 3, 23, 1])
def test_bad_sizes_are_rejected(size):
    with pytest.raises(RoughnavError, match=f"maze size {size} is invalid"):
        generate_maze(size, 0)


def test_disconnected_maze_is_rejected():
    with pytest.raises(RoughnavError, match="disconnected"):
        parse_dmlab("*****\n* * *\n*****\n", "two-rooms.txt")


def test_dmlab_file_round_trips(tmp_path):
    maze = generate_maze(15, 7)
    path = write_dmlab(maze, tmp_path / "m.txt")
    back = read_dmlab(path)
    assert np.array_equal(back.walls, maze.walls)
    assert path.read_text() == maze.to_text() + "\n"


def test_dmlab_tokens_are_free():
    maze = parse_dmlab("*****\n*P G*\n*A***\n*****\n")
    assert maze.is_free((1, 1)) and maze.is_free((1, 3)) and maze.is_free((2, 1))
    assert not maze.is_free((2, 2))


def test_dmlab_unknown_character_names_file_and_line(tmp_path):
    path = tmp_path / "bad.txt"
    path.write_text("*****\n*   *\n* x *\n*****\n")
    with pytest.raises(RoughnavError, match=r"bad.txt line 3 column 3: unknown character 'x'"):
        read_dmlab(path)


def test_dmlab_ragged_rows_name_file_and_line(tmp_path):
    path = tmp_path / "ragged.txt"
    path.write_text("*****\n*   *\n*  *\n*****\n")
    with pytest.raises(RoughnavError, match=r"ragged.txt line 3: ragged row of 4"):
        read_dmlab(path)


def test_cells_on_walls_are_rejected():
    maze = generate_maze(7, 0)
    with pytest.raises(RoughnavError, match="is a wall"):
        maze.require_free((0, 0), "start")
    with pytest.raises(RoughnavError, match="outside"):
        maze.require_free((99, 0), "goal")


# -- maze styles: the paper's corridor mazes -------------------------------------------------
# The paper's mazes beyond PAPER_MAZE_STATS: free fraction of the interior 0.61-0.64, all-free
# 2x2 blocks 0.02-0.08 per free tile, and 12 independent cycles at 15x15 (the training size).
#: How far (relative, shares under 1% against 1%) the five evaluation mazes of a size may be
#: from the paper's statistics: the generator was fitted to within this.
PAPER_TOLERANCE = dict.fromkeys((13, 17, 19, 21), 0.15)


@pytest.mark.parametrize("size", sorted(PAPER_TOLERANCE))
def test_paper_style_mazes_have_the_papers_statistics(size):
    from roughnav.maze import make_maze
    from roughnav.maze.stats import PAPER_MAZE_STATS, difference, mean_stats

    mean = mean_stats([make_maze(size, seed, "paper") for seed in range(5)]).to_dict()
    gaps = {k: difference(mean[k], v, k) for k, v in PAPER_MAZE_STATS[size].items()}
    assert max(abs(g) for g in gaps.values()) <= PAPER_TOLERANCE[size] + 1e-9, gaps
    assert 0.59 <= mean["free_fraction"] <= 0.66, mean
    assert 0.01 <= mean["open_share"] <= 0.08, mean  # the paper's 0.02-0.08; few all the same
    # labmaze's default style is another shape: rooms (many 2x2 blocks), no dead ends.
    labmaze = mean_stats([make_maze(size, seed) for seed in range(5)])
    assert labmaze.open_share > 0.15 and labmaze.dead_end_share < 0.01


@pytest.mark.parametrize("size", [7, 9, 11, 15])
def test_paper_style_mazes_between_the_fitted_sizes_keep_the_shape(size):
    from roughnav.maze import make_maze
    from roughnav.maze.corridors import PAPER_FIT, shape_for
    from roughnav.maze.stats import mean_stats

    assert size not in PAPER_FIT and shape_for(size).links >= 1
    mean = mean_stats([make_maze(size, seed, "paper") for seed in range(5)])
    assert 0.55 <= mean.free_fraction <= 0.72 and mean.dead_end_share > 0.02, mean
    assert mean.cycles >= (1 if size >= 9 else 0), mean  # a 7x7 lattice has little room for loops
    if size == 15:
        assert 6 <= mean.cycles <= 18, mean  # the paper's 15x15 mazes have 12


PLUS = """
*******
*** ***
*** ***
*     *
*** ***
*** ***
*******
"""
TEE = """
*******
*     *
*** ***
*** ***
*** ***
*** ***
*******
"""
RING = """
*****
*   *
* * *
*   *
*****
"""


def test_maze_stats_count_dead_ends_junctions_crossings_and_cycles():
    from roughnav.maze.stats import maze_stats

    plus = maze_stats(parse_dmlab(PLUS))  # two corridors crossing: 9 free tiles, 4 arm tips
    assert plus.dead_end_share == pytest.approx(4 / 9)
    assert plus.crossing_share == pytest.approx(1 / 9) and plus.junction_share == 0
    assert plus.cycles == 0 and plus.open_share == 0 and plus.far_share == 0
    assert np.isnan(plus.detour)  # no two tiles 5 apart: no detour to speak of
    tee = maze_stats(parse_dmlab(TEE))  # a corridor with a branch: 9 tiles, one junction
    assert tee.junction_share == pytest.approx(1 / 9)
    assert tee.dead_end_share == pytest.approx(3 / 9) and tee.crossing_share == 0
    ring = maze_stats(parse_dmlab(RING))  # a loop around one block
    assert ring.cycles == 1 and ring.dead_end_share == 0 and ring.junction_share == 0
    assert ring.mean_path == pytest.approx((1 + 1 + 2 + 2 + 3 + 3 + 4) / 7)


def test_maze_path_statistics_agree_with_a_breadth_first_search():
    from roughnav.maze import make_maze
    from roughnav.maze.stats import DETOUR_MIN, FAR, maze_stats

    maze = make_maze(13, 0, "paper")
    cells = [tuple(c) for c in maze.free_cells]
    pairs = []
    for i, a in enumerate(cells):
        dist = bfs(maze, a)
        pairs += [(dist[b], abs(a[0] - b[0]) + abs(a[1] - b[1])) for b in cells[i + 1 :]]
    path = np.array([p for p, _ in pairs])
    detours = [p / m for p, m in pairs if m >= DETOUR_MIN]
    stats = maze_stats(maze)
    assert stats.mean_path == pytest.approx(path.mean())
    assert stats.far_share == pytest.approx((path >= FAR).mean())
    assert stats.detour == pytest.approx(np.mean(detours))
    assert stats.detour > 1  # corridors never beat a straight line


def test_maze_stats_command_prints_each_set_beside_the_papers_mazes(capsys):
    import json

    from roughnav.cli import main
    from roughnav.maze.stats import PAPER_MAZE_STATS

    assert main(["maze", "stats", "paper:13:0-1", "9:0"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[0].startswith("| mazes | n | free |") and "detour" in lines[0]
    assert lines[2].startswith("| paper:13:0-1 | 2 |")
    assert lines[3].startswith("| the paper's 13x13 |") and "11.3" in lines[3]
    assert lines[4].startswith("| 9:0 | 1 |") and len(lines) == 5  # no paper row at 9x9
    assert main(["maze", "stats", "paper:17:0", "--json"]) == 0
    rows = json.loads(capsys.readouterr().out)
    assert rows[1]["mean_path"] == PAPER_MAZE_STATS[17]["mean_path"]
    gap = rows[0]["largest_difference"]
    assert gap["statistic"] in PAPER_MAZE_STATS[17] and isinstance(gap["relative"], float)
    assert main(["maze", "stats", "paper:14:0"]) == 2
    assert "maze size 14" in capsys.readouterr().err


def test_paper_style_mazes_are_deterministic_and_named_by_references():
    from roughnav.maze import make_maze
    from roughnav.pipeline.registry import count_mazes, maze_specs, resolve_maze_ref

    a, b = make_maze(15, 3, "paper"), make_maze(15, 3, "paper")
    assert (a.walls == b.walls).all() and a.name == "corridor-15-3"
    assert not (a.walls == make_maze(15, 4, "paper").walls).all()
    mazes = resolve_maze_ref("paper:15:3-4")
    assert [m.name for m in mazes] == ["corridor-15-3", "corridor-15-4"]
    assert resolve_maze_ref("labmaze:15:3")[0].name == resolve_maze_ref("15:3")[0].name
    assert count_mazes(["paper:13:0-4", "13:0"]) == 6
    assert maze_specs("paper:13:0,2") == [(13, 0, "paper"), (13, 2, "paper")]
    assert maze_specs("13:1") == [(13, 1)]
    with pytest.raises(RoughnavError, match="maze size 14"):
        resolve_maze_ref("paper:14:0")
