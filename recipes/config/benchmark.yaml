# Speed benchmark: gradient steps/s, FLOPs per step and fraction of the matmul peak for every agent's
# update (the trainer's own step) at each size; decision latency of each agent's policy; batched vs
# one-at-a-time evaluation throughput.
#   python recipes/benchmark.py                 (writes benchmark.json + benchmark.md in the run dir)
agents: [hilp, ebm, gcbc, gcivl]   # registered agent names
sizes: [cpu, paper]
task: pointmaze-medium-navigate   # the shapes of the synthetic batches
agent_overrides:              # per agent: agent.* overrides (ebm: always 3 refinement steps, as timed before)
  ebm: [loss.min_steps=3, loss.max_steps=3, compile=true]
warmup_steps: 5
timed_steps: 30
timed_rounds: 5               # steps/s = median over rounds of timed_steps / timed_rounds steps
decision_batches: [1, 250]
decision_repeats: 50
eval_agent: ebm               # whose default policy the evaluation throughput is measured with
eval_episodes_per_task: 50   # batched evaluation of 5 x N episodes (OGBench: N = 50) ...
eval_single_episodes: 10     # ... vs this many episodes one at a time (rate per env step)
eval_max_steps: 1000
seed_stack_seeds: 5           # a stackable agent with S seeds in one vmapped update (SeedStack) vs S separate updates
seed_stack_sizes: [cpu]
threads: null                # torch threads (null: torch's default)
precisions: [float32, bfloat16]   # train.precision values to time each agent's update at
# The reference JAX agents' steps/s on one kind of 2-core CPU (OGBench code, pointmaze-medium-navigate)
# for the comparable agent: GCIQL for HILP's (heavier) update, CRL for the contrastive-style energy loss.
reference:
  cpu:    {hilp: [GCIQL, 70], ebm: [CRL, 37]}
  paper:  {hilp: [GCIQL, 5.5], ebm: [CRL, 2.6]}
  tiny:   {hilp: [GCIQL, 70], ebm: [CRL, 37]}

hydra:
  run:
    dir: outputs/benchmark/${now:%Y-%m-%d_%H-%M-%S}
  job:
    chdir: false
