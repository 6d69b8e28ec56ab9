"""The per-view conv encoder of the paper's CVAE table, shared by the CVAE and the controller.

Conv(3->32, 5) - MaxPool(2) - ReLU - Conv(32->64, 3) - MaxPool(2) - ReLU - Conv(64->128, 3) -
MaxPool(2) - ReLU gives 128x2x2 = 512 features for a 32x32 view (claims.yaml ``cvae.layers``).
The authors' code added BatchNorm after each pool (docs/field-notes.md): ``batch_norm=True``.
"""

from __future__ import annotations

import numpy as np
import torch
from torch import nn

VIEW_FEATURES = 512


class ViewEncoder(nn.Module):
    """(B, 3, 32, 32) float in [0, 1] -> (B, 512)."""

    def __init__(self, batch_norm: bool = False) -> None:
        super().__init__()
        layers: list[nn.Module] = []
        for c_in, c_out, k in ((3, 32, 5), (32, 64, 3), (64, 128, 3)):
            layers += [nn.Conv2d(c_in, c_out, k), nn.MaxPool2d(2)]
            if batch_norm:
                layers.append(nn.BatchNorm2d(c_out))
            layers.append(nn.ReLU())
        self.net = nn.Sequential(*layers, nn.Flatten())

    def forward(self, views: torch.Tensor) -> torch.Tensor:
        """Features of a batch of views."""
        return self.net(views)


@torch.no_grad()
def live_channels(encoder: ViewEncoder, views: np.ndarray | torch.Tensor) -> float:
    """The smallest share, over the conv blocks, of channels positive after the block's ReLU
    for at least one of ``views`` (uint8 ..., H, W, 3). 0 means a dead block: every feature
    after it is a constant, so nothing downstream sees the image (a dying-ReLU collapse)."""
    device = next(encoder.parameters()).device
    x = views_to_tensor(views, device).to(memory_format=torch.channels_last)
    training = encoder.training
    encoder.eval()  # a BatchNorm's running statistics stay as they were
    shares = []
    for layer in encoder.net:
        x = layer(x)
        if isinstance(layer, nn.ReLU):
            alive = (x > 0).flatten(2).any(dim=2).any(dim=0)
            shares.append(float(alive.float().mean()))
    encoder.train(training)
    return min(shares)


def views_to_tensor(
    views: np.ndarray | torch.Tensor, device: torch.device | str | None = None
) -> torch.Tensor:
    """uint8 (..., H, W, 3) views to float (N, 3, H, W) in [0, 1], on ``device`` if given
    (moved as uint8, converted there)."""
    if isinstance(views, np.ndarray):
        # Cached panoramas are read-only; converting to float copies them anyway.
        t = torch.from_numpy(views if views.flags.writeable else views.copy())
    else:
        t = views
    if device is not None:
        t = t.to(device)  # no copy where it is already there
    t = t.reshape(-1, *t.shape[-3:]).permute(0, 3, 1, 2)
    return t.float().div_(255.0)
