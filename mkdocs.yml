site_name: roughnav
site_description: >-
  A reproducibility harness for "Hierarchical Robot Navigation in Novel Environments using
  Rough 2-D Maps" (CoRL 2020): studies, tracked runs, reports and verdicts.
docs_dir: docs
site_dir: site
strict: true
theme:
  name: material
  features:
    - navigation.sections
    - navigation.top
    - content.code.copy
    - search.highlight
  palette:
    - scheme: default
      primary: indigo
plugins:
  - search
  - gen-files:
      scripts:
        - docs/gen_pages.py
  - mkdocstrings:
      handlers:
        python:
          options:
            show_source: false
            show_root_heading: true
            heading_level: 2
            members_order: source
            docstring_style: google
markdown_extensions:
  - admonition
  - tables
  - toc:
      permalink: true
  - pymdownx.highlight
  - pymdownx.superfences
  - pymdownx.details
  - pymdownx.snippets:
      base_path: ["."]
      check_paths: true
exclude_docs: |
  gen_pages.py
validation:
  nav:
    omitted_files: warn
    not_found: warn
  links:
    not_found: warn
    anchors: warn
    absolute_links: warn
    unrecognized_links: warn
nav:
  - Getting started: index.md
  - Concepts:
      - Mazes and rough maps: concepts/mazes.md
      - Simulator and environments: concepts/simulator.md
      - Topological map and navigator: concepts/navigation.md
      - CVAE landmark generator: concepts/cvae.md
      - Controller (double DQN): concepts/controller.md
      - Baselines: concepts/baselines.md
      - Evaluation protocol: concepts/evaluation.md
  - Guides:
      - Study files: guide/study-files.md
      - Profiles: guide/profiles.md
      - Pipeline and workspace: guide/pipeline.md
      - Tracking and browsing runs: guide/tracking.md
      - Reports and committed results: guide/reports.md
      - Tuning: guide/tuning.md
      - GPUs and devices: guide/devices.md
      - Running on a cluster: guide/cluster.md
      - Extending roughnav: guide/extending.md
      - Python API: guide/python-api.md
  - Studies:
      - studies/index.md
      - Seen mazes: studies/seen.md
      - Unseen mazes: studies/unseen.md
      - Imprecise maps: studies/imprecise_map.md
      - Ablation: studies/ablation.md
      - Continuous control: studies/continuous.md
      - Larger mazes: studies/larger_mazes.md
      - Multi-maze training: studies/multi_maze.md
      - Relabel proportion: studies/relabel.md
      - Relabel tuning: studies/relabel_tuning.md
      - Navigators: studies/navigators.md
      - Landmarks: studies/landmarks.md
      - Smoke: studies/smoke.md
  - Reference:
      - reference/index.md
      - Command line: reference/cli.md
      - Study-file keys: reference/study-file.md
      - Python API: reference/api.md
  - Deviations from the paper: deviations.md
  - Findings: findings.md
  - Field notes: field-notes.md
  - Benchmarks: benchmarks.md
  - Development: development.md
  - Changelog: changelog.md
