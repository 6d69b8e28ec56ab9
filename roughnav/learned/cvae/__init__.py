"""The CVAE landmark generator (paper Section 4.1, Appendices B and C)."""

from roughnav.learned.cvae.data import PAPER_VIEWS, ViewDataset, all_cell_views, collect_views
from roughnav.learned.cvae.model import CVAE, CVAEArch, condition_vector, elbo_loss, elbo_terms
from roughnav.learned.cvae.quality import patch_fidelity
from roughnav.learned.cvae.reference import ReferenceGenerator
from roughnav.learned.cvae.train import (
    CVAE_CONFIGS,
    CVAEConfig,
    CVAEGenerator,
    CVAETrainResult,
    load_cvae,
    reconstruction_error,
    save_cvae,
    train_cvae,
)

__all__ = [
    "CVAE",
    "CVAE_CONFIGS",
    "PAPER_VIEWS",
    "CVAEArch",
    "CVAEConfig",
    "CVAEGenerator",
    "CVAETrainResult",
    "ReferenceGenerator",
    "ViewDataset",
    "all_cell_views",
    "collect_views",
    "condition_vector",
    "elbo_loss",
    "elbo_terms",
    "load_cvae",
    "patch_fidelity",
    "reconstruction_error",
    "save_cvae",
    "train_cvae",
]
