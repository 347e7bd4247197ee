"""Shared pytest configuration: fixed seeds, temporary output folders."""

import os

import numpy as np
import pytest

# Headless everywhere: no window, no viewer.
os.environ.setdefault("MPLBACKEND", "Agg")


@pytest.fixture
def rng():
    """A seeded generator, so every test is deterministic."""
    return np.random.default_rng(12345)
