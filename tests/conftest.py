"""Shared fixtures."""

from __future__ import annotations

import os

import numpy as np
import pytest

os.environ.setdefault("MPLBACKEND", "Agg")

from ehafdd.params import EHAParams, default_params  # noqa: E402


@pytest.fixture(scope="session")
def params() -> EHAParams:
    """The packaged thesis parameters."""
    return default_params()


@pytest.fixture
def rng() -> np.random.Generator:
    """A seeded random generator."""
    return np.random.default_rng(12345)
