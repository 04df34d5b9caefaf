"""Shared test setup: paths to the repository and the shared real-data folder."""

from __future__ import annotations

from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
TEST_DATA = REPO / "tests" / "data"
SHARED_DATA = REPO.parent / "shared" / "data"


@pytest.fixture
def rng():
    import numpy as np

    return np.random.default_rng(12345)
