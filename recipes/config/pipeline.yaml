# The main job: dataset -> HILP encoder + actor -> energy model -> evaluation -> report + figures.
#   python recipes/pipeline.py                        (pointmaze-medium-navigate, cpu budget)
#   python recipes/pipeline.py task=pointmaze-large-stitch seed=1
#   python recipes/pipeline.py task=pointmaze-large-stitch seed=1 episodes_per_task=50 publish_dir=results/pipeline
#                                                      (a results-table cell: OGBench's 50 episodes, committed)
#   python recipes/pipeline.py size=paper device=cuda   (the published scale, for a GPU)
#   python recipes/pipeline.py 'overrides.hilp=["train.steps=50000"]' 'overrides.ebm=["agent.target_offset=5"]'
#   python recipes/pipeline.py -m task=pointmaze-medium-navigate,pointmaze-medium-stitch seed=0,1,2
#   python recipes/pipeline.py -m agent=ebm,gcbc,gcivl,gciql,crl,hiql,qrl   (the baselines: same folders)
#   python recipes/pipeline.py 'with_agents.ebm=[]'    (HILP and the default energy model only)
# Each stage is `recipes/train.py agent=<stage>` (config train.yaml) in <run>/<stage>; stages with a
# finished model are skipped, so re-running after a crash continues. Every agent of a task and seed
# shares one run folder (one stage folder each); its results.json / report.md list every method there.
defaults:
  - size: cpu
  - agent: ebm            # the final agent (agent=<name>); the agents it builds on (ebm: hilp) run first.
  - _self_                # (Only its name is used here: each stage composes train.yaml with agent=<stage>.)

# Agents trained beside the final one, in the same run folder, after it (their chains' stages once each):
# agent=ebm also trains the paper's energy model (trajectory goals only) on the same HILP model, so one
# run reports HILP, HILP-Plan, the EBM planner and the paper's on the same episodes. with_agents.ebm=[]: none.
with_agents:
  ebm: [ebm_paper]

task: pointmaze-medium-navigate
seed: 0
device: cpu               # cpu | cuda (every stage)
threads: null             # torch threads (null: torch's default)
data_dir: null
cache_dir: null
publish_dir: null         # a folder of committed results (e.g. results/pipeline): a finished run's summary, report and
                          # stage results.json go to <publish_dir>/<task>/<size>/seed<seed>/, and a run whose every
                          # stage is there with these settings is not redone (docs/sweeps.md)
data_seed: 0              # seed of a generated dataset (a property of the task, not of the run's seed)
episodes_per_task: null   # every stage's eval.episodes_per_task (null: train.yaml's 20); the results table's runs: 50
# Per-stage train.yaml overrides, applied after the run's task/seed/size: the pipeline's own defaults
# (HILP trains size.pipeline_hilp_steps, cpu: 30k: about an hour for the medium maze on 2 cores), then yours, which win:
stage_defaults:             # (HILP-Plan, HILP's midpoint planner, is evaluated beside HILP)
  hilp: ["train.steps=${size.pipeline_hilp_steps}", "agent.eval.planning=true"]
# The budget per task family (after stage_defaults, before overrides; every matching entry applies,
# a later one wins): {tasks: [fnmatch patterns], sizes: [size names] (omit: every size), stages: {...}}.
task_defaults:
  - tasks: ["antmaze-*"]   # the ant's 29-D state and slower skills: HILP trains the cpu size's full 50k steps
    sizes: [cpu]
    stages:
      hilp: ["train.steps=${size.steps}"]
  # the large pointmazes: HILP trains the cpu size's full 50k steps. Chosen on large-navigate's
  # validation pairs (seed 0; docs/results.md "Budgets per maze size"): 30k -> 50k steps raised the latent/maze
  # Spearman 0.848 -> 0.943 and the energy planner 93.0 -> 100.0% (HILP-Plan 65.5 -> 87.0%, HILP 0 -> 30%)
  - tasks: ["pointmaze-large-*"]
    sizes: [cpu]
    stages:
      hilp: ["train.steps=${size.steps}"]
  # the giant pointmazes: HILP trains twice that, 100k steps (about 105 min of the HILP stage at 1 thread).
  # Chosen on giant-navigate's validation pairs (seed 0; same section): large's 50k -> 100k steps raised the
  # latent/maze Spearman 0.905 -> 0.972, the energy planner 52.5 -> 60.0% and HILP-Plan 20.5 -> 42.0%
  - tasks: ["pointmaze-giant-*"]
    sizes: [cpu]
    stages:
      hilp: ["train.steps=100000"]
overrides:
  hilp: []                # e.g. "train.steps=50000"
  ebm: []                 # e.g. "agent.target_offset=5"
  ebm_paper: []           # the energy model trained as in the paper (trajectory goals only)
  gcbc: []                # OGBench's baselines (pipeline.py agent=<name>: one stage each)
  gcivl: []
  gciql: []
  crl: []
  hiql: []
  qrl: []
generate:                 # a missing dataset is generated here with the task's OGBench settings
  expert: null            # antmaze: an ant_expert.pt (null: the one shipped in torchrl_ebm/experts)
  resume: true            # an interrupted disk-backed collection (explore) keeps its episodes; a re-run continues it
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
