# The energy-shaped transition model on top of a trained (frozen) HILP encoder and skill actor.
#   python recipes/train_ebm.py hilp_checkpoint=outputs/hilp/pointmaze-medium-navigate/cpu/seed0/hilp_model.pt
# The run folder sits next to the HILP checkpoint (<hilp run>/ebm_k<k>_seed<seed>); re-running resumes.
defaults:
  - size: cpu
  - _self_

hilp_checkpoint: ???       # hilp_model.pt from train_hilp.py (its task is used unless task= is given)
task: null
seed: 0
device: cpu

data:
  data_dir: null
  cache_dir: null
  generate_if_missing: true
  target_offset: 25         # k: z_target is the latent k steps ahead (paper: "next-step latent", k = 1;
                            # 25 was best in our sweep over {1, 5, 25}, see docs/results.md)
  cap_target_at_goal: true
  goals:                    # z_goal: a later state of the same trajectory (geometric, gamma 0.99)
    p_current: 0.0
    p_trajectory: 1.0
    p_random: 0.0
    geometric: true
    discount: 0.99
  relabel:                  # value-guided random goals (ValueGuidedRelabel, docs/ebm.md)
    p_random: 0.5           # fraction of rows whose goal is a random dataset state, target = value-guided subgoal
                            # (0: the paper's same-trajectory goals only; 0.5 won on navigate and stitch, docs/results.md)
    radius: null            # latent radius of those targets; null: the radius_quantile of the k-step pairs' lengths
    radius_quantile: 0.9
    candidates: 10000       # dataset states searched for subgoals
    knns: 50
    max_recursions: 4

model:
  energy_hidden: ${size.energy_hidden}

loss:
  alpha_init: 1.0
  step_size_spread: 2.0     # per-row alpha log-uniform in [alpha/s, alpha*s]
  min_steps: 2
  max_steps: 3
  langevin_noise: 0.0       # max Langevin std (randomised per iteration in [0, max])
  init_noise: 0.1
  loss_on: all              # all | final
  composed_in_training: true
  detach_between_steps: false
  replay_fraction: 0.5
  replay_capacity: 4096
  contrastive_coef: 0.0
  energy_reg_coef: 0.0

optim:
  lr: 3.0e-4
  fused: true              # torch's fused Adam kernel (same update; +10% HILP steps/s on this CPU)
  alpha_lr: 1.0e-2          # log-alpha learns faster than the network (EBT's lr multiplier)

train:
  steps: ${size.ebm_steps}
  batch_size: ${size.batch_size}
  log_interval: 500
  val_interval: 5000
  val_batches: 4
  checkpoint_interval: 5000
  resume: true
  stop_after: null
  precision: float32        # float32 | bfloat16: mixed precision for the energy loss (torch.autocast; bfloat16
                            # hidden layers, float32 energies and refinement iterates; docs/gpu.md)
  compile: true             # torch.compile the energy's analytic input gradient (fused kernels; ~20 s of
                            # compilation on the first steps, then +20-40% steps/s; docs/results.md)

planner:
  steps: 1                  # refinement steps per decision at test time (best of {1, 3, 10}, docs/results.md)
  step_size: null           # null: the learned alpha
  goal_radius: auto         # a goal this near (latent distance) is its own subgoal; auto: the k-step target
                            # radius (the training targets are capped at a nearer goal); null: off

eval:
  episodes_per_task: 20
  max_episode_steps: null
  compare_hilp: true        # also evaluate the HILP policy with the same seeds
  basin_states: 1024        # validation states for the basin statistics (16 starts each)
  basin_init_noise: 1.0     # std of the starts around z_t (one env step is about 1 latent unit)
  basin_steps: [3, 20]

logger:
  backend: csv

hydra:
  run:
    dir: ${dirname:${hilp_checkpoint}}/ebm_k${data.target_offset}_seed${seed}
  job:
    chdir: false
