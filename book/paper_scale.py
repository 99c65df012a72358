# ---
# jupyter:
#   jupytext:
#     text_representation:
#       extension: .py
#       format_name: percent
#       format_version: '1.3'
#       jupytext_version: 1.19.7
#   kernelspec:
#     display_name: Python 3
#     language: python
#     name: python3
# ---

# %% [markdown]
# (paper-scale)=
# # Reproducing at paper scale
#
# The chapters run reduced Monte Carlo so that they execute in seconds. The command
#
# ```bash
# .venv/bin/msbook reproduce all --scale paper --out results
# ```
#
# runs every figure at the paper's scale: 2,500 datasets (200 for Fig. 6), at least 200 values
# of $N$ up to 3,000 (`--every-n` for every integer $N$), the paper's $a$ and $H$. It saves each
# chunk of datasets as it finishes (rerunning the same command resumes; results of another
# configuration are refused), spreads every chunk over all JAX devices, and writes
# `results.npz`, `summary.json` and the figure (PNG and SVG) into `results/FIGURE/`.
#
# The figures below were produced by that command (and by `--scale reduced`) on the 2-core
# development machine and committed under `book/paper_scale/`; the table reads their
# `summary.json` files, and the verdict column is the one on {doc}`status`. Reduced scale is
# what the chapters show.
#
# Not every paper-scale run meets its time target on two cores (the README's table has the
# measurements): Fig. 1 takes about 3 minutes instead of 1, Fig. 5 about 12 minutes, and Fig. 4
# (one 250-dataset chunk of H = 20 fits took 118 s, so about 20 minutes in all) was not run to
# the end here; it shows "not run" below. Nearly all of that time is the Levenberg–Marquardt
# fit of I. The command is resumable, so it can be finished in pieces, or on a machine with
# more devices.

# %% tags=["remove-input"]
from IPython.display import Markdown

from msbook.book.paper_scale import paper_scale_page

Markdown(paper_scale_page("paper_scale"))
