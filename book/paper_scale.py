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
# configuration are refused), computes chunks in one worker process per CPU core (`--workers`;
# on an accelerator it spreads every chunk over all JAX devices instead), and writes
# `results.npz`, `summary.json` and the figure (PNG and SVG) into `results/FIGURE/`.
#
# The figures below were produced by that command (and by `--scale reduced`) on the 2-core
# development machine and committed under `book/paper_scale/`; the table reads their
# `summary.json` files, and the verdict column is the one on {doc}`status`. Reduced scale is
# what the chapters show.
#
# Every figure has been run to the end at paper scale. The table reads from each run's
# `summary.json` its wall-clock time (with the number of worker processes; the persistent
# compilation cache was off, so each run paid its compilation) and the number of I fits that
# did not converge. Nearly all of the time is the Levenberg–Marquardt fit of I, which
# uses closed-form derivatives on compressed blocks of the data
# (`msbook.fit.intermediate_objective`) and works through each batch with a pool of slots that refill
# as fits stop; the Gram matrices come from running sums of lagged products. The command is
# resumable, so a run can also be finished in pieces, or on a machine with more devices.

# %% tags=["remove-input"]
from IPython.display import Markdown

from msbook.book import paper_scale_page

Markdown(paper_scale_page("paper_scale"))
