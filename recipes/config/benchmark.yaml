# Speed benchmark: gradient steps/s, FLOPs per step and fraction of the matmul peak for each loss, at
# each size; planner decision latency; batched vs one-at-a-time evaluation throughput.
#   python recipes/benchmark.py                 (writes benchmark.json + benchmark.md in the run dir)
sizes: [cpu, paper]
warmup_steps: 5
timed_steps: 30
planner_batches: [1, 250]
planner_steps: 1              # the default planner.steps of train_ebm
planner_repeats: 50
eval_episodes_per_task: 50   # batched evaluation of 5 x N episodes (OGBench: N = 50) ...
eval_single_episodes: 10     # ... vs this many episodes one at a time (rate per env step)
eval_max_steps: 1000
seed_stack_seeds: 5           # HILP with S seeds in one vmapped update (SeedStack) vs S separate updates
seed_stack_sizes: [cpu]
threads: null                # torch threads (null: torch's default)

hydra:
  run:
    dir: outputs/benchmark/${now:%Y-%m-%d_%H-%M-%S}
  job:
    chdir: false
