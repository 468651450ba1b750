size:
  name: cpu
  hidden:
  - 256
  - 256
  - 256
  batch_size: 256
  steps: 50000
  eval_interval: 25000
  energy_hidden:
  - 256
  - 256
  ebm_steps: 10000
  pipeline_hilp_steps: 30000
task: antmaze-medium-navigate
task_settings: true
seed: 2
seeds: null
device: cpu
threads: null
publish_dir: null
data:
  data_dir: null
  cache_dir: null
  generate_if_missing: true
train:
  steps: 10000
  batch_size: 256
  log_interval: 500
  val_interval: 5000
  val_batches: 4
  checkpoint_interval: 5000
  resume: true
  stop_after: null
  precision: float32
eval:
  interval: 0
  episodes_per_task: 50
  max_episode_steps: null
logger:
  backend: csv
agent:
  name: ebm
  hilp_checkpoint: /work/main/outputs/pipeline/antmaze-medium-navigate/cpu/seed2/hilp/hilp_model.pt
  value_goals:
    p_current: 0.0
    p_trajectory: 1.0
    p_random: 0.0
    geometric: true
    discount: 0.99
  target_offset: 25
  cap_target_at_goal: true
  relabel:
    p_random: 0.5
    radius: null
    radius_quantile: 0.9
    candidates: 10000
    knns: 50
    max_recursions: 4
  model:
    energy_hidden:
    - 256
    - 256
  loss:
    alpha_init: 1.0
    step_size_spread: 2.0
    min_steps: 2
    max_steps: 3
    langevin_noise: 0.0
    init_noise: 0.1
    loss_on: all
    composed_in_training: true
    detach_between_steps: false
    replay_fraction: 0.5
    replay_capacity: 4096
    contrastive_coef: 0.0
    energy_reg_coef: 0.0
  optim:
    lr: 0.0003
    fused: true
    alpha_lr: 0.01
  compile: true
  planner:
    steps: 1
    step_size: null
    goal_radius: auto
  eval:
    compare_hilp: true
    basin_states: 1024
    basin_init_noise: 1.0
    basin_steps:
    - 3
    - 20
