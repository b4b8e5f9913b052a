site_name: svae_lab
site_description: Multi-modal failure identification on field robots (the SVAE of CoRL 2020 and its baselines)
docs_dir: docs
site_dir: site
strict: true
exclude_docs: |
  hooks/
  _src/
hooks:
  - docs/hooks/config_reference.py
theme:
  name: material
  features:
    - navigation.sections
    - navigation.top
    - toc.integrate
    - content.code.copy
    - search.highlight
markdown_extensions:
  - admonition
  - attr_list
  - tables
  - toc:
      permalink: true
  - pymdownx.details
  - pymdownx.snippets:
      base_path: ["."]
      check_paths: true
  - pymdownx.superfences:
      custom_fences:
        - name: mermaid
          class: mermaid
          format: !!python/name:pymdownx.superfences.fence_code_format
plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          paths: [src]
          options:
            docstring_style: google
            docstring_options:
              warn_missing_types: false
            show_source: false
            show_root_heading: true
            heading_level: 3
            members_order: source
            show_if_no_docstring: false
nav:
  - Home: index.md
  - Getting started: getting-started.md
  - Concepts:
      - The paper in the code: concepts.md
      - The simulated benchmark: simulator.md
  - Architecture: architecture.md
  - How-tos:
      - A new robot: how-to/new-robot.md
      - Import ROS bags and the authors' CSV: how-to/import-logs.md
      - Export, predict and stream: how-to/export-predict-stream.md
      - The ROS 1 node: how-to/ros-node.md
      - The ROS 2 node: how-to/ros2-node.md
      - LiDAR-only robots and fragmented scans: how-to/lidar-only-and-fragmented-scans.md
      - SLURM sweeps: how-to/slurm.md
      - The shared tracking server: how-to/tracking-server.md
      - Season-scale logs: how-to/season-scale.md
      - Evaluation definitions: how-to/evaluation.md
      - "Formats: run log, bundle, detector.json": how-to/formats.md
  - Reference:
      - Configuration: reference/configuration.md
      - API: reference/api.md
  - Results:
      - Table 1 and appendix A: results/table1.md
      - Parity with the authors' code: results/parity.md
      - Evaluation and robustness: results/evaluation.md
      - Latency of one scan: results/latency.md
      - Benchmarks: results/benchmarks.md
  - Changelog: changelog.md
