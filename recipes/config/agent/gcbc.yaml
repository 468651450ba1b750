# @package _global_
# GCBC: every agent.* field, its default and its meaning are in torchrl_ebm/agents/gcbc.py
# (GCBCAgent.default_config); this file binds the size-dependent ones.
defaults:
  - /agent_defaults/gcbc@agent

agent:
  model:
    hidden: ${size.hidden}
eval:
  interval: ${size.eval_interval}
