# @package _global_
# GCIQL: every agent.* field, its default and its meaning are in torchrl_ebm/agents/gciql.py
# (GCIQLAgent.default_config); this file binds the size-dependent ones.
defaults:
  - /agent_defaults/gciql@agent

agent:
  model:
    hidden: ${size.hidden}
eval:
  interval: ${size.eval_interval}
