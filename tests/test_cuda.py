"""The GPU paths against the CPU's, where torch sees a CUDA device (skipped elsewhere: CI runs
every device branch's CPU path, in test_device and the training tests)."""

import numpy as np
import pytest
import torch
from helpers import tiny_controller

from roughnav.learned.controller import GoalQNetwork, IndexReplay, train_controller
from roughnav.learned.controller.batches import (
    KeyBatch,
    Learner,
    PanoramaSource,
    TargetProjector,
    batch_loss,
)
from roughnav.learned.controller.resume import Resume
from roughnav.maze import generate_maze
from roughnav.sim import default_cache

pytestmark = pytest.mark.skipif(not torch.cuda.is_available(), reason="no CUDA device")

#: float32 on a GPU (TF32 off, the default for matmuls) against the CPU: other kernels and
#: other summation orders, the same function.
RTOL, ATOL = 1e-4, 1e-5


def _batch(panoramas, rng):
    replay = IndexReplay(64)
    for _ in range(64):
        c, nxt, goal = rng.integers(0, len(panoramas), 3)
        replay.add(0, int(c), int(rng.integers(4)), int(nxt), int(goal))
    return KeyBatch.from_index(replay.sample(32, rng), rng.integers(-1, 2, 32))


@pytest.mark.parametrize("pred", [False, True])
def test_a_fixed_batch_gives_the_cpus_loss_and_gradients_on_the_gpu(pred):
    maze = generate_maze(7, 0)
    panoramas = default_cache().get(maze)
    rng = np.random.default_rng(0)
    pool = rng.integers(0, 255, (len(panoramas), 2, *panoramas.shape[1:]), dtype=np.uint8)
    batch = _batch(panoramas, rng)
    config = tiny_controller(precision="float32", pred=pred)
    out = {}
    for device in ("cpu", "cuda:0"):
        source = PanoramaSource([panoramas], [pool], device=device)
        torch.manual_seed(0)
        online = GoalQNetwork(pred=pred).to(device)
        target = GoalQNetwork(pred=pred).to(device)
        target.load_state_dict(online.state_dict())
        loss, _ = batch_loss(online, TargetProjector(target, source, True), source, batch, config)
        loss.backward()
        out[device] = (loss.detach().cpu(), [p.grad.cpu() for p in online.parameters()])
    torch.testing.assert_close(out["cuda:0"][0], out["cpu"][0], rtol=RTOL, atol=ATOL)
    for gpu, cpu in zip(out["cuda:0"][1], out["cpu"][1], strict=True):
        torch.testing.assert_close(gpu, cpu, rtol=1e-3, atol=1e-5)


def test_the_learner_starts_from_the_cpus_weights_on_the_gpu():
    maze = generate_maze(5, 0)
    panoramas = [default_cache().get(maze)]
    config = tiny_controller(precision="float32")
    cpu = Learner(config, PanoramaSource(panoramas, [None]), "float32")
    gpu = Learner(config, PanoramaSource(panoramas, [None], device="cuda:0"), "float32")
    for a, b in zip(cpu.network.parameters(), gpu.network.parameters(), strict=True):
        assert b.device.type == "cuda"
        assert torch.equal(a, b.cpu())


def test_a_short_training_run_and_its_resume_give_the_same_bits_on_the_gpu(tmp_path):
    mazes = [generate_maze(5, 0)]
    config = tiny_controller()
    whole = train_controller(mazes, config, device="cuda")
    assert whole.device == "cuda:0" and whole.network.device.type == "cuda"

    class Stop(Exception):
        pass

    def interrupt(step, total, row):
        if step == config.total_steps // 2:
            raise Stop

    class SaveOnce(Resume):  # one state, written at the first chance after the 40th step
        calls = 0

        def due(self) -> bool:
            self.calls += 1
            return self.calls == 40

    resume = SaveOnce(tmp_path / "state.pt")
    with pytest.raises(Stop):
        train_controller(mazes, config, progress=interrupt, resume=resume, device="cuda")
    resumed = train_controller(mazes, config, resume=resume, device="cuda")
    assert resumed.resumed_from > 0
    for a, b in zip(whole.network.parameters(), resumed.network.parameters(), strict=True):
        assert torch.equal(a, b)
    assert [r["train/loss"] for r in whole.history] == [r["train/loss"] for r in resumed.history]


def test_the_cvae_and_her_train_on_the_gpu():
    from dataclasses import replace

    from roughnav.baselines.her import HER_CONFIGS, train_her
    from roughnav.learned.cvae import CVAE_CONFIGS, collect_views, train_cvae

    dataset = collect_views(((5, 0),), 64, seed=0)
    config = replace(CVAE_CONFIGS["default"], epochs=1, max_updates=4)
    cpu, gpu = train_cvae(dataset, config, device="cpu"), train_cvae(dataset, config, device="cuda")
    assert gpu.device == "cuda:0" and next(gpu.model.parameters()).device.type == "cpu"
    assert gpu.history[0]["train/reconstruction"] == pytest.approx(
        cpu.history[0]["train/reconstruction"], rel=1e-3
    )
    her = replace(HER_CONFIGS["smoke"], total_steps=64)
    result = train_her([generate_maze(5, 0)], her, device="cuda")
    assert result.device == "cuda:0"
    assert next(result.policy.parameters()).device.type == "cuda"
