# @package _global_
# CRL: every agent.* field, its default and its meaning are in torchrl_ebm/agents/crl.py
# (CRLAgent.default_config); this file binds the size-dependent ones.
defaults:
  - /agent_defaults/crl@agent

agent:
  model:
    hidden: ${size.hidden}
eval:
  interval: ${size.eval_interval}
