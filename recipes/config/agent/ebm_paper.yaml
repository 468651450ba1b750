# @package _global_
# The energy planner trained as in the paper (trajectory goals only) on a trained HILP model: every agent.* field, its default and its meaning are in
# torchrl_ebm/agents/ebm.py (EBMAgent.default_config; ebm_paper.py sets relabel.p_random=0); this file binds the size-dependent ones.
#   python recipes/train.py agent=ebm_paper agent.hilp_checkpoint=<hilp run>/hilp_model.pt
# The run folder sits next to the HILP model (<hilp run>/ebm_paper_k<k>_seed<seed>).
defaults:
  - /agent_defaults/ebm_paper@agent

task: null                  # the HILP model's task
agent:
  model:
    energy_hidden: ${size.energy_hidden}
train:
  steps: ${size.ebm_steps}

hydra:
  run:
    dir: ${dirname:${agent.hilp_checkpoint}}/ebm_paper_k${agent.target_offset}_seed${seed}
