"""The paper's figures: one definition of each figure's a, H, N grid and dataset counts.

Three scales: ``"chapter"`` (what the book's chapters execute, a few minutes for the whole
book), ``"reduced"`` (``msbook reproduce --scale reduced``) and ``"paper"`` (the paper's
dataset counts and at least ``PAPER_GRID_POINTS`` values of N up to 3,000). The chapters and
:mod:`msbook.run.reproduce` both read them from here.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from msbook.experiments.montecarlo import length_grid

__all__ = [
    "CONTROL_CHUNK",
    "FIGURE_SETTINGS",
    "FINITE_N_MAX_LENGTH",
    "FigureSetting",
    "NOISY_SENSOR",
    "PAPER_GRID_POINTS",
    "PAPER_MAX_LENGTH",
    "REPRODUCE_SCALES",
    "SCALES",
    "paper_lengths",
]

SCALES = ("chapter", "reduced", "paper")
"""The scales of a figure: the chapter's Monte Carlo, and the two that ``msbook reproduce`` runs."""
REPRODUCE_SCALES = SCALES[1:]
"""The scales ``msbook reproduce --scale`` accepts."""
PAPER_MAX_LENGTH = 3000
"""The largest N of the figures' N grids (the paper's 3,000)."""
PAPER_GRID_POINTS = 200
"""Paper scale uses at least this many distinct N up to 3,000 (or every integer N)."""


def paper_lengths(min_length: int, every_integer: bool) -> np.ndarray:
    """The paper-scale N grid: >= 200 distinct geometric values up to 3,000, or every N.

    Parameters
    ----------
    min_length : int
        The smallest N.
    every_integer : bool
        Every integer N from ``min_length`` to :data:`PAPER_MAX_LENGTH` instead.

    Returns
    -------
    numpy.ndarray of int
        At least :data:`PAPER_GRID_POINTS` distinct lengths N, increasing.
    """
    if every_integer:
        return np.arange(min_length, PAPER_MAX_LENGTH + 1)
    points = PAPER_GRID_POINTS
    while (grid := length_grid(min_length, PAPER_MAX_LENGTH, points)).size < PAPER_GRID_POINTS:
        points += 10
    return grid


@dataclass(frozen=True)
class FigureSetting:
    """What one figure computes, and how much of it at each scale.

    Parameters
    ----------
    figure : str
        "fig1" .. "fig6".
    parameters : tuple of float
        The values of a (of mu = lambda for Fig. 6).
    horizon : int
        H (for Fig. 3 and Fig. 6 the largest H).
    min_length : int
        The smallest N of the N grid (for Fig. 6 the one N, 300).
    datasets : dict
        Number of datasets per scale.
    grid_points : dict
        Points of the geometric N grid per scale below paper scale (paper: `paper_lengths`).
    chapter_seed : int or None
        The seed the chapter uses (reproduce takes ``--seed``).
    chunk_size : int
        Datasets per chunk in ``msbook reproduce`` (its memory: one chunk per worker process).
    """

    figure: str
    parameters: tuple[float, ...]
    horizon: int
    min_length: int
    datasets: dict[str, int] = field(default_factory=dict)
    grid_points: dict[str, int] = field(default_factory=dict)
    chapter_seed: int | None = None
    chunk_size: int = 250

    def lengths(
        self, scale: str, min_length: int | None = None, every_integer: bool = False
    ) -> np.ndarray:
        """The N grid at ``scale`` (from ``min_length`` if given, else the setting's)."""
        start = self.min_length if min_length is None else min_length
        if scale == "paper":
            return paper_lengths(start, every_integer)
        if scale not in self.grid_points:
            raise ValueError(f"scale must be one of {', '.join(SCALES)}, got {scale!r}")
        return length_grid(start, PAPER_MAX_LENGTH, self.grid_points[scale])

    def horizons(self, scale: str) -> np.ndarray:
        """Fig. 6's H sweep: every H from 5 at paper scale, every fifth H below it."""
        return np.arange(5, self.horizon + 1, 1 if scale == "paper" else 5)


CONTROL_CHUNK = 125
"""Datasets per chunk of Fig. 4 and Fig. 5: 25,000 fits at H = 20 per chunk, so that the
memory of two worker processes, each holding one chunk, stays within that of a small machine
(the memory of a chunk grows with its datasets)."""

FIGURE_SETTINGS = {
    "fig1": FigureSetting(
        "fig1",
        (0.5, 0.75, 0.9),
        5,
        20,
        datasets={"chapter": 400, "reduced": 100, "paper": 2500},
        grid_points={"chapter": 25, "reduced": 20},
        chapter_seed=2026,
    ),
    "fig2": FigureSetting(
        "fig2",
        (0.5, 0.75, 0.9),
        5,
        20,
        datasets={"chapter": 750, "reduced": 100, "paper": 2500},
        grid_points={"chapter": 20, "reduced": 20},
        chapter_seed=2027,
    ),
    "fig3": FigureSetting("fig3", (0.9,), 30, 1),
    "fig4": FigureSetting(
        "fig4",
        (0.9,),
        20,
        60,
        datasets={"chapter": 100, "reduced": 100, "paper": 2500},
        grid_points={"chapter": 9, "reduced": 9},
        chapter_seed=2028,
        chunk_size=CONTROL_CHUNK,
    ),
    "fig5": FigureSetting(
        "fig5",
        (0.6, 0.75),
        20,
        60,
        datasets={"chapter": 100, "reduced": 100, "paper": 2500},
        grid_points={"chapter": 9, "reduced": 9},
        chapter_seed=2029,
        chunk_size=CONTROL_CHUNK,
    ),
    "fig6": FigureSetting(
        "fig6",
        (0.9,),
        25,
        300,
        datasets={"chapter": 100, "reduced": 100, "paper": 200},
        chunk_size=100,
    ),
    "crossovers": FigureSetting(
        "crossovers",
        (0.5, 0.75, 0.9),
        5,
        0,
        datasets={"chapter": 2000, "reduced": 2000, "paper": 64000},
        grid_points={"reduced": 24, "paper": 24},
        chunk_size=1000,
    ),
    "control_constants": FigureSetting(
        "control_constants",
        (0.5, 0.9),
        10,
        1000,
        datasets={"chapter": 100, "reduced": 200, "paper": 1000},
        grid_points={"chapter": 4, "reduced": 4, "paper": 4},
        chunk_size=CONTROL_CHUNK,
    ),
    "finite_n": FigureSetting(
        "finite_n",
        (0.5, 0.75, 0.9),
        5,
        15,
        datasets={"chapter": 2000, "reduced": 2000, "paper": 8000},
        grid_points={"chapter": 30, "reduced": 30, "paper": 30},
        chapter_seed=15,
        chunk_size=500,
    ),
}
"""Every figure's setting, keyed "fig1" .. "fig6"; "crossovers": the paired differences
of the misspecified system around each theory N* (lengths from
:func:`msbook.experiments.finite_n_checks.crossover_grid`); "control_constants": N E[J(K(Ĝ_N)) -
J(K(G*))] of the well-specified system from N = 1,000 to 3,000, against c_X (Prop. V.1 corrected);
"finite_n": the excess losses of the misspecified system and of the noisy-sensor system
(:data:`NOISY_SENSOR`) from N = 15 to
:data:`FINITE_N_MAX_LENGTH`, against B + v_X / N."""

NOISY_SENSOR = (0.75, 2.5, 1.0)
"""a, D_v and (B_w)_22 of the noisy-sensor system (:func:`msbook.models.systems.misspecified_system`
with its two noises): a misspecified system on which SS has the larger v_X and loses to I from
short datasets on."""
FINITE_N_MAX_LENGTH = 4000
"""The longest N of the ``finite_n`` run: far beyond every reliable length of its systems."""
