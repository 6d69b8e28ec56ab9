"""The conditional VAE of the paper (Section 4.1, Appendix B) and its ELBO (equation 1).

Encoder q(z | x, m, d): ViewEncoder (512) + patch (9, duplicated to 18) + direction (8,
duplicated to 16) -> FC1 -> mu, log-variance (64 each). Decoder p(x | z, m, d): z + 18 + 16 ->
FC2 -> 1x1x1024 -> DeConv(1024->128, 5) -> DeConv(128->64, 5, stride 2) -> DeConv(64->3, 8,
stride 2) -> sigmoid, which is 3x32x32. These are the layers of claims.yaml ``cvae.layers``.

``condition_every_layer`` (roughnav's default, not the paper's) also feeds the patch and
direction into every deconv layer as constant channels, so that the decoder cannot ignore them.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import torch
import torch.nn.functional as F
from torch import nn

from roughnav.learned.encoder import VIEW_FEATURES, ViewEncoder

PATCH = 9
DIRECTION = 8
CONDITION = 2 * PATCH + 2 * DIRECTION  # each duplicated, as in the paper


@dataclass(frozen=True)
class CVAEArch:
    """Architecture switches (the paper's table is all defaults but condition_every_layer)."""

    latent: int = 64
    """Latent size (the paper: 64)."""
    batch_norm: bool = False
    """BatchNorm in the encoder (the authors' code did; the paper's table does not)."""
    condition_every_layer: bool = False
    """Feed the conditions into every deconv layer too (roughnav's default config)."""

    def to_dict(self) -> dict:
        """Plain dict for checkpoints."""
        return asdict(self)


def condition_vector(patch: torch.Tensor, direction: torch.Tensor) -> torch.Tensor:
    """(B, 9) patch and (B, 8) one-hot direction -> (B, 34), each duplicated."""
    patch = patch.float()
    direction = direction.float()
    return torch.cat([patch, patch, direction, direction], dim=1)


class CVAE(nn.Module):
    """q(z | x, c) and p(x | z, c) with c = (patch, direction)."""

    def __init__(self, arch: CVAEArch | None = None) -> None:
        super().__init__()
        self.arch = arch = arch or CVAEArch()
        self.encoder = ViewEncoder(batch_norm=arch.batch_norm)
        self.fc_mu = nn.Linear(VIEW_FEATURES + CONDITION, arch.latent)
        self.fc_logvar = nn.Linear(VIEW_FEATURES + CONDITION, arch.latent)
        self.fc2 = nn.Linear(arch.latent + CONDITION, 1024)
        extra = CONDITION if arch.condition_every_layer else 0
        self.deconv1 = nn.ConvTranspose2d(1024 + extra, 128, 5)
        self.deconv2 = nn.ConvTranspose2d(128 + extra, 64, 5, stride=2)
        self.deconv3 = nn.ConvTranspose2d(64 + extra, 3, 8, stride=2)

    def encode(self, x: torch.Tensor, c: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """mu and log-variance of q(z | x, c)."""
        h = torch.cat([self.encoder(x), c], dim=1)
        return self.fc_mu(h), self.fc_logvar(h)

    def _with_condition(self, h: torch.Tensor, c: torch.Tensor) -> torch.Tensor:
        if not self.arch.condition_every_layer:
            return h
        planes = c[:, :, None, None].expand(-1, -1, h.shape[2], h.shape[3])
        return torch.cat([h, planes], dim=1)

    def decode(self, z: torch.Tensor, c: torch.Tensor) -> torch.Tensor:
        """Mean image of p(x | z, c), (B, 3, 32, 32) in [0, 1]."""
        h = self.fc2(torch.cat([z, c], dim=1))[:, :, None, None]
        h = F.relu(self.deconv1(self._with_condition(h, c)))
        h = F.relu(self.deconv2(self._with_condition(h, c)))
        return torch.sigmoid(self.deconv3(self._with_condition(h, c)))

    def forward(
        self, x: torch.Tensor, c: torch.Tensor, generator: torch.Generator | None = None
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """Reconstruction, mu and log-variance, with z drawn by the reparameterisation.

        The noise is drawn where ``generator`` lives (the CPU for a seeded trainer) and moved:
        the same z on every device."""
        mu, logvar = self.encode(x, c)
        where = generator.device if generator is not None else mu.device
        eps = torch.randn(mu.shape, generator=generator, device=where, dtype=mu.dtype)
        eps = eps.to(mu.device)
        z = mu + eps * torch.exp(0.5 * logvar)
        return self.decode(z, c), mu, logvar


def elbo_terms(
    recon: torch.Tensor, x: torch.Tensor, mu: torch.Tensor, logvar: torch.Tensor
) -> tuple[torch.Tensor, torch.Tensor]:
    """Per-example reconstruction (BCE summed over pixels) and KL(q || N(0, I)), batch means."""
    rec = F.binary_cross_entropy(recon, x, reduction="none").flatten(1).sum(1).mean()
    kl = (-0.5 * (1 + logvar - mu.pow(2) - logvar.exp()).sum(1)).mean()
    return rec, kl


def elbo_loss(
    recon: torch.Tensor, x: torch.Tensor, mu: torch.Tensor, logvar: torch.Tensor, beta: float
) -> torch.Tensor:
    """The negative ELBO of equation 1, with KL weight beta (1 = the plain ELBO)."""
    rec, kl = elbo_terms(recon, x, mu, logvar)
    return rec + beta * kl
