import numpy as np
import pytest
import torch

from roughnav.learned.cvae import (
    CVAE,
    CVAE_CONFIGS,
    CVAEArch,
    CVAEConfig,
    ReferenceGenerator,
    all_cell_views,
    collect_views,
    condition_vector,
    elbo_loss,
    load_cvae,
    patch_fidelity,
    reconstruction_error,
    save_cvae,
    train_cvae,
)
from roughnav.learned.cvae.data import ViewDataset
from roughnav.maze import generate_maze


def test_layer_shapes_match_the_papers_table():
    model = CVAE()
    x = torch.rand(2, 3, 32, 32)
    shapes = []
    h = x
    for layer in model.encoder.net:
        h = layer(h)
        if isinstance(layer, (torch.nn.MaxPool2d, torch.nn.Conv2d)):
            shapes.append(tuple(h.shape[1:]))
    assert shapes == [
        (32, 28, 28),
        (32, 14, 14),
        (64, 12, 12),
        (64, 6, 6),
        (128, 4, 4),
        (128, 2, 2),
    ]
    assert model.fc_mu.in_features == 512 + 18 + 16 and model.fc_mu.out_features == 64
    assert model.fc2.in_features == 64 + 18 + 16 and model.fc2.out_features == 1024
    z = torch.zeros(2, 64)
    c = torch.zeros(2, 34)
    h = model.fc2(torch.cat([z, c], 1))[:, :, None, None]
    h = model.deconv1(h)
    assert tuple(h.shape[1:]) == (128, 5, 5)
    h = model.deconv2(h)
    assert tuple(h.shape[1:]) == (64, 13, 13)
    h = model.deconv3(h)
    assert tuple(h.shape[1:]) == (3, 32, 32)


def test_conditions_are_duplicated():
    patch = torch.arange(9.0)[None]
    direction = torch.eye(8)[[3]]
    c = condition_vector(patch, direction)
    assert c.shape == (1, 34)
    assert torch.equal(c[0, :9], c[0, 9:18]) and torch.equal(c[0, 18:26], c[0, 26:34])


def test_elbo_gradient_flows_to_every_parameter():
    model = CVAE(CVAEArch(condition_every_layer=True))
    x = torch.rand(4, 3, 32, 32)
    c = torch.rand(4, 34)
    recon, mu, logvar = model(x, c, generator=torch.Generator().manual_seed(0))
    elbo_loss(recon, x, mu, logvar, beta=1.0).backward()
    for name, p in model.named_parameters():
        assert p.grad is not None and p.grad.abs().sum() > 0, name


def test_named_configs_exist_with_the_papers_settings():
    paper = CVAE_CONFIGS["paper"]
    assert (paper.lr, paper.batch_size, paper.epochs) == (1e-4, 8, 100)
    authors = CVAE_CONFIGS["authors"]
    assert authors.arch.batch_norm and authors.kl_weight(3, 0.5) == 3.0
    assert CVAE_CONFIGS["default"].arch.condition_every_layer


def test_data_is_indices_into_cached_panoramas():
    specs = ((5, 0), (7, 1))
    ds = collect_views(specs, n_views=400, seed=0)
    assert len(ds) == 400 and ds.samples.dtype == np.int32
    views, patches, dirs = ds.batch(np.arange(10))
    assert views.shape == (10, 32, 32, 3) and patches.shape == (10, 9) and dirs.shape == (10, 8)
    again = collect_views(specs, n_views=400, seed=0)
    assert np.array_equal(ds.samples, again.samples)


def test_dataset_round_trips(tmp_path):
    ds = collect_views(((5, 0),), n_views=80, seed=1)
    back = ViewDataset.load(ds.save(tmp_path / "d.npz"))
    assert back.maze_specs == ds.maze_specs and np.array_equal(back.samples, ds.samples)


@pytest.mark.slow
def test_tiny_cvae_overfits_a_handful_of_views():
    ds = collect_views(((7, 0),), n_views=16, seed=0)
    # Measured: after / before 0.642 at 100 epochs, 0.641 at 300 (AVX2 forced:
    # 0.644 at 100): the error has stopped falling by 100.
    config = CVAEConfig(lr=2e-3, batch_size=16, epochs=100, beta=0.01)
    before = reconstruction_error(CVAE(config.arch), ds)
    result = train_cvae(ds, config)
    after = reconstruction_error(result.model, ds)
    assert after < 0.93 * before
    assert (
        result.history[-1]["train/reconstruction"]
        < 0.93 * result.history[0]["train/reconstruction"]
    )


def test_checkpoint_round_trips_with_its_config(tmp_path):
    ds = collect_views(((5, 0),), n_views=16, seed=0)
    config = CVAEConfig(arch=CVAEArch(condition_every_layer=True), epochs=1, batch_size=8)
    result = train_cvae(ds, config)
    back = load_cvae(save_cvae(result, tmp_path / "c.pt"))
    assert back.config == config
    patch = np.ones((3, 3))
    z = np.zeros((8, 64))
    a = result.generator().views(np.repeat(patch.reshape(1, 9), 8, 0), np.arange(8), z=z)
    b = back.generator().views(np.repeat(patch.reshape(1, 9), 8, 0), np.arange(8), z=z)
    assert np.array_equal(a, b)


def test_generator_api_shapes_and_seeding():
    ds = collect_views(((5, 0),), n_views=16, seed=0)
    result = train_cvae(ds, CVAEConfig(epochs=1))
    gen = result.generator(seed=3)
    patch = np.zeros((3, 3), dtype=np.uint8)
    assert gen.view(patch, 2).shape == (32, 32, 3)
    assert gen.panorama(patch).shape == (8, 32, 32, 3)
    assert gen.panoramas(np.zeros((5, 9))).shape == (5, 8, 32, 32, 3)
    a = gen.views(np.zeros((2, 9)), np.array([0, 1]), generator=torch.Generator().manual_seed(1))
    b = gen.views(np.zeros((2, 9)), np.array([0, 1]), generator=torch.Generator().manual_seed(1))
    assert np.array_equal(a, b)


def test_reference_generator_beats_chance_on_held_out_mazes():
    specs = tuple((s, i) for s in (7, 9, 11) for i in range(4))
    ref = ReferenceGenerator(all_cell_views(specs))
    scores = patch_fidelity(ref.panorama, [generate_maze(11, 10), generate_maze(11, 11)])
    assert scores["patch_fidelity"] > 3 * scores["chance"]
    assert 0 < scores["chance"] < 0.2


def test_patch_fidelity_of_the_true_panorama_is_one():
    maze = generate_maze(9, 2)
    from roughnav.roughmap import RoughMap
    from roughnav.sim import default_cache

    panoramas = default_cache().get(maze)
    patches = RoughMap.from_maze(maze).patches
    lookup = {patches[r, c].tobytes(): panoramas[i] for i, (r, c) in enumerate(maze.free_cells)}
    scores = patch_fidelity(lambda p: lookup[np.asarray(p, dtype=np.uint8).tobytes()], [maze])
    assert scores["patch_fidelity"] == pytest.approx(1.0)
