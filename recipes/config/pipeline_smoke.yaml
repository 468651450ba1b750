# The whole chain in about a minute (used by the tests): tiny networks, few steps, short episodes.
defaults:
  - pipeline
  - override size: tiny
  - _self_

# a tiny dataset must never land where the full one is expected
data_dir: outputs/pipeline_smoke/data
cache_dir: outputs/pipeline_smoke/cache
overrides:
  hilp:
    - train.steps=20
    - train.val_interval=10
    - eval.episodes_per_task=1
    - eval.max_episode_steps=30
    - agent.eval.correlation_states=500
    - agent.eval.planning_states=500
  ebm:
    - train.steps=20
    - train.val_interval=10
    - eval.episodes_per_task=1
    - eval.max_episode_steps=30
    - agent.eval.basin_states=64
    - agent.compile=false     # compilation would take longer than these 20 steps
  ebm_paper:
    - train.steps=20
    - train.val_interval=10
    - eval.episodes_per_task=1
    - eval.max_episode_steps=30
    - agent.eval.basin_states=64
    - agent.compile=false
  gcbc:
    - train.steps=20
    - train.val_interval=10
    - eval.episodes_per_task=1
    - eval.max_episode_steps=30
generate:
  num_episodes: 10
  episode_length: 100
figures:
  states: 500
  plan_waypoints: 10

hydra:
  run:
    dir: outputs/pipeline_smoke/${task}/seed${seed}
  sweep:
    dir: outputs/pipeline_smoke
    subdir: ${task}/seed${seed}
