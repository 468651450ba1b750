# Generate an OGBench locomaze dataset locally (same collection procedure as OGBench).
# python recipes/generate_dataset.py task=pointmaze-large-stitch seed=1
task: pointmaze-medium-navigate
seed: 0
data_dir: null          # default: $OGBENCH_DATA_DIR or ~/.ogbench/data (OGBench's own default)
num_episodes: null      # null: the task's OGBench value (e.g. 1000 for medium-navigate)
episode_length: null    # null: the task's OGBench value (transitions per episode)
noise: null             # null: the task's OGBench action noise
workers: null           # null: all CPU cores (at most 8)
expert: null            # antmaze: an ant_expert.pt (recipes/train_ant_expert.py); null: the one shipped in torchrl_ebm/experts
overwrite: false
figure: true            # coverage.png in the run folder: the training states' density over the maze and a few episodes
resume: true            # a disk-backed collection (the explore datasets) keeps its finished episodes when interrupted; the same call continues

hydra:
  run:
    dir: outputs/generate/${task}/${now:%Y-%m-%d_%H-%M-%S}
  job:
    chdir: false
