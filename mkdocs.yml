site_name: qpguide
site_description: >-
  Task-priority guidance of Swedish-wheeled omnidirectional robots: Indiveri's closed-form
  saturation law beside exact priority scaling, a lexicographic QP and MPC.
copyright: Copyright (c) 2026, the qpguide developers (BSD-3-Clause)
docs_dir: docs
strict: true

theme:
  name: material
  features:
    - navigation.sections
    - navigation.top
    - content.code.copy
    - search.highlight

exclude_docs: |
  hooks.py
  scripts/

hooks:
  - docs/hooks.py

plugins:
  - search
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [.]
          options:
            docstring_style: numpy
            docstring_section_style: table
            show_source: false
            show_root_heading: true
            show_root_full_path: true
            show_submodules: false
            members_order: source
            merge_init_into_class: true
            separate_signature: true
            show_signature_annotations: true
            filters: ["!^_"]
            heading_level: 2

markdown_extensions:
  - admonition
  - attr_list
  - tables
  - toc:
      permalink: true
  - pymdownx.superfences
  - pymdownx.details

validation:
  # A page outside nav (e.g. a new docs/guide/ page) is built and reported, not an error.
  omitted_files: info
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn

nav:
  - Home: index.md
  - Getting started: getting-started.md
  - User guide:
      - Models: user-guide/models.md
      - Studies: user-guide/studies.md
      - Plants: user-guide/plants.md
      - Sensing: user-guide/sensing.md
      - Design: user-guide/design.md
      - Storage: user-guide/storage.md
      - Command line: user-guide/command-line.md
  - Guides:
      - Your trajectory and your hardware's timing: guide/user_problem.md
      - Results and design folders: guide/results-folders.md
      - Folders and files from someone else: guide/trust.md
      - The compiled laws: guide/kernels.md
      - The LTV MPC's speed: guide/ltv_mpc_speed.md
  - Method: method.md
  - Findings:
      - The paper's experiment: findings/paper-experiment.md
      - Contact physics: findings/contact-physics.md
      - The paper's early growth: findings/paper-hardware.md
      - Design by optimisation: findings/design.md
  - Performance: performance.md
  - Reliability: reliability.md
  - Architecture: architecture.md
  - Reference:
      - File formats: reference/file-formats.md
      - API:
          - qpguide: reference/api/index.md
          - qpguide.robot: reference/api/robot.md
          - qpguide.guidance: reference/api/guidance.md
          - qpguide.sim: reference/api/sim.md
          - qpguide.metrics: reference/api/metrics.md
          - qpguide.studies: reference/api/studies.md
          - qpguide.design: reference/api/design.md
          - qpguide.limits and qpguide.references: reference/api/limits.md
