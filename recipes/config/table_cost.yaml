# What the results table costs on this machine, measured now (torchrl_ebm/trainers/table_cost.py):
# each update timed, each evaluation timed at the protocol's batch, the generator timed; priced with
# the pipeline's own stage configs (pipeline.yaml: steps per stage and task family).
#   python recipes/table_cost.py                        (writes table_cost.json + table_cost.md in the run dir)
#   python recipes/table_cost.py 'tasks=[pointmaze-giant-navigate]' 'methods=[ebm]' seeds=5
#   python recipes/table_cost.py 'pipeline_overrides=["size=paper"]'     (CPU only: a device override is refused)
# A speed measurement: run it alone on the machine.
tasks:                    # the table's 14 OGBench navigation tasks
  - pointmaze-medium-navigate
  - pointmaze-large-navigate
  - pointmaze-giant-navigate
  - pointmaze-medium-stitch
  - pointmaze-large-stitch
  - pointmaze-giant-stitch
  - antmaze-medium-navigate
  - antmaze-large-navigate
  - antmaze-giant-navigate
  - antmaze-medium-stitch
  - antmaze-large-stitch
  - antmaze-giant-stitch
  - antmaze-medium-explore
  - antmaze-large-explore
methods: [ebm, ebm_paper, gcbc, gcivl, gciql, crl, hiql, qrl]   # pipeline.py agent=<method> (ebm: HILP + HILP-Plan too)
seeds: 3
threads: null             # torch threads (null: torch's default)
pipeline_overrides: []    # pipeline.yaml overrides for every cell (e.g. "size=paper", 'overrides.hilp=["train.steps=50000"]')
results: ["results/**/results.json"]   # committed runs: how much of the time limit each method's episodes used
timing: {warmup_steps: 3, steps_per_round: 5, rounds: 5}   # every update timed in each round (interleaved); the median round
evaluation:
  episodes_per_task: 50   # the table's protocol (OGBench: 5 tasks x 50 episodes), in place of the stages' own
                          # eval.episodes_per_task (train.yaml: 20; the table's runs pass 50)
  horizons: [20, 60]      # two short evaluations per method and agent family: seconds per env step and fixed seconds
  rounds: 2               # interleaved rounds of every evaluation; each horizon's fastest
generation:
  episodes: [2, 12]       # two runs of each agent family's generator (episodes, + a tenth for val), one worker
  episode_length: null    # null: the task's

hydra:
  run:
    dir: outputs/table_cost/${now:%Y-%m-%d_%H-%M-%S}
  job:
    chdir: false
