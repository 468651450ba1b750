"""Local regeneration of OGBench locomaze datasets (same collection procedure as OGBench)."""
from torchrl_ebm.data.generation.collect import collect_episode, EpisodeArrays
from torchrl_ebm.data.generation.generate import dataset_paths, default_data_dir, generate_dataset, GenerationConfig
from torchrl_ebm.data.generation.policies import DirectionPolicy, make_direction_policy, PointDirectionPolicy
from torchrl_ebm.data.generation.simulator import LocomazeSimulator

__all__ = [
    "generate_dataset",
    "GenerationConfig",
    "dataset_paths",
    "default_data_dir",
    "collect_episode",
    "EpisodeArrays",
    "DirectionPolicy",
    "PointDirectionPolicy",
    "make_direction_policy",
    "LocomazeSimulator",
]
