"""Shared fixtures: small datasets generated once per session with our generator."""
from __future__ import annotations

from pathlib import Path

import pytest
from hydra import compose, initialize_config_dir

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


CONFIG_DIR = Path(__file__).resolve().parents[1] / "recipes" / "config"


def compose_config(name: str, overrides: list[str]):
    """A recipe config (``recipes/config/<name>.yaml``) as hydra composes it, with ``overrides``."""
    import torchrl_ebm.agents  # noqa: F401  (the built-in agents' defaults)

    with initialize_config_dir(config_dir=str(CONFIG_DIR), version_base="1.3"):
        return compose(name, overrides=list(overrides))


@pytest.fixture(scope="session")
def compose_cfg():
    """``compose_cfg(name, overrides)``: a recipe config composed by hydra."""
    return compose_config


@pytest.fixture(scope="session")
def compose_train():
    """``compose_train(overrides)``: the training config, as the pipeline composes its stages."""
    return lambda overrides: compose_config("train", overrides)
