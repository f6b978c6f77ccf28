# The documentation site: .venv/bin/mkdocs serve (http://127.0.0.1:8000) or mkdocs build --strict (.ci/run)
site_name: vtfic
site_description: Vibration-isolation control of wheel-legged robots (VTFIC), checked and extended
docs_dir: docs
site_dir: site
dev_addr: 127.0.0.1:8000
strict: true
theme:
  name: material
  features: [navigation.sections, content.code.copy]
markdown_extensions:
  - tables
  - admonition
  - toc:
      permalink: true
plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          paths: [src]
          options:
            docstring_style: null
            show_source: false
            show_root_heading: true
            heading_level: 2
            members_order: source
            filters: ["!^_"]
nav:
  - Home: index.md
  - Guides:
      - Controller: controller.md
      - Equations: equations.md
      - Scenarios: scenarios.md
      - Terrain: terrain.md
      - Six-leg plant: hexapod.md
      - MuJoCo: mujoco.md
      - Backends: backends.md
      - Metrics: metrics.md
      - Reliability: faults.md
      - Body monitor: redundancy.md
      - Terrain preview: preview.md
      - MuJoCo bound: bound.md
      - Leaderboard: leaderboard.md
      - Reports and the CLI: report.md
      - Benchmarks: benchmarks.md
  - Tutorials:
      - Write your own controller: controllers.md
      - Sweeps and tuning: sweeps.md
      - Hardware: hardware.md
      - Gymnasium: gym.md
  - API reference:
      - Controllers: api/control.md
      - Simulation: api/simulation.md
      - MuJoCo: api/mujoco.md
      - Experiments, reports, CLI: api/experiments.md
      - Sweeps, tuning, analysis: api/tools.md
      - Gymnasium: api/gym.md
      - Hardware: api/hardware.md
