"""The device setting: parsing, resolution, keys, placement on a cluster, and the device
paths of the controller's batches run on the CPU (where CI runs them)."""

import json
import os
import subprocess
import sys

import numpy as np
import pytest
import torch
from helpers import PIPELINE, TUNING, study_copy, write_study

from roughnav.errors import RoughnavError
from roughnav.learned import device as dev
from roughnav.learned.controller import CONTROLLER_CONFIGS, GoalQNetwork, IndexReplay, with_changes
from roughnav.learned.controller.batches import (
    FRAME,
    TRUE_VIEW,
    KeyBatch,
    PanoramaSource,
    TargetProjector,
    batch_loss,
    key_codes,
)
from roughnav.learned.controller.replay import PixelReplay
from roughnav.maze import generate_maze
from roughnav.pipeline import expand, resolve_study
from roughnav.pipeline.changes import what_changed
from roughnav.pipeline.runner import dask_placement, needs_gpu
from roughnav.pipeline.worker import job_threads
from roughnav.sim import default_cache


@pytest.mark.parametrize("setting", ["auto", "cpu", "cuda", "cuda:0", "cuda:12"])
def test_device_settings_that_parse(setting):
    assert dev.check_device(setting) == setting


@pytest.mark.parametrize("setting", ["gpu", "cuda:", "cuda:x", "CPU", "", "mps"])
def test_a_bad_device_is_a_one_line_error_naming_it(setting):
    with pytest.raises(RoughnavError) as error:
        dev.check_device(setting)
    assert repr(setting) in str(error.value) and "cuda:N" in str(error.value)
    assert "\n" not in str(error.value)


def test_auto_takes_the_first_gpu_torch_sees_and_a_missing_gpu_is_an_error(monkeypatch):
    monkeypatch.setattr(dev, "cuda_count", lambda: 0)
    assert dev.resolve_device("auto") == "cpu"
    with pytest.raises(RoughnavError, match="no CUDA device"):
        dev.resolve_device("cuda")
    # An explicit GPU is a GPU unit where none is seen (a laptop submitting to a cluster).
    assert dev.device_kind("cuda:1") == "cuda" and dev.device_kind("auto") == "cpu"
    monkeypatch.setattr(dev, "cuda_count", lambda: 2)
    assert dev.resolve_device("auto") == "cuda:0"
    assert dev.resolve_device("cuda") == "cuda:0" and dev.resolve_device("cuda:1") == "cuda:1"
    with pytest.raises(RoughnavError, match="sees 2 CUDA"):
        dev.resolve_device("cuda:2")


def test_the_run_setting_comes_from_the_environment_and_evaluation_falls_back(monkeypatch):
    monkeypatch.delenv(dev.DEVICE_ENV, raising=False)
    monkeypatch.delenv(dev.EVAL_DEVICE_ENV, raising=False)
    assert dev.device_setting() == dev.device_setting(evaluation=True) == "auto"
    with dev.using_device("cpu"):
        assert dev.device_setting() == dev.device_setting(evaluation=True) == "cpu"
        with dev.using_device(None, "cuda"):
            assert (dev.device_setting(), dev.device_setting(evaluation=True)) == ("cpu", "cuda")
        assert dev.device_setting(evaluation=True) == "cpu"
    assert dev.DEVICE_ENV not in os.environ and dev.EVAL_DEVICE_ENV not in os.environ
    monkeypatch.setenv(dev.DEVICE_ENV, "gpu")
    with pytest.raises(RoughnavError, match=f"{dev.DEVICE_ENV}: device 'gpu'"):
        dev.device_setting()


def _trained_study(tmp_path):
    return resolve_study(write_study(tmp_path, study_copy(TUNING)))


def _by_name(units):
    return {u.name: u for u in units}


def test_a_gpu_changes_the_keys_of_the_units_it_runs_and_only_those(tmp_path):
    study = _trained_study(tmp_path)
    with dev.using_device("cpu"):
        cpu = _by_name(expand(study, PIPELINE))
    with dev.using_device("auto"):  # no GPU here: the same units as cpu
        assert {u.key for u in expand(study, PIPELINE)} == {u.key for u in cpu.values()}
    with dev.using_device("cuda"):
        gpu = _by_name(expand(study, PIPELINE))
    with dev.using_device("cuda", "cpu"):
        mixed = _by_name(expand(study, PIPELINE))
    assert set(cpu) == set(gpu)
    for name, unit in cpu.items():
        runs_networks = unit.stage in ("train-cvae", "train", "evaluate")
        assert (gpu[name].key != unit.key) == (runs_networks or unit.stage == "report"), name
        assert ("device" in gpu[name].deps) == runs_networks, name
        assert "device" not in unit.deps
        assert needs_gpu(gpu[name]) == runs_networks and not needs_gpu(unit)
    collect = next(n for n in cpu if n.startswith("collect"))
    assert gpu[collect].key == cpu[collect].key  # rendering runs no network
    # Evaluation units on the CPU keep no device but read the GPU's checkpoints.
    evaluate = next(n for n in cpu if n.startswith("evaluate"))
    assert "device" not in mixed[evaluate].deps
    assert mixed[evaluate].key not in (cpu[evaluate].key, gpu[evaluate].key)
    train = next(n for n in cpu if n.startswith("train/"))
    assert mixed[train].key == gpu[train].key
    old = {"deps": json.loads(json.dumps(cpu[train].deps)), "spec": cpu[train].spec}
    changes = what_changed(gpu[train], old, {})
    # The device, the precision (auto: resolved on a GPU only where one is seen) and the CVAE
    # trained on the GPU.
    assert [c.kind for c in changes] == ["precision", "device", "input"]
    assert "device cpu -> cuda" in changes


class _FakeClient:
    """What ``dask_placement`` asks a Dask client: its workers and what they offer."""

    def __init__(self, workers):
        self.workers = workers

    def scheduler_info(self, n_workers=-1):
        return {"workers": self.workers}


def test_dask_places_gpu_units_on_gpu_workers_and_the_rest_on_the_others(tmp_path):
    study = _trained_study(tmp_path)
    with dev.using_device("cuda", "cpu"):
        units = _by_name(expand(study, PIPELINE))
    train = next(u for n, u in units.items() if n.startswith("train/"))
    evaluate = next(u for n, u in units.items() if n.startswith("evaluate"))
    collect = next(u for n, u in units.items() if n.startswith("collect"))
    both = _FakeClient(
        {"tcp://a:1": {"resources": {"GPU": 1}}, "tcp://b:2": {"resources": {}}, "tcp://c:3": {}}
    )
    assert dask_placement(train, both) == {"resources": {"GPU": 1}}
    plain = {"workers": ["tcp://b:2", "tcp://c:3"], "allow_other_workers": False}
    assert dask_placement(evaluate, both) == plain
    assert dask_placement(collect, both) == plain
    only_gpus = _FakeClient({"tcp://a:1": {"resources": {"GPU": 2}}})
    assert dask_placement(evaluate, only_gpus) == {}  # no CPU worker: anywhere
    declared = {"evaluate": {"MEM": 8e9}, "train": {"GPU": 2}}
    assert dask_placement(evaluate, both, declared) == {"resources": {"MEM": 8e9}}
    assert dask_placement(train, both, declared) == {"resources": {"GPU": 2}}


def test_a_job_without_threads_takes_the_cores_of_the_process_running_it():
    from roughnav.pipeline.runner import available_cores

    assert job_threads({"threads": 3}) == 3
    assert job_threads({"threads": None}) == available_cores()


def test_an_unknown_stage_in_execution_resources_is_a_one_line_error(tmp_path):
    from roughnav.pipeline import Workspace, run_study

    doc = study_copy(TUNING)
    doc["study"]["execution"]["resources"] = {"training": {"GPU": 1}}
    study = resolve_study(write_study(tmp_path, doc))
    with pytest.raises(RoughnavError, match="execution.resources: unknown stage 'training'"):
        run_study(study, PIPELINE, Workspace(tmp_path / "ws"), track=False)


def _source(resident: bool):
    mazes = [generate_maze(5, 0), generate_maze(7, 1)]
    panoramas = [default_cache().get(m) for m in mazes]
    rng = np.random.default_rng(0)
    pool = rng.integers(0, 255, (len(panoramas[1]), 2, *panoramas[1].shape[1:]), dtype=np.uint8)
    replay = PixelReplay(8, panoramas[0].shape[1:])
    replay.start_episode(panoramas[0][0])
    for c in (1, 2, 3):
        replay.add(0, panoramas[0][c], 0, c, False)
    source = PanoramaSource(panoramas, [None, pool], replay.frames, resident=resident)
    return source, panoramas


def test_a_resident_source_gathers_the_images_the_host_source_reads():
    host, panoramas = _source(resident=False)
    resident, _ = _source(resident=True)
    codes = key_codes([1, 0, 1, 0, 1], [2, 1, 3, 2, 0], [TRUE_VIEW, TRUE_VIEW, 1, FRAME, 0])
    images = resident.images(codes)
    assert isinstance(images, torch.Tensor) and images.dtype == torch.uint8
    assert np.array_equal(images.numpy(), host.images(codes))
    # A refreshed pool is a new array: its panoramas are uploaded again, not served stale.
    resident.pools[1] = np.ascontiguousarray(resident.pools[1][:, ::-1])
    host.pools[1] = resident.pools[1]
    assert np.array_equal(resident.images(codes).numpy(), host.images(codes))
    with pytest.raises(ValueError, match="no pool"):
        resident.images(key_codes([0], [1], [0]))


def test_a_resident_source_gives_the_host_sources_loss_and_gradients():
    config = with_changes(CONTROLLER_CONFIGS["quick"], precision="float32", pred=True)
    replay = IndexReplay(64)
    rng = np.random.default_rng(0)
    host, panoramas = _source(resident=False)
    for _ in range(64):
        c, nxt, goal = rng.integers(0, len(panoramas[1]), 3)
        replay.add(1, int(c), int(rng.integers(4)), int(nxt), int(goal))
    batch = KeyBatch.from_index(replay.sample(16, rng), rng.integers(-1, 2, 16))
    results = []
    for resident in (False, True):
        source, _ = _source(resident)
        torch.manual_seed(0)
        online, target = GoalQNetwork(pred=True), GoalQNetwork(pred=True)
        target.load_state_dict(online.state_dict())
        loss, accuracy = batch_loss(
            online, TargetProjector(target, source, cache=True), source, batch, config
        )
        loss.backward()
        results.append(
            (float(loss.detach()), accuracy, [p.grad.clone() for p in online.parameters()])
        )
    (a, acc_a, grads_a), (b, acc_b, grads_b) = results
    assert a == pytest.approx(b, rel=1e-6) and acc_a == acc_b
    for ga, gb in zip(grads_a, grads_b, strict=True):
        torch.testing.assert_close(ga, gb, rtol=1e-5, atol=1e-6)


def test_the_cli_says_a_bad_device_flag_in_one_line():
    run = subprocess.run(
        [sys.executable, "-m", "roughnav", "train", "controller", "--device", "gpu"],
        capture_output=True,
        text=True,
    )
    assert run.returncode != 0
    lines = [ln for ln in run.stderr.strip().splitlines() if ln]
    assert lines == ["roughnav: error: --device 'gpu': use auto, cpu, cuda or cuda:N"], run.stderr


@pytest.mark.skipif(torch.cuda.is_available(), reason="this machine has a GPU")
def test_a_study_run_asking_for_a_gpu_where_there_is_none_says_so_in_one_line(tmp_path):
    path = write_study(tmp_path, study_copy(TUNING))
    run = subprocess.run(
        [sys.executable, "-m", "roughnav", "study", "run", str(path), "--device", "cuda",
         "--workspace", str(tmp_path / "ws"), "--quiet"],
        capture_output=True, text=True,
    )  # fmt: skip
    assert run.returncode != 0
    assert run.stderr.strip().splitlines() == [
        "roughnav: error: device 'cuda': torch sees no CUDA device on this machine"
    ], run.stderr
