# The documentation site: pip install -e ".[docs]" (install.sh does), then
# python -m mkdocs serve, or python -m mkdocs build --strict (.ci/run; not the
# mkdocs console script: docs/contributing.md). Nothing is fetched from a
# CDN: the theme's fonts are the system's, the search runs in the page, and
# the display equations are typeset as MathML when the site is built
# (docs/hooks.py), which browsers render without a script.
site_name: ctrlgym
site_description: Gymnasium/MuJoCo environments for redundant, flexible-joint and multirotor control, with the analytic controllers of the theory and RL baselines
docs_dir: docs
exclude_docs: |
  hooks.py
theme:
  name: material
  font: false
  features:
    - navigation.sections
    - navigation.top
    - content.code.copy
    - search.highlight
  palette:
    - scheme: default
      primary: indigo
hooks:
  - docs/hooks.py
extra_css:
  - stylesheets/equations.css
plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          options:
            docstring_style: google
            # the package's functions take floats or arrays alike: unannotated
            docstring_options:
              warn_missing_types: false
            show_source: false
            show_root_heading: true
            members_order: source
            heading_level: 2
nav:
  - Home: index.md
  - Getting started: getting-started.md
  - Using the envs: usage.md
  - The environments:
      - Overview: envs.md
      - ctrlgym/RedundantArm-v0: envs/redundantarm.md
      - ctrlgym/FlexibleJointArm-v0: envs/flexiblejointarm.md
      - ctrlgym/Quadrotor-v0: envs/quadrotor.md
      - ctrlgym/Hexarotor-v0: envs/hexarotor.md
  - Controllers: controllers.md
  - Commands: commands.md
  - RL baselines: rl.md
  - Results: results.md
  - Gallery: gallery.md
  - Starts, robustness and reproductions: reproductions.md
  - Speed, soak and throughput: performance.md
  - Theory: theory.md
  - API reference: api.md
  - Contributing: contributing.md
  - Dependencies and layout: development.md
markdown_extensions:
  - tables
  - admonition
  - toc:
      permalink: true
  - pymdownx.superfences
