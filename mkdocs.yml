# The documentation site: pip install mkdocs && mkdocs serve (or mkdocs build)
site_name: ctrlgym
docs_dir: docs
nav:
  - Home: index.md
  - Using the envs: usage.md
  - The environments: envs.md
  - Commands: commands.md
  - RL baselines: rl.md
  - Results: results.md
  - Starts, robustness and reproductions: reproductions.md
  - Speed, soak and throughput: performance.md
  - Theory: theory.md
  - Dependencies and layout: development.md
markdown_extensions:
  - tables
  - toc:
      permalink: true
