"""Noise realisations, code digests, what-changed reasons and local workers."""

import re

import pandas as pd
import pytest
from helpers import (
    PIPELINE,
    tiny_with,
    unit_keys,
    write_study,
)

from roughnav.errors import RoughnavError
from roughnav.pipeline import (
    Workspace,
    expand,
    resolve_study,
    run_study,
)


def test_noise_realisations_are_a_unit_each_and_the_first_draw_keeps_its_key(tmp_path):
    single = tiny_with(noise=[{"proportion": 0.1, "kind": "flip"}], methods=[{"name": "random"}])
    drawn = tiny_with(
        noise=[{"proportion": 0.1, "kind": "flip", "seed": [0, 3]}], methods=[{"name": "random"}]
    )
    one = unit_keys(resolve_study(write_study(tmp_path, single, "one.yaml")))
    two = unit_keys(resolve_study(write_study(tmp_path, drawn, "two.yaml")))
    evals = sorted(n for n in two if n.startswith("evaluate/"))
    assert evals == [
        "evaluate/random/g5/q0.1-flip-draw3/seed0",
        "evaluate/random/g5/q0.1-flip-draw3/seed1",
        "evaluate/random/g5/q0.1-flip/seed0",
        "evaluate/random/g5/q0.1-flip/seed1",
    ]
    # Listing more draws adds units; the draw a study evaluated before keeps its cache.
    assert two["evaluate/random/g5/q0.1-flip/seed0"] == one["evaluate/random/g5/q0.1-flip/seed0"]
    for bad, shown in (([], "[]"), ([1, 1], "[1, 1]")):
        doc = tiny_with(noise=[{"proportion": 0.1, "seed": bad}])
        path = write_study(tmp_path, doc, "bad.yaml")
        pattern = rf"noise\.0\.seed: .*distinct noise seeds.*{re.escape(shown)}"
        with pytest.raises(RoughnavError, match=pattern):
            resolve_study(path)


def test_a_studys_own_noise_kind_is_evaluated_and_keys_its_units(tmp_path, monkeypatch):
    (tmp_path / "study_noise.py").write_text(
        "from roughnav.plugins import noise_plugin\n"
        "from roughnav.roughmap import NOISE_FUNCTIONS\n\n\n"
        "@noise_plugin\n"
        "def again(grid, q, rng):\n"
        "    return NOISE_FUNCTIONS['flip'](grid, q, rng)  # the built-in kind, as a plug-in\n"
    )
    monkeypatch.syspath_prepend(str(tmp_path))
    doc = tiny_with(
        noise=[
            {"proportion": 0.0},
            *({"proportion": 0.5, "kind": k} for k in ("flip", "study_noise:again")),
        ],
        methods=[{"name": "scripted"}],
        seeds=[0],
    )
    study = resolve_study(write_study(tmp_path, doc))
    units = {u.name: u for u in expand(study, PIPELINE)}
    mine = [n for n in units if "study_noise" in n]
    assert mine == ["evaluate/scripted/g5/q0.5-study_noise:again/seed0"]
    assert "study_noise" in units[mine[0]].deps["code"]
    assert all("study_noise" not in u.deps["code"] for n, u in units.items() if n not in mine)
    workspace = Workspace(tmp_path / "ws")
    summary = run_study(study, PIPELINE, workspace, track=False, targets=("evaluate",))
    assert not summary.failed and summary.count("computed") == 3
    folder = tmp_path / "ws" / "units" / "evaluate"
    results = pd.concat(pd.read_parquet(p) for p in folder.glob("*/results.parquet"))
    columns = ["maze", "distance", "task", "success", "steps", "replans", "outcome"]
    runs = {
        (q, kind): rows[columns].sort_values(columns[:3]).reset_index(drop=True)
        for (q, kind), rows in results.groupby(["noise", "noise_kind"])
    }
    pd.testing.assert_frame_equal(runs[(0.5, "flip")], runs[(0.5, "study_noise:again")])
    assert not runs[(0.5, "flip")].equals(runs[(0.0, "flip")])  # the noise reached the map


@pytest.mark.slow
def test_a_study_with_two_noise_draws_pools_them_and_reports_each(tmp_path):
    from roughnav.report.build import build_report
    from roughnav.tracking import tracking_uri

    doc = tiny_with(
        noise=[{"proportion": 0.5, "kind": "flip", "seed": [0, 1]}],
        methods=[{"name": "scripted", "options": {"navigator": "paper"}}],
        groups=[{"name": "g9", "evaluate": ["9:0"]}],
        seeds=[0],
        evaluation={"distances": [4, 8], "n_tasks": 12, "budget": 40},
    )
    workspace = Workspace(tmp_path / "ws")
    summary = run_study(resolve_study(write_study(tmp_path, doc)), PIPELINE, workspace)
    assert not summary.failed
    report = build_report(tracking_uri(workspace.root), "tiny", tmp_path / "report")
    drawn = pd.read_csv(tmp_path / "report" / "tiny-realisations.csv")
    assert sorted(set(drawn.noise_seed)) == [0, 1]
    assert drawn["mean"].nunique() > 1  # the two draws of the map differ, and so do the results
    table = report["table"].set_index("distance")
    for d in (4, 8):
        per_draw = drawn[drawn.distance == d]["mean"]
        assert len(per_draw) == 2
        # One table row per distance: the draws pooled (equal task counts, so the mean of them).
        assert table.loc[d, "mean"] == pytest.approx(per_draw.mean())
    text = report["markdown"].read_text()
    assert "## Noise realisations" in text and "Noise realisations" in report["html"].read_text()
