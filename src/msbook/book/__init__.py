"""The book's furniture, apart from the engine.

Everything here exists for the chapters and pages of the book, not for computing with the
paper's estimators: the status page's rows (:mod:`msbook.book.status`), the explorers' data
(:mod:`msbook.book.explorers`, the small computations behind each chapter's sliders), their
figures (:mod:`msbook.book.explorer_figures`) and the static, slider-driven HTML explorer
(:mod:`msbook.book.static_explorer`), and the paper-scale page's table
(:mod:`msbook.book.paper_scale`). The engine (systems → moments → estimators → limits →
Monte Carlo → plotting) does not import this sub-package. The chapters import what they
use by one name from here (``from msbook.book import live_explorer``).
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
    submod_attrs={
        "explorer_figures": [
            "control_panels",
            "live_explorer",
            "misspecified_panels",
            "nonlinear_panels",
            "well_specified_panels",
            "which_predictor_panels",
        ],
        "explorers": [
            "control_explorer",
            "efficiency_ratio_by_a",
            "misspecified_explorer",
            "nonlinear_explorer",
            "well_specified_explorer",
            "which_predictor_explorer",
        ],
        "paper_scale": ["paper_scale_page"],
        "static_explorer": ["precompute_explorer", "precompute_grid"],
        "status": ["status_markdown"],
    },
)
