"""Experts the dataset generator needs and cannot download: the ant's direction-following SAC policy."""
from torchrl_ebm.experts.ant import (AntDirectionPolicy, direction_displacement, load_ant_expert, make_online_ant_env,
                                     make_sac_actor, make_sac_qvalue, train_ant_expert)

__all__ = ["make_online_ant_env", "make_sac_actor", "make_sac_qvalue", "train_ant_expert", "direction_displacement",
           "load_ant_expert", "AntDirectionPolicy"]
