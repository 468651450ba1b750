# Results table across runs (tasks x seeds x methods).
#   python recipes/table.py 'runs=[outputs/pipeline/**/results.json]' out=outputs/table
# Sweeps: python recipes/pipeline.py -m task=pointmaze-medium-navigate,pointmaze-medium-stitch seed=0,1,2
runs:
  - outputs/pipeline/**/results.json
out: outputs/table
docs: null        # a markdown file whose <!-- results-table:begin/end --> section gets the table and plots
validation: []    # evaluate.py pairs=validation files (e.g. results/validation/**/*.json): validation.md, the
                  # settings compared on the validation pairs, best per task and model in bold
only_size: null   # keep runs of this size only (cpu | paper | tiny); null: all, refused if they mix sizes

hydra:
  run:
    dir: ${out}
  job:
    chdir: false
