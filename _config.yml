# Jupyter Book 1.x configuration (Sphinx based). Build with `make book`.
title: "Single- and multi-step models for forecasting and control"
author: "The msbook developers"
copyright: "2026"
logo: ""
only_build_toc_files: true
# .venv must be excluded explicitly: only_build_toc_files does not skip hidden folders, and a
# notebook inside .venv would otherwise be executed.
exclude_patterns:
  - ".venv"
  - ".venv/**"
  - "_build"
  - "_build/**"
  - "**/.ipynb_checkpoints"
  - ".hypothesis"
  - "tests"
  - "src"
  - "README.md"
  - "CONTRIBUTING.md"
  - "CHANGELOG.md"
  - "_vendor"
  - "_vendor/**"
  - "reproduce-results"
  - "_ext"
  - "tools"

execute:
  # `make book` reuses the cache; `make test` removes it and rebuilds with --all, because the
  # cache does not notice changes to src/msbook.
  execute_notebooks: cache
  # Per cell, in seconds. Every chapter runs in well under a minute; a cell that has not
  # answered in 120 s is a stalled kernel (see tools/stress_kernel.py), and the build stops
  # with nbclient's CellTimeoutError for that cell instead of waiting ten minutes.
  timeout: 120
  allow_errors: false

parse:
  myst_enable_extensions:
    - amsmath
    - colon_fence
    - dollarmath
    - deflist

bibtex_bibfiles:
  - references.bib

sphinx:
  local_extensions:
    dedupe_scripts: _ext/
    harness_markers: _ext/
  extra_extensions:
    - sphinx.ext.autodoc
    - sphinx.ext.napoleon
  config:
    # Offline reading: MathJax is served from _vendor (made by `make book` / `make test`), and
    # no ipywidgets JavaScript is loaded from a CDN: the static pages' sliders are plain HTML
    # (msbook.static_explorer); the live `interact` outputs are removed from the pages.
    mathjax_path: mathjax/tex-chtml.js
    html_static_path: ["_vendor"]
    nb_ipywidgets_js: {}
    # The book numbers its own figures ("Figure 5"); captions name the paper's figure they redraw.
    numfig_format:
      figure: "Figure %s"
    html_context:
      default_mode: light
    autodoc_member_order: bysource
    autodoc_typehints: none
    napoleon_numpy_docstring: true
    napoleon_google_docstring: false
    napoleon_use_ivar: true
    nb_render_markdown_format: myst
    nb_execution_raise_on_error: true
    nb_execution_show_tb: true
    html_show_copyright: false
    suppress_warnings: ["mystnb.unknown_mime_type"]

html:
  use_issues_button: false
  use_repository_button: false

launch_buttons:
  notebook_interface: classic
