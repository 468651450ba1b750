site_name: torchrl-ebm
site_description: Goal-conditioned planning with energy-shaped latent world models, TorchRL-native.
docs_dir: docs

# --strict then also fails on links to missing pages or anchors.
validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn

theme:
  name: mkdocs

plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          paths: [.]
          options:
            docstring_style: google
            show_source: false
            members_order: source
            show_root_heading: true
            show_root_full_path: false
            heading_level: 2
            merge_init_into_class: true
            separate_signature: true
            show_signature_annotations: true

markdown_extensions:
  - admonition
  - toc:
      permalink: true

nav:
  - Home: index.md
  - Quickstart: quickstart.md
  - Concepts: concepts.md
  - Using the modules in your own pipeline: usage.md
  - Your own agent: agents.md
  - Data and environments: data.md
  - HILP: hilp.md
  - Energy model: ebm.md
  - Configuration reference: config.md
  - Sweeps and the results table: sweeps.md
  - Paper scale on a GPU: gpu.md
  - Results: results.md
  - API reference:
      - torchrl_ebm.data: api/data.md
      - torchrl_ebm.envs: api/envs.md
      - torchrl_ebm.modules: api/modules.md
      - torchrl_ebm.objectives: api/objectives.md
      - torchrl_ebm.planning: api/planning.md
      - torchrl_ebm.evaluation: api/evaluation.md
      - torchrl_ebm.viz: api/viz.md
      - torchrl_ebm.agents: api/agents.md
      - torchrl_ebm.trainers: api/trainers.md
      - torchrl_ebm.experts: api/experts.md
