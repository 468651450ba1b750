# HILP: Hilbert encoder + skill-conditioned actor, trained offline on one OGBench dataset.
#   python recipes/train_hilp.py task=pointmaze-medium-navigate size=cpu seed=0
# Re-running the same command resumes from outputs/hilp/<task>/<size>/seed<seed>/checkpoints/last.pt.
defaults:
  - size: cpu
  - _self_

task: pointmaze-medium-navigate
seed: 0
device: cpu

data:
  data_dir: null            # .npz folder (default ~/.ogbench/data or $OGBENCH_DATA_DIR)
  cache_dir: null           # memmap cache (default ~/.cache/torchrl/ogbench)
  generate_if_missing: true # collect the dataset locally when its files are absent
  # HILP's value-goal mixture (p_currgoal / p_trajgoal / p_randomgoal, geometric offsets)
  goals:
    p_current: 0.0
    p_trajectory: 0.625
    p_random: 0.375
    geometric: true
    discount: 0.99

model:
  latent_dim: 32
  encoder_ensemble: 2
  critic_ensemble: 2
  layer_norm: true
  hidden: ${size.hidden}

loss:
  hilbert_expectile: 0.95
  discount: 0.99
  skill_expectile: 0.9
  skill_discount: 0.99
  awr_temperature: 10.0
  awr_max_weight: 100.0
  tau: 0.005

optim:
  lr: 3.0e-4
  fused: true              # torch's fused Adam kernel (same update; +10% HILP steps/s on this CPU)

train:
  steps: ${size.steps}
  batch_size: ${size.batch_size}
  log_interval: 500
  val_interval: 5000
  val_batches: 4
  checkpoint_interval: 5000
  resume: true
  stop_after: null          # stop (after a checkpoint) once this invocation has done N steps
  precision: float32        # float32 | bfloat16: mixed precision (torch.autocast; bfloat16 hidden layers,
                            # float32 outputs, losses and Adam), for CPUs with AMX / bf16 and GPUs

eval:
  interval: ${size.eval_interval}   # 0: only at the end
  episodes_per_task: 20
  max_episode_steps: null   # null: the task's 1000
  planning: false           # also evaluate HILP-Plan (midpoint planning)
  planning_states: 50000
  planning_knns: 50
  planning_recursions: 3
  correlation_states: 20000 # dataset states for the latent-vs-maze-distance Spearman

logger:
  backend: csv              # csv | tensorboard | wandb | "" (none)

hydra:
  run:
    dir: outputs/hilp/${task}/${size.name}/seed${seed}
  job:
    chdir: false
