# @package _global_
# HILP: every agent.* field, its default and its meaning are in torchrl_ebm/agents/hilp.py
# (HILPAgent.default_config); this file binds the size-dependent ones.
defaults:
  - /agent_defaults/hilp@agent

agent:
  model:
    hidden: ${size.hidden}
eval:
  interval: ${size.eval_interval}
