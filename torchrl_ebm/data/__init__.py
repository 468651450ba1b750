"""OGBench datasets as TorchRL replay buffers: load, generate locally, sample goal-conditioned batches."""
from torchrl.data.datasets import register_dataset

from torchrl_ebm.data.dataset import OGBenchExperienceReplay
from torchrl_ebm.data.generation import dataset_paths, default_data_dir, generate_dataset
from torchrl_ebm.data.goal_buffer import (
    GoalConditionedReplayBuffer,
    GoalRelabel,
    HILP_VALUE_GOALS,
    OGBENCH_ACTOR_GOALS,
    OGBENCH_VALUE_GOALS,
)
from torchrl_ebm.data.goal_sampling import (
    future_indices,
    geometric_offsets,
    GoalSampling,
    sample_goal_indices,
    trajectory_final_index,
)
from torchrl_ebm.data.latent_relabel import value_guided_subgoal, ValueGuidedRelabel
from torchrl_ebm.data.ogbench_file import read_ogbench_file
from torchrl_ebm.data.ted import ogbench_to_ted

# `torchrl.data.datasets.load_dataset("ogbench:pointmaze-medium-navigate")` works once imported.
register_dataset("ogbench", OGBenchExperienceReplay, replace=True)

__all__ = [
    "OGBenchExperienceReplay",
    "GoalConditionedReplayBuffer",
    "GoalRelabel",
    "GoalSampling",
    "ValueGuidedRelabel",
    "value_guided_subgoal",
    "OGBENCH_VALUE_GOALS",
    "OGBENCH_ACTOR_GOALS",
    "HILP_VALUE_GOALS",
    "generate_dataset",
    "dataset_paths",
    "default_data_dir",
    "read_ogbench_file",
    "ogbench_to_ted",
    "trajectory_final_index",
    "geometric_offsets",
    "future_indices",
    "sample_goal_indices",
]
