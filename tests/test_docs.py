"""The docs' examples run as written: the plug-in modules of the extending guide and the
Python API guide's snippet."""

import re
import sys
from pathlib import Path

DOCS = Path(__file__).resolve().parents[1] / "docs"


def blocks(page: str, language: str = "python") -> list[str]:
    """The fenced code blocks of one language on a docs page."""
    text = (DOCS / page).read_text()
    return re.findall(rf"```{language}\n(.*?)```", text, re.DOTALL)


def test_the_extending_guides_plug_ins_run_as_written(tmp_path, monkeypatch):
    from roughnav.cli import main
    from roughnav.evaluation import EvaluationConfig, evaluate
    from roughnav.maze import make_maze
    from roughnav.pipeline.registry import build_method
    from roughnav.roughmap import RoughMap, add_noise

    for code in blocks("guide/extending.md"):
        name = re.match(r"# (\w+)\.py\n", code).group(1)
        (tmp_path / f"{name}.py").write_text(code)
    monkeypatch.syspath_prepend(str(tmp_path))
    maze = make_maze(7, 0)
    lazy = build_method("lazy", "my_method:Lazy", "lazy", {})
    result = evaluate(lazy, [maze], EvaluationConfig(distances=(1,), n_tasks=3, budget=5))
    assert set(result.results.method) == {"lazy"} and len(result.results) == 3
    # The guide's command line: `roughnav evaluate --method my_method:Lazy --mazes ...`.
    args = ["evaluate", "--method", "my_method:Lazy", "--mazes", "7:0", "--distances", "1"]
    assert main([*args, "--tasks", "3", "--json"]) == 0
    exact = RoughMap.from_maze(make_maze(9, 0))
    noisy = add_noise(exact, 0.5, "my_noise:stripes", seed=0)
    assert (noisy.occupancy != exact.occupancy).any() and (noisy.occupancy[0] == 1).all()
    sys.modules.pop("my_method", None)
    sys.modules.pop("my_noise", None)


def test_the_python_api_guides_snippet_runs(tmp_path):
    code = blocks("guide/python-api.md")[1]
    scope: dict = {}
    exec(compile(code, "python-api.md", "exec"), scope)  # noqa: S102 - our own docs
    assert scope["result"].results.success.mean() > 0.5
