"""The study report: tables and figures survive uneven groups and missing distances."""

from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from roughnav.evaluation.results import COLUMNS
from roughnav.report.tables import markdown_table, success_figure, summarise


def _episodes(group: str, size: int, distances: list[int]) -> pd.DataFrame:
    rows = []
    for d in distances:
        for task in range(4):
            rows.append(
                {
                    "method": "random",
                    "maze_size": size,
                    "maze_seed": 0,
                    "maze": f"labmaze-{size}-0",
                    "train_seed": 0,
                    "distance": d,
                    "task": task,
                    "success": task % 2 == 0,
                    "steps": 10,
                    "replans": 0,
                    "deleted_edges": 0,
                    "outcome": "reached",
                }
            )
    frame = pd.DataFrame(rows, columns=list(COLUMNS))
    return frame.assign(group=group, noise=0.0, noise_kind="flip", env="discrete")


def test_groups_with_different_distance_ranges_get_their_figure(tmp_path):
    results = pd.concat(
        [_episodes("g13", 13, [1, 20]), _episodes("g21", 21, [1, 20, 35])], ignore_index=True
    )
    # As read back from MLflow: an empty missing table (object columns) and one that lists
    # the distance 13x13 mazes lack.
    empty = pd.DataFrame(columns=["method", "maze_size", "maze", "train_seed", "distance"])
    lacking = pd.DataFrame(
        [
            {
                "method": "random",
                "maze_size": 13,
                "maze": "labmaze-13-0",
                "train_seed": 0,
                "distance": 35,
            }
        ]
    ).assign(group="g13", noise=0.0, noise_kind="flip", env="discrete")
    missing = pd.concat([empty, lacking], ignore_index=True)
    table = summarise(results, missing)
    assert table.distance.dtype.kind == "i"
    row = table[(table.maze_size == 13) & (table.distance == 35)]
    assert len(row) == 1 and bool(row.missing.iloc[0])
    figure = success_figure(table, "uneven", tmp_path / "fig.png")
    assert figure.stat().st_size > 10_000
    # One group a size: the size's heading names it, and a method keeps one colour.
    assert "| random | 50.0 [0.0, 100.0] | 50.0 [0.0, 100.0] | - |" in markdown_table(table)
    assert "±" not in markdown_table(table)
    two = pd.concat([results, _episodes("h13", 13, [1, 20])], ignore_index=True)
    assert {"random, g13", "random, h13"} <= set(summarise(two, missing).series)


def test_the_larger_mazes_table_sets_ours_beside_the_published_cells():
    from roughnav.report.larger_mazes import (
        band_summary,
        markdown,
        published_table,
        reproduced_table,
        side_by_side,
    )

    published = published_table()
    assert len(published) == 3 * 8
    cell = published[(published.maze_size == 19) & (published.distance == 20)].iloc[0]
    assert (cell["mean"], cell["stderr"]) == (32.1, 4.7)  # claims.yaml, Appendix A
    # A synthetic reproduction: every cell succeeds on 3 of 4 tasks, in each of 2 mazes.
    frames = []
    for size in (17, 19, 21):
        for maze in (0, 1):
            frame = _episodes("g", size, [1, 5, 10, 15, 20, 25, 30, 35])
            frame["maze"] = f"labmaze-{size}-{maze}"
            frame["success"] = frame.task < 3
            frames.append(frame)
    episodes = pd.concat(frames, ignore_index=True)
    table = side_by_side(reproduced_table(episodes))
    assert (table["ours"] == 75.0).all() and set(table.method) == {"random"}
    assert table["difference"].round(1).tolist() == (75.0 - table["paper"]).round(1).tolist()
    first = table[(table.maze_size == 17) & (table.distance == 1)].iloc[0]
    assert round(first["difference"], 1) == -20.1 and first["basis"] == "mazes"
    summary = band_summary(table).set_index("band")
    assert set(band_summary(table).method) == {"random"}
    assert summary.loc["distance <= 10", "paper_cells_mean"] == 77.2  # as printed
    assert summary.loc["10 < distance <= 20", "paper_cells_mean"] == 43.7  # as printed
    assert summary.loc["20 < distance <= 35", "paper_cells_mean"] == 23.4  # printed: 35.1
    assert summary.loc["20 < distance <= 35", "paper_printed"] == 35.1
    assert (summary["ours"] == 75.0).all()
    assert round(summary.loc["distance <= 10", "difference"], 1) == -2.2
    text = markdown(table, band_summary(table))
    assert "| random | 17 | 75.0 [75.0, 75.0] / 95.1 (-20.1)" in text
    # A second method is its own rows, never pooled with the first into one "ours".
    other = episodes.assign(method="scripted", success=True)
    both = side_by_side(reproduced_table(pd.concat([episodes, other], ignore_index=True)))
    assert len(both) == 2 * len(table)
    assert (both[both.method == "scripted"].ours == 100.0).all()
    assert (both[both.method == "random"].ours == 75.0).all()
    bands = band_summary(both).set_index(["method", "band"])
    assert bands.loc[("scripted", "distance <= 10"), "ours"] == 100.0
    assert bands.loc[("random", "distance <= 10"), "ours"] == 75.0
    assert "| scripted | 17 | 100.0 [100.0, 100.0] / 95.1 (+4.9)" in markdown(
        both, band_summary(both)
    )


def test_the_larger_mazes_table_of_a_study_with_no_episodes_at_its_sizes_says_missing():
    from roughnav.report.larger_mazes import band_summary, markdown, reproduced_table, side_by_side

    # A smoke profile evaluates on 9x9 mazes only: no cell of the table has an episode.
    table = side_by_side(reproduced_table(_episodes("g", 9, [1, 3])))
    assert table["ours"].isna().all() and len(table) == 3 * 8
    text = markdown(table, band_summary(table))
    assert "| no episodes | 17 | missing / 95.1 |" in text
    assert "| no episodes | distance <= 10 | missing | 77.2 | 77.2 |  |" in text


def test_intervals_say_what_they_resample():
    from roughnav.report.intervals import basis_phrase, success_intervals

    one = _episodes("g", 13, [1])
    one["success"] = [True, False, True, True]
    table = success_intervals(one, ("method",))
    assert table.basis.tolist() == ["tasks"]
    assert 0 <= table.lo[0] < 0.75 < table.hi[0] <= 1
    seeds = pd.concat([one.assign(train_seed=0), one.assign(train_seed=1, success=True)])
    two = success_intervals(seeds, ("method",))
    assert two.basis.tolist() == ["seeds"] and two.resampled.tolist() == [2]
    # With two seeds the percentile bootstrap's interval is their range; the caption says so.
    assert (two.lo[0], two.hi[0]) == (0.75, 1.0)
    assert basis_phrase(two) == "seeds (2 a cell; with two, the interval is the two seeds' range)"
    three = pd.concat([seeds, one.assign(train_seed=2)])
    assert basis_phrase(success_intervals(three, ("method",))) == "seeds (3 a cell)"
    assert basis_phrase(table) == "tasks"


def _summary(rows):
    return pd.DataFrame(
        [
            {"method": m, "maze_size": s, "distance": d, "mean": v, "missing": False}
            for m, s, d, v in rows
        ]
    )


def test_every_claim_has_a_rule_and_verdicts_follow_the_numbers():
    from roughnav.claims import claim_ids
    from roughnav.report.verdicts import RULES, verdicts

    assert set(RULES) == set(claim_ids())
    good = _summary(
        [
            ("random", 15, 10, 0.08),
            ("our-dyna-map", 15, 10, 0.8),
            ("our-2d-map", 15, 10, 0.5),
            ("our-no-map", 15, 5, 0.04),
            ("our-no-map", 15, 10, 0.0),
        ]
    )
    found = {v.claim: v for v in verdicts(good, ["seen-random", "ablation", "seen-her-greedy"])}
    assert found["seen-random"].status == "reproduced"
    assert found["seen-random"].numbers == {"random d10 15x15": 8.0}
    assert found["ablation"].status == "reproduced"
    assert found["seen-her-greedy"].status == "not testable here"  # no her, no 17x17
    bad = good.assign(mean=[0.2, 0.4, 0.5, 0.3, 0.0])
    found = {v.claim: v for v in verdicts(bad, ["seen-random", "ablation"])}
    assert {v.status for v in found.values()} == {"not reproduced"}


def test_verdicts_set_the_published_values_beside_ours():
    from roughnav.report.verdicts import verdicts

    table = _summary([("our-oracle", 13, 1, 0.9), ("her", 13, 1, 0.7)])
    (found,) = verdicts(table, ["unseen-short"])
    assert found.status == "reproduced"
    assert found.numbers["paper ours"] == 90 and found.numbers["paper her"] == 78
    assert found.numbers["our-oracle d<=3"] == 90.0


def test_relabel_50_reads_the_final_one_step_success_per_proportion(tmp_path):
    from roughnav.report.curves import METRICS, curves_figure, final_success
    from roughnav.report.verdicts import verdicts

    rows = []
    for p, last in ((0.0, 0.6), (0.25, 0.7), (0.5, 0.9), (1.0, 0.5)):
        for step, value in ((100, 0.3), (200, last)):
            for metric in METRICS:
                rows.append(
                    {
                        "unit": f"train/controller/p{p}/g/seed0",
                        "p": p,
                        "group": "g",
                        "metric": metric,
                        "step": step,
                        "value": value,
                    }
                )
    curves = pd.DataFrame(rows)
    final = final_success(curves)
    assert final.to_dict() == {0.0: 0.6, 0.25: 0.7, 0.5: 0.9, 1.0: 0.5}
    table = _summary([("our-oracle-p50", 13, 1, 0.9)])
    (found,) = verdicts(table, ["relabel-50"], final)
    assert found.status == "reproduced" and found.numbers["p=0.5"] == 90.0
    (worse,) = verdicts(table, ["relabel-50"], final.replace({0.9: 0.4}))
    assert worse.status == "not reproduced"
    (none,) = verdicts(table, ["relabel-50"], None)
    assert none.status == "not testable here"
    assert curves_figure(curves, "relabel", tmp_path / "c.png").stat().st_size > 5_000


def test_the_short_distance_summary_pools_distances_up_to_three():
    from roughnav.report.intervals import short_distance_summary

    results = _episodes("g", 13, [1, 2, 3, 5])
    results["success"] = results.distance <= 2  # d 1 and 2 succeed, d 3 and 5 fail
    summary = short_distance_summary(results)
    assert summary.method.tolist() == ["random"]
    assert round(float(summary["mean"].iloc[0]), 4) == round(2 / 3, 4)
    assert summary.basis.iloc[0] == "tasks"


# -- every claim's rule: reproduced, not reproduced, not testable -----------------------------
def _rows(*rows: dict) -> pd.DataFrame:
    base = {"noise": 0.0, "noise_kind": "flip", "group": "g", "missing": False}
    return pd.DataFrame([{**base, **r} for r in rows])


def _r(method, size, d, mean, **extra):
    return {"method": method, "maze_size": size, "distance": d, "mean": mean, **extra}


def _scenarios(mean):
    kinds = ("wall-to-corridor", "corridor-to-wall", "mixed")
    return [_r("our-oracle", 15, d, mean, noise=0.1, noise_kind=k) for k in kinds for d in (1, 15)]


# claim id -> (a table that satisfies its rule, one that does not)
CLAIM_CASES = {
    "seen-ordering": (
        [_r("our-oracle", 13, 5, 0.8), _r("map-planner", 13, 5, 0.9), _r("her", 13, 5, 0.5),
         _r("random", 13, 5, 0.3), _r("our-oracle", 15, 5, 0.8), _r("map-planner", 15, 5, 0.5),
         _r("her", 15, 5, 0.4), _r("random", 15, 5, 0.2)],
        [_r("our-oracle", 13, 5, 0.8), _r("map-planner", 13, 5, 0.9), _r("her", 13, 5, 0.5),
         _r("random", 13, 5, 0.3), _r("our-oracle", 15, 5, 0.3), _r("map-planner", 15, 5, 0.5),
         _r("her", 15, 5, 0.4), _r("random", 15, 5, 0.2)],
    ),
    "seen-random": ([_r("random", 15, 10, 0.08)], [_r("random", 15, 10, 0.2)]),
    "seen-her-greedy": (
        [_r("her", 17, 5, 0.1), _r("random", 17, 5, 0.2)],
        [_r("her", 17, 5, 0.3), _r("random", 17, 5, 0.2)],
    ),
    "unseen-short": (
        [_r("our-oracle", 13, 1, 0.9), _r("her", 13, 1, 0.78)],
        [_r("our-oracle", 13, 1, 0.5), _r("her", 13, 1, 0.78)],
    ),
    "unseen-mapplanner": (
        [_r("map-planner", 13, 1, 0.5), _r("map-planner", 13, 15, 0.05),
         _r("her", 13, 1, 0.6), _r("her", 13, 15, 0.1)],
        [_r("map-planner", 13, 1, 0.5), _r("map-planner", 13, 15, 0.5),
         _r("her", 13, 1, 0.6), _r("her", 13, 15, 0.1)],
    ),
    "imprecise-10": (
        [_r("our-oracle", 15, d, 0.7, noise=0.1) for d in (1, 15)],
        [_r("our-oracle", 15, d, v, noise=0.1) for d, v in ((1, 0.9), (15, 0.5))],
    ),
    "imprecise-scenarios": (_scenarios(0.75), _scenarios(0.3)),
    "ablation": (
        [_r("our-dyna-map", 15, 10, 0.8), _r("our-2d-map", 15, 10, 0.5),
         _r("our-no-map", 15, 5, 0.04)],
        [_r("our-dyna-map", 15, 10, 0.4), _r("our-2d-map", 15, 10, 0.5),
         _r("our-no-map", 15, 5, 0.04)],
    ),
    "continuous-her": (
        [_r("her", 13, 1, 0.4), _r("our-oracle", 13, 1, 0.8)],
        [_r("her", 13, 1, 0.4), _r("our-oracle", 13, 1, 0.5)],
    ),
    "multi-maze": (
        [_r("our-oracle", 13, 5, 0.5, group="one-13"),
         _r("our-oracle", 13, 5, 0.7, group="five-13")],
        [_r("our-oracle", 13, 5, 0.5, group="one-13"),
         _r("our-oracle", 13, 5, 0.52, group="five-13")],
    ),
    "larger-mazes": (
        [_r("our-oracle", s, d, 0.9 if d == 1 else 0.4) for s in (17, 19, 21) for d in (1, 15)],
        [_r("our-oracle", s, d, 0.9 if d == 1 else 0.1) for s in (17, 19, 21) for d in (1, 15)],
    ),
    "oracle-vs-pred": (
        [_r("our-oracle", 15, 5, 0.8), _r("our-pred", 15, 5, 0.7)],
        [_r("our-oracle", 15, 5, 0.8), _r("our-pred", 15, 5, 0.9)],
    ),
}  # fmt: skip


def test_each_claim_rule_reproduces_rejects_and_says_when_it_cannot_test():
    from roughnav.claims import claim_ids
    from roughnav.report.verdicts import verdicts

    assert set(CLAIM_CASES) | {"relabel-50"} == set(claim_ids())
    absent = _rows(_r("scripted", 9, 2, 1.0))  # nothing any rule needs
    for claim, (good, bad) in CLAIM_CASES.items():
        (yes,) = verdicts(_rows(*good), [claim])
        (no,) = verdicts(_rows(*bad), [claim])
        (untestable,) = verdicts(absent, [claim])
        assert (yes.status, no.status) == ("reproduced", "not reproduced"), claim
        assert untestable.status == "not testable here" and untestable.why, claim
        assert yes.numbers, claim


def test_a_rule_met_exactly_is_met_despite_floating_point():
    from roughnav.report.verdicts import verdicts

    # 0.1 + 0.2 > 0.3 in floating point: 30% is still HER's 10% plus 20 points.
    (found,) = verdicts(
        _rows(_r("her", 13, 1, 0.1), _r("our-oracle", 13, 1, 0.3)), ["continuous-her"]
    )
    assert found.status == "reproduced"
    five = [
        _r("our-oracle", 13, 5, 0.2, group="one-13"),
        _r("our-oracle", 13, 5, 0.3, group="five-13"),
    ]
    (found,) = verdicts(_rows(*five), ["multi-maze"])
    assert found.status == "reproduced"
    # HER at d = 1 and 2: 40% and 96%, a mean of 0.6799999999999999, 10 points from 78%.
    near = [_r("our-oracle", 13, 1, 0.9), _r("her", 13, 1, 0.4), _r("her", 13, 2, 0.96)]
    (found,) = verdicts(_rows(*near), ["unseen-short"])
    assert found.status == "reproduced"
    # Map Planner's mean of 17% is HER's 12% plus 5 points, though 0.12 + 0.05 < 0.17.
    far = [_r("map-planner", 13, 1, 0.34), _r("map-planner", 13, 15, 0.0)]
    far += [_r("her", 13, 1, 0.24), _r("her", 13, 15, 0.0)]
    (found,) = verdicts(_rows(*far), ["unseen-mapplanner"])
    assert found.status == "reproduced"
    # A pooled mean of three 10% cells is 0.10000000000000002: still at most 10%.
    (found,) = verdicts(_rows(_r("random", 15, 10, (0.1 + 0.1 + 0.1) / 3)), ["seen-random"])
    assert found.status == "reproduced"


def test_continuous_her_needs_our_method_ahead_of_every_baseline_on_average():
    from roughnav.report.verdicts import verdicts

    short = [_r("her", 13, 1, 0.1), _r("our-oracle", 13, 1, 0.5)]
    short += [_r("her", 13, 5, 0.0), _r("our-oracle", 13, 5, 0.1)]
    (alone,) = verdicts(_rows(*short), ["continuous-her"])
    assert alone.status == "reproduced"
    planner = [_r("map-planner", 13, 1, 0.9), _r("map-planner", 13, 5, 0.6)]
    (behind,) = verdicts(_rows(*short, *planner), ["continuous-her"])
    assert behind.status == "not reproduced"
    assert behind.numbers["map-planner mean"] == 75.0
    assert behind.numbers["our-oracle mean"] == 30.0


def test_the_interval_contains_the_mean_and_shrinks_with_more_tasks():
    from roughnav.report.intervals import success_intervals

    rng = np.random.default_rng(0)
    widths = []
    for tasks in (10, 200):
        frame = pd.DataFrame(
            {
                "method": "m",
                "distance": 1,
                "train_seed": 0,
                "maze": rng.integers(0, 5, tasks).astype(str),
                "success": rng.random(tasks) < 0.6,
            }
        )
        table = success_intervals(frame, ("method",))
        assert table.basis.tolist() == ["mazes"]  # one seed, several mazes
        mean = frame.groupby("maze").success.mean().mean()
        assert table.lo[0] <= mean <= table.hi[0]
        widths.append(table.hi[0] - table.lo[0])
    assert widths[1] < widths[0]


# -- the paper's layouts ------------------------------------------------------------------------
def _noisy(kind: str, q: float, rate: float, distances=(1, 5, 15)) -> pd.DataFrame:
    frame = _episodes("seen-15", 15, list(distances)).assign(
        method="our-oracle", noise=q, noise_kind=kind
    )
    frame["success"] = np.arange(len(frame)) % 4 < 4 * rate
    return frame


def test_imprecise_map_gets_figure_5_per_flip_proportion_and_the_appendix_e_scenarios(tmp_path):
    from roughnav.report.artefacts import paper_artefacts

    results = pd.concat(
        [
            _noisy("flip", 0.1, 0.75),
            _noisy("flip", 0.3, 0.25),
            _noisy("wall-to-corridor", 0.1, 0.5),
            _noisy("corridor-to-wall", 0.1, 1.0),
            _noisy("mixed", 0.05, 0.25),
        ],
        ignore_index=True,
    )
    table = summarise(results, pd.DataFrame())
    found = paper_artefacts(
        table, results, ["imprecise-10", "imprecise-scenarios"], tmp_path, "imprecise"
    )
    figure5, appendix = found
    assert figure5.key == "figure-5" and figure5.figure.stat().st_size > 10_000
    assert figure5.table.flip.tolist() == ["10%", "30%"]  # a row per flip proportion
    assert [c.split(" [")[0] for c in figure5.table["d=5"]] == ["75.0", "25.0"]
    rows = appendix.table.set_index(["scenario", "proportion"])["success d<=15 (%)"]
    assert rows[("corridor-to-wall", "10%")].startswith("100.0")
    assert rows[("wall-to-corridor", "10%")].startswith("50.0")
    assert rows[("mixed", "5%")].startswith("25.0")
    assert "flip" not in set(appendix.table.scenario)
    assert not figure5.title.endswith(")")  # no label for the paper's profiles
    # A profile beyond the paper labels every artefact's title (the figures' titles too).
    note = " (improved: beyond the paper)"
    labelled = paper_artefacts(
        table, results, ["imprecise-10", "imprecise-scenarios"], tmp_path, "imp", note=note
    )
    assert [a.title.endswith(note) for a in labelled] == [True, True]


def test_the_multi_maze_rule_judges_17x17_far_and_near_where_the_study_ran_it():
    """13x13 five mazes 20 points up; 17x17 as the paper says (little change near, +30 far)
    is reproduced; no gain far, or a large change near, is not."""
    from roughnav.report.verdicts import verdicts

    def table(one_far, five_far, one_near, five_near):
        rows = [_r("our-oracle", 13, 5, 0.5, group="one-13")]
        rows += [_r("our-oracle", 13, 5, 0.7, group="five-13")]
        for group, near, far in (("one-17", one_near, one_far), ("five-17", five_near, five_far)):
            rows += [_r("our-oracle", 17, d, near, group=group) for d in (1, 5, 10)]
            rows += [_r("our-oracle", 17, d, 0.5, group=group) for d in (15, 20, 25)]
            rows += [_r("our-oracle", 17, d, far, group=group) for d in (30, 35)]
        return _rows(*rows)

    (paper,) = verdicts(table(0.2, 0.5, 0.9, 0.92), ["multi-maze"])
    assert paper.status == "reproduced"
    assert paper.numbers["five mazes 17x17 d>=30"] == 50.0
    assert paper.numbers["one maze 17x17 d<=10"] == 90.0
    (no_gain,) = verdicts(table(0.2, 0.3, 0.9, 0.92), ["multi-maze"])
    (near_moved,) = verdicts(table(0.2, 0.5, 0.6, 0.9), ["multi-maze"])
    assert no_gain.status == near_moved.status == "not reproduced"
    (thirteen_only,) = verdicts(
        _rows(*table(0.2, 0.3, 0.6, 0.9).query("maze_size == 13").to_dict("records")),
        ["multi-maze"],
    )
    assert (
        thirteen_only.status == "reproduced"
        and "five mazes 17x17 d>=30" not in thirteen_only.numbers
    )


def test_multi_maze_sets_five_training_mazes_against_one(tmp_path):
    from roughnav.report.artefacts import paper_artefacts

    one = _episodes("one-13", 13, [1, 10]).assign(method="our-oracle")
    five = _episodes("five-13", 13, [1, 10]).assign(method="our-oracle", success=True)
    results = pd.concat([one, five], ignore_index=True)
    table = summarise(results, pd.DataFrame())
    (found,) = paper_artefacts(
        table, results, ["multi-maze"], tmp_path, "mm", {"one-13": 1, "five-13": 5}
    )
    rows = found.table.set_index("trained")
    assert rows.loc["difference (5 - 1, points)", ["d=1", "d=10"]].tolist() == [50.0, 50.0]
    assert rows.loc["5 mazes", "d=1"] == "100.0 [100.0, 100.0]"
    assert rows.loc["1 maze", "d=1"].startswith("50.0 [")
    assert "5 training mazes against 1" in found.title
    assert paper_artefacts(table, results, ["multi-maze"], tmp_path, "mm", None) == []


def test_continuous_reports_distance_one_beside_the_papers_her(tmp_path):
    from roughnav.report.artefacts import paper_artefacts

    results = pd.concat(
        [
            _episodes("seen-13", 13, [1, 2]).assign(method="her"),
            _episodes("seen-13", 13, [1, 2]).assign(method="our-oracle", success=True),
        ],
        ignore_index=True,
    )
    table = summarise(results, pd.DataFrame())
    (found,) = paper_artefacts(table, results, ["continuous-her"], tmp_path, "c")
    rows = found.table.set_index("method")
    assert rows.loc["her", "paper (%)"] == "about 40"
    assert rows.loc["our-oracle", "success d=1 (%)"] == "100.0 [100.0, 100.0]"


def test_every_claim_has_its_study_and_a_docs_page_that_states_it():
    import importlib.util

    from roughnav.claims import paper_claims

    root = Path(__file__).resolve().parents[1]
    spec = importlib.util.spec_from_file_location("gen_pages", root / "docs" / "gen_pages.py")
    pages = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(pages)
    for claim in paper_claims()["claims"]:
        page = pages.study_page(root / "studies" / f"{claim['study']}.yaml", [])
        assert f"**`{claim['id']}`**: {claim['text']}" in page, claim["id"]
        assert "*Rule:*" in page.split(f"**`{claim['id']}`**", 1)[1].split("\n- ", 1)[0]


def test_the_claims_and_the_studies_agree():
    from pathlib import Path

    from roughnav.claims import paper_claims
    from roughnav.pipeline import load_study_file

    root = Path(__file__).resolve().parents[1]
    for claim in paper_claims()["claims"]:
        path = root / "studies" / f"{claim['study']}.yaml"
        assert path.is_file(), f"claim {claim['id']} names a study {claim['study']!r} with no file"
        assert claim["id"] in load_study_file(path).study["claims"], claim["id"]


def test_the_realisation_table_appears_only_where_a_setting_has_several_draws():
    from roughnav.report.tables import realisations

    one = _noisy("flip", 0.1, 0.5).assign(noise_seed=0)
    assert realisations(one, pd.DataFrame()) is None
    assert realisations(one.drop(columns="noise_seed"), pd.DataFrame()) is None
    other = _noisy("flip", 0.1, 1.0).assign(noise_seed=4)
    single = _noisy("flip", 0.3, 0.25).assign(noise_seed=0)
    table = realisations(pd.concat([one, other, single], ignore_index=True), pd.DataFrame())
    assert set(table.noise) == {0.1}  # the once-drawn 30% setting is not repeated here
    rates = table[table.distance == 5].set_index("noise_seed")["mean"]
    assert rates.to_dict() == {0: 0.5, 4: 1.0}


ROOT = Path(__file__).resolve().parents[1]
COMMITTED = sorted((ROOT / "reports").glob("*/*/data/export.json"))


@pytest.mark.parametrize("export", COMMITTED, ids=["/".join(p.parts[-4:-2]) for p in COMMITTED])
def test_every_committed_report_is_what_its_data_gives_today(export, tmp_path):
    from roughnav.report.build import report_from_export

    folder = export.parent.parent
    result = report_from_export(folder, tmp_path)
    study = result["study"]
    for name in (f"{study}-success.md", f"{study}-verdicts.json"):
        assert (tmp_path / name).read_text() == (folder / name).read_text(), (
            f"{folder / name} is not what its data gives today: run `make reports`"
        )


def test_a_study_with_a_tuning_search_judges_relabel_50_on_its_trials(tmp_path):
    """The study run trains the default proportion only; the search trained all four."""
    import pandas as pd

    from roughnav.report.build import report_from_export
    from roughnav.report.data import read_export, write_export

    data = read_export(ROOT / "reports" / "relabel_tuning" / "quick")
    table = pd.DataFrame(
        {
            "trial": [0, 1, 2, 3, 4],
            "state": ["COMPLETE"] * 4 + ["FAIL"],
            "controller.relabel_proportion": [0.0, 0.25, 0.5, 1.0, 0.5],
            "value": [0.5, 0.6, 0.9, 0.7, "-"],
        }
    )
    cases = (([0.5, 0.6, 0.9, 0.7], "reproduced"), ([0.5, 0.95, 0.9, 0.7], "not reproduced"))
    for values, status in cases:
        table["value"] = [*values, "-"]
        data.tuning = {**data.tuning, "table": table}
        folder = tmp_path / status.replace(" ", "-")
        write_export(data, folder)
        result = report_from_export(folder, tmp_path / "out" / folder.name)
        found = {v.claim: v for v in result["verdicts"]}
        assert found["relabel-50"].status == status


def test_the_reports_index_and_the_front_page_results_are_generated_from_the_exports(tmp_path):
    import shutil

    from roughnav.cli import main

    assert any(p.parts[-4] == "smoke" for p in COMMITTED), "the smoke study's report is committed"
    readme = tmp_path / "README.md"
    shutil.copy(ROOT / "README.md", readme)
    out = tmp_path / "reports"
    assert (
        main(
            [
                "report",
                "--all",
                "--from",
                str(ROOT / "reports"),
                "--out",
                str(out),
                "--readme",
                str(readme),
            ]
        )
        == 0
    )
    assert (out / "README.md").read_text() == (ROOT / "reports" / "README.md").read_text(), (
        "reports/README.md is stale: run `make reports`"
    )
    assert readme.read_text() == (ROOT / "README.md").read_text(), (
        "README.md's results table is stale: run `make reports`"
    )


def test_an_index_row_of_a_narrowed_run_says_what_it_ran(tmp_path):
    from roughnav.report.index import index_markdown, index_row, results_markdown

    table = {
        "profile": "quick",
        "git commit": "0" * 40,
        "uncommitted changes": "False",
        "CPU": "cpu",
        "precision": "float32",
        "threads": "1",
    }
    result = {"study": "ablation", "provenance": {"table": table}, "verdicts": [], "failures": []}
    whole = index_row(result, tmp_path / "ablation" / "quick", tmp_path)
    narrowed = index_row(
        {**result, "narrowed": "seeds 0"}, tmp_path / "ablation" / "quick", tmp_path
    )
    assert whole["profile"] == "quick" and narrowed["profile"] == "quick, seeds 0 only"
    assert "| quick, seeds 0 only |" in index_markdown([narrowed])
    assert "seeds 0 only" not in results_markdown([whole])


def test_each_verdict_says_the_seeds_it_rests_on_and_how_many_agree_alone():
    from roughnav.report.verdicts import (
        NOT_REPRODUCED,
        REPRODUCED,
        Verdict,
        seed_support,
        verdict_markdown,
    )

    def v(claim, status):
        return Verdict(claim, status, "a rule")

    pooled = [v("a", REPRODUCED), v("b", NOT_REPRODUCED), v("relabel-50", REPRODUCED)]
    alone = {
        0: [v("a", REPRODUCED), v("b", NOT_REPRODUCED)],
        1: [v("a", NOT_REPRODUCED), v("b", NOT_REPRODUCED)],
        2: [v("a", REPRODUCED), v("b", NOT_REPRODUCED)],
    }
    support = seed_support(pooled, [0, 1, 2], alone)
    assert support == {
        "a": "seeds 0, 1, 2; 2 of 3 alone agree",
        "b": "seeds 0, 1, 2; 3 of 3 alone agree",
        "relabel-50": "seeds 0, 1, 2, pooled",  # judged on the training curves only
    }
    assert seed_support(pooled[:1], [4], None) == {"a": "seed 4 only"}
    assert seed_support(pooled, [], None) == {}
    table = verdict_markdown(pooled, support)
    assert "| claim | verdict | rests on |" in table and "2 of 3 alone agree" in table
    assert "rests on" not in verdict_markdown(pooled)


def test_a_claim_judged_on_two_kinds_of_machine_shows_each_verdict_and_whether_they_agree(
    tmp_path,
):
    """The same study and profile computed on two CPU kinds: the index says both verdicts."""
    from roughnav.cli import main
    from roughnav.report.data import read_export, write_export

    source = tmp_path / "exports"
    first = read_export(ROOT / "reports" / "ablation" / "quick")
    write_export(first, source / "ablation" / "quick" / "data")
    other = read_export(ROOT / "reports" / "ablation" / "quick")
    table = {**other.provenance["table"], "CPU": "Other CPU", "precision": "bfloat16"}
    other.provenance = {**other.provenance, "table": table}
    results = other.results.copy()
    write_export(other, source / "ablation" / "quick-other" / "data")

    def index() -> str:
        out = tmp_path / "out"
        assert main(["report", "--all", "--from", str(source), "--out", str(out)]) == 0
        return (out / "README.md").read_text()

    text = index()
    section = text.split("## Verdicts on each kind of machine")[1]
    assert "`ablation` (ablation, quick): the same on all 2 kinds" in section
    assert "on Other CPU (AVX512 kernels), bfloat16 at `c9b7f7c93154` (seeds 0, 1, 2" in section
    intel = "Intel(R) Xeon(R) Processor @ 2.60GHz (AVX512 kernels), float32"
    assert f"on {intel} at `c9b7f7c93154`" in section
    assert "different commits" not in section

    # On the other CPU the full method fails every far task: the kinds disagree.
    far = (results.method == "our-dyna-map") & (results.distance >= 10)
    other.results = results.assign(success=results.success.where(~far, False))
    write_export(other, source / "ablation" / "quick-other" / "data")
    section = index().split("## Verdicts on each kind of machine")[1]
    assert "(ablation, quick): **differs by kind of machine**" in section
    # Computed at another commit as well: the index says code differs too.
    table = {**table, "git commit": "1" * 40}
    other.provenance = {**other.provenance, "table": table}
    write_export(other, source / "ablation" / "quick-other" / "data")
    section = index().split("## Verdicts on each kind of machine")[1]
    assert (
        "(ablation, quick): **differs between records** (computed at different commits: "
        "code as well as machine differ)"
    ) in section
    assert "[not reproduced](ablation/quick-other/ablation-success.md) on Other CPU" in section

    # The same CPU and precision with torch's kernels capped at AVX2: another kind.
    capped = {**first.provenance["table"], "torch CPU capability": "AVX2"}
    other.provenance = {**first.provenance, "table": capped}
    write_export(other, source / "ablation" / "quick-other" / "data")
    section = index().split("## Verdicts on each kind of machine")[1]
    assert f"on {intel.replace('AVX512', 'AVX2')} at `c9b7f7c93154`" in section
    assert f"on {intel} at `c9b7f7c93154`" in section

    # One kind of machine only: no such section.
    import shutil

    shutil.rmtree(source / "ablation" / "quick-other")
    assert "Verdicts on each kind of machine" not in index()
