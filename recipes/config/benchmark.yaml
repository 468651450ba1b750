# Speed benchmark: gradient steps/s, FLOPs per step and fraction of the matmul peak for every agent's
# update (the trainer's own step) at each size; decision latency of each agent's policy; batched vs
# one-at-a-time evaluation throughput.
#   python recipes/benchmark.py                 (writes benchmark.json + benchmark.md in the run dir)
agents: [hilp, ebm, gcbc, gcivl, gciql, crl, hiql, qrl]   # registered agent names
sizes: [cpu, paper]
task: pointmaze-medium-navigate   # the shapes of the synthetic batches
agent_overrides:              # per agent: agent.* overrides (ebm: always 3 refinement steps, as timed before)
  ebm: [loss.min_steps=3, loss.max_steps=3, compile=true]
warmup_steps: 5
timed_steps: 30
timed_rounds: 5               # steps/s = median over rounds of timed_steps / timed_rounds steps
decision_batches: [1, 250]
decision_repeats: 50          # timed policy calls per round (decision ms = median over timed_rounds rounds)
eval_agent: ebm               # whose default policy the evaluation throughput is measured with (null: not measured)
eval_episodes_per_task: 50   # batched evaluation of 5 x N episodes (OGBench: N = 50) ...
eval_single_episodes: 10     # ... vs this many episodes one at a time (rate per env step)
eval_max_steps: 1000
seed_stack_seeds: 5           # a stackable agent with S seeds in one vmapped update (SeedStack) vs S separate updates
seed_stack_sizes: [cpu]
threads: null                # torch threads (null: torch's default)
precisions: [float32, bfloat16]   # train.precision values to time each agent's update at
# OGBench's own JAX agents, timed in this run right after ours (../shared/reference/jax_reference/README.md
# sets them up; nothing is stored: without them the results say so and give no ratio):
#   python recipes/benchmark.py reference.python=/opt/jaxref/bin/python reference.impls=/opt/ogbench/impls \
#       reference.script=/opt/jax_reference/update_throughput.py      (your paths)
reference:
  python: null              # the reference's interpreter (jax, flax, optax, distrax, ml_collections)
  impls: null               # OGBench's impls/ folder (its PYTHONPATH)
  script: null              # update_throughput.py AGENT SIZE (sizes cpu and paper only)
  timeout_s: 900
  compare:                  # our agent -> the reference agent it is compared with
    gcbc: gcbc
    gcivl: gcivl
    gciql: gciql
    crl: crl
    hiql: hiql
    qrl: qrl
    hilp: [gciql, hiql]     # comparable updates (HILP: a goal-conditioned value, an IQL critic, an AWR actor)
    ebm: crl                # contrastive-style energy loss

hydra:
  run:
    dir: outputs/benchmark/${now:%Y-%m-%d_%H-%M-%S}
  job:
    chdir: false
