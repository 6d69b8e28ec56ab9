import numpy as np
import pytest

from roughnav.envs import ContinuousMazeEnv, DiscreteMazeEnv
from roughnav.maze import generate_maze, parse_dmlab
from roughnav.planning import (
    GroundTruthGenerator,
    NavigatorConfig,
    Planner,
    RandomController,
    ReachSignal,
    ScriptedController,
    TopologicalMap,
    navigate,
    run_lockstep,
)
from roughnav.roughmap import RoughMap

# A ring: two routes between (1,1) and (1,5); a dead-end corridor hangs below (3,3).
RING = parse_dmlab("*******\n*     *\n* *** *\n*     *\n*** ***\n*** ***\n*******\n", "ring.txt")
# An open 5x5 room: from its centre no wall is adjacent.
ROOM = parse_dmlab("*******\n" + "*     *\n" * 5 + "*******\n", "room.txt")


def run_episode(maze, start, goal, failing=(), roughmap=None, **config):
    env = DiscreteMazeEnv(maze=maze)
    roughmap = roughmap or RoughMap.from_maze(maze)
    nav = NavigatorConfig(**config)
    topomap = TopologicalMap(roughmap, nav.max_failures)
    controller = ScriptedController(maze, env.panoramas, failing)
    generator = GroundTruthGenerator(maze, env.panoramas)
    record = run_lockstep([navigate(env, topomap, generator, nav, start, goal)], controller)[0]
    return record, topomap


def test_topological_map_plans_and_deletes_after_max_failures():
    topomap = TopologicalMap(RoughMap.from_maze(RING), max_failures=2)
    assert topomap.shortest_path((1, 1), (1, 5)) == [(1, 1), (1, 2), (1, 3), (1, 4), (1, 5)]
    assert topomap.next_landmark((1, 1), (1, 5)) == (1, 2)
    assert not topomap.record_failure((1, 1), (1, 2))
    assert not topomap.record_failure((1, 1), (1, 2))
    assert topomap.record_failure((1, 1), (1, 2))  # the third failure is more than 2
    assert not topomap.has_edge((1, 1), (1, 2)) and topomap.has_edge((1, 2), (1, 1))
    assert topomap.next_landmark((1, 1), (1, 5)) == (2, 1)  # the other way round the ring
    export = topomap.export()
    assert ((1, 1), (1, 2)) in export.deleted and ((1, 2), (1, 1)) in export.edges
    assert len(export.nodes) == len(RING.free_cells)


def test_perfect_instruments_succeed_at_every_reachable_distance():
    maze = generate_maze(11, 3)
    env = DiscreteMazeEnv(maze=maze)
    controller = ScriptedController(maze, env.panoramas)
    generator = GroundTruthGenerator(maze, env.panoramas)
    roughmap = RoughMap.from_maze(maze)
    cells = [tuple(int(v) for v in c) for c in maze.free_cells]
    rng = np.random.default_rng(0)
    episodes, distances = [], []
    for _ in range(40):
        a, b = rng.choice(len(cells), size=2, replace=False)
        start, goal = cells[a], cells[b]
        distances.append(maze.distance(start, goal))
        topomap = TopologicalMap(roughmap)
        envs = DiscreteMazeEnv(maze=maze, panoramas=env.panoramas)
        episodes.append(navigate(envs, topomap, generator, NavigatorConfig(), start, goal))
    records = run_lockstep(episodes, controller)
    assert all(r.success for r in records)
    assert [r.steps for r in records] == distances  # optimal: one step per tile


def test_dynamic_map_replans_around_a_failing_edge():
    failing = {((1, 2), (1, 3))}
    record, topomap = run_episode(RING, (1, 1), (1, 5), failing, max_failures=1)
    assert record.success and record.replans == 2 and record.deleted_edges == 1
    assert not topomap.has_edge((1, 2), (1, 3))
    assert (1, 3) in record.failed_landmarks
    # One step to (1,2), two bumps there, then back through (1,1) and round: 1 + 2 + 9.
    assert record.steps == 1 + 2 + 9
    open_loop, _ = run_episode(RING, (1, 1), (1, 5), failing, planner=Planner.OPEN_LOOP)
    assert not open_loop.success and open_loop.steps == 100 and open_loop.outcome == "budget"


def test_dynamic_map_fails_cleanly_without_another_route():
    failing = {((3, 3), (4, 3))}
    record, _ = run_episode(RING, (1, 3), (5, 3), failing, max_failures=2)
    assert not record.success and record.outcome == "no-path"
    assert record.steps < 100 and record.deleted_edges == 1


def test_dynamic_map_recovers_from_fake_corridors():
    # The rough map shows a fake corridor through the ring's middle wall at (2,3).
    occupancy = RING.walls.astype(np.uint8)
    occupancy[2, 2:5] = 0
    roughmap = RoughMap(occupancy)
    record, topomap = run_episode(RING, (1, 3), (3, 3), roughmap=roughmap, max_failures=1)
    assert record.success and record.deleted_edges >= 1
    assert record.initial_plan == [(1, 3), (2, 3), (3, 3)]
    assert (2, 3) in record.failed_landmarks
    open_loop, _ = run_episode(RING, (1, 3), (3, 3), roughmap=roughmap, planner=Planner.OPEN_LOOP)
    assert not open_loop.success


def test_budget_counts_the_way_back():
    # From the room's centre a failed move lands on another cell, so each failure costs a
    # step out and a step back; the edge goes after 2 failures, then 3 steps round it.
    record, _ = run_episode(ROOM, (3, 3), (3, 4), {((3, 3), (3, 4))}, max_failures=1)
    assert record.success
    assert record.steps == 2 * 2 + 3
    assert len(record.trajectory) == record.steps + 1
    capped, _ = run_episode(ROOM, (3, 3), (3, 4), {((3, 3), (3, 4))}, max_failures=50, budget=9)
    assert not capped.success and capped.steps == 9


def test_deletions_persist_across_a_block_when_asked():
    failing = {((1, 2), (1, 3))}
    for persist, second_steps in ((True, 8), (False, 12)):
        env = DiscreteMazeEnv(maze=RING)
        nav = NavigatorConfig(max_failures=1, persist_deletions=persist)
        controller = ScriptedController(RING, env.panoramas, failing)
        generator = GroundTruthGenerator(RING, env.panoramas)
        topomap = TopologicalMap(RoughMap.from_maze(RING), 1)

        def block(topomap=topomap, nav=nav, env=env, generator=generator):
            records = []
            for _ in range(2):
                tm = topomap if nav.persist_deletions else TopologicalMap(topomap.roughmap, 1)
                records.append((yield from navigate(env, tm, generator, nav, (1, 1), (1, 5))))
            return records

        first, second = run_lockstep([block()], controller)[0]
        assert first.steps == 12 and second.steps == second_steps


def test_pred_reach_signal_matches_oracle_with_the_scripted_head():
    failing = {((1, 2), (1, 3))}
    oracle, _ = run_episode(RING, (1, 1), (1, 5), failing, max_failures=1)
    pred, _ = run_episode(
        RING, (1, 1), (1, 5), failing, max_failures=1, reach_signal=ReachSignal.PRED
    )
    assert (pred.success, pred.steps, pred.trajectory) == (
        oracle.success,
        oracle.steps,
        oracle.trajectory,
    )


def test_pred_needs_a_reach_head():
    env = DiscreteMazeEnv(maze=RING)
    nav = NavigatorConfig(reach_signal=ReachSignal.PRED)
    episode = navigate(
        env,
        TopologicalMap(RoughMap.from_maze(RING)),
        GroundTruthGenerator(RING, env.panoramas),
        nav,
        (1, 1),
        (1, 5),
    )
    with pytest.raises(ValueError, match="needs a controller with a reach head"):
        run_lockstep([episode], RandomController())


def test_no_map_ablation_uses_the_final_goal_directly():
    record, _ = run_episode(RING, (1, 1), (3, 5), planner=Planner.NONE)
    assert record.success and record.steps == 6 and record.initial_plan is None


def test_navigator_runs_on_the_continuous_env():
    # Off the tile centre under one wall theme, a corridor's places look alike: the scripted
    # instrument is handed the true cells (CellController), it does not recognise them.
    corridor = parse_dmlab("*******\n*     *\n*******\n", "corridor.txt")
    env = ContinuousMazeEnv(maze=corridor)
    nav = NavigatorConfig(steps_per_landmark=20, max_failures=3, budget=100)
    controller = ScriptedController(corridor, env.panoramas)
    generator = GroundTruthGenerator(corridor, env.panoramas)
    topomap = TopologicalMap(RoughMap.from_maze(corridor), nav.max_failures)
    record = run_lockstep([navigate(env, topomap, generator, nav, (1, 1), (1, 3))], controller)[0]
    env.close()
    assert record.steps <= 100 and len(record.trajectory) == record.steps + 1
    assert record.success
