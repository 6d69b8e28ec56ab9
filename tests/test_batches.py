"""The controller's batch machinery: key codes, panorama sources, target projections."""

import numpy as np
import pytest
import torch

from roughnav.learned.controller import CONTROLLER_CONFIGS, GoalQNetwork, IndexReplay, with_changes
from roughnav.learned.controller.batches import (
    FRAME,
    TRUE_VIEW,
    KeyBatch,
    Learner,
    PanoramaSource,
    TargetProjector,
    batch_loss,
    decode_codes,
    key_codes,
    relabel_slots,
)
from roughnav.learned.controller.replay import PixelReplay
from roughnav.maze import generate_maze
from roughnav.sim import default_cache


def test_key_codes_round_trip_every_slot_kind():
    maze = np.array([0, 1, 3, 2, 0])
    cell = np.array([0, 17, 5, 1_000_000, 4])
    slot = np.array([TRUE_VIEW, 0, 3, FRAME, 9])
    assert (
        decode_codes(key_codes(maze, cell, slot)).tolist()
        == np.stack([maze, cell, slot], 1).tolist()
    )
    # Distinct keys, distinct codes; a scalar slot broadcasts.
    assert len(np.unique(key_codes(maze, cell, slot))) == 5
    assert (decode_codes(key_codes(maze, cell, TRUE_VIEW))[:, 2] == TRUE_VIEW).all()


def _source(with_frames: bool = False):
    mazes = [generate_maze(5, 0), generate_maze(7, 1)]
    panoramas = [default_cache().get(m) for m in mazes]
    rng = np.random.default_rng(0)
    pools = [None, rng.integers(0, 255, (len(panoramas[1]), 2, *panoramas[1].shape[1:]))]
    pools[1] = pools[1].astype(np.uint8)
    replay = None
    if with_frames:
        replay = PixelReplay(8, panoramas[0].shape[1:])
        replay.start_episode(panoramas[0][0])
        for c in (1, 2, 3):
            replay.add(0, panoramas[0][c], 0, c, False)
    return panoramas, pools, replay


def test_source_images_follow_their_keys():
    panoramas, pools, replay = _source(with_frames=True)
    source = PanoramaSource(panoramas, pools, replay.frames)
    codes = key_codes([1, 0, 1, 0], [2, 1, 3, 2], [TRUE_VIEW, TRUE_VIEW, 1, FRAME])
    images = source.images(codes)
    assert np.array_equal(images[0], panoramas[1][2])
    assert np.array_equal(images[1], panoramas[0][1])
    assert np.array_equal(images[2], pools[1][3, 1])
    assert np.array_equal(images[3], replay.frames(np.array([2]))[0])
    with pytest.raises(ValueError, match="no pool"):
        source.images(key_codes([0], [1], [0]))  # maze 0 has no pool


def test_cacheable_codes_are_every_cell_and_pool_entry():
    panoramas, pools, _ = _source()
    codes = PanoramaSource(panoramas, pools).cacheable_codes()
    assert len(codes) == len(panoramas[0]) + len(panoramas[1]) + pools[1].shape[0] * 2
    assert FRAME not in set(decode_codes(codes)[:, 2])


def _fill(replay, maze, n_cells, rng, count):
    for _ in range(count):
        c, nxt, goal = rng.integers(0, n_cells, 3)
        replay.add(maze, int(c), int(rng.integers(4)), int(nxt), int(goal))


def test_key_batch_relabels_goals_in_the_configured_proportion():
    replay = IndexReplay(500)
    rng = np.random.default_rng(0)
    _fill(replay, 0, 20, rng, 500)
    slots = relabel_slots(4_000, 0.5, 4, rng)
    batch = KeyBatch.from_index(replay.sample(4_000, rng), slots)
    relabelled = decode_codes(batch.goal)[:, 2] >= 0
    assert relabelled.mean() == pytest.approx(0.5, abs=0.03)
    assert (decode_codes(batch.obs)[:, 2] == TRUE_VIEW).all()


def _networks(precision="float32"):
    torch.manual_seed(0)
    online, target = GoalQNetwork(precision=precision), GoalQNetwork(precision=precision)
    target.load_state_dict(online.state_dict())
    return online, target


def test_target_projector_gives_the_same_values_cached_partly_cached_and_not():
    panoramas, pools, replay = _source(with_frames=True)
    source = PanoramaSource(panoramas, pools, replay.frames)
    _, target = _networks()
    next_codes = key_codes([0, 0, 1, 1], [1, 2, 0, 3], [FRAME, TRUE_VIEW, TRUE_VIEW, TRUE_VIEW])
    goal_codes = key_codes([0, 0, 1, 1], [1, 1, 0, 2], [TRUE_VIEW, TRUE_VIEW, 1, 0])
    plain = TargetProjector(target, source, cache=False)(next_codes, goal_codes)
    cached = TargetProjector(target, source, cache=True)
    values = cached(next_codes, goal_codes)  # frames are encoded, cells and pools cached
    assert cached.cached
    torch.testing.assert_close(values, plain, rtol=1e-5, atol=1e-5)
    # Direct Q-values of the same panoramas agree too.
    direct = target(source.images(next_codes), source.images(goal_codes))
    torch.testing.assert_close(values, direct, rtol=1e-4, atol=1e-4)


def test_relabelled_goals_reach_the_loss_as_generated_panoramas():
    panoramas, pools, _ = _source()
    source = PanoramaSource(panoramas, pools)
    online, target = _networks()
    config = with_changes(CONTROLLER_CONFIGS["quick"], precision="float32")
    replay = IndexReplay(50)
    rng = np.random.default_rng(0)
    _fill(replay, 1, len(panoramas[1]), rng, 50)
    raw = replay.sample(16, rng)
    true = KeyBatch.from_index(raw, np.full(16, TRUE_VIEW))
    relabelled = KeyBatch.from_index(raw, np.zeros(16, int))
    tq = TargetProjector(target, source, cache=False)
    a, _ = batch_loss(online, tq, source, true, config)
    b, _ = batch_loss(online, tq, source, relabelled, config)
    naive, _ = batch_loss(online, tq, source, relabelled, config, deduplicate=False)
    # Other goal images, another loss; deduplicated or not, the same one.
    assert float(a.detach()) != pytest.approx(float(b.detach()), rel=1e-3)
    assert float(b.detach()) == pytest.approx(float(naive.detach()), rel=1e-5)


@pytest.mark.parametrize("target_update", ["hard", "soft"])
def test_learner_updates_change_the_network_and_follow_the_target_rule(target_update):
    panoramas, pools, _ = _source()
    source = PanoramaSource(panoramas, [None, None])
    config = with_changes(
        CONTROLLER_CONFIGS["quick"], precision="float32", target_update=target_update, tau=0.5
    )
    learner = Learner(config, source, "float32")
    replay = IndexReplay(50)
    rng = np.random.default_rng(0)
    _fill(replay, 0, len(panoramas[0]), rng, 50)
    before = [p.detach().clone() for p in learner.target.parameters()]
    loss, _ = learner.update(KeyBatch.from_index(replay.sample(8, rng), np.full(8, -1)))
    assert np.isfinite(loss) and learner.updates == 1
    after = learner.target.parameters()
    moved = any(not torch.equal(a, b) for a, b in zip(before, after, strict=True))
    assert moved == (target_update == "soft")  # hard targets move only on copy_target
    if target_update == "hard":
        assert learner.target_q.cached
        learner.copy_target()
        assert not learner.target_q.cached
        for a, b in zip(learner.target.parameters(), learner.network.parameters(), strict=True):
            assert torch.equal(a, b)


def test_the_target_caches_replay_frames_until_their_slot_holds_another_frame():
    panoramas = [default_cache().get(generate_maze(5, 0))]
    replay = PixelReplay(2, panoramas[0].shape[1:])  # 5 frame slots: reused soon
    replay.start_episode(panoramas[0][0])
    for c in (1, 2):
        replay.add(0, panoramas[0][c], 0, c, False)
    source = PanoramaSource(panoramas, [None], replay.frames, frame_serials=replay.frame_serials)
    encoded = []
    images = source.images
    source.images = lambda codes: encoded.append(len(codes)) or images(codes)
    _, target = _networks()
    cached = TargetProjector(target, source, cache=True)
    nexts = key_codes([0, 0], [1, 2], FRAME)
    goals = key_codes([0, 0], [3, 4], TRUE_VIEW)
    first = cached(nexts, goals)
    encoded.clear()
    again = cached(nexts, goals)
    assert encoded == []  # the frames' projections were kept, the cells are in the cache
    torch.testing.assert_close(again, first)
    # Slots 3, 4 and 0 take new frames, then slot 1 (an old frame): its projection goes.
    for c in (3, 4, 5, 6):
        replay.add(0, panoramas[0][c], 0, c, False)
    assert replay.frame_serials(np.array([1]))[0] == 7
    fresh = TargetProjector(target, source, cache=False)(nexts, goals)
    encoded.clear()
    after = cached(nexts, goals)
    assert encoded == [1]  # frame slot 1 again, slot 2 still cached
    torch.testing.assert_close(after, fresh, rtol=1e-5, atol=1e-5)
    assert not torch.allclose(after[0], first[0])
    cached.invalidate()  # a new target copy forgets them
    encoded.clear()
    cached(nexts, goals)
    assert sum(encoded) > 2


def test_the_greedy_actor_acts_as_the_network_does_with_its_goal_encoded_once():
    from roughnav.learned.controller.train import GreedyActor

    panoramas = default_cache().get(generate_maze(5, 0))
    network, _ = _networks()
    actor = GreedyActor(network)
    calls = []
    encode = network.encode
    network.encode = lambda x: calls.append(len(x)) or encode(x)
    for obs in range(6):
        with torch.no_grad():
            expected = int(network(panoramas[[obs]], panoramas[[7]]).argmax(1)[0])
        calls.clear()
        assert actor(panoramas[obs], panoramas[7], (0, 7, 0)) == expected
        assert calls == ([1, 1] if obs == 0 else [1])  # the goal's features are kept
    calls.clear()
    actor(panoramas[0], panoramas[7], (0, 7, 1))  # after an update, encoded again
    assert calls == [1, 1]


def test_a_restored_learner_keeps_its_targets_frame_projections():
    """A frame's projection depends, in its last bits, on the batch it was encoded with: a
    resumed run keeps the cached ones (and the replay keeps their serials) instead of
    encoding them again."""
    panoramas = [default_cache().get(generate_maze(5, 0))]
    shape = panoramas[0].shape[1:]
    config = with_changes(CONTROLLER_CONFIGS["continuous"], precision="float32")

    def setup(replay):
        source = PanoramaSource(
            panoramas, [None], replay.frames, frame_serials=replay.frame_serials
        )
        return source, Learner(config, source, "float32")

    replay = PixelReplay(8, shape)
    replay.start_episode(panoramas[0][0])
    for c in (1, 2, 3):
        replay.add(0, panoramas[0][c], 0, c, False)
    _, learner = setup(replay)
    nexts = key_codes([0, 0, 0], [1, 2, 3], FRAME)
    goals = key_codes([0, 0, 0], [4, 5, 6], TRUE_VIEW)
    first = learner.target_q(nexts, goals)
    again_replay = PixelReplay(8, shape)
    again_replay.load_state_dict(replay.state_dict())
    source, again = setup(again_replay)
    again.load_state_dict(learner.state_dict())
    encoded = []
    images = source.images
    source.images = lambda codes: (
        encoded.append(decode_codes(codes)[:, 2].tolist()) or images(codes)
    )
    resumed = again.target_q(nexts, goals)
    assert all(FRAME not in slots for slots in encoded)  # no frame encoded again
    assert torch.equal(resumed, first)
