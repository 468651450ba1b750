# Evaluate a trained agent with the OGBench protocol (5 tasks x N episodes, deterministic actions).
#   python recipes/evaluate.py checkpoint=outputs/hilp/pointmaze-medium-navigate/cpu/seed0/hilp_model.pt
checkpoint: ???          # a hilp_model.pt written by train_hilp.py
policy: hilp             # hilp | hilp_plan (HILP's midpoint planning) | ebm (energy planner)
ebm_checkpoint: null     # policy=ebm: an ebm_model.pt written by train_ebm.py
task: null               # null: the checkpoint's task
episodes_per_task: 50
max_episode_steps: null  # null: the task's 1000
seed: 0
device: cpu              # cpu | cuda: where the policy runs (the simulation stays on the CPU)
output: null             # null: eval_<policy>.json next to the checkpoint
data:                    # dataset states for hilp_plan's candidate subgoals
  data_dir: null
  cache_dir: null
energy_planner:          # policy=ebm
  steps: 1
  step_size: null        # null: the learned alpha
  goal_radius: auto      # auto: the checkpoint's k-step target radius (off for files without one); null: off
planning:
  states: 50000
  knns: 50
  recursions: 3

hydra:
  run:
    dir: outputs/evaluate/${now:%Y-%m-%d_%H-%M-%S}
  job:
    chdir: false
