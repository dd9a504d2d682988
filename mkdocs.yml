# The documentation site: `make docs` builds it into site/ with --strict (a broken link, a
# missing reference or a notebook cell that fails is an error); tests/test_docs.py builds it too.
site_name: sleighsync
site_description: Dynamics and synchronization of Chaplygin sleighs on a spring-mounted platform
docs_dir: docs
site_dir: site
copyright: Copyright (c) 2026 the sleighsync authors (MIT License)

theme:
  name: material
  font: false   # the system's fonts: no stylesheet from Google Fonts (the site works offline)
  features:
    - navigation.sections
    - navigation.top
    - content.code.copy
  palette:
    primary: indigo

nav:
  - Home: index.md
  - The paper: paper.md
  - Tutorials:
      - 1. A first run and the paper's Fig. 3: tutorials/01-first-run.ipynb
      - 2. A sweep and the Fig. 5 map: tutorials/02-sweep-fig5.ipynb
      - 3. Orbits, Floquet multipliers and basins: tutorials/03-stability.ipynb
      - 4. A swarm of sleighs: tutorials/04-swarm.ipynb
  - Guide:
      - The model: model.md
      - Stability: stability.md
      - Sweeps: sweeps.md
      - Reproducing the paper: reproduce.md
      - Animations: animate.md
      - The live explorer: explore.md
      - A swarm of sleighs: swarm.md
      - Designing the actuation: design.md
      - Performance: performance.md
  - Command line: cli.md
  - API reference:
      - api/index.md
      - Parameters and runs: api/core.md
      - engine: api/engine.md
      - stability: api/stability.md
      - sweep: api/sweep.md
      - swarm: api/swarm.md
      - paper: api/paper.md
      - animate: api/animate.md
      - explore: api/explore.md
      - symbolic: api/symbolic.md
  - Changelog: changelog.md

markdown_extensions:
  - admonition
  - tables
  - toc:
      permalink: true
  - pymdownx.arithmatex:   # $...$ becomes \(...\) for MathJax (docs/hooks/mathjax.py)
      generic: true
  - pymdownx.highlight
  - pymdownx.superfences
  - pymdownx.snippets:     # the changelog page includes CHANGELOG.md itself
      base_path: !relative $config_dir
      check_paths: true

hooks:
  - docs/hooks/api_pages.py   # the API pages list every public module of the source tree
  - docs/hooks/cli_help.py    # the command-line page shows each parser's --help
  - docs/hooks/mathjax.py     # MathJax 3 from the docs extra, copied into the site (offline)

# relative paths: the site loads no script from elsewhere (tests/test_docs.py checks)
extra_javascript:
  - javascripts/mathjax.js        # the configuration first
  - assets/mathjax/tex-chtml.js   # then MathJax itself, put there by docs/hooks/mathjax.py

plugins:
  - search
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [src]
          options:
            docstring_style: numpy
            show_source: false
            show_root_heading: true
            show_root_full_path: true
            members_order: source
            filters: ["!^_"]
            show_signature_annotations: true
            separate_signature: true
            merge_init_into_class: true
            show_if_no_docstring: false  # tests/test_docs.py: every public object has a docstring
            extensions:
              - docs/hooks/sphinx_roles.py:SphinxRoles
  - mkdocs-jupyter:
      include: ["tutorials/*.ipynb"]
      execute: !ENV [SLEIGHSYNC_DOCS_EXECUTE, true]
      allow_errors: false
      include_source: true
      kernel_name: python3
      cache: false   # its cache key is the notebook alone: a changed package would not re-run it

exclude_docs: |
  hooks/
