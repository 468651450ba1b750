"""OGBench navigation tasks as TorchRL environments."""
from torchrl_ebm.envs.ogbench_env import (
    make_ogbench_env,
    make_task_batch_env,
    NUM_EVAL_TASKS,
    OGBenchInfoReader,
    TaskResetWrapper,
)
from torchrl_ebm.envs.gymnasium_robotics import GymRoboticsMazeEnv
from torchrl_ebm.envs.vector_env import OGBenchVectorEnv

__all__ = ["OGBenchVectorEnv", "make_ogbench_env", "make_task_batch_env", "OGBenchInfoReader", "TaskResetWrapper",
           "NUM_EVAL_TASKS", "GymRoboticsMazeEnv"]
