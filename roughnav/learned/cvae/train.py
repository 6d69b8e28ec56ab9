"""Training the CVAE, its named configs, checkpoints and the generator built from it.

Named configs (``CVAE_CONFIGS``):
- ``paper``: the paper's table and Appendix B: Adam lr 1e-4, batch 8, 100 epochs, plain ELBO.
- ``authors``: what the authors' code ran (docs/field-notes.md): BatchNorm in the encoder, Adam lr
  1e-3 with
  weight decay 5e-4, batch 8, 10 epochs, KL weight = the epoch index (their warm-up bug).
- ``default``: roughnav's: conditions fed into every decoder layer and a strong KL weight, so
  the geometry cannot hide in z and the decoder must read the patch (the paper's CVAE,
  trained as specified, ignores its conditions at CPU scale); generation decodes at z = 0.
"""

from __future__ import annotations

import copy
import os
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch
import torch.nn.functional as F

from roughnav.configdict import config_from_dict, config_to_dict
from roughnav.learned.cvae.data import ViewDataset
from roughnav.learned.cvae.model import CVAE, CVAEArch, condition_vector, elbo_terms
from roughnav.learned.device import resolve_device
from roughnav.learned.encoder import views_to_tensor
from roughnav.learned.resume import Resume
from roughnav.learned.runtime import deterministic_torch
from roughnav.roughmap import N_DIRECTIONS, RoughMap, direction_one_hot
from roughnav.sim.settings import check_world, world_record
from roughnav.storage import atomic_torch_save, load_checkpoint, load_state


@dataclass(frozen=True)
class CVAEConfig:
    """Everything that defines a CVAE training run."""

    arch: CVAEArch = field(default_factory=CVAEArch)
    """Network switches."""
    lr: float = 1e-4
    """Adam learning rate."""
    weight_decay: float = 0.0
    """Adam weight decay."""
    batch_size: int = 8
    """Views per update."""
    epochs: int = 100
    """Passes over the data."""
    beta: float = 1.0
    """KL weight (after warm-up); 1 is the plain ELBO."""
    kl_schedule: str = "constant"
    """constant | linear (0 -> beta over warmup_epochs) | epoch-index (the authors' bug)."""
    warmup_epochs: int = 0
    """Epochs of the linear KL warm-up."""
    decode_at_zero: bool = False
    """Generate at z = 0 (the prior's mean) instead of z ~ N(0, I)."""
    mean_weight: float = 0.0
    """Weight of a regression term: the decoder at z = 0 fits the view (BCE), which makes
    decode(0, c) the conditional mean of the views given c (0 = the paper)."""
    patch_noise: float = 0.0
    """Map-noise augmentation (beyond the paper): each entry of a training pair's
    patch is flipped with this probability, so the CVAE learns the true view from a noisy
    patch (0.05 mirrors the flip noise at 0.1; 0 = the paper)."""
    max_updates: int | None = None
    """Stop after this many updates (quick and smoke runs)."""
    seed: int = 0
    """Seed of initialisation, shuffling and sampling."""

    def kl_weight(self, epoch: int, progress: float) -> float:
        """The KL weight at an epoch (progress: fraction of the epoch done)."""
        if self.kl_schedule == "epoch-index":
            return float(epoch)
        if self.kl_schedule == "linear" and self.warmup_epochs > 0:
            return self.beta * min(1.0, (epoch + progress) / self.warmup_epochs)
        return self.beta

    def to_dict(self) -> dict[str, Any]:
        """Plain dict (for checkpoints and tracking)."""
        return config_to_dict(self)

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> CVAEConfig:
        """Inverse of to_dict (strict: an unknown key is a one-line error)."""
        return config_from_dict(cls, data, "CVAE")


CVAE_CONFIGS: dict[str, CVAEConfig] = {
    "paper": CVAEConfig(),
    "authors": CVAEConfig(
        arch=CVAEArch(batch_norm=True),
        lr=1e-3,
        weight_decay=5e-4,
        epochs=10,
        kl_schedule="epoch-index",
    ),
    "default": CVAEConfig(
        arch=CVAEArch(condition_every_layer=True),
        lr=1e-3,
        batch_size=64,
        epochs=20,
        beta=1.0,
        kl_schedule="linear",
        warmup_epochs=2,
        decode_at_zero=True,
        mean_weight=1.0,
    ),
}


#: How a generator picks z: the config's choice, z = 0, z ~ N(0, I) per view, or z = 0 on an
#: edge's first attempt and z ~ N(0, I) on its retries (beyond the paper).
LANDMARK_Z = ("checkpoint", "zero", "sample", "zero-first")


class CVAEGenerator:
    """The trained decoder as a landmark generator: (patch, direction[, z]) -> view."""

    name = "cvae"

    def __init__(
        self, model: CVAE, config: CVAEConfig, seed: int = 0, z: str = "checkpoint"
    ) -> None:
        if z not in LANDMARK_Z:
            raise ValueError(f"unknown landmark z {z!r}: use one of {', '.join(LANDMARK_Z)}")
        self.model = model.eval()
        self.config = config
        self.z = z
        self._seed = seed
        self._generator = torch.Generator().manual_seed(seed)
        self._memo: dict[bytes, np.ndarray] = {}

    def with_z(self, z: str) -> CVAEGenerator:
        """The same decoder generating landmarks at z = 0 (zero), at fresh z ~ N(0, I) per
        view (sample), at z = 0 on an edge's first attempt and fresh z on its retries
        (zero-first), or as the CVAE's config says (checkpoint)."""
        if z == self.z:
            return self
        return CVAEGenerator(self.model, self.config, self._seed, z)

    @property
    def samples_z(self) -> bool:
        """Whether each landmark request draws fresh z (the paper: z ~ N(0, I) per view)."""
        if self.z == "checkpoint":
            return not self.config.decode_at_zero
        return self.z == "sample"

    @property
    def resamples_on_retry(self) -> bool:
        """Whether a retry of a failed edge draws fresh z (zero-first: z = 0 on the first try)."""
        return self.z == "zero-first"

    @torch.no_grad()
    def views(
        self,
        patches: np.ndarray,
        directions: np.ndarray,
        z: np.ndarray | None = None,
        generator: torch.Generator | None = None,
    ) -> np.ndarray:
        """Batched: patches (B, 3, 3) or (B, 9), directions (B,) -> uint8 views (B, H, W, 3)."""
        patch = torch.as_tensor(np.asarray(patches).reshape(len(patches), 9), dtype=torch.float32)
        direction = torch.as_tensor(direction_one_hot(np.asarray(directions)))
        c = condition_vector(patch, direction)
        latent = self.model.arch.latent
        if z is not None:
            zt = torch.as_tensor(z, dtype=torch.float32)
        elif not self.samples_z:
            zt = torch.zeros(len(patch), latent)
        else:
            zt = torch.randn(len(patch), latent, generator=generator or self._generator)
        images = self.model.decode(zt, c)
        return (images.permute(0, 2, 3, 1) * 255.0).round().to(torch.uint8).numpy()

    def get_rng_state(self) -> torch.Tensor:
        """The state of the z draws made without an explicit generator (``panoramas``)."""
        return self._generator.get_state()

    def set_rng_state(self, state: torch.Tensor) -> None:
        """Restore a state from ``get_rng_state`` (resuming a controller's training)."""
        self._generator.set_state(state)

    @property
    def deterministic(self) -> bool:
        """Whether a patch always gives the same panorama (decoding at z = 0)."""
        return not self.samples_z

    def view(self, patch: np.ndarray, direction: int) -> np.ndarray:
        """One view."""
        return self.views(np.asarray(patch)[None], np.asarray([direction]))[0]

    def panorama(self, patch: np.ndarray) -> np.ndarray:
        """The 8 views of a patch (each generated independently, as in the paper)."""
        patches = np.repeat(np.asarray(patch).reshape(1, 9), N_DIRECTIONS, axis=0)
        return self.views(patches, np.arange(N_DIRECTIONS))

    def panoramas(self, patches: np.ndarray) -> np.ndarray:
        """Batched panoramas: (B, 9) patches -> (B, 8, H, W, 3)."""
        b = len(patches)
        flat = np.repeat(np.asarray(patches).reshape(b, 9), N_DIRECTIONS, axis=0)
        views = self.views(flat, np.tile(np.arange(N_DIRECTIONS), b))
        return views.reshape(b, N_DIRECTIONS, *views.shape[1:])

    def landmark(
        self, roughmap: RoughMap, cell: tuple[int, int], rng: np.random.Generator | None = None
    ) -> np.ndarray:
        """The panorama of the landmark's patch: a fresh z for every view (drawn from ``rng``
        when given, as the paper does), or memoised when decoding at z = 0."""
        patch = roughmap.patch(cell)
        if self.samples_z:
            patches = np.repeat(np.asarray(patch).reshape(1, 9), N_DIRECTIONS, axis=0)
            z = None
            if rng is not None:
                z = rng.standard_normal((N_DIRECTIONS, self.model.arch.latent))
            return self.views(patches, np.arange(N_DIRECTIONS), z=z)
        key = patch.tobytes()
        if key not in self._memo:
            self._memo[key] = self.panorama(patch)
        return self._memo[key]


@dataclass
class CVAETrainResult:
    """A trained model with its config and per-epoch metrics."""

    model: CVAE
    config: CVAEConfig
    history: list[dict[str, float]]
    resumed_from: int = 0
    """The update a resumed run took up its saved state after (0: it ran from the start)."""
    device: str = "cpu"
    """The device it trained on (the returned model is on the CPU, where it generates)."""

    def generator(self, seed: int = 0) -> CVAEGenerator:
        """The trained decoder as a generator."""
        return CVAEGenerator(self.model, self.config, seed)


@torch.no_grad()
def reconstruction_error(model: CVAE, dataset: ViewDataset, batch: int = 512) -> float:
    """Mean per-view BCE (summed over pixels) of reconstructions through q's mean."""
    model.eval()
    total, n = 0.0, 0
    for start in range(0, len(dataset), batch):
        idx = np.arange(start, min(start + batch, len(dataset)))
        views, patches, dirs = dataset.batch(idx)
        x = views_to_tensor(views)
        c = condition_vector(torch.as_tensor(patches), torch.as_tensor(dirs))
        mu, _ = model.encode(x, c)
        recon = model.decode(mu, c)
        rec = torch.nn.functional.binary_cross_entropy(recon, x, reduction="sum")
        total += float(rec)
        n += len(idx)
    model.train()
    return total / n


#: The kind CVAE resume files carry (``roughnav.learned.resume.Resume``).
RESUME_KIND = "cvae-resume"


def train_cvae(
    dataset: ViewDataset,
    config: CVAEConfig,
    evaluate: Callable[[CVAE, int], dict[str, float]] | None = None,
    progress: Callable[[int, int], None] | None = None,
    resume: Resume | None = None,
    device: str | None = None,
) -> CVAETrainResult:
    """Train with Adam on the negative ELBO; ``evaluate(model, epoch)`` adds metrics per epoch.

    ``device``: auto | cpu | cuda | cuda:N (default: the run's, ``roughnav.learned.device``).
    Updates run there; ``evaluate`` and the returned model get a CPU copy, where generation
    runs (a few panoramas per landmark).

    With ``resume`` the loop's state (CVAE, Adam, random states, the epoch's batch order and
    sums, the curve) is written every ``resume.every_s`` seconds after an update, and a run
    that finds the file takes up after that update with the bits an uninterrupted run gives;
    the file is removed at the end.
    """
    with deterministic_torch():
        result = _train_cvae(dataset, config, evaluate, progress, resume, resolve_device(device))
    if resume is not None:
        resume.clear()
    return result


def cvae_optimiser(model: CVAE, config: CVAEConfig) -> torch.optim.Adam:
    """The CVAE's optimiser: Adam at the config's learning rate and weight decay."""
    return torch.optim.Adam(model.parameters(), lr=config.lr, weight_decay=config.weight_decay)


def cvae_step(
    forward: Callable[..., tuple[torch.Tensor, torch.Tensor, torch.Tensor]],
    decode: Callable[[torch.Tensor, torch.Tensor], torch.Tensor],
    optimiser: torch.optim.Optimizer,
    config: CVAEConfig,
    x: torch.Tensor,
    c: torch.Tensor,
    kl_weight: float,
    generator: torch.Generator,
) -> tuple[torch.Tensor, torch.Tensor]:
    """One training step on a batch: the ELBO (with the decoded mean's term), backward, Adam.

    ``forward`` and ``decode`` are the model and its decoder, or compiled forms of them (as
    ``roughnav bench compile`` times them); returns the batch's reconstruction and KL terms.
    """
    recon, mu, logvar = forward(x, c, generator=generator)
    rec, kl = elbo_terms(recon, x, mu, logvar)
    loss = rec + kl_weight * kl
    if config.mean_weight > 0:  # the decoder's output at z = 0 trained to the view itself
        at_zero = decode(torch.zeros_like(mu), c)
        mean_term = F.binary_cross_entropy(at_zero, x, reduction="none").flatten(1)
        loss = loss + config.mean_weight * mean_term.sum(1).mean()
    optimiser.zero_grad(set_to_none=True)
    loss.backward()
    optimiser.step()
    return rec, kl


def _train_cvae(
    dataset: ViewDataset,
    config: CVAEConfig,
    evaluate: Callable[[CVAE, int], dict[str, float]] | None,
    progress: Callable[[int, int], None] | None,
    resume: Resume | None = None,
    device: str = "cpu",
) -> CVAETrainResult:
    torch.manual_seed(config.seed)
    rng = np.random.default_rng(config.seed)
    sample_gen = torch.Generator().manual_seed(config.seed)
    model = CVAE(config.arch).to(device)  # initialised on the CPU: the same first weights
    optimiser = cvae_optimiser(model, config)
    history: list[dict[str, float]] = []
    updates = 0
    per_epoch = int(np.ceil(len(dataset) / config.batch_size))
    total = per_epoch * config.epochs
    if config.max_updates is not None:
        total = min(total, config.max_updates)
    identity = {
        "trainer": "cvae",
        "config": config.to_dict(),
        "views": len(dataset),
        "device": device.partition(":")[0],
    }
    saved = resume.load(identity) if resume is not None else None
    first_epoch, first_batch = 0, 0
    if saved is not None:
        model.load_state_dict(saved["model"])
        optimiser.load_state_dict(saved["optimiser"])
        rng.bit_generator.state = saved["rng"]
        sample_gen.set_state(saved["sample_gen"])
        torch.set_rng_state(saved["torch_rng"])
        history, updates = list(saved["history"]), int(saved["updates"])
        first_epoch, first_batch = int(saved["epoch"]), int(saved["batch"]) + 1
    for epoch in range(first_epoch, config.epochs):
        start = time.perf_counter()
        if saved is not None and epoch == first_epoch:  # the interrupted epoch, taken up
            order = saved["order"].numpy()
            sums, batches = dict(saved["sums"]), int(saved["batches"])
        else:
            order = rng.permutation(len(dataset))
            sums = {"rec": 0.0, "kl": 0.0}
            batches = 0
        for b in range(first_batch if epoch == first_epoch else 0, per_epoch):
            if config.max_updates is not None and updates >= config.max_updates:
                break
            idx = order[b * config.batch_size : (b + 1) * config.batch_size]
            # Map-noise augmentation (patch_noise > 0): a noisy patch in, the true view out.
            views, patches, dirs = dataset.batch(idx, config.patch_noise, rng)
            x = views_to_tensor(views, device)
            c = condition_vector(torch.as_tensor(patches), torch.as_tensor(dirs)).to(device)
            kl_weight = config.kl_weight(epoch, b / per_epoch)
            rec, kl = cvae_step(model, model.decode, optimiser, config, x, c, kl_weight, sample_gen)
            sums["rec"] += float(rec.detach())
            sums["kl"] += float(kl.detach())
            batches += 1
            updates += 1
            if resume is not None and updates < total and resume.due():
                state = {
                    "model": model.state_dict(),
                    "optimiser": optimiser.state_dict(),
                    "rng": rng.bit_generator.state,
                    "sample_gen": sample_gen.get_state(),
                    "torch_rng": torch.get_rng_state(),
                    "history": history,
                    "updates": updates,
                    "epoch": epoch,
                    "batch": b,
                    "order": order,
                    "sums": sums,
                    "batches": batches,
                }
                resume.save(identity, state)
            if progress is not None:
                progress(updates, total)
        if batches == 0:
            break
        row = {
            "epoch": float(epoch),
            "train/reconstruction": sums["rec"] / batches,
            "train/kl": sums["kl"] / batches,
            "train/kl_weight": config.kl_weight(epoch, 1.0),
            "train/epoch_s": time.perf_counter() - start,
        }
        if evaluate is not None:
            model.eval()
            row.update(evaluate(_on_cpu(model, device), epoch))
            model.train()
        history.append(row)
    model.eval()
    resumed_from = int(saved["updates"]) if saved is not None else 0
    return CVAETrainResult(
        model=_on_cpu(model, device),
        config=config,
        history=history,
        resumed_from=resumed_from,
        device=device,
    )


def _on_cpu(model: CVAE, device: str) -> CVAE:
    """The model itself on the CPU, else a CPU copy (the trainer keeps the device one)."""
    return model if device == "cpu" else copy.deepcopy(model).cpu()


def save_cvae(result: CVAETrainResult, path: str | os.PathLike[str]) -> Path:
    """A checkpoint that carries its config and history, written atomically."""
    return atomic_torch_save(
        {
            "kind": "cvae",
            "state_dict": result.model.state_dict(),
            "config": result.config.to_dict(),
            "history": result.history,
            "render": world_record(),
        },
        path,
    )


def load_cvae(path: str | os.PathLike[str]) -> CVAETrainResult:
    """Load a checkpoint written by save_cvae."""
    data = load_checkpoint(path, "cvae", "CVAE", ("config", "state_dict", "history"))
    check_world(data.get("render"), f"CVAE checkpoint {path}")
    config = CVAEConfig.from_dict(data["config"])
    model = CVAE(config.arch)
    load_state(model, data["state_dict"], path, "CVAE")
    model.eval()
    return CVAETrainResult(model=model, config=config, history=list(data["history"]))
