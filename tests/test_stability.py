"""Verdict stability: redraws of seeds, mazes and tasks, shared by the methods, judged again."""

import numpy as np
import pandas as pd

from roughnav.report.stability import Redraws, verdict_stability
from roughnav.report.tables import summarise, summary_keys
from roughnav.report.verdicts import verdicts


def _episodes(rates, seeds=(0, 1, 2), mazes=("m0",), distances=(5, 10, 15), tasks=50, group="g"):
    """Episodes where method's task t succeeds when t < rate * tasks (rate per seed)."""
    rows = []
    for method, by_seed in rates.items():
        for seed in seeds if not isinstance(by_seed, float) else (0,):
            rate = by_seed if isinstance(by_seed, float) else by_seed[seed]
            for maze in mazes:
                for d in distances:
                    for t in range(tasks):
                        rows.append(
                            {
                                "method": method,
                                "maze_size": 15,
                                "maze": maze,
                                "train_seed": seed,
                                "distance": d,
                                "task": t,
                                "success": t < round(rate * tasks),
                                "group": group,
                                "noise": 0.0,
                                "noise_kind": "flip",
                            }
                        )
    return pd.DataFrame(rows)


def _stability(results, claims, **kw):
    missing = pd.DataFrame()
    found = verdicts(summarise(results, missing), claims)
    return found, verdict_stability(results, missing, found, summary_keys(results), **kw)


def test_a_verdict_far_from_its_rules_bound_holds_in_every_redraw():
    results = _episodes({"our-dyna-map": [0.9] * 3, "our-2d-map": [0.3] * 3, "our-no-map": 0.0})
    found, held = _stability(results, ["ablation"])
    assert found[0].status == "reproduced"
    assert held["ablation"].share == 1.0 and held["ablation"].redraws == 200
    # The no-map method has one seed: kept in every redraw, so the rule stays testable.
    assert held["ablation"].over == ("seeds", "tasks")
    assert held["ablation"].phrase() == "holds in 100% of 200 redraws of seeds and tasks"


def test_a_verdict_that_turns_on_one_seed_holds_in_some_redraws_only_and_repeats_by_seed():
    # Seed 2's dynamic map is far worse: the pooled mean is just above open-loop's.
    dyna = {0: 0.62, 1: 0.62, 2: 0.42}
    results = _episodes({"our-dyna-map": dyna, "our-2d-map": [0.52] * 3, "our-no-map": 0.0})
    found, held = _stability(results, ["ablation"])
    assert found[0].status == "reproduced"
    assert 0.2 < held["ablation"].share < 0.9
    _, again = _stability(results, ["ablation"])
    assert again["ablation"] == held["ablation"]


def test_redraws_are_shared_by_methods_and_groups_and_average_to_the_pooled_table():
    """Two groups evaluated on the same mazes, with the same successes task by task, get the
    same mean in every redraw (the draw is shared); the redraws' mean is the pooled mean."""
    one = _episodes({"our-oracle": [0.5, 0.7, 0.6]}, mazes=("a", "b", "c"), group="one-13")
    five = one.assign(group="five-13")
    results = pd.concat([one, five], ignore_index=True)
    index = Redraws(results, summary_keys(results))
    assert index.levels() == ("seeds", "mazes", "tasks")
    rng = np.random.default_rng(0)
    cells = index.cells.assign(row=range(len(index.cells)))
    ones = cells[cells.group == "one-13"].sort_values("distance").row.to_numpy()
    fives = cells[cells.group == "five-13"].sort_values("distance").row.to_numpy()
    draws = np.array([index.means(rng) for _ in range(400)])
    assert np.array_equal(draws[:, ones], draws[:, fives])
    assert draws[:, ones].std(axis=0).min() > 0  # the draws do move the means
    np.testing.assert_allclose(draws.mean(axis=0), 0.6, atol=0.02)


def test_not_testable_verdicts_and_the_relabel_claim_are_not_redrawn():
    results = _episodes({"our-oracle": [0.5] * 3})
    found, held = _stability(results, ["ablation"])
    assert found[0].status == "not testable here" and held == {}


def test_the_relabel_claim_is_redrawn_over_each_proportions_seeds():
    from roughnav.report.stability import relabel_stability
    from roughnav.report.tuning import trials_seed_values
    from roughnav.report.verdicts import relabel_50

    table = pd.DataFrame(
        {
            "state": ["COMPLETE"] * 4 + ["FAIL"],
            "controller.relabel_proportion": [0.0, 0.25, 0.5, 1.0, 0.5],
            "per-seed values": [
                "0.800, 0.820, 0.780",
                "0.940, 1.000, 0.960",
                "1.000, 0.940, 0.960",
                "0.900, 0.920, 0.880",
                "-",
            ],
        }
    )
    values = trials_seed_values(table)
    assert values == {0.0: [0.8, 0.82, 0.78], 0.25: [0.94, 1.0, 0.96], 0.5: [1.0, 0.94, 0.96],
                      1.0: [0.9, 0.92, 0.88]}  # fmt: skip

    def held(values):
        final = pd.Series({p: float(np.mean(v)) for p, v in values.items()})
        return relabel_stability(values, relabel_50(pd.DataFrame(), final))

    tie = held(values)  # 0.25 and 0.5 both 96.7: a redraw tips it either way
    assert tie.over == ("seeds",) and 0.2 < tie.share < 0.8
    clear = held({**values, 0.5: [1.0, 1.0, 1.0]})  # no redraw of the others beats it
    assert clear.share == 1.0
    assert held({p: v[:1] for p, v in values.items()}) is None  # one seed a proportion
