# HILP for several seeds in one process: one vmapped (SeedStack) update trains all of them.
#   python recipes/train_hilp_seeds.py task=pointmaze-medium-navigate size=paper device=cuda seeds=[0,1,2,3,4]
# Everything else is train_hilp.yaml's; each seed gets <run>/seed<s>/hilp_model.pt and results.json,
# with the same numbers as `train_hilp.py seed=<s>` (same data order). Validation batches are not run.
defaults:
  - train_hilp
  - _self_

seeds: [0, 1, 2]

hydra:
  run:
    dir: outputs/hilp_seeds/${task}/${size.name}
  job:
    chdir: false
