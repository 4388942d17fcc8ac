site_name: drake_tt
site_description: A Drake-based planner and simulator for a table-tennis-playing robot arm
docs_dir: docs
site_dir: out/site
strict: true
theme:
  name: material
  features:
    - navigation.sections
    - content.code.copy
  palette:
    - scheme: default
      primary: teal
hooks:
  - docs/_hooks.py
exclude_docs: |
  _hooks.py
nav:
  - Home: index.md
  - Getting started: getting-started.md
  - Python API: python.md
  - Command line: cli.md
  - Physics and simulator: physics.md
  - Planning the return: planning.md
  - Robust returns: robust.md
  - The player loop: player.md
  - Rallies: rally.md
  - Robot cells and models: robot.md
  - Evaluation on real shots: evaluation.md
  - Gallery: gallery.md
  - Performance: performance.md
  - The model against measurements: models.md
  - JSON outputs: json.md
  - Architecture: architecture.md
  - Development: development.md
  - Design notes: design.md
  - References: references.md
  - API reference: api.md
markdown_extensions:
  - admonition
  - tables
  - toc:
      permalink: true
  - pymdownx.superfences
  - pymdownx.highlight
plugins:
  - search
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          options:
            show_source: false
            docstring_style: google
            show_root_heading: true
            members_order: source
            filters: ["!^_"]
