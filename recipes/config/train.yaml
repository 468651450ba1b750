# Train any registered agent offline on an OGBench dataset, then evaluate it (OfflineTrainer).
#   python recipes/train.py agent=hilp task=pointmaze-medium-navigate size=cpu seed=0
#   python recipes/train.py agent=ebm agent.hilp_checkpoint=outputs/hilp/pointmaze-medium-navigate/cpu/seed0/hilp_model.pt
#   python recipes/train.py agent=hilp 'seeds=[0,1,2]'    (several seeds as one vmapped model)
# The run folder gets config.yaml, logs/, checkpoints/last, <agent>_model.pt and results.json;
# re-running the same command resumes. Each agent's own fields (agent.*) are documented in its file,
# torchrl_ebm/agents/<agent>.py; recipes/config/agent/<agent>.yaml binds the size-dependent ones.
defaults:
  - size: cpu
  - _self_
  - agent: hilp

task: pointmaze-medium-navigate   # (agent=ebm: null, the HILP model's task)
task_settings: true        # apply OGBench's per-task agent settings (torchrl_ebm/agents/task_settings.yaml:
                           # alpha per dataset, discount 0.995 on giant mazes, stitch / explore actor goals);
                           # a field you set to another value than its default wins (false: no rules)
seed: 0
seeds: null               # a list of seeds: one vmapped SeedStack run (agents whose loss draws no random numbers)
device: cpu               # cpu | cuda
threads: null             # torch threads (null: torch's default, or cores / parallel jobs under a hydra launcher;
                          # set 1 when another job shares a 2-core machine)

publish_dir: null         # a folder of committed results (e.g. results): a finished run's results.json is copied to
                          # <publish_dir>/<agent>/<task>/<size>/seed<s>/, and a run whose every seed is there with
                          # these settings is not redone (docs/sweeps.md)

data:
  data_dir: null            # .npz folder (default ~/.ogbench/data or $OGBENCH_DATA_DIR)
  cache_dir: null           # memmap cache (default ~/.cache/torchrl/ogbench)
  generate_if_missing: true # collect the dataset locally when its files are absent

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
  interval: 0               # evaluate every N steps too (0: only at the end)
  episodes_per_task: 20
  max_episode_steps: null   # null: the task's 1000

logger:
  backend: csv              # csv | tensorboard | wandb | "" (none)

hydra:
  run:
    dir: outputs/${agent.name}/${task}/${size.name}/${seed_dir:${seed},${seeds}}
  sweep:                    # -m: the same layout (hydra/launcher=joblib or submitit_local: pip install -e ".[sweep]")
    dir: outputs
    subdir: ${agent.name}/${task}/${size.name}/${seed_dir:${seed},${seeds}}
  job:
    chdir: false
