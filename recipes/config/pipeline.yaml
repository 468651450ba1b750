# The main job: dataset -> HILP encoder + actor -> energy model -> evaluation -> report + figures.
#   python recipes/pipeline.py                        (pointmaze-medium-navigate, cpu budget)
#   python recipes/pipeline.py task=pointmaze-large-stitch seed=1
#   python recipes/pipeline.py 'hilp_overrides=[train.steps=50000]' 'ebm_overrides=[data.target_offset=5]'
# Stages with a finished artifact are skipped, so re-running after a crash continues.
task: pointmaze-medium-navigate
seed: 0
size: cpu
data_dir: null
cache_dir: null
hilp_overrides:           # any train_hilp.yaml override, e.g. train.steps=50000
  - train.steps=30000
  - eval.interval=0
ebm_overrides: []        # any train_ebm.yaml override, e.g. data.target_offset=5
figures:
  states: 8000            # dataset states drawn in the landscape / distance maps
  plan_waypoints: 80
  plan_beta: 1.0          # latent step of the visualised plan (about one env step)
  task_id: 1              # the evaluation task whose start/goal the figures use

hydra:
  run:
    dir: outputs/pipeline/${task}/${size}/seed${seed}
  job:
    chdir: false
