"""Fixtures shared by the whole suite."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[1]


def shared_dir() -> Path:
    """``../shared`` beside the checkout, or ``$AEPROC_SHARED`` when set."""
    return Path(os.environ.get("AEPROC_SHARED", REPO.parent / "shared"))


@pytest.fixture(scope="session")
def vallen_dir() -> Path:
    """The real Vallen recordings in ``../shared/data/vallen``; skip, saying why, if absent."""
    d = shared_dir() / "data" / "vallen"
    if not (d / "sample.pridb").is_file():
        pytest.skip(f"real Vallen data not found at {d} (set AEPROC_SHARED to the shared/ folder)")
    return d


@pytest.fixture
def rng() -> np.random.Generator:
    """A fresh, seeded generator per test (never a global seed)."""
    return np.random.default_rng(20140626)
