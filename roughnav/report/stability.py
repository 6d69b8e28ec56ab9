"""How firmly a claim's verdict holds: the share of redraws of a study's seeds, mazes and
tasks under which the claim's rule gives the pooled verdict again.

A verdict judged on one maze, 50 tasks a distance and three training seeds can turn on which
seeds and tasks were drawn. A redraw is a hierarchical bootstrap, each level drawn with
replacement and shared by every method, because the methods of a study ran the same tasks
and (the ablation's variants) share each seed's controller:

1. the training seeds, where a method has at least two (methods with one, e.g. the random
   policy, keep theirs);
2. the evaluation mazes of each maze size and group, where there are at least two (groups
   evaluated on the same mazes, one training maze against five, share the draw);
3. the tasks of each drawn maze and distance (a maze drawn twice gets two draws of them).

Each redraw's success table is the pooled table's arithmetic on the drawn episodes (a seed's
rate pools its mazes and tasks; a cell's mean is over seeds), computed as weights on the
episodes rather than as copies of them, and every rule is judged on it. "holds in 64% of 200
redraws" means 128 gave the pooled verdict: near 100% the data settle the verdict; near 50%
(or below) another draw of seeds or tasks would likely overturn it. The relabel claim reads
the controllers' last one-step success, not episodes: its redraws draw each proportion's
seeds (units, or a search's per-seed values) again (``relabel_stability``).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import pandas as pd

from roughnav.evaluation import success_by_distance

#: Redraws a report makes per study (a share's standard error is at most 3.5 points).
REDRAWS = 200
#: The claims judged on something other than episodes (the training curves): redrawn by
#: ``relabel_stability``.
NOT_REDRAWN = ("relabel-50",)


@dataclass(frozen=True)
class Stability:
    """A verdict's share of redraws that agree with it, and what was redrawn."""

    share: float
    redraws: int
    over: tuple[str, ...]

    def phrase(self) -> str:
        """'holds in 64% of 200 redraws of seeds and tasks'."""
        levels = list(self.over)
        over = ", ".join(levels[:-1]) + f" and {levels[-1]}" if len(levels) > 1 else levels[0]
        return f"holds in {100 * self.share:.0f}% of {self.redraws} redraws of {over}"

    def to_dict(self) -> dict[str, Any]:
        """As the verdicts JSON stores it."""
        return {"share": self.share, "redraws": self.redraws, "over": list(self.over)}


class Redraws:
    """A study's episodes indexed for weighted redraws (see the module's docstring)."""

    def __init__(self, results: pd.DataFrame, by: tuple[str, ...]) -> None:
        keys = [*by, "distance"]
        self.keys = keys
        r = results.reset_index(drop=True)
        self.success = r.success.to_numpy(dtype=float)
        self.cell = r.groupby(keys, sort=True).ngroup().to_numpy()
        self.cells = r.groupby(keys, sort=True).size().reset_index()[keys]
        # Seeds: redrawn jointly for the methods that have several; the others keep theirs.
        seeds_of = r.groupby("method").train_seed.nunique()
        self.varied = r.method.isin(seeds_of[seeds_of >= 2].index).to_numpy()
        self.seed_values = np.sort(r.train_seed[self.varied].unique())
        self.seed = np.searchsorted(self.seed_values, r.train_seed.to_numpy())
        self.cell_seed = pd.factorize(pd.Series(list(zip(self.cell, r.train_seed, strict=True))))[0]
        # Per (cell, seed): its cell, whether its seed is redrawn, and which seed it is.
        per = pd.DataFrame(
            {"cs": self.cell_seed, "cell": self.cell, "v": self.varied, "s": self.seed}
        )
        per = per.drop_duplicates("cs").sort_values("cs")
        self.cs_cell, self.cs_varied = per.cell.to_numpy(), per.v.to_numpy()
        self.cs_seed = per.s.to_numpy()
        # Mazes: one draw per maze size and set of mazes, shared by the groups that have it.
        by_group = [c for c in ("maze_size", "group") if c in r]
        sets = r.groupby(by_group, sort=True).maze.transform(lambda m: "|".join(sorted(set(m))))
        size = r.maze_size if "maze_size" in r else pd.Series(0, index=r.index)
        maze_set = size.astype(str) + "/" + sets
        self.set_of_maze, maze_keys = pd.factorize(
            pd.Series(list(zip(maze_set, r.maze, strict=True)))
        )
        owners = pd.Series([k[0] for k in maze_keys])
        self.maze_set = pd.factorize(owners)[0]  # per (set, maze): which set it belongs to
        # Tasks: the slots of each (set, maze, distance), drawn as often as their maze is.
        slot_key = pd.Series(list(zip(self.set_of_maze, r.distance, r.task, strict=True)))
        self.slot, slots = pd.factorize(slot_key)
        block_key = pd.Series([(m, d) for m, d, _ in slots])
        self.slot_block, blocks = pd.factorize(block_key)
        self.block_maze = np.array([m for m, _ in blocks])
        self.block_size = np.bincount(self.slot_block)
        order = np.argsort(self.slot_block, kind="stable")
        self.block_slots = order  # slots grouped by block
        self.block_start = np.concatenate([[0], np.cumsum(self.block_size)[:-1]])

    def levels(self) -> tuple[str, ...]:
        """What a redraw resamples: seeds and mazes where there are several."""
        over = ["seeds"] if len(self.seed_values) >= 2 else []
        per_set = np.bincount(self.maze_set)
        if (per_set >= 2).any():
            over.append("mazes")
        return (*over, "tasks")

    def means(self, rng: np.random.Generator) -> np.ndarray:
        """One redraw's success per cell (NaN where no drawn episode falls in it)."""
        # Mazes: how often each (set, maze) is drawn within its set.
        maze_count = np.zeros(len(self.maze_set))
        for s in np.unique(self.maze_set):
            members = np.flatnonzero(self.maze_set == s)
            if len(members) < 2:
                maze_count[members] = 1
            else:
                maze_count += np.bincount(
                    rng.choice(members, len(members)), minlength=len(maze_count)
                )
        # Tasks: each block drawn (its maze's count) x (its size) times, uniformly.
        draws = (maze_count[self.block_maze] * self.block_size).astype(int)
        picks = np.floor(rng.random(draws.sum()) * np.repeat(self.block_size, draws)).astype(int)
        picks += np.repeat(self.block_start, draws)
        weight = np.bincount(self.block_slots[picks], minlength=len(self.slot_block))
        w = weight[self.slot].astype(float)
        # Seeds: a redrawn seed's rate counts as often as it was drawn.
        seed_count = (
            np.bincount(
                rng.choice(len(self.seed_values), len(self.seed_values)),
                minlength=len(self.seed_values),
            )
            if len(self.seed_values) >= 2
            else np.ones(max(len(self.seed_values), 1))
        )
        n = len(self.cs_cell)
        hits = np.bincount(self.cell_seed, weights=w * self.success, minlength=n)
        total = np.bincount(self.cell_seed, weights=w, minlength=n)
        seen = total > 0
        rate = np.divide(hits, total, out=np.zeros(n), where=seen)
        counts = np.where(
            self.cs_varied, seed_count[np.minimum(self.cs_seed, len(seed_count) - 1)], 1.0
        )
        counts = np.where(seen, counts, 0.0)
        cells = len(self.cells)
        num = np.bincount(self.cs_cell, weights=counts * rate, minlength=cells)
        den = np.bincount(self.cs_cell, weights=counts, minlength=cells)
        return np.divide(num, den, out=np.full(cells, np.nan), where=den > 0)


def verdict_stability(
    results: pd.DataFrame,
    missing: pd.DataFrame,
    found: list[Any],
    by: tuple[str, ...],
    redraws: int = REDRAWS,
    seed: int = 0,
) -> dict[str, Stability]:
    """For each verdict in ``found`` judged on episodes, the share of ``redraws`` seeded
    redraws whose success table (over ``by`` and distance) gets the same verdict."""
    from roughnav.report.verdicts import NOT_TESTABLE, verdicts

    judged = [v for v in found if v.claim not in NOT_REDRAWN and v.status != NOT_TESTABLE]
    if results.empty or not judged:
        return {}
    claims = [v.claim for v in judged]
    index = Redraws(results, by)
    base = success_by_distance(results, missing if len(missing) else None, by=by)
    base = base.merge(index.cells.assign(_cell=range(len(index.cells))), on=index.keys, how="left")
    present = base._cell.notna().to_numpy()
    rows = base._cell.fillna(0).astype(int).to_numpy()
    rng = np.random.default_rng(seed)
    agree = dict.fromkeys(claims, 0)
    for _ in range(redraws):
        mean = np.where(present, index.means(rng)[rows], np.nan)
        table = base.assign(mean=mean, missing=base.missing.to_numpy() | np.isnan(mean))
        for pooled, again in zip(judged, verdicts(table, claims), strict=True):
            agree[pooled.claim] += again.status == pooled.status
    over = index.levels()
    return {c: Stability(agree[c] / redraws, redraws, over) for c in claims}


def relabel_stability(
    values: dict[float, list[float]], pooled: Any, redraws: int = REDRAWS, seed: int = 0
) -> Stability | None:
    """The relabel claim's share of redraws of each proportion's seeds (the last one-step
    success of each of its controllers) that give ``pooled``, the claim's pooled verdict;
    None where no proportion has two seeds to draw from or the verdict is not testable."""
    from roughnav.report.verdicts import NOT_TESTABLE, relabel_50

    if pooled.status == NOT_TESTABLE or all(len(v) < 2 for v in values.values()):
        return None
    rng = np.random.default_rng(seed)
    arrays = {p: np.asarray(v, dtype=float) for p, v in sorted(values.items())}
    agree = 0
    for _ in range(redraws):
        final = pd.Series({p: float(_redrawn(v, rng).mean()) for p, v in arrays.items()})
        agree += relabel_50(pd.DataFrame(), final).status == pooled.status
    return Stability(agree / redraws, redraws, ("seeds",))


def _redrawn(values: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    return values if len(values) < 2 else rng.choice(values, len(values))


def report_stability(
    results: pd.DataFrame,
    missing: pd.DataFrame,
    found: list[Any],
    curves: pd.DataFrame,
    search: pd.DataFrame | None = None,
) -> dict[str, Stability]:
    """A report's verdicts' stability: those judged on episodes redrawn over seeds, mazes and
    tasks; the relabel claim over each proportion's seeds (a tuning search's per-seed
    values in ``search``, its trials table, else each controller's training curve)."""
    from roughnav.report.curves import final_values
    from roughnav.report.tables import summary_keys
    from roughnav.report.tuning import trials_seed_values

    held = verdict_stability(results, missing, found, summary_keys(results)) if len(results) else {}
    relabel = next((v for v in found if v.claim == "relabel-50"), None)
    if relabel is not None:
        values = trials_seed_values(search) if search is not None else None
        values = values or (final_values(curves) if len(curves) else {})
        firm = relabel_stability(values, relabel)
        if firm is not None:
            held[relabel.claim] = firm
    return held
