"""Shared fixtures: small datasets generated once per session with our generator."""
from __future__ import annotations

import pytest

from torchrl_ebm.data.generation import generate_dataset


@pytest.fixture(scope="session")
def data_dir(tmp_path_factory):
    return tmp_path_factory.mktemp("ogbench_data")


@pytest.fixture(scope="session")
def small_navigate(data_dir):
    """pointmaze-medium-navigate with 20 (+2 val) episodes of 200 transitions."""
    return generate_dataset(
        "pointmaze-medium-navigate", data_dir, seed=3, num_episodes=20, episode_length=200, workers=1, progress=False
    )
