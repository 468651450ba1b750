# @package _global_
# GCIVL: every agent.* field, its default and its meaning are in torchrl_ebm/agents/gcivl.py
# (GCIVLAgent.default_config); this file binds the size-dependent ones.
defaults:
  - /agent_defaults/gcivl@agent

agent:
  model:
    hidden: ${size.hidden}
eval:
  interval: ${size.eval_interval}
