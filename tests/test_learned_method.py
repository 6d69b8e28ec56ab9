"""Our method end to end from checkpoints: tiny CVAE + tiny controller -> evaluate."""

import json
from dataclasses import replace

import numpy as np
import pytest
from helpers import tiny_controller

from roughnav.cli import main
from roughnav.errors import RoughnavError
from roughnav.evaluation import EvaluationConfig, evaluate, make_method
from roughnav.learned.cvae import CVAE_CONFIGS
from roughnav.learned.entry import run_controller_training, run_cvae_training
from roughnav.maze import generate_maze

CTRL_CFG = tiny_controller(learning_starts=64, eval_every=150, eval_tasks=5)


@pytest.fixture(scope="module")
def checkpoints(tmp_path_factory):
    out = tmp_path_factory.mktemp("learned")
    cvae_cfg = replace(CVAE_CONFIGS["default"], epochs=1, max_updates=20)
    cvae = run_cvae_training(
        # Paper-style specs carry their style: (size, seed, "paper").
        cvae_cfg,
        out,
        n_views=400,
        data_mazes=((5, 0), (7, 0, "paper")),
        held_out=((7, 1, "paper"),),
    )
    ctrl = run_controller_training(CTRL_CFG, [(7, 0)], out, cvae["checkpoint"])
    return cvae, ctrl


@pytest.mark.slow
def test_entry_points_return_checkpoints_and_metrics(checkpoints):
    cvae, ctrl = checkpoints
    assert {"patch_fidelity", "reference_patch_fidelity", "chance"} <= set(cvae["metrics"])
    assert "eval/one_step_success" in ctrl["metrics"]
    assert "eval/patch_fidelity" in cvae["history"][-1]


@pytest.mark.parametrize("name", ["our-oracle", "our-pred"])
def test_our_method_evaluates_from_checkpoints(checkpoints, name):
    cvae, ctrl = checkpoints
    method = make_method(name, controller=ctrl["checkpoint"], cvae=cvae["checkpoint"])
    result = evaluate(method, [generate_maze(7, 0)], EvaluationConfig(distances=(1, 3), n_tasks=3))
    assert len(result.results) == 6 and set(result.results.method) == {name}
    assert (result.results.steps <= 100).all()


@pytest.mark.slow
def test_an_interrupted_controller_training_resumes_to_the_same_checkpoint(checkpoints, tmp_path):
    """The study's train stage path: the entry point with a resume file, killed after its
    state was written at step 100, then rerun: the bits of the uninterrupted fixture."""
    import torch

    from roughnav.learned.controller import Resume, load_controller

    cvae, ctrl = checkpoints

    class SaveAt100(Resume):
        def due(self) -> bool:
            self.calls = getattr(self, "calls", 0) + 1
            return self.calls == 100

    class Killed(Exception):
        pass

    def kill_at_120(step: int, total: int, row: dict) -> None:
        if step == 120:
            raise Killed

    path = tmp_path / "resume" / "unit.pt"
    with pytest.raises(Killed):
        run_controller_training(
            CTRL_CFG, [(7, 0)], tmp_path, cvae["checkpoint"], kill_at_120, resume=SaveAt100(path)
        )
    summary = run_controller_training(CTRL_CFG, [(7, 0)], tmp_path, cvae["checkpoint"], resume=path)
    assert summary["runtime"]["resumed_from_step"] == 100 and not path.exists()
    assert ctrl["runtime"]["resumed_from_step"] == 0
    whole, resumed = load_controller(ctrl["checkpoint"]), load_controller(summary["checkpoint"])
    untimed = [
        [{k: v for k, v in row.items() if not k.startswith("time/")} for row in run.history]
        for run in (whole, resumed)
    ]
    assert untimed[0] == untimed[1]
    for name, tensor in whole.network.state_dict().items():
        assert torch.equal(tensor, resumed.network.state_dict()[name]), name


def test_cli_evaluate_our_oracle(checkpoints, capsys):
    cvae, ctrl = checkpoints
    args = ["evaluate", "--method", "our-oracle", "--mazes", "7:0", "--distances", "1"]
    args += ["--tasks", "2", "--controller", ctrl["checkpoint"], "--cvae", cvae["checkpoint"]]
    assert main([*args, "--json"]) == 0
    assert "1" in json.loads(capsys.readouterr().out)["success_by_distance"]


def test_missing_checkpoints_are_reported(tmp_path):
    with pytest.raises(RoughnavError, match="needs a controller checkpoint"):
        make_method("our-oracle")
    method = make_method("our-oracle", controller=str(tmp_path / "none.pt"))
    with pytest.raises(RoughnavError, match="does not exist"):
        evaluate(method, [generate_maze(7, 0)], EvaluationConfig(distances=(1,), n_tasks=1))


def test_sampled_landmarks_are_seeded_per_episode(checkpoints):
    """The paper navigator samples z per view; batched and one-at-a-time runs still agree."""
    from roughnav.evaluation.methods import navigator_for

    cvae, ctrl = checkpoints
    nav = navigator_for("discrete", {"navigator": "paper"})
    method = make_method(
        "our-oracle", controller=ctrl["checkpoint"], cvae=cvae["checkpoint"], navigator=nav
    )
    mazes = [generate_maze(7, 0)]
    runs = [
        evaluate(method, mazes, EvaluationConfig(distances=(1, 3), n_tasks=4, batched=batched))
        for batched in (True, False)
    ]
    assert runs[0].results.equals(runs[1].results)
    assert runs[0].edges.equals(runs[1].edges)
    assert method.setup(mazes[0], None, None, 0).generator.samples_z


def test_true_landmarks_instrument_hands_the_navigator_the_real_views(checkpoints, capsys):
    from roughnav.envs import DiscreteMazeEnv
    from roughnav.planning import GroundTruthGenerator
    from roughnav.roughmap import RoughMap

    cvae, ctrl = checkpoints
    maze = generate_maze(7, 0)
    panoramas = DiscreteMazeEnv(maze=maze).panoramas
    truth = make_method("our-oracle", controller=ctrl["checkpoint"], landmarks="truth")
    setup = truth.setup(maze, RoughMap.from_maze(maze), panoramas, 0)
    assert isinstance(setup.generator, GroundTruthGenerator)
    cell = tuple(int(v) for v in maze.free_cells[3])
    view = setup.generator.landmark(RoughMap.from_maze(maze), cell)
    assert (view == panoramas[maze.cell_index[cell]]).all()
    learned = make_method("our-oracle", controller=ctrl["checkpoint"], cvae=cvae["checkpoint"])
    assert not isinstance(learned.setup(maze, None, panoramas, 0).generator, GroundTruthGenerator)
    message = "unknown landmarks 'dream': use one of cvae, retrieval, truth"
    with pytest.raises(RoughnavError, match=message):
        make_method("our-oracle", controller=ctrl["checkpoint"], landmarks="dream")
    args = ["evaluate", "--method", "random", "--mazes", "7:0", "--landmarks", "truth"]
    assert main(args) != 0
    assert "--landmarks applies to --method our-oracle" in capsys.readouterr().err
    args = ["evaluate", "--method", "our-oracle", "--controller", str(ctrl["checkpoint"])]
    assert main([*args, "--mazes", "7:0", "--retrieval-radius", "2"]) != 0
    assert "--retrieval-radius applies to --landmarks retrieval only" in capsys.readouterr().err


def test_retrieved_landmarks_leave_the_navigated_maze_out(checkpoints):
    from roughnav.envs import DiscreteMazeEnv
    from roughnav.planning.retrieval import RetrievalGenerator

    _, ctrl = checkpoints
    maze = generate_maze(7, 0)
    panoramas = DiscreteMazeEnv(maze=maze).panoramas
    method = make_method(
        "our-oracle",
        controller=ctrl["checkpoint"],
        landmarks="retrieval",
        retrieval_mazes=["7:0-1"],
        retrieval_radius=2,
    )
    setup = method.setup(maze, None, panoramas, 0)
    assert isinstance(setup.generator, RetrievalGenerator)
    assert setup.generator.config.radius == 2
    assert not setup.generator._allowed[setup.generator.owner == 0].any()
    assert setup.generator._allowed[setup.generator.owner == 1].all()
    config = EvaluationConfig(distances=(1, 2), n_tasks=3)
    first = evaluate(method, [maze], config).results
    again = evaluate(method, [maze], replace(config, batched=False)).results
    assert first.success.tolist() == again.success.tolist()
    assert first.steps.tolist() == again.steps.tolist()
    with pytest.raises(RoughnavError, match="retrieval_mazes must be a non-empty list"):
        make_method("our-oracle", controller=ctrl["checkpoint"], retrieval_mazes="7:0")
    with pytest.raises(RoughnavError, match="retrieval_mazes"):
        make_method("our-oracle", controller=ctrl["checkpoint"], retrieval_mazes=["paper:x"])


def test_the_probe_counts_the_scripted_failures_and_splits_a_pred_edge(checkpoints, capsys):
    from roughnav.envs import DiscreteMazeEnv
    from roughnav.evaluation.probe import directed_edges, probe_landmarks
    from roughnav.planning import GroundTruthGenerator, ScriptedController, sample_failing_edges
    from roughnav.roughmap import RoughMap, add_noise

    maze = generate_maze(7, 0)
    panoramas = DiscreteMazeEnv(maze=maze).panoramas
    exact = RoughMap.from_maze(maze)
    failing = sample_failing_edges(maze, 0.3, seed=0)
    scripted = ScriptedController(maze, panoramas, failing, seed=0)
    found = probe_landmarks(scripted, GroundTruthGenerator(maze, panoramas), maze, exact, panoramas)
    sources, targets, _ = directed_edges(maze)
    assert len(sources) == len(found.step) and found.reach_at_goal is None
    expected = [(tuple(s), tuple(t)) not in failing for s, t in zip(sources, targets, strict=True)]
    assert found.step.tolist() == expected and 0 < found.summary()["step"] < 1
    assert found.summary()["goal_dependent"] > 0.5  # it steers by the landmark

    class OneAction:  # a controller that stopped seeing the goal: east, whatever it is
        def act(self, obs, goals, keys):
            return np.full(len(obs), 3)

    blind = probe_landmarks(
        OneAction(), GroundTruthGenerator(maze, panoramas), maze, exact, panoramas
    )
    _, _, moves = directed_edges(maze)
    assert blind.summary()["goal_dependent"] == 0.0
    assert blind.summary()["step"] == pytest.approx(np.mean(moves == 3))
    # Under noise the summary splits the edges by whether the landmark's patch is wrong.
    noisy = add_noise(exact, 0.3, "flip", seed=1)
    split = probe_landmarks(scripted, GroundTruthGenerator(maze, panoramas), maze, noisy, panoramas)
    assert 0 < split.summary()["wrong_patch"] < 1 and "edge_wrong_patch" in split.summary()
    # A pred controller: an edge is crossed when the step, the arrival call and no early call
    # all go right.
    _, ctrl = checkpoints
    args = ["probe", "--method", "our-pred", "--controller", str(ctrl["checkpoint"])]
    assert main([*args, "--mazes", "7:0", "--landmarks", "truth", "--json"]) == 0
    row = json.loads(capsys.readouterr().out)["mazes"][0]
    assert row["edges"] == len(sources)
    assert row["edge"] <= min(row["step"], row["reach_at_goal"], 1 - row["reach_at_source"])
    method = make_method("our-pred", controller=ctrl["checkpoint"], landmarks="truth")
    setup = method.setup(maze, exact, panoramas, 0)
    again = probe_landmarks(setup.controller, setup.generator, maze, exact, panoramas)
    crossed = again.step & again.reach_at_goal & ~again.reach_at_source
    assert row["edge"] == pytest.approx(crossed.mean())
    assert main(["probe", "--method", "scripted", "--mazes", "7:0", "--fail-edges", "0.3"]) == 0
    assert "one-step calls on every directed edge" in capsys.readouterr().out
    assert main(["probe", "--method", "our-pred", "--mazes", "7:0"]) == 2
    assert "--method our-pred needs --controller CHECKPOINT" in capsys.readouterr().err
    assert main(["probe", "--method", "her", "--mazes", "7:0"]) == 2
    assert "unknown --method 'her': use our-oracle, our-pred or scripted" in capsys.readouterr().err
