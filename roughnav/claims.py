"""The paper's claims and published numbers (a copy of ``claims.yaml`` shipped with roughnav)."""

from __future__ import annotations

from functools import cache
from pathlib import Path
from typing import Any

import yaml

CLAIMS_FILE = Path(__file__).with_name("claims.yaml")


@cache
def paper_claims() -> dict[str, Any]:
    """The whole claims document."""
    return yaml.safe_load(CLAIMS_FILE.read_text())


def claim_ids() -> tuple[str, ...]:
    """Every claim id, in the document's order."""
    return tuple(c["id"] for c in paper_claims()["claims"])


def claim(claim_id: str) -> dict[str, Any]:
    """One claim by id."""
    for c in paper_claims()["claims"]:
        if c["id"] == claim_id:
            return c
    raise KeyError(claim_id)
