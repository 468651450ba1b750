# Roll a trained agent's policy out with torchrl collectors: into a replay buffer and an OGBench file.
#   python recipes/collect.py checkpoint=<...>/ebm_model.pt episodes=20
#   python recipes/collect.py checkpoint=<...>/hilp_model.pt policy=hilp_plan workers=2   (MultiSyncCollector)
checkpoint: ???          # a <agent>_model.pt written by train.py (any agent)
policy: null             # null: the agent's first method (ebm: the energy planner)
task: null               # null: the checkpoint's task
episodes: 10             # complete episodes to keep
task_ids: [1]            # evaluation tasks of the workers (worker w: task_ids[w % len]; workers >= len(task_ids))
workers: 1               # 1: one env in a Collector; >1: that many env processes in a MultiSyncCollector
deterministic: true      # the policy's deterministic actions (as evaluate.py); false: sampled (exploration)
max_episode_steps: null  # null: the task's 1000
seed: 0
threads: null
data:                    # dataset states (hilp_plan's candidate subgoals)
  data_dir: null
  cache_dir: null

hydra:
  run:
    dir: outputs/collect/${now:%Y-%m-%d_%H-%M-%S}
  job:
    chdir: false
