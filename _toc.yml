# Table of contents: https://jupyterbook.org/customize/toc.html
format: jb-book
root: book/intro
chapters:
  - file: book/well_specified
  - file: book/misspecified
  - file: book/control
  - file: book/nonlinear
  - file: book/finite_n_theory
  - file: book/which_predictor
  - file: book/real_series
  - file: book/paper_scale
  - file: book/status
  - file: book/api
  - file: book/execution_times
