# The main job: dataset -> HILP encoder + actor -> energy model -> evaluation -> report + figures.
#   python recipes/pipeline.py                        (pointmaze-medium-navigate, cpu budget)
#   python recipes/pipeline.py task=pointmaze-large-stitch seed=1
#   python recipes/pipeline.py size=paper              (the published scale, for a GPU)
#   python recipes/pipeline.py 'hilp_overrides=["train.steps=50000"]' 'ebm_overrides=["data.target_offset=5"]'
#   python recipes/pipeline.py -m task=pointmaze-medium-navigate,pointmaze-medium-stitch seed=0,1,2
# Stages with a finished artifact are skipped, so re-running after a crash continues.
defaults:
  - size: cpu
  - _self_

task: pointmaze-medium-navigate
seed: 0
device: cpu               # cpu | cuda (passed to both training stages)
data_dir: null
cache_dir: null
data_seed: 0              # seed of a generated dataset (a property of the task, not of the run's seed)
# HILP trains for size.pipeline_hilp_steps (cpu: 30k, to fit the 45-minute budget) without periodic
# evaluation; these lists are appended after that, so they win:
hilp_overrides: []        # any train_hilp.yaml override, e.g. "train.steps=50000"
ebm_overrides: []         # any train_ebm.yaml override, e.g. "data.target_offset=5"
figures:
  states: 8000            # dataset states drawn in the landscape / distance maps
  plan_waypoints: 80
  plan_beta: 1.0          # latent step of the visualised plan (about one env step)
  task_id: 1              # the evaluation task whose start/goal the figures use

hydra:
  run:
    dir: outputs/pipeline/${task}/${size.name}/seed${seed}
  sweep:                  # multirun: the same layout, so recipes/table.py finds every run
    dir: outputs/pipeline
    subdir: ${task}/${size.name}/seed${seed}
  job:
    chdir: false
