"""The named navigators (paper, authors), sampled landmarks, and the failure diagnosis."""

import json

import numpy as np
import pytest
import torch

from roughnav.envs import DiscreteMazeEnv
from roughnav.errors import RoughnavError
from roughnav.evaluation.methods import MethodSetup, navigator_for
from roughnav.evaluation.protocol import (
    EDGE_COLUMNS,
    BlockOutcome,
    EvaluationConfig,
    _block,
    edge_rows,
)
from roughnav.evaluation.tasks import Task
from roughnav.learned.cvae.model import CVAE
from roughnav.learned.cvae.train import CVAE_CONFIGS, CVAEGenerator
from roughnav.maze import parse_dmlab
from roughnav.planning import (
    GroundTruthGenerator,
    ScriptedController,
    TopologicalMap,
    navigate,
    run_lockstep,
)
from roughnav.report.failures import diagnose
from roughnav.roughmap import RoughMap

# A ring: two routes between (1,1) and (1,5); a dead end hangs below (3,3).
RING = parse_dmlab("*******\n*     *\n* *** *\n*     *\n*** ***\n*** ***\n*******\n", "ring.txt")
FAILING = frozenset({((1, 2), (1, 3))})


def run_block(navigator: dict, tasks, failing=FAILING, roughmap=None):
    """The protocol's own block loop on RING with a scripted controller failing on FAILING."""
    env = DiscreteMazeEnv(maze=RING)
    nav = navigator_for("discrete", dict(navigator))
    controller = ScriptedController(RING, env.panoramas, failing)
    setup = MethodSetup(controller, GroundTruthGenerator(RING, env.panoramas), nav)
    outcome = BlockOutcome(maze=RING, train_seed=0, distance=4, tasks=tuple(tasks))
    roughmap = roughmap or RoughMap.from_maze(RING)
    block = _block(outcome, setup, roughmap, env.panoramas, EvaluationConfig())
    return run_lockstep([block], controller)[0]


def tries(record, edge):
    return [reached for a, b, reached in record.attempts if (a, b) == edge]


TWICE = [Task(4, i, (1, 1), (1, 5)) for i in range(2)]


def test_the_paper_navigator_deletes_at_the_first_failure_and_rebuilds_per_task():
    nav = navigator_for("discrete", {"navigator": "paper"})
    assert (nav.max_failures, nav.persist_deletions, nav.landmark_z.value) == (0, False, "sample")
    first, second = run_block({"navigator": "paper"}, TWICE).records
    edge = ((1, 2), (1, 3))
    for record in (first, second):  # a fresh map each task: the edge is tried again, once
        assert record.success and tries(record, edge) == [False]
        assert record.deleted == [edge] and record.deleted_edges == 1
    assert first.steps == second.steps == 1 + 1 + 9  # one step, one bump, the way round


def test_the_authors_navigator_keeps_counting_across_a_block():
    nav = navigator_for("discrete", {"navigator": "authors"})
    assert (nav.max_failures, nav.persist_deletions) == (10, True)
    first, second = run_block({"navigator": "authors"}, TWICE).records
    edge = ((1, 2), (1, 3))
    assert tries(first, edge) == [False] * 11 and first.deleted == [edge]
    assert tries(second, edge) == [] and second.deleted == []  # the deletion persisted
    assert first.steps == 1 + 11 + 9 and second.steps == 8
    # A method option overrides its navigator's setting; the label says so.
    changed = navigator_for("discrete", {"navigator": "authors", "max_failures": 2})
    assert changed.max_failures == 2 and changed.profile == "authors+changes"
    assert navigator_for("continuous", {"navigator": "authors"}).max_failures == 3


def test_retry_exploration_breaks_an_identical_repeat():
    edge = ((1, 2), (1, 3))
    greedy = run_block({"navigator": "authors"}, TWICE[:1]).records[0]
    explore = run_block({"navigator": "authors", "retry_epsilon": 1.0}, TWICE[:1]).records[0]
    assert not any(tries(greedy, edge))
    outcomes = tries(explore, edge)
    assert not outcomes[0] and any(outcomes[1:])  # a random retry got through the bad edge
    again = run_block({"navigator": "authors", "retry_epsilon": 1.0}, TWICE[:1]).records[0]
    assert again.attempts == explore.attempts  # seeded per episode


@pytest.mark.parametrize(
    "options, message",
    [
        ({"navigator": "fast"}, "unknown navigator 'fast': use one of paper, authors"),
        ({"max_failures": -1}, "max_failures -1 must be >= 0"),
        ({"retry_epsilon": 2.0}, "retry_epsilon 2.0 must be in [0, 1]"),
        (
            {"landmark_z": "mean"},
            "unknown landmark_z 'mean': use one of checkpoint, zero, sample, zero-first",
        ),
    ],
)
def test_bad_navigator_options_are_one_line_errors(options, message):
    with pytest.raises(RoughnavError, match=message.replace("[", r"\[").replace("]", r"\]")):
        navigator_for("discrete", dict(options))


def test_sampled_landmarks_differ_between_requests_and_z_zero_ones_do_not():
    torch.manual_seed(0)
    generator = CVAEGenerator(CVAE(CVAE_CONFIGS["default"].arch), CVAE_CONFIGS["default"])
    roughmap = RoughMap.from_maze(RING)
    assert not generator.samples_z  # the default CVAE decodes at z = 0 ...
    sampled = generator.with_z("sample")  # ... unless the navigator asks for z ~ N(0, I)
    rng = np.random.default_rng(0)
    a = sampled.landmark(roughmap, (1, 1), rng=rng)
    b = sampled.landmark(roughmap, (1, 1), rng=rng)
    assert a.shape == (8, 32, 32, 3) and not np.array_equal(a, b)
    # The same episode seed gives the same draws.
    again = sampled.landmark(roughmap, (1, 1), rng=np.random.default_rng(0))
    assert np.array_equal(a, again)
    zero = generator.with_z("zero")
    assert np.array_equal(zero.landmark(roughmap, (1, 1)), zero.landmark(roughmap, (1, 1)))


class Bumper:
    """A controller that records the goal panoramas it is given and always bumps a wall."""

    def __init__(self, action: int) -> None:
        self.action, self.goals = action, []

    def act(self, observations, goals, keys):
        self.goals.extend(np.array(g) for g in goals)
        return np.full(len(goals), self.action)

    def reach_probability(self, observations, goals, keys):
        return None


def test_zero_first_decodes_the_first_attempt_at_zero_and_each_retry_at_a_fresh_z():
    torch.manual_seed(0)
    generator = CVAEGenerator(CVAE(CVAE_CONFIGS["default"].arch), CVAE_CONFIGS["default"])
    env = DiscreteMazeEnv(maze=RING)
    roughmap = RoughMap.from_maze(RING)
    start = (1, 1)
    bump = next(a for a in range(4) if RING.step(start, a) == start)

    def run(z: str) -> tuple[Bumper, object]:
        nav = navigator_for("discrete", {"navigator": "authors", "landmark_z": z})
        controller = Bumper(bump)
        episode = navigate(env, TopologicalMap(roughmap), generator.with_z(z), nav, start, (1, 5))
        return controller, run_lockstep([episode], controller)[0]

    controller, record = run("zero-first")
    first_edge = record.attempts[0][:2]
    on_first = [i for i, (a, b, _) in enumerate(record.attempts) if (a, b) == first_edge]
    assert on_first == list(range(11)) and first_edge in record.deleted  # 11 tries, then deleted
    zero = generator.with_z("zero").landmark(roughmap, first_edge[1])
    goals = [controller.goals[i] for i in on_first]
    assert np.array_equal(goals[0], zero)  # the first try: the z = 0 image
    retries = {g.tobytes() for g in goals[1:]}
    assert len(retries) == 10 and zero.tobytes() not in retries  # each retry a new image
    # The next edge's first try is at z = 0 again.
    second_edge = record.attempts[11][:2]
    assert second_edge != first_edge
    second_zero = generator.with_z("zero").landmark(roughmap, second_edge[1])
    assert np.array_equal(controller.goals[11], second_zero)
    # With z = 0 throughout, every try at the edge is the same image.
    same, _ = run("zero")
    assert all(np.array_equal(g, zero) for g in same.goals[:11])


def test_the_failure_record_names_the_failing_edge_and_the_outcome():
    block = run_block({"navigator": "paper"}, TWICE[:1])
    record = block.records[0]
    assert record.outcome == "goal"
    rows = edge_rows(RING, RoughMap.from_maze(RING), record, {"method": "scripted"})
    bad = [r for r in rows if (r["src"], r["dst"]) == ("1,2", "1,3")]
    assert bad == [
        {
            "method": "scripted",
            "src": "1,2",
            "dst": "1,3",
            "attempts": 1,
            "successes": 0,
            "lost_attempts": 0,
            "lost_successes": 0,
            "deleted": True,
            "traversable": True,
            "patch_wrong": False,
        }
    ]
    assert all(r["successes"] == r["attempts"] for r in rows if r is not bad[0])
    # No other way out of a dead end: the episode ends with no path, naming the edge.
    stuck = run_block(
        {"navigator": "paper"}, [Task(4, 0, (1, 3), (5, 3))], failing={((3, 3), (4, 3))}
    ).records[0]
    assert stuck.outcome == "no-path" and stuck.deleted == [((3, 3), (4, 3))]


def test_a_fake_corridor_is_a_true_deletion_and_a_wrong_patch():
    occupancy = RING.walls.astype(np.uint8)
    occupancy[2, 2:5] = 0  # the rough map shows a corridor through the ring's middle
    roughmap = RoughMap(occupancy)
    block = run_block({"navigator": "paper"}, [Task(2, 0, (1, 3), (3, 3))], (), roughmap)
    record = block.records[0]
    assert record.success
    rows = edge_rows(RING, roughmap, record, {"method": "scripted"})
    fake = [r for r in rows if r["dst"] == "2,3"]
    assert fake and all(r["deleted"] and not r["traversable"] and r["patch_wrong"] for r in fake)


def test_the_diagnosis_counts_outcomes_edges_and_false_deletions():
    import pandas as pd

    block = run_block({"navigator": "paper"}, TWICE)
    base = {"method": "m", "maze_size": 7, "maze": "ring", "train_seed": 0, "distance": 4}
    edges = pd.DataFrame(
        [
            row
            for i, record in enumerate(block.records)
            for row in edge_rows(RING, RoughMap.from_maze(RING), record, {**base, "task": i})
        ]
    )
    results = pd.DataFrame(
        [{**base, "task": i, "outcome": r.outcome} for i, r in enumerate(block.records)]
    )
    found = diagnose(results, edges)
    assert found.outcomes.loc[0, ["goal", "budget", "no-path"]].tolist() == [1.0, 0.0, 0.0]
    every = found.edges[found.edges.patch == "all"].iloc[0]
    attempts = sum(len(r.attempts) for r in block.records)
    assert every.attempts == attempts and every.successes == attempts - 2
    deletions = found.deletions.iloc[0]
    assert (deletions.deletions, deletions.false_deletions, deletions.false_rate) == (2, 2, 1.0)
    assert found.histogram.edges.sum() == len(found.per_edge[found.per_edge.traversable])
    assert found.histogram.set_index("bin").loc["0.0-0.2", "edges"] == 1  # the failing edge


def test_the_block_table_shows_deletions_kept_across_a_block():
    """A controller that always fails the only way into RING's dead end: the authors'
    navigator deletes it in the block's first task and every later task has no route; the
    paper's rebuilds the map per task, so no task starts without one."""
    import pandas as pd

    failing = frozenset({((3, 3), (4, 3))})
    tasks = [Task(4, i, (1, 1), (5, 3)) for i in range(8)]
    base = {"method": "m", "maze": "ring", "train_seed": 0, "distance": 4}
    tables = {}
    for name in ("authors", "paper"):
        records = run_block({"navigator": name}, tasks, failing).records
        results = pd.DataFrame(
            [{**base, "task": i, "outcome": r.outcome} for i, r in enumerate(records)]
        )
        edges = pd.DataFrame(columns=list(EDGE_COLUMNS))
        tables[name] = diagnose(results, edges)
    authors = tables["authors"].blocks.set_index("part")
    assert authors.episodes.tolist() == [2, 2, 2, 2]
    assert authors["no-route"].tolist() == [0.5, 1.0, 1.0, 1.0]  # task 0 cut the bridge
    assert authors.loc[1, "no-path"] == 0.5
    paper = tables["paper"].blocks.set_index("part")
    assert paper["no-route"].tolist() == [0.0] * 4 and paper["no-path"].tolist() == [1.0] * 4
    summary = tables["authors"].summary()
    assert (summary["m/no_route_first_part"], summary["m/no_route_last_part"]) == (0.5, 1.0)


def test_cli_evaluate_takes_paper_style_mazes(capsys):
    import json

    from roughnav.cli import main

    args = ["evaluate", "--method", "scripted", "--mazes", "paper:9:0", "--distances", "1,3"]
    assert main([*args, "--tasks", "3", "--navigator", "paper", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["mazes"] == ["corridor-9-0"]


def test_an_attempt_after_a_failed_way_back_is_recorded_as_lost():
    room = parse_dmlab("*******\n*     *\n*     *\n*     *\n*******\n", "room.txt")
    env = DiscreteMazeEnv(maze=room)
    # (2,2) -> (2,3) fails with a move off to another free neighbour (no wall to bump), and
    # the way back from there fails too: the robot's next attempt starts off its belief.
    failing = {((2, 2), (2, 3))}
    controller = ScriptedController(room, env.panoramas, failing)
    wrong = room.step((2, 2), controller._failure_action((2, 2), _move((2, 2), (2, 3))))
    assert wrong not in ((2, 2), (2, 3))
    controller = ScriptedController(room, env.panoramas, failing | {(wrong, (2, 2))})
    nav = navigator_for("discrete", {"navigator": "authors"})
    setup = MethodSetup(controller, GroundTruthGenerator(room, env.panoramas), nav)
    tasks = (Task(2, 0, (2, 2), (2, 4)),)
    outcome = BlockOutcome(maze=room, train_seed=0, distance=2, tasks=tasks)
    block = _block(outcome, setup, RoughMap.from_maze(room), env.panoramas, EvaluationConfig())
    record = run_lockstep([block], controller)[0].records[0]
    assert record.attempts[0] == ((2, 2), (2, 3), False) and record.lost[0] is False
    assert record.lost[1] is True and record.attempts[1][0] == (2, 2)
    assert len(record.lost) == len(record.attempts)
    rows = edge_rows(room, RoughMap.from_maze(room), record, {"method": "scripted"})
    assert sum(r["lost_attempts"] for r in rows) == sum(record.lost)
    assert all(r["lost_successes"] <= r["lost_attempts"] <= r["attempts"] for r in rows)
    base = {"maze_size": 7, "maze": "room", "train_seed": 0, "distance": 2, "task": 0}
    import pandas as pd

    edges = pd.DataFrame([{**row, **base} for row in rows])
    results = pd.DataFrame([{**base, "method": "scripted", "outcome": record.outcome}])
    belief = diagnose(results, edges).belief.iloc[0]
    assert belief.lost == sum(record.lost) and belief.lost_share == belief.lost / len(record.lost)


def _move(a, b):
    from roughnav.maze import MOVES

    return MOVES.index((b[0] - a[0], b[1] - a[1]))


def test_a_rough_map_without_a_route_ends_no_route_not_no_path():
    occupancy = RING.walls.astype(np.uint8)
    occupancy[4, 3] = 1  # a fake wall across the only way down to (5,3)
    block = run_block(
        {"navigator": "authors"}, [Task(4, 0, (1, 3), (5, 3))], (), RoughMap(occupancy)
    )
    record = block.records[0]
    assert record.outcome == "no-route" and record.steps == 0 and record.initial_plan is None
    import pandas as pd

    results = pd.DataFrame([{"method": "m", "distance": 4, "outcome": record.outcome}])
    row = diagnose(results, pd.DataFrame(columns=list(EDGE_COLUMNS))).outcomes.iloc[0]
    assert (row["no-route"], row["no-path"], row["goal"]) == (1.0, 0.0, 0.0)


def test_wall_cost_routes_through_a_fake_wall_and_learns_the_cell_is_free():
    occupancy = RING.walls.astype(np.uint8)
    occupancy[4, 3] = 1  # the same fake wall across the only way down to (5,3)
    task = [Task(4, 0, (1, 3), (5, 3))]
    options = {"navigator": "authors", "wall_cost": 5}
    block = run_block(options, task, (), RoughMap(occupancy))
    record = block.records[0]
    assert record.success and record.outcome == "goal"
    assert (4, 3) in record.initial_plan and record.steps == 8 and record.deleted == []
    # The reached believed wall joined the kept map as a known-free node.
    assert (4, 3) in block.topomap.nodes
    assert navigator_for("discrete", dict(options)).profile == "authors+changes"


def test_a_true_wall_tried_under_wall_cost_is_deleted_at_its_first_failure():
    # (2,3) and (2,4) are real walls: through one, (1,3) -> (3,3) costs 3 or 5 at
    # wall_cost 2, around the ring 6; each is tried once and deleted, then the ring.
    task = [Task(2, 0, (1, 3), (3, 3))]
    cheap = run_block({"navigator": "authors", "wall_cost": 2}, task, ()).records[0]
    walls = [((1, 3), (2, 3)), ((1, 4), (2, 4))]
    assert [tries(cheap, edge) for edge in walls] == [[False], [False]]  # authors allows 11
    assert cheap.deleted == walls and cheap.success and cheap.steps == 8
    # A wall dearer than the detour is never tried; without wall_cost walls are not nodes.
    dear = run_block({"navigator": "authors", "wall_cost": 10}, task, ()).records[0]
    paper = run_block({"navigator": "authors"}, task, ()).records[0]
    for record in (dear, paper):
        assert record.success and record.deleted == [] and record.steps == 6
        assert not any((2, 3) in plan for plan in record.plans)


@pytest.mark.parametrize("value", [0.5, "cheap", True])
def test_a_bad_wall_cost_is_a_one_line_error(value):
    with pytest.raises(RoughnavError, match=f"wall_cost {value!r} must be a number >= 1"):
        navigator_for("discrete", {"wall_cost": value})


def test_cli_evaluate_takes_a_wall_cost_and_a_noise_seed(capsys):
    from roughnav.cli import main

    args = ["evaluate", "--method", "scripted", "--mazes", "paper:9:0", "--noise", "0.3"]
    args += ["--distances", "1,3", "--tasks", "4", "--json"]
    runs = {}
    for extra in ([], ["--wall-cost", "1000"], ["--noise-seed", "1"]):
        assert main([*args, *extra]) == 0
        runs[tuple(extra)] = json.loads(capsys.readouterr().out)["success_by_distance"]
    assert all(set(run) == {"1", "3"} for run in runs.values())
    plain, walls = runs[()], runs[("--wall-cost", "1000")]
    assert all(walls[d] >= plain[d] for d in plain)  # a fallback only ever adds routes
    assert main([*args, "--wall-cost", "0.5"]) != 0
    assert "wall_cost 0.5 must be a number >= 1" in capsys.readouterr().err
    assert main(["evaluate", "--method", "random", "--mazes", "7:0", "--wall-cost", "5"]) != 0
    assert "--wall-cost applies to --method scripted" in capsys.readouterr().err


def test_cli_evaluate_takes_the_navigator_options_one_by_one(capsys, tmp_path):
    import pandas as pd

    from roughnav.cli import main

    args = ["evaluate", "--method", "scripted", "--mazes", "paper:9:0", "--fail-edges", "0.3"]
    args += ["--distances", "1,3,5", "--tasks", "6", "--navigator", "authors", "--json"]
    attempts = {}
    for extra in (["--keep-map"], ["--fresh-map"], ["--keep-map", "--max-failures", "0"]):
        folder = tmp_path / "-".join(extra)
        assert main([*args, *extra, "--diagnose", str(folder)]) == 0
        capsys.readouterr()
        attempts[extra[-1]] = pd.read_csv(folder / "edges.csv").attempts.sum()
    # A kept map never tries a deleted edge again; deleting at the first failure tries less.
    assert attempts["--fresh-map"] > attempts["--keep-map"] > attempts["0"]
    assert main(["evaluate", "--method", "random", "--mazes", "7:0", "--fresh-map"]) != 0
    assert "--keep-map/--fresh-map applies to --method scripted" in capsys.readouterr().err
    # Random actions on retries get a scripted failure across where the greedy retry cannot.
    success = {}
    for extra in ([], ["--retry-epsilon", "0.5"]):
        assert main([*args, "--fresh-map", *extra]) == 0
        by_distance = json.loads(capsys.readouterr().out)["success_by_distance"]
        success[len(extra)] = sum(by_distance.values())
    assert success[2] > success[0]
    assert main([*args, "--landmark-z", "zero"]) != 0
    assert "--landmark-z applies to --method our-oracle or our-pred" in capsys.readouterr().err
