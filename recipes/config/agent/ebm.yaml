# @package _global_
# The energy planner on a trained HILP model: every agent.* field, its default and its meaning are in
# torchrl_ebm/agents/ebm.py (EBMAgent.default_config); this file binds the size-dependent ones.
#   python recipes/train.py agent=ebm agent.hilp_checkpoint=<hilp run>/hilp_model.pt
# The run folder sits next to the HILP model (<hilp run>/ebm_k<k>_seed<seed>).
defaults:
  - /agent_defaults/ebm@agent

task: null                  # the HILP model's task
agent:
  model:
    energy_hidden: ${size.energy_hidden}
train:
  steps: ${size.ebm_steps}

hydra:
  run:
    dir: ${dirname:${agent.hilp_checkpoint}}/ebm_k${agent.target_offset}_seed${seed}
