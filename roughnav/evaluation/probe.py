"""The landmark probe: a controller's one-step calls on every edge of a maze, with the
landmarks a method's navigator would ask for (the diagnosis, without navigating).

For every directed edge (n -> c) of the true maze, one landmark of c is drawn from the
method's generator (decoded, retrieved or true, from the rough map the navigator holds), and
the controller is asked from the true view at n:

- ``step``: does the greedy action from n move into c (one tile, the discrete env)?
- ``reach_at_goal`` (pred): does the reach head say "reached" at c (above the threshold)?
- ``reach_at_source`` (pred): does it say "reached" at n already (a false arrival)?
- ``goal_dependent``: over the cells with two or more neighbours, the share where the greedy
  action differs between neighbour landmarks. A controller whose Q-values have stopped
  seeing the goal (a dead encoder, or a value learned without the goal-conditioned
  advantage) picks one action whatever the landmark and reads 0 here, while its ``step``
  rate can still sit near chance, or above it where the maze's corridors favour that action.

A navigated edge needs all three to go right (a step into c, "reached" there, not before), so
the probe separates what a success rate alone mixes: an oracle method's per-edge failures are
the step, a pred method's are the step or the reach head, and the probe says which, in
seconds rather than an evaluation's minutes.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from roughnav.maze.core import MOVES, Maze
from roughnav.roughmap import RoughMap


@dataclass(frozen=True)
class ProbeResult:
    """Per-edge outcomes of the probe, one row per directed edge of the true maze."""

    sources: np.ndarray
    """(E, 2) the cell the robot is at."""
    targets: np.ndarray
    """(E, 2) the landmark's cell, a true neighbour."""
    step: np.ndarray
    """(E,) bool: the greedy action moves from the source into the target."""
    reach_at_goal: np.ndarray | None
    """(E,) bool, pred only: the reach head says reached at the target."""
    reach_at_source: np.ndarray | None
    """(E,) bool, pred only: the reach head says reached at the source (too early)."""
    wrong_patch: np.ndarray
    """(E,) bool: the rough map's 3x3 patch of the target differs from the true one."""
    action: np.ndarray | None = None
    """(E,) the greedy action chosen at the source for the target's landmark."""

    def goal_dependent(self) -> float:
        """Share of sources with two or more edges whose greedy actions are not all one."""
        if self.action is None:
            return float("nan")
        chosen: dict[tuple[int, int], set[int]] = {}
        count: dict[tuple[int, int], int] = {}
        pairs = zip(map(tuple, self.sources.tolist()), self.action.tolist(), strict=True)
        for source, action in pairs:
            chosen.setdefault(source, set()).add(int(action))
            count[source] = count.get(source, 0) + 1
        several = [s for s, n in count.items() if n >= 2]
        return float(np.mean([len(chosen[s]) > 1 for s in several])) if several else float("nan")

    def summary(self) -> dict[str, float]:
        """Rates over the edges (and the edges whose landmark patch is wrong, under noise)."""
        out = {"edges": float(len(self.step)), "step": float(self.step.mean())}
        crossed = self.step
        if self.reach_at_goal is not None and self.reach_at_source is not None:
            out["reach_at_goal"] = float(self.reach_at_goal.mean())
            out["reach_at_source"] = float(self.reach_at_source.mean())
            crossed = self.step & self.reach_at_goal & ~self.reach_at_source
        out["edge"] = float(crossed.mean())
        if self.action is not None:
            out["goal_dependent"] = self.goal_dependent()
        out["wrong_patch"] = float(self.wrong_patch.mean())
        if self.wrong_patch.any() and not self.wrong_patch.all():
            out["edge_exact_patch"] = float(crossed[~self.wrong_patch].mean())
            out["edge_wrong_patch"] = float(crossed[self.wrong_patch].mean())
        return out


def directed_edges(maze: Maze) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(sources, targets, actions): every move between free 4-neighbours of the true maze."""
    sources, targets, actions = [], [], []
    for r, c in maze.free_cells:
        for action, (dr, dc) in enumerate(MOVES):
            if maze.is_free((r + dr, c + dc)):
                sources.append((r, c))
                targets.append((r + dr, c + dc))
                actions.append(action)
    return np.array(sources), np.array(targets), np.array(actions)


def draw_landmark(
    generator: Any, roughmap: RoughMap, cell: tuple[int, int], rng: np.random.Generator
) -> np.ndarray:
    """One landmark panorama of cell, drawn as the navigator draws it (a sampled z or a
    retrieval draw from rng; a deterministic generator ignores it)."""
    if getattr(generator, "takes_rng", False) or getattr(generator, "samples_z", False):
        return generator.landmark(roughmap, cell, rng=rng)
    return generator.landmark(roughmap, cell)


def probe_landmarks(
    controller: Any,
    generator: Any,
    maze: Maze,
    roughmap: RoughMap,
    panoramas: np.ndarray,
    seed: int = 0,
    reach_threshold: float = 0.5,
    batch: int = 256,
) -> ProbeResult:
    """The probe of one controller and landmark source on every directed edge of the maze."""
    sources, targets, actions = directed_edges(maze)
    rng = np.random.default_rng([seed, int(maze.digest[:8], 16)])
    goals = np.stack([draw_landmark(generator, roughmap, tuple(t), rng) for t in targets])
    index = maze.cell_index
    at_source = panoramas[[index[tuple(s)] for s in sources]]
    at_target = panoramas[[index[tuple(t)] for t in targets]]
    keys = [0] * len(sources)
    if hasattr(controller, "act_from_cells"):  # an instrument, handed true cells as navigating
        cells = [tuple(int(v) for v in s) for s in sources]
        chosen = controller.act_from_cells(cells, [tuple(int(v) for v in t) for t in targets], keys)
    else:
        chosen = np.concatenate(
            [
                controller.act(at_source[i : i + batch], goals[i : i + batch], keys[i : i + batch])
                for i in range(0, len(sources), batch)
            ]
        )
    reach_goal = reach_source = None
    if getattr(controller, "has_reach_head", False):
        reach_goal, reach_source = (
            np.concatenate(
                [
                    controller.reach_probability(
                        obs[i : i + batch], goals[i : i + batch], keys[i : i + batch]
                    )
                    for i in range(0, len(sources), batch)
                ]
            )
            > reach_threshold
            for obs in (at_target, at_source)
        )
    exact = RoughMap.from_maze(maze).patches
    wrong = np.array(
        [not np.array_equal(exact[r, c], roughmap.patches[r, c]) for r, c in targets], dtype=bool
    )
    chosen = np.asarray(chosen)
    return ProbeResult(
        sources, targets, chosen == actions, reach_goal, reach_source, wrong, action=chosen
    )
