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
  name: hilp
  value_goals:
    p_current: 0.0
    p_trajectory: 0.625
    p_random: 0.375
    geometric: true
    discount: 0.99
  actor_goals: null
  model:
    latent_dim: 32
    encoder_ensemble: 2
    critic_ensemble: 2
    layer_norm: true
    hidden:
    - 256
    - 256
    - 256
  loss:
    hilbert_expectile: 0.95
    discount: 0.99
    skill_expectile: 0.9
    skill_discount: 0.99
    awr_temperature: 10.0
    awr_max_weight: 100.0
    tau: 0.005
    skill_tau: null
  optim:
    lr: 0.0003
    fused: true
  eval:
    planning: true
    planning_states: 50000
    planning_knns: 50
    planning_recursions: 3
    correlation_states: 20000
