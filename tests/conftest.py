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


@pytest.fixture
def load_benchmark():
    """A loader of the scripts in ``benchmarks/`` by name (scripts, not a package): ``load("track_chamber")``.

    The folder goes on ``sys.path`` too, since some scripts import others.
    """
    import importlib.util
    import sys
    from pathlib import Path

    bench = Path(__file__).resolve().parent.parent / "benchmarks"

    def load(name):
        if str(bench) not in sys.path:
            sys.path.insert(0, str(bench))
        spec = importlib.util.spec_from_file_location(f"bench_{name}", bench / f"{name}.py")
        mod = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(mod)
        return mod

    return load
