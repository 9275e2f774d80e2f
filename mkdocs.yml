# The documentation site: `mkdocs serve` to read it locally, `mkdocs build --strict` in CI (.ci/run).
# Needs the docs extra: pip install -e ".[docs]".
site_name: gaitlib
site_description: Optimal walking-speed transitions for bipedal robots (PHZD)
docs_dir: docs
site_dir: site
repo_name: gaitlib
strict: true

theme:
  name: material
  features:
    - navigation.sections
    - navigation.top
    - content.code.copy
  palette:
    - scheme: default
      toggle: {icon: material/brightness-7, name: Dark mode}
    - scheme: slate
      toggle: {icon: material/brightness-4, name: Light mode}

nav:
  - Home: index.md
  - Getting started: getting-started.md
  - Concepts: concepts.md
  - Library and precompute: library.md
  - The service: service.md
  - Bring your own robot: robots.md
  - From plan to robot: control.md
  - Results: results.md
  - Design: design.md
  - Developer notes: developer-notes.md
  - API reference: api.md
  - Changelog: changelog.md

markdown_extensions:
  - admonition
  - tables
  - toc:
      permalink: true
  - pymdownx.superfences
  - pymdownx.snippets:
      base_path: ["."]
      check_paths: true

plugins:
  - search
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: ["."]
          options:
            docstring_style: google
            # gaitlib's docstrings document related arguments together ("v1, v2: ..."), which griffe would
            # otherwise report as unknown parameters
            docstring_options: {warn_unknown_params: false, warn_missing_types: false}
            show_submodules: false
            show_source: false
            members_order: source
            heading_level: 2

validation:
  links:
    not_found: warn
    anchors: warn
