# Train the ant expert of the antmaze datasets: torchrl SAC on OGBench's online-ant-xy-v0 (OGBench's settings).
#   python recipes/train_ant_expert.py                 (400k env steps; resumes from <run>/checkpoints/last)
#   python recipes/train_ant_expert.py env_steps=20000 (a short check)
env_steps: 400000         # OGBench: 400k env steps, one update per step
random_steps: 10000       # uniformly random actions first
frames_per_batch: 1000    # env steps per collector batch, then as many updates
batch_size: 256
hidden: [256, 256]        # actor and critic MLPs (GELU, no LayerNorm)
lr: 1.0e-4                # one Adam over actor, critics and temperature
discount: 0.99
tau: 0.005
target_entropy: -4.0      # -0.5 * |A|
buffer_size: 400000       # every transition of the run (the checkpoint holds the buffer: ~130 MB at 400k)
checkpoint_interval: 50000
eval_episodes: 10         # quality: held-out directions, deterministic actions
eval_steps: 200
seed: 0
threads: null

hydra:
  run:
    dir: outputs/ant_expert/seed${seed}
  job:
    chdir: false
