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
# (status)=
# # Reproduction status
#
# One row per proposition, lemma, example and figure of the paper: its verdict, the evidence
# in one line, the section of this book that derives or reproduces it, and the checks that
# verify it (a test in `tests/`, or an assertion in a chapter). *Corrected* means the paper's
# statement or formula is wrong as printed and the book gives (and checks) the right one; the
# evidence is in the linked erratum. The last rows, with the verdict *new*, are the book's own
# results, which the paper does not state: the finite-$N$ theory of {ref}`chapter-finite-n`
# and its use in {ref}`chapter-which-predictor`.
#
# The table is generated from `msbook.book.status.ROWS`, and `tests/test_status.py` fails if a
# listed check or a linked section does not exist, or if a listed check is not about that
# row's result: every cited test carries `@pytest.mark.checks("<result>")` and every cited
# chapter cell an `assert` and a `checks: <result>` cell tag.

# %% tags=["remove-input"]
from IPython.display import Markdown

from msbook.book import status_markdown

Markdown(status_markdown())
