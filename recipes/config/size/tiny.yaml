# For tests and smoke runs: seconds, not minutes.
name: tiny
hidden: [32, 32]
batch_size: 64
steps: 20
eval_interval: 0
energy_hidden: [32]
ebm_steps: 20
pipeline_hilp_steps: 20   # HILP steps in recipes/pipeline.py
