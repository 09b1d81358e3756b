# The documentation site: `mkdocs build --strict` (pip install '.[docs]'); docs/ is the source.
site_name: relplan
site_description: Relational planning with durative, stochastic actions and learned regression heuristics
docs_dir: docs
site_dir: site
strict: true

theme:
  name: material
  font: false  # the system fonts: the site builds and reads offline
  features:
    - navigation.sections
    - content.code.copy
  palette:
    - scheme: default
      primary: indigo

nav:
  - Home: index.md
  - Tutorial: tutorial.md
  - The language: language.md
  - Diagnostics: diagnostics.md
  - Editors: editor.md
  - Semantics: semantics.md
  - CLI: cli.md
  - Exact solver: solver.md
  - Planners: planners.md
  - Datasets: data.md
  - Heuristics: heuristics.md
  - Interop: interop.md
  - Results: results.md
  - Testing: testing.md
  - API: api.md

markdown_extensions:
  - admonition
  - tables
  - toc:
      permalink: true
  - pymdownx.highlight:
      use_pygments: true
  - pymdownx.superfences

plugins:
  - search
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [.]
          options:
            show_source: false
            docstring_style: sphinx
            members_order: source
            show_root_heading: true
            heading_level: 2

# The experiments' summary pages are linked from results.md, not listed in the nav.
not_in_nav: |
  /results-data/**

validation:
  omitted_files: warn
  absolute_links: warn
  # results.md links the figures/ and results-data/ folders (browsable on a forge).
  unrecognized_links: info
  anchors: warn
