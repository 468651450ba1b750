"""Experts the dataset generator needs and cannot download: the ant's direction-following SAC policy."""
from torchrl_ebm.experts.ant import (DEFAULT_ANT_EXPERT, AntDirectionPolicy, direction_displacement, load_ant_expert,
                                     make_online_ant_env, make_sac_actor, make_sac_qvalue, resolve_expert,
                                     save_ant_expert, train_ant_expert)

__all__ = ["make_online_ant_env", "make_sac_actor", "make_sac_qvalue", "train_ant_expert", "direction_displacement",
           "load_ant_expert", "save_ant_expert", "AntDirectionPolicy", "DEFAULT_ANT_EXPERT", "resolve_expert"]
