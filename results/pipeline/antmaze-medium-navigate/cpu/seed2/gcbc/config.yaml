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
  steps: 50000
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
  name: gcbc
  value_goals:
    p_current: 0.0
    p_trajectory: 1.0
    p_random: 0.0
    geometric: false
    discount: 0.99
  actor_goals:
    p_current: 0.0
    p_trajectory: 1.0
    p_random: 0.0
    geometric: false
    discount: 0.99
  model:
    hidden:
    - 256
    - 256
    - 256
    const_std: true
  optim:
    lr: 0.0003
    fused: true
