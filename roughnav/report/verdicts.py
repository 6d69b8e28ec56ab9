"""A verdict per claim of ``claims.yaml``: one small function per claim id, its rule in words.

Each function reads a study's summary table (one row per series, maze size and distance, with
``mean``, the 95% interval ``lo``/``hi`` and ``missing``; rates in [0, 1]) and returns a
``Verdict``: ``reproduced``, ``not reproduced``, or ``not testable here`` when the table lacks
what the rule needs (a method, a size, a distance, a noise setting). The numbers it used travel
with it. The rules compare means; the intervals are reported beside them.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pandas as pd

REPRODUCED, NOT_REPRODUCED, NOT_TESTABLE = "reproduced", "not reproduced", "not testable here"


@dataclass(frozen=True)
class Verdict:
    """A claim's verdict, the rule it applied and the numbers it used."""

    claim: str
    status: str
    rule: str
    numbers: dict[str, Any] = field(default_factory=dict)
    why: str = ""

    def to_dict(self) -> dict[str, Any]:
        """Plain data for JSON."""
        return {
            "claim": self.claim,
            "status": self.status,
            "rule": " ".join(self.rule.split()),
            "numbers": self.numbers,
            "why": self.why,
        }


def _present(table: pd.DataFrame) -> pd.DataFrame:
    return table[~table.missing.astype(bool)] if "missing" in table else table


def _rates(table: pd.DataFrame, method: str, **where: Any) -> pd.Series:
    """Mean success of one method per distance (pooled over sizes unless one is given)."""
    rows = _present(table)
    rows = rows[rows.method == method]
    for column, value in where.items():
        rows = rows[rows[column] == value] if not callable(value) else rows[value(rows[column])]
    return rows.groupby("distance")["mean"].mean()


def _cell(table: pd.DataFrame, method: str, distance: int, **where: Any) -> float | None:
    rates = _rates(table, method, **where)
    return float(rates.loc[distance]) if distance in rates.index else None


def _pct(x: float | None) -> float | None:
    return None if x is None or np.isnan(x) else round(100 * float(x), 1)


_ROUNDING = 1e-9

#: The paper's baselines, as the rules that compare our method with them name them.
BASELINES = ("her", "map-planner", "random")


def _at_least(value: Any, bound: Any) -> bool:
    """``value >= bound`` (every element) for success rates, a rounding error short counting
    as met (0.3 is at least 0.1 plus 20 points, though ``0.1 + 0.2 > 0.3`` in floating point)."""
    return bool(np.all(np.asarray(value) >= np.asarray(bound) - _ROUNDING))


def _at_most(value: Any, bound: Any) -> bool:
    """``value <= bound`` (every element), a rounding error over counting as met (a pooled
    mean of 0.1, 0.1 and 0.1 is ``0.10000000000000002``)."""
    return bool(np.all(np.asarray(value) <= np.asarray(bound) + _ROUNDING))


def _above(value: Any, bound: Any) -> bool:
    """``value > bound`` (every element) by more than a rounding error."""
    return bool(np.all(np.asarray(value) > np.asarray(bound) + _ROUNDING))


def _verdict(claim: str, ok: bool, rule: str, numbers: dict[str, Any]) -> Verdict:
    published = _published(claim)
    if published:
        numbers = {**numbers, **{f"paper {k}": v for k, v in published.items()}}
    return Verdict(claim, REPRODUCED if ok else NOT_REPRODUCED, rule, numbers)


def _published(claim: str) -> dict[str, Any]:
    """The claim's published values in claims.yaml (``values``), shown beside ours."""
    from roughnav.claims import claim as find

    try:
        return dict(find(claim).get("values") or {})
    except KeyError:
        return {}


def _untestable(claim: str, rule: str, why: str) -> Verdict:
    return Verdict(claim, NOT_TESTABLE, rule, {}, why)


def seen_random(table: pd.DataFrame) -> Verdict:
    """The random policy's success at distance 10 is at most 10% in every maze size run."""
    rule = seen_random.__doc__ or ""
    rows = _present(table)
    rows = rows[(rows.method == "random") & (rows.distance == 10)]
    if rows.empty:
        return _untestable("seen-random", rule, "no random-policy results at distance 10")
    pairs = zip(rows.maze_size, rows["mean"], strict=True)
    numbers = {f"random d10 {s}x{s}": _pct(m) for s, m in pairs}
    return _verdict("seen-random", _at_most(rows["mean"], 0.10), rule, numbers)


def seen_ordering(table: pd.DataFrame) -> Verdict:
    """In every size but 13x13, our-oracle's mean success over the distances run is at least
    every baseline's (her, map-planner, random); at 13x13 Map Planner's is at least ours."""
    rule = seen_ordering.__doc__ or ""
    sizes = sorted(_present(table).maze_size.unique())
    baselines = [m for m in BASELINES if m in set(table.method)]
    if "our-oracle" not in set(table.method) or not baselines:
        return _untestable("seen-ordering", rule, "needs our-oracle and the baselines")
    numbers, ok = {}, True
    for size in sizes:
        ours = _rates(table, "our-oracle", maze_size=size).mean()
        numbers[f"our-oracle {size}x{size}"] = _pct(ours)
        for b in baselines:
            theirs = _rates(table, b, maze_size=size).mean()
            numbers[f"{b} {size}x{size}"] = _pct(theirs)
            if size == 13 and b == "map-planner":
                ok &= _at_least(theirs, ours)
            else:
                ok &= _at_least(ours, theirs)
    return _verdict("seen-ordering", ok, rule, numbers)


def seen_her_greedy(table: pd.DataFrame) -> Verdict:
    """In the largest size run, if it is at least 17x17, greedy HER's mean success over
    distances >= 5 is below the random policy's."""
    rule = seen_her_greedy.__doc__ or ""
    rows = _present(table)
    if not {"her", "random"} <= set(rows.method) or rows.maze_size.max() < 17:
        return _untestable("seen-her-greedy", rule, "needs her and random in a maze >= 17x17")
    size = int(rows.maze_size.max())
    far = lambda d: d >= 5  # noqa: E731
    her = _rates(table, "her", maze_size=size, distance=far).mean()
    rnd = _rates(table, "random", maze_size=size, distance=far).mean()
    numbers = {f"her d>=5 {size}x{size}": _pct(her), f"random d>=5 {size}x{size}": _pct(rnd)}
    return _verdict("seen-her-greedy", _above(rnd, her), rule, numbers)


def oracle_vs_pred(table: pd.DataFrame) -> Verdict:
    """our-pred's mean success over the distances run is at most our-oracle's."""
    rule = oracle_vs_pred.__doc__ or ""
    if not {"our-oracle", "our-pred"} <= set(table.method):
        return _untestable("oracle-vs-pred", rule, "needs our-oracle and our-pred")
    oracle, pred = _rates(table, "our-oracle").mean(), _rates(table, "our-pred").mean()
    numbers = {"our-oracle": _pct(oracle), "our-pred": _pct(pred)}
    return _verdict("oracle-vs-pred", _at_most(pred, oracle), rule, numbers)


def unseen_short(table: pd.DataFrame) -> Verdict:
    """Over distances <= 3, our-oracle's mean success is within 10 points of 90% (or above)
    and HER's within 10 points of 78%."""
    rule = unseen_short.__doc__ or ""
    near = lambda d: d <= 3  # noqa: E731
    ours, her = _rates(table, "our-oracle", distance=near), _rates(table, "her", distance=near)
    if ours.empty or her.empty:
        return _untestable("unseen-short", rule, "needs our-oracle and her at distances <= 3")
    o, h = float(ours.mean()), float(her.mean())
    ok = _at_least(o, 0.80) and _at_most(abs(h - 0.78), 0.10)
    return _verdict("unseen-short", ok, rule, {"our-oracle d<=3": _pct(o), "her d<=3": _pct(h)})


def unseen_mapplanner(table: pd.DataFrame) -> Verdict:
    """Map Planner's mean success beyond distance 10 is at most 10%, and its mean over all
    distances run is at most HER's plus 5 points."""
    rule = unseen_mapplanner.__doc__ or ""
    if not {"map-planner", "her"} <= set(table.method):
        return _untestable("unseen-mapplanner", rule, "needs map-planner and her")
    far = _rates(table, "map-planner", distance=lambda d: d > 10)
    if far.empty:
        return _untestable("unseen-mapplanner", rule, "no distances beyond 10")
    mp, her = _rates(table, "map-planner").mean(), _rates(table, "her").mean()
    ok = _at_most(far.mean(), 0.10) and _at_most(mp, her + 0.05)
    numbers = {"map-planner d>10": _pct(far.mean()), "map-planner": _pct(mp), "her": _pct(her)}
    return _verdict("unseen-mapplanner", ok, rule, numbers)


def _noise(table: pd.DataFrame, kind: str, q: float) -> pd.DataFrame:
    if "noise" not in table or "noise_kind" not in table:
        return table.iloc[:0]
    return table[(table.noise_kind == kind) & np.isclose(table.noise.astype(float), q)]


def imprecise_10(table: pd.DataFrame) -> Verdict:
    """Under 10% flip noise our-oracle's success is at least 60% at every distance <= 15."""
    rule = imprecise_10.__doc__ or ""
    rates = _rates(_noise(table, "flip", 0.1), "our-oracle", distance=lambda d: d <= 15)
    if rates.empty:
        return _untestable("imprecise-10", rule, "no our-oracle results at 10% flip noise")
    numbers = {f"flip 0.1 d{d}": _pct(v) for d, v in rates.items()}
    return _verdict("imprecise-10", _at_least(rates, 0.60), rule, numbers)


def imprecise_scenarios(table: pd.DataFrame) -> Verdict:
    """Averaged over the three scenarios at 10% (wall-to-corridor, corridor-to-wall, mixed) and
    distances <= 15, our-oracle's success is within 10 points of 75% (or above)."""
    rule = imprecise_scenarios.__doc__ or ""
    kinds = ("wall-to-corridor", "corridor-to-wall", "mixed")
    means = {}
    for kind in kinds:
        rates = _rates(_noise(table, kind, 0.1), "our-oracle", distance=lambda d: d <= 15)
        if not rates.empty:
            means[kind] = float(rates.mean())
    if len(means) < len(kinds):
        return _untestable("imprecise-scenarios", rule, "needs all three scenarios at 10%")
    average = float(np.mean(list(means.values())))
    numbers = {**{k: _pct(v) for k, v in means.items()}, "average": _pct(average)}
    return _verdict("imprecise-scenarios", _at_least(average, 0.65), rule, numbers)


def ablation(table: pd.DataFrame) -> Verdict:
    """our-dyna-map is at least our-2d-map at every distance >= 10 and above it on average
    there, "robust" meaning its own mean over distances >= 10 is at least 50%; and
    our-no-map's success is at most 10% at every distance >= 5."""
    rule = ablation.__doc__ or ""
    methods = ("our-dyna-map", "our-2d-map", "our-no-map")
    if not set(methods) <= set(table.method):
        return _untestable("ablation", rule, "needs our-dyna-map, our-2d-map and our-no-map")
    dyna = _rates(table, "our-dyna-map", distance=lambda d: d >= 10)
    open_loop = _rates(table, "our-2d-map", distance=lambda d: d >= 10)
    none = _rates(table, "our-no-map", distance=lambda d: d >= 5)
    if dyna.empty or none.empty:
        return _untestable("ablation", rule, "no distances >= 10")
    shared = dyna.index.intersection(open_loop.index)
    ok = (
        _at_least(dyna[shared], open_loop[shared])
        and _above(dyna[shared].mean(), open_loop[shared].mean())
        and _at_least(dyna.mean(), 0.50)
        and _at_most(none, 0.10)
    )
    numbers = {
        "our-dyna-map d>=10": _pct(dyna.mean()),
        "our-2d-map d>=10": _pct(open_loop.mean()),
        "our-no-map max d>=5": _pct(none.max()),
    }
    return _verdict("ablation", ok, rule, numbers)


def continuous_her(table: pd.DataFrame) -> Verdict:
    """At distance 1, HER's success is at most 50% (the paper: about 40%) and our-oracle's is
    at least HER's plus 20 points; and our-oracle's mean success over the distances run is at
    least every baseline's run (her, map-planner, random: "still outperforms the baselines")."""
    rule = continuous_her.__doc__ or ""
    her, ours = _cell(table, "her", 1), _cell(table, "our-oracle", 1)
    if her is None or ours is None:
        return _untestable("continuous-her", rule, "needs her and our-oracle at distance 1")
    numbers = {"her d1": _pct(her), "our-oracle d1": _pct(ours)}
    ok = _at_most(her, 0.50) and _at_least(ours, her + 0.20)
    mean = _rates(table, "our-oracle").mean()
    numbers["our-oracle mean"] = _pct(mean)
    for baseline in (m for m in BASELINES if m in set(table.method)):
        theirs = _rates(table, baseline).mean()
        numbers[f"{baseline} mean"] = _pct(theirs)
        ok &= _at_least(mean, theirs)
    return _verdict("continuous-her", ok, rule, numbers)


def multi_maze(table: pd.DataFrame) -> Verdict:
    """At 13x13 the controller trained on five mazes is at least 10 points better on average
    than the one trained on one maze (groups one-13 and five-13; the paper: about 20). Where
    the study ran 17x17 (groups one-17 and five-17), five mazes are also at least 15 points
    better on average at distances >= 30 (the paper: about 30) and within 10 points of one
    maze at distances <= 10 (the paper: little change at short distance)."""
    rule = multi_maze.__doc__ or ""
    if "group" not in table or not {"one-13", "five-13"} <= set(table.group):
        return _untestable("multi-maze", rule, "needs the groups one-13 and five-13")
    one = _rates(table, "our-oracle", group="one-13").mean()
    five = _rates(table, "our-oracle", group="five-13").mean()
    numbers = {"one maze 13x13": _pct(one), "five mazes 13x13": _pct(five)}
    ok = _at_least(five, one + 0.10)
    if {"one-17", "five-17"} <= set(table.group):
        one17 = _rates(table, "our-oracle", group="one-17")
        five17 = _rates(table, "our-oracle", group="five-17")
        far = [d for d in one17.index if d >= 30 and d in five17.index]
        near = [d for d in one17.index if d <= 10 and d in five17.index]
        if far:
            numbers["one maze 17x17 d>=30"] = _pct(one17[far].mean())
            numbers["five mazes 17x17 d>=30"] = _pct(five17[far].mean())
            ok &= _at_least(five17[far].mean(), one17[far].mean() + 0.15)
        if near:
            gap = abs(five17[near].mean() - one17[near].mean())
            numbers["one maze 17x17 d<=10"] = _pct(one17[near].mean())
            numbers["five mazes 17x17 d<=10"] = _pct(five17[near].mean())
            ok &= _at_most(gap, 0.10)
    return _verdict("multi-maze", ok, rule, numbers)


def larger_mazes(table: pd.DataFrame) -> Verdict:
    """Over the published Appendix A cells (sizes 17 / 19 / 21, d = 1..35) that the study ran,
    our-oracle's success is within 10 points of the published cell on average (mean absolute
    difference); every size must be present."""
    from roughnav.report.larger_mazes import published_table

    rule = larger_mazes.__doc__ or ""
    paper = published_table()
    ours = _present(table)
    ours = ours[ours.method == "our-oracle"].groupby(["maze_size", "distance"])["mean"].mean()
    cells = paper.set_index(["maze_size", "distance"])["mean"]
    shared = cells.index.intersection(ours.index)
    sizes = {s for s, _ in shared}
    if not shared.size or sizes != set(paper.maze_size):
        return _untestable("larger-mazes", rule, "needs our-oracle in 17x17, 19x19 and 21x21")
    gap = (100 * ours[shared] - cells[shared]).abs()
    numbers = {
        "cells": int(len(shared)),
        "mean |our-oracle - paper| (points)": round(float(gap.mean()), 1),
        "our-oracle mean": _pct(ours[shared].mean()),
        "paper mean": round(float(cells[shared].mean()), 1),
    }
    return _verdict("larger-mazes", _at_most(gap.mean(), 10), rule, numbers)


def relabel_50(table: pd.DataFrame, final: pd.Series | None = None) -> Verdict:
    """Of relabel proportions 0, 0.25, 0.5 and 1, 0.5 gives the best final one-step success
    with generated goals (the controllers' training curves; ties count for 0.5)."""
    rule = relabel_50.__doc__ or ""
    wanted = (0.0, 0.25, 0.5, 1.0)
    if final is None or not all(any(np.isclose(final.index, p)) for p in wanted):
        return _untestable("relabel-50", rule, "needs training curves for p = 0, 0.25, 0.5, 1")
    rates = {p: float(final[np.isclose(final.index, p)].iloc[0]) for p in wanted}
    ok = _at_least(rates[0.5], max(rates.values()))
    return _verdict("relabel-50", ok, rule, {f"p={p:g}": _pct(v) for p, v in rates.items()})


RULES: dict[str, Callable[[pd.DataFrame], Verdict]] = {
    "seen-ordering": seen_ordering,
    "seen-random": seen_random,
    "seen-her-greedy": seen_her_greedy,
    "unseen-short": unseen_short,
    "unseen-mapplanner": unseen_mapplanner,
    "imprecise-10": imprecise_10,
    "imprecise-scenarios": imprecise_scenarios,
    "ablation": ablation,
    "continuous-her": continuous_her,
    "relabel-50": relabel_50,
    "multi-maze": multi_maze,
    "larger-mazes": larger_mazes,
    "oracle-vs-pred": oracle_vs_pred,
}


def verdicts(
    table: pd.DataFrame, claim_ids: list[str], final_one_step: pd.Series | None = None
) -> list[Verdict]:
    """The verdicts of the claims a study names (``final_one_step``: the last one-step success
    per relabel proportion, for relabel-50)."""
    return [
        relabel_50(table, final_one_step) if c == "relabel-50" else RULES[c](table)
        for c in claim_ids
    ]


def seed_support(
    found: list[Verdict], seeds: list[int], on_seed: dict[int, list[Verdict]] | None
) -> dict[str, str]:
    """What each pooled verdict rests on: the training seeds, and on how many of them alone
    the claim gets the same verdict (a verdict one redrawn seed would overturn says so)."""
    if not seeds:
        return {}
    names = ", ".join(str(s) for s in seeds)
    if len(seeds) == 1:
        return {v.claim: f"seed {names} only" for v in found}
    by_claim: dict[str, list[str]] = {}
    for judged in (on_seed or {}).values():
        for v in judged:
            by_claim.setdefault(v.claim, []).append(v.status)
    out = {}
    for v in found:
        statuses = by_claim.get(v.claim)
        if not statuses:  # judged on the pooled run only (the training curves)
            out[v.claim] = f"seeds {names}, pooled"
            continue
        agree = sum(s == v.status for s in statuses)
        out[v.claim] = f"seeds {names}; {agree} of {len(statuses)} alone agree"
    return out


def verdict_markdown(found: list[Verdict], support: dict[str, str] | None = None) -> str:
    """A verdict table: claim, verdict, the numbers, the rule; and what each verdict rests on
    (``seed_support``) where given."""
    from roughnav.report.markdown import pipe_table

    rows = [
        [
            v.claim,
            v.status,
            *([support.get(v.claim, "-")] if support is not None else []),
            ", ".join(f"{k} {val}" for k, val in v.numbers.items()) or v.why,
            " ".join(v.rule.split()),
        ]
        for v in found
    ]
    columns = ["claim", "verdict", *(["rests on"] if support is not None else [])]
    return pipe_table([*columns, "numbers (%)", "rule"], rows)
