# The documentation site: `.venv/bin/mkdocs build --strict` (CI) or `mkdocs serve`.
site_name: dualguide
site_description: Human-in-the-loop robot-learning studies with a dual representation
docs_dir: docs
site_dir: site
strict: true
theme:
  name: mkdocs
nav:
  - Home: index.md
  - Install: install.md
  - A first study: first-study.md
  - Deploy (HTTPS, PostgreSQL): deploy.md
  - Ray cluster: ray.md
  - Reference: reference.md
  - Architecture: architecture.md
hooks:
  - scripts/mkdocs_hooks.py
markdown_extensions:
  - tables
  - fenced_code
  - toc:
      permalink: true
validation:
  nav:
    omitted_files: warn
    not_found: warn
  links:
    not_found: warn
    anchors: warn
    absolute_links: info
    unrecognized_links: warn
