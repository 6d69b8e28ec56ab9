"""Why navigation fails: outcomes per distance, per-edge success, false deletions.

Read from an evaluation's two tables: the per-episode results (``outcome``: goal, budget,
no-path, no-route) and the per-episode edge table (``roughnav.evaluation.protocol.EDGE_COLUMNS``).

- outcomes: the share of episodes ending each way, per method and distance;
- blocks: the same shares by an episode's place in its block (quarters of the block's tasks,
  in the order they ran): a no-route share that grows through a block is deletions kept
  across its tasks (the ``authors`` navigator); with a fresh map per task only the rough map
  leaves a task without a route, wherever it falls in its block;
- edges: the controller's per-edge success with generated goals (successes / attempts over
  truly traversable edges), split by whether the landmark's rough patch was wrong;
- deletions: how many deletions hit a truly traversable edge (a false deletion: the
  controller failed an edge that exists) and how many removed a fake corridor;
- belief: the share of attempts begun off the believed cell (lost: a failed way back left
  the belief wrong) and the success of attempts begun on it and off it;
- histogram: directed edges pooled over a unit's episodes, binned by their success rate.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd

OUTCOMES = ("goal", "budget", "no-path", "no-route")
"""no-path: deletions cut the last route mid-episode; no-route: there was none at the start
(map noise walled it off, or an earlier task of a kept-map block deleted it)."""
HISTOGRAM_BINS = (0.0, 0.2, 0.4, 0.6, 0.8, 1.0)
BLOCK_PARTS = 4
"""The block table splits each block's tasks, in the order they ran, into this many parts."""
BLOCK_KEYS = (
    "method", "maze", "train_seed", "distance", "group", "noise", "noise_kind", "noise_seed"
)  # fmt: skip
"""Result columns that name a block (those present): one map's run of tasks."""


@dataclass
class Diagnosis:
    """The tables of a diagnosis."""

    outcomes: pd.DataFrame
    """method, distance, episodes and the share of each outcome."""
    blocks: pd.DataFrame
    """method, part (1..BLOCK_PARTS of each block's tasks), episodes, share of each outcome."""
    edges: pd.DataFrame
    """method, patch (exact | wrong | all), attempts, successes, per-edge success."""
    deletions: pd.DataFrame
    """method, deletions, false deletions (traversable), their rate, fake corridors cut."""
    histogram: pd.DataFrame
    """method, bin, directed edges whose pooled success rate falls in it."""
    belief: pd.DataFrame
    """method, attempts, lost (begun off the believed cell), their share, success on / off."""
    per_edge: pd.DataFrame
    """method, maze, train_seed, src, dst: pooled attempts, successes, rate, traversable."""

    def summary(self) -> dict[str, float]:
        """Headline numbers per method: per-edge success and false-deletion rate."""
        out: dict[str, float] = {}
        for _, row in self.edges[self.edges.patch == "all"].iterrows():
            out[f"{row.method}/edge_success"] = float(row.success)
        for _, row in self.deletions.iterrows():
            out[f"{row.method}/false_deletion_rate"] = float(row.false_rate)
        for _, row in self.belief.iterrows():
            out[f"{row.method}/lost_share"] = float(row.lost_share)
        for method, part in self.blocks.groupby("method", sort=True):
            part = part.sort_values("part")
            out[f"{method}/no_route_first_part"] = float(part["no-route"].iloc[0])
            out[f"{method}/no_route_last_part"] = float(part["no-route"].iloc[-1])
        return out


def _outcome_shares(results: pd.DataFrame, by: list[str]) -> pd.DataFrame:
    """Episodes and the share of each outcome per group of ``by`` (integer columns kept)."""
    rows = []
    for values, frame in results.groupby(by, sort=True):
        row: dict[str, object] = dict(zip(by, values, strict=True))
        row["episodes"] = len(frame)
        counts = frame.outcome.value_counts()
        for outcome in OUTCOMES:
            row[outcome] = float(counts.get(outcome, 0)) / len(frame)
        rows.append(row)
    table = pd.DataFrame(rows, columns=[*by, "episodes", *OUTCOMES])
    return table.astype({c: int for c in by if c != "method"})


def outcome_table(results: pd.DataFrame) -> pd.DataFrame:
    """The share of episodes ending each way, per method and distance."""
    return _outcome_shares(results, ["method", "distance"])


def block_table(results: pd.DataFrame, parts: int = BLOCK_PARTS) -> pd.DataFrame:
    """The share of episodes ending each way by their place in their block, per method.

    A block's tasks, in the order they ran (``task``), are split into ``parts`` equal parts;
    part 1 holds each block's first tasks."""
    if results.empty or "task" not in results:
        return pd.DataFrame(columns=["method", "part", "episodes", *OUTCOMES])
    keys = [k for k in BLOCK_KEYS if k in results]
    blocks = results.groupby(keys, sort=False, dropna=False).task
    position = blocks.rank(method="first").to_numpy() - 1
    size = blocks.transform("size").to_numpy()
    frame = results.assign(part=(position * parts // size).astype(int) + 1)
    return _outcome_shares(frame, ["method", "part"])


def edge_success_table(edges: pd.DataFrame) -> pd.DataFrame:
    """Per-edge success over truly traversable edges, split by a wrong landmark patch."""
    rows = []
    for method, frame in edges.groupby("method", sort=True):
        real = frame[frame.traversable.astype(bool)]
        for patch, part in (
            ("exact", real[~real.patch_wrong.astype(bool)]),
            ("wrong", real[real.patch_wrong.astype(bool)]),
            ("all", real),
        ):
            attempts = int(part.attempts.sum())
            successes = int(part.successes.sum())
            rows.append(
                {
                    "method": method,
                    "patch": patch,
                    "attempts": attempts,
                    "successes": successes,
                    "success": successes / attempts if attempts else float("nan"),
                }
            )
    return pd.DataFrame(rows, columns=["method", "patch", "attempts", "successes", "success"])


def deletion_table(edges: pd.DataFrame) -> pd.DataFrame:
    """Deletions, false deletions (of truly traversable edges) and fake corridors cut."""
    rows = []
    for method, frame in edges.groupby("method", sort=True):
        deleted = frame[frame.deleted.astype(bool)]
        false = int(deleted.traversable.astype(bool).sum())
        rows.append(
            {
                "method": method,
                "deletions": len(deleted),
                "false_deletions": false,
                "false_rate": false / len(deleted) if len(deleted) else float("nan"),
                "fake_corridors_cut": len(deleted) - false,
            }
        )
    columns = ["method", "deletions", "false_deletions", "false_rate", "fake_corridors_cut"]
    return pd.DataFrame(rows, columns=columns)


def belief_table(edges: pd.DataFrame) -> pd.DataFrame:
    """Attempts begun off the believed cell (lost) and the success on and off it, per method.

    Edge tables written before these columns existed count no attempt as lost."""
    columns = ["method", "attempts", "lost", "lost_share", "success_on", "success_lost"]
    rows = []
    for method, frame in edges.groupby("method", sort=True):
        attempts = int(frame.attempts.sum())
        successes = int(frame.successes.sum())
        lost = int(frame.get("lost_attempts", pd.Series(0, index=frame.index)).sum())
        lost_ok = int(frame.get("lost_successes", pd.Series(0, index=frame.index)).sum())
        on = attempts - lost
        rows.append(
            {
                "method": method,
                "attempts": attempts,
                "lost": lost,
                "lost_share": lost / attempts if attempts else float("nan"),
                "success_on": (successes - lost_ok) / on if on else float("nan"),
                "success_lost": lost_ok / lost if lost else float("nan"),
            }
        )
    return pd.DataFrame(rows, columns=columns)


def pooled_edges(edges: pd.DataFrame) -> pd.DataFrame:
    """Each directed edge's attempts and successes pooled over a unit's episodes."""
    keys = ["method", "maze", "train_seed", "src", "dst"]
    if edges.empty:
        return pd.DataFrame(columns=[*keys, "attempts", "successes", "rate", "traversable"])
    pooled = (
        edges.groupby(keys, sort=True)
        .agg(
            attempts=("attempts", "sum"),
            successes=("successes", "sum"),
            traversable=("traversable", "first"),
        )
        .reset_index()
    )
    pooled = pooled[pooled.attempts > 0].copy()
    pooled["rate"] = pooled.successes / pooled.attempts
    return pooled


def histogram_table(per_edge: pd.DataFrame) -> pd.DataFrame:
    """Traversable directed edges per bin of pooled success rate, per method."""
    rows = []
    edges = np.array(HISTOGRAM_BINS)
    labels = [f"{lo:.1f}-{hi:.1f}" for lo, hi in zip(edges[:-1], edges[1:], strict=True)]
    for method, frame in per_edge.groupby("method", sort=True):
        real = frame[frame.traversable.astype(bool)]
        counts, _ = np.histogram(real.rate.to_numpy(dtype=float), bins=edges)
        for label, count in zip(labels, counts, strict=True):
            rows.append({"method": method, "bin": label, "edges": int(count)})
    return pd.DataFrame(rows, columns=["method", "bin", "edges"])


def diagnose(results: pd.DataFrame, edges: pd.DataFrame) -> Diagnosis:
    """Every table of the diagnosis from an evaluation's results and edge tables."""
    per_edge = pooled_edges(edges)
    return Diagnosis(
        outcomes=outcome_table(results),
        blocks=block_table(results),
        edges=edge_success_table(edges),
        deletions=deletion_table(edges),
        histogram=histogram_table(per_edge),
        per_edge=per_edge,
        belief=belief_table(edges),
    )
