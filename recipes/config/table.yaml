# Results table across runs (tasks x seeds x methods).
#   python recipes/table.py 'runs=[outputs/pipeline/**/results.json]' out=outputs/table
# Sweeps: python recipes/pipeline.py -m task=pointmaze-medium-navigate,pointmaze-medium-stitch seed=0,1,2
runs:
  - outputs/pipeline/**/results.json
out: outputs/table

hydra:
  run:
    dir: ${out}
  job:
    chdir: false
