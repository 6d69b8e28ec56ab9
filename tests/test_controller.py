import numpy as np
import pytest
import torch

from roughnav.learned.bf16 import bf16_linear
from roughnav.learned.controller import (
    CONTROLLER_CONFIGS,
    DQNController,
    GoalQNetwork,
    IndexReplay,
    PixelReplay,
    double_dqn_targets,
    hard_update,
    load_controller,
    save_controller,
    soft_update,
    train_controller,
    with_changes,
)
from roughnav.learned.controller.batches import (
    KeyBatch,
    PanoramaSource,
    TargetProjector,
    batch_loss,
    relabel_slots,
)
from roughnav.learned.controller.network import PairLinear
from roughnav.maze import generate_maze
from roughnav.sim import default_cache


def test_double_dqn_target_matches_a_hand_computed_example():
    rewards = torch.tensor([-1.0, 0.0, -1.0])
    dones = torch.tensor([False, True, False])
    online = torch.tensor([[1.0, 3.0, 2.0, 0.0], [5.0, 0.0, 0.0, 0.0], [0.0, 0.0, 0.0, 9.0]])
    target = torch.tensor(
        [[10.0, 20.0, 30.0, 40.0], [7.0, 7.0, 7.0, 7.0], [-1.0, -2.0, -3.0, -4.0]]
    )
    y = double_dqn_targets(rewards, dones, online, target, gamma=0.5)
    # Row 0: argmax online = 1, target 20 -> -1 + 0.5 * 20 = 9. Row 1: done -> 0.
    # Row 2: argmax online = 3, target -4 -> -1 + 0.5 * -4 = -3.
    assert y.tolist() == [9.0, 0.0, -3.0]


@pytest.mark.parametrize("p", [0.0, 0.5, 1.0])
def test_relabel_proportion_is_honoured(p):
    slots = relabel_slots(20_000, p, pool_size=4, rng=np.random.default_rng(0))
    share = (slots >= 0).mean()
    assert share == pytest.approx(p, abs=0.01)
    if p > 0:
        assert set(np.unique(slots[slots >= 0])) == {0, 1, 2, 3}


def test_index_replay_is_tiny_and_rewards_goals():
    replay = IndexReplay(10)
    for i in range(15):  # wraps around
        replay.add(0, i % 5, i % 4, (i + 1) % 5, 3)
    assert len(replay) == 10 and replay.bytes_per_transition == 20
    batch = replay.sample(64, np.random.default_rng(0))
    assert ((batch.next_cell == 3) == batch.done).all()
    assert (batch.reward[batch.done] == 0).all() and (batch.reward[~batch.done] == -1).all()


def test_pixel_replay_keeps_frames_of_stored_transitions():
    replay = PixelReplay(4, (2,))
    frames = []
    for episode in range(6):
        first = np.full(2, episode * 10, dtype=np.uint8)
        replay.start_episode(first)
        prev = first
        for t in range(1, 3):
            nxt = np.full(2, episode * 10 + t, dtype=np.uint8)
            replay.add(t % 4, nxt, 0, 1, t == 2)
            frames.append((prev.copy(), nxt.copy()))
            prev = nxt
    batch = replay.sample(50, np.random.default_rng(0))
    stored = {(a[0], b[0]) for a, b in frames[-4:]}
    pairs = zip(replay.frames(batch.obs_frame), replay.frames(batch.next_frame), strict=True)
    assert {(int(a[0]), int(b[0])) for a, b in pairs} <= stored


def _index_setup(precision: str = "float32", batch_size: int = 32):
    maze = generate_maze(7, 0)
    panoramas = default_cache().get(maze)
    torch.manual_seed(0)
    network = GoalQNetwork(pred=True, precision=precision)
    target = GoalQNetwork(pred=True, precision=precision)
    target.load_state_dict(network.state_dict())
    features = PanoramaSource([panoramas], [None])
    replay = IndexReplay(100)
    rng = np.random.default_rng(0)
    n = len(maze.free_cells)
    for _ in range(100):
        c = int(rng.integers(n))
        replay.add(0, c, int(rng.integers(4)), int(rng.integers(n)), int(rng.integers(n)))
    batch = replay.sample(batch_size, rng)

    return network, TargetProjector(target, features, cache=False), features, batch


def test_deduplicated_and_naive_encoding_give_identical_losses():
    network, target_q, features, batch = _index_setup()
    config = with_changes(CONTROLLER_CONFIGS["quick"], pred=True, precision="float32")
    keys = KeyBatch.from_index(batch, np.full(len(batch.cell), -1))
    a, acc_a = batch_loss(network, target_q, features, keys, config)
    b, acc_b = batch_loss(network, target_q, features, keys, config, deduplicate=False)
    assert acc_a == acc_b
    target_q.rebuild()  # cached target projections give the same loss
    c, _ = batch_loss(network, target_q, features, keys, config)
    assert float(c.detach()) == pytest.approx(float(a.detach()), rel=1e-5, abs=1e-6)
    assert float(a.detach()) == pytest.approx(float(b.detach()), rel=1e-5, abs=1e-6)


def test_deduplicated_and_naive_encoding_give_identical_gradients():
    # Equal losses are not enough: features cut from the graph (a no-grad concatenation, say)
    # keep the loss and lose the encoder's gradient.
    grads = []
    for deduplicate in (True, False):
        network, target_q, features, batch = _index_setup(batch_size=6)
        # Some next observations are neither an observation nor a goal of the batch.
        assert set(batch.next_cell) - set(batch.cell) - set(batch.goal_cell)
        config = with_changes(CONTROLLER_CONFIGS["quick"], pred=False, precision="float32")
        keys = KeyBatch.from_index(batch, np.full(len(batch.cell), -1))
        loss, _ = batch_loss(network, target_q, features, keys, config, deduplicate=deduplicate)
        loss.backward()
        grads.append(
            {n: p.grad.clone() for n, p in network.named_parameters() if p.grad is not None}
        )
    dedup, naive = grads
    assert set(dedup) == set(naive) and any(n.startswith("encoder") for n in dedup)
    for name, g in naive.items():
        torch.testing.assert_close(dedup[name], g, rtol=1e-4, atol=1e-6, msg=name)


def test_bf16_stays_within_tolerance_of_float32():
    network, target_q, features, batch = _index_setup()
    config = with_changes(CONTROLLER_CONFIGS["quick"], pred=True, precision="float32")
    keys = KeyBatch.from_index(batch, np.full(len(batch.cell), -1))
    exact, _ = batch_loss(network, target_q, features, keys, config)
    network.set_precision("bfloat16")
    target_q.target.set_precision("bfloat16")
    fast, _ = batch_loss(network, target_q, features, keys, config)
    assert float(fast.detach()) == pytest.approx(float(exact.detach()), rel=0.05)


@pytest.mark.slow
def test_pred_head_learns_a_toy_problem():
    # Toy problem: is the observation the goal, among the panoramas of a small maze?
    torch.manual_seed(0)
    network = GoalQNetwork(pred=True)
    panoramas = default_cache().get(generate_maze(7, 0))
    optimiser = torch.optim.Adam(network.parameters(), lr=3e-4)
    rng = np.random.default_rng(0)
    n = len(panoramas)

    def pairs(size):
        obs = rng.integers(n, size=size)
        goal = np.where(rng.random(size) < 0.5, obs, rng.integers(n, size=size))
        return obs, goal, torch.as_tensor(obs == goal).long()

    def logits(obs, goal):
        feats = network.encode(panoramas)
        return network.reach_logits(feats[obs], feats[goal])

    # Measured: held-out accuracy 0.885 / 0.945 / 0.988 after 50 / 75 / 100
    # updates, the same with the AVX2-only branch forced.
    for _ in range(100):
        obs, goal, label = pairs(64)
        loss = torch.nn.functional.nll_loss(logits(obs, goal), label)
        optimiser.zero_grad()
        loss.backward()
        optimiser.step()
    obs, goal, label = pairs(400)
    with torch.no_grad():
        accuracy = (logits(obs, goal).argmax(1) == label).float().mean()
    assert accuracy > 0.9


def _short_quick(**changes):
    """The quick config's cadence at a few hundred steps: the learning checks' thresholds
    were measured with it (the tiny config's faster target and pool differ)."""
    base = dict(
        total_steps=160,
        learning_starts=64,
        batch_size=16,
        eval_every=80,
        relabel_proportion=0.0,
        eval_tasks=10,
    )
    return with_changes(CONTROLLER_CONFIGS["quick"], **{**base, **changes})


@pytest.mark.slow
def test_seeded_training_is_deterministic_and_checkpoints_round_trip(tmp_path):
    mazes = [generate_maze(5, 0)]
    a = train_controller(mazes, _short_quick(pred=True))
    b = train_controller(mazes, _short_quick(pred=True))
    untimed = [
        [{k: v for k, v in r.items() if not k.startswith("time/")} for r in h]
        for h in (a.history, b.history)
    ]
    assert untimed[0] == untimed[1]
    for pa, pb in zip(a.network.parameters(), b.network.parameters(), strict=True):
        assert torch.equal(pa, pb)
    back = load_controller(save_controller(a, tmp_path / "c.pt"))
    assert back.config == a.config and back.history == a.history
    panoramas = default_cache().get(mazes[0])
    controller, restored = DQNController(a.network), DQNController(back.network)
    acts = controller.act(panoramas, panoramas[::-1], [0] * len(panoramas))
    assert np.array_equal(acts, restored.act(panoramas, panoramas[::-1], [0] * len(panoramas)))
    probs = restored.reach_probability(panoramas, panoramas, [0] * len(panoramas))
    assert probs.shape == (len(panoramas),) and ((probs >= 0) & (probs <= 1)).all()


def test_relabelling_needs_a_generator():
    with pytest.raises(ValueError, match="needs a generator"):
        train_controller([generate_maze(5, 0)], _short_quick(relabel_proportion=0.5))


@pytest.mark.slow
def test_training_on_a_small_maze_learns_one_step_moves():
    mazes = [generate_maze(7, 2)]
    config = _short_quick(total_steps=1_000, batch_size=32, eval_every=1_000, eval_tasks=50)
    result = train_controller(mazes, config)
    # Chance (a uniformly random move reaches an adjacent goal) is about 0.25-0.35. Measured
    # (float32): 0.98 / 1.00 for seeds 0 / 1 at 1,000 steps, 0.70 / 0.84 at 750.
    assert result.history[-1]["eval/one_step_success_true_goal"] >= 0.6
    assert result.history[-1]["train/encoder_live_channels"] > 0.25


def test_a_dead_conv_block_reads_as_no_live_channels():
    from roughnav.learned.encoder import ViewEncoder, live_channels

    torch.manual_seed(0)
    views = default_cache().get(generate_maze(7, 0))[:16]
    encoder = ViewEncoder(batch_norm=True)
    assert live_channels(encoder, views) > 0.25
    before = encoder.net[2].running_mean.clone()
    with torch.no_grad():  # the second block's pre-activations negative for every input
        encoder.net[4].weight.zero_()
        encoder.net[4].bias.fill_(-1.0)
    assert live_channels(encoder, views) == 0.0
    assert torch.equal(encoder.net[2].running_mean, before)  # the probe ran in eval mode
    assert encoder.training


def test_continuous_training_stores_compact_pixels_and_learns_curves():
    from roughnav.learned.controller import train_controller_continuous

    config = with_changes(
        CONTROLLER_CONFIGS["continuous"],
        total_steps=120,
        learning_starts=40,
        batch_size=8,
        eval_every=120,
        eval_tasks=2,
        relabel_proportion=0.0,
        episode_length=10,
    )
    result = train_controller_continuous([generate_maze(5, 0)], config)
    row = result.history[-1]
    assert row["train/updates"] == (120 - 40) // config.update_every + 1
    # One uint8 panorama per transition plus a frame per episode start, not four panoramas.
    assert row["train/replay_bytes_per_transition"] < 1.2 * 8 * 32 * 32 * 3
    assert 0.0 <= row["eval/one_step_success_true_goal"] <= 1.0
    assert 0.0 <= row["train/encoder_live_channels"] <= 1.0
    assert "eval/one_step_success" not in row  # no generator, no generated-goal success


def test_multi_maze_training_alternates_mazes(monkeypatch):
    from roughnav.learned.controller import train as train_module

    seen = []
    original = train_module.IndexReplay.add

    def spy(self, maze, cell, action, next_cell, goal_cell):
        seen.append(maze)
        original(self, maze, cell, action, next_cell, goal_cell)

    monkeypatch.setattr(train_module.IndexReplay, "add", spy)
    config = _short_quick(total_steps=60, learning_starts=1_000, episode_length=3, switch_every=2)
    result = train_controller([generate_maze(5, 0), generate_maze(7, 1)], config)
    assert set(seen) == {0, 1}
    switches = sum(1 for a, b in zip(seen, seen[1:], strict=False) if a != b)
    assert switches >= 5  # every 2 episodes of at most 3 steps
    assert len(result.history) >= 1 and result.maze_specs == ("labmaze-5-0", "labmaze-7-1")


def test_pair_linear_is_the_concatenated_linear_and_loads_its_weights():
    torch.manual_seed(0)
    full = torch.nn.Linear(8, 5)
    pair = PairLinear(4, 5)
    pair.load_state_dict(full.state_dict())  # the old single-weight checkpoint layout
    x = torch.randn(3, 8)
    torch.testing.assert_close(pair(x), full(x))
    torch.testing.assert_close(pair.obs(x[:, :4]) + pair.goal(x[:, 4:]), full(x))
    assert set(pair.state_dict()) == {"obs_weight", "goal_weight", "bias"}


def test_bf16_linear_matches_float32_values_and_gradients():
    torch.manual_seed(0)
    x = torch.randn(75, 256, requires_grad=True)
    w = torch.randn(64, 256, requires_grad=True)
    b = torch.randn(64, requires_grad=True)
    grads = []
    for fn in (bf16_linear, torch.nn.functional.linear):
        x.grad = w.grad = b.grad = None
        out = fn(x, w, b)
        assert out.dtype == torch.float32
        (out.square().mean()).backward()
        grads.append((out.detach(), x.grad.clone(), w.grad.clone(), b.grad.clone()))
    for fast, exact in zip(*grads, strict=True):
        assert fast.dtype == torch.float32
        assert float((fast - exact).norm() / exact.norm()) < 0.02


def test_soft_update_moves_the_target_by_tau_and_hard_update_copies():
    torch.manual_seed(0)
    online, target = torch.nn.Linear(3, 2), torch.nn.Linear(3, 2)
    before = {n: p.detach().clone() for n, p in target.named_parameters()}
    soft_update(target, online, tau=0.25)
    for name, p in target.named_parameters():
        expected = 0.75 * before[name] + 0.25 * dict(online.named_parameters())[name].detach()
        torch.testing.assert_close(p.detach(), expected)
    hard_update(target, online)
    for a, b in zip(target.parameters(), online.parameters(), strict=True):
        assert torch.equal(a, b)


def test_train_controller_without_a_cvae_says_it_trains_with_p_zero(tmp_path, capsys):
    import json

    from roughnav.cli import main

    args = ["train", "controller", "--mazes", "paper:5:0", "--steps", "30", "--out", str(tmp_path)]
    assert main([*args, "--json"]) == 0  # a paper-style reference, as study files name them
    assert json.loads(capsys.readouterr().out.splitlines()[-1])["checkpoint"]
    args[3] = "5:0"
    assert main(args) == 0
    captured = capsys.readouterr()
    assert "relabels with p = 0.5, but without --cvae" in captured.err
    assert "training with p = 0" in captured.err
    assert "(true goals)" in captured.out and "(generated goals)" not in captured.out


def test_a_deterministic_generator_pools_one_panorama_per_cell():
    from dataclasses import replace

    from roughnav.learned.controller import generate_pool
    from roughnav.learned.cvae import CVAE, CVAE_CONFIGS, CVAEGenerator

    maze = generate_maze(5, 0)
    config = CVAE_CONFIGS["default"]
    torch.manual_seed(0)
    model = CVAE(config.arch)
    assert config.decode_at_zero
    fixed = generate_pool(CVAEGenerator(model, config), maze, pool_size=4, seed=0)
    assert fixed.shape[:2] == (len(maze.free_cells), 1)
    sampling = replace(config, decode_at_zero=False)
    drawn = generate_pool(CVAEGenerator(model, sampling), maze, pool_size=4, seed=0)
    assert drawn.shape[:2] == (len(maze.free_cells), 4)
    assert not np.array_equal(drawn[:, 0], drawn[:, 1])  # four goals, not four copies
