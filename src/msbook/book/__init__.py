"""The book's furniture, apart from the engine.

Everything here exists for the chapters and pages of the book, not for computing with the
paper's estimators: the status page's rows (:mod:`msbook.book.status`), the explorers' data
(:mod:`msbook.book.explorers`, the small computations behind each chapter's sliders), their
figures (:mod:`msbook.book.explorer_figures`) and the static, slider-driven HTML explorer
(:mod:`msbook.book.static_explorer`), and the paper-scale page's table
(:mod:`msbook.book.paper_scale`). The engine (systems → moments → estimators → limits →
Monte Carlo → plotting) does not import this sub-package.
"""

import lazy_loader

__getattr__, __dir__, __all__ = lazy_loader.attach(
    __name__,
    submodules=[
        "explorer_figures",
        "explorers",
        "paper_scale",
        "static_explorer",
        "status",
    ],
)
