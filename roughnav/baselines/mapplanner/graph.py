"""Map Planner's landmark graph and planner (Huang, Liu and Su 2019; docs/field-notes.md), in numpy.

Everything here takes a distance table or a distance function, so it can be checked against a
hand-built one: landmarks by farthest-point sampling, edge weights read from the value, edges
past the clip cut (each node keeps its nearest incoming edge, the goal has no outgoing edge),
max-plus value iteration to the goal, and the next subgoal drawn from a softmax.
"""

from __future__ import annotations

import numpy as np


def farthest_point_sampling(points: np.ndarray, n: int, rng: np.random.Generator) -> np.ndarray:
    """Indices of n points, each the farthest (L2) from those picked before; a random first."""
    points = np.asarray(points, dtype=np.float64)
    n = min(n, len(points))
    picked = [int(rng.integers(len(points)))]
    nearest = np.linalg.norm(points - points[picked[0]], axis=1)
    for _ in range(n - 1):
        i = int(np.argmax(nearest))
        picked.append(i)
        nearest = np.minimum(nearest, np.linalg.norm(points - points[i], axis=1))
    return np.array(picked)


def select_landmarks(
    achieved: np.ndarray, initial_sample: int, n_landmarks: int, rng: np.random.Generator
) -> np.ndarray:
    """Landmarks from achieved goals: a random subset of initial_sample, then FPS to n."""
    achieved = np.asarray(achieved, dtype=np.float64)
    subset = rng.choice(len(achieved), size=min(initial_sample, len(achieved)), replace=False)
    pool = achieved[np.sort(subset)]
    return pool[farthest_point_sampling(pool, n_landmarks, rng)]


def clip_edges(weights: np.ndarray, clip: float, goal: int | None = None) -> np.ndarray:
    """Cut edges longer than clip, keeping each node's nearest incoming edge (inf = no edge).

    ``weights[i, j]`` is the estimated steps from node i to node j. The goal node, if given,
    has no outgoing edges. Self-loops are removed.
    """
    w = np.array(weights, dtype=np.float64)
    np.fill_diagonal(w, np.inf)
    if goal is not None:
        w[goal, :] = np.inf
    nearest_in = np.argmin(w, axis=0)
    keep = w <= clip
    has_in = np.isfinite(w[nearest_in, np.arange(len(w))])
    cols = np.arange(len(w))[has_in]
    keep[nearest_in[has_in], cols] = True
    return np.where(keep, w, np.inf)


def value_iteration(weights: np.ndarray, goal: int, iterations: int) -> np.ndarray:
    """Steps from every node to the goal after `iterations` max-plus (Bellman) rounds."""
    n = len(weights)
    to_goal = np.full(n, np.inf)
    to_goal[goal] = 0.0
    for _ in range(iterations):
        through = np.min(weights + to_goal[None, :], axis=1)
        updated = np.minimum(to_goal, through)
        if np.array_equal(updated, to_goal):
            break
        to_goal = updated
    return to_goal


def choose_subgoal(
    to_nodes: np.ndarray,
    to_goal: np.ndarray,
    goal: int,
    goal_near: float,
    heat: float,
    rng: np.random.Generator,
) -> int:
    """The next subgoal node: the goal when it is near, else a softmax draw over routes.

    ``to_nodes[i]`` is the estimated steps from the robot to node i and ``to_goal[i]`` from
    node i to the goal; a route's score is their sum, drawn with probability
    exp(-score / heat).
    """
    if to_nodes[goal] <= goal_near:
        return goal
    score = to_nodes + to_goal
    finite = np.isfinite(score)
    if not finite.any():
        return goal
    logits = np.where(finite, -(score - score[finite].min()) / max(heat, 1e-8), -np.inf)
    p = np.exp(logits)
    return int(rng.choice(len(p), p=p / p.sum()))


def shortest_route(weights: np.ndarray, start: int, goal: int) -> list[int] | None:
    """Node sequence of the cheapest route (for tests and figures), or None."""
    from scipy.sparse.csgraph import dijkstra

    finite = np.where(np.isfinite(weights), weights, 0.0)
    dist, pred = dijkstra(finite, indices=start, return_predecessors=True)
    if not np.isfinite(dist[goal]):
        return None
    route = [goal]
    while route[-1] != start:
        route.append(int(pred[route[-1]]))
    return route[::-1]
