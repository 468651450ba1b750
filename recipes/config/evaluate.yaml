# Evaluate a trained agent with the OGBench protocol (5 tasks x N episodes, deterministic actions).
#   python recipes/evaluate.py checkpoint=outputs/hilp/pointmaze-medium-navigate/cpu/seed0/hilp_model.pt
#   python recipes/evaluate.py checkpoint=<...>/ebm_model.pt 'agent_overrides=["planner.steps=3"]'
#   python recipes/evaluate.py checkpoint=<...>/hilp_model.pt 'init_ij=[1,1]' 'goal_ij=[6,6]'
#   python recipes/evaluate.py checkpoint=<...>/ebm_model.pt pairs=validation   (choose settings here, not on tasks 1-5)
#   python recipes/evaluate.py checkpoint=<...>/hilp_model.pt extras=true episodes_per_task=0   (the encoder's geometry)
checkpoint: ???          # a <agent>_model.pt written by train.py (the agent is read from it)
policy: null             # null: the agent's first method (hilp: hilp | hilp_plan; ebm: ebm | hilp)
agent_overrides: []      # evaluation-time agent fields, e.g. planner.steps=3, eval.planning_states=20000
task: null               # null: the checkpoint's task
episodes_per_task: 50
max_episode_steps: null  # null: the task's 1000
init_ij: null            # a custom start cell [i, j] (with goal_ij) instead of the 5 evaluation tasks
goal_ij: null
pairs: null              # validation: the maze's 10 validation pairs (torchrl_ebm/evaluation/validation_pairs.json)
seed: 0
device: cpu              # cpu | cuda: where the policy runs (the simulation stays on the CPU)
threads: null
output: null             # null: eval_<policy>.json next to the checkpoint
goal_pose: null          # antmaze: the goal's 27 body entries the policy sees: null / env (OGBench's info["goal"]) | dataset (the dataset's first state, HILP's evaluation) | current (the ant's own)
extras: false            # also the agent's final-evaluation measurements (HILP: latent Spearman, shortcuts, profile,
                         # descent) under "extras"; with episodes_per_task=0, those alone (no rollouts)
record_paths: 10         # draw the first N episodes of each task over the maze: <output>.png beside the JSON (0: none)
data:                    # dataset states (hilp_plan's candidate subgoals)
  data_dir: null
  cache_dir: null

hydra:
  run:
    dir: outputs/evaluate/${now:%Y-%m-%d_%H-%M-%S}
  job:
    chdir: false
