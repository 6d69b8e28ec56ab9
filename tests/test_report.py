"""The study report: tables and figures survive uneven groups and missing distances."""

import pandas as pd

from roughnav.evaluation.results import COLUMNS
from roughnav.report.study import markdown_table, success_figure, summarise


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
    assert "| random, g13 | 50.0 ± 0.0 | 50.0 ± 0.0 | - |" in markdown_table(table)
