# HILP's published scale (batch 1024, 512x3 MLPs, 1M steps): what a GPU user launches.
name: paper
hidden: [512, 512, 512]
batch_size: 1024
steps: 1000000
eval_interval: 100000
energy_hidden: [512, 512, 512]
ebm_steps: 1000000
pipeline_hilp_steps: 1000000   # HILP steps in recipes/pipeline.py
