# @package _global_
# QRL: every agent.* field, its default and its meaning are in torchrl_ebm/agents/qrl.py
# (QRLAgent.default_config); this file binds the size-dependent ones.
defaults:
  - /agent_defaults/qrl@agent

agent:
  model:
    hidden: ${size.hidden}
eval:
  interval: ${size.eval_interval}
