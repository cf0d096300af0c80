site_name: navkit
site_description: >-
  Local navigation for a car-like (Ackermann) robot: learned and classical planners on one
  world, robot and metric layer; reproduces PathRL.
docs_dir: docs
site_dir: site
strict: true
theme:
  name: material
  features:
    - navigation.sections
    - navigation.top
    - content.code.copy
  palette:
    - scheme: default
      primary: indigo
markdown_extensions:
  - admonition
  - attr_list
  - tables
  - toc:
      permalink: true
  - pymdownx.highlight
  - pymdownx.superfences
hooks:
  - docs/hooks/generated.py
plugins:
  - search
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          options:
            docstring_style: null
            extensions:
              - docs/hooks/griffe_rst.py:RstRoles
            show_source: false
            show_root_heading: true
            show_root_full_path: true
            members_order: source
            heading_level: 2
            filters: ["!^_"]
validation:
  nav:
    omitted_files: warn
    not_found: warn
    absolute_links: warn
  links:
    not_found: warn
    anchors: warn
    absolute_links: warn
    unrecognized_links: warn
exclude_docs: |
  hooks/
  scripts/
nav:
  - Home: index.md
  - Concepts and architecture: concepts.md
  - Scenarios: scenarios.md
  - Maps and global routes: maps.md
  - Planners and followers: planners.md
  - Options reference: options.md
  - Command-line reference: cli.md
  - Training: training.md
  - Evaluation: evaluation.md
  - Running on Ray: ray.md
  - ROS 2 node and bags: ros2.md
  - Results: results/index.md
  - Benchmarks: benchmarks.md
  - Models: models.md
  - Extending navkit: extending.md
  - Decision log: NOTES.md
  - API reference:
      - Core: api/core.md
      - Planners and followers: api/planners.md
      - Learned: api/learned.md
      - Evaluation: api/evaluation.md
