# @package _global_
# HIQL: every agent.* field, its default and its meaning are in torchrl_ebm/agents/hiql.py
# (HIQLAgent.default_config); this file binds the size-dependent ones.
defaults:
  - /agent_defaults/hiql@agent

agent:
  model:
    hidden: ${size.hidden}
eval:
  interval: ${size.eval_interval}
