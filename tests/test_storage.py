"""Checkpoints hold plain data only: anything else is refused on load."""

from dataclasses import dataclass

import numpy as np
import pytest
import torch

from roughnav.errors import RoughnavError
from roughnav.learned.controller import load_controller
from roughnav.storage import atomic_torch_save, load_checkpoint


@dataclass
class Payload:
    """Any object that is not plain data: unpickling it could run code."""

    value: int = 1


def test_a_checkpoint_with_a_pickled_object_is_refused(tmp_path):
    path = atomic_torch_save(
        {"kind": "controller", "config": Payload(), "state_dict": {}}, tmp_path / "evil.pt"
    )
    with pytest.raises(RoughnavError, match="not plain data; refusing to load"):
        load_checkpoint(path, "controller", "controller")
    with pytest.raises(RoughnavError, match="not plain data"):
        load_controller(path)


def test_plain_checkpoints_load_and_kinds_are_checked(tmp_path):
    data = {"kind": "her", "w": torch.ones(2), "config": {"a": (1, 2)}, "x": np.float64(0.5)}
    data["pool"] = np.zeros((2, 2), np.float32)
    path = atomic_torch_save(data, tmp_path / "ok.pt")  # numpy becomes plain on the way
    back = load_checkpoint(path, "her", "HER")
    assert back["config"] == {"a": (1, 2)} and back["x"] == 0.5
    assert torch.equal(back["pool"], torch.zeros(2, 2))
    with pytest.raises(RoughnavError, match="is not a controller checkpoint"):
        load_checkpoint(path, "controller", "controller")


def test_a_checkpoint_remembers_its_world_and_refuses_another(tmp_path):
    from roughnav.learned.controller import ControllerConfig, save_controller
    from roughnav.learned.controller.network import GoalQNetwork
    from roughnav.learned.controller.train import ControllerTrainResult
    from roughnav.sim import RenderSettings, render_defaults

    result = ControllerTrainResult(GoalQNetwork(), ControllerConfig(), ("7:0",))
    with render_defaults(RenderSettings(wall_textures="per-face")):
        path = save_controller(result, tmp_path / "c.pt")
        assert load_controller(path).maze_specs == ("7:0",)  # its own world
    assert load_checkpoint(path, "controller", "controller")["render"]["wall_textures"] == (
        "per-face"
    )
    with pytest.raises(RoughnavError, match=r"wall_textures='per-face'.*'theme'"):
        load_controller(path)  # the default world is the theme
    with render_defaults(RenderSettings(wall_textures="per-face", resolution=16)):
        with pytest.raises(RoughnavError, match=r"resolution=32, but this run draws"):
            load_controller(path)
    # A checkpoint written before worlds were recorded loads anywhere.
    data = load_checkpoint(path, "controller", "controller")
    del data["render"]
    old = atomic_torch_save(data, tmp_path / "old.pt")
    assert load_controller(old).maze_specs == ("7:0",)


def test_a_save_that_fails_midway_leaves_the_old_file_and_no_temporary(tmp_path):
    path = atomic_torch_save({"kind": "her", "w": torch.ones(3)}, tmp_path / "state.pt")
    with pytest.raises(Exception, match="lambda"):  # torch.save fails inside the writer
        atomic_torch_save({"kind": "her", "w": torch.zeros(3), "f": lambda: 0}, path)
    assert torch.equal(load_checkpoint(path, "her", "HER")["w"], torch.ones(3))
    assert [p.name for p in tmp_path.iterdir()] == ["state.pt"]


def test_every_named_config_round_trips_strictly_through_plain_data():
    import json

    from roughnav.errors import RoughnavError
    from roughnav.pipeline.registry import COMPONENT_CONFIGS

    for component, configs in COMPONENT_CONFIGS.items():
        for name, config in configs.items():
            plain = json.loads(json.dumps(config.to_dict()))  # as a checkpoint or key holds it
            assert type(config).from_dict(plain) == config, (component, name)
        with pytest.raises(RoughnavError, match=r"unknown .* config key\(s\) colour: use "):
            type(config).from_dict({**config.to_dict(), "colour": "blue"})
