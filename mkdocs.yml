site_name: thor-sim
site_description: Simulation-in-the-loop evaluation of human motion prediction around mobile robots
docs_dir: docs
site_dir: site
strict: true
use_directory_urls: false
theme:
  name: material
  font: false          # no Google Fonts: the site builds and reads offline
  features:
    - navigation.sections
    - content.code.copy
plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          paths: [.]
          options:
            extensions:
              - tools/griffe_sphinx_roles.py:SphinxRoles
            docstring_style: google
            show_source: false
            show_root_heading: true
            members_order: source
            filters: ["!^_"]
markdown_extensions:
  - tables
  - admonition
  - toc:
      permalink: true
  - pymdownx.superfences
nav:
  - Getting started: index.md
  - Your own predictor: own-predictor.md
  - Your own data and rooms: own-data.md
  - The environment: environment.md
  - Policies and training:
      - Policies: policies.md
      - Training: training.md
  - Sweeps and statistics: sweeps.md
  - Metrics: metrics.md
  - Results:
      - results/index.md
      - compare-forecasts, 3 training seeds: results/compare_forecasts_3seeds.md
      - shipped recipe vs its prior, 3 seeds: results/shipped_recipe_3seeds.md
      - compare-forecasts, MPC prior: results/compare_forecasts_300k_mpc.md
      - compare-forecasts, numpy MPC: results/compare_forecasts_300k_mpc_numpy.md
      - compare-forecasts, sampler prior: results/compare_forecasts_300k_reference.md
      - compare-forecasts, goal prior: results/compare_forecasts_300k.md
      - compare-forecasts, plain PPO: results/compare_forecasts_300k_plain_ppo.md
  - Performance: performance.md
  - Trust: trust.md
  - Architecture: architecture.md
  - Formats:
      - File formats: formats.md
      - Maps: formats-maps.md
      - Plugins: plugins.md
      - Reactive people: reactive.md
  - Python:
      - Overview: python_overview.md
      - Python API: python_api.md
      - API reference: reference.md
