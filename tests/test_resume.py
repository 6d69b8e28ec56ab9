"""Resuming a controller's training mid-run gives the bits an uninterrupted run gives."""

from dataclasses import replace
from functools import partial

import numpy as np
import pytest
import torch
from helpers import tiny_controller

from roughnav.errors import RoughnavError
from roughnav.learned.controller import train_controller, with_changes
from roughnav.learned.controller.resume import Resume
from roughnav.learned.cvae import CVAE_CONFIGS
from roughnav.maze import generate_maze


class SaveAt(Resume):
    """Writes the resume state once, after the n-th step it is asked about."""

    def __init__(self, path, at_call: int) -> None:
        super().__init__(path)
        self.calls, self.at_call = 0, at_call

    def due(self) -> bool:
        self.calls += 1
        return self.calls == self.at_call


class Interrupted(Exception):
    pass


def _config(**changes):
    """The tiny controller with relabelling and hindsight on."""
    return tiny_controller(**{"relabel_proportion": 0.5, "hindsight": 0.5, **changes})


def _generator():
    """An untrained CVAE generator, seeded, that samples z for each landmark (pools differ)."""
    from dataclasses import replace

    import torch

    from roughnav.learned.cvae import CVAE, CVAE_CONFIGS, CVAEGenerator

    torch.manual_seed(0)
    cvae = replace(CVAE_CONFIGS["default"], decode_at_zero=False)
    return CVAEGenerator(CVAE(cvae.arch), cvae)


def _untimed(history):
    return [{k: v for k, v in row.items() if not k.startswith("time/")} for row in history]


def _cut_then_resumed(train, path, stop_at: int, save_call: int, kind: str | None = None):
    """Run ``train(progress=..., resume=...)`` until step ``stop_at``, its state written at the
    resume's ``save_call``-th ask; then once more from that file: the resumed run's result."""

    def interrupt(step: int, total: int, row: dict) -> None:
        if step == stop_at:
            raise Interrupted

    saver = SaveAt(path, save_call)
    if kind is not None:
        saver.kind = kind
    with pytest.raises(Interrupted):
        train(progress=interrupt, resume=saver)
    assert path.is_file()  # the saved state survived the interruption
    return train(resume=Resume(path) if kind is None else Resume(path, kind=kind))


@pytest.mark.slow
def test_a_run_resumed_mid_episode_gives_the_uninterrupted_runs_bits(tmp_path):
    mazes, config = [generate_maze(5, 0), generate_maze(5, 1)], _config()
    whole = train_controller(mazes, config, generator=_generator())
    assert whole.resumed_from == 0

    path = tmp_path / "resume.pt"
    # Cut at 113, after a pool refresh (100), a target copy (90) and many updates.

    def run(**resuming):  # a fresh generator each run, as a new process has
        return train_controller(mazes, config, generator=_generator(), **resuming)

    resumed = _cut_then_resumed(run, path, stop_at=113, save_call=107)
    assert resumed.resumed_from == 107
    assert not path.exists()  # a finished run removes its resume state
    assert _untimed(resumed.history) == _untimed(whole.history)
    for name, tensor in whole.network.state_dict().items():
        assert torch.equal(tensor, resumed.network.state_dict()[name]), name


def test_a_resume_file_of_another_run_is_refused_by_name(tmp_path):
    mazes = [generate_maze(5, 0)]
    path = tmp_path / "resume.pt"
    short = _config(total_steps=30, learning_starts=10, relabel_proportion=0.0, hindsight=0.0)

    def interrupt(step: int, total: int, row: dict) -> None:
        if step == 20:
            raise Interrupted

    with pytest.raises(Interrupted):
        train_controller(mazes, short, progress=interrupt, resume=SaveAt(path, 15))
    other = with_changes(short, lr=5e-4)
    with pytest.raises(RoughnavError, match=r"resume\.pt was written by another .*config"):
        train_controller(mazes, other, resume=Resume(path))


@pytest.mark.slow
def test_a_continuous_run_resumed_mid_episode_gives_the_uninterrupted_runs_bits(tmp_path):
    from roughnav.learned.controller import CONTROLLER_CONFIGS

    # The sphere's position and velocity are the env's state: taken up mid-episode, the
    # physics takes the same steps (MazePhysics.set_state); frames replay and pools too.
    mazes = [generate_maze(5, 0), generate_maze(5, 1)]
    config = with_changes(
        CONTROLLER_CONFIGS["continuous"],
        **{
            **dict(total_steps=150, learning_starts=40, batch_size=8, target_period=30),
            **dict(pool_refresh=50, pool_size=2, eval_every=100, eval_tasks=1),
            **dict(episode_length=12, switch_every=2, relabel_proportion=0.5, eps_fraction=1.0),
            "hindsight": 0.5,
            "precision": "float32",
        },
    )
    whole = train_controller(mazes, config, generator=_generator(), env="continuous")
    path = tmp_path / "resume.pt"
    # Saved at step 107: mid-episode, after an evaluation and updates.

    def run(**resuming):  # a fresh generator each run, as a new process has
        return train_controller(mazes, config, generator=_generator(), env="continuous", **resuming)

    resumed = _cut_then_resumed(run, path, stop_at=121, save_call=107)
    assert resumed.resumed_from == 107 and not path.exists()
    assert _untimed(resumed.history) == _untimed(whole.history)
    for name, tensor in whole.network.state_dict().items():
        assert torch.equal(tensor, resumed.network.state_dict()[name]), name


@pytest.mark.slow
def test_a_continuous_controller_unit_takes_up_its_state_through_the_entry_point(tmp_path):
    """The train stage's entry point hands a continuous-env run its resume file as it does a
    discrete one: a killed unit's rerun starts from the saved step, to the same bits."""
    from roughnav.learned.controller import CONTROLLER_CONFIGS, load_controller
    from roughnav.learned.entry import run_controller_training

    mazes = [generate_maze(5, 0)]
    config = with_changes(
        CONTROLLER_CONFIGS["continuous"],
        **dict(total_steps=120, learning_starts=40, batch_size=8, target_period=30),
        **dict(eval_every=100, eval_tasks=1, episode_length=12, relabel_proportion=0.0),
        precision="float32",
    )
    whole = train_controller(mazes, config, env="continuous")
    path = tmp_path / "resume.pt"

    def interrupt(step: int, total: int, row: dict) -> None:
        if step == 90:
            raise Interrupted

    with pytest.raises(Interrupted):
        train_controller(
            mazes, config, progress=interrupt, resume=SaveAt(path, 75), env="continuous"
        )
    assert path.is_file()
    summary = run_controller_training(config, mazes, tmp_path, env="continuous", resume=path)
    assert summary["runtime"]["resumed_from_step"] == 75 and not path.exists()
    resumed = load_controller(summary["checkpoint"])
    assert _untimed(resumed.history) == _untimed(whole.history)
    for name, tensor in whole.network.state_dict().items():
        assert torch.equal(tensor, resumed.network.state_dict()[name]), name


def _her_config(**changes):
    from roughnav.baselines.her import her_config

    base = dict(total_steps=120, learning_starts=40, target_update_interval=30, log_every=20)
    return her_config("smoke", **{**base, "precision": "float32", **changes})


@pytest.mark.slow
def test_a_her_run_resumed_mid_episode_gives_the_uninterrupted_runs_bits(tmp_path):
    from roughnav.baselines.entry import run_her_training
    from roughnav.baselines.her import load_her, train_her
    from roughnav.baselines.her_resume import KIND as HER_KIND

    # Two mazes alternating every 2 episodes of 10 steps: the rotation is state too.
    mazes, config = [generate_maze(5, 0), generate_maze(5, 1)], _her_config(switch_every=2)
    whole = train_her(mazes, config)
    assert whole.resumed_from == 0
    path = tmp_path / "her-resume.pt"  # beside the checkpoint her.pt

    def interrupt(step: int, total: int, row: dict) -> None:
        if step == 87:
            raise Interrupted

    # SB3 asks at each rollout's start (every train_freq = 4 steps): call 20 is at step 76,
    # mid-episode, after updates (from 40) and target copies (every 30 calls).
    saver = SaveAt(path, 20)
    saver.kind = HER_KIND  # the kind the entry point's Resume reads
    with pytest.raises(Interrupted):
        train_her(mazes, config, progress=interrupt, resume=saver)
    assert path.is_file()
    # Taken up through the entry point the train stage calls, with the file's path.
    summary = run_her_training(config, mazes, tmp_path, resume=path)
    assert summary["runtime"]["resumed_from_step"] == 76
    assert not path.exists()
    resumed = load_her(summary["checkpoint"])
    np.testing.assert_equal(resumed.history, whole.history)  # NaN losses before updates
    ours, theirs = resumed.policy.state_dict(), whole.policy.state_dict()
    for name, tensor in theirs.items():
        assert torch.equal(tensor, ours[name]), name


@pytest.mark.slow
def test_a_continuous_her_run_resumed_mid_episode_gives_the_uninterrupted_runs_bits(tmp_path):
    from roughnav.baselines.her import train_her
    from roughnav.baselines.her_resume import KIND as HER_KIND

    mazes = [generate_maze(5, 0), generate_maze(5, 1)]
    config = _her_config(env="continuous", switch_every=2)
    whole = train_her(mazes, config)
    path = tmp_path / "her-resume.pt"
    # Saved at the 20th rollout's start, step 76: the sphere is mid-episode.
    run = partial(train_her, mazes, config)
    resumed = _cut_then_resumed(run, path, stop_at=87, save_call=20, kind=HER_KIND)
    assert resumed.resumed_from == 76 and not path.exists()
    np.testing.assert_equal(resumed.history, whole.history)
    ours, theirs = resumed.policy.state_dict(), whole.policy.state_dict()
    for name, tensor in theirs.items():
        assert torch.equal(tensor, ours[name]), name


@pytest.mark.slow
def test_a_map_planner_run_resumed_mid_run_gives_the_uninterrupted_runs_bits(tmp_path):
    from roughnav.baselines.entry import run_map_planner_training
    from roughnav.baselines.mapplanner import load_map_planner, map_planner_config
    from roughnav.baselines.mapplanner import train_map_planner as train
    from roughnav.baselines.mapplanner.train import RESUME_KIND

    # Smoke: 600 steps of 20-step episodes, updates from step 100, two mazes every 2 episodes.
    mazes = [generate_maze(5, 0), generate_maze(5, 1)]
    config = map_planner_config("smoke", switch_every=2)
    whole = train(mazes, config)
    path = tmp_path / "map-planner-resume.pt"

    def interrupt(step: int, total: int, row: dict, at: int = 450) -> None:
        if step == at:
            raise Interrupted

    saver = SaveAt(path, 15)  # asked at each episode's end: the 15th ends at step 300
    saver.kind = RESUME_KIND
    with pytest.raises(Interrupted):
        train(mazes, config, progress=interrupt, resume=saver)
    assert path.is_file()
    summary = run_map_planner_training(config, mazes, tmp_path, resume=path)
    assert summary["runtime"]["resumed_from_step"] == 300 and not path.exists()
    resumed = load_map_planner(summary["checkpoint"])
    np.testing.assert_equal(resumed.history, whole.history)  # NaN losses before updates
    for name, tensor in whole.network.state_dict().items():
        assert torch.equal(tensor, resumed.network.state_dict()[name]), name
    for key, pool in whole.pools.items():  # the landmark buffer is drawn from the replay
        np.testing.assert_array_equal(pool, resumed.pools[key])
    saver = SaveAt(path, 1)  # a file of this run, taken up by a run with another lr
    saver.kind = RESUME_KIND
    with pytest.raises(Interrupted):
        train(mazes, config, progress=lambda *a: interrupt(*a, at=30), resume=saver)
    other = map_planner_config("smoke", switch_every=2, lr=5e-4)
    with pytest.raises(RoughnavError, match="written by another training run .*config"):
        train(mazes, other, resume=Resume(path, kind=RESUME_KIND))


@pytest.mark.slow
def test_a_continuous_map_planner_run_resumed_gives_the_uninterrupted_runs_bits(tmp_path):
    from roughnav.baselines.mapplanner import map_planner_config
    from roughnav.baselines.mapplanner import train_map_planner as train
    from roughnav.baselines.mapplanner.train import RESUME_KIND

    mazes = [generate_maze(5, 0), generate_maze(5, 1)]
    config = map_planner_config(
        "smoke", env="continuous", switch_every=2, threshold=0.3, total_steps=260
    )
    whole = train(mazes, config)
    path = tmp_path / "map-planner-resume.pt"
    # Saved at the 8th episode's end, step 160, after updates from 100; cut at 221 (progress
    # comes every total_steps // 20 = 13 steps).
    run = partial(train, mazes, config)
    resumed = _cut_then_resumed(run, path, stop_at=221, save_call=8, kind=RESUME_KIND)
    assert resumed.resumed_from == 160 and not path.exists()
    np.testing.assert_equal(resumed.history, whole.history)
    for name, tensor in whole.network.state_dict().items():
        assert torch.equal(tensor, resumed.network.state_dict()[name]), name
    for key, pool in whole.pools.items():
        np.testing.assert_array_equal(pool, resumed.pools[key])


def _untimed_cvae(history):
    return [{k: v for k, v in row.items() if k != "train/epoch_s"} for row in history]


@pytest.mark.slow
def test_a_cvae_run_resumed_mid_epoch_gives_the_uninterrupted_runs_bits(tmp_path):
    from roughnav.learned.cvae import collect_views, train_cvae
    from roughnav.learned.cvae.train import RESUME_KIND

    data = collect_views(((5, 0),), n_views=48, seed=0)
    # Batches of 8: 6 updates an epoch over 3 epochs, noisy patches drawn from the loop's rng.
    config = replace(CVAE_CONFIGS["default"], batch_size=8, epochs=3, patch_noise=0.2)
    whole = train_cvae(data, config)
    path = tmp_path / "cvae-resume.pt"

    def interrupt(done: int, total: int) -> None:
        if done == 12:
            raise Interrupted

    saver = SaveAt(path, 9)  # after update 9: mid-epoch 1 (of 0, 1, 2)
    saver.kind = RESUME_KIND
    with pytest.raises(Interrupted):
        train_cvae(data, config, progress=interrupt, resume=saver)
    resumed = train_cvae(data, config, resume=Resume(path, kind=RESUME_KIND))
    assert resumed.resumed_from == 9 and not path.exists()
    assert _untimed_cvae(resumed.history) == _untimed_cvae(whole.history)
    for name, tensor in whole.model.state_dict().items():
        assert torch.equal(tensor, resumed.model.state_dict()[name]), name
    with pytest.raises(RoughnavError, match="not a resume checkpoint"):  # another kind's file
        saver.save({}, {})
        train_cvae(data, config, resume=Resume(path))


def flaky_stage(spec, inputs, out, resume, **context):
    """A stage 'killed' on its first run after writing mid-run state, finishing on its next."""
    if not resume.is_file():
        resume.parent.mkdir(parents=True, exist_ok=True)
        resume.write_text(f"state every {context['resume_every_s']} s")
        raise Interrupted("killed mid-unit")
    (out / "result.txt").write_text(resume.read_text())
    return {"outputs": {"result": "result.txt"}, "metrics": {}}


def test_the_worker_hands_a_unit_its_resume_file_and_removes_it_once_stored(tmp_path):
    from roughnav.pipeline.units import Unit, unit_key
    from roughnav.pipeline.worker import execute, unit_payload
    from roughnav.pipeline.workspace import Workspace

    workspace = Workspace(tmp_path / "ws")
    unit = Unit("train", "train/flaky", {"x": 1}, (), unit_key("train", {"x": 1}, ()))
    job = {
        "unit": unit_payload(unit),
        "run": "test_resume:flaky_stage",
        "workspace": str(workspace.root),
        "inputs": {},
        "threads": 1,
        "resume_every_s": 42.0,
    }
    first = execute(job)
    assert first["status"] == "failed" and "killed mid-unit" in first["error"]
    assert workspace.resume_path(unit).is_file()  # a failed unit keeps its state
    assert [o["key"] for o in workspace.resume_owners()] == [unit.key]  # and whose it is
    second = execute(job)
    assert second["status"] == "computed"
    stored = workspace.unit_dir(unit) / "result.txt"
    assert stored.read_text() == "state every 42.0 s"  # the rerun took the state up
    assert not list((workspace.root / "resume").iterdir())  # state and owner record gone


def test_the_progress_rate_of_a_resumed_run_counts_from_where_it_took_up(tmp_path, monkeypatch):
    import json

    from roughnav import progress

    clock = iter([100.0, 100.0, 110.0, 110.0])
    monkeypatch.setattr(progress.time, "monotonic", lambda: next(clock))
    record = progress.ProgressFile(tmp_path / "p.json", "steps", min_interval=0)
    record(5_000, 6_000)  # the first call of a run resumed at step 5,000
    record(5_020, 6_000)  # 20 steps in 10 s
    written = json.loads((tmp_path / "p.json").read_text())
    assert written["rate"] == 2.0 and written["eta_s"] == 490.0


def test_the_progress_rate_is_the_recent_speed_not_the_average_since_the_start(
    tmp_path, monkeypatch
):
    import json

    from roughnav import progress

    # 10 steps/s for 100 s (before a controller's updates begin), then 0.5 steps/s.
    clock = iter([0.0, 0.0, 100.0, 700.0, 1300.0])
    monkeypatch.setattr(progress.time, "monotonic", lambda: next(clock))
    record = progress.ProgressFile(tmp_path / "p.json", "steps", min_interval=0, window_s=600)
    for done in (0, 1_000, 1_300, 1_600):
        record(done, 6_000)
    written = json.loads((tmp_path / "p.json").read_text())
    assert written["rate"] == 0.5 and written["eta_s"] == 8_800.0  # since 1 600 / 1 300 s
    assert progress.describe(written) == "1600/6000 steps, 0.5/s, ETA 2 h 26 min"
    assert progress.format_seconds(185) == "3 min 5 s"
