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
