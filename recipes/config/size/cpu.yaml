# Fits a 2-core CPU: about an hour for pointmaze-medium-navigate's main job (README).
name: cpu
hidden: [256, 256, 256]
batch_size: 256
steps: 50000
eval_interval: 25000
energy_hidden: [256, 256]
ebm_steps: 10000
pipeline_hilp_steps: 30000   # HILP steps in recipes/pipeline.py
